//! Why the supervisor tripped and how the platform stops for it.
//!
//! A [`FaultReason`] names what failed, where (leg 1..6 in its message) and by
//! how much, so an operator reads the cause from one line; [`StopKind`]
//! splits the reasons into those whose feedback can still be steered on
//! (ramp to park) and those whose cannot (hold).

use afc::Reading;
use hal_traits::{ChannelKind, HalError};

/// How the platform is stopped after a trip.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopKind {
    /// Feedback is trusted: ramp to the park pose, then null and enable off.
    Ramp,
    /// Feedback is not trusted: null at once (cylinders lock), enable off.
    Hold,
}

/// Why the supervisor tripped. Legs are 0-based in the value, 1-based in
/// the message.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum FaultReason {
    /// A channel read or write failed.
    #[error("hardware: {0}")]
    Hardware(HalError),
    /// A reading is NaN or infinite.
    #[error("{kind} reading of leg {} is not finite", leg + 1)]
    NotFinite {
        /// Which sensor.
        kind: ChannelKind,
        /// The leg.
        leg: usize,
    },
    /// A reading is outside its plausible band.
    #[error("{kind} reading of leg {} is {value:.4}, outside [{min}, {max}]", leg + 1)]
    OutOfRange {
        /// Which sensor.
        kind: ChannelKind,
        /// The leg.
        leg: usize,
        /// The reading (V or A).
        value: f64,
        /// Band minimum.
        min: f64,
        /// Band maximum.
        max: f64,
    },
    /// A valve's supply pressure is outside its plausible band: below it the
    /// leg has lost its supply (it can no longer be steered; at null its
    /// trapped oil still holds it), above it the transducer or the relief
    /// valve has failed.
    #[error("leg {} supply pressure {:.1} bar is {} {:.1} bar{}", leg + 1, pressure_pa * 1e-5, if *lost { "below" } else { "above" }, limit_pa * 1e-5, if *lost { ": supply lost" } else { ": transducer or relief valve fault" })]
    SupplyPressure {
        /// The leg.
        leg: usize,
        /// The reading, Pa.
        pressure_pa: f64,
        /// The bound it crossed, Pa.
        limit_pa: f64,
        /// Below the band (true) or above it.
        lost: bool,
    },
    /// Without supply transducers: the leg force has fallen short of what the
    /// nominal hydraulic model predicts for the commands written, the way it
    /// does when the valve's P port is at return pressure.
    #[error("leg {} force changed {:.0} N against the nominal model over {periods} periods ({:.0} N if the P port were at return pressure; evidence {evidence_nats:.1} nats): supply lost?", leg + 1, residual_n, expected_n)]
    SupplyLost {
        /// The leg.
        leg: usize,
        /// Measured minus predicted force change over the window, N.
        residual_n: f64,
        /// The same, predicted for a lost supply, N.
        expected_n: f64,
        /// Window, periods.
        periods: u32,
        /// Log-likelihood ratio "supply lost vs healthy", nats.
        evidence_nats: f64,
    },
    /// A chamber pressure is outside what the hydraulics can produce: the
    /// transducer (or its wiring) has failed.
    #[error("leg {} {} pressure {:.1} bar is outside [{:.1}, {:.1}] bar: transducer fault", leg + 1, if *rod { "rod-side" } else { "cap-side" }, pressure_pa * 1e-5, range_pa[0] * 1e-5, range_pa[1] * 1e-5)]
    ChamberPressure {
        /// The leg.
        leg: usize,
        /// Rod side (true) or cap side.
        rod: bool,
        /// The reading, Pa.
        pressure_pa: f64,
        /// The plausible band, Pa.
        range_pa: [f64; 2],
    },
    /// A leg length jumped faster than the leg can move.
    #[error("leg {} length changed by {:.2} mm in one period (at most {:.2} mm possible)", leg + 1, delta_m * 1e3, max_m * 1e3)]
    RateOfChange {
        /// The leg.
        leg: usize,
        /// The change, m.
        delta_m: f64,
        /// The largest plausible change, m.
        max_m: f64,
    },
    /// An LVDT does not move although it should.
    #[error("LVDT of leg {} is stuck: {}", leg + 1, StuckEvidence(self))]
    Stuck {
        /// The leg.
        leg: usize,
        /// Tripped on identical readings (true) or on no motion while commanded.
        identical: bool,
        /// Identical readings in a row at the trip (0 for the commanded-window rule).
        periods: u32,
        /// |leg speed| over the readings before the identical run, m/s
        /// (0 when there was no motion evidence).
        speed_m_per_s: f64,
        /// Accumulated evidence "frozen vs live", nats (0: not the evidence rule).
        evidence_nats: f64,
    },
    /// |force| beyond what the cylinder can produce.
    #[error("leg {} force {force_n:.0} N is implausible (|F| <= {max_n:.0} N)", leg + 1)]
    Force {
        /// The leg.
        leg: usize,
        /// The force, N.
        force_n: f64,
        /// The limit, N.
        max_n: f64,
    },
    /// Forward kinematics failed or left a large residual.
    #[error("forward kinematics residual {:.3} mm exceeds {:.3} mm (inconsistent leg lengths)", residual_m * 1e3, max_m * 1e3)]
    FkResidual {
        /// The residual, m (infinite if FK did not converge).
        residual_m: f64,
        /// The limit, m.
        max_m: f64,
    },
    /// A leg is in the soft end-stop zone and going deeper, or is asked to.
    #[error("leg {} at {length_m:.4} m is in the soft end-stop zone (limit {limit_m:.4} m){}", leg + 1, if *reference { ": the reference asks for it" } else { " and moving into it" })]
    SoftEndStop {
        /// The leg.
        leg: usize,
        /// The offending length (measured or desired), m.
        length_m: f64,
        /// The zone's boundary, m.
        limit_m: f64,
        /// The reference (true) or the measured leg (false) is in the zone.
        reference: bool,
    },
    /// Leg following error over the limit.
    #[error("leg {} following error {:.2} mm exceeds {:.2} mm", leg + 1, error_m * 1e3, max_m * 1e3)]
    FollowingError {
        /// The leg.
        leg: usize,
        /// Measured minus desired, m.
        error_m: f64,
        /// The limit, m.
        max_m: f64,
    },
    /// Too many consecutive missed deadlines.
    #[error("{consecutive} consecutive control periods missed (last wake-up {:.3} ms late)", late_s * 1e3)]
    DeadlineMisses {
        /// Consecutive misses.
        consecutive: u32,
        /// Lateness of the last wake-up, s.
        late_s: f64,
    },
    /// One wake-up came too late for the loop to steer on: it missed
    /// `deadline_misses_max` periods or more, or its lateness beyond its own
    /// period exceeds the time a leg at `max_leg_speed_m_per_s` needs to
    /// cross the soft end-stop zone.
    #[error("control loop stalled: one wake-up {:.1} ms after its period, {missed} periods missed (at most {:.1} ms and fewer than {misses_max} periods allowed)", extra_s * 1e3, max_s * 1e3)]
    LoopStall {
        /// Periods missed in that wake-up.
        missed: u32,
        /// Time beyond one period since the previous wake-up, s.
        extra_s: f64,
        /// The time bound, s.
        max_s: f64,
        /// `deadline_misses_max`.
        misses_max: u32,
    },
    /// The controlled stop did not reach the park pose in time.
    #[error("park pose not reached within {timeout_s:.1} s")]
    ParkTimeout {
        /// The timeout, s.
        timeout_s: f64,
    },
    /// The calibration could not be used (missing, malformed, too old).
    #[error("calibration refused")]
    Calibration,
    /// The polarity and identity test refused the start
    /// ([`crate::polarity`]).
    #[error("{0}")]
    Polarity(crate::polarity::PolarityError),
    /// The per-cycle log could not be written (disk full, device gone):
    /// the run's record is lost, so the run stops (a controlled stop).
    #[error("the run log cannot be written (the writer stopped: see the warning above)")]
    LogFailed,
    /// An operator stop.
    #[error("stop requested by the operator")]
    Operator,
    /// An operator stop by the rig's arm input (`rig.toml` `gpio.arm`): it
    /// opened while the host's stream was engaged or holding (the session
    /// latched `Fault::Disarmed`).
    #[error(
        "operator stop (local disarm): the arm input opened while the host's stream was engaged"
    )]
    LocalDisarm,
    /// The host stream's watchdog: no valid setpoint for `watchdog_s` while
    /// engaged or holding (`configs/host.toml` `session.watchdog_ms`).
    #[error("host lost: no valid setpoint for more than {:.0} ms (watchdog)", watchdog_s * 1e3)]
    HostLost {
        /// The watchdog time, s.
        watchdog_s: f64,
    },
    /// The host stream's socket failed.
    #[error("host link: the UDP socket failed ({kind})")]
    HostLink {
        /// The OS error kind.
        kind: std::io::ErrorKind,
    },
    /// A leg's LVDT noise, measured over the run, is well above what the
    /// stuck detector assumes (`supervisor.lvdt_noise_excess = "fault"`;
    /// see [`crate::noise`]).
    #[error("leg {}'s LVDT noise is {:.3} mm rms, over {:.0} times the {:.3} mm the stuck detector assumes (supervisor.lvdt_noise_rms_mm): its statistics no longer hold", leg + 1, rms_m * 1e3, crate::noise::EXCESS_FACTOR, assumed_m * 1e3)]
    LvdtNoise {
        /// The leg, 0-based.
        leg: usize,
        /// The noise measured, m rms.
        rms_m: f64,
        /// What the detector assumes, m rms.
        assumed_m: f64,
    },
    /// The control software failed (reference, ramp or controller step).
    #[error("control software: {0}")]
    Software(&'static str),
}

impl crate::lifecycle::LatchReason for FaultReason {
    fn hardware(e: HalError) -> Self {
        FaultReason::Hardware(e)
    }
    fn operator() -> Self {
        FaultReason::Operator
    }
}

impl FaultReason {
    /// A failed [`Reading::read`] as a trip: `None` for a non-finite value
    /// (the reading names the channel and [`crate::supervisor::Supervisor::check`] trips on
    /// it), a hardware fault for anything else.
    pub fn from_read(reading: &Reading, e: HalError) -> Option<Self> {
        match reading.non_finite {
            Some(_) => None,
            None => Some(FaultReason::Hardware(e)),
        }
    }

    /// Whether this is an operator's stop (a stop signal, or the arm input
    /// opened), not a fault of the rig, the host or the software: reported
    /// as such (`afc-rig run`'s "OPERATOR STOP"), with the same controlled
    /// stop and exit code.
    pub fn is_operator_stop(&self) -> bool {
        matches!(self, FaultReason::Operator | FaultReason::LocalDisarm)
    }

    /// How to stop for this reason.
    pub fn stop_kind(&self) -> StopKind {
        match self {
            // A leg moving into its end stop is locked at once (nulled
            // spools stop it within the zone); a reference that would go
            // there is steered away from.
            FaultReason::SoftEndStop {
                reference: true, ..
            }
            | FaultReason::FollowingError { .. }
            | FaultReason::DeadlineMisses { .. }
            | FaultReason::LogFailed
            // The sensor still reads: park on it.
            | FaultReason::LvdtNoise { .. }
            | FaultReason::Operator
            | FaultReason::LocalDisarm
            // Nothing is wrong with the platform: park it.
            | FaultReason::HostLost { .. }
            | FaultReason::HostLink { .. } => StopKind::Ramp,
            _ => StopKind::Hold,
        }
    }
}

/// Formats the evidence of a [`FaultReason::Stuck`] (no allocation).
struct StuckEvidence<'a>(&'a FaultReason);

impl core::fmt::Display for StuckEvidence<'_> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let FaultReason::Stuck {
            identical,
            periods,
            speed_m_per_s,
            evidence_nats,
            ..
        } = *self.0
        else {
            return Ok(());
        };
        if !identical {
            write!(f, "no motion under a hard valve command")
        } else if evidence_nats > 0.0 {
            write!(
                f,
                "identical readings for {periods} periods while the leg was last seen moving at {:.0} mm/s (evidence {evidence_nats:.1} nats)",
                speed_m_per_s * 1e3
            )
        } else {
            write!(
                f,
                "identical readings for {periods} periods (at-rest rule, last seen moving at {:.0} mm/s)",
                speed_m_per_s * 1e3
            )
        }
    }
}
