//! The stability margin every controller is held to, as a servo engineer
//! measures it on a rig: a loop-gain multiplier at the plant input.
//!
//! Every valve command is multiplied by `k` on its way to the plant
//! ([`SimRig::set_command_gain`]; the controller does not know), the
//! platform is kicked (`configs/scenarios/margin-kick.toml`: every axis
//! stepped a little at once, then held), and the loop *rings* at `k` when
//! the valve commands' part above [`CUTOFF_HZ`] has not died out 2.5 s after
//! the kick: its RMS over the last second is at least [`FLOOR_V`] (every
//! shipped controller's is below half of it at its nominal gain), or the run
//! stopped (the plant diverged). The gain margin is the smallest `k` that
//! rings, in dB: a scan upward in [`STEP_DB`] steps, then a bisection to
//! [`RESOLUTION_DB`] inside the first step that rings (a scan, so that a
//! loop ringing only in a band of multipliers is not passed by one check
//! above it). The same kick, the same place and the same test for every
//! controller. Definitions and figures: `docs/controller.md`, "Stability
//! margin".

use afc::{ControllerKind, Scenario, Setup};
use anyhow::{Context, Result};
use hal_sim::SimRig;
use hal_traits::LEGS;
use run_metrics::HighPass;
use stewart_kin::Pose;

use sim_harness::run as sim;

/// The kick's scenario, in the configs' `scenarios/`.
pub const KICK_SCENARIO: &str = "margin-kick";
/// The valve command's part above this frequency is the ringing, Hz.
pub const CUTOFF_HZ: f64 = 5.0;
/// The window right after the kick (the scenario's time, s).
const EARLY_S: (f64, f64) = (0.6, 1.6);
/// The window at the end: the last second of the kick's run.
const LATE_LEN_S: f64 = 1.0;
/// Ringing: the late RMS at least this, V (a 0.5 % spool oscillation; the
/// noise-driven late activity of every shipped loop is 0.001-0.021 V).
pub const FLOOR_V: f64 = 0.05;
/// The scan's step, dB.
pub const STEP_DB: f64 = 1.0;
/// The largest multiplier tried, dB: a margin beyond it is reported as such.
pub const MAX_DB: f64 = 24.0;
/// The bisection stops when the bracket is this narrow, dB.
pub const RESOLUTION_DB: f64 = 0.25;

/// How the loop answered the kick at one multiplier.
#[derive(Debug, Clone, Copy)]
pub struct Ringing {
    /// The multiplier.
    pub loop_gain: f64,
    /// RMS of the valve commands above [`CUTOFF_HZ`] right after the kick, V.
    pub early_v: f64,
    /// The same over the last second, V.
    pub late_v: f64,
    /// Frequency of the late ringing (zero crossings of the leg that rings
    /// most), Hz.
    pub frequency_hz: f64,
    /// The run stopped before its end (the plant diverged).
    pub stopped: bool,
}

impl Ringing {
    /// Sustained oscillation (or divergence) at this multiplier.
    pub fn sustained(&self) -> bool {
        self.stopped || self.late_v >= FLOOR_V
    }
}

/// The kick scenario of `configs`.
pub fn load_kick(configs: &std::path::Path) -> Result<Scenario> {
    let p = configs
        .join("scenarios")
        .join(format!("{KICK_SCENARIO}.toml"));
    Scenario::load(&p).with_context(|| format!("loading {}", p.display()))
}

/// Run `kind` on the kick with every valve command multiplied by `loop_gain`,
/// on the plain loop ([`sim::Driver::Unsupervised`]): the margin measures
/// where the loop stops damping its own ringing, and a supervisor trip (the
/// following error or the leg speed of a kick at a raised gain) ends a run
/// before that is known; the margin's driver is the unsupervised one.
pub fn ringing(
    setup: &Setup,
    kick: &Scenario,
    kind: ControllerKind,
    loop_gain: f64,
) -> Result<Ringing> {
    ringing_on(setup, kick, kind, loop_gain, &sim::Driver::Unsupervised)
}

/// [`ringing`] on `driver` (a supervised run that trips counts as stopped,
/// so as ringing).
pub fn ringing_on(
    setup: &Setup,
    kick: &Scenario,
    kind: ControllerKind,
    loop_gain: f64,
    driver: &sim::Driver,
) -> Result<Ringing> {
    let fraction = kick
        .model_error_fraction
        .unwrap_or(setup.settings.model_error.fraction);
    let error = setup.model_error(Some(fraction));
    let mut reference = setup.reference(kick)?;
    let (q0, _, _) = reference
        .pose_at(0.0)
        .map_err(|e| anyhow::anyhow!("scenario `{}`: {e}", kick.name))?;
    let mut rig = SimRig::from_config_dir(&setup.dir, Some(&Pose::from_vector(&q0)))
        .with_context(|| format!("building the simulated plant from {}", setup.dir.display()))?;
    rig.set_period_s(kick.period_s)
        .with_context(|| format!("control period {} s", kick.period_s))?;
    rig.set_command_gain(loop_gain)
        .with_context(|| format!("loop gain {loop_gain}"))?;
    let d = sim::run_reference(setup, kick, kind, &error, rig, &mut reference, driver)?;
    let t = kick.period_s;
    let mut filtered = vec![[0.0; LEGS]; d.rows.len()];
    for leg in 0..LEGS {
        let mut h = HighPass::new(t, CUTOFF_HZ, 0.0).context("the cut-off is beyond Nyquist")?;
        for (f, r) in filtered.iter_mut().zip(&d.rows) {
            f[leg] = h.push(r.valve_v[leg]);
        }
    }
    let window = |a: f64, b: f64| {
        let (i, j) = ((a / t) as usize, ((b / t) as usize).min(filtered.len()));
        &filtered[i.min(j)..j]
    };
    let rms = |w: &[[f64; LEGS]]| {
        let n = (w.len() * LEGS).max(1) as f64;
        (w.iter().flatten().map(|v| v * v).sum::<f64>() / n).sqrt()
    };
    let end = kick.duration_s;
    let late = window(end - LATE_LEN_S, end);
    let leg = (0..LEGS)
        .max_by(|&a, &b| {
            let e = |l: usize| late.iter().map(|f| f[l] * f[l]).sum::<f64>();
            e(a).total_cmp(&e(b))
        })
        .unwrap_or(0);
    let crossings = late
        .windows(2)
        .filter(|w| (w[0][leg] < 0.0) != (w[1][leg] < 0.0))
        .count();
    Ok(Ringing {
        loop_gain,
        early_v: rms(window(EARLY_S.0, EARLY_S.1)),
        late_v: rms(late),
        frequency_hz: crossings as f64 / (2.0 * late.len().max(1) as f64 * t),
        stopped: !d.metrics.completed,
    })
}

/// A controller's gain margin: the bracket of the smallest multiplier that
/// rings, and the ringing found there.
#[derive(Debug, Clone, Copy)]
pub struct GainMargin {
    /// The largest multiplier tried that did not ring, dB (`-inf` if the
    /// nominal loop rings).
    pub stable_db: f64,
    /// The smallest that rang, dB (`None`: none up to [`MAX_DB`]).
    pub ringing_db: Option<f64>,
    /// The ringing at that multiplier.
    pub at_limit: Option<Ringing>,
    /// The kick at the nominal gain.
    pub nominal: Ringing,
}

impl GainMargin {
    /// The margin, dB: the smallest multiplier that rang; `None` when none
    /// up to [`MAX_DB`] did (the margin is then beyond it).
    pub fn db(&self) -> Option<f64> {
        self.ringing_db
    }
}

/// The gain margin of `kind` on `setup`: scan the multiplier upward from
/// 1 in [`STEP_DB`] steps until the loop rings (at most [`MAX_DB`]), then
/// bisect (in dB) inside that step to [`RESOLUTION_DB`].
pub fn gain_margin(setup: &Setup, kick: &Scenario, kind: ControllerKind) -> Result<GainMargin> {
    gain_margin_on(setup, kick, kind, &sim::Driver::Unsupervised)
}

/// [`gain_margin`] on `driver`.
pub fn gain_margin_on(
    setup: &Setup,
    kick: &Scenario,
    kind: ControllerKind,
    driver: &sim::Driver,
) -> Result<GainMargin> {
    let at = |d: f64| ringing_on(setup, kick, kind, 10f64.powf(d / 20.0), driver);
    let nominal = at(0.0)?;
    if nominal.sustained() {
        return Ok(GainMargin {
            stable_db: f64::NEG_INFINITY,
            ringing_db: Some(0.0),
            at_limit: Some(nominal),
            nominal,
        });
    }
    let (mut lo, mut hi) = (0.0_f64, None);
    let mut d = STEP_DB;
    while d <= MAX_DB + 1e-9 {
        let r = at(d)?;
        if r.sustained() {
            hi = Some((d, r));
            break;
        }
        lo = d;
        d += STEP_DB;
    }
    let Some((mut hi_db, mut hi_r)) = hi else {
        return Ok(GainMargin {
            stable_db: lo,
            ringing_db: None,
            at_limit: None,
            nominal,
        });
    };
    while hi_db - lo > RESOLUTION_DB {
        let m = 0.5 * (lo + hi_db);
        let r = at(m)?;
        if r.sustained() {
            (hi_db, hi_r) = (m, r);
        } else {
            lo = m;
        }
    }
    Ok(GainMargin {
        stable_db: lo,
        ringing_db: Some(hi_db),
        at_limit: Some(hi_r),
        nominal,
    })
}

/// Whether `kind` keeps `margin_db`: the kick dies out at every multiplier
/// of the scan up to it (`STEP_DB` steps, and `margin_db` itself).
pub fn keeps(setup: &Setup, kick: &Scenario, kind: ControllerKind, margin_db: f64) -> bool {
    let n = (margin_db / STEP_DB).ceil() as usize;
    (1..=n).all(|i| {
        let d = (i as f64 * STEP_DB).min(margin_db);
        matches!(ringing(setup, kick, kind, 10f64.powf(d / 20.0)), Ok(r) if !r.sustained())
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn configs() -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs")
    }

    fn setup_with(controller: Option<&str>) -> Setup {
        let mut s = Setup::load(configs()).unwrap();
        if let Some(c) = controller {
            s.settings = afc::ControllerSettings::load(configs().join(c)).unwrap();
        }
        s
    }

    /// The loop-gain multiplier acts where the margin needs it, between
    /// the controller's command and the plant: the DAC latches the command
    /// times the gain, clamped to the valve's range as any command is.
    #[test]
    fn the_command_gain_scales_and_clamps_what_reaches_the_plant() {
        use hal_traits::{ValveCommand, ValveOutputs};
        let mut rig = SimRig::from_config_dir(configs(), None).unwrap();
        let cmd = ValveCommand::new([1.0, -2.0, 0.5, 0.0, 3.0, -0.25]).unwrap();
        rig.write_valves(&cmd).unwrap();
        assert_eq!(rig.dac_v(), cmd.volts());
        rig.set_command_gain(2.0).unwrap();
        rig.write_valves(&cmd).unwrap();
        assert_eq!(*rig.dac_v(), [2.0, -4.0, 1.0, 0.0, 6.0, -0.5]);
        rig.set_command_gain(5.0).unwrap();
        rig.write_valves(&cmd).unwrap();
        assert_eq!(*rig.dac_v(), [5.0, -10.0, 2.5, 0.0, 10.0, -1.25]);
        // A gain that is not finite and positive is refused, the last kept.
        for bad in [f64::NAN, 0.0, -1.0, f64::INFINITY] {
            assert!(rig.set_command_gain(bad).is_err(), "{bad}");
        }
        rig.write_valves(&cmd).unwrap();
        assert_eq!(*rig.dac_v(), [5.0, -10.0, 2.5, 0.0, 10.0, -1.25]);
    }

    /// The shipped AFC rings near the surge/sway mode with 1 dB more loop
    /// gain (no margin); with a quarter of the Slotine-Li damping
    /// (`configs/smooth/`) it keeps 6 dB. The truth the test reads: the
    /// valve commands' ringing after the kick.
    #[test]
    fn the_shipped_afc_has_no_margin_and_a_quarter_kd_gives_it_six_db() {
        let kick = load_kick(&configs()).unwrap();
        let shipped = setup_with(None);
        let r = ringing(&shipped, &kick, ControllerKind::Afc, 10f64.powf(1.0 / 20.0)).unwrap();
        assert!(r.sustained() && !r.stopped, "{r:?}");
        assert!((12.0..25.0).contains(&r.frequency_hz), "{r:?}");
        let nominal = ringing(&shipped, &kick, ControllerKind::Afc, 1.0).unwrap();
        assert!(
            !nominal.sustained() && nominal.late_v < FLOOR_V / 3.0,
            "{nominal:?}"
        );
        let smooth = setup_with(Some("smooth/controller.toml"));
        assert!(keeps(&smooth, &kick, ControllerKind::Afc, 6.0));
    }

    /// The search brackets the threshold: the shipped PID dies out at
    /// nominal gain and rings (about 10 Hz, its limit cycle near the surge
    /// mode) within 1 dB above it.
    #[test]
    fn the_gain_margin_brackets_the_first_multiplier_that_rings() {
        let kick = load_kick(&configs()).unwrap();
        let m = gain_margin(&setup_with(None), &kick, ControllerKind::Pid).unwrap();
        let d = m.db().unwrap();
        assert!(
            d > 0.0 && d <= 1.0 && d - m.stable_db <= RESOLUTION_DB + 1e-9,
            "{m:?}"
        );
        let r = m.at_limit.unwrap();
        assert!(
            r.sustained() && (8.0..12.0).contains(&r.frequency_hz),
            "{r:?}"
        );
        let below = ringing(
            &setup_with(None),
            &kick,
            ControllerKind::Pid,
            10f64.powf(m.stable_db / 20.0),
        )
        .unwrap();
        assert!(!below.sustained(), "{below:?}");
    }
}
