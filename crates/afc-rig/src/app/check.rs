//! `afc-rig check`: every channel read in `Inactive`, supervised, and
//! reported per leg (ranges, LVDT noise, what the stuck detector assumes,
//! the length read at rest against the rest pose's).

use std::time::SystemTime;

use afc::Reading;
use hal_traits::{LEGS, Tick};

use super::common::STOP_REQUESTED;
use super::common::{NOMINAL_SOURCE, Prepared, RunOptions, prepare};
use super::hw::{HwRig, open_clock, open_io};
use rig_loop::calibration_check::{RestLengths, check_against_readings, sensing_settings};
use rig_loop::states::Configured;
use rig_loop::supervisor::{Demand, FaultReason, Supervisor};

/// Per leg, what the readings at rest showed.
struct Stats {
    lo: [f64; LEGS],
    hi: [f64; LEGS],
    flo: [f64; LEGS],
    fhi: [f64; LEGS],
    plo: [f64; LEGS],
    phi: [f64; LEGS],
    /// (consecutive differences counted, sum of their squares), V.
    noise: [(u64, f64); LEGS],
    repeats: [u64; LEGS],
    last_raw: [f64; LEGS],
    /// Sum of the lengths read, m, and the readings counted.
    sum_m: [f64; LEGS],
    n: u64,
}

impl Stats {
    fn new() -> Self {
        Stats {
            lo: [f64::INFINITY; LEGS],
            hi: [f64::NEG_INFINITY; LEGS],
            flo: [f64::INFINITY; LEGS],
            fhi: [f64::NEG_INFINITY; LEGS],
            plo: [f64::INFINITY; LEGS],
            phi: [f64::NEG_INFINITY; LEGS],
            noise: [(0, 0.0); LEGS],
            repeats: [0; LEGS],
            last_raw: [f64::NAN; LEGS],
            sum_m: [0.0; LEGS],
            n: 0,
        }
    }

    /// LVDT noise at rest and how often a reading repeats the previous code:
    /// what the stuck detector assumes. The noise comes from the differences
    /// of consecutive readings (sigma^2 = E[dx^2] / 2 for white noise), which
    /// a slow drift (a leg settling on its leakage) barely touches.
    fn add(&mut self, r: &Reading) {
        self.n += 1;
        for i in 0..LEGS {
            self.sum_m[i] += r.leg_length_m[i];
            self.lo[i] = self.lo[i].min(r.leg_length_m[i]);
            self.hi[i] = self.hi[i].max(r.leg_length_m[i]);
            self.flo[i] = self.flo[i].min(r.leg_force_n[i]);
            self.fhi[i] = self.fhi[i].max(r.leg_force_n[i]);
            if let Some(p) = r.raw.supply_pa {
                self.plo[i] = self.plo[i].min(p[i]);
                self.phi[i] = self.phi[i].max(p[i]);
            }
            let x = r.raw.lvdt_v[i];
            if self.last_raw[i].is_finite() {
                let (n, ss) = &mut self.noise[i];
                *n += 1;
                *ss += (x - self.last_raw[i]).powi(2);
                self.repeats[i] += u64::from(x == self.last_raw[i]);
            }
            self.last_raw[i] = x;
        }
    }
}

/// `afc-rig check`: open the rig, check the calibration, then stay in
/// `Inactive` (valves null, enable off) for `duration_s` with the supervisor
/// running, and report per leg what the channels read. Nothing moves. A leg
/// whose mean length disagrees with the rest pose (`[calibration] rest_*`)
/// fails the check, after the report.
pub fn check(opts: &RunOptions, duration_s: f64) -> anyhow::Result<String> {
    let p = prepare(opts, SystemTime::now())?;
    let rest = RestLengths::of(&p.rig, p.setup.geometry())?;
    let io = open_io(&p.rig)?;
    let clock = open_clock(&p.rig)?;
    let rig: HwRig = (io, clock);
    let period = p.rig.realtime.period_s;
    let settings = sensing_settings(&p.setup.calibration);
    let configured =
        Configured::new(rig).map_err(|(_, e)| anyhow::anyhow!("making the outputs safe: {e}"))?;
    let mut cal = configured
        .start_calibration()
        .map_err(|f| anyhow::anyhow!("fault: {}", f.reason()))?;
    let mut r = Reading::default();
    r.read(&mut cal.sensors(), &settings)
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    // The rest pose is compared below, over the whole check.
    check_against_readings(&p.rig, &p.setup.calibration, &r, None)?;
    let mut inactive = cal
        .accept()
        .map_err(|f| anyhow::anyhow!("fault: {}", f.reason()))?;
    let mut sup = Supervisor::new(p.rig.supervisor.clone(), period);
    let mut stats = Stats::new();
    let mut tick = Tick::default();
    let mut interrupted = false;
    for _ in 0..((duration_s / period).ceil() as u64).max(1) {
        if STOP_REQUESTED.load(std::sync::atomic::Ordering::Relaxed) {
            interrupted = true;
            break;
        }
        r.tick = tick;
        let res = match r.read(&mut inactive.sensors(), &settings) {
            Err(e) => FaultReason::from_read(&r, e).map_or(Ok(()), Err),
            Ok(()) => Ok(()),
        }
        .and_then(|()| sup.check(&r, &Demand::NONE));
        if let Err(reason) = res {
            let f = inactive.trip(reason);
            anyhow::bail!("check failed: {}", f.reason());
        }
        stats.add(&r);
        tick = inactive
            .wait_next_period()
            .map_err(|e| anyhow::anyhow!("{e}"))?;
    }
    let mut text = report(&p, &stats, duration_s, interrupted);
    let Some(rest) = rest else {
        text.push_str("afc-rig check: no rest pose in rig.toml ([calibration] rest_*): the offsets are not checked\n");
        return Ok(text);
    };
    let mean: [f64; LEGS] = std::array::from_fn(|i| stats.sum_m[i] / stats.n.max(1) as f64);
    text.push_str(&rest_report(&rest, &mean));
    match rest.worst(&mean) {
        None => Ok(text),
        Some((leg, d)) => Err(anyhow::anyhow!(
            "{text}check failed: leg {} reads {:+.1} mm off its rest length (tolerance {:.1} mm, rig.toml calibration.rest_tolerance_mm): an LVDT offset, a wrong channel, or the platform is not at its rest pose",
            leg + 1,
            d * 1e3,
            rest.tolerance_m * 1e3
        )),
    }
}

/// Each leg's mean length read at rest against the rest pose's.
fn rest_report(rest: &RestLengths, mean_m: &[f64; LEGS]) -> String {
    let mut s = format!(
        "afc-rig check: at rest against the rest pose (tolerance {:.1} mm):\n",
        rest.tolerance_m * 1e3
    );
    for (i, (m, r)) in mean_m.iter().zip(&rest.lengths_m).enumerate() {
        let d = m - r;
        s.push_str(&format!(
            "  leg {} at rest: {m:.4} m, rest pose {r:.4} m, {:+.1} mm{}\n",
            i + 1,
            d * 1e3,
            if d.abs() <= rest.tolerance_m {
                ""
            } else {
                "  OUT OF TOLERANCE"
            }
        ));
    }
    s
}

/// The per-leg figures, then what they mean for the stuck detector.
fn report(p: &Prepared, st: &Stats, duration_s: f64, interrupted: bool) -> String {
    let mut s = String::new();
    if p.setup.calibration.source == NOMINAL_SOURCE {
        s.push_str("afc-rig check: NOTE: lengths and forces through the nominal calibration (not measured yet: `afc-rig calibrate`)\n");
    }
    s += &format!(
        "afc-rig check: {} s in Inactive (valves null, enable off), supervisor quiet{}\n",
        duration_s,
        if interrupted {
            " (interrupted by a signal: the figures cover the periods read)"
        } else {
            ""
        }
    );
    for i in 0..LEGS {
        s.push_str(&format!(
            "  leg {}: length {:.4} .. {:.4} m, Hall force {:.0} .. {:.0} N",
            i + 1,
            st.lo[i],
            st.hi[i],
            st.flo[i],
            st.fhi[i]
        ));
        if st.plo[i].is_finite() {
            s.push_str(&format!(
                ", supply {:.1} .. {:.1} bar",
                st.plo[i] * 1e-5,
                st.phi[i] * 1e-5
            ));
        }
        let (sd_v, repeat) = lvdt_noise(st.noise[i], st.repeats[i]);
        let gain = p.setup.calibration.lvdt.gain_m_per_v[i].abs();
        s.push_str(&format!(
            ", LVDT noise {:.2} mV rms ({:.3} mm), code repeats {:.0} %\n",
            sd_v * 1e3,
            sd_v * gain * 1e3,
            repeat * 100.0
        ));
    }
    s.push_str(&stuck_advice(p, st));
    s
}

/// What the stuck detector assumes (docs/rig.md, "Stuck LVDT"), leg by
/// leg, against the noise and code repeats seen.
fn stuck_advice(p: &Prepared, st: &Stats) -> String {
    let mut s = String::new();
    let sup_limits = &p.rig.supervisor;
    for i in 0..LEGS {
        let (sd_v, repeat) = lvdt_noise(st.noise[i], st.repeats[i]);
        let sd_m = sd_v * p.setup.calibration.lvdt.gain_m_per_v[i].abs();
        // How many identical readings in a row a live sensor this quiet
        // reaches with probability P_fa: ln P_fa / ln p, with p taken at its
        // upper 3-sigma bound from the readings counted.
        let n = st.noise[i].0.max(1) as f64;
        let p_hi = (repeat + 3.0 * (repeat * (1.0 - repeat) / n).sqrt() + 1.0 / n).min(1.0);
        if p_hi >= 1.0 {
            s.push_str(&format!(
                "afc-rig check: WARNING: leg {}'s LVDT reading never changed: stuck, disconnected, or without noise to tell a live reading from a frozen one\n",
                i + 1
            ));
        } else {
            let needed = (sup_limits.stuck_false_alarm_per_sample.ln() / p_hi.ln()).ceil();
            if f64::from(sup_limits.stuck_rest_identical_samples) < needed {
                s.push_str(&format!(
                    "afc-rig check: WARNING: leg {}'s LVDT repeats its code in {:.0} % of the readings at rest: a live sensor this quiet reaches supervisor.stuck_rest_identical_samples = {} by chance; set it to at least {needed:.0}\n",
                    i + 1,
                    repeat * 100.0,
                    sup_limits.stuck_rest_identical_samples
                ));
            }
        }
        if sd_m > sup_limits.lvdt_noise_rms_m * 1.2 {
            s.push_str(&format!(
                "afc-rig check: WARNING: leg {}'s LVDT noise {:.3} mm rms is above supervisor.lvdt_noise_rms_mm = {:.3}: the stuck evidence would be overstated; raise the key to at least {:.3}\n",
                i + 1,
                sd_m * 1e3,
                sup_limits.lvdt_noise_rms_m * 1e3,
                sd_m * 1e3
            ));
        }
    }
    s
}

/// (white-noise standard deviation, V; fraction of readings repeating the
/// previous code) from `n` consecutive differences with squares summing to
/// `ss`, and the repeat count.
fn lvdt_noise((n, ss): (u64, f64), repeats: u64) -> (f64, f64) {
    if n == 0 {
        return (0.0, 0.0);
    }
    ((ss / (2 * n) as f64).sqrt(), repeats as f64 / n as f64)
}
