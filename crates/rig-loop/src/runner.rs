//! The supervised control loop of the rig, one period at a time.
//!
//! Each period the rig is read once into `afc`'s [`Reading`]
//! ([`ControlLoop::sense_tick`]: every channel, calibrated, checked for
//! non-finite values once, estimated); the phase the run is in then takes
//! its step (`Run::settle` or `Run::active`) on that reading and answers a
//! `Transition`. The estimator, the [`Supervisor`], the controller
//! ([`ControlLoop::act`]) and the log ([`CycleRecord`] holds the reading) all
//! see that one reading.
//!
//! The phases: settling in `Inactive` (sensors supervised, estimate warming
//! up), then `Active`: the approach ramp to the reference's first pose, the
//! reference ([`LoopParts::source`]: an [`afc::Reference`] pulled once per
//! period, the built-in scenarios or a shaped trajectory file; or a host
//! stream, [`HostStream`], whose commands are this machine's transitions:
//! engage activates, hold, park ends the run, a lost host is a trip, the
//! local arm opened while engaged an operator stop; after the polarity test
//! at its first engage, a host's motion is joined from where the platform
//! is, `Mode::Join`), the ramp to park at the end, or after a *ramp* trip the controlled stop to
//! park. Every fault, from any phase, leaves through one
//! function (`Run::fault_end`): outputs safe first, then the report and the
//! log row. The lifecycle types ([`crate::lifecycle`]) stay in charge of
//! the outputs: `act`'s valve write is only ever [`Active::write_valves`],
//! and the sensors are read through a state's `sensors()`. A simulated
//! scenario starts the same machine in `Active` at its reference
//! ([`run_from_reference`]: no settling, pulse test, approach or park ramp,
//! the periods and the trips the rig's). See `docs/rig.md`, "Runner".

use std::sync::atomic::{AtomicBool, Ordering};

use afc::control_loop::ControlLoop;
use afc::{
    Calibration, ControlError, ControlOutput, Controller, ForceSource, LoopError, LoopSettings,
    Reading, Reference, ReferenceSample, StateEstimator,
};
use hal_traits::{FaultKind, HalError, LEGS, Rig, Tick, ValveCommand};
use stewart_kin::{Geometry, Pose, Vector6};

use crate::host::{HostStream, Request};
use crate::noise::NoiseWatch;
use crate::polarity::{PulseTest, Step};
use crate::states::{Active, Fault, Inactive, StateName};
use crate::supervisor::{Demand, FaultReason, StopKind, Supervisor};
use rig_config::LvdtNoisePolicy;

/// A smooth pose ramp (C1 smoothstep in pose coordinates) from `from` to `to`
/// whose slowest leg moves at `speed_m_per_s` on average.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseRamp {
    from: Vector6,
    to: Vector6,
    duration_s: f64,
}

impl PoseRamp {
    /// Plan the ramp; the duration is the largest leg travel over the speed
    /// times 1.5 (the smoothstep's peak speed), at least 0.1 s.
    pub fn new(
        geometry: &Geometry,
        from: &Vector6,
        to: &Vector6,
        speed_m_per_s: f64,
    ) -> Result<Self, stewart_kin::KinError> {
        let a = geometry.leg_lengths(&Pose::from_vector(from))?;
        let b = geometry.leg_lengths(&Pose::from_vector(to))?;
        let travel = (b - a).amax();
        Ok(PoseRamp {
            from: *from,
            to: *to,
            duration_s: (1.5 * travel / speed_m_per_s.max(1e-6)).max(0.1),
        })
    }

    /// The ramp's length, s.
    pub fn duration_s(&self) -> f64 {
        self.duration_s
    }

    /// Pose, velocity and acceleration at `t_s` after the start.
    pub fn at(&self, t_s: f64) -> (Vector6, Vector6, Vector6) {
        let d = self.duration_s;
        let s = (t_s / d).clamp(0.0, 1.0);
        let h = s * s * (3.0 - 2.0 * s);
        let (h1, h2) = if t_s > 0.0 && t_s < d {
            (6.0 * s * (1.0 - s) / d, (6.0 - 12.0 * s) / (d * d))
        } else {
            (0.0, 0.0)
        };
        let dq = self.to - self.from;
        (self.from + dq * h, dq * h1, dq * h2)
    }

    /// Fill a reference sample at `t_s` (legs by inverse kinematics).
    pub fn sample(
        &self,
        geometry: &Geometry,
        t_s: f64,
        out: &mut ReferenceSample,
    ) -> Result<(), stewart_kin::KinError> {
        let (q, qd, qdd) = self.at(t_s);
        let legs = geometry.inverse_kinematics(&Pose::from_vector(&q))?;
        out.q = q;
        out.q_dot = qd;
        out.q_ddot = qdd;
        out.leg_length_m = legs.lengths_m;
        out.leg_rate_mps = legs.jacobian_l() * qd;
        Ok(())
    }
}

/// What the loop is doing in a period (the log's `phase` column: its
/// [`Phase::code`] is the place in this list, from 0).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Phase {
    /// Inactive: sensors only.
    Settling,
    /// Ramp to the scenario's first pose.
    Approach,
    /// The scenario (or the host's setpoints).
    Scenario,
    /// Normal ramp to the park pose at the end (or on the host's `Park`).
    Parking,
    /// Controlled stop after a trip (ramp to park).
    Stopping,
    /// Fault (valves null, enable off).
    Fault,
    /// Holding still on the host's `Hold`.
    Holding,
}

impl Phase {
    /// The lifecycle state the loop is in during this phase (the log's
    /// `state` column): settling is `Inactive`, the controlled stop
    /// `Active` with a fault latched, the rest `Active`.
    pub fn state(self) -> StateName {
        match self {
            Phase::Settling => StateName::Inactive,
            Phase::Stopping => StateName::Stopping,
            Phase::Fault => StateName::Fault,
            Phase::Approach | Phase::Scenario | Phase::Parking | Phase::Holding => {
                StateName::Active
            }
        }
    }

    /// Small integer for the log.
    pub fn code(self) -> u8 {
        self as u8
    }
}

/// One period, for the log (Copy: it travels through a bounded channel): the
/// period's [`Reading`] as read, and what the loop made of it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleRecord {
    /// The period's reading (tick, raw channels, calibrated values, the
    /// estimate and its FK residual).
    pub reading: Reading,
    /// Time since the scenario started, s (negative before).
    pub t_scenario_s: f64,
    /// Loop phase (the lifecycle state is [`Phase::state`]).
    pub phase: Phase,
    /// The reference tracked.
    pub reference: ReferenceSample,
    /// The controller's output (`command` is what was written).
    pub output: ControlOutput,
    /// The trip of this period, if any.
    pub trip: Option<FaultReason>,
}

/// How the run ended.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Ending {
    /// The scenario ran to the end (then parked or held).
    #[default]
    Completed,
    /// A fault; the platform was stopped.
    Faulted {
        /// The latched reason.
        reason: FaultReason,
        /// How it was stopped.
        stop: StopKind,
        /// Period index of the trip.
        trip_period: u64,
        /// Whether the park pose was reached (ramp stops).
        parked: bool,
    },
}

/// Trips a run report keeps, in order (a run stops at its second trip, a
/// stop's ramp being the only thing a trip can start).
pub const TRIPS_KEPT: usize = 4;

/// One trip of a run and the stop it led to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TripRecord {
    /// Why.
    pub reason: FaultReason,
    /// The period it came in.
    pub period: u64,
    /// What it started: the ramp to park with the valves live, or the hold.
    pub stop: StopKind,
}

/// A finished run: how it ended and counts.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RunReport {
    /// How it ended.
    pub ending: Ending,
    /// Every trip, in order (the first [`TRIPS_KEPT`]).
    pub trips: [Option<TripRecord>; TRIPS_KEPT],
    /// Periods run in all.
    pub periods: u64,
    /// Periods reported missed by the time base.
    pub missed_periods: u64,
    /// Largest wake-up lateness, s.
    pub max_late_s: f64,
}

impl RunReport {
    /// A report of a run that has not ended yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Note a trip (after the kept ones: dropped).
    fn note_trip(&mut self, reason: FaultReason, period: u64, stop: StopKind) {
        if let Some(slot) = self.trips.iter_mut().find(|t| t.is_none()) {
            *slot = Some(TripRecord {
                reason,
                period,
                stop,
            });
        }
    }

    /// The trips, in order.
    pub fn trips(&self) -> impl Iterator<Item = &TripRecord> {
        self.trips.iter().flatten()
    }

    /// Count a period boundary's missed periods and lateness.
    fn count_tick(&mut self, t: &Tick) {
        self.missed_periods += u64::from(t.missed);
        self.max_late_s = self.max_late_s.max(t.late_s);
    }
}

/// The machine after a run: `Inactive` (normal end) or `Fault`.
#[derive(Debug)]
pub enum After<R> {
    /// Normal end.
    Inactive(Inactive<R>),
    /// Fault (valves null, enable off).
    Fault(Fault<R>),
}

/// What the loop runs.
pub struct LoopParts<'a, C: Controller + ?Sized> {
    /// The controller.
    pub controller: &'a mut C,
    /// The state estimator.
    pub estimator: &'a mut StateEstimator,
    /// Where the reference comes from.
    pub source: Source<'a>,
    /// The calibration.
    pub calibration: &'a Calibration,
    /// The geometry (for ramps, references and the park check).
    pub geometry: Geometry,
    /// The supervisor.
    pub supervisor: &'a mut Supervisor,
    /// Where the leg force comes from (`controller.toml`): the Hall channel,
    /// or the chamber pressures (the rig must have `[chamber_pressure]`).
    pub force_source: ForceSource,
    /// Cylinder areas `(A1, A2)`, m^2, for the pressure force source.
    pub areas_m2: (f64, f64),
    /// An operator stop request (set from a signal handler): checked every
    /// period; a set flag trips [`FaultReason::Operator`] (ramp to park).
    pub stop_request: Option<&'a AtomicBool>,
    /// Set when the per-cycle log cannot be written: checked every period;
    /// a set flag trips [`FaultReason::LogFailed`] (ramp to park).
    pub log_failed: Option<&'a AtomicBool>,
}

/// Where a run's reference comes from.
pub enum Source<'a> {
    /// A reference with a first pose and an end
    /// ([`RunPlan::scenario_periods`]).
    Scripted {
        /// Sampled once per period, time from its start: the built-in
        /// scenarios (`afc::ReferenceGenerator`) or a shaped trajectory file.
        reference: &'a mut dyn Reference,
        /// Its pose at its start, the approach ramp's end (`None`: it has
        /// none; the run then trips before activation).
        first_pose: Option<Vector6>,
    },
    /// A host stream: settles, then waits (valves off) for the host's
    /// `Engage`; approaches the park pose (where the stream's shaper starts);
    /// follows, holds and parks on the host's commands; the run ends parked
    /// on the host's `Park` ([`RunPlan::scenario_periods`] is not used). A
    /// lost host is [`FaultReason::HostLost`].
    Host(&'a mut HostStream),
}

/// Timing of the run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunPlan {
    /// Inactive settling time before activation, s.
    pub settle_s: f64,
    /// Periods of the motion source's reference.
    pub scenario_periods: u64,
    /// Ramp to park at the end (else hold where it is).
    pub park_at_end: bool,
    /// How long a scripted reference's first pose is held after the
    /// approach, the controller running, before the reference's `t = 0`, s
    /// (the ringing of the pulse test and the ramp and the fresh
    /// controller's start die out first; a host stream is joined at once).
    pub hold_s: f64,
}

/// The first trip of a controlled stop: what the fault latches.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Trip {
    reason: FaultReason,
    period: u64,
}

/// The phase the run is in, with what it tracks. Times are the loop's clock.
#[derive(Debug, Clone, Copy)]
enum Mode {
    /// `Inactive`: this many periods left.
    Settle { left: u64 },
    /// The ramp to the reference's first pose, started at `start_s`.
    Approach { ramp: PoseRamp, start_s: f64 },
    /// A host stream's reference, blended from where the approach ended onto
    /// the host's motion ([`HostStream::begin_join`]) until `end_s`; then
    /// `Track`.
    Join { end_s: f64 },
    /// The motion source's reference.
    Track,
    /// The host stream's reference, holding (the host's `Hold`).
    Hold,
    /// The host stream's reference to park (the host's `Park`), from `start_s`.
    HostPark { start_s: f64 },
    /// The ramp to park at the end, from `start_s`.
    Park { ramp: PoseRamp, start_s: f64 },
    /// The controlled stop after a ramp trip (the first trip latched); the
    /// ramp starts at `start_s` (after the hold of a lost host).
    Stop {
        trip: Trip,
        ramp: PoseRamp,
        start_s: f64,
    },
}

/// How a period ends.
#[derive(Debug, Clone, Copy)]
enum Transition {
    /// Next period, same phase.
    Continue,
    /// Settled: enable the valves, then the approach on this ramp.
    Activate(PoseRamp),
    /// Another phase from the next period on.
    To(Mode),
    /// Leave `Active` normally (parked, timed out parking, or the reference
    /// is over and no park ramp follows).
    Leave,
    /// The run ends in `Fault`.
    Fault(FaultEnd),
}

/// A fault that ends the run: what is latched and reported, and the log row
/// of the period it happened in (if that period was not logged yet).
#[derive(Debug, Clone, Copy)]
struct FaultEnd {
    /// The latched reason (a controlled stop's first trip).
    latched: FaultReason,
    stop: StopKind,
    trip_period: u64,
    parked: bool,
    /// This period's trip, for its log row; `None`: the row is written.
    row: Option<FaultReason>,
    /// What ended the run this period (a trip, or the end of a stop's ramp:
    /// its first trip), for the report's list of trips.
    cause: FaultReason,
}

impl FaultEnd {
    /// A trip that holds now: nulled at once, this period's row to write.
    fn hold(reason: FaultReason, stop: Option<&Trip>, period: u64) -> Self {
        let first = stop.map_or(Trip { reason, period }, |t| *t);
        FaultEnd {
            latched: first.reason,
            stop: StopKind::Hold,
            trip_period: first.period,
            parked: false,
            row: Some(reason),
            cause: reason,
        }
    }
}

/// The lifecycle state the run holds.
enum Lc<R> {
    Inactive(Inactive<R>),
    Active(Active<R>),
    Fault(Fault<R>),
}

/// The period's state: `afc`'s loop (reading, output), the reference, the
/// report so far, the scenario's times.
struct Run<'p, 'a, C: Controller + ?Sized> {
    parts: &'p mut LoopParts<'a, C>,
    plan: RunPlan,
    settings: LoopSettings,
    cycle: ControlLoop,
    reference: ReferenceSample,
    report: RunReport,
    period_s: f64,
    scenario_start: f64,
    scenario_end: f64,
    /// Settling periods given to the polarity test (a scripted run's
    /// approach then starts when it would without the test).
    pulse_reserve: u64,
    /// The approach starts no earlier than this, s.
    activate_at_s: f64,
    /// Each leg's LVDT noise against the stuck detector's assumption.
    noise: NoiseWatch,
    /// The period's messages, logged after its valve write.
    deferred: Deferred,
}

/// What a period has to log, kept until its valve write is done (or its
/// outputs made safe): no formatting between the read and the write.
#[derive(Debug, Clone, Copy, Default)]
struct Deferred {
    /// An LVDT noise excess (the period, the excess).
    noise: Option<(u64, FaultReason)>,
    /// The join onto the host's motion (its start, its length), s.
    join: Option<(f64, f64)>,
    /// A trip that started the controlled stop (the period, its time, why).
    trip: Option<(u64, f64, FaultReason)>,
}

impl Deferred {
    /// Log what was kept, in the order it came, and forget it.
    fn emit(&mut self) {
        let d = core::mem::take(self);
        if let Some((period, reason)) = d.noise {
            tracing::warn!(period, "{reason}");
        }
        if let Some((t_s, join_s)) = d.join {
            tracing::info!(t_s, join_s, "joining the host's motion");
        }
        if let Some((period, t_s, reason)) = d.trip {
            tracing::warn!(period, t_s, %reason, "supervisor trip");
        }
    }
}

/// The part of a scripted run's settling the polarity test runs in, s (it
/// takes about 0.4 s on the shipped settings; longer, the approach starts
/// later).
const PULSE_RESERVE_S: f64 = 0.48;

/// The least settling in `Inactive` before the polarity test, s.
const MIN_INACTIVE_SETTLE_S: f64 = 0.02;

fn stop_requested(flag: Option<&AtomicBool>) -> bool {
    flag.is_some_and(|f| f.load(Ordering::Relaxed))
}

/// Run the supervised loop from `Inactive`, period by period, until it
/// leaves `Active` normally or ends in `Fault`.
pub fn run<R: Rig, C: Controller + ?Sized>(
    inactive: Inactive<R>,
    parts: &mut LoopParts<'_, C>,
    plan: &RunPlan,
    sink: &mut dyn FnMut(&CycleRecord),
) -> (After<R>, RunReport) {
    let (mut run, settle) = Run::start(parts, plan, inactive.period_s());
    let mode = Mode::Settle {
        left: settle.max(1),
    };
    run.drive(Lc::Inactive(inactive), mode, sink)
}

/// A simulated scenario's run on the supervised loop, started as the plain
/// loop (`afc::control_loop::run`) starts: valves nulled, enable on, the
/// controller reset, then `Active` on the scripted reference from its
/// `t = 0` at the first period (the platform is taken to rest at its first
/// pose). No settling, polarity test, approach or hold before it and no
/// park ramp after: the run leaves `Active` after `periods` periods. Each
/// period is the rig's (read once, the supervisor on the reading and the
/// demand, act, log, wait with the heartbeat), and a trip is the rig's: a
/// *ramp* reason starts the controlled stop to park, a *hold* reason ends
/// the run at once, both in `Fault` through the runner's one fault exit.
/// A host stream has no such start: the run ends in `Fault` before the
/// enable.
pub fn run_from_reference<R: Rig, C: Controller + ?Sized>(
    inactive: Inactive<R>,
    parts: &mut LoopParts<'_, C>,
    periods: u64,
    sink: &mut dyn FnMut(&CycleRecord),
) -> (After<R>, RunReport) {
    let plan = RunPlan {
        settle_s: 0.0,
        scenario_periods: periods,
        park_at_end: false,
        hold_s: 0.0,
    };
    let (mut run, _) = Run::start(parts, &plan, inactive.period_s());
    match run.start_at_reference(inactive) {
        Ok(active) => run.drive(Lc::Active(active), Mode::Track, sink),
        Err((f, end)) => run.fault_end(Lc::Fault(f), end, &Tick::default(), sink),
    }
}

impl Mode {
    /// The controlled stop under way, if any.
    fn stop(&self) -> Option<&Trip> {
        match self {
            Mode::Stop { trip, .. } => Some(trip),
            _ => None,
        }
    }

    /// The log's phase code.
    fn phase(&self) -> Phase {
        match self {
            Mode::Settle { .. } => Phase::Settling,
            Mode::Approach { .. } | Mode::Join { .. } => Phase::Approach,
            Mode::Track => Phase::Scenario,
            Mode::Hold => Phase::Holding,
            Mode::Park { .. } | Mode::HostPark { .. } => Phase::Parking,
            Mode::Stop { .. } => Phase::Stopping,
        }
    }
}

impl<'p, 'a, C: Controller + ?Sized> Run<'p, 'a, C> {
    /// A run of `plan` over `parts` at `period_s`, the supervisor's history
    /// cleared; and the settling periods before the approach (a scripted
    /// run gives up to [`PULSE_RESERVE_S`] of them to the polarity test).
    fn start(parts: &'p mut LoopParts<'a, C>, plan: &RunPlan, period_s: f64) -> (Self, u64) {
        parts.supervisor.clear_history();
        let settings = LoopSettings {
            lvdt: parts.calibration.lvdt,
            hall: parts.calibration.hall,
            force_source: parts.force_source,
            areas_m2: parts.areas_m2,
            periods: plan.scenario_periods,
        };
        let noise = NoiseWatch::new(period_s, parts.supervisor.limits().lvdt_noise_rms_m);
        let settle = (plan.settle_s / period_s).ceil() as u64;
        let pulse_reserve = if matches!(parts.source, Source::Scripted { .. }) {
            let min_inactive = (MIN_INACTIVE_SETTLE_S / period_s).ceil() as u64;
            ((PULSE_RESERVE_S / period_s).ceil() as u64).min(settle.saturating_sub(min_inactive))
        } else {
            0
        };
        let run = Run {
            parts,
            plan: *plan,
            settings,
            cycle: ControlLoop::new(),
            reference: ReferenceSample::default(),
            report: RunReport::new(),
            period_s,
            scenario_start: f64::INFINITY,
            scenario_end: f64::INFINITY,
            pulse_reserve,
            activate_at_s: 0.0,
            noise,
            deferred: Deferred::default(),
        };
        (run, settle)
    }

    /// The periods from `lc` in `mode` on, until the run leaves `Active`
    /// normally or ends in `Fault`.
    fn drive<R: Rig>(
        &mut self,
        mut lc: Lc<R>,
        mut mode: Mode,
        sink: &mut dyn FnMut(&CycleRecord),
    ) -> (After<R>, RunReport) {
        let mut tick = Tick::default();
        loop {
            let (next, transition) = self.period(lc, &mut mode, &tick, sink);
            lc = match transition {
                Transition::Fault(f) => return self.fault_end(next, f, &tick, sink),
                Transition::Leave => return self.leave(next),
                _ => next,
            };
            self.deferred.emit();
            // Wait for the next period, then change phase.
            let waited = match &mut lc {
                Lc::Inactive(i) => i.wait_next_period(),
                Lc::Active(a) => a.wait_next_period(),
                Lc::Fault(_) => Ok(tick),
            };
            match waited {
                Ok(t) => {
                    tick = t;
                    self.report.count_tick(&t);
                }
                Err(e) => {
                    let f = FaultEnd {
                        row: None,
                        ..FaultEnd::hold(FaultReason::Hardware(e), mode.stop(), self.report.periods)
                    };
                    return self.fault_end(lc, f, &tick, sink);
                }
            }
            match transition {
                Transition::Activate(ramp) => match self.activate(lc, ramp, &mut tick) {
                    Ok((active, m)) => {
                        lc = Lc::Active(active);
                        mode = m;
                    }
                    Err((f, end)) => return self.fault_end(Lc::Fault(f), end, &tick, sink),
                },
                Transition::To(m) => mode = m,
                _ => {}
            }
        }
    }

    /// [`run_from_reference`]'s start: enable (valves null), the controller
    /// reset, the scripted reference's `t = 0` at this first period and its
    /// end after the plan's periods.
    #[allow(clippy::result_large_err)]
    fn start_at_reference<R: Rig>(
        &mut self,
        inactive: Inactive<R>,
    ) -> Result<Active<R>, (Fault<R>, FaultEnd)> {
        if !matches!(self.parts.source, Source::Scripted { .. }) {
            let f = inactive.trip(FaultReason::Software("a host stream has no scripted start"));
            return Err(self.not_activated(f));
        }
        let active = inactive.activate().map_err(|f| self.not_activated(f))?;
        self.parts.controller.reset();
        self.scenario_start = Tick::default().t_s;
        self.scenario_end = self.scenario_start + self.plan.scenario_periods as f64 * self.period_s;
        Ok(active)
    }

    /// One period: read, then the phase's step on the reading.
    fn period<R: Rig>(
        &mut self,
        mut lc: Lc<R>,
        mode: &mut Mode,
        tick: &Tick,
        sink: &mut dyn FnMut(&CycleRecord),
    ) -> (Lc<R>, Transition) {
        // The period's I/O other than the rig's (the host's datagrams, the
        // arm input) before its read: none between the read and the write.
        let polled = self.host_receive(tick.t_s);
        let sensed = match &mut lc {
            Lc::Inactive(i) => self.sense(&mut i.sensors(), tick),
            Lc::Active(a) => self.sense(&mut a.sensors(), tick),
            Lc::Fault(_) => Ok(()),
        };
        let transition = match (&mut lc, &mut *mode) {
            (Lc::Inactive(_), Mode::Settle { left }) => self.settle(left, sensed, polled, sink),
            (Lc::Active(a), m) => self.active(a, m, sensed, polled, sink),
            // Not reached: settling is `Inactive`'s only phase, the others
            // `Active`'s.
            _ => Transition::Fault(FaultEnd::hold(
                FaultReason::Software("runner phase"),
                None,
                self.report.periods,
            )),
        };
        self.host_status(mode);
        (lc, transition)
    }

    /// One period's reading ([`ControlLoop::sense_tick`]), its errors turned
    /// into fault reasons; a non-finite value the reading found is left to
    /// the supervisor (the reading names the channel); one a backend
    /// reported itself is a hardware fault.
    fn sense<S: hal_traits::LegSensors>(
        &mut self,
        sensors: &mut S,
        tick: &Tick,
    ) -> Result<(), FaultReason> {
        let max_m = self.parts.supervisor.limits().fk_residual_max_m;
        let p = &mut *self.parts;
        let sensed = self
            .cycle
            .sense_tick(sensors, &self.settings, &mut *p.estimator, tick)
            .map(|_| ());
        let found = self.cycle.reading().non_finite.is_some();
        match sensed {
            Ok(()) => self.watch_noise(),
            Err(LoopError::Hal {
                error:
                    HalError::Read {
                        fault: FaultKind::NotFinite,
                        ..
                    },
                ..
            }) if found => Ok(()),
            Err(LoopError::Hal { error, .. }) => Err(FaultReason::Hardware(error)),
            Err(LoopError::Control { error, .. }) => Err(FaultReason::FkResidual {
                residual_m: match error {
                    // The solver's residual where it has one (an
                    // impossible leg pair has none).
                    ControlError::ForwardKinematics { residual_m, .. }
                    | ControlError::NoPose {
                        cause: stewart_kin::FkError::NoPose { residual_m, .. },
                        ..
                    } => residual_m,
                    _ => f64::INFINITY,
                },
                max_m,
            }),
        }
    }

    /// This period's legs into the noise watch: an excess is a warning
    /// (once per leg), and a trip with `supervisor.lvdt_noise_excess =
    /// "fault"`.
    fn watch_noise(&mut self) -> Result<(), FaultReason> {
        let Some(x) = self.noise.update(&self.cycle.reading().leg_length_m) else {
            return Ok(());
        };
        let reason = FaultReason::LvdtNoise {
            leg: x.leg,
            rms_m: x.rms_m,
            assumed_m: x.assumed_m,
        };
        self.deferred.noise = Some((self.report.periods, reason));
        match self.parts.supervisor.limits().lvdt_noise_excess {
            LvdtNoisePolicy::Warn => Ok(()),
            LvdtNoisePolicy::Fault => Err(reason),
        }
    }

    /// Settling (`Inactive`): supervised, the estimate warming up; when
    /// done, plan the approach from where the platform is.
    fn settle(
        &mut self,
        left: &mut u64,
        sensed: Result<(), FaultReason>,
        polled: Result<(), FaultReason>,
        sink: &mut dyn FnMut(&CycleRecord),
    ) -> Transition {
        let p = &mut *self.parts;
        let r = self.cycle.reading();
        let now = r.tick.t_s;
        let checked = sensed
            .and_then(|()| {
                if stop_requested(p.stop_request) {
                    return Err(FaultReason::Operator);
                }
                if stop_requested(p.log_failed) {
                    return Err(FaultReason::LogFailed);
                }
                Ok(())
            })
            .and_then(|()| p.supervisor.check(r, &Demand::NONE))
            .and_then(|()| self.host_check(polled, false));
        if let Err(reason) = checked {
            return Transition::Fault(FaultEnd::hold(reason, None, self.report.periods));
        }
        let r = self.cycle.reading();
        self.reference.leg_length_m = Vector6::from(r.leg_length_m);
        self.reference.q = r.estimate.q;
        if *left > 0 {
            self.log(Phase::Settling, None, sink);
        } else {
            // Settled, waiting for a host's `Engage` (a service may wait for
            // hours): supervised and counted, not logged.
            self.report.periods += 1;
        }
        *left = left.saturating_sub(1);
        if *left > self.pulse_reserve {
            return Transition::Continue;
        }
        // The approach starts where settling would have ended.
        self.activate_at_s = now + (*left + 1) as f64 * self.period_s;
        // A host stream activates on the host's `Engage` (valves off until then).
        match self.host_request() {
            Some(Request::Parked) => return Transition::Leave,
            Some(Request::Engage) | None => {}
            Some(_) => return Transition::Continue,
        }
        match self.plan_approach() {
            Ok(ramp) => Transition::Activate(ramp),
            Err(reason) => Transition::Fault(FaultEnd {
                row: None,
                ..FaultEnd::hold(reason, None, self.report.periods)
            }),
        }
    }

    /// The approach: a ramp from the sensed pose to the reference's first
    /// pose; a host stream's holds the sensed pose (the shortest ramp: the
    /// controller takes over where the platform is), and the host's motion
    /// is then joined from there ([`Mode::Join`]).
    fn plan_approach(&mut self) -> Result<PoseRamp, FaultReason> {
        let q = self.cycle.reading().estimate.q;
        let q_start = match &self.parts.source {
            Source::Scripted { first_pose, .. } => *first_pose,
            Source::Host(_) => Some(q),
        }
        .ok_or(FaultReason::Software("the reference has no first pose"))?;
        let speed = self.parts.supervisor.limits().park_speed_m_per_s;
        PoseRamp::new(&self.parts.geometry, &q, &q_start, speed)
            .map_err(|_| FaultReason::Software("no ramp from the measured pose to the reference"))
    }

    /// Enable the valves, run the polarity test ([`crate::polarity`]; its
    /// periods advance `tick`), and start the approach.
    #[allow(clippy::result_large_err)]
    fn activate<R: Rig>(
        &mut self,
        lc: Lc<R>,
        // Planned before the valves were enabled (no ramp: no enable); the
        // approach is planned again after the polarity test.
        _planned: PoseRamp,
        tick: &mut Tick,
    ) -> Result<(Active<R>, Mode), (Fault<R>, FaultEnd)> {
        let inactive = match lc {
            Lc::Inactive(i) => i,
            // Not reached: only settling (`Inactive`) activates.
            Lc::Active(x) => {
                return Err(self.not_activated(x.trip(FaultReason::Software("runner phase"))));
            }
            Lc::Fault(f) => return Err(self.not_activated(f)),
        };
        match inactive.activate() {
            Ok(mut a) => {
                // The test leaves each leg a little out: the approach starts
                // where they are.
                let tested = self.pulse_test(&mut a, tick);
                let ramp = match tested.and_then(|()| self.plan_approach()) {
                    Ok(ramp) => ramp,
                    Err(reason) => {
                        let f = a.trip(reason);
                        self.deferred.emit();
                        tracing::warn!(period = self.report.periods, %reason, "supervisor trip");
                        return Err(self.not_activated(f));
                    }
                };
                let t_s = tick.t_s;
                self.parts.controller.reset();
                let hold = match self.parts.source {
                    Source::Scripted { .. } => self.plan.hold_s.max(0.0),
                    Source::Host(_) => 0.0,
                };
                self.scenario_start = t_s + ramp.duration_s() + hold;
                self.scenario_end = match self.parts.source {
                    Source::Scripted { .. } => {
                        self.scenario_start + self.plan.scenario_periods as f64 * self.period_s
                    }
                    // The host's `Park` ends it.
                    Source::Host(_) => f64::INFINITY,
                };
                tracing::info!(
                    approach_s = ramp.duration_s(),
                    "valves enabled: approach, then the scenario"
                );
                Ok((a, Mode::Approach { ramp, start_s: t_s }))
            }
            Err(f) => Err(self.not_activated(f)),
        }
    }

    /// The polarity and identity test on the valves just enabled, each period
    /// read (the estimator follows) and supervised as the motion will be.
    /// Done, the valves stay null until `activate_at_s`.
    fn pulse_test<R: Rig>(
        &mut self,
        a: &mut Active<R>,
        tick: &mut Tick,
    ) -> Result<(), FaultReason> {
        let limits = self.parts.supervisor.limits();
        let mut test = PulseTest::new(self.period_s, limits.lvdt_noise_rms_m);
        let mut done = false;
        loop {
            let polled = self.host_receive(tick.t_s);
            self.sense(&mut a.sensors(), tick)?;
            let demand = Demand {
                desired_length_m: None,
                last_command_v: *a.last_command().volts(),
                ramp_from_measured: false,
            };
            self.parts.supervisor.check(self.cycle.reading(), &demand)?;
            if stop_requested(self.parts.stop_request) {
                return Err(FaultReason::Operator);
            }
            // A host is served meanwhile: its watchdog and its disarm here,
            // its status (engaged: the valves are on) after the valve write.
            self.host_check(polled, false)?;
            let step = if done {
                Step::Command([0.0; LEGS])
            } else {
                test.step(&self.cycle.reading().leg_length_m)
                    .map_err(FaultReason::Polarity)?
            };
            match step {
                Step::Done(r) => {
                    done = true;
                    a.write_valves(&ValveCommand::NULL)
                        .map_err(FaultReason::Hardware)?;
                    tracing::info!(
                        periods = r.periods,
                        moved_mm = ?r.moved_m.map(|m| (m * 1e4).round() / 10.0),
                        "polarity test passed"
                    );
                }
                Step::Command(c) => {
                    let cmd = ValveCommand::new(c).map_err(FaultReason::Hardware)?;
                    a.write_valves(&cmd).map_err(FaultReason::Hardware)?;
                }
            }
            self.deferred.emit();
            self.host_status(&Mode::Join {
                end_s: f64::INFINITY,
            });
            *tick = a.wait_next_period().map_err(FaultReason::Hardware)?;
            self.report.count_tick(tick);
            self.report.periods += 1;
            if done && tick.t_s + 0.5 * self.period_s >= self.activate_at_s {
                return Ok(());
            }
        }
    }

    /// Activation failed into `f`: the run ends there (outputs already safe).
    fn not_activated<R: Rig>(&self, f: Fault<R>) -> (Fault<R>, FaultEnd) {
        let end = FaultEnd::hold(f.reason(), None, self.report.periods);
        (f, FaultEnd { row: None, ..end })
    }

    /// An `Active` period: the phase's reference, the supervisor (a trip
    /// starts the controlled stop or ends the run), the controller and the
    /// valve write, the log row, the end conditions.
    fn active<R: Rig>(
        &mut self,
        a: &mut Active<R>,
        mode: &mut Mode,
        sensed: Result<(), FaultReason>,
        polled: Result<(), FaultReason>,
        sink: &mut dyn FnMut(&CycleRecord),
    ) -> Transition {
        let now = self.cycle.reading().tick.t_s;
        let checked = self.checks(mode, sensed, polled, *a.last_command().volts(), now);
        let mut trip = None;
        if let Err(reason) = checked {
            if let Err(end) = self.start_stop(mode, reason, now) {
                return Transition::Fault(end);
            }
            self.report
                .note_trip(reason, self.report.periods, StopKind::Ramp);
            a.begin_stop(reason);
            self.deferred.trip = Some((self.report.periods, now, reason));
            trip = Some(reason);
        }
        // Control and write (only ever through `Active`).
        let p = &mut *self.parts;
        let acted = self.cycle.act(
            |c| a.write_valves(c),
            &mut *p.controller,
            &self.reference,
            self.report.periods,
            now,
        );
        let failed = match acted {
            Ok(_) => None,
            Err(LoopError::Control { .. }) => Some(FaultReason::Software("controller step")),
            Err(LoopError::Hal { error, .. }) => Some(FaultReason::Hardware(error)),
        };
        if let Some(reason) = failed {
            return Transition::Fault(FaultEnd::hold(reason, mode.stop(), self.report.periods));
        }
        self.log(mode.phase(), trip, sink);
        self.end_of_period(mode, now)
    }

    /// This period's checks in `Active`, the first failure their answer: the
    /// reading (`sensed`), the join when the approach is over, the host's
    /// datagrams, the reference sample, the supervisor on the reading and
    /// the demand (`last_command_v` the command last written), the operator
    /// stop and a log that cannot be written.
    fn checks(
        &mut self,
        mode: &mut Mode,
        sensed: Result<(), FaultReason>,
        polled: Result<(), FaultReason>,
        last_command_v: [f64; LEGS],
        now: f64,
    ) -> Result<(), FaultReason> {
        let joined = match mode {
            Mode::Approach { .. } if now >= self.scenario_start => self.join(mode, now),
            _ => Ok(()),
        };
        sensed
            .and(joined)
            .and_then(|()| self.host_check(polled, mode.stop().is_some()))
            .and_then(|()| self.sample(mode, now))
            .and_then(|()| {
                let demand = Demand {
                    desired_length_m: Some(self.reference.leg_length_m.into()),
                    last_command_v,
                    // The approach, the park ramp and a stop's ramp start where
                    // the platform is, possibly inside a soft end-stop zone.
                    ramp_from_measured: !matches!(
                        mode,
                        Mode::Join { .. } | Mode::Track | Mode::Hold | Mode::HostPark { .. }
                    ),
                };
                self.parts.supervisor.check(self.cycle.reading(), &demand)
            })
            .and_then(|()| match mode.stop() {
                None if stop_requested(self.parts.stop_request) => Err(FaultReason::Operator),
                None if stop_requested(self.parts.log_failed) => Err(FaultReason::LogFailed),
                _ => Ok(()),
            })
    }

    /// The approach is over at `now`: a scripted reference is tracked from
    /// here; a host stream's is joined first ([`Mode::Join`]), from the
    /// approach's end (the pose the platform held) onto the host's motion
    /// at `supervisor.park_speed_m_per_s`, the approach's speed.
    fn join(&mut self, mode: &mut Mode, now: f64) -> Result<(), FaultReason> {
        let Mode::Approach { ramp, .. } = mode else {
            return Ok(());
        };
        let from = ramp.at(ramp.duration_s()).0;
        *mode = match &mut self.parts.source {
            Source::Scripted { .. } => Mode::Track,
            Source::Host(h) => {
                let speed = self.parts.supervisor.limits().park_speed_m_per_s;
                let d = h
                    .begin_join(now, &from, speed)
                    .map_err(|_| FaultReason::Software("no ramp onto the host's motion"))?;
                self.deferred.join = Some((now, d));
                Mode::Join { end_s: now + d }
            }
        };
        Ok(())
    }

    /// This period's reference in `mode` at `now`.
    fn sample(&mut self, mode: &Mode, now: f64) -> Result<(), FaultReason> {
        let g = &self.parts.geometry;
        let out = &mut self.reference;
        match mode {
            Mode::Settle { .. } => Ok(()),
            Mode::Approach { ramp, start_s } => ramp
                .sample(g, now - start_s, out)
                .map_err(|_| FaultReason::Software("approach ramp")),
            Mode::Join { .. } | Mode::Track | Mode::Hold | Mode::HostPark { .. } => {
                match &mut self.parts.source {
                    Source::Scripted { reference, .. } => reference
                        .sample(now - self.scenario_start, out)
                        .map_err(|_| FaultReason::Software("scenario reference")),
                    Source::Host(h) => h
                        .sample(now, out)
                        .map_err(|_| FaultReason::Software("host stream reference")),
                }
            }
            Mode::Park { ramp, start_s } => ramp
                .sample(g, now - start_s, out)
                .map_err(|_| FaultReason::Software("park ramp")),
            Mode::Stop {
                trip,
                ramp,
                start_s,
            } => ramp.sample(g, now - start_s, out).map_err(|_| trip.reason),
        }
    }

    /// A trip in an `Active` period: a *ramp* reason with a park ramp from
    /// here starts the controlled stop (this period already tracking the
    /// ramp); a *hold* reason, a trip during a stop, or no ramp ends the run.
    #[allow(clippy::result_large_err)]
    fn start_stop(
        &mut self,
        mode: &mut Mode,
        reason: FaultReason,
        now: f64,
    ) -> Result<(), FaultEnd> {
        let limits = self.parts.supervisor.limits();
        let period = self.report.periods;
        let hold = FaultEnd::hold(reason, mode.stop(), period);
        if reason.stop_kind() == StopKind::Hold || mode.stop().is_some() {
            return Err(hold);
        }
        let g = &self.parts.geometry;
        let q = self.cycle.reading().estimate.q;
        let park = Vector6::from(limits.park_pose);
        let ramp = PoseRamp::new(g, &q, &park, limits.park_speed_m_per_s).map_err(|_| hold)?;
        let trip = Trip { reason, period };
        let hold_s = self.stop_hold_s(reason, now);
        *mode = Mode::Stop {
            trip,
            ramp,
            start_s: now + hold_s,
        };
        ramp.sample(&self.parts.geometry, 0.0, &mut self.reference)
            .map_err(|_| hold)
    }

    /// What the end of an `Active` period at `now` leads to.
    fn end_of_period(&self, mode: &Mode, now: f64) -> Transition {
        let limits = self.parts.supervisor.limits();
        let park = Vector6::from(limits.park_pose);
        let legs = &self.cycle.reading().leg_length_m;
        // (at the park pose after the ramp, over: parked or timed out)
        let parked = |ramp: &PoseRamp, elapsed: f64| {
            let done = elapsed >= ramp.duration_s()
                && at_pose(&self.parts.geometry, legs, &park, limits.park_tolerance_m);
            (
                done,
                done || elapsed > ramp.duration_s() + limits.park_timeout_s,
            )
        };
        match mode {
            Mode::Stop {
                trip,
                ramp,
                start_s,
            } => match parked(ramp, now - start_s) {
                (done, true) => Transition::Fault(FaultEnd {
                    latched: trip.reason,
                    stop: StopKind::Ramp,
                    trip_period: trip.period,
                    parked: done,
                    row: None,
                    cause: trip.reason,
                }),
                _ => Transition::Continue,
            },
            Mode::Park { ramp, start_s } if parked(ramp, now - start_s).1 => Transition::Leave,
            Mode::Join { .. } | Mode::Track | Mode::Hold | Mode::HostPark { .. }
                if matches!(self.parts.source, Source::Host(_)) =>
            {
                self.host_transition(mode, now)
            }
            Mode::Approach { .. } | Mode::Track
                if now + 0.5 * self.period_s >= self.scenario_end - self.period_s =>
            {
                if !self.plan.park_at_end {
                    return Transition::Leave;
                }
                let q = self.cycle.reading().estimate.q;
                match PoseRamp::new(&self.parts.geometry, &q, &park, limits.park_speed_m_per_s) {
                    Ok(ramp) => Transition::To(Mode::Park {
                        ramp,
                        start_s: now + self.period_s,
                    }),
                    // No ramp to park from here: stop where the platform is.
                    Err(_) => Transition::Leave,
                }
            }
            _ => Transition::Continue,
        }
    }

    /// Time since the scenario started, s (-1 before activation).
    fn t_scenario_s(&self) -> f64 {
        if self.scenario_start.is_finite() {
            self.cycle.reading().tick.t_s - self.scenario_start
        } else {
            -1.0
        }
    }

    /// The period's log row (the reading as read), and count the period.
    fn log(&mut self, phase: Phase, trip: Option<FaultReason>, sink: &mut dyn FnMut(&CycleRecord)) {
        let output = match phase {
            Phase::Settling | Phase::Fault => ControlOutput::default(),
            _ => *self.cycle.output(),
        };
        sink(&CycleRecord {
            reading: *self.cycle.reading(),
            t_scenario_s: self.t_scenario_s(),
            phase,
            reference: self.reference,
            output,
            trip,
        });
        self.report.periods += 1;
    }

    /// The one way a fault ends the run, from any phase: the fault latched
    /// and the outputs made safe first, then the report, the message and the
    /// log row.
    fn fault_end<R: Rig>(
        &mut self,
        lc: Lc<R>,
        f: FaultEnd,
        tick: &Tick,
        sink: &mut dyn FnMut(&CycleRecord),
    ) -> (After<R>, RunReport) {
        let fault = match lc {
            Lc::Inactive(i) => i.trip(f.latched),
            Lc::Active(mut a) => {
                a.begin_stop(f.latched);
                a.stopped()
            }
            Lc::Fault(x) => x,
        };
        self.deferred.emit();
        self.report.ending = Ending::Faulted {
            reason: f.latched,
            stop: f.stop,
            trip_period: f.trip_period,
            parked: f.parked,
        };
        // A ramp that ended (parked or timed out) is no new trip; anything
        // else is, with the hold it made.
        let ramp_ended = f.stop == StopKind::Ramp && f.row.is_none();
        if !ramp_ended || self.report.trips().next().is_none() {
            self.report.note_trip(f.cause, self.report.periods, f.stop);
        }
        if let Some(reason) = f.row {
            tracing::warn!(period = self.report.periods, t_s = tick.t_s, %reason, "supervisor trip");
            self.log(Phase::Fault, Some(reason), sink);
        }
        self.host_last_status(Some(f.latched));
        (After::Fault(fault), self.report)
    }

    /// The normal end: leave `Active` ([`leave_active`]), then the host's
    /// last status (idle, or the fault if making the outputs safe failed),
    /// sent once the outputs are safe.
    fn leave<R: Rig>(&mut self, lc: Lc<R>) -> (After<R>, RunReport) {
        let left = match lc {
            Lc::Active(a) => leave_active(a, self.report),
            Lc::Inactive(i) => (After::Inactive(i), self.report),
            Lc::Fault(f) => {
                let mut report = self.report;
                report.ending = faulted(f.reason(), report.periods);
                (After::Fault(f), report)
            }
        };
        let latched = match &left.0 {
            After::Fault(f) => Some(f.reason()),
            _ => None,
        };
        self.host_last_status(latched);
        self.deferred.emit();
        left
    }
}

/// The normal end of `Active` (scenario over, parked, or no park ramp):
/// outputs made safe, `Inactive`. If making them safe fails the run ends in
/// `Fault` and the report says so.
fn leave_active<R: Rig>(active: Active<R>, mut report: RunReport) -> (After<R>, RunReport) {
    match active.deactivate() {
        Ok(i) => (After::Inactive(i), report),
        Err(f) => {
            report.ending = faulted(f.reason(), report.periods);
            (After::Fault(f), report)
        }
    }
}

/// A fault where no ramp runs: the outputs were made safe at once.
fn faulted(reason: FaultReason, period: u64) -> Ending {
    Ending::Faulted {
        reason,
        stop: StopKind::Hold,
        trip_period: period,
        parked: false,
    }
}

fn at_pose(geometry: &Geometry, legs: &[f64; LEGS], pose: &Vector6, tol_m: f64) -> bool {
    match geometry.leg_lengths(&Pose::from_vector(pose)) {
        Ok(l) => legs
            .iter()
            .zip(l.iter())
            .all(|(a, b)| (a - b).abs() <= tol_m),
        Err(_) => false,
    }
}

mod host;
#[cfg(test)]
mod run_tests;

#[cfg(test)]
mod tests {
    use super::*;

    fn geometry() -> Geometry {
        stewart_kin::PlatformConfig::load(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../configs/geometry.toml"
        ))
        .unwrap()
        .geometry
    }

    /// The end of a scenario with no park ramp (planning failed, or none
    /// asked for) on a rig whose DAC is gone: making the outputs safe fails,
    /// so the run is a fault and its report must say so.
    #[test]
    fn leaving_active_when_the_outputs_cannot_be_made_safe_reports_a_fault() {
        use hal_sim::mock_rig::MockRig;
        let rig = MockRig::default();
        let log = rig.log();
        let active: Active<MockRig> = crate::lifecycle::to_active(rig);
        let report = RunReport {
            periods: 42,
            ..RunReport::new()
        };
        // A healthy rig leaves normally.
        let (after, rep) = leave_active(active, report);
        assert!(matches!(after, After::Inactive(_)));
        assert_eq!(rep.ending, Ending::Completed);
        let After::Inactive(i) = after else {
            unreachable!()
        };
        let active = i.activate().unwrap();
        log.lock().unwrap().fail_valves = true;
        let (after, rep) = leave_active(active, report);
        assert!(matches!(after, After::Fault(_)));
        match rep.ending {
            Ending::Faulted {
                reason: FaultReason::Hardware(_),
                trip_period,
                ..
            } => {
                assert_eq!(trip_period, 42)
            }
            e => panic!("the report says {e:?} after a failed safe-outputs path"),
        }
        // The enable went off all the same.
        assert!(!log.lock().unwrap().enabled);
    }

    #[test]
    fn ramp_ends_where_asked_with_zero_velocity_and_consistent_derivatives() {
        let g = geometry();
        let from = Vector6::new(0.0, 0.0, 1.17, 0.0, 0.0, 0.0);
        let to = Vector6::new(0.02, -0.01, 0.95, 0.01, 0.0, -0.02);
        let r = PoseRamp::new(&g, &from, &to, 0.05).unwrap();
        // Slowest leg at 0.05 m/s on average, times 1.5 for the smoothstep's peak.
        let a = g.leg_lengths(&Pose::from_vector(&from)).unwrap();
        let b = g.leg_lengths(&Pose::from_vector(&to)).unwrap();
        assert!((r.duration_s() - 1.5 * (b - a).amax() / 0.05).abs() < 1e-9);
        let (q0, v0, _) = r.at(0.0);
        let (q1, v1, _) = r.at(r.duration_s());
        assert!((q0 - from).amax() < 1e-12 && (q1 - to).amax() < 1e-12);
        assert!(v0.amax() == 0.0 && v1.amax() == 0.0);
        // Velocity and acceleration are the derivatives of the pose (central differences).
        let h = 1e-5;
        for k in 1..10 {
            let t = r.duration_s() * k as f64 / 10.0;
            let (qm, vm, _) = r.at(t - h);
            let (qp, vp, _) = r.at(t + h);
            let (_, v, a) = r.at(t);
            assert!(((qp - qm) / (2.0 * h) - v).amax() < 1e-6, "velocity at {t}");
            assert!(
                ((vp - vm) / (2.0 * h) - a).amax() < 1e-4,
                "acceleration at {t}"
            );
        }
        // The peak leg speed stays near the asked speed.
        let mut peak = 0.0f64;
        let mut sample = ReferenceSample::default();
        for k in 0..=100 {
            r.sample(&g, r.duration_s() * k as f64 / 100.0, &mut sample)
                .unwrap();
            peak = peak.max(sample.leg_rate_mps.amax());
        }
        assert!(peak <= 0.05 * 1.05 && peak > 0.04, "{peak}");
    }
}
