//! The runner's part of a host stream ([`Source::Host`]): the socket drained,
//! the arm input read and the watchdog ticked each period before the
//! period's read (a lost host or a failed socket is a
//! trip like any other; the local arm opened while engaged is an operator
//! stop, [`FaultReason::LocalDisarm`]), the host's requests made transitions
//! of the runner's [`Mode`], and the status datagrams carrying the runner's
//! phase. After the status, at most once a second each, the link's stranger
//! reports and the arm input's failed reads are logged: after the period's
//! valve write, never between its read and its write.

use host_link::{Fault, Phase as HostPhase};

use super::{FaultReason, Mode, Run, Source, Transition, Vector6, at_pose};
use crate::host::Request;
use afc::Controller;
use hal_traits::LEGS;

impl<C: Controller + ?Sized> Run<'_, '_, C> {
    /// A host stream's I/O for the period at `now`, done before the
    /// period's read: the datagrams waiting into the session, the arm input,
    /// the session's watchdog. Its answer goes to [`Self::host_check`] with
    /// the period's other checks.
    pub(super) fn host_receive(&mut self, now: f64) -> Result<(), FaultReason> {
        match &mut self.parts.source {
            Source::Host(h) => h.poll(now).map_err(|kind| FaultReason::HostLink { kind }),
            Source::Scripted { .. } => Ok(()),
        }
    }

    /// This period's host answer (`polled`, from [`Self::host_receive`]),
    /// among the period's checks: a failed socket or a lost host trips,
    /// except during a controlled stop (the host has no say in it then); the
    /// local arm opened is an operator stop.
    pub(super) fn host_check(
        &self,
        polled: Result<(), FaultReason>,
        stopping: bool,
    ) -> Result<(), FaultReason> {
        let Source::Host(h) = &self.parts.source else {
            return Ok(());
        };
        if stopping {
            return Ok(());
        }
        polled?;
        match h.request() {
            Request::Lost => Err(FaultReason::HostLost {
                watchdog_s: h.watchdog_s(),
            }),
            Request::Disarmed => Err(FaultReason::LocalDisarm),
            _ => Ok(()),
        }
    }

    /// What the host asks for (`None`: no host stream).
    pub(super) fn host_request(&self) -> Option<Request> {
        match &self.parts.source {
            Source::Host(h) => Some(h.request()),
            Source::Scripted { .. } => None,
        }
    }

    /// The host's request in `mode` (tracking, holding or parking its
    /// reference) at the end of the period at `now`: the next mode, or the
    /// end of the run once parked on the host's `Park` (the platform at the
    /// park pose, or `park_timeout_s` after the park began, as a scripted
    /// run's park).
    pub(super) fn host_transition(&self, mode: &Mode, now: f64) -> Transition {
        let Some(request) = self.host_request() else {
            return Transition::Continue;
        };
        let next = now + self.period_s;
        match (request, *mode) {
            (Request::Engage, Mode::Join { end_s }) if next >= end_s => Transition::To(Mode::Track),
            (Request::Engage, Mode::Hold | Mode::HostPark { .. }) => Transition::To(Mode::Track),
            (Request::Hold, Mode::Join { .. } | Mode::Track | Mode::HostPark { .. }) => {
                Transition::To(Mode::Hold)
            }
            (Request::Park, Mode::Join { .. } | Mode::Track | Mode::Hold) => {
                Transition::To(Mode::HostPark { start_s: next })
            }
            (Request::Parked, Mode::HostPark { start_s }) => {
                let limits = self.parts.supervisor.limits();
                let park = Vector6::from(limits.park_pose);
                let legs = &self.cycle.reading().leg_length_m;
                if at_pose(&self.parts.geometry, legs, &park, limits.park_tolerance_m)
                    || now - start_s > limits.park_timeout_s
                {
                    Transition::Leave
                } else {
                    Transition::Continue
                }
            }
            // Parked before this machine saw the park (a park within a period).
            (Request::Parked, _) => Transition::To(Mode::HostPark { start_s: now }),
            _ => Transition::Continue,
        }
    }

    /// A controlled stop for `reason` starts at `now`: the session is told
    /// (a controller fault of its own latched; its watchdog is off from then
    /// on), and the hold before the park ramp is returned: a lost host's or
    /// a local disarm's (`session.hold_s`; the session latched its own fault
    /// for those), none for the supervisor's other reasons.
    pub(super) fn stop_hold_s(&mut self, reason: FaultReason, now: f64) -> f64 {
        match (&mut self.parts.source, reason) {
            (Source::Host(h), FaultReason::HostLost { .. } | FaultReason::LocalDisarm) => {
                h.hold_s()
            }
            (Source::Host(h), _) => {
                h.latch_controller_fault(now);
                0.0
            }
            (Source::Scripted { .. }, _) => 0.0,
        }
    }

    /// The status datagram, when one is due, with the runner's phase in
    /// `mode`. A failed send is the next poll's trip. The pose and the leg
    /// lengths are the estimate's (the last good reading's: a read that
    /// failed part-way leaves NaN in the reading, which the host's decoder
    /// would refuse).
    pub(super) fn host_status(&mut self, mode: &Mode) {
        let r = self.cycle.reading();
        let now = r.tick.t_s;
        let (phase, fault) = mode.host_phase(now);
        if let Source::Host(h) = &mut self.parts.source {
            let legs: [f64; LEGS] = r.estimate.leg_length_m.into();
            h.status(now, phase, fault, &r.estimate.q, &legs, false);
            log_reports(h, now);
        }
    }

    /// The last status of a run, at once: parked and idle (`None`), or the
    /// fault latched.
    pub(super) fn host_last_status(&mut self, latched: Option<FaultReason>) {
        let r = self.cycle.reading();
        let (phase, fault) = match latched {
            None => (HostPhase::Idle, None),
            Some(reason) => (HostPhase::Faulted, Some(host_fault(reason))),
        };
        if let Source::Host(h) = &mut self.parts.source {
            let legs: [f64; LEGS] = r.estimate.leg_length_m.into();
            h.status(r.tick.t_s, phase, fault, &r.estimate.q, &legs, true);
        }
    }
}

impl Mode {
    /// The status's phase and fault in this mode at `now`.
    fn host_phase(&self, now: f64) -> (HostPhase, Option<Fault>) {
        match self {
            Mode::Settle { .. } => (HostPhase::Idle, None),
            Mode::Approach { .. } | Mode::Join { .. } | Mode::Track => (HostPhase::Engaged, None),
            Mode::Hold => (HostPhase::Holding, None),
            Mode::HostPark { .. } | Mode::Park { .. } => (HostPhase::Parking, None),
            Mode::Stop { trip, start_s, .. } => (
                if now < *start_s {
                    HostPhase::FaultHolding
                } else {
                    HostPhase::FaultParking
                },
                Some(host_fault(trip.reason)),
            ),
        }
    }
}

/// The status's fault for a latched reason.
fn host_fault(reason: FaultReason) -> Fault {
    match reason {
        FaultReason::HostLost { .. } => Fault::HostLost,
        FaultReason::LocalDisarm => Fault::Disarmed,
        _ => Fault::Controller,
    }
}

/// Log what the stream has to report at `now` (each rate-limited to one a
/// second by the stream): a source that is not a host, failed arm reads.
fn log_reports(h: &mut crate::host::HostStream, now: f64) {
    if let Some(r) = h.strangers(now) {
        match r.source {
            Some(from) => tracing::warn!(
                t_s = now,
                %from,
                dropped = r.count,
                "host-link: datagrams from a source that is not a configured host (configs/host.toml udp.hosts) dropped unread"
            ),
            None => tracing::warn!(
                t_s = now,
                dropped = r.count,
                "host-link: datagrams from further unlisted sources dropped unread"
            ),
        }
    }
    if let Some(a) = h.arm_report(now) {
        tracing::warn!(
            t_s = now,
            read_errors = a.read_errors,
            last = %a.fault,
            "the arm input (rig.toml gpio.arm) could not be read: each failed read counts as disarmed"
        );
    }
}

#[cfg(test)]
mod tests {
    use super::super::{PoseRamp, Trip};
    use super::*;

    /// The status of a controlled stop says holding until its ramp starts,
    /// then parking, with the fault that caused it.
    #[test]
    fn a_stops_status_holds_then_parks_and_names_its_fault() {
        let g = stewart_kin::PlatformConfig::load(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../configs/geometry.toml"
        ))
        .unwrap()
        .geometry;
        let from = Vector6::new(0.0, 0.0, 1.17, 0.0, 0.0, 0.0);
        let to = Vector6::new(0.0, 0.0, 0.95, 0.0, 0.0, 0.0);
        let ramp = PoseRamp::new(&g, &from, &to, 0.05).unwrap();
        let lost = FaultReason::HostLost { watchdog_s: 0.2 };
        let stop = |reason| Mode::Stop {
            trip: Trip { reason, period: 7 },
            ramp,
            start_s: 10.5,
        };
        let m = stop(lost);
        assert_eq!(
            m.host_phase(10.2),
            (HostPhase::FaultHolding, Some(Fault::HostLost))
        );
        assert_eq!(
            m.host_phase(10.5),
            (HostPhase::FaultParking, Some(Fault::HostLost))
        );
        assert_eq!(
            stop(FaultReason::Operator).host_phase(11.0),
            (HostPhase::FaultParking, Some(Fault::Controller))
        );
        // A local disarm's stop tells the host the session's own fault.
        assert_eq!(
            stop(FaultReason::LocalDisarm).host_phase(10.2),
            (HostPhase::FaultHolding, Some(Fault::Disarmed))
        );
        assert!(FaultReason::LocalDisarm.is_operator_stop() && !lost.is_operator_stop());
        assert_eq!(
            FaultReason::LocalDisarm.stop_kind(),
            crate::supervisor::StopKind::Ramp
        );
        assert_eq!(Mode::Hold.host_phase(0.0), (HostPhase::Holding, None));
        assert_eq!(
            Mode::Settle { left: 0 }.host_phase(0.0),
            (HostPhase::Idle, None)
        );
        // The ramp does not move before its start: the hold.
        let (q, v, _) = ramp.at(10.2 - 10.5);
        assert_eq!((q, v), (from, Vector6::zeros()));
        // A lost host and a failed socket park, like an operator stop.
        assert_eq!(lost.stop_kind(), crate::supervisor::StopKind::Ramp);
        let link = FaultReason::HostLink {
            kind: std::io::ErrorKind::ConnectionReset,
        };
        assert_eq!(link.stop_kind(), crate::supervisor::StopKind::Ramp);
    }
}
