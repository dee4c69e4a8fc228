//! The stuck-LVDT detector: a frozen converter repeats its last code
//! forever, a live one only by chance.
//!
//! During a run of bit-identical readings the detector sums the evidence
//! "frozen vs live" from the motion the LVDT itself showed before the run
//! and trips at `stuck_false_alarm_per_sample`; at rest, where there is no
//! motion evidence, it trips on `stuck_rest_identical_samples` identical
//! readings; and it trips on no motion under a hard command
//! (`stuck_window_s`, `stuck_min_command_v`). The derivation and its
//! figures are in docs/rig.md, "Stuck LVDT".

use afc::Reading;
use hal_traits::LEGS;
use rig_config::SupervisorLimits;

use super::{Demand, FaultReason, LegHistory, Supervisor, VELOCITY_TAU_S};

/// Samples kept per leg for the stuck detector's velocity window (the
/// window is at most `STUCK_RING - 1` periods).
const STUCK_RING: usize = 32;

/// Per leg: the recent leg lengths and the current run of identical readings.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct StuckTracker {
    length_m: [f64; STUCK_RING],
    time_s: [f64; STUCK_RING],
    /// Index of the newest sample.
    head: usize,
    /// Samples stored (up to `STUCK_RING`).
    filled: usize,
    /// Time of the newest sample since the history began, s.
    now_s: f64,
    /// Identical readings in a row (the first repeat counts 1).
    pub(super) identical: u32,
    /// Time of the run's first reading (the one that repeats), s.
    run_start_s: f64,
    /// |speed| over the window before the run, m/s.
    run_speed_m_per_s: f64,
    /// Lower bound of the speed at `run_start_s`, m/s (may be negative: none).
    run_speed_floor_m_per_s: f64,
    /// Sum of -ln P(identical | live) over the run, nats.
    pub(super) evidence_nats: f64,
}

impl StuckTracker {
    pub(super) fn start(y: f64) -> Self {
        let mut t = StuckTracker::default();
        t.push(y);
        t
    }

    fn push(&mut self, y: f64) {
        self.head = (self.head + 1) % STUCK_RING;
        if let (Some(l), Some(t)) = (
            self.length_m.get_mut(self.head),
            self.time_s.get_mut(self.head),
        ) {
            *l = y;
            *t = self.now_s;
        }
        self.filled = (self.filled + 1).min(STUCK_RING);
    }

    /// The newest sample and the one `back` samples before it.
    fn span(&self, back: usize) -> Option<((f64, f64), (f64, f64))> {
        if back == 0 || back >= self.filled {
            return None;
        }
        let old = (self.head + STUCK_RING - back) % STUCK_RING;
        Some((
            (*self.length_m.get(self.head)?, *self.time_s.get(self.head)?),
            (*self.length_m.get(old)?, *self.time_s.get(old)?),
        ))
    }
}

/// The stuck detector's statistics, fixed when the supervisor is built.
#[derive(Debug, Clone, Copy)]
pub(super) struct StuckModel {
    /// Velocity window, periods.
    window: usize,
    /// Gaussian quantile of the velocity margin: exp(-z^2 / 2) = P_fa.
    z_velocity: f64,
    /// sqrt(2) x one sample's noise, m (noise of a difference of two samples).
    sigma_d_m: f64,
    /// One sample's noise, m.
    sigma_m: f64,
    /// Dead band before a displacement is evidence, m (`lvdt_noise_band`).
    band_m: f64,
    /// Deceleration bound, m/s^2.
    decel_m_per_s2: f64,
    /// Trip threshold ln(1 / P_fa), nats.
    threshold_nats: f64,
}

impl StuckModel {
    pub(super) fn new(l: &SupervisorLimits, period_s: f64) -> Self {
        let threshold_nats = (1.0 / l.stuck_false_alarm_per_sample).ln();
        let z_velocity = (2.0 * threshold_nats).sqrt();
        let sigma_m = l.lvdt_noise_rms_m;
        let decel = l.stuck_max_decel_m_per_s2;
        // Window length minimising the speed margin z sqrt(2) sigma / L + a L / 2.
        let best_s = (2.0 * core::f64::consts::SQRT_2 * z_velocity * sigma_m / decel).sqrt();
        let periods = (best_s / period_s).round();
        let window = if periods.is_finite() && periods >= 1.0 {
            (periods as usize).min(STUCK_RING - 1)
        } else {
            1
        };
        StuckModel {
            window,
            z_velocity,
            sigma_d_m: core::f64::consts::SQRT_2 * sigma_m,
            sigma_m,
            band_m: l.lvdt_noise_band_m,
            decel_m_per_s2: decel,
            threshold_nats,
        }
    }

    /// Lower bound of the speed at the end of a window of length `window_s`
    /// over which the leg moved `delta_m`: |v| less the noise of the
    /// difference (at the false-alarm quantile) and the deceleration over
    /// half the window (the mean speed over a window is at most `a L / 2`
    /// above the speed at its end).
    fn speed_floor(&self, delta_m: f64, window_s: f64) -> f64 {
        let speed = (delta_m / window_s).abs();
        speed
            - self.z_velocity * core::f64::consts::SQRT_2 * self.sigma_m / window_s
            - 0.5 * self.decel_m_per_s2 * window_s
    }

    /// One reading of a leg whose history is primed: a reading `identical`
    /// to the last extends the run of identical readings (its motion
    /// evidence taken at the run's start from the window ending at the
    /// repeated reading) and adds its evidence; a change ends the run.
    fn track_run(&self, st: &mut StuckTracker, identical: bool, dt: f64) {
        st.now_s += dt;
        if !identical {
            st.identical = 0;
            st.evidence_nats = 0.0;
            return;
        }
        if st.identical == 0 {
            let back = self.window.min(st.filled.saturating_sub(1));
            let (speed, floor) = match st.span(back) {
                Some(((y0, t0), (y1, t1))) if t0 > t1 => {
                    let w = t0 - t1;
                    ((y0 - y1).abs() / w, self.speed_floor(y0 - y1, w))
                }
                _ => (0.0, 0.0),
            };
            st.run_start_s = st.now_s - dt;
            st.run_speed_m_per_s = speed;
            st.run_speed_floor_m_per_s = floor;
            st.evidence_nats = 0.0;
        }
        st.identical = st.identical.saturating_add(1);
        let s = st.run_speed_floor_m_per_s - self.decel_m_per_s2 * (st.now_s - st.run_start_s);
        st.evidence_nats += self.nats(s.max(0.0) * dt);
    }

    /// -ln of the bound on P(identical reading | live) when the leg moved at
    /// least `d_m` in the period: P <= 1/2 exp(-z^2/2), z = (d - band) / sigma_d.
    fn nats(&self, d_m: f64) -> f64 {
        if d_m > self.band_m {
            let z = (d_m - self.band_m) / self.sigma_d_m;
            0.5 * z * z + core::f64::consts::LN_2
        } else {
            0.0
        }
    }
}

impl Supervisor {
    /// The stuck detector's velocity window, periods (chosen to minimise the
    /// speed margin; see the module doc).
    pub fn stuck_velocity_window_periods(&self) -> usize {
        self.stuck.window
    }

    /// The stuck detector's trip threshold ln(1 / P_fa), nats.
    pub fn stuck_threshold_nats(&self) -> f64 {
        self.stuck.threshold_nats
    }

    /// The number of identical readings after which a frozen LVDT trips, for
    /// a leg that moved at a steady `speed_m_per_s` (noise-free) before the
    /// freeze, with a full velocity window: what the detector predicts (at
    /// most `stuck_rest_identical_samples`, the at-rest rule).
    pub fn stuck_trip_periods(&self, speed_m_per_s: f64) -> u32 {
        let m = &self.stuck;
        let t = self.period_s;
        let window_s = m.window as f64 * t;
        let floor = m.speed_floor(speed_m_per_s * window_s, window_s);
        let rest = self.limits.stuck_rest_identical_samples;
        let mut nats = 0.0;
        for k in 1..rest {
            let s = floor - m.decel_m_per_s2 * k as f64 * t;
            nats += m.nats(s.max(0.0) * t);
            if nats >= m.threshold_nats {
                return k;
            }
        }
        rest
    }

    /// Update each leg's history: the run of identical readings and its
    /// evidence, the velocity filter, the no-motion-under-command window.
    pub(super) fn track_stuck(&mut self, r: &Reading, d: &Demand, dt: f64) {
        let alpha = dt / (VELOCITY_TAU_S + dt);
        for leg in 0..LEGS {
            let y = r.leg_length_m[leg];
            let raw = r.raw.lvdt_v[leg];
            let h = &mut self.legs[leg];
            if self.primed {
                self.stuck.track_run(&mut h.stuck, raw == h.last_raw_v, dt);
                h.stuck.push(y);
                let v = (y - h.last_length_m) / dt;
                h.velocity_m_per_s += alpha * (v - h.velocity_m_per_s);
                let hard = d.last_command_v[leg].abs() >= self.limits.stuck_min_command_v;
                let lo = h.window_min_m.min(y);
                let hi = h.window_max_m.max(y);
                if hard && hi - lo <= self.limits.lvdt_noise_band_m {
                    h.window_min_m = lo;
                    h.window_max_m = hi;
                    h.window_s += dt;
                } else {
                    h.window_min_m = y;
                    h.window_max_m = y;
                    h.window_s = 0.0;
                }
            } else {
                *h = LegHistory {
                    last_length_m: y,
                    last_raw_v: raw,
                    stuck: StuckTracker::start(y),
                    window_min_m: y,
                    window_max_m: y,
                    window_s: 0.0,
                    velocity_m_per_s: 0.0,
                };
            }
            h.last_length_m = y;
            h.last_raw_v = raw;
        }
        self.primed = true;
    }

    /// Trip on a run of identical readings with enough evidence (or long
    /// enough at rest), or on no motion under a hard command.
    pub(super) fn judge_stuck(&self) -> Result<(), FaultReason> {
        let l = &self.limits;
        for (leg, h) in self.legs.iter().enumerate() {
            let st = &h.stuck;
            let evidence = st.evidence_nats >= self.stuck.threshold_nats;
            if evidence || st.identical >= l.stuck_rest_identical_samples {
                return Err(FaultReason::Stuck {
                    leg,
                    identical: true,
                    periods: st.identical,
                    speed_m_per_s: st.run_speed_m_per_s,
                    evidence_nats: if evidence { st.evidence_nats } else { 0.0 },
                });
            }
            if h.window_s >= l.stuck_window_s {
                return Err(FaultReason::Stuck {
                    leg,
                    identical: false,
                    periods: 0,
                    speed_m_per_s: 0.0,
                    evidence_nats: 0.0,
                });
            }
        }
        Ok(())
    }
}
