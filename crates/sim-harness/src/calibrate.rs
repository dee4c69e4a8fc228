//! `cargo xtask sim --calibrate`: the sensors calibrated before the comparison.
//!
//! A user calibrates the LVDTs before comparing controllers; the nominal
//! `calibration.toml` is off the plant's true law (plant.toml `[lvdt]`) and
//! that error floors the true leg error of every controller. This module runs
//! the calibration procedure of `afc-rig calibrate`
//! ([`rig_loop::calibrate::calibrate_on`], the same code, on the shipped
//! `[calibration]` settings of `rig.toml` and its `[realtime] period_s`) in
//! process against the simulated rig, with the known reference lengths taken
//! from the plant's true leg lengths (what the reference transducers of
//! `reference = "iio"` would read), and returns the calibration the
//! comparison then uses.

use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use afc::{Calibration, NominalActuator, Setup};
use anyhow::{Context, Result, anyhow};
use hal_sim::{LegLengthTap, SimRig};
use hal_traits::LEGS;
use rig_config::RigConfig;
use rig_loop::calibrate::ReferenceLengths;
use rig_loop::polarity::Wiring;
use rig_loop::procedure::ReferenceError;

/// Reference transducers that read the plant's true leg lengths exactly.
struct TruthReference(LegLengthTap);

impl ReferenceLengths for TruthReference {
    fn begin(&mut self, _k: usize, _n: usize, _setpoint_m: f64) {}
    fn poll(&mut self) -> Result<Option<[f64; LEGS]>, ReferenceError> {
        Ok(Some(self.0.lengths_m()))
    }
}

/// What a calibration of the simulated plant gave.
#[derive(Debug, Clone)]
pub struct SimCalibration {
    /// The calibration the comparison uses (the previous one's Hall part kept).
    pub calibration: Calibration,
    /// Simulated duration of the procedure, s.
    pub simulated_s: f64,
    /// Its wall time, s.
    pub wall_s: f64,
    /// The procedure's log lines.
    pub log: Vec<String>,
}

/// Load `rig.toml` from the config directory (the calibration's settings).
pub fn rig_config(configs: &Path) -> Result<RigConfig> {
    let path = configs.join("rig.toml");
    RigConfig::load(&path).with_context(|| format!("loading {}", path.display()))
}

/// Calibrate `setup.calibration`'s LVDT law on `sim` (a plant at rest, any
/// period: set here to `rig.toml`'s) with the procedure of `afc-rig
/// calibrate` on `cfg`'s `[calibration]` settings. The plant's channels are
/// its own: no polarity test (`Wiring::ByConstruction`; with the test the
/// procedure starts from where the pulses left the legs, and the sweeps'
/// figures would change).
pub fn calibrate_sim(setup: &Setup, cfg: &RigConfig, sim: SimRig) -> Result<SimCalibration> {
    calibrate_sim_wired(setup, cfg, sim, Wiring::ByConstruction)
}

/// [`calibrate_sim`] with the polarity test run first or not (`wiring`).
pub fn calibrate_sim_wired(
    setup: &Setup,
    cfg: &RigConfig,
    mut sim: SimRig,
    wiring: Wiring,
) -> Result<SimCalibration> {
    let start = Instant::now();
    let period = cfg.realtime.period_s;
    sim.set_period_s(period)
        .with_context(|| format!("rig.toml [realtime] period_s = {period} s on the plant"))?;
    let mut reference = TruthReference(sim.tap_leg_lengths());
    let t0 = sim.plant().time_s();
    let nominal = NominalActuator::new(
        setup.hydraulics,
        setup.platform.geometry.stroke().min_length_m,
    );
    let mut log = Vec::new();
    let rec = rig_loop::calibrate::calibrate_on(
        cfg,
        &mut sim,
        &setup.calibration,
        &nominal,
        // The in-process plant is built where the study wants it, not at a
        // rest pose: only the stroke checks apply.
        rig_loop::procedure::Safeguards {
            rest: None,
            wiring,
            stop: &AtomicBool::new(false),
        },
        &mut reference,
        &mut |s| log.push(s.to_string()),
    )
    .map_err(|e| anyhow!("calibrating the simulated plant: {e}"))?;
    let mut calibration = setup.calibration.clone();
    calibration.source = rec.source.clone();
    calibration.created_utc = rec.created_utc.clone();
    calibration.lvdt.gain_m_per_v = rec.gain_m_per_v;
    calibration.lvdt.offset_m = rec.offset_m;
    calibration.lvdt_residual_rms_m = rec.residual_rms_m;
    Ok(SimCalibration {
        calibration,
        simulated_s: sim.plant().time_s() - t0,
        wall_s: start.elapsed().as_secs_f64(),
        log,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use afc::{ControllerKind, Scenario};
    use std::path::PathBuf;

    fn configs() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs")
    }

    fn calibrated(setup: &Setup) -> SimCalibration {
        let dir = configs();
        let cfg = rig_config(&dir).unwrap();
        let sim = SimRig::from_config_dir(&dir, None).unwrap();
        calibrate_sim(setup, &cfg, sim).unwrap()
    }

    /// The procedure on the shipped settings recovers plant.toml's true LVDT
    /// law, which the shipped calibration.toml misses by millimetres.
    #[test]
    fn recovers_the_plants_true_lvdt_law() {
        let setup = Setup::load(configs()).unwrap();
        let truth = hal_sim::PlantConfig::load(configs().join("plant.toml")).unwrap();
        let c = calibrated(&setup);
        let (mut before, mut da, mut db) = (0.0f64, 0.0f64, 0.0f64);
        for i in 0..LEGS {
            let (ta, tb) = (truth.lvdt.gain_m_per_v[i], truth.lvdt.offset_m[i]);
            before = before.max((setup.calibration.lvdt.offset_m[i] - tb).abs());
            da = da.max((c.calibration.lvdt.gain_m_per_v[i] / ta - 1.0).abs());
            db = db.max((c.calibration.lvdt.offset_m[i] - tb).abs());
        }
        eprintln!(
            "nominal offset error {:.3} mm; calibrated: gain {:.2e}, offset {:.4} mm; {:.1} s simulated in {:.2} s",
            before * 1e3,
            da,
            db * 1e3,
            c.simulated_s,
            c.wall_s
        );
        assert!(before > 1e-3, "the shipped calibration is already right");
        // Within 0.05 % of the gain and 0.1 mm of the offset (as the HIL test).
        assert!(da < 5e-4, "gain off by {da:e}");
        assert!(db < 1e-4, "offset off by {db} m");
        assert_eq!(c.calibration.hall, setup.calibration.hall);
    }

    /// On paper-sine, AFC's true leg error falls with the calibration and
    /// meets the measured one; uncalibrated, the offsets sit between them.
    #[test]
    fn calibration_lowers_the_true_leg_error_on_paper_sine() {
        let mut setup = Setup::load(configs()).unwrap();
        let scenario = Scenario::load(configs().join("scenarios/paper-sine.toml")).unwrap();
        let me = setup.settings.model_error.fraction;
        let run = |s: &Setup| {
            let m = crate::run::run_one(s, &scenario, ControllerKind::Afc, me)
                .unwrap()
                .metrics;
            assert!(m.completed, "{:?}", m.error);
            (m.leg_error_rms_mm, m.measured_leg_error_rms_mm)
        };
        let (true0, meas0) = run(&setup);
        setup.calibration = calibrated(&setup).calibration;
        let (true1, meas1) = run(&setup);
        eprintln!(
            "afc paper-sine: nominal calibration true {true0:.3} / measured {meas0:.3} mm; calibrated {true1:.3} / {meas1:.3} mm"
        );
        assert!(
            true1 < true0 - 0.5,
            "true {true1} mm calibrated vs {true0} mm"
        );
        assert!(true0 - meas0 > 0.5, "uncalibrated gap {true0} - {meas0}");
        assert!(true1 - meas1 < 0.2, "calibrated gap {true1} - {meas1}");
    }
}
