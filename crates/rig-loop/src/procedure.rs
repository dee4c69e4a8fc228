//! What the procedures that move the platform share (`afc-rig calibrate`,
//! `afc-rig identify`): the way into `Active` with the calibration in use
//! checked against the live legs first, a position mover that runs each
//! period read, supervised and written (the polarity and identity test
//! included), the way out (`Inactive` on success, the platform stopped on a
//! trip or any other abort) and one error type that says which of these
//! stopped the procedure.
//!
//! Each period of a procedure is one [`afc::Reading`], checked by the
//! supervisor before anything is written; the operator's stop request
//! ([`Safeguards::stop`]) aborts with the platform held. The
//! procedures' own steps ([`crate::polarity::PulseTest`],
//! [`afc::ValveIdRun`]) see that reading and answer the period's command.

use std::sync::atomic::{AtomicBool, Ordering};

use afc::{Calibration, LoopSettings, Reading, ValveIdError};
use hal_traits::{HalError, LEGS, Rig, ValveCommand};
use rig_config::RigConfig;

use crate::calibration::CalibrationFailed;
use crate::calibration_check::{CalibrationRefused, RestLengths, check_against_readings};
use crate::needs::MissingChannel;
use crate::polarity::{PulseTest, Step, Wiring};
use crate::states::{Active, Configured};
use crate::supervisor::{Demand, FaultReason, Supervisor};

/// Proportional gain of the calibration mover, V per m of leg error. The
/// platform rocks on its oil columns at about 12 Hz near mid-stroke, nearly
/// undamped with the spools at null; against the simulated plant on the
/// shipped settings the mover goes unstable between 60 and 80 V/m (100 V/m,
/// the old value, diverged 12.7 s into the up-sweep). 30 V/m keeps a gain
/// margin of 2 or more; the feed-forward carries the motion. See
/// `docs/rig.md`, "Calibration".
const KP_V_PER_M: f64 = 30.0;
/// Set-point acceleration and braking, m/s^2: a ramp that starts and stops
/// with a velocity step kicks the rocking mode (1 mm of ringing at each stop
/// without it, 0.2 mm with it).
const ACCEL_M_PER_S2: f64 = 0.5;
/// Largest valve command the mover uses, V.
const U_MAX_V: f64 = 5.0;

/// A procedure that moves the platform.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Procedure {
    /// `afc-rig calibrate`.
    Calibration,
    /// `afc-rig identify`.
    Identification,
}

impl core::fmt::Display for Procedure {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Procedure::Calibration => "calibration",
            Procedure::Identification => "identification",
        })
    }
}

/// Why a procedure gave no result. Before any motion (the first four) the
/// valves were never enabled; after, the platform was stopped.
#[derive(Debug, thiserror::Error)]
pub enum ProcedureError {
    /// The rig lacks a transducer the configuration needs.
    #[error(transparent)]
    MissingChannel(#[from] MissingChannel),
    /// The outputs could not be made safe at the start.
    #[error("making the outputs safe: {0}")]
    Outputs(HalError),
    /// A sensor or the clock failed before any motion.
    #[error("before any motion: {0}")]
    Sensing(HalError),
    /// The calibration in use does not fit the live legs (or the rest pose).
    #[error("{0} (the previous calibration is too far off to move the legs with it)")]
    PreviousCalibration(CalibrationRefused),
    /// A state change refused: the fault it latched.
    #[error("{0}")]
    Lifecycle(FaultReason),
    /// The supervisor tripped (or a channel failed) while moving.
    #[error("{procedure} aborted, platform stopped: {reason}")]
    Tripped {
        /// The procedure.
        procedure: Procedure,
        /// The trip, as latched.
        reason: FaultReason,
    },
    /// The procedure itself stopped while moving.
    #[error("{procedure} aborted, platform stopped: {cause}")]
    Aborted {
        /// The procedure.
        procedure: Procedure,
        /// Why.
        cause: AbortCause,
    },
}

/// Why a procedure stopped itself, with the platform moving.
#[derive(Debug, thiserror::Error)]
pub enum AbortCause {
    /// The calibration reference failed.
    #[error(transparent)]
    Reference(#[from] ReferenceError),
    /// Nobody gave the reference lengths.
    #[error("no reference measurement within an hour")]
    ReferenceTimeout,
    /// Legs stayed over tolerance after the last sweep allowed.
    #[error(transparent)]
    Fit(#[from] CalibrationFailed),
    /// The valve identification's own stop (excursion, a leg that did not
    /// move, settings).
    #[error(transparent)]
    Identification(#[from] ValveIdError),
}

/// Why the known leg lengths of a calibration position are not available.
#[derive(Debug, thiserror::Error)]
pub enum ReferenceError {
    /// The operator's input ended.
    #[error("standard input closed before the measurements were typed")]
    InputClosed,
    /// A reference transducer failed.
    #[error("reference transducer: {0}")]
    Transducer(HalError),
}

/// Why the moves stopped: a supervisor trip (or a failed channel), or the
/// procedure's own cause. The one reason the report gives.
#[derive(Debug)]
pub(crate) enum Abort {
    /// A supervisor trip or a failed channel.
    Trip(FaultReason),
    /// The procedure's own stop.
    Own(AbortCause),
}

impl From<FaultReason> for Abort {
    fn from(r: FaultReason) -> Self {
        Abort::Trip(r)
    }
}

impl From<AbortCause> for Abort {
    fn from(c: AbortCause) -> Self {
        Abort::Own(c)
    }
}

impl From<ReferenceError> for Abort {
    fn from(e: ReferenceError) -> Self {
        Abort::Own(e.into())
    }
}

/// What guards a procedure that moves the platform besides the supervisor:
/// the legs at rest checked against the rest pose (when the rig has one)
/// and its wiring tested before the moves, and the operator's stop request
/// read every period.
#[derive(Debug, Clone, Copy)]
pub struct Safeguards<'a> {
    /// The rest pose's leg lengths, if `rig.toml` gives one.
    pub rest: Option<&'a RestLengths>,
    /// Whether the polarity and identity test runs.
    pub wiring: Wiring,
    /// Set by a signal (systemd's stop, Ctrl-C): the procedure aborts with
    /// the platform held and nothing written.
    pub stop: &'a AtomicBool,
}

/// The procedures' position mover: a P law per leg on a ramped set point,
/// under the supervisor.
pub(crate) struct Mover<'a, R: Rig> {
    pub(crate) active: Active<R>,
    nominal: &'a afc::NominalActuator,
    pub(crate) velocity: [f64; LEGS],
    pub(crate) settings: LoopSettings,
    pub(crate) sup: &'a mut Supervisor,
    /// The period's reading (its tick: missed periods and lateness for the
    /// supervisor).
    pub(crate) reading: Reading,
    pub(crate) setpoint: [f64; LEGS],
    pub(crate) period_s: f64,
    /// The operator's stop request.
    stop: &'a AtomicBool,
}

impl<'a, R: Rig> Mover<'a, R> {
    /// A mover at rest on the legs of `reading` (its tick reset), stopped
    /// by `stop`.
    pub(crate) fn new(
        active: Active<R>,
        nominal: &'a afc::NominalActuator,
        settings: LoopSettings,
        sup: &'a mut Supervisor,
        mut reading: Reading,
        stop: &'a AtomicBool,
    ) -> Self {
        let setpoint = reading.leg_length_m;
        reading.tick = hal_traits::Tick::default();
        let period_s = active.period_s();
        Mover {
            stop,
            active,
            nominal,
            velocity: [0.0; LEGS],
            settings,
            sup,
            reading,
            setpoint,
            period_s,
        }
    }
}

impl<R: Rig> Mover<'_, R> {
    /// The polarity and identity test when `wiring` asks for it.
    pub(crate) fn wiring_test(&mut self, wiring: Wiring) -> Result<(), FaultReason> {
        match wiring {
            Wiring::Test => self.pulse_test(),
            Wiring::ByConstruction => Ok(()),
        }
    }

    /// The polarity and identity test ([`crate::polarity`]) on the valves
    /// just enabled, each period read and supervised; the set point then
    /// where the legs are.
    pub(crate) fn pulse_test(&mut self) -> Result<(), FaultReason> {
        let mut test = PulseTest::new(self.period_s, self.sup.limits().lvdt_noise_rms_m);
        loop {
            self.read_supervised(None)?;
            match test
                .step(&self.reading.leg_length_m)
                .map_err(FaultReason::Polarity)?
            {
                Step::Done(_) => {
                    self.setpoint = self.reading.leg_length_m;
                    return Ok(());
                }
                Step::Command(c) => self.write_and_wait(c)?,
            }
        }
    }

    /// The start of a period: an operator stop request, the reading, the
    /// supervisor's check against `desired` (the set point, if any).
    pub(crate) fn read_supervised(
        &mut self,
        desired: Option<[f64; LEGS]>,
    ) -> Result<(), FaultReason> {
        // A signal (systemd stop, Ctrl-C) aborts the procedure: the trip
        // holds the platform and nothing is written.
        if self.stop.load(Ordering::Relaxed) {
            return Err(FaultReason::Operator);
        }
        let r = &mut self.reading;
        if let Err(e) = r.read(&mut self.active.sensors(), &self.settings)
            && let Some(reason) = FaultReason::from_read(r, e)
        {
            return Err(reason);
        }
        let demand = Demand {
            desired_length_m: desired,
            last_command_v: *self.active.last_command().volts(),
            ramp_from_measured: false,
        };
        self.sup.check(r, &demand)
    }

    /// The end of a period: write `volts` to the valves, wait for the next.
    pub(crate) fn write_and_wait(&mut self, volts: [f64; LEGS]) -> Result<(), FaultReason> {
        let cmd = ValveCommand::new(volts).map_err(FaultReason::Hardware)?;
        self.active
            .write_valves(&cmd)
            .map_err(FaultReason::Hardware)?;
        self.reading.tick = self
            .active
            .wait_next_period()
            .map_err(FaultReason::Hardware)?;
        Ok(())
    }

    /// One period: read, supervise, P law toward the set point, write, wait.
    pub(crate) fn period(&mut self) -> Result<(), FaultReason> {
        self.read_supervised(Some(self.setpoint))?;
        let legs = self.reading.leg_length_m;
        let mut u = [0.0; LEGS];
        for (i, u) in u.iter_mut().enumerate() {
            // Flow the set point's motion needs (nominal valve model, unloaded
            // leg: feeding the measured force in here closes a force path
            // that rings), plus P.
            let ff = self
                .nominal
                .velocity_feedforward_v(legs[i], self.velocity[i], 0.0);
            let ff = if ff.is_finite() { ff } else { 0.0 };
            *u = (ff + KP_V_PER_M * (self.setpoint[i] - legs[i])).clamp(-U_MAX_V, U_MAX_V);
        }
        self.write_and_wait(u)
    }

    /// Ramp the set point to `target` at `speed` (accelerating and braking
    /// at [`ACCEL_M_PER_S2`]: no velocity step), then hold `settle_s`.
    pub(crate) fn move_to(
        &mut self,
        target: f64,
        speed: f64,
        settle_s: f64,
    ) -> Result<(), FaultReason> {
        let dt = self.period_s;
        loop {
            let mut done = true;
            for (sp, v) in self.setpoint.iter_mut().zip(self.velocity.iter_mut()) {
                let d = target - *sp;
                // Fastest speed that can still brake to rest at the target.
                let brake = (2.0 * ACCEL_M_PER_S2 * d.abs()).sqrt();
                let speed_now = speed.min(brake).min(v.abs() + ACCEL_M_PER_S2 * dt);
                if d.abs() <= speed_now * dt || d.abs() < 1e-9 {
                    *sp = target;
                    *v = 0.0;
                } else {
                    *v = speed_now * d.signum();
                    *sp += *v * dt;
                    done = false;
                }
            }
            self.period()?;
            if done {
                break;
            }
        }
        for _ in 0..(settle_s / self.period_s).ceil() as u64 {
            self.period()?;
        }
        Ok(())
    }
}

/// `Configured -> Calibrating -> Inactive` (the calibration in use checked
/// against the rig and the live legs, the rest pose `rest` included, 0.2 s of
/// readings) `-> Active`; returns the last reading.
pub(crate) fn activate<R: Rig>(
    cfg: &RigConfig,
    rig: R,
    cal0: &Calibration,
    settings: &LoopSettings,
    rest: Option<&RestLengths>,
) -> Result<(Active<R>, Reading), ProcedureError> {
    use ProcedureError::{Lifecycle, Sensing};
    let period_s = rig.period_s();
    let configured = Configured::new(rig).map_err(|(_, e)| ProcedureError::Outputs(e))?;
    let mut calibrating = configured
        .start_calibration()
        .map_err(|f| Lifecycle(f.reason()))?;
    let mut r = Reading::default();
    r.read(&mut calibrating.sensors(), settings)
        .map_err(Sensing)?;
    check_against_readings(cfg, cal0, &r, rest).map_err(ProcedureError::PreviousCalibration)?;
    let mut inactive = calibrating.accept().map_err(|f| Lifecycle(f.reason()))?;
    for _ in 0..(0.2 / period_s).ceil() as u64 {
        r.read(&mut inactive.sensors(), settings).map_err(Sensing)?;
        inactive.wait_next_period().map_err(Sensing)?;
    }
    let active = inactive.activate().map_err(|f| Lifecycle(f.reason()))?;
    Ok((active, r))
}

/// The end of `procedure`: `Active -> Inactive` when it succeeded; otherwise
/// the platform stopped, a trip's own reason latched and reported, the
/// procedure's own cause latched as a software fault and reported.
pub(crate) fn end_procedure<R: Rig, T>(
    active: Active<R>,
    result: Result<T, Abort>,
    procedure: Procedure,
) -> Result<T, ProcedureError> {
    match result {
        Ok(t) => {
            active
                .deactivate()
                .map_err(|f| ProcedureError::Lifecycle(f.reason()))?;
            Ok(t)
        }
        Err(Abort::Trip(r)) => {
            let f = active.trip(r);
            Err(ProcedureError::Tripped {
                procedure,
                reason: f.reason(),
            })
        }
        Err(Abort::Own(cause)) => {
            let _ = active.trip(FaultReason::Software(match procedure {
                Procedure::Calibration => "calibration aborted",
                Procedure::Identification => "identification aborted",
            }));
            Err(ProcedureError::Aborted { procedure, cause })
        }
    }
}
