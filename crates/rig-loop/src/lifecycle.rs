//! The rig's lifecycle as types: `Configured -> Calibrating -> Inactive ->
//! Active -> Fault`, where each state owns the rig and offers only what is
//! allowed in it.
//!
//! - [`Configured`]: the hardware is open; valves were nulled and the enable
//!   switched off on entry. Nothing else.
//! - [`Calibrating`]: the calibration is being established (loaded and
//!   checked, or measured): sensors may be read, valves stay null, enable off.
//! - [`Inactive`]: sensors read and supervised every period; valves null,
//!   enable off.
//! - [`Active`]: enable on; the only state with a method that writes a valve
//!   command ([`Active::write_valves`]: a control loop is given it as its
//!   valve write), and none that switches the enable. A controlled
//!   stop (the ramp to the park pose after a trip) is the last phase of
//!   `Active`: the fault is already latched ([`Active::latched`]) and the loop
//!   tracks the park ramp instead of its reference.
//! - [`Fault`]: valves null, enable off, the reason latched. Only
//!   [`Fault::reset`], called explicitly, leaves it.
//!
//! The rig itself is private to these types, so code outside `Active` has no
//! way to reach `write_valves`: a non-null command outside `Active` does not
//! compile. Entering `Inactive`, `Calibrating` or `Fault` writes the null
//! command and switches the enable off, in that order.
//!
//! ```compile_fail,E0599
//! // Everything a valve write needs is in scope (the trait too), so the one
//! // error is that `Inactive` has no way to write a valve command:
//! use rig_loop::lifecycle::Inactive;
//! use hal_traits::{HalError, Rig, ValveCommand, ValveOutputs};
//! fn f<R: Rig>(mut s: Inactive<R, HalError>) {
//!     let _ = s.write_valves(&ValveCommand::NULL);
//! }
//! ```
//!
//! The reason a fault latches is the caller's type ([`LatchReason`]): the
//! states know only that a hardware error and an operator stop are reasons.
//! The states are the rig's, not Linux's: they run over any [`Rig`] (the
//! simulated plant, a recording mock, a rig PC's backends).
//!
//! ```
//! use rig_loop::lifecycle::{Configured, LatchReason};
//! use hal_sim::mock_rig::MockRig;
//! use hal_traits::{HalError, ValveCommand};
//!
//! #[derive(Debug, Clone, Copy, PartialEq)]
//! enum Why { Operator, Hardware(HalError) }
//! impl LatchReason for Why {
//!     fn hardware(e: HalError) -> Self { Why::Hardware(e) }
//!     fn operator() -> Self { Why::Operator }
//! }
//!
//! let rig = MockRig::default();
//! let log = rig.log();
//! let cfg = Configured::<_, Why>::new(rig).unwrap();
//! let mut active = cfg.start_calibration().unwrap().accept().unwrap().activate().unwrap();
//! active.write_valves(&ValveCommand::new([1.0; 6]).unwrap()).unwrap();
//! let fault = active.trip(Why::Operator);
//! assert_eq!(fault.reason(), Why::Operator);
//! assert_eq!(log.lock().unwrap().last_valves, ValveCommand::NULL);
//! ```

use hal_traits::{HalError, LegSensors, Rig, Tick, ValveCommand, ValveOutputs};

use core::marker::PhantomData;

/// What a fault latches: the caller's reason type (the supervisor's reasons in
/// [`crate::states`]). The states need only two of them: a failed channel, and the
/// operator stop a controlled stop ends with when nothing else was latched.
pub trait LatchReason: Copy + core::fmt::Debug {
    /// A channel read or write failed.
    fn hardware(e: HalError) -> Self;
    /// The operator asked for the stop.
    fn operator() -> Self;
}

/// The state names, for logs and status lines.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StateName {
    /// Configured.
    Configured,
    /// Calibrating.
    Calibrating,
    /// Inactive.
    Inactive,
    /// Active (running).
    Active,
    /// Active, stopping: a fault is latched and the park ramp runs.
    Stopping,
    /// Fault.
    Fault,
}

impl core::fmt::Display for StateName {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            StateName::Configured => "configured",
            StateName::Calibrating => "calibrating",
            StateName::Inactive => "inactive",
            StateName::Active => "active",
            StateName::Stopping => "active (controlled stop)",
            StateName::Fault => "fault",
        })
    }
}

/// Null the valves, then drop the enable. Both are attempted even if the first
/// fails (the enable is the independent path that must not depend on the DAC);
/// the first error is returned.
fn make_safe<R: ValveOutputs>(rig: &mut R) -> Result<(), HalError> {
    let a = rig.write_valves(&ValveCommand::NULL);
    let b = rig.set_valve_enable(false);
    a.and(b)
}

/// Make the outputs safe once more and latch `reason`.
fn fault<R: ValveOutputs, E>(mut rig: R, reason: E) -> Fault<R, E> {
    let safe = make_safe(&mut rig);
    Fault {
        rig,
        reason,
        safe_error: safe.err(),
    }
}

/// Make the outputs safe and enter the state `next` builds; if that fails,
/// `Fault` with the hardware error.
fn enter<R: ValveOutputs, E: LatchReason, S>(
    mut rig: R,
    next: impl FnOnce(R) -> S,
) -> Result<S, Fault<R, E>> {
    match make_safe(&mut rig) {
        Ok(()) => Ok(next(rig)),
        Err(e) => Err(fault(rig, E::hardware(e))),
    }
}

macro_rules! sensing {
    ($t:ident) => {
        impl<R: Rig, E: LatchReason> $t<R, E> {
            /// The sensors alone, as a [`LegSensors`] for `afc`'s
            /// `Reading::read` and `ControlLoop::sense`: the rig behind a
            /// type that offers nothing else, so no valve output is
            /// reachable through it.
            pub fn sensors(&mut self) -> impl LegSensors + '_ {
                &mut self.rig
            }
            /// Wait for the next period (and toggle the watchdog heartbeat).
            pub fn wait_next_period(&mut self) -> Result<Tick, HalError> {
                let t = self.rig.wait_next_period()?;
                self.rig.heartbeat()?;
                Ok(t)
            }
            /// The control period, s.
            pub fn period_s(&self) -> f64 {
                self.rig.period_s()
            }
            /// Trip into `Fault` (null, enable off, reason latched).
            pub fn trip(self, reason: E) -> Fault<R, E> {
                fault(self.rig, reason)
            }
        }
    };
}

/// Hardware open, outputs safe.
#[derive(Debug)]
pub struct Configured<R, E> {
    rig: R,
    why: PhantomData<fn() -> E>,
}

impl<R: Rig, E: LatchReason> Configured<R, E> {
    /// Take the rig: null the valves and switch the enable off. If that fails
    /// the rig is handed back with the error: nothing may run on it.
    pub fn new(mut rig: R) -> Result<Self, (R, HalError)> {
        match make_safe(&mut rig) {
            Ok(()) => Ok(Configured {
                rig,
                why: PhantomData,
            }),
            Err(e) => Err((rig, e)),
        }
    }

    /// Go on to establish the calibration.
    pub fn start_calibration(self) -> Result<Calibrating<R, E>, Fault<R, E>> {
        enter(self.rig, |rig| Calibrating {
            rig,
            why: PhantomData,
        })
    }
}
sensing!(Configured);

/// Establishing the calibration: sensors only.
#[derive(Debug)]
pub struct Calibrating<R, E> {
    rig: R,
    why: PhantomData<fn() -> E>,
}

impl<R: Rig, E: LatchReason> Calibrating<R, E> {
    /// The calibration was found good: go to `Inactive`.
    pub fn accept(self) -> Result<Inactive<R, E>, Fault<R, E>> {
        enter(self.rig, inactive)
    }
}
sensing!(Calibrating);

/// Sensors supervised, valves null, enable off.
#[derive(Debug)]
pub struct Inactive<R, E> {
    rig: R,
    why: PhantomData<fn() -> E>,
}

/// `Inactive` on `rig`, whose outputs were just made safe.
fn inactive<R, E>(rig: R) -> Inactive<R, E> {
    Inactive {
        rig,
        why: PhantomData,
    }
}

impl<R: Rig, E: LatchReason> Inactive<R, E> {
    /// Switch the enable on (valves still null) and go `Active`.
    pub fn activate(mut self) -> Result<Active<R, E>, Fault<R, E>> {
        let r = self
            .rig
            .write_valves(&ValveCommand::NULL)
            .and_then(|_| self.rig.set_valve_enable(true));
        match r {
            Ok(()) => Ok(Active {
                rig: self.rig,
                latched: None,
                last: ValveCommand::NULL,
            }),
            Err(e) => Err(self.trip(E::hardware(e))),
        }
    }
}
sensing!(Inactive);

/// Enable on, commands written.
///
/// A valve command is written through [`Active::write_valves`] (which keeps
/// the last one for the supervisor's demand check); the enable is this
/// state's entry ([`Inactive::activate`]) and its exits (`trip`, `stopped`,
/// `deactivate`), nothing else. A control loop gets the write as
/// `|c| active.write_valves(c)` and the sensors as [`Active::sensors`]:
///
/// ```
/// use rig_loop::states::Active;
/// use hal_traits::{HalError, LegSensors, Rig, SensorFrame, ValveCommand, ValveOutputs};
/// fn period<R: Rig>(a: &mut Active<R>) -> Result<(), HalError> {
///     a.sensors().read(&mut SensorFrame::default())?;
///     let mut write = |c: &ValveCommand| a.write_valves(c);
///     write(&ValveCommand::NULL)?;
///     a.wait_next_period().map(|_| ())
/// }
/// ```
///
/// The same with the valve enable asked of `Active` does not compile
/// (`Active` is no `ValveOutputs` and has no such method of its own; the
/// trait is in scope). Stable rustdoc does not check the error code: each
/// body below is the passing one above with the one forbidden call added,
/// so that call is what fails,
///
/// ```compile_fail,E0599
/// use rig_loop::states::Active;
/// use hal_traits::{HalError, LegSensors, Rig, SensorFrame, ValveCommand, ValveOutputs};
/// fn period<R: Rig>(a: &mut Active<R>) -> Result<(), HalError> {
///     a.sensors().read(&mut SensorFrame::default())?;
///     a.set_valve_enable(true)?;
///     a.wait_next_period().map(|_| ())
/// }
/// ```
///
/// nor of its sensors (a `LegSensors` and nothing else):
///
/// ```compile_fail,E0599
/// use rig_loop::states::Active;
/// use hal_traits::{HalError, LegSensors, Rig, SensorFrame, ValveCommand, ValveOutputs};
/// fn period<R: Rig>(a: &mut Active<R>) -> Result<(), HalError> {
///     a.sensors().read(&mut SensorFrame::default())?;
///     a.sensors().set_valve_enable(true)?;
///     a.wait_next_period().map(|_| ())
/// }
/// ```
#[derive(Debug)]
pub struct Active<R, E> {
    rig: R,
    latched: Option<E>,
    last: ValveCommand,
}

impl<R: Rig, E: LatchReason> Active<R, E> {
    /// Write a valve command (the only way to move a valve).
    pub fn write_valves(&mut self, cmd: &ValveCommand) -> Result<(), HalError> {
        self.rig.write_valves(cmd)?;
        self.last = *cmd;
        Ok(())
    }

    /// The last command written.
    pub fn last_command(&self) -> &ValveCommand {
        &self.last
    }

    /// Latch `reason` and begin the controlled stop: the loop keeps running in
    /// `Active` but must track the park ramp; finish with [`Active::stopped`].
    /// A reason already latched is kept (the first fault is the cause).
    pub fn begin_stop(&mut self, reason: E) {
        if self.latched.is_none() {
            self.latched = Some(reason);
        }
    }

    /// The latched fault, if a controlled stop is under way.
    pub fn latched(&self) -> Option<E> {
        self.latched
    }

    /// Which state this is, for logs.
    pub fn name(&self) -> StateName {
        if self.latched.is_some() {
            StateName::Stopping
        } else {
            StateName::Active
        }
    }

    /// The controlled stop is over (park reached, or given up): null, enable
    /// off, `Fault` with the latched reason.
    pub fn stopped(self) -> Fault<R, E> {
        let reason = self.latched.unwrap_or_else(E::operator);
        self.trip(reason)
    }

    /// Leave `Active` normally (no fault): null, enable off.
    pub fn deactivate(self) -> Result<Inactive<R, E>, Fault<R, E>> {
        if let Some(r) = self.latched {
            return Err(self.trip(r));
        }
        enter(self.rig, inactive)
    }
}
sensing!(Active);

/// Latched fault: valves null, enable off.
#[derive(Debug)]
pub struct Fault<R, E> {
    rig: R,
    reason: E,
    safe_error: Option<HalError>,
}

impl<R: Rig, E: LatchReason> Fault<R, E> {
    /// Why.
    pub fn reason(&self) -> E {
        self.reason
    }

    /// If making the outputs safe itself failed, the error (the operator must
    /// be told: the hardware interlock is then the only barrier).
    pub fn safe_error(&self) -> Option<HalError> {
        self.safe_error
    }

    /// The sensors alone (a fault still shows what the platform does).
    pub fn sensors(&mut self) -> impl LegSensors + '_ {
        &mut self.rig
    }

    /// Wait for the next period (heartbeat stops: the watchdog drops the
    /// interlock too).
    pub fn wait_next_period(&mut self) -> Result<Tick, HalError> {
        self.rig.wait_next_period()
    }

    /// The explicit reset: outputs made safe again, then `Inactive`. The caller
    /// decides that the cause is gone; the supervisor will trip again if not.
    pub fn reset(mut self) -> Result<Inactive<R, E>, Fault<R, E>> {
        match make_safe(&mut self.rig) {
            Ok(()) => Ok(inactive(self.rig)),
            Err(e) => {
                self.safe_error = Some(e);
                Err(self)
            }
        }
    }
}

/// The lifecycle's test rig taken to `Active` (the runner's tests too).
#[cfg(test)]
pub(crate) use tests::to_active;

#[cfg(test)]
mod tests {
    use super::*;
    use hal_sim::mock_rig::MockRig;

    /// A stand-in for the supervisor's reasons.
    #[derive(Debug, Clone, Copy, PartialEq)]
    enum Why {
        Operator,
        Hardware(HalError),
        FollowingError { leg: usize },
    }
    impl LatchReason for Why {
        fn hardware(e: HalError) -> Self {
            Why::Hardware(e)
        }
        fn operator() -> Self {
            Why::Operator
        }
    }
    type Inactive<R> = super::Inactive<R, Why>;
    type Configured<R> = super::Configured<R, Why>;
    use hal_traits::{Channel, ChannelKind, FaultKind, LEGS};

    /// `rig` taken through every state up to `Active` (the runner's tests
    /// too).
    pub(crate) fn to_active<R: Rig + core::fmt::Debug, E: LatchReason>(
        rig: R,
    ) -> super::Active<R, E> {
        activate_from(super::Configured::new(rig).unwrap())
    }

    fn activate_from<R: Rig + core::fmt::Debug, E: LatchReason>(
        c: super::Configured<R, E>,
    ) -> super::Active<R, E> {
        c.start_calibration()
            .unwrap()
            .accept()
            .unwrap()
            .activate()
            .unwrap()
    }

    #[test]
    fn every_entry_to_a_safe_state_nulls_then_disables() {
        let rig = MockRig::default();
        let log = rig.log();
        let c = Configured::new(rig).unwrap();
        {
            let l = log.lock().unwrap();
            assert_eq!(l.events, vec!["valves 0", "enable false"]);
        }
        let mut a = activate_from(c);
        a.write_valves(&ValveCommand::new([2.0; LEGS]).unwrap())
            .unwrap();
        let i = a.deactivate().unwrap();
        let l = log.lock().unwrap().events.clone();
        let tail: Vec<&str> = l.iter().rev().take(5).rev().map(|s| s.as_str()).collect();
        assert_eq!(
            tail,
            vec![
                "valves 0",
                "enable true",
                "valves 2",
                "valves 0",
                "enable false"
            ]
        );
        drop(i);
    }

    /// Every wait for a period toggles the heartbeat, in every state that
    /// waits, so no backend's watchdog line is left to a caller's memory.
    #[test]
    fn every_wait_for_a_period_beats_the_heartbeat() {
        let rig = MockRig::default();
        let log = rig.log();
        let mut cal = Configured::new(rig).unwrap().start_calibration().unwrap();
        cal.wait_next_period().unwrap();
        let mut inactive = cal.accept().unwrap();
        inactive.wait_next_period().unwrap();
        let mut active = inactive.activate().unwrap();
        active.wait_next_period().unwrap();
        active.wait_next_period().unwrap();
        let l = log.lock().unwrap();
        assert_eq!((l.ticks, l.heartbeats), (4, 4));
    }

    #[test]
    fn stop_latches_the_first_reason_and_reset_is_explicit() {
        let rig = MockRig::default();
        let log = rig.log();
        let mut a = to_active(rig);
        assert_eq!(a.name(), StateName::Active);
        let first = Why::FollowingError { leg: 1 };
        a.begin_stop(first);
        a.begin_stop(Why::Operator);
        assert_eq!(a.name(), StateName::Stopping);
        // The park ramp still writes commands in Active.
        a.write_valves(&ValveCommand::new([-1.0; LEGS]).unwrap())
            .unwrap();
        let f = a.stopped();
        assert_eq!(f.reason(), first);
        assert!(!log.lock().unwrap().enabled);
        assert_eq!(log.lock().unwrap().last_valves, ValveCommand::NULL);
        // Deactivating with a latched fault cannot skip Fault.
        let mut a = to_active(MockRig::default());
        a.begin_stop(Why::Operator);
        assert!(a.deactivate().is_err());
        // Reset goes to Inactive, not Active.
        let i: Inactive<MockRig> = f.reset().unwrap();
        drop(i);
    }

    #[test]
    fn a_failing_dac_still_drops_the_enable() {
        let rig = MockRig::default();
        let log = rig.log();
        let mut a = to_active(rig);
        log.lock().unwrap().fail_valves = true;
        let e = a
            .write_valves(&ValveCommand::new([3.0; LEGS]).unwrap())
            .unwrap_err();
        let f = a.trip(Why::Hardware(e));
        assert_eq!(
            f.reason(),
            Why::Hardware(HalError::Write {
                channel: Channel::leg(ChannelKind::Valve, 0),
                fault: FaultKind::Bus
            })
        );
        // The null write failed too, but the enable went off.
        assert!(f.safe_error().is_some());
        assert!(!log.lock().unwrap().enabled);
    }
}
