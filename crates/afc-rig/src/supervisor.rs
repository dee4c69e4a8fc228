//! The safety supervisor: every period, before a command is written, it checks
//! what the sensors say and what the loop wants, and trips on the first thing
//! that is wrong. A trip is a [`FaultReason`] that says what, where (leg 1..6)
//! and by how much; the lifecycle latches it (see [`hal_linux::lifecycle`]).
//!
//! Checks, in the order they run:
//!
//! | check | trips when | stop |
//! |---|---|---|
//! | hardware | a read or write of a channel failed | hold |
//! | NaN | an LVDT or Hall reading is not finite | hold |
//! | stall | one wake-up missed `deadline_misses_max` periods or more, or came later than `soft_end_stop_mm / max_leg_speed_m_per_s` after its period (a leg at top speed crosses the soft end-stop zone in that time); first after NaN, since every check below assumes the loop's timing | hold |
//! | range | a raw LVDT voltage or Hall current is outside its plausible band | hold |
//! | supply pressure | a valve's P-port pressure is below `[supply_pressure].range_bar` (supply lost) or above it (transducer or relief fault); only on rigs with supply transducers | hold |
//! | chamber pressure | a cap- or rod-side pressure is not finite or outside `[chamber_pressure].range_bar` (transducer fault); only on rigs with chamber transducers | hold |
//! | rate of change | a leg length moved more than `max_leg_speed * T + noise` in one period | hold |
//! | stuck | during a run of bit-identical LVDT readings the evidence "frozen vs live" reaches `ln(1 / stuck_false_alarm_per_sample)` (below), or the run reaches `stuck_rest_identical_samples` (default [`STUCK_IDENTICAL_SAMPLES`]; at rest), or the reading stays inside its noise band for `stuck_window_s` while its valve is commanded harder than `stuck_min_command_v` | hold |
//! | force | `|F|` from the Hall channel exceeds `force_max_n` | hold |
//! | FK residual | forward kinematics cannot explain the six lengths to `fk_residual_max` | hold |
//! | supply residual | without supply transducers (`[supervisor.supply_residual]`): over the last 5 periods a leg's force has fallen short of the nominal model's prediction for the commands written the way a P port at return pressure would make it, at 15 nats of evidence | hold |
//! | soft end stop | a leg is inside the end-stop zone and still moving into it (hold: lock it before the mechanical stop), or the reference asks for a length inside the zone (ramp; the approach, the park ramp and a stop's ramp start at the measured pose, possibly in the zone, and are not checked) | hold / ramp |
//! | following error | `|l - l_d| > following_error_max` on a leg | ramp |
//! | deadlines | `deadline_misses_max` periods were missed over consecutive late wake-ups | ramp |
//!
//! *Hold* means the feedback cannot be trusted, so nothing is steered: valves
//! null at once (critically centred spools lock the cylinders, the platform
//! stays where it is), then valve enable off. *Ramp* means the feedback is good
//! and the platform is driven to the park pose at `park_speed` before the
//! valves are nulled and the enable dropped.
//!
//! ## Stuck LVDT: evidence, not a count
//!
//! A frozen converter (hung ADC, dead driver, stale file) repeats its last
//! code forever; a live one repeats it only by chance. During a run of
//! bit-identical raw readings on a leg the supervisor adds, per sample, the
//! log-likelihood ratio `-ln P(identical | live)` (frozen: P = 1) and resets
//! the sum on any change (impossible when frozen). It trips when the sum
//! reaches `ln(1 / P_fa)`, `P_fa = stuck_false_alarm_per_sample` (1e-12:
//! 27.6 nats).
//!
//! *Live likelihood.* With white noise sigma (`lvdt_noise_rms_mm`) per
//! sample, two consecutive readings of a leg that moved `d` in the period are
//! identical only if the noise difference (rms `sigma_d = sqrt(2) sigma`)
//! cancels the motion to within the quantisation step, bounded here by
//! `lvdt_noise_band_mm` (0.05 mm, 5 LSB of the 16-bit converter): P <=
//! Phi(-z) <= 1/2 exp(-z^2/2), z = (d - band) / sigma_d, i.e. `z^2/2 + ln 2`
//! nats per sample; z <= 0 gives nothing. The noise differences of
//! consecutive pairs are negatively correlated (-1/2), so by Slepian's
//! inequality the product of the per-sample bounds bounds the run.
//!
//! *Motion evidence* `d`, conservative, from what the LVDT itself showed
//! before the run (not the reference: a reference does not prove motion):
//! the mean speed `|v_w|` over the last `M` periods that end at the reading
//! which then repeats, less (1) its noise at the same false-alarm quantile,
//! `z_v sqrt(2) sigma / L` with `exp(-z_v^2/2) = P_fa` (7.4 sigma), (2) the
//! lag of a mean over a window of length `L = M T` if the leg decelerates at
//! up to `a = stuck_max_decel_m_per_s2`: `a L / 2`, and (3) the deceleration
//! since: `a t`. `d` is that speed floor at the end of the period times T
//! (0 once it reaches 0). `M` minimises (1) + (2): `L = sqrt(2 sqrt(2) z_v
//! sigma / a)`, 7.9 ms for the shipped figures (8 periods at 1 kHz, 1 at
//! 100 Hz), at most 31 periods. The deceleration bound is an assumption about
//! the machine, not a law: a hydraulic leg can brake much harder (full supply
//! on ~40 kg is ~200 m/s^2). It must be at least the shaper's largest
//! single-axis acceleration limit (`configs/shaping.toml`, checked at
//! start-up by `app::common::check_stuck_decel`); shaped motion on several
//! axes at once can still brake one leg harder than that. A leg braking
//! harder than `a` to a standstill within a few periods could false-trip a
//! live sensor: a hold, the safe side.
//!
//! *False alarms.* At most `P_fa` from the likelihood and `P_fa` from the
//! velocity margin per leg and sample: 2e-12 x 6 legs x 1000 /s = 1.2e-8 per
//! second at 1 kHz, one false trip in 2.6 years of continuous running.
//!
//! *At rest there is no motion evidence*, and a frozen reading is
//! indistinguishable from a live one until chance would have changed it: a
//! live LVDT at rest repeats its code with probability p <= LSB / (sqrt(2 pi)
//! sigma) = 0.125 per sample, so the at-rest rule trips on
//! [`STUCK_IDENTICAL_SAMPLES`] = 25 identical readings (p^25 <= 1e-12 for p up
//! to 0.33, i.e. with noise down to 0.38 mV rms): 25 ms at 1 kHz, 250 ms at
//! 100 Hz, whatever the speed was.
//!
//! Identical readings at the trip, from [`Supervisor::stuck_trip_periods`]
//! (steady speed before the freeze; the first repeat is 1 period after the
//! freeze, so this is also the latency in periods):
//!
//! | speed before the freeze | 0.05 | 0.1 | 0.15 | 0.2 | 0.25 | 0.3 | 0.5 | 1.0 m/s |
//! |---|---|---|---|---|---|---|---|---|
//! | 1 kHz | 25 | 25 | 25 | 25 | 25 | 5 | 1 | 1 |
//! | 100 Hz | 25 | 25 | 25 | 25 | 1 | 1 | 1 | 1 |
//!
//! (With the shipped `stuck_max_decel_m_per_s2`.) Evidence starts
//! at 0.26 m/s at 1 kHz (one period from 0.45 m/s) and at 0.22 m/s at 100 Hz
//! (one period from there on).
//!
//! The supervisor allocates nothing and never panics; it is called from the
//! real-time loop.
//!
//! ```
//! use afc::{LoopSettings, Reading};
//! use afc_rig::supervisor::{Demand, FaultReason, Supervisor};
//! # let limits = afc_rig::supervisor::tests_support::limits();
//! let mut sup = Supervisor::new(limits, 0.001);
//! // Every leg at mid-stroke (1.3 m through the nominal calibration).
//! let mut r = Reading { leg_length_m: [1.3; 6], ..Reading::default() };
//! assert!(sup.check(&r, &Demand::NONE).is_ok());
//! // A NaN on leg 3's LVDT, found once (by `Reading::read` on a rig).
//! r.lvdt_v[2] = f64::NAN;
//! r.find_non_finite();
//! assert!(matches!(sup.check(&r, &Demand::NONE), Err(FaultReason::NotFinite { leg: 2, .. })));
//! ```

use afc::Reading;
use hal_traits::{Channel, ChannelKind, FaultKind, HalError, LEGS};

use hydraulic_model::{
    ActuatorParams, Decomposition, PressureEstimate, Supply, pressures_from_force,
};

use hal_linux::config::{SupervisorLimits, SupplyResidualLimits};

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

impl hal_linux::lifecycle::LatchReason for FaultReason {
    fn hardware(e: HalError) -> Self {
        FaultReason::Hardware(e)
    }
    fn operator() -> Self {
        FaultReason::Operator
    }
}

impl FaultReason {
    /// A failed [`Reading::read`] as a trip: `None` for a non-finite value
    /// (the reading names the channel and [`Supervisor::check`] trips on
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

/// What the loop asks of the platform in a period, beside what it reads
/// (the [`Reading`]): the supervisor checks both.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Demand {
    /// Desired leg lengths, m (None when nothing is tracked: inactive).
    pub desired_length_m: Option<[f64; LEGS]>,
    /// The valve command written last period, V.
    pub last_command_v: [f64; LEGS],
    /// The reference is a ramp that starts at the measured pose (the
    /// approach to the scenario, the park ramp, a controlled stop): it may
    /// start inside a soft end-stop zone (the platform resting on its end
    /// stops, a stop tripped in the zone) and leads out, so the
    /// reference-in-zone check is not applied; the measured-leg check is.
    pub ramp_from_measured: bool,
}

impl Demand {
    /// Nothing tracked, valves null: `Inactive`.
    pub const NONE: Demand = Demand {
        desired_length_m: None,
        last_command_v: [0.0; LEGS],
        ramp_from_measured: false,
    };
}

#[derive(Debug, Clone, Copy, Default)]
struct LegHistory {
    last_length_m: f64,
    last_raw_v: f64,
    stuck: StuckTracker,
    window_min_m: f64,
    window_max_m: f64,
    window_s: f64,
    velocity_m_per_s: f64,
}

pub use hal_linux::config::STUCK_IDENTICAL_SAMPLES;

/// Samples kept per leg for the stuck detector's velocity window (the
/// window is at most `STUCK_RING - 1` periods).
const STUCK_RING: usize = 32;

/// Per leg: the recent leg lengths and the current run of identical readings.
#[derive(Debug, Clone, Copy, Default)]
struct StuckTracker {
    length_m: [f64; STUCK_RING],
    time_s: [f64; STUCK_RING],
    /// Index of the newest sample.
    head: usize,
    /// Samples stored (up to `STUCK_RING`).
    filled: usize,
    /// Time of the newest sample since the history began, s.
    now_s: f64,
    /// Identical readings in a row (the first repeat counts 1).
    identical: u32,
    /// Time of the run's first reading (the one that repeats), s.
    run_start_s: f64,
    /// |speed| over the window before the run, m/s.
    run_speed_m_per_s: f64,
    /// Lower bound of the speed at `run_start_s`, m/s (may be negative: none).
    run_speed_floor_m_per_s: f64,
    /// Sum of -ln P(identical | live) over the run, nats.
    evidence_nats: f64,
}

impl StuckTracker {
    fn start(y: f64) -> Self {
        let mut t = StuckTracker::default();
        t.push(y);
        t
    }

    fn push(&mut self, y: f64) {
        self.head = (self.head + 1) % STUCK_RING;
        if let (Some(l), Some(t)) = (
            self.length_m.get_mut(self.head),
            self.time_s.get_mut(self.head),
        ) {
            *l = y;
            *t = self.now_s;
        }
        self.filled = (self.filled + 1).min(STUCK_RING);
    }

    /// The newest sample and the one `back` samples before it.
    fn span(&self, back: usize) -> Option<((f64, f64), (f64, f64))> {
        if back == 0 || back >= self.filled {
            return None;
        }
        let old = (self.head + STUCK_RING - back) % STUCK_RING;
        Some((
            (*self.length_m.get(self.head)?, *self.time_s.get(self.head)?),
            (*self.length_m.get(old)?, *self.time_s.get(old)?),
        ))
    }
}

/// The stuck detector's statistics, fixed when the supervisor is built.
#[derive(Debug, Clone, Copy)]
struct StuckModel {
    /// Velocity window, periods.
    window: usize,
    /// Gaussian quantile of the velocity margin: exp(-z^2 / 2) = P_fa.
    z_velocity: f64,
    /// sqrt(2) x one sample's noise, m (noise of a difference of two samples).
    sigma_d_m: f64,
    /// One sample's noise, m.
    sigma_m: f64,
    /// Dead band before a displacement is evidence, m (`lvdt_noise_band`).
    band_m: f64,
    /// Deceleration bound, m/s^2.
    decel_m_per_s2: f64,
    /// Trip threshold ln(1 / P_fa), nats.
    threshold_nats: f64,
}

impl StuckModel {
    fn new(l: &SupervisorLimits, period_s: f64) -> Self {
        let threshold_nats = (1.0 / l.stuck_false_alarm_per_sample).ln();
        let z_velocity = (2.0 * threshold_nats).sqrt();
        let sigma_m = l.lvdt_noise_rms_m;
        let decel = l.stuck_max_decel_m_per_s2;
        // Window length minimising the speed margin z sqrt(2) sigma / L + a L / 2.
        let best_s = (2.0 * core::f64::consts::SQRT_2 * z_velocity * sigma_m / decel).sqrt();
        let periods = (best_s / period_s).round();
        let window = if periods.is_finite() && periods >= 1.0 {
            (periods as usize).min(STUCK_RING - 1)
        } else {
            1
        };
        StuckModel {
            window,
            z_velocity,
            sigma_d_m: core::f64::consts::SQRT_2 * sigma_m,
            sigma_m,
            band_m: l.lvdt_noise_band_m,
            decel_m_per_s2: decel,
            threshold_nats,
        }
    }

    /// Lower bound of the speed at the end of a window of length `window_s`
    /// over which the leg moved `delta_m`: |v| less the noise of the
    /// difference (at the false-alarm quantile) and the deceleration over
    /// half the window (the mean speed over a window is at most `a L / 2`
    /// above the speed at its end).
    fn speed_floor(&self, delta_m: f64, window_s: f64) -> f64 {
        let speed = (delta_m / window_s).abs();
        speed
            - self.z_velocity * core::f64::consts::SQRT_2 * self.sigma_m / window_s
            - 0.5 * self.decel_m_per_s2 * window_s
    }

    /// One reading of a leg whose history is primed: a reading `identical`
    /// to the last extends the run of identical readings (its motion
    /// evidence taken at the run's start from the window ending at the
    /// repeated reading) and adds its evidence; a change ends the run.
    fn track_run(&self, st: &mut StuckTracker, identical: bool, dt: f64) {
        st.now_s += dt;
        if !identical {
            st.identical = 0;
            st.evidence_nats = 0.0;
            return;
        }
        if st.identical == 0 {
            let back = self.window.min(st.filled.saturating_sub(1));
            let (speed, floor) = match st.span(back) {
                Some(((y0, t0), (y1, t1))) if t0 > t1 => {
                    let w = t0 - t1;
                    ((y0 - y1).abs() / w, self.speed_floor(y0 - y1, w))
                }
                _ => (0.0, 0.0),
            };
            st.run_start_s = st.now_s - dt;
            st.run_speed_m_per_s = speed;
            st.run_speed_floor_m_per_s = floor;
            st.evidence_nats = 0.0;
        }
        st.identical = st.identical.saturating_add(1);
        let s = st.run_speed_floor_m_per_s - self.decel_m_per_s2 * (st.now_s - st.run_start_s);
        st.evidence_nats += self.nats(s.max(0.0) * dt);
    }

    /// -ln of the bound on P(identical reading | live) when the leg moved at
    /// least `d_m` in the period: P <= 1/2 exp(-z^2/2), z = (d - band) / sigma_d.
    fn nats(&self, d_m: f64) -> f64 {
        if d_m > self.band_m {
            let z = (d_m - self.band_m) / self.sigma_d_m;
            0.5 * z * z + core::f64::consts::LN_2
        } else {
            0.0
        }
    }
}

/// The soft end-stop check looks at a filtered leg velocity (first order,
/// this time constant, s) so that LVDT noise does not trip it.
const VELOCITY_TAU_S: f64 = 0.02;

/// Moving into the end-stop zone means faster than this, m/s.
const END_STOP_CREEP_M_PER_S: f64 = 0.02;

/// The supervisor's state: limits and a little history per leg.
#[derive(Debug, Clone)]
pub struct Supervisor {
    limits: SupervisorLimits,
    period_s: f64,
    stuck: StuckModel,
    legs: [LegHistory; LEGS],
    primed: bool,
    deadline_streak: u32,
    residual: Option<SupplyResidual>,
}

impl Supervisor {
    /// A supervisor for a loop of period `period_s`.
    pub fn new(limits: SupervisorLimits, period_s: f64) -> Self {
        Supervisor {
            stuck: StuckModel::new(&limits, period_s),
            limits,
            period_s,
            legs: [LegHistory::default(); LEGS],
            primed: false,
            deadline_streak: 0,
            residual: None,
        }
    }

    /// Give the supervisor the nominal hydraulic model (the controller's
    /// `configs/hydraulics.toml`, without any deliberate model error): this
    /// turns on the supply-loss residual check when the limits ask for it
    /// (`[supervisor.supply_residual]`); without it, or on a rig with supply
    /// transducers, the check is off.
    pub fn with_hydraulics(mut self, params: ActuatorParams) -> Self {
        self.residual = match (self.limits.supply_residual, self.limits.supply_range_pa) {
            (Some(r), None) => Some(SupplyResidual::new(
                params,
                r,
                self.limits.lvdt_noise_rms_m,
                self.limits.leg_length_range_m[0],
                self.period_s,
            )),
            _ => None,
        };
        self
    }

    /// Whether the supply-loss residual check runs.
    pub fn supply_residual_active(&self) -> bool {
        self.residual.is_some()
    }

    /// A read-only diagnostic of the supply-loss residual: per leg, the
    /// log-likelihood ratio "supply lost vs healthy" over the window, nats,
    /// as computed in the last period the check ran (it trips at
    /// `[supervisor.supply_residual].threshold_nats`; it does not run in a
    /// period an earlier check tripped). `None` when the check is off, or
    /// while its window fills after the first observation, a
    /// [`Supervisor::clear_history`] or a missed period. May hold a
    /// non-finite value, which the check ignores.
    pub fn supply_residual_evidence_nats(&self) -> Option<[f64; LEGS]> {
        self.residual
            .as_ref()
            .filter(|r| r.evidence_valid)
            .map(|r| r.evidence_nats)
    }

    /// The limits in force.
    pub fn limits(&self) -> &SupervisorLimits {
        &self.limits
    }

    /// The stuck detector's velocity window, periods (chosen to minimise the
    /// speed margin; see the module doc).
    pub fn stuck_velocity_window_periods(&self) -> usize {
        self.stuck.window
    }

    /// The stuck detector's trip threshold ln(1 / P_fa), nats.
    pub fn stuck_threshold_nats(&self) -> f64 {
        self.stuck.threshold_nats
    }

    /// The number of identical readings after which a frozen LVDT trips, for
    /// a leg that moved at a steady `speed_m_per_s` (noise-free) before the
    /// freeze, with a full velocity window: what the detector predicts (at
    /// most `stuck_rest_identical_samples`, the at-rest rule).
    pub fn stuck_trip_periods(&self, speed_m_per_s: f64) -> u32 {
        let m = &self.stuck;
        let t = self.period_s;
        let window_s = m.window as f64 * t;
        let floor = m.speed_floor(speed_m_per_s * window_s, window_s);
        let rest = self.limits.stuck_rest_identical_samples;
        let mut nats = 0.0;
        for k in 1..rest {
            let s = floor - m.decel_m_per_s2 * k as f64 * t;
            nats += m.nats(s.max(0.0) * t);
            if nats >= m.threshold_nats {
                return k;
            }
        }
        rest
    }

    /// Forget the history (after a reset, or when the loop restarts): the
    /// next observation is taken as the first.
    pub fn clear_history(&mut self) {
        self.primed = false;
        self.deadline_streak = 0;
        self.legs = [LegHistory::default(); LEGS];
        if let Some(r) = &mut self.residual {
            r.clear();
        }
    }

    /// Check one period's reading against what the loop asks of it. The
    /// first failing check wins (the order of the module doc's table).
    pub fn check(&mut self, r: &Reading, d: &Demand) -> Result<(), FaultReason> {
        // Non-finite first (found once, by the reading): everything below
        // compares numbers.
        if let Some(c) = r.non_finite {
            return Err(FaultReason::NotFinite {
                kind: c.kind,
                leg: usize::from(c.leg.unwrap_or(0)),
            });
        }
        self.check_stall(r)?;
        self.check_ranges(r)?;
        self.check_pressures(r)?;
        // Elapsed time since the last observation (missed periods count).
        let dt = self.period_s * (1.0 + f64::from(r.tick.missed));
        self.check_rate(r, dt)?;
        self.track_stuck(r, d, dt);
        self.judge_stuck()?;
        self.check_force_and_fk(r)?;
        if let Some(res) = &mut self.residual {
            res.update(r, d)?;
        }
        self.check_end_stops_and_following(r, d)?;
        self.check_deadlines(r)
    }

    /// The raw LVDT volts and Hall amperes inside their plausible bands.
    fn check_ranges(&self, r: &Reading) -> Result<(), FaultReason> {
        let l = &self.limits;
        for leg in 0..LEGS {
            let v = r.lvdt_v[leg];
            if v < l.lvdt_range_v[0] || v > l.lvdt_range_v[1] {
                return Err(FaultReason::OutOfRange {
                    kind: ChannelKind::Lvdt,
                    leg,
                    value: v,
                    min: l.lvdt_range_v[0],
                    max: l.lvdt_range_v[1],
                });
            }
            let a = r.hall_a[leg];
            if a < l.hall_range_a[0] || a > l.hall_range_a[1] {
                return Err(FaultReason::OutOfRange {
                    kind: ChannelKind::Hall,
                    leg,
                    value: a,
                    min: l.hall_range_a[0],
                    max: l.hall_range_a[1],
                });
            }
        }
        Ok(())
    }

    /// Supply and chamber pressures inside their bands, where fitted.
    fn check_pressures(&self, r: &Reading) -> Result<(), FaultReason> {
        let l = &self.limits;
        let missing = |kind| {
            // The config lists transducers but the backend gave no reading.
            Err(FaultReason::Hardware(HalError::Read {
                channel: Channel::global(kind),
                fault: FaultKind::Missing,
            }))
        };
        match (l.supply_range_pa, r.supply_pa) {
            (Some(_), None) => return missing(ChannelKind::Supply),
            (Some([lo, hi]), Some(p)) => {
                if let Some((leg, &pa)) = p
                    .iter()
                    .enumerate()
                    .find(|(_, pa)| !(lo..=hi).contains(*pa))
                {
                    return Err(FaultReason::SupplyPressure {
                        leg,
                        pressure_pa: pa,
                        limit_pa: if pa < lo { lo } else { hi },
                        lost: pa < lo,
                    });
                }
            }
            _ => {}
        }
        match (l.chamber_range_pa, r.chamber_pa) {
            (Some(_), None) => return missing(ChannelKind::Pressure),
            (Some(range_pa), Some(p)) => {
                for (leg, &(p1, p2)) in p.iter().enumerate() {
                    for (rod, pa) in [(false, p1), (true, p2)] {
                        if !(range_pa[0]..=range_pa[1]).contains(&pa) {
                            return Err(FaultReason::ChamberPressure {
                                leg,
                                rod,
                                pressure_pa: pa,
                                range_pa,
                            });
                        }
                    }
                }
            }
            _ => {}
        }
        Ok(())
    }

    /// No leg moved further in `dt` than its top speed allows.
    fn check_rate(&self, r: &Reading, dt: f64) -> Result<(), FaultReason> {
        if !self.primed {
            return Ok(());
        }
        let l = &self.limits;
        let max_step = l.max_leg_speed_m_per_s * dt + l.lvdt_noise_band_m;
        for leg in 0..LEGS {
            let d = r.leg_length_m[leg] - self.legs[leg].last_length_m;
            if d.abs() > max_step {
                return Err(FaultReason::RateOfChange {
                    leg,
                    delta_m: d,
                    max_m: max_step,
                });
            }
        }
        Ok(())
    }

    /// Update each leg's history: the run of identical readings and its
    /// evidence, the velocity filter, the no-motion-under-command window.
    fn track_stuck(&mut self, r: &Reading, d: &Demand, dt: f64) {
        let alpha = dt / (VELOCITY_TAU_S + dt);
        for leg in 0..LEGS {
            let y = r.leg_length_m[leg];
            let raw = r.lvdt_v[leg];
            let h = &mut self.legs[leg];
            if self.primed {
                self.stuck.track_run(&mut h.stuck, raw == h.last_raw_v, dt);
                h.stuck.push(y);
                let v = (y - h.last_length_m) / dt;
                h.velocity_m_per_s += alpha * (v - h.velocity_m_per_s);
                let hard = d.last_command_v[leg].abs() >= self.limits.stuck_min_command_v;
                let lo = h.window_min_m.min(y);
                let hi = h.window_max_m.max(y);
                if hard && hi - lo <= self.limits.lvdt_noise_band_m {
                    h.window_min_m = lo;
                    h.window_max_m = hi;
                    h.window_s += dt;
                } else {
                    h.window_min_m = y;
                    h.window_max_m = y;
                    h.window_s = 0.0;
                }
            } else {
                *h = LegHistory {
                    last_length_m: y,
                    last_raw_v: raw,
                    stuck: StuckTracker::start(y),
                    window_min_m: y,
                    window_max_m: y,
                    window_s: 0.0,
                    velocity_m_per_s: 0.0,
                };
            }
            h.last_length_m = y;
            h.last_raw_v = raw;
        }
        self.primed = true;
    }

    /// Trip on a run of identical readings with enough evidence (or long
    /// enough at rest), or on no motion under a hard command.
    fn judge_stuck(&self) -> Result<(), FaultReason> {
        let l = &self.limits;
        for (leg, h) in self.legs.iter().enumerate() {
            let st = &h.stuck;
            let evidence = st.evidence_nats >= self.stuck.threshold_nats;
            if evidence || st.identical >= l.stuck_rest_identical_samples {
                return Err(FaultReason::Stuck {
                    leg,
                    identical: true,
                    periods: st.identical,
                    speed_m_per_s: st.run_speed_m_per_s,
                    evidence_nats: if evidence { st.evidence_nats } else { 0.0 },
                });
            }
            if h.window_s >= l.stuck_window_s {
                return Err(FaultReason::Stuck {
                    leg,
                    identical: false,
                    periods: 0,
                    speed_m_per_s: 0.0,
                    evidence_nats: 0.0,
                });
            }
        }
        Ok(())
    }

    /// The leg forces under `force_max`, the FK residual under its bound.
    fn check_force_and_fk(&self, r: &Reading) -> Result<(), FaultReason> {
        let l = &self.limits;
        for leg in 0..LEGS {
            let f = r.leg_force_n[leg];
            if f.abs() > l.force_max_n {
                return Err(FaultReason::Force {
                    leg,
                    force_n: f,
                    max_n: l.force_max_n,
                });
            }
        }
        if let Some(res) = r.fk_residual_m
            && (res.is_nan() || res > l.fk_residual_max_m)
        {
            return Err(FaultReason::FkResidual {
                residual_m: if res.is_nan() { f64::INFINITY } else { res },
                max_m: l.fk_residual_max_m,
            });
        }
        Ok(())
    }

    /// Soft end stops (a leg moving into its zone; a reference inside it)
    /// and the following error.
    fn check_end_stops_and_following(&self, r: &Reading, d: &Demand) -> Result<(), FaultReason> {
        let l = &self.limits;
        let lo = l.leg_length_range_m[0] + l.soft_end_stop_m;
        let hi = l.leg_length_range_m[1] - l.soft_end_stop_m;
        for (leg, h) in self.legs.iter().enumerate() {
            let y = r.leg_length_m[leg];
            let v = h.velocity_m_per_s;
            if (y < lo && v < -END_STOP_CREEP_M_PER_S) || (y > hi && v > END_STOP_CREEP_M_PER_S) {
                return Err(FaultReason::SoftEndStop {
                    leg,
                    length_m: y,
                    limit_m: if y < lo { lo } else { hi },
                    reference: false,
                });
            }
        }
        let Some(desired) = d.desired_length_m else {
            return Ok(());
        };
        for (leg, &yd) in desired.iter().enumerate() {
            if !d.ramp_from_measured && !(lo..=hi).contains(&yd) {
                return Err(FaultReason::SoftEndStop {
                    leg,
                    length_m: yd,
                    limit_m: if yd < lo { lo } else { hi },
                    reference: true,
                });
            }
            let e = r.leg_length_m[leg] - yd;
            if e.abs() > l.following_error_max_m {
                return Err(FaultReason::FollowingError {
                    leg,
                    error_m: e,
                    max_m: l.following_error_max_m,
                });
            }
        }
        Ok(())
    }

    /// One wake-up too late to steer on: `deadline_misses_max` periods
    /// missed at once, or later than [`Supervisor::stall_max_s`].
    fn check_stall(&self, r: &Reading) -> Result<(), FaultReason> {
        let l = &self.limits;
        let extra_s = f64::from(r.tick.missed) * self.period_s + r.tick.late_s.max(0.0);
        let max_s = self.stall_max_s();
        if r.tick.missed >= l.deadline_misses_max || extra_s > max_s {
            return Err(FaultReason::LoopStall {
                missed: r.tick.missed,
                extra_s,
                max_s,
                misses_max: l.deadline_misses_max,
            });
        }
        Ok(())
    }

    /// The latest a wake-up may come after its period, s: the time a leg at
    /// `max_leg_speed_m_per_s` takes to cross the soft end-stop zone
    /// (`soft_end_stop_mm`).
    pub fn stall_max_s(&self) -> f64 {
        self.limits.soft_end_stop_m / self.limits.max_leg_speed_m_per_s
    }

    /// `deadline_misses_max` periods missed over consecutive late wake-ups.
    fn check_deadlines(&mut self, r: &Reading) -> Result<(), FaultReason> {
        if r.tick.missed > 0 {
            self.deadline_streak = self.deadline_streak.saturating_add(r.tick.missed);
        } else {
            self.deadline_streak = 0;
        }
        if self.deadline_streak >= self.limits.deadline_misses_max {
            return Err(FaultReason::DeadlineMisses {
                consecutive: self.deadline_streak,
                late_s: r.tick.late_s,
            });
        }
        Ok(())
    }
}

/// The LVDT noise the residual assumes is this many times
/// `lvdt_noise_rms_mm` (margin for quantisation, the demodulator's lag and the
/// stiffness's error).
const RESIDUAL_LVDT_NOISE_MARGIN: f64 = 1.3;

/// Longest residual window, periods.
const RESIDUAL_RING: usize = 32;

/// Per leg: the nominal spool state, the last readings and the window.
#[derive(Debug, Clone, Copy)]
struct ResidualLeg {
    spool: f64,
    spool_rate: f64,
    length_m: f64,
    hall_force_n: f64,
    net_force_n: f64,
    /// Per period: measured minus nominal force change, N.
    residual_n: [f64; RESIDUAL_RING],
    /// Per period: lost-supply minus nominal force change, N.
    signature_n: [f64; RESIDUAL_RING],
    /// Per period: |nominal valve term| x T, N.
    valve_n: [f64; RESIDUAL_RING],
}

impl Default for ResidualLeg {
    fn default() -> Self {
        ResidualLeg {
            spool: 0.0,
            spool_rate: 0.0,
            length_m: 0.0,
            hall_force_n: 0.0,
            net_force_n: 0.0,
            residual_n: [0.0; RESIDUAL_RING],
            signature_n: [0.0; RESIDUAL_RING],
            valve_n: [0.0; RESIDUAL_RING],
        }
    }
}

impl ResidualLeg {
    /// Advances the nominal spool one period toward `x_ref` (`phi`, `gamma`:
    /// its discretisation); returns the period's mean spool position.
    fn advance_spool(&mut self, phi: &[[f64; 2]; 2], gamma: &[f64; 2], x_ref: f64) -> f64 {
        let x0 = self.spool;
        self.spool = phi[0][0] * x0 + phi[0][1] * self.spool_rate + gamma[0] * x_ref;
        self.spool_rate = phi[1][0] * x0 + phi[1][1] * self.spool_rate + gamma[1] * x_ref;
        0.5 * (x0 + self.spool)
    }

    /// Ends a period: stores its terms (residual, lost-supply signature,
    /// valve term, N) in ring slot `slot` and keeps its readings (leg length
    /// `y`, Hall and net force) for the next period's prediction.
    fn record(&mut self, slot: usize, (r, s, v): (f64, f64, f64), y: f64, hall: f64, net: f64) {
        if let (Some(rs), Some(ss), Some(vs)) = (
            self.residual_n.get_mut(slot),
            self.signature_n.get_mut(slot),
            self.valve_n.get_mut(slot),
        ) {
            *rs = r;
            *ss = s;
            *vs = v;
        }
        self.length_m = y;
        self.hall_force_n = hall;
        self.net_force_n = net;
    }

    /// The window's sums over the `n` periods ending at ring slot `slot`:
    /// residual, lost-supply signature and valve term, N.
    fn window_sums(&self, slot: usize, n: usize) -> (f64, f64, f64) {
        let (mut r, mut s, mut v) = (0.0, 0.0, 0.0);
        for back in 0..n {
            let j = (slot + RESIDUAL_RING - back) % RESIDUAL_RING;
            r += self.residual_n.get(j).copied().unwrap_or(0.0);
            s += self.signature_n.get(j).copied().unwrap_or(0.0);
            v += self.valve_n.get(j).copied().unwrap_or(0.0);
        }
        (r, s, v)
    }
}

/// The chamber pressures the net force `net_force_n` gives on the side the
/// spool `x` opens, held within the supply's return..supply band, Pa.
fn clamped_pressures(p: &ActuatorParams, net_force_n: f64, sup: &Supply, x: f64) -> (f64, f64) {
    let mode = if x > 0.0 {
        PressureEstimate::Extending
    } else {
        PressureEstimate::Retracting
    };
    let (p1, p2) = pressures_from_force(p, net_force_n, sup, mode);
    (
        p1.clamp(sup.return_pa, sup.supply_pa),
        p2.clamp(sup.return_pa, sup.supply_pa),
    )
}

/// The evidence, nats, for supply lost over nominal from a window's sums
/// (`r` residual, `s` signature, `v` valve term, N), its variance from the
/// LVDT noise through the hydraulic stiffness `stiffness_n_per_m`, the Hall
/// noise and the model error.
fn window_evidence_nats(
    limits: &SupplyResidualLimits,
    lvdt_noise_m: f64,
    stiffness_n_per_m: f64,
    (r, s, v): (f64, f64, f64),
) -> f64 {
    let noise_n = stiffness_n_per_m * core::f64::consts::SQRT_2 * lvdt_noise_m;
    let model_n = limits.model_error_fraction * v;
    let var =
        noise_n * noise_n + limits.hall_noise_rms_n * limits.hall_noise_rms_n + model_n * model_n;
    (r * s - 0.5 * s * s) / var
}

/// The supply-loss residual (`[supervisor.supply_residual]`): the method and
/// its figures are in docs/rig.md, "Supply loss".
#[derive(Debug, Clone)]
struct SupplyResidual {
    params: ActuatorParams,
    lost: Supply,
    limits: SupplyResidualLimits,
    lvdt_noise_m: f64,
    min_length_m: f64,
    period_s: f64,
    /// Hall low-pass over one period: `H_k = H_{k-1} + alpha (F - H_{k-1})`.
    hall_alpha: f64,
    /// Exact zero-order-hold discretisation of the nominal spool (second
    /// order): `[x, x'] <- phi [x, x'] + gamma x_ref`.
    phi: [[f64; 2]; 2],
    gamma: [f64; 2],
    legs: [ResidualLeg; LEGS],
    /// Periods stored in the window (up to its length); 0: not primed.
    filled: usize,
    head: usize,
    /// The last update's evidence per leg, nats (valid when `evidence_valid`).
    evidence_nats: [f64; LEGS],
    /// The last update computed the evidence over a full window.
    evidence_valid: bool,
}

/// `exp(A h)` for the spool's augmented 3x3 system, by Taylor series with
/// scaling and squaring (no allocation, no panics).
fn spool_transition(wn: f64, zeta: f64, h: f64) -> ([[f64; 2]; 2], [f64; 2]) {
    let a = [
        [0.0, 1.0, 0.0],
        [-wn * wn, -2.0 * zeta * wn, wn * wn],
        [0.0, 0.0, 0.0],
    ];
    let mut squarings = 0u32;
    let mut step = h;
    while step * wn > 0.05 && squarings < 60 {
        step *= 0.5;
        squarings += 1;
    }
    let id = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let mul = |x: &[[f64; 3]; 3], y: &[[f64; 3]; 3]| {
        let mut z = [[0.0; 3]; 3];
        for (zi, xi) in z.iter_mut().zip(x.iter()) {
            for (j, zij) in zi.iter_mut().enumerate() {
                *zij = xi.iter().zip(y.iter()).map(|(xl, yl)| xl * yl[j]).sum();
            }
        }
        z
    };
    let mut m = id;
    let mut term = id;
    for k in 1..12 {
        term = mul(&term, &a);
        let f = step / k as f64;
        for row in term.iter_mut() {
            for v in row.iter_mut() {
                *v *= f;
            }
        }
        for (mr, tr) in m.iter_mut().zip(term.iter()) {
            for (mv, tv) in mr.iter_mut().zip(tr.iter()) {
                *mv += tv;
            }
        }
    }
    for _ in 0..squarings {
        m = mul(&m, &m);
    }
    ([[m[0][0], m[0][1]], [m[1][0], m[1][1]]], [m[0][2], m[1][2]])
}

impl SupplyResidual {
    fn new(
        params: ActuatorParams,
        limits: SupplyResidualLimits,
        lvdt_noise_m: f64,
        min_length_m: f64,
        period_s: f64,
    ) -> Self {
        let (phi, gamma) = spool_transition(
            params.valve.spool_natural_frequency_rad_s,
            params.valve.spool_damping_ratio,
            period_s,
        );
        let tau = 1.0 / (2.0 * core::f64::consts::PI * limits.hall_bandwidth_hz);
        SupplyResidual {
            lost: Supply {
                supply_pa: params.supply.return_pa,
                return_pa: params.supply.return_pa,
            },
            params,
            limits: SupplyResidualLimits {
                window_periods: limits.window_periods.clamp(1, RESIDUAL_RING),
                ..limits
            },
            lvdt_noise_m: RESIDUAL_LVDT_NOISE_MARGIN * lvdt_noise_m,
            min_length_m,
            period_s,
            hall_alpha: 1.0 - (-period_s / tau).exp(),
            phi,
            gamma,
            legs: [ResidualLeg::default(); LEGS],
            filled: 0,
            head: 0,
            evidence_nats: [0.0; LEGS],
            evidence_valid: false,
        }
    }

    fn clear(&mut self) {
        self.filled = 0;
        self.evidence_valid = false;
    }

    /// Starts the prediction again from the readings `o`: spool at rest,
    /// window empty, no evidence.
    fn restart(&mut self, o: &Reading) {
        self.evidence_valid = false;
        for (i, l) in self.legs.iter_mut().enumerate() {
            l.spool = 0.0;
            l.spool_rate = 0.0;
            l.length_m = o.leg_length_m[i];
            l.hall_force_n = o.leg_force_n[i];
            l.net_force_n = o.leg_force_n[i];
        }
        self.filled = 1;
        self.head = 0;
    }

    /// One period: readings now, the command written last period.
    fn update(&mut self, o: &Reading, d: &Demand) -> Result<(), FaultReason> {
        // A missed period breaks the one-period prediction: start again.
        if self.filled == 0 || o.tick.missed > 0 {
            self.restart(o);
            return Ok(());
        }
        let n = self.limits.window_periods;
        self.head = (self.head + 1) % RESIDUAL_RING;
        self.filled = (self.filled + 1).min(n + 1);
        let p = &self.params;
        let t = self.period_s;
        let sup = &p.supply;
        let mut worst: Option<FaultReason> = None;
        let mut worst_nats = self.limits.threshold_nats;
        self.evidence_valid = self.filled > n;
        for (i, l) in self.legs.iter_mut().enumerate() {
            let x_ref = d.last_command_v[i] / p.valve.command_full_scale_v;
            let x = l.advance_spool(&self.phi, &self.gamma, x_ref);
            // The net force, the Hall low-pass undone.
            let hall = o.leg_force_n[i];
            let net = l.hall_force_n + (hall - l.hall_force_n) / self.hall_alpha;
            let (p1, p2) = clamped_pressures(p, l.net_force_n, sup, x);
            let y = o.leg_length_m[i];
            let stroke =
                (0.5 * (y + l.length_m) - self.min_length_m).clamp(0.0, p.cylinder.stroke_m);
            let rate = (y - l.length_m) / t;
            let nominal = Decomposition::new(p, stroke, rate, x, p1, p2, sup);
            let lost = Decomposition::new(p, stroke, rate, x, p1, p2, &self.lost);
            let d_nominal = nominal.force_rate_n_per_s() * t;
            let d_lost = lost.force_rate_n_per_s() * t;
            // Hydraulic stiffness, for the LVDT noise through the motion term.
            let stiffness = p.hydraulic_stiffness_n_per_m(stroke);
            let slot = self.head;
            let residual = (net - l.net_force_n) - d_nominal;
            let valve = (nominal.gamma2 * nominal.g0 * t).abs();
            l.record(slot, (residual, d_lost - d_nominal, valve), y, hall, net);
            if self.filled <= n {
                continue;
            }
            let (r, s, v) = l.window_sums(slot, n);
            let nats = window_evidence_nats(&self.limits, self.lvdt_noise_m, stiffness, (r, s, v));
            if let Some(e) = self.evidence_nats.get_mut(i) {
                *e = nats;
            }
            if nats.is_finite() && nats >= worst_nats {
                worst_nats = nats;
                worst = Some(FaultReason::SupplyLost {
                    leg: i,
                    residual_n: r,
                    expected_n: s,
                    periods: n as u32,
                    evidence_nats: nats,
                });
            }
        }
        worst.map_or(Ok(()), Err)
    }
}

#[doc(hidden)]
pub mod tests_support {
    //! Limits for examples and tests: the shipped `configs/rig.toml` values
    //! (held to that by `tests_support::tests::are_the_shipped_ones`),
    //! except the supply and chamber pressure bands, left `None` here.
    use super::{Demand, FaultReason, Supervisor};
    use afc::Reading;
    use hal_linux::config::SupervisorLimits;
    use hal_traits::LEGS;

    /// A period's reading with what the loop asks, in one owned value for
    /// tests and benches (the runner hands the two over separately).
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct Observation {
        /// The reading.
        pub reading: Reading,
        /// Desired leg lengths, m.
        pub desired_length_m: Option<[f64; LEGS]>,
        /// The valve command written last period, V.
        pub last_command_v: [f64; LEGS],
        /// See [`Demand::ramp_from_measured`].
        pub ramp_from_measured: bool,
    }

    impl Observation {
        /// A platform at rest with every leg at `length_m` under the nominal
        /// LVDT calibration (a = 0.03 m/V, b = 1.30 m), no command, no
        /// reference.
        pub fn at_rest(length_m: f64) -> Self {
            let reading = Reading {
                lvdt_v: [(length_m - 1.30) / 0.03; LEGS],
                leg_length_m: [length_m; LEGS],
                ..Reading::default()
            };
            Observation {
                reading,
                desired_length_m: None,
                last_command_v: [0.0; LEGS],
                ramp_from_measured: false,
            }
        }

        /// What the loop asks.
        pub fn demand(&self) -> Demand {
            Demand {
                desired_length_m: self.desired_length_m,
                last_command_v: self.last_command_v,
                ramp_from_measured: self.ramp_from_measured,
            }
        }
    }

    impl core::ops::Deref for Observation {
        type Target = Reading;
        fn deref(&self) -> &Reading {
            &self.reading
        }
    }

    impl core::ops::DerefMut for Observation {
        fn deref_mut(&mut self) -> &mut Reading {
            &mut self.reading
        }
    }

    /// [`Supervisor::check`] of an [`Observation`] whose reading is taken as
    /// `Reading::read` leaves it: its non-finite channel found first.
    pub trait CheckObservation {
        /// Check `o`.
        fn check_obs(&mut self, o: &Observation) -> Result<(), FaultReason>;
    }

    impl CheckObservation for Supervisor {
        fn check_obs(&mut self, o: &Observation) -> Result<(), FaultReason> {
            let mut r = o.reading;
            r.find_non_finite();
            self.check(&r, &o.demand())
        }
    }

    /// The shipped limits.
    pub fn limits() -> SupervisorLimits {
        SupervisorLimits {
            lvdt_range_v: [-10.2, 10.2],
            hall_range_a: [-6.0, 6.0],
            leg_length_range_m: [1.0, 1.6],
            max_leg_speed_m_per_s: 2.0,
            lvdt_noise_band_m: 5e-5,
            stuck_window_s: 0.05,
            stuck_min_command_v: 3.0,
            lvdt_noise_rms_m: 3e-5,
            stuck_max_decel_m_per_s2: 10.0,
            stuck_false_alarm_per_sample: 1e-12,
            stuck_rest_identical_samples: super::STUCK_IDENTICAL_SAMPLES,
            following_error_max_m: 0.01,
            soft_end_stop_m: 0.01,
            force_max_n: 12000.0,
            fk_residual_max_m: 0.001,
            deadline_misses_max: 3,
            park_pose: [0.0, 0.0, 0.95, 0.0, 0.0, 0.0],
            park_speed_m_per_s: 0.05,
            park_tolerance_m: 0.005,
            park_timeout_s: 20.0,
            // No supply transducers: the tests of that check set the
            // shipped [supply_pressure] band themselves.
            supply_range_pa: None,
            chamber_range_pa: None,
            lvdt_noise_excess: hal_linux::config::LvdtNoisePolicy::Warn,
            supply_residual: Some(hal_linux::config::SupplyResidualLimits {
                threshold_nats: 15.0,
                window_periods: 5,
                model_error_fraction: 0.1,
                hall_bandwidth_hz: 100.0,
                hall_noise_rms_n: 35.0,
            }),
        }
    }

    #[cfg(test)]
    mod tests {
        use hal_linux::config::RigConfig;

        /// `limits()` says it holds the shipped values: it does, but for the
        /// supply and chamber bands (None there, so tests that do not build an
        /// observation with pressures do not trip).
        #[test]
        fn are_the_shipped_ones() {
            let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs/rig.toml");
            let mut shipped = RigConfig::load(std::path::Path::new(path))
                .unwrap()
                .supervisor;
            assert_eq!(shipped.supply_range_pa, Some([70e5, 160e5]));
            assert_eq!(shipped.chamber_range_pa, None);
            shipped.supply_range_pa = None;
            assert_eq!(super::limits(), shipped);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::tests_support::{CheckObservation, Observation};
    use super::*;
    use hal_traits::{Channel, FaultKind};

    const T: f64 = 0.001;

    fn sup() -> Supervisor {
        Supervisor::new(tests_support::limits(), T)
    }

    /// A platform moving in a slow sine with tiny "noise" so readings differ.
    fn moving(k: u64) -> Observation {
        let t = k as f64 * T;
        let mut o = Observation::at_rest(1.3 + 0.1 * (std::f64::consts::PI * t).sin());
        o.tick.index = k;
        for (i, v) in o.lvdt_v.iter_mut().enumerate() {
            *v += 1e-6 * ((k as f64) * 1.7 + i as f64).sin();
        }
        o.leg_length_m = o.lvdt_v.map(|v| 0.03 * v + 1.3);
        o.desired_length_m = Some(o.leg_length_m);
        o
    }

    fn run_ok(s: &mut Supervisor, n: u64) {
        for k in 0..n {
            s.check_obs(&moving(k)).unwrap();
        }
    }

    #[test]
    fn healthy_motion_never_trips() {
        let mut s = sup();
        run_ok(&mut s, 3000);
    }

    #[test]
    fn nan_and_infinity_trip_with_the_leg() {
        let mut s = sup();
        run_ok(&mut s, 10);
        let mut o = moving(10);
        o.hall_a[4] = f64::NAN;
        assert_eq!(
            s.check_obs(&o),
            Err(FaultReason::NotFinite {
                kind: ChannelKind::Hall,
                leg: 4
            })
        );
        let mut o = moving(10);
        o.lvdt_v[0] = f64::INFINITY;
        let e = s.check_obs(&o).unwrap_err();
        assert_eq!(e.to_string(), "LVDT reading of leg 1 is not finite");
        assert_eq!(e.stop_kind(), StopKind::Hold);
    }

    #[test]
    fn supply_pressure_below_or_above_its_band_trips_a_hold_in_that_period() {
        let sup = || {
            let mut l = tests_support::limits();
            l.supply_range_pa = Some([70e5, 160e5]);
            Supervisor::new(l, T)
        };
        let mut s = sup();
        let healthy = |k| {
            let mut o = moving(k);
            o.supply_pa = Some([100e5; LEGS]);
            o
        };
        for k in 0..100 {
            s.check_obs(&healthy(k)).unwrap();
        }
        // The P port of leg 5 falls to the return pressure (2 bar).
        let mut o = healthy(100);
        o.supply_pa.as_mut().unwrap()[4] = 2e5;
        let e = s.check_obs(&o).unwrap_err();
        assert_eq!(
            e,
            FaultReason::SupplyPressure {
                leg: 4,
                pressure_pa: 2e5,
                limit_pa: 70e5,
                lost: true
            }
        );
        assert_eq!(e.stop_kind(), StopKind::Hold);
        assert_eq!(
            e.to_string(),
            "leg 5 supply pressure 2.0 bar is below 70.0 bar: supply lost"
        );
        // Just inside the band passes; above it is a sensor or relief fault.
        let mut s = sup();
        let mut o = healthy(0);
        o.supply_pa.as_mut().unwrap()[1] = 70e5;
        s.check_obs(&o).unwrap();
        let mut o = healthy(1);
        o.supply_pa.as_mut().unwrap()[1] = 170e5;
        assert!(matches!(
            s.check_obs(&o),
            Err(FaultReason::SupplyPressure {
                leg: 1,
                lost: false,
                ..
            })
        ));
        let mut o = healthy(2);
        o.supply_pa.as_mut().unwrap()[5] = f64::NAN;
        assert_eq!(
            s.check_obs(&o),
            Err(FaultReason::NotFinite {
                kind: ChannelKind::Supply,
                leg: 5
            })
        );
        // Transducers in the config but no reading: refused, not ignored.
        let mut s = sup();
        assert_eq!(
            s.check_obs(&moving(0)),
            Err(FaultReason::Hardware(HalError::Read {
                channel: Channel::global(ChannelKind::Supply),
                fault: FaultKind::Missing
            }))
        );
        // No transducers in the config: nothing to check.
        let mut s = Supervisor::new(tests_support::limits(), T);
        s.check_obs(&moving(0)).unwrap();
    }

    #[test]
    fn chamber_pressures_are_checked_when_fitted() {
        let mut l = tests_support::limits();
        l.chamber_range_pa = Some([-1e5, 200e5]);
        let mut s = Supervisor::new(l, T);
        let with = |k, p: [(f64, f64); LEGS]| {
            let mut o = moving(k);
            o.chamber_pa = Some(p);
            o
        };
        let healthy = [(40e5, 60e5); LEGS];
        for k in 0..50 {
            s.check_obs(&with(k, healthy)).unwrap();
        }
        let mut p = healthy;
        p[2].1 = 230e5;
        let e = s.check_obs(&with(50, p)).unwrap_err();
        assert_eq!(
            e.to_string(),
            "leg 3 rod-side pressure 230.0 bar is outside [-1.0, 200.0] bar: transducer fault"
        );
        assert_eq!(e.stop_kind(), StopKind::Hold);
        let mut p = healthy;
        p[0].0 = f64::NAN;
        assert_eq!(
            s.check_obs(&with(51, p)),
            Err(FaultReason::NotFinite {
                kind: ChannelKind::Pressure,
                leg: 0
            })
        );
        // Fitted but not read: refused.
        assert!(matches!(
            s.check_obs(&moving(52)),
            Err(FaultReason::Hardware(HalError::Read {
                fault: FaultKind::Missing,
                ..
            }))
        ));
    }

    #[test]
    fn range_check_on_raw_volts_and_amperes() {
        let mut s = sup();
        let mut o = Observation::at_rest(1.3);
        o.lvdt_v[3] = 10.5;
        assert!(matches!(
            s.check_obs(&o),
            Err(FaultReason::OutOfRange {
                kind: ChannelKind::Lvdt,
                leg: 3,
                ..
            })
        ));
        let mut o = Observation::at_rest(1.3);
        o.hall_a[1] = -7.0;
        assert!(matches!(
            s.check_obs(&o),
            Err(FaultReason::OutOfRange {
                kind: ChannelKind::Hall,
                leg: 1,
                ..
            })
        ));
        // Just inside passes.
        let mut o = Observation::at_rest(1.3);
        o.hall_a[1] = -5.99;
        assert!(sup().check_obs(&o).is_ok());
    }

    #[test]
    fn rate_of_change_trips_on_a_jump_not_on_fast_motion() {
        let mut s = sup();
        let mut o = Observation::at_rest(1.3);
        o.desired_length_m = None;
        s.check_obs(&o).unwrap();
        // 1.9 mm in 1 ms = 1.9 m/s: possible.
        for k in 1..4 {
            let mut n = o;
            n.leg_length_m[2] += 0.0019 * k as f64;
            n.lvdt_v[2] += 0.0019 * k as f64 / 0.03;
            n.lvdt_v[0] += 1e-5 * k as f64; // keep others from looking identical
            s.check_obs(&n).unwrap();
        }
        let mut n = o;
        n.leg_length_m[2] += 0.0019 * 3.0 + 0.003;
        n.lvdt_v[2] += 0.1;
        let e = s.check_obs(&n).unwrap_err();
        assert!(matches!(e, FaultReason::RateOfChange { leg: 2, .. }), "{e}");
    }

    #[test]
    fn missed_periods_widen_the_rate_bound() {
        let mut s = sup();
        s.check_obs(&Observation::at_rest(1.3)).unwrap();
        let mut n = Observation::at_rest(1.3 + 0.005);
        n.tick.missed = 2; // 3 ms elapsed: 6 mm possible
        s.check_obs(&n).unwrap();
    }

    #[test]
    fn the_at_rest_count_is_the_configured_one() {
        let mut l = tests_support::limits();
        l.stuck_rest_identical_samples = 60;
        let mut s = Supervisor::new(l, T);
        let o = Observation::at_rest(1.3);
        for _ in 0..60 {
            s.check_obs(&o).unwrap();
        }
        assert!(matches!(
            s.check_obs(&o),
            Err(FaultReason::Stuck { periods: 60, .. })
        ));
        assert_eq!(s.stuck_trip_periods(0.0), 60);
    }

    #[test]
    fn identical_readings_trip_stuck_after_the_count() {
        let mut s = sup();
        let o = Observation::at_rest(1.3);
        // The first observation primes; then 24 repeats pass.
        for _ in 0..STUCK_IDENTICAL_SAMPLES {
            s.check_obs(&o).unwrap();
        }
        let e = s.check_obs(&o).unwrap_err();
        assert_eq!(
            e,
            FaultReason::Stuck {
                leg: 0,
                identical: true,
                periods: STUCK_IDENTICAL_SAMPLES,
                speed_m_per_s: 0.0,
                evidence_nats: 0.0,
            }
        );
        assert_eq!(
            e.to_string(),
            "LVDT of leg 1 is stuck: identical readings for 25 periods (at-rest rule, last seen moving at 0 mm/s)"
        );
    }

    #[test]
    fn no_motion_under_hard_command_trips_stuck() {
        let mut s = sup();
        let mut k = 0u64;
        let mut tripped = None;
        while k < 200 {
            let mut o = Observation::at_rest(1.3);
            // Noise inside the band, so readings are not identical.
            for (i, v) in o.lvdt_v.iter_mut().enumerate() {
                *v += 1e-4 * ((k as f64) * 0.9 + i as f64).sin();
            }
            o.leg_length_m = o.lvdt_v.map(|v| 0.03 * v + 1.3);
            o.last_command_v[5] = 5.0;
            if let Err(e) = s.check_obs(&o) {
                tripped = Some((k, e));
                break;
            }
            k += 1;
        }
        let (k, e) = tripped.unwrap();
        assert!(
            matches!(
                e,
                FaultReason::Stuck {
                    leg: 5,
                    identical: false,
                    ..
                }
            ),
            "{e}"
        );
        // 50 ms window at 1 ms.
        assert!((49..=51).contains(&k), "{k}");
    }

    /// The stuck formula written out again, independently of `StuckModel`:
    /// identical readings needed at a steady `speed` before the freeze.
    fn predicted_stuck_periods(l: &SupervisorLimits, period_s: f64, speed: f64) -> u32 {
        let thr = (1.0 / l.stuck_false_alarm_per_sample).ln();
        let z = (2.0 * thr).sqrt();
        let sig = l.lvdt_noise_rms_m;
        let a = l.stuck_max_decel_m_per_s2;
        let m = ((2.0 * 2f64.sqrt() * z * sig / a).sqrt() / period_s)
            .round()
            .clamp(1.0, 31.0);
        let w = m * period_s;
        let floor = speed - z * 2f64.sqrt() * sig / w - a * w / 2.0;
        let mut nats = 0.0;
        for k in 1..STUCK_IDENTICAL_SAMPLES {
            let d = (floor - a * k as f64 * period_s).max(0.0) * period_s;
            if d > l.lvdt_noise_band_m {
                let zd = (d - l.lvdt_noise_band_m) / (2f64.sqrt() * sig);
                nats += zd * zd / 2.0 + 2f64.ln();
            }
            if nats >= thr {
                return k;
            }
        }
        STUCK_IDENTICAL_SAMPLES
    }

    /// Leg 1 ramps at `speed`, the other legs hold with readings that change
    /// every period; leg 1's LVDT freezes after `freeze_at` periods. Returns
    /// the number of frozen readings seen when the supervisor trips, and why.
    fn freeze_while_ramping(period_s: f64, speed: f64, freeze_at: u64) -> (u64, FaultReason) {
        let mut s = Supervisor::new(tests_support::limits(), period_s);
        let mut frozen = None;
        for k in 0..freeze_at + 30 {
            let mut o = Observation::at_rest(1.3);
            o.tick.index = k;
            o.leg_length_m[0] = 1.2 + speed * k as f64 * period_s;
            o.lvdt_v = o
                .leg_length_m
                .map(|y| (y - 1.3) / 0.03 + 1e-6 * (k % 2) as f64);
            if k >= freeze_at {
                let (v, y) = *frozen.get_or_insert((o.lvdt_v[0], o.leg_length_m[0]));
                o.lvdt_v[0] = v;
                o.leg_length_m[0] = y;
            }
            if let Err(e) = s.check_obs(&o) {
                // The reading at `freeze_at` is the one that repeats.
                let n = k.checked_sub(freeze_at);
                return (
                    n.unwrap_or_else(|| panic!("tripped before the freeze: {e}")),
                    e,
                );
            }
        }
        panic!("no trip");
    }

    #[test]
    fn frozen_reading_at_0_3_m_per_s_trips_in_the_predicted_periods_at_1khz() {
        let l = tests_support::limits();
        let s = Supervisor::new(l.clone(), T);
        let want = predicted_stuck_periods(&l, T, 0.3);
        assert_eq!(s.stuck_trip_periods(0.3), want);
        assert!(want <= 5, "{want}");
        let (n, e) = freeze_while_ramping(T, 0.3, 200);
        assert_eq!(n, u64::from(want), "{e}");
        let FaultReason::Stuck {
            leg: 0,
            identical: true,
            periods,
            speed_m_per_s,
            evidence_nats,
        } = e
        else {
            panic!("{e}")
        };
        assert_eq!(u64::from(periods), n);
        assert!((speed_m_per_s - 0.3).abs() < 1e-6, "{speed_m_per_s}");
        assert!(evidence_nats >= s.stuck_threshold_nats());
        let msg = e.to_string();
        assert!(
            msg.starts_with("LVDT of leg 1 is stuck: identical readings for 5 periods while the leg was last seen moving at 300 mm/s"),
            "{msg}"
        );
    }

    #[test]
    fn at_100_hz_one_period_suffices_from_0_25_m_per_s_not_at_0_05() {
        let l = tests_support::limits();
        let t = 0.01;
        let s = Supervisor::new(l.clone(), t);
        assert_eq!(s.stuck_velocity_window_periods(), 1);
        // 0.25 m/s: 2.5 mm per period, one frozen reading is enough.
        assert_eq!(predicted_stuck_periods(&l, t, 0.25), 1);
        assert_eq!(s.stuck_trip_periods(0.25), 1);
        let (n, e) = freeze_while_ramping(t, 0.25, 50);
        assert_eq!(n, 1, "{e}");
        // 0.05 m/s: the speed seen over the last 10 ms, less its noise
        // (31 mm/s at the false-alarm quantile) and 15 ms at 10 m/s^2, proves
        // no motion: only the at-rest rule is left.
        assert_eq!(
            predicted_stuck_periods(&l, t, 0.05),
            STUCK_IDENTICAL_SAMPLES
        );
        let (n, e) = freeze_while_ramping(t, 0.05, 50);
        assert_eq!(n, u64::from(STUCK_IDENTICAL_SAMPLES), "{e}");
        assert!(
            matches!(e, FaultReason::Stuck { evidence_nats, .. } if evidence_nats == 0.0),
            "{e}"
        );
        // The speed from which one period suffices at 100 Hz.
        let v1 = (1..=1000)
            .map(|i| i as f64 * 1e-3)
            .find(|&v| s.stuck_trip_periods(v) == 1)
            .unwrap();
        assert!((0.2..0.25).contains(&v1), "{v1}");
    }

    #[test]
    fn the_documented_latency_table_holds() {
        // docs/rig.md and the module doc: 1 kHz and 100 Hz rows.
        let l = tests_support::limits();
        let speeds = [0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.5, 1.0];
        for (t, want) in [
            (T, [25, 25, 25, 25, 25, 5, 1, 1]),
            (0.01, [25, 25, 25, 25, 1, 1, 1, 1]),
        ] {
            let s = Supervisor::new(l.clone(), t);
            let got: Vec<u32> = speeds.iter().map(|&v| s.stuck_trip_periods(v)).collect();
            assert_eq!(got, want, "T = {t}");
        }
    }

    #[test]
    fn trip_periods_follow_the_formula_over_speed_at_1khz_and_100hz() {
        let l = tests_support::limits();
        for t in [T, 0.01] {
            let s = Supervisor::new(l.clone(), t);
            let mut last = u32::MAX;
            for i in 1..=100 {
                let v = 0.01 * i as f64;
                let n = s.stuck_trip_periods(v);
                assert_eq!(n, predicted_stuck_periods(&l, t, v), "T = {t}, v = {v}");
                // Faster is never slower to detect.
                assert!(n <= last, "T = {t}, v = {v}");
                last = n;
            }
            let table: Vec<String> = [0.02, 0.05, 0.1, 0.15, 0.2, 0.3, 0.5, 1.0]
                .iter()
                .map(|&v| format!("{v} m/s: {}", s.stuck_trip_periods(v)))
                .collect();
            eprintln!(
                "T = {t} s, window {} periods: {}",
                s.stuck_velocity_window_periods(),
                table.join(", ")
            );
            // The simulated freeze agrees with the prediction at a few speeds.
            for v in [0.1, 0.2, 0.5, 1.0] {
                let (n, e) = freeze_while_ramping(t, v, 25);
                assert_eq!(
                    n,
                    u64::from(s.stuck_trip_periods(v)),
                    "T = {t}, v = {v}: {e}"
                );
            }
        }
    }

    /// splitmix64 -> standard normal (Box-Muller), seeded.
    struct Gauss(u64);
    impl Gauss {
        fn uniform(&mut self) -> f64 {
            self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        }
        fn next(&mut self) -> f64 {
            let u1 = self.uniform().max(1e-300);
            let u2 = self.uniform();
            (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
        }
    }

    #[test]
    fn live_noisy_lvdts_never_trip_stuck_in_a_minute() {
        // 1 mV rms white noise, 16-bit +-10.24 V converter, 60 s at 1 kHz.
        // Legs 1-3 at rest, legs 4-6 in a 0.5 Hz 0.1 m sine (0.31 m/s, 0.99
        // m/s^2 peaks) at three phases.
        let lsb = 20.48 / 65536.0;
        let mut s = sup();
        let mut g = Gauss(20_050_704);
        let (mut max_nats, mut repeats, mut longest) = (0.0f64, 0u64, 0u32);
        for k in 0..60_000u64 {
            let t = k as f64 * T;
            let mut o = Observation::at_rest(1.3);
            o.tick.index = k;
            for leg in 0..LEGS {
                let y = if leg < 3 {
                    1.25 + 0.01 * leg as f64
                } else {
                    1.3 + 0.1 * (std::f64::consts::PI * t + leg as f64).sin()
                };
                let v = ((y - 1.3) / 0.03 + 1e-3 * g.next()) / lsb;
                o.lvdt_v[leg] = v.round() * lsb;
                o.leg_length_m[leg] = 0.03 * o.lvdt_v[leg] + 1.3;
            }
            if let Err(e) = s.check_obs(&o) {
                panic!("tripped at {t:.3} s: {e}");
            }
            for h in &s.legs {
                max_nats = max_nats.max(h.stuck.evidence_nats);
                longest = longest.max(h.stuck.identical);
                repeats += u64::from(h.stuck.identical > 0);
            }
        }
        eprintln!(
            "live LVDTs, 60 s: {repeats} repeated readings, longest run {longest}, most evidence {max_nats:.2} nats (trip at {:.1})",
            s.stuck_threshold_nats()
        );
        // The signal does repeat (at rest ~12 % of samples): the test sees runs.
        assert!(repeats > 10_000, "{repeats}");
    }

    #[test]
    fn a_live_leg_braking_at_the_bound_then_resting_does_not_trip() {
        // Stop-and-go at 5 m/s^2 (the shipped bound) between 0 and 0.3 m/s,
        // with 1 mV noise, 16-bit quantised: each stop is a chance for a
        // stale speed to be taken as motion.
        let lsb = 20.48 / 65536.0;
        let a = tests_support::limits().stuck_max_decel_m_per_s2;
        let mut s = sup();
        let mut g = Gauss(7);
        let (mut y, mut v) = (1.2, 0.0f64);
        let cycle = 0.06 + 0.06 + 0.05; // accelerate, brake, rest (s)
        for k in 0..20_000u64 {
            let n = (k as f64 * T / cycle).floor();
            let tc = k as f64 * T - n * cycle;
            let acc = if tc < 0.06 {
                a
            } else if tc < 0.12 {
                -a
            } else {
                0.0
            };
            v = (v + acc * T).max(0.0);
            if tc >= 0.12 {
                v = 0.0;
            }
            // Out and back: 18 mm per move.
            y += if n % 2.0 == 0.0 { v * T } else { -v * T };
            let mut o = Observation::at_rest(1.3);
            o.tick.index = k;
            for leg in 0..LEGS {
                let yl = if leg == 0 { y } else { 1.3 };
                let x = ((yl - 1.3) / 0.03 + 1e-3 * g.next()) / lsb;
                o.lvdt_v[leg] = x.round() * lsb;
                o.leg_length_m[leg] = 0.03 * o.lvdt_v[leg] + 1.3;
            }
            if let Err(e) = s.check_obs(&o) {
                panic!("tripped at tick {k}: {e}");
            }
        }
    }

    #[test]
    fn force_and_fk_residual() {
        let mut s = sup();
        let mut o = Observation::at_rest(1.3);
        o.lvdt_v[0] += 1e-3;
        o.leg_force_n[2] = -12500.0;
        assert!(matches!(
            s.check_obs(&o),
            Err(FaultReason::Force { leg: 2, .. })
        ));
        let mut s = sup();
        let mut o = Observation::at_rest(1.3);
        o.fk_residual_m = Some(0.002);
        assert!(matches!(
            s.check_obs(&o),
            Err(FaultReason::FkResidual { .. })
        ));
        let mut s = sup();
        o.fk_residual_m = Some(f64::NAN);
        assert!(
            matches!(s.check_obs(&o), Err(FaultReason::FkResidual { residual_m, .. }) if residual_m.is_infinite())
        );
        let mut s = sup();
        o.fk_residual_m = Some(0.0005);
        assert!(s.check_obs(&o).is_ok());
    }

    #[test]
    fn following_error_trips_and_ramps() {
        let mut s = sup();
        run_ok(&mut s, 5);
        let mut o = moving(5);
        let d = o.desired_length_m.as_mut().unwrap();
        d[3] += 0.021;
        let e = s.check_obs(&o).unwrap_err();
        assert!(
            matches!(e, FaultReason::FollowingError { leg: 3, .. }),
            "{e}"
        );
        assert_eq!(e.stop_kind(), StopKind::Ramp);
        assert!(
            e.to_string().contains("leg 4 following error -21.00 mm"),
            "{e}"
        );
    }

    #[test]
    fn soft_end_stop_moving_in_trips_moving_out_does_not() {
        // Leg 2 inside the lower zone (< 1.01 m): moving out is fine.
        let mut s = sup();
        for k in 0..100u64 {
            let mut o = Observation::at_rest(1.3);
            o.leg_length_m[1] = 1.002 + 0.0001 * k as f64; // +0.1 m/s
            o.lvdt_v = o.leg_length_m.map(|y| (y - 1.3) / 0.03 + 1e-7 * k as f64);
            s.check_obs(&o).unwrap();
        }
        // Moving in at 0.1 m/s trips once the filtered velocity passes the creep speed.
        let mut s = sup();
        let mut tripped = None;
        for k in 0..100u64 {
            let mut o = Observation::at_rest(1.3);
            o.leg_length_m[1] = 1.009 - 0.0001 * k as f64;
            o.lvdt_v = o.leg_length_m.map(|y| (y - 1.3) / 0.03 + 1e-7 * k as f64);
            if let Err(e) = s.check_obs(&o) {
                tripped = Some((k, e));
                break;
            }
        }
        let (k, e) = tripped.unwrap();
        assert!(
            matches!(
                e,
                FaultReason::SoftEndStop {
                    leg: 1,
                    reference: false,
                    ..
                }
            ),
            "{e}"
        );
        assert!(k < 20, "{k}");
        // Moving in: hold (lock the leg), not a ramp that starts in the zone.
        assert_eq!(e.stop_kind(), StopKind::Hold);
        // A reference in the zone trips at once, and is ramped away from.
        let mut s = sup();
        let mut o = Observation::at_rest(1.3);
        let mut d = [1.3; LEGS];
        d[5] = 1.595;
        o.desired_length_m = Some(d);
        let e = s.check_obs(&o).unwrap_err();
        assert!(matches!(
            e,
            FaultReason::SoftEndStop {
                leg: 5,
                reference: true,
                ..
            }
        ));
        assert_eq!(e.stop_kind(), StopKind::Ramp);
        // During that stop the ramp starts where the platform is, possibly in
        // the zone: not a second trip (which would turn the ramp into a hold).
        let mut s = sup();
        let mut o = Observation::at_rest(1.595);
        o.desired_length_m = Some([1.595; LEGS]);
        o.ramp_from_measured = true;
        s.check_obs(&o).unwrap();
        o.ramp_from_measured = false;
        assert!(s.check_obs(&o).is_err());
    }

    /// One wake-up that missed many periods trips at once, whatever the
    /// periods before it did (a streak of clean ticks does not dilute it).
    #[test]
    fn one_wake_up_that_misses_too_many_periods_is_a_stall_at_once() {
        let mut s = sup();
        for k in 0..20 {
            s.check_obs(&moving(k)).unwrap();
        }
        let mut o = moving(20);
        o.tick.missed = 1995;
        o.tick.late_s = 0.0004;
        match s.check_obs(&o) {
            Err(FaultReason::LoopStall {
                missed: 1995,
                extra_s,
                ..
            }) => assert!((extra_s - 1.9954).abs() < 1e-9, "{extra_s}"),
            e => panic!("{e:?}"),
        }
        assert_eq!(
            FaultReason::LoopStall {
                missed: 3,
                extra_s: 0.003,
                max_s: 0.005,
                misses_max: 3
            }
            .stop_kind(),
            StopKind::Hold
        );
        // Exactly `deadline_misses_max` in one wake-up: a stall too.
        let mut s = sup();
        s.check_obs(&moving(0)).unwrap();
        let mut o = moving(1);
        o.tick.missed = s.limits().deadline_misses_max;
        assert!(matches!(
            s.check_obs(&o),
            Err(FaultReason::LoopStall { .. })
        ));
        // One missed period is not: lateness below the time bound.
        let mut s = sup();
        s.check_obs(&moving(0)).unwrap();
        let mut o = moving(1);
        o.tick.missed = 1;
        o.tick.late_s = 0.0009;
        s.check_obs(&o).unwrap();
        // The time bound: soft end-stop zone over the top leg speed.
        let l = s.limits().clone();
        assert_eq!(s.stall_max_s(), l.soft_end_stop_m / l.max_leg_speed_m_per_s);
    }

    #[test]
    fn consecutive_deadline_misses_trip() {
        let mut s = sup();
        let mut o = moving(0);
        s.check_obs(&o).unwrap();
        for k in 1..=2 {
            o = moving(k);
            o.tick.missed = 1;
            s.check_obs(&o).unwrap();
        }
        // A good period resets the streak.
        s.check_obs(&moving(3)).unwrap();
        for k in 4..=5 {
            o = moving(k);
            o.tick.missed = 1;
            s.check_obs(&o).unwrap();
        }
        o = moving(6);
        o.tick.missed = 1;
        o.tick.late_s = 0.0012;
        assert_eq!(
            s.check_obs(&o),
            Err(FaultReason::DeadlineMisses {
                consecutive: 3,
                late_s: 0.0012
            })
        );
    }

    #[test]
    fn hardware_reasons_hold() {
        let r = FaultReason::Hardware(HalError::Write {
            channel: Channel::leg(ChannelKind::Valve, 2),
            fault: FaultKind::Bus,
        });
        assert_eq!(r.stop_kind(), StopKind::Hold);
        assert_eq!(
            r.to_string(),
            "hardware: writing the valve channel of leg 3 failed: bus transfer failed"
        );
    }
}

#[cfg(test)]
mod supply_residual_tests {
    //! The supply-loss residual against an independent plant: the leg model
    //! of `hydraulic-model` (`derivatives`, RK4) with a prescribed stroke and
    //! a first-order Hall low-pass integrated with the plant, not the
    //! detector's own discrete formulas.
    use super::tests_support::{CheckObservation, Observation};
    use super::*;
    use hydraulic_model::{LegState, derivatives, rest_pressures_pa};

    const T: f64 = 0.001;
    /// Plant sub-steps per period.
    const SUB: usize = 20;
    /// LVDT and Hall calibrations of the tests (nominal).
    const LVDT_M_PER_V: f64 = 0.03;
    const LVDT_OFFSET_M: f64 = 1.30;
    const HALL_N_PER_A: f64 = 2000.0;

    fn shipped() -> SupervisorLimits {
        tests_support::limits()
    }

    fn checked() -> Supervisor {
        Supervisor::new(shipped(), T).with_hydraulics(ActuatorParams::reference())
    }

    fn threshold() -> f64 {
        shipped().supply_residual.unwrap().threshold_nats
    }

    /// Observation of six legs at lengths `y`, forces `f` (Hall, N), the
    /// command written last period `u`; a tiny dither keeps the LVDT codes
    /// changing (a live converter), as the plant's noise would.
    fn obs(k: u64, y: [f64; LEGS], f: [f64; LEGS], u: [f64; LEGS]) -> Observation {
        let mut o = Observation::at_rest(1.3);
        o.tick.index = k;
        o.tick.t_s = k as f64 * T;
        for i in 0..LEGS {
            let dither = 1e-6 * ((k as f64) * 1.7 + i as f64).sin();
            o.lvdt_v[i] = (y[i] - LVDT_OFFSET_M) / LVDT_M_PER_V + dither;
            o.leg_length_m[i] = LVDT_M_PER_V * o.lvdt_v[i] + LVDT_OFFSET_M;
            o.leg_force_n[i] = f[i];
            o.hall_a[i] = f[i] / HALL_N_PER_A;
        }
        o.last_command_v = u;
        o
    }

    /// One leg of the plant: stroke prescribed `s(t) = s0 + v t`, a constant
    /// valve command, the supply switchable.
    struct Leg {
        p: ActuatorParams,
        state: LegState,
        s0_m: f64,
        v_m_per_s: f64,
        hall_n: f64,
        t_s: f64,
    }

    impl Leg {
        /// Starts in steady flow for the speed and command: integrated
        /// healthy for 0.5 s before the test's first period.
        fn new(s0_m: f64, v_m_per_s: f64, command_v: f64) -> Leg {
            let p = ActuatorParams::reference();
            let (p1, p2) = rest_pressures_pa(&p, 0.0, &p.supply);
            let mut leg = Leg {
                p,
                state: LegState::at_rest(0.0, p1, p2),
                s0_m,
                v_m_per_s,
                hall_n: 0.0,
                t_s: -0.5,
            };
            let sup = p.supply;
            while leg.t_s < -0.5 * T {
                leg.step(command_v, &sup);
            }
            leg.hall_n = leg.force_n(&sup);
            leg.t_s = 0.0;
            leg
        }

        fn stroke_m(&self, t_s: f64) -> f64 {
            self.s0_m + self.v_m_per_s * t_s.max(0.0)
        }

        fn force_n(&self, sup: &Supply) -> f64 {
            let s = self.stroke_m(self.t_s);
            derivatives(&self.p, &self.state, s, self.v_m_per_s, 0.0, sup)
                .1
                .force_n
        }

        /// One period under `command_v` (RK4 sub-steps), the Hall low-pass
        /// (100 Hz, the shipped `hall_bandwidth_hz`) integrated alongside.
        fn step(&mut self, command_v: f64, sup: &Supply) {
            let h = T / SUB as f64;
            let tau = 1.0 / (2.0 * core::f64::consts::PI * 100.0);
            for _ in 0..SUB {
                let v = self.v_m_per_s;
                let f = |st: &LegState, t: f64| {
                    derivatives(&self.p, st, self.stroke_m(t), v, command_v, sup)
                };
                let (k1, _) = f(&self.state, self.t_s);
                let (k2, _) = f(&self.state.add_scaled(&k1, 0.5 * h), self.t_s + 0.5 * h);
                let (k3, _) = f(&self.state.add_scaled(&k2, 0.5 * h), self.t_s + 0.5 * h);
                let (k4, _) = f(&self.state.add_scaled(&k3, h), self.t_s + h);
                let d = k1.add(&k2.scale(2.0)).add(&k3.scale(2.0)).add(&k4);
                self.state = self.state.add_scaled(&d, h / 6.0);
                self.t_s += h;
                let force = self.force_n(sup);
                self.hall_n += (force - self.hall_n) * (1.0 - (-h / tau).exp());
            }
        }
    }

    /// One period: the check's result and the evidence after it.
    type Period = (Result<(), FaultReason>, Option<[f64; LEGS]>);

    /// Six legs extending at 50 mm/s under +2 V (below the stuck detector's
    /// hard-command figure), leg `lost`'s supply gone from period `at` on.
    /// Returns the supervisor's result and evidence for each period.
    fn extending_run(
        s: &mut Supervisor,
        lost: Option<(usize, u64)>,
        periods: u64,
        missed_at: Option<u64>,
    ) -> Vec<Period> {
        let u = 2.0;
        let mut legs: Vec<Leg> = (0..LEGS).map(|_| Leg::new(0.2, 0.05, u)).collect();
        let p = ActuatorParams::reference();
        let healthy = p.supply;
        let gone = Supply {
            supply_pa: p.supply.return_pa,
            return_pa: p.supply.return_pa,
        };
        let mut out = Vec::new();
        let mut last_u = [u; LEGS];
        for k in 0..periods {
            let y: [f64; LEGS] = core::array::from_fn(|i| 1.0 + legs[i].stroke_m(legs[i].t_s));
            let f: [f64; LEGS] = core::array::from_fn(|i| legs[i].hall_n);
            let mut o = obs(k, y, f, last_u);
            if missed_at == Some(k) {
                o.tick.missed = 1;
            }
            out.push((s.check_obs(&o), s.supply_residual_evidence_nats()));
            for (i, leg) in legs.iter_mut().enumerate() {
                let sup = match lost {
                    Some((l, at)) if l == i && k + 1 >= at => &gone,
                    _ => &healthy,
                };
                leg.step(u, sup);
            }
            last_u = [u; LEGS];
        }
        out
    }

    #[test]
    fn a_constant_force_leg_at_rest_with_null_command_gives_no_evidence() {
        let mut s = checked();
        assert!(s.supply_residual_active());
        let mut max = 0.0f64;
        let mut valid = 0;
        for k in 0..2000 {
            let o = obs(k, [1.3; LEGS], [3000.0; LEGS], [0.0; LEGS]);
            s.check_obs(&o).unwrap();
            if let Some(e) = s.supply_residual_evidence_nats() {
                valid += 1;
                max = e.iter().fold(max, |m, v| m.max(v.abs()));
            }
        }
        // The first observation primes the model; the next five fill the
        // window (5 periods): evidence from the sixth on.
        assert_eq!(valid, 2000 - 5);
        assert!(max < 1e-6, "evidence {max} nats at rest");
    }

    #[test]
    fn healthy_legs_extending_under_command_do_not_trip() {
        let mut s = checked();
        let run = extending_run(&mut s, None, 2000, None);
        let max = run
            .iter()
            .filter_map(|r| r.1)
            .flatten()
            .fold(f64::MIN, f64::max);
        eprintln!("healthy extending at 50 mm/s, +2 V: max evidence {max:.2} nats");
        assert!(run.iter().all(|r| r.0.is_ok()), "a healthy trip");
        assert!(max < 0.5 * threshold(), "{max}");
    }

    #[test]
    fn a_lost_supply_while_extending_trips_on_that_leg_within_the_window() {
        let at = 500;
        for leg in [0, 4] {
            let mut s = checked();
            let run = extending_run(&mut s, Some((leg, at)), 700, None);
            let (k, reason) = run
                .iter()
                .enumerate()
                .find_map(|(k, r)| r.0.err().map(|e| (k as u64, e)))
                .expect("no trip");
            let Some(FaultReason::SupplyLost {
                leg: l,
                periods,
                residual_n,
                expected_n,
                evidence_nats,
            }) = Some(reason)
            else {
                panic!("{reason}");
            };
            eprintln!("leg {} lost at {at}: tripped at {k}: {reason}", leg + 1);
            assert_eq!(l, leg);
            assert_eq!(periods, 5);
            // Lost at `at`: the first reading that shows it is at `at`.
            assert!((at..=at + 5).contains(&k), "tripped at {k}");
            assert!(evidence_nats >= threshold());
            // The force fell, as the lost-supply model predicts.
            assert!(
                residual_n < 0.0 && expected_n < 0.0,
                "{residual_n} {expected_n}"
            );
            assert_eq!(reason.stop_kind(), StopKind::Hold);
            assert!(reason.to_string().contains("supply lost?"), "{reason}");
            // The diagnostic shows the same evidence; the other legs none.
            let e = run[k as usize].1.unwrap();
            assert_eq!(e[leg], evidence_nats);
            for (i, v) in e.iter().enumerate() {
                if i != leg {
                    assert!(*v < 0.5 * threshold(), "leg {}: {v}", i + 1);
                }
            }
        }
    }

    #[test]
    fn a_missed_period_restarts_the_window_instead_of_tripping() {
        let at = 500;
        let first = {
            let mut s = checked();
            let run = extending_run(&mut s, Some((2, at)), 700, None);
            run.iter().position(|r| r.0.is_err()).unwrap() as u64
        };
        let mut s = checked();
        let run = extending_run(&mut s, Some((2, at)), 700, Some(first));
        let n = 5;
        // The period that would have tripped is missed: no trip, no evidence,
        // and none until the window has filled again.
        for k in first..first + n {
            assert!(run[k as usize].0.is_ok(), "trip at {k}");
            assert!(run[k as usize].1.is_none(), "evidence at {k}");
        }
        assert!(run[(first + n) as usize].1.is_some());
        // The supply is still lost: found again once the window is full.
        let again = run.iter().position(|r| r.0.is_err()).unwrap() as u64;
        assert!(again >= first + n, "{again}");
        assert!(matches!(
            run[again as usize].0,
            Err(FaultReason::SupplyLost { leg: 2, .. })
        ));
    }

    #[test]
    fn with_hydraulics_leaves_the_check_off_with_transducers_or_without_the_table() {
        let p = ActuatorParams::reference();
        let plain = Supervisor::new(shipped(), T);
        assert!(!plain.supply_residual_active());
        assert!(plain.supply_residual_evidence_nats().is_none());
        assert!(
            Supervisor::new(shipped(), T)
                .with_hydraulics(p)
                .supply_residual_active()
        );
        let mut with_transducers = shipped();
        with_transducers.supply_range_pa = Some([70e5, 160e5]);
        let s = Supervisor::new(with_transducers, T).with_hydraulics(p);
        assert!(!s.supply_residual_active());
        let mut without = shipped();
        without.supply_residual = None;
        let mut s = Supervisor::new(without, T).with_hydraulics(p);
        assert!(!s.supply_residual_active());
        // Off means off: the lost-supply pattern does not trip it.
        let run = extending_run(&mut s, Some((0, 100)), 300, None);
        assert!(run.iter().all(|r| r.0.is_ok() && r.1.is_none()));
    }

    #[test]
    fn clear_history_restarts_the_window() {
        let mut s = checked();
        for k in 0..10 {
            s.check_obs(&obs(k, [1.3; LEGS], [0.0; LEGS], [0.0; LEGS]))
                .unwrap();
        }
        assert!(s.supply_residual_evidence_nats().is_some());
        s.clear_history();
        assert!(s.supply_residual_evidence_nats().is_none());
    }
}
