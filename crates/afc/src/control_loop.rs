//! The one control loop, written only against `hal_traits` traits: read
//! sensors, calibrate, estimate, control, write valves, wait for the next
//! period.
//!
//! The work of one period is [`ControlLoop`], in two halves:
//!
//! - [`ControlLoop::sense`] (any [`LegSensors`]): read the period's
//!   [`Reading`] once, in one call (the six LVDT and six Hall channels, the
//!   pressure transducers the rig has, into one [`SensorFrame`]), apply the
//!   calibration, check once that every value is finite, estimate (forward
//!   kinematics and velocity filter);
//! - [`ControlLoop::act`] (a valve write, any
//!   `FnMut(&ValveCommand) -> Result<(), HalError>`): run the controller on
//!   the estimate and a reference sample, hand the command to the write.
//!
//! Between the two the driver picks the reference, and may look at what was
//! sensed before anything is written. [`run`] is the plain loop over them
//! that `cargo xtask sim` drives on the simulated plant (`hal-sim`); the rig
//! binary's supervised loop (`rig-loop`'s `runner`) calls the same two
//! methods each period, with its safety supervisor between them; the write
//! it gives `act` is its lifecycle's `Active::write_valves`, so `act` moves
//! a valve only while the rig is `Active`. Neither method allocates.

use hal_traits::{
    Capabilities, Channel, ChannelKind, FaultKind, HalError, LEGS, LegSensors, Rig, SensorFrame,
    Tick, ValveCommand,
};
use stewart_kin::Vector6;

use crate::calibration::HallCalibration;
use crate::controllers::Controller;
use crate::estimator::StateEstimator;
use crate::reference::Reference;
use crate::settings::ForceSource;
use crate::types::{ControlError, ControlOutput, Estimate, ReferenceSample};
use hal_traits::LvdtCalibration;

/// One period, as the observer sees it: borrows of the period's
/// [`Reading`], reference and output.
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
    /// Number of control periods to run ([`run`] only; [`ControlLoop`]
    /// ignores it).
    pub periods: u64,
}

/// Why the loop stopped early. Before returning any of these, [`run`] wrote
/// null commands and switched the valve enable off (as far as the rig let
/// it); [`ControlLoop`]'s methods leave that to their caller.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum LoopError {
    /// The rig failed (a channel, the clock), or a reading was not finite
    /// (`HalError::Read` with `FaultKind::NotFinite`, naming the channel).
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

/// One period's reading: every channel the rig has, read once in one call
/// ([`LegSensors::read`]), calibrated, checked for non-finite values once,
/// and (when every value is finite) the estimate. The one struct the
/// estimator, the rig's supervisor, the controller and the logs all see;
/// [`ControlLoop::sense`] fills it in place.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Reading {
    /// The period's tick (index, time, lateness, missed periods).
    pub tick: Tick,
    /// The raw readings, as the rig gave them: LVDT volts, Hall amperes,
    /// and the optional transducers the rig has.
    pub raw: SensorFrame,
    /// Calibrated leg lengths, m.
    pub leg_length_m: [f64; LEGS],
    /// Leg forces, N (Hall calibration, or `A1 p1 - A2 p2`).
    pub leg_force_n: [f64; LEGS],
    /// The state estimate (this period's when `fk_residual_m` is `Some`;
    /// otherwise the last good one).
    pub estimate: Estimate,
    /// This period's forward-kinematics residual, m, as the solver found it
    /// (`None`: not estimated this period).
    pub fk_residual_m: Option<f64>,
    /// The first channel whose reading (or calibrated value) is not finite,
    /// found once by [`Reading::find_non_finite`] (`None`: all finite).
    pub non_finite: Option<Channel>,
}

impl Reading {
    /// Read every channel the sensors have, in one call, calibrate, and
    /// look for non-finite values. A force taken from the chamber pressures
    /// on a rig without them is refused ([`FaultKind::Unsupported`]). The
    /// estimate is left as it was.
    ///
    /// Before the read, every channel is set to NaN: the LVDT and Hall
    /// channels, and each optional transducer the sensors have
    /// ([`LegSensors::capabilities`]) as `Some` of NaN (one they lack is
    /// `None`). So after a read that fails part-way, the channels read
    /// before the failed one hold this period's values and the others NaN,
    /// never the last period's; the calibrated values are computed from
    /// them all the same (NaN where the channel was not read). After a
    /// `NotFinite` error the whole period's readings are here.
    pub fn read<S: LegSensors + ?Sized>(
        &mut self,
        sensors: &mut S,
        settings: &LoopSettings,
    ) -> Result<(), HalError> {
        self.fk_residual_m = None;
        self.non_finite = None;
        self.raw = SensorFrame::unread(sensors.capabilities());
        let read = sensors.read(&mut self.raw);
        let calibrated = self.calibrate(settings);
        read.and(calibrated)?;
        match self.find_non_finite() {
            None => Ok(()),
            Some(channel) => Err(HalError::Read {
                channel,
                fault: FaultKind::NotFinite,
            }),
        }
    }

    /// The leg lengths and forces from the raw readings. A force from the
    /// chamber pressures of a frame without them is refused (the forces are
    /// then NaN).
    fn calibrate(&mut self, settings: &LoopSettings) -> Result<(), HalError> {
        settings
            .lvdt
            .apply(&self.raw.lvdt_v, &mut self.leg_length_m);
        match (settings.force_source, self.raw.chamber_pa) {
            (ForceSource::Pressure, Some(p)) => {
                let (a1, a2) = settings.areas_m2;
                for (f, (p1, p2)) in self.leg_force_n.iter_mut().zip(p.iter()) {
                    *f = a1 * p1 - a2 * p2;
                }
            }
            (ForceSource::Pressure, None) => {
                self.leg_force_n = [f64::NAN; LEGS];
                return Err(Capabilities::unsupported(ChannelKind::Pressure));
            }
            (ForceSource::Hall, _) => settings.hall.apply(&self.raw.hall_a, &mut self.leg_force_n),
        }
        Ok(())
    }

    /// The one non-finite check of a reading: the first raw channel that is
    /// NaN or infinite ([`SensorFrame::first_non_finite`]), else the first
    /// calibrated leg length (named as its LVDT channel) or leg force (named
    /// as its Hall channel) that is; stored in
    /// [`non_finite`](Self::non_finite) and returned.
    pub fn find_non_finite(&mut self) -> Option<Channel> {
        let bad = |x: &f64| !x.is_finite();
        let leg = |kind, i: Option<usize>| i.map(|i| Channel::leg(kind, i));
        // With every raw value finite, a value that is not is its calibration's.
        self.non_finite = self
            .raw
            .first_non_finite()
            .or_else(|| leg(ChannelKind::Lvdt, self.leg_length_m.iter().position(bad)))
            .or_else(|| leg(ChannelKind::Hall, self.leg_force_n.iter().position(bad)));
        self.non_finite
    }
}

/// The work of one control period, with the buffers it needs (reserved once,
/// reused every period: nothing here allocates).
///
/// Per period a driver calls [`sense`](Self::sense), picks a reference
/// sample, then [`act`](Self::act); it waits for the next period itself.
/// [`run`] is the simplest such driver.
#[derive(Debug, Clone, Default)]
pub struct ControlLoop {
    reading: Reading,
    output: ControlOutput,
}

impl ControlLoop {
    /// Fresh buffers (zero readings, default estimate and output).
    pub fn new() -> Self {
        Self::default()
    }

    /// What the last [`sense`](Self::sense) read and estimated. After an
    /// error the readings and calibrated values of that period are there
    /// (a supervisor can name the bad channel), NaN on the channels a read
    /// that failed part-way did not reach ([`Reading::read`]); the estimate
    /// is the last good one.
    pub fn reading(&self) -> &Reading {
        &self.reading
    }

    /// The controller's output of the last [`act`](Self::act) (after a
    /// failed write: the command that could not be written).
    pub fn output(&self) -> &ControlOutput {
        &self.output
    }

    /// [`sense_tick`](Self::sense_tick) at period `period`, time `t_s`.
    pub fn sense<S: LegSensors + ?Sized>(
        &mut self,
        sensors: &mut S,
        settings: &LoopSettings,
        estimator: &mut StateEstimator,
        period: u64,
        t_s: f64,
    ) -> Result<&Reading, LoopError> {
        let tick = Tick {
            index: period,
            t_s,
            ..Tick::default()
        };
        self.sense_tick(sensors, settings, estimator, &tick)
    }

    /// The period's [`Reading`] ([`Reading::read`]: every channel, calibrated,
    /// checked once), then the estimate (forward kinematics, whose own
    /// residual is kept, and the velocity filter) if every value is finite.
    pub fn sense_tick<S: LegSensors + ?Sized>(
        &mut self,
        sensors: &mut S,
        settings: &LoopSettings,
        estimator: &mut StateEstimator,
        tick: &Tick,
    ) -> Result<&Reading, LoopError> {
        let period = tick.index;
        let r = &mut self.reading;
        r.tick = *tick;
        r.read(sensors, settings)
            .map_err(|error| LoopError::Hal { period, error })?;
        let pressures = match settings.force_source {
            ForceSource::Pressure => r.raw.chamber_pa,
            ForceSource::Hall => None,
        };
        estimator
            .update(
                &Vector6::from(r.leg_length_m),
                &Vector6::from(r.leg_force_n),
                pressures,
                &mut r.estimate,
            )
            .map_err(|error| LoopError::Control {
                t_s: tick.t_s,
                error,
            })?;
        r.fk_residual_m = Some(r.estimate.fk_residual_m);
        Ok(&self.reading)
    }

    /// Run the controller on the last estimate and `reference`, and hand
    /// its command to `write`, the valve write: a plain loop passes
    /// `|c| rig.write_valves(c)` ([`hal_traits::ValveOutputs::write_valves`]); the rig's
    /// runner passes its lifecycle's `Active::write_valves`, the one way to
    /// move a valve there. The closure is generic (monomorphised: no `dyn`,
    /// no allocation). `period` and `t_s` only label the errors.
    pub fn act<W, C>(
        &mut self,
        mut write: W,
        controller: &mut C,
        reference: &ReferenceSample,
        period: u64,
        t_s: f64,
    ) -> Result<&ControlOutput, LoopError>
    where
        W: FnMut(&ValveCommand) -> Result<(), HalError>,
        C: Controller + ?Sized,
    {
        controller
            .step(&self.reading.estimate, reference, &mut self.output)
            .map_err(|error| LoopError::Control { t_s, error })?;
        write(&self.output.command).map_err(|error| LoopError::Hal { period, error })?;
        Ok(&self.output)
    }
}

fn safe_stop<R: Rig + ?Sized>(rig: &mut R) {
    // Best effort: the error that stopped the loop is the one to report.
    let _ = rig.write_valves(&ValveCommand::NULL);
    let _ = rig.set_valve_enable(false);
}

/// Run the control loop for `settings.periods` periods.
///
/// Per period: [`ControlLoop::sense`] (read the six LVDT and six force
/// channels, apply the calibration, estimate), sample the reference (any
/// [`Reference`]: a scenario's [`crate::ReferenceGenerator`], or a
/// [`crate::ShapedSource`] over a motion source),
/// [`ControlLoop::act`] (run the controller, write the valves), heartbeat,
/// tell the observer, wait for the next period. Nothing here allocates. On
/// any error the valves are nulled and disabled before the error is
/// returned; at the end too.
pub fn run<R, C, F, O>(
    rig: &mut R,
    controller: &mut C,
    estimator: &mut StateEstimator,
    reference: &mut F,
    settings: &LoopSettings,
    observer: &mut O,
) -> Result<LoopSummary, LoopError>
where
    R: Rig + ?Sized,
    C: Controller + ?Sized,
    F: Reference + ?Sized,
    O: Observer + ?Sized,
{
    let result = run_inner(rig, controller, estimator, reference, settings, observer);
    safe_stop(rig);
    result
}

fn run_inner<R, C, F, O>(
    rig: &mut R,
    controller: &mut C,
    estimator: &mut StateEstimator,
    reference: &mut F,
    settings: &LoopSettings,
    observer: &mut O,
) -> Result<LoopSummary, LoopError>
where
    R: Rig + ?Sized,
    C: Controller + ?Sized,
    F: Reference + ?Sized,
    O: Observer + ?Sized,
{
    let hal = |period: u64| move |error: HalError| LoopError::Hal { period, error };
    rig.write_valves(&ValveCommand::NULL).map_err(hal(0))?;
    rig.set_valve_enable(true).map_err(hal(0))?;
    controller.reset();

    let mut summary = LoopSummary::default();
    let mut tick = Tick::default();
    let mut cycle = ControlLoop::new();
    let mut sample = ReferenceSample::default();

    for period in 0..settings.periods {
        let t_s = tick.t_s;
        cycle.sense(rig, settings, estimator, period, t_s)?;
        reference
            .sample(t_s, &mut sample)
            .map_err(|error| LoopError::Control { t_s, error })?;
        cycle.act(|c| rig.write_valves(c), controller, &sample, period, t_s)?;
        rig.heartbeat().map_err(hal(period))?;
        let reading = cycle.reading();
        observer.observe(&Record {
            tick,
            lvdt_v: &reading.raw.lvdt_v,
            hall_a: &reading.raw.hall_a,
            estimate: &reading.estimate,
            reference: &sample,
            output: cycle.output(),
        });
        summary.periods = period + 1;
        tick = rig.wait_next_period().map_err(hal(period))?;
        summary.missed_periods += u64::from(tick.missed);
        summary.max_late_s = summary.max_late_s.max(tick.late_s);
    }
    Ok(summary)
}
