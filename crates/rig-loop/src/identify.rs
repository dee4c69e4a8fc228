//! `afc-rig identify`: each leg's valve flow gain measured on the rig, under
//! the supervisor, and written into the calibration file's `[valve]` section.
//!
//! The procedure is the controller crate's own ([`afc::ValveIdRun`]: short
//! open-loop voltage steps `+a, 0, -a, 0` at rest, a speed fit per leg and
//! direction, one period at a time), the step `cargo xtask tune identify`
//! drives in process on the simulated plant ([`afc::valve_id::identify`]). Here it runs on the rig's `Active` state: the platform is
//! first brought to mid-stroke by the calibration's mover (a P law on the
//! current calibration, ramped), then every period of the steps reads the
//! sensors once, runs the supervisor's checks on that reading (ranges,
//! rates, soft end stops, force, pressures, stuck) and hands the same
//! reading's lengths and forces to the per-period procedure
//! ([`afc::ValveIdRun`]), whose answer is the period's command. A trip ends the procedure with
//! the platform stopped and nothing written; so does the procedure's own
//! excursion limit or a leg that does not move. The platform is brought back
//! to mid-stroke and switched off before the file is written. Figures and the
//! derivation: `docs/controller.md`, "Valve identification"; the rig steps:
//! `docs/rig.md`.

use std::time::SystemTime;

use afc::valve_id::{IdStep, ValveIdRun, ValveIdSettings, ValveIdentification};
use afc::{Calibration, NominalActuator};
use hal_traits::{LEGS, Rig};
use rig_config::RigConfig;

use crate::calibration::{CalibrationRecord, rfc3339_utc};
use crate::calibration_check::sensing_settings;
use crate::procedure::{
    Abort, AbortCause, Mover, Procedure, ProcedureError, Safeguards, activate, end_procedure,
};
use crate::supervisor::Supervisor;

/// Run the identification on `rig` with the current calibration `cal` (its
/// LVDT and Hall fits turn the readings into lengths and forces) and the
/// controller's datasheet leg; return the new record (not yet written), the
/// calibration's fits carried over and `[valve]` replaced.
pub fn identify_on<R: Rig>(
    cfg: &RigConfig,
    rig: R,
    cal: &Calibration,
    datasheet: &NominalActuator,
    settings: &ValveIdSettings,
    checks: Safeguards<'_>,
    log: &mut dyn FnMut(&str),
) -> Result<(CalibrationRecord, ValveIdentification), ProcedureError> {
    let period_s = rig.period_s();
    let mut sup = Supervisor::new(cfg.supervisor.clone(), period_s);
    crate::needs::check(rig.capabilities(), cfg, None)?;
    let sensing = sensing_settings(cal);
    let (active, r) = activate(cfg, rig, cal, &sensing, checks.rest)?;
    let mut m = Mover::new(active, datasheet, sensing, &mut sup, r, checks.stop);
    let result = m
        .wiring_test(checks.wiring)
        .map_err(Abort::Trip)
        .and_then(|()| steps(&mut m, cfg, datasheet, settings, log));
    let id = end_procedure(m.active, result, Procedure::Identification)?;
    let rec = CalibrationRecord {
        created_utc: rfc3339_utc(SystemTime::now()),
        source: "afc-rig identify".into(),
        gain_m_per_v: cal.lvdt.gain_m_per_v,
        offset_m: cal.lvdt.offset_m,
        residual_rms_m: cal.lvdt_residual_rms_m,
        force_n_per_a: cal.hall.force_n_per_a,
        offset_a: cal.hall.offset_a,
        valve: Some(id),
    };
    Ok((rec, id))
}

/// Mid-stroke, the steps under the supervisor, back to mid-stroke.
fn steps<R: Rig>(
    m: &mut Mover<'_, R>,
    cfg: &RigConfig,
    datasheet: &NominalActuator,
    settings: &ValveIdSettings,
    log: &mut dyn FnMut(&str),
) -> Result<ValveIdentification, Abort> {
    let c = &cfg.calibration;
    let [lo, hi] = cfg.supervisor.leg_length_range_m;
    let mid = 0.5 * (lo + hi);
    log(&format!("moving to mid-stroke ({mid:.3} m)"));
    m.move_to(mid, c.move_speed_m_per_s, c.settle_s)?;
    log(&format!(
        "valve steps of {:?} V, {} s each, from t = {:.2} s",
        settings.amplitudes_v, settings.step_s, m.reading.tick.t_s
    ));
    let mut run = ValveIdRun::new(datasheet, settings, m.period_s).map_err(AbortCause::from)?;
    let id = loop {
        // Nothing tracked: the steps are open loop.
        m.read_supervised(None)?;
        let r = &m.reading;
        match run
            .step(&r.leg_length_m, &r.leg_force_n)
            .map_err(AbortCause::from)?
        {
            IdStep::Command(c) => m.write_and_wait(*c.volts())?,
            IdStep::Done(id) => break id,
        }
    };
    // The mover's set point is where the steps left the legs, so the way
    // back starts without a jump.
    m.setpoint = m.reading.leg_length_m;
    m.velocity = [0.0; LEGS];
    log(&format!(
        "back to mid-stroke from t = {:.2} s",
        m.reading.tick.t_s
    ));
    m.move_to(mid, c.move_speed_m_per_s, 0.0)?;
    Ok(id)
}
