//! The one control loop, written only against `hal_traits::Rig`: read sensors,
//! calibrate, estimate, control, write valves, wait for the next period. The
//! simulated plant (`hal-sim`) and the rig (`hal-linux`) drive this same loop.

use hal_traits::{ChannelKind, HalError, LEGS, Rig, Tick, ValveCommand, check_finite};
use stewart_kin::Vector6;

use crate::calibration::HallCalibration;
use crate::controllers::Controller;
use crate::estimator::StateEstimator;
use crate::settings::ForceSource;
use crate::trajectory::ReferenceGenerator;
use crate::types::{ControlError, ControlOutput, Estimate, ReferenceSample};
use hal_traits::LvdtCalibration;

/// One period, as the observer sees it.
#[derive(Debug, Clone, Copy)]
pub struct Record<'a> {
    /// The period's tick (index, time).
    pub tick: Tick,
    /// Raw LVDT readings, V.
    pub lvdt_v: &'a [f64; LEGS],
    /// Raw Hall readings, A.
    pub hall_a: &'a [f64; LEGS],
    /// The estimate.
    pub estimate: &'a Estimate,
    /// The reference.
    pub reference: &'a ReferenceSample,
    /// The controller's output (what was written to the valves).
    pub output: &'a ControlOutput,
}

/// Sees every period. Called in the loop: implementations must not block;
/// the simulation's logger writes into storage reserved before the run.
pub trait Observer {
    /// One period has been computed and its command written.
    fn observe(&mut self, record: &Record<'_>);
}

/// An observer that does nothing.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoObserver;

impl Observer for NoObserver {
    fn observe(&mut self, _record: &Record<'_>) {}
}

/// What the loop needs besides the rig, the controller and the reference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopSettings {
    /// LVDT calibration `y = a x + b`.
    pub lvdt: LvdtCalibration,
    /// Hall calibration `F = k (i - i0)`.
    pub hall: HallCalibration,
    /// Where the leg force comes from.
    pub force_source: ForceSource,
    /// Cylinder areas `(A1, A2)`, m^2, for the pressure force source.
    pub areas_m2: (f64, f64),
    /// Number of control periods to run.
    pub periods: u64,
}

/// Why the loop stopped early. Before returning any of these, the loop wrote
/// null commands and switched the valve enable off (as far as the rig let it).
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum LoopError {
    /// The rig failed (a channel, the clock).
    #[error("at period {period}: {error}")]
    Hal {
        /// Period index.
        period: u64,
        /// The rig's error.
        error: HalError,
    },
    /// The estimate, the reference or the controller failed.
    #[error("at t = {t_s:.3} s: {error}")]
    Control {
        /// Time, s.
        t_s: f64,
        /// What failed.
        error: ControlError,
    },
}

/// What a finished run reports.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LoopSummary {
    /// Periods run.
    pub periods: u64,
    /// Periods the time base reported as missed.
    pub missed_periods: u64,
    /// Largest wake-up lateness, s.
    pub max_late_s: f64,
}

fn safe_stop<R: Rig + ?Sized>(rig: &mut R) {
    // Best effort: the error that stopped the loop is the one to report.
    let _ = rig.write_valves(&ValveCommand::NULL);
    let _ = rig.set_valve_enable(false);
}

/// Run the control loop for `settings.periods` periods.
///
/// Per period: read the six LVDT and six force channels, apply the
/// calibration, estimate (forward kinematics and velocity filter), sample the
/// reference, run the controller, write the valves, tell the observer, wait
/// for the next period. Nothing here allocates. On any error the valves are
/// nulled and disabled before the error is returned; at the end too.
pub fn run<R, C, O>(
    rig: &mut R,
    controller: &mut C,
    estimator: &mut StateEstimator,
    reference: &mut ReferenceGenerator,
    settings: &LoopSettings,
    observer: &mut O,
) -> Result<LoopSummary, LoopError>
where
    R: Rig + ?Sized,
    C: Controller + ?Sized,
    O: Observer + ?Sized,
{
    let result = run_inner(rig, controller, estimator, reference, settings, observer);
    safe_stop(rig);
    result
}

fn run_inner<R, C, O>(
    rig: &mut R,
    controller: &mut C,
    estimator: &mut StateEstimator,
    reference: &mut ReferenceGenerator,
    settings: &LoopSettings,
    observer: &mut O,
) -> Result<LoopSummary, LoopError>
where
    R: Rig + ?Sized,
    C: Controller + ?Sized,
    O: Observer + ?Sized,
{
    let hal = |period: u64| move |error: HalError| LoopError::Hal { period, error };
    rig.write_valves(&ValveCommand::NULL).map_err(hal(0))?;
    rig.set_valve_enable(true).map_err(hal(0))?;
    controller.reset();

    let mut summary = LoopSummary::default();
    let mut tick = Tick::default();
    let mut lvdt_v = [0.0; LEGS];
    let mut hall_a = [0.0; LEGS];
    let mut legs = [0.0; LEGS];
    let mut force = [0.0; LEGS];
    let mut pressures = [(0.0, 0.0); LEGS];
    let mut estimate = Estimate::default();
    let mut sample = ReferenceSample::default();
    let mut output = ControlOutput::default();

    for period in 0..settings.periods {
        // Read.
        rig.read_lvdt_v(&mut lvdt_v).map_err(hal(period))?;
        check_finite(ChannelKind::Lvdt, &lvdt_v).map_err(hal(period))?;
        rig.read_hall_a(&mut hall_a).map_err(hal(period))?;
        check_finite(ChannelKind::Hall, &hall_a).map_err(hal(period))?;
        let use_pressures = settings.force_source == ForceSource::Pressure;
        if use_pressures {
            rig.read_chamber_pressures_pa(&mut pressures)
                .map_err(hal(period))?;
        }

        // Calibrate.
        settings.lvdt.apply(&lvdt_v, &mut legs);
        if use_pressures {
            let (a1, a2) = settings.areas_m2;
            for (f, (p1, p2)) in force.iter_mut().zip(pressures.iter()) {
                *f = a1 * p1 - a2 * p2;
            }
        } else {
            settings.hall.apply(&hall_a, &mut force);
        }

        // Estimate, reference, control.
        let t_s = tick.t_s;
        let ctl = |error: ControlError| LoopError::Control { t_s, error };
        estimator
            .update(
                &Vector6::from(legs),
                &Vector6::from(force),
                use_pressures.then_some(pressures),
                &mut estimate,
            )
            .map_err(ctl)?;
        reference.sample(t_s, &mut sample).map_err(ctl)?;
        controller
            .step(&estimate, &sample, &mut output)
            .map_err(ctl)?;

        // Write, log, wait.
        rig.write_valves(&output.command).map_err(hal(period))?;
        rig.heartbeat().map_err(hal(period))?;
        observer.observe(&Record {
            tick,
            lvdt_v: &lvdt_v,
            hall_a: &hall_a,
            estimate: &estimate,
            reference: &sample,
            output: &output,
        });
        summary.periods = period + 1;
        tick = rig.wait_next_period().map_err(hal(period))?;
        summary.missed_periods += u64::from(tick.missed);
        summary.max_late_s = summary.max_late_s.max(tick.late_s);
    }
    Ok(summary)
}
