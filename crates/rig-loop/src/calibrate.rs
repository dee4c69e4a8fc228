//! `afc-rig calibrate`: the paper's Section 7 on the rig (or against the sim).
//!
//! The platform is moved in heave (all six legs together, so every pose on
//! the way is a reachable one) through `points` leg lengths spread over the
//! stroke inside `stroke_margin`. Each leg is position-controlled on its raw
//! LVDT through the previous (or nominal) calibration by a plain P law with a
//! ramped set point at `move_speed`; at each position the loop waits
//! `settle_s`, then averages the raw volts and the known lengths from the
//! reference (a transducer per leg on IIO, or the operator's measurements)
//! over 0.2 s. After a sweep each leg not yet accepted is fitted
//! ([`crate::calibration::Calibrator`]); the sweep is repeated for the legs
//! whose residual is over tolerance, up to `max_repeats`. The Hall
//! calibration is carried over from the previous file. The new file is
//! written atomically, the previous kept as `.prev`.
//!
//! The moves run in `Active` under the supervisor (range, rate, stuck, force,
//! following error against the set point, soft end stops): any trip stops the
//! platform and aborts the calibration, writing nothing.

use std::sync::mpsc::{Receiver, channel};
use std::time::SystemTime;

use afc::Calibration;
use hal_traits::{LEGS, Rig};
use rig_config::RigConfig;

use crate::calibration::{CalibrationRecord, Calibrator, LineFit, rfc3339_utc, sweep_targets};
use crate::calibration_check::sensing_settings;
use crate::procedure::{
    Abort, AbortCause, Mover, Procedure, ProcedureError, ReferenceError, Safeguards, activate,
    end_procedure,
};
use crate::supervisor::Supervisor;

/// Averaging window at each position, s.
const AVERAGE_S: f64 = 0.2;

/// Known leg lengths at a position.
pub trait ReferenceLengths {
    /// Start measuring position `k` (of `n`): for a person, the prompt.
    fn begin(&mut self, k: usize, n: usize, setpoint_m: f64);
    /// Poll once per period; `Some` when the six lengths are available. A
    /// transducer answers at once; a person when they have typed them.
    fn poll(&mut self) -> Result<Option<[f64; LEGS]>, ReferenceError>;
}

/// The operator types six lengths in millimetres (a reader thread, so the
/// loop keeps holding the platform while they measure).
pub struct PromptReference {
    rx: Receiver<String>,
}

impl Default for PromptReference {
    fn default() -> Self {
        let (tx, rx) = channel();
        std::thread::spawn(move || {
            let stdin = std::io::stdin();
            let mut line = String::new();
            while stdin.read_line(&mut line).map(|n| n > 0).unwrap_or(false) {
                if tx.send(std::mem::take(&mut line)).is_err() {
                    break;
                }
            }
        });
        PromptReference { rx }
    }
}

impl ReferenceLengths for PromptReference {
    fn begin(&mut self, k: usize, n: usize, setpoint_m: f64) {
        eprintln!(
            "afc-rig calibrate: position {}/{} (set point {:.1} mm): measure the six legs joint to joint and type them in mm, separated by spaces:",
            k + 1,
            n,
            setpoint_m * 1e3
        );
    }
    fn poll(&mut self) -> Result<Option<[f64; LEGS]>, ReferenceError> {
        match self.rx.try_recv() {
            Ok(line) => {
                let v: Vec<f64> = line
                    .split_whitespace()
                    .filter_map(|t| t.parse().ok())
                    .collect();
                if v.len() != LEGS || !v.iter().all(|x| x.is_finite()) {
                    eprintln!(
                        "afc-rig calibrate: expected six numbers (mm), got {:?}; again:",
                        line.trim()
                    );
                    return Ok(None);
                }
                let mut out = [0.0; LEGS];
                for (o, x) in out.iter_mut().zip(v) {
                    *o = x * 1e-3;
                }
                Ok(Some(out))
            }
            Err(std::sync::mpsc::TryRecvError::Empty) => Ok(None),
            Err(std::sync::mpsc::TryRecvError::Disconnected) => Err(ReferenceError::InputClosed),
        }
    }
}

/// The calibration mover's result for one sweep: per leg the averaged raw
/// volts and known lengths at each position.
type Sweep = ([Vec<f64>; LEGS], [Vec<f64>; LEGS]);

impl<R: Rig> Mover<'_, R> {
    /// Average raw volts and known lengths at the current position.
    fn sample(
        &mut self,
        reference: &mut dyn ReferenceLengths,
        k: usize,
        n: usize,
    ) -> Result<([f64; LEGS], [f64; LEGS]), Abort> {
        reference.begin(k, n, self.setpoint[0]);
        let periods = (AVERAGE_S / self.period_s).ceil().max(1.0) as u64;
        let mut sum_v = [0.0; LEGS];
        let mut sum_y = [0.0; LEGS];
        let mut got = 0u64;
        let mut waited = 0u64;
        while got < periods {
            self.period()?;
            if let Some(y) = reference.poll()? {
                for i in 0..LEGS {
                    sum_v[i] += self.reading.raw.lvdt_v[i];
                    sum_y[i] += y[i];
                }
                got += 1;
            }
            waited += 1;
            if waited > (3600.0 / self.period_s) as u64 {
                return Err(AbortCause::ReferenceTimeout.into());
            }
        }
        let n = got as f64;
        Ok((sum_v.map(|s| s / n), sum_y.map(|s| s / n)))
    }
}

/// The moves: all legs to mid-stroke first, slowly; then sweeps over the
/// targets, repeated for the legs over tolerance; back to mid-stroke. Returns
/// the six accepted fits.
fn sweep<R: Rig>(
    m: &mut Mover<'_, R>,
    cfg: &RigConfig,
    calibrator: &mut Calibrator,
    reference: &mut dyn ReferenceLengths,
    log: &mut dyn FnMut(&str),
) -> Result<[LineFit; LEGS], Abort> {
    let c = &cfg.calibration;
    let targets = sweep_targets(
        cfg.supervisor.leg_length_range_m,
        c.stroke_margin_m,
        c.points,
    );
    let mid = 0.5 * (cfg.supervisor.leg_length_range_m[0] + cfg.supervisor.leg_length_range_m[1]);
    m.move_to(mid, c.move_speed_m_per_s, c.settle_s)?;
    let fits = loop {
        let mut sweep: Sweep = Default::default();
        for (k, &t) in targets.iter().enumerate() {
            m.move_to(t, c.move_speed_m_per_s, c.settle_s)?;
            let (v, y) = m.sample(reference, k, targets.len())?;
            for leg in 0..LEGS {
                sweep.0[leg].push(v[leg]);
                sweep.1[leg].push(y[leg]);
            }
        }
        let pending = calibrator.pending();
        match calibrator.record_sweep(&sweep.0, &sweep.1) {
            Ok(Some(fits)) => {
                log(&format!(
                    "sweep {}: all legs within tolerance",
                    calibrator.sweeps()
                ));
                break fits;
            }
            Ok(None) => log(&format!(
                "sweep {}: legs {:?} over tolerance, repeating (were pending: {:?})",
                calibrator.sweeps(),
                calibrator
                    .pending()
                    .iter()
                    .map(|l| l + 1)
                    .collect::<Vec<_>>(),
                pending.iter().map(|l| l + 1).collect::<Vec<_>>()
            )),
            Err(e) => return Err(AbortCause::Fit(e).into()),
        }
    };
    m.move_to(mid, c.move_speed_m_per_s, 0.0)?;
    Ok(fits)
}

/// Run the calibration on `rig` with the previous calibration `cal0` (checked
/// first, against the rest pose `rest` too); return the new record (not yet
/// written).
pub fn calibrate_on<R: Rig>(
    cfg: &RigConfig,
    rig: R,
    cal0: &Calibration,
    nominal: &afc::NominalActuator,
    checks: Safeguards<'_>,
    reference: &mut dyn ReferenceLengths,
    log: &mut dyn FnMut(&str),
) -> Result<CalibrationRecord, ProcedureError> {
    let period_s = rig.period_s();
    let c = &cfg.calibration;
    let mut sup = Supervisor::new(cfg.supervisor.clone(), period_s);
    crate::needs::check(rig.capabilities(), cfg, None)?;
    let settings = sensing_settings(cal0);
    let (active, r) = activate(cfg, rig, cal0, &settings, checks.rest)?;
    let mut m = Mover::new(active, nominal, settings, &mut sup, r, checks.stop);
    let mut calibrator = Calibrator::new(c.tolerance_rms_m, c.max_repeats);
    let result = m
        .wiring_test(checks.wiring)
        .map_err(Abort::Trip)
        .and_then(|()| sweep(&mut m, cfg, &mut calibrator, reference, log));
    let fits = end_procedure(m.active, result, Procedure::Calibration)?;
    Ok(CalibrationRecord {
        created_utc: rfc3339_utc(SystemTime::now()),
        source: "afc-rig calibrate".into(),
        gain_m_per_v: fits.map(|f| f.gain),
        offset_m: fits.map(|f| f.offset),
        residual_rms_m: fits.map(|f| f.residual_rms),
        force_n_per_a: cal0.hall.force_n_per_a,
        offset_a: cal0.hall.offset_a,
        valve: cal0.valve,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::polarity::Wiring;
    use crate::supervisor::FaultReason;
    use hal_sim::mock_rig::MockRig;
    use hal_traits::ValveCommand;
    use std::path::Path;
    use std::sync::atomic::AtomicBool;
    use stewart_kin::PlatformConfig;

    /// Known lengths that never change (the mock's legs do not move).
    struct Fixed;
    impl ReferenceLengths for Fixed {
        fn begin(&mut self, _k: usize, _n: usize, _setpoint_m: f64) {}
        fn poll(&mut self) -> Result<Option<[f64; LEGS]>, ReferenceError> {
            Ok(Some([1.3; LEGS]))
        }
    }

    /// A rig whose legs never move trips the supervisor during the first
    /// move: the report gives that trip as the one reason, not an operator
    /// stop nobody asked for, and the outputs end safe.
    #[test]
    fn an_aborted_calibration_reports_the_trip_alone() {
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs");
        let mut cfg = RigConfig::load(&Path::new(dir).join("rig.toml")).unwrap();
        // The mock has no supply transducers.
        cfg.supply_pressure = None;
        cfg.supervisor.supply_range_pa = None;
        let platform = PlatformConfig::load(Path::new(dir).join("geometry.toml")).unwrap();
        let hydraulics =
            hydraulic_model::load_params(Path::new(dir).join("hydraulics.toml")).unwrap();
        let nominal =
            afc::NominalActuator::new(hydraulics, platform.geometry.stroke().min_length_m);
        let rig = MockRig::default();
        let log = rig.log();
        // 0 V on every LVDT: mid-stroke through the nominal calibration.
        let err = calibrate_on(
            &cfg,
            rig,
            &Calibration::nominal(),
            &nominal,
            Safeguards {
                rest: None,
                wiring: Wiring::Test,
                stop: &AtomicBool::new(false),
            },
            &mut Fixed,
            &mut |_| {},
        )
        .unwrap_err();
        let ProcedureError::Tripped {
            procedure: Procedure::Calibration,
            reason,
        } = err
        else {
            panic!("not a trip: {err}");
        };
        assert!(
            matches!(
                reason,
                FaultReason::Stuck { .. } | FaultReason::FollowingError { .. }
            ),
            "{reason}"
        );
        let err = err.to_string();
        assert!(
            err.starts_with("calibration aborted, platform stopped: "),
            "{err}"
        );
        assert!(!err.contains("operator"), "{err}");
        let l = log.lock().unwrap();
        assert!(!l.enabled);
        assert_eq!(l.last_valves, ValveCommand::NULL);
    }
}
