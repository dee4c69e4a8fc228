//! The safety supervisor: every period, before a command is written, it checks
//! what the sensors say and what the loop wants, and trips on the first thing
//! that is wrong. A trip is a [`FaultReason`] that says what, where (leg 1..6)
//! and by how much; the lifecycle latches it (see [`crate::lifecycle`]).
//!
//! Checks, in the order they run:
//!
//! | check | trips when | stop |
//! |---|---|---|
//! | hardware | a read or write of a channel failed | hold |
//! | NaN | an LVDT or Hall reading is not finite | hold |
//! | stall | one wake-up missed `deadline_misses_max` periods or more, or came later than `soft_end_stop_mm / max_leg_speed_m_per_s` after its period (a leg at top speed crosses the soft end-stop zone in that time) (`deadlines`) | hold |
//! | range | a raw LVDT voltage or Hall current is outside its plausible band (`limits`, as the rows below but for stuck and supply residual) | hold |
//! | supply pressure | a valve's P-port pressure is below `[supply_pressure].range_bar` (supply lost) or above it (transducer or relief fault); only on rigs with supply transducers | hold |
//! | chamber pressure | a cap- or rod-side pressure is not finite or outside `[chamber_pressure].range_bar` (transducer fault); only on rigs with chamber transducers | hold |
//! | rate of change | a leg length moved more than `max_leg_speed * T + noise` in one period | hold |
//! | stuck | during a run of bit-identical LVDT readings the evidence "frozen vs live" reaches `ln(1 / stuck_false_alarm_per_sample)`, or the run reaches `stuck_rest_identical_samples` (at rest), or the reading stays inside its noise band for `stuck_window_s` while its valve is commanded harder than `stuck_min_command_v` (`stuck`) | hold |
//! | force | `|F|` from the Hall channel exceeds `force_max_n` | hold |
//! | FK residual | forward kinematics cannot explain the six lengths to `fk_residual_max` | hold |
//! | supply residual | without supply transducers (`[supervisor.supply_residual]`): over the last `window_periods` periods a leg's force has fallen short of the nominal model's prediction for the commands written the way a P port at return pressure would make it, at `threshold_nats` of evidence (`supply_residual`) | hold |
//! | soft end stop | a leg is inside the end-stop zone and still moving into it (hold: lock it before the mechanical stop), or the reference asks for a length inside the zone (ramp; the approach, the park ramp and a stop's ramp start at the measured pose, possibly in the zone, and are not checked) | hold / ramp |
//! | following error | `|l - l_d| > following_error_max` on a leg | ramp |
//! | deadlines | `deadline_misses_max` periods were missed over consecutive late wake-ups (`deadlines`) | ramp |
//!
//! *Hold* means the feedback cannot be trusted, so nothing is steered: valves
//! null at once (critically centred spools lock the cylinders, the platform
//! stays where it is), then valve enable off. *Ramp* means the feedback is good
//! and the platform is driven to the park pose at `park_speed` before the
//! valves are nulled and the enable dropped.
//!
//! The checks live one concern a file: `limits` (the bounds of
//! `[supervisor]`), `deadlines` (the loop's timing), `stuck` (the
//! frozen-LVDT detector), `supply_residual` (supply loss without
//! transducers), and `reason` (the trip and how to stop for it). The
//! stuck detector's derivation, its latency table and the supply residual's
//! method are in docs/rig.md, "Supervisor".
//!
//! The supervisor allocates nothing and never panics; it is called from the
//! real-time loop.
//!
//! ```
//! use afc::{LoopSettings, Reading};
//! use rig_loop::supervisor::{Demand, FaultReason, Supervisor};
//! # let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs/rig.toml");
//! # let rig = rig_config::RigConfig::load(std::path::Path::new(path)).unwrap();
//! # let limits = rig_config::SupervisorLimits { supply_range_pa: None, ..rig.supervisor };
//! let mut sup = Supervisor::new(limits, 0.001);
//! // Every leg at mid-stroke (1.3 m through the nominal calibration).
//! let mut r = Reading { leg_length_m: [1.3; 6], ..Reading::default() };
//! assert!(sup.check(&r, &Demand::NONE).is_ok());
//! // A NaN on leg 3's LVDT, found once (by `Reading::read` on a rig).
//! r.raw.lvdt_v[2] = f64::NAN;
//! r.find_non_finite();
//! assert!(matches!(sup.check(&r, &Demand::NONE), Err(FaultReason::NotFinite { leg: 2, .. })));
//! ```

use afc::Reading;
use hal_traits::LEGS;

use rig_config::SupervisorLimits;

mod deadlines;
mod limits;
mod reason;
mod stuck;
mod supply_residual;
#[cfg(test)]
mod supply_residual_tests;
#[cfg(test)]
mod tests;
#[cfg(any(test, feature = "test-support"))]
pub mod tests_support;

pub use reason::{FaultReason, StopKind};
use stuck::{StuckModel, StuckTracker};
use supply_residual::SupplyResidual;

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

pub use rig_config::STUCK_IDENTICAL_SAMPLES;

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

    /// The limits in force.
    pub fn limits(&self) -> &SupervisorLimits {
        &self.limits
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
}
