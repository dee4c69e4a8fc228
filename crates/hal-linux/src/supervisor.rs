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
//! | range | a raw LVDT voltage or Hall current is outside its plausible band | hold |
//! | supply pressure | a valve's P-port pressure is below `[supply_pressure].range_bar` (supply lost) or above it (transducer or relief fault); only on rigs with supply transducers | hold |
//! | rate of change | a leg length moved more than `max_leg_speed * T + noise` in one period | hold |
//! | stuck | an LVDT gives the identical value `stuck_identical_samples` times running, or stays inside its noise band for `stuck_window_s` while its valve is commanded harder than `stuck_min_command_v` | hold |
//! | force | `|F|` from the Hall channel exceeds `force_max_n` | hold |
//! | FK residual | forward kinematics cannot explain the six lengths to `fk_residual_max` | hold |
//! | soft end stop | a leg is inside the end-stop zone and still moving into it, or the reference asks for a length inside the zone | ramp |
//! | following error | `|l - l_d| > following_error_max` on a leg | ramp |
//! | deadlines | `deadline_misses_max` consecutive periods were missed | ramp |
//!
//! *Hold* means the feedback cannot be trusted, so nothing is steered: valves
//! null at once (critically centred spools lock the cylinders, the platform
//! stays where it is), then valve enable off. *Ramp* means the feedback is good
//! and the platform is driven to the park pose at `park_speed` before the
//! valves are nulled and the enable dropped.
//!
//! The supervisor allocates nothing and never panics; it is called from the
//! real-time loop.
//!
//! ```
//! use hal_linux::supervisor::{FaultReason, Observation, Supervisor};
//! # let limits = hal_linux::supervisor::tests_support::limits();
//! let mut sup = Supervisor::new(limits, 0.001);
//! let mut obs = Observation::at_rest(1.3);
//! assert!(sup.check(&obs).is_ok());
//! obs.lvdt_v[2] = f64::NAN;
//! assert!(matches!(sup.check(&obs), Err(FaultReason::NotFinite { leg: 2, .. })));
//! ```

use hal_traits::{Channel, ChannelKind, FaultKind, HalError, LEGS, Tick};

use crate::config::SupervisorLimits;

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
    #[error("LVDT of leg {} is stuck: {}", leg + 1, if *identical { "identical readings" } else { "no motion under a hard valve command" })]
    Stuck {
        /// The leg.
        leg: usize,
        /// Tripped on identical readings (true) or on no motion while commanded.
        identical: bool,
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
    /// The controlled stop did not reach the park pose in time.
    #[error("park pose not reached within {timeout_s:.1} s")]
    ParkTimeout {
        /// The timeout, s.
        timeout_s: f64,
    },
    /// The calibration could not be used (missing, malformed, too old).
    #[error("calibration refused")]
    Calibration,
    /// An operator stop.
    #[error("stop requested by the operator")]
    Operator,
    /// The control software failed (reference, ramp or controller step).
    #[error("control software: {0}")]
    Software(&'static str),
}

impl FaultReason {
    /// How to stop for this reason.
    pub fn stop_kind(&self) -> StopKind {
        match self {
            FaultReason::SoftEndStop { .. }
            | FaultReason::FollowingError { .. }
            | FaultReason::DeadlineMisses { .. }
            | FaultReason::Operator => StopKind::Ramp,
            _ => StopKind::Hold,
        }
    }
}

/// What the supervisor looks at in one period. All arrays are per leg.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    /// The tick of this period.
    pub tick: Tick,
    /// Raw LVDT volts.
    pub lvdt_v: [f64; LEGS],
    /// Calibrated leg lengths, m.
    pub leg_length_m: [f64; LEGS],
    /// Hall currents, A.
    pub hall_a: [f64; LEGS],
    /// Leg forces from the Hall calibration, N.
    pub leg_force_n: [f64; LEGS],
    /// Desired leg lengths, m (None when nothing is tracked: inactive).
    pub desired_length_m: Option<[f64; LEGS]>,
    /// The valve command written last period, V.
    pub last_command_v: [f64; LEGS],
    /// Forward-kinematics residual, m (None: not computed; infinite: failed).
    pub fk_residual_m: Option<f64>,
    /// Supply pressure at each valve's P port, Pa (None: no transducers).
    pub supply_pa: Option<[f64; LEGS]>,
}

impl Observation {
    /// A platform at rest with every leg at `length_m` under the nominal LVDT
    /// calibration (a = 0.03 m/V, b = 1.30 m), no command, no reference.
    pub fn at_rest(length_m: f64) -> Self {
        Observation {
            tick: Tick::default(),
            lvdt_v: [(length_m - 1.30) / 0.03; LEGS],
            leg_length_m: [length_m; LEGS],
            hall_a: [0.0; LEGS],
            leg_force_n: [0.0; LEGS],
            desired_length_m: None,
            last_command_v: [0.0; LEGS],
            fk_residual_m: None,
            supply_pa: None,
        }
    }
}

#[derive(Debug, Clone, Copy, Default)]
struct LegHistory {
    last_length_m: f64,
    last_raw_v: f64,
    identical: u32,
    window_min_m: f64,
    window_max_m: f64,
    window_s: f64,
    velocity_m_per_s: f64,
}

/// Largest identical LVDT readings in a row before "stuck". A live LVDT on a
/// 16-bit converter has at least an LSB of noise, so a run this long at 1 kHz
/// means the value is frozen (a dead driver, a stale file, a hung ADC).
pub const STUCK_IDENTICAL_SAMPLES: u32 = 25;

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
    legs: [LegHistory; LEGS],
    primed: bool,
    deadline_streak: u32,
}

impl Supervisor {
    /// A supervisor for a loop of period `period_s`.
    pub fn new(limits: SupervisorLimits, period_s: f64) -> Self {
        Supervisor {
            limits,
            period_s,
            legs: [LegHistory::default(); LEGS],
            primed: false,
            deadline_streak: 0,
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
    }

    /// Check one period. The first failing check wins.
    pub fn check(&mut self, o: &Observation) -> Result<(), FaultReason> {
        let l = &self.limits;
        // NaN first: everything below compares numbers.
        for leg in 0..LEGS {
            if !o.lvdt_v[leg].is_finite() || !o.leg_length_m[leg].is_finite() {
                return Err(FaultReason::NotFinite {
                    kind: ChannelKind::Lvdt,
                    leg,
                });
            }
            if !o.hall_a[leg].is_finite() || !o.leg_force_n[leg].is_finite() {
                return Err(FaultReason::NotFinite {
                    kind: ChannelKind::Hall,
                    leg,
                });
            }
        }
        for leg in 0..LEGS {
            let v = o.lvdt_v[leg];
            if v < l.lvdt_range_v[0] || v > l.lvdt_range_v[1] {
                return Err(FaultReason::OutOfRange {
                    kind: ChannelKind::Lvdt,
                    leg,
                    value: v,
                    min: l.lvdt_range_v[0],
                    max: l.lvdt_range_v[1],
                });
            }
            let a = o.hall_a[leg];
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
        if l.supply_range_pa.is_some() && o.supply_pa.is_none() {
            // The config lists transducers but the backend gave no reading.
            return Err(FaultReason::Hardware(HalError::Read {
                channel: Channel::global(ChannelKind::Supply),
                fault: FaultKind::Missing,
            }));
        }
        if let Some(p) = o.supply_pa {
            for (leg, &pa) in p.iter().enumerate() {
                if !pa.is_finite() {
                    return Err(FaultReason::NotFinite {
                        kind: ChannelKind::Supply,
                        leg,
                    });
                }
                if let Some([lo, hi]) = l.supply_range_pa
                    && !(lo..=hi).contains(&pa)
                {
                    return Err(FaultReason::SupplyPressure {
                        leg,
                        pressure_pa: pa,
                        limit_pa: if pa < lo { lo } else { hi },
                        lost: pa < lo,
                    });
                }
            }
        }
        // Elapsed time since the last observation (missed periods count).
        let dt = self.period_s * (1.0 + f64::from(o.tick.missed));
        if self.primed {
            let max_step = l.max_leg_speed_m_per_s * dt + l.lvdt_noise_band_m;
            for leg in 0..LEGS {
                let h = &self.legs[leg];
                let d = o.leg_length_m[leg] - h.last_length_m;
                if d.abs() > max_step {
                    return Err(FaultReason::RateOfChange {
                        leg,
                        delta_m: d,
                        max_m: max_step,
                    });
                }
            }
        }
        // Stuck: update the trackers, then judge.
        let alpha = dt / (VELOCITY_TAU_S + dt);
        for leg in 0..LEGS {
            let y = o.leg_length_m[leg];
            let raw = o.lvdt_v[leg];
            let h = &mut self.legs[leg];
            if self.primed {
                h.identical = if raw == h.last_raw_v {
                    h.identical.saturating_add(1)
                } else {
                    0
                };
                let v = (y - h.last_length_m) / dt;
                h.velocity_m_per_s += alpha * (v - h.velocity_m_per_s);
                let hard = o.last_command_v[leg].abs() >= l.stuck_min_command_v;
                let lo = h.window_min_m.min(y);
                let hi = h.window_max_m.max(y);
                if hard && hi - lo <= l.lvdt_noise_band_m {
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
                    identical: 0,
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
        for (leg, h) in self.legs.iter().enumerate() {
            if h.identical >= STUCK_IDENTICAL_SAMPLES {
                return Err(FaultReason::Stuck {
                    leg,
                    identical: true,
                });
            }
            if h.window_s >= l.stuck_window_s {
                return Err(FaultReason::Stuck {
                    leg,
                    identical: false,
                });
            }
        }
        for leg in 0..LEGS {
            let f = o.leg_force_n[leg];
            if f.abs() > l.force_max_n {
                return Err(FaultReason::Force {
                    leg,
                    force_n: f,
                    max_n: l.force_max_n,
                });
            }
        }
        if let Some(r) = o.fk_residual_m
            && (r.is_nan() || r > l.fk_residual_max_m)
        {
            return Err(FaultReason::FkResidual {
                residual_m: if r.is_nan() { f64::INFINITY } else { r },
                max_m: l.fk_residual_max_m,
            });
        }
        let lo = l.leg_length_range_m[0] + l.soft_end_stop_m;
        let hi = l.leg_length_range_m[1] - l.soft_end_stop_m;
        for (leg, h) in self.legs.iter().enumerate() {
            let y = o.leg_length_m[leg];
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
        if let Some(d) = o.desired_length_m {
            for (leg, &yd) in d.iter().enumerate() {
                if !(lo..=hi).contains(&yd) {
                    return Err(FaultReason::SoftEndStop {
                        leg,
                        length_m: yd,
                        limit_m: if yd < lo { lo } else { hi },
                        reference: true,
                    });
                }
                let e = o.leg_length_m[leg] - yd;
                if e.abs() > l.following_error_max_m {
                    return Err(FaultReason::FollowingError {
                        leg,
                        error_m: e,
                        max_m: l.following_error_max_m,
                    });
                }
            }
        }
        if o.tick.missed > 0 {
            self.deadline_streak = self.deadline_streak.saturating_add(1);
        } else {
            self.deadline_streak = 0;
        }
        if self.deadline_streak >= l.deadline_misses_max {
            return Err(FaultReason::DeadlineMisses {
                consecutive: self.deadline_streak,
                late_s: o.tick.late_s,
            });
        }
        Ok(())
    }
}

#[doc(hidden)]
pub mod tests_support {
    //! Limits for examples and tests (the shipped `configs/rig.toml` values).
    use crate::config::SupervisorLimits;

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
            following_error_max_m: 0.02,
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
        }
    }
}

#[cfg(test)]
mod tests {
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
            s.check(&moving(k)).unwrap();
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
            s.check(&o),
            Err(FaultReason::NotFinite {
                kind: ChannelKind::Hall,
                leg: 4
            })
        );
        let mut o = moving(10);
        o.lvdt_v[0] = f64::INFINITY;
        let e = s.check(&o).unwrap_err();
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
            s.check(&healthy(k)).unwrap();
        }
        // The P port of leg 5 falls to the return pressure (2 bar).
        let mut o = healthy(100);
        o.supply_pa.as_mut().unwrap()[4] = 2e5;
        let e = s.check(&o).unwrap_err();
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
        s.check(&o).unwrap();
        let mut o = healthy(1);
        o.supply_pa.as_mut().unwrap()[1] = 170e5;
        assert!(matches!(
            s.check(&o),
            Err(FaultReason::SupplyPressure {
                leg: 1,
                lost: false,
                ..
            })
        ));
        let mut o = healthy(2);
        o.supply_pa.as_mut().unwrap()[5] = f64::NAN;
        assert_eq!(
            s.check(&o),
            Err(FaultReason::NotFinite {
                kind: ChannelKind::Supply,
                leg: 5
            })
        );
        // Transducers in the config but no reading: refused, not ignored.
        let mut s = sup();
        assert_eq!(
            s.check(&moving(0)),
            Err(FaultReason::Hardware(HalError::Read {
                channel: Channel::global(ChannelKind::Supply),
                fault: FaultKind::Missing
            }))
        );
        // No transducers in the config: nothing to check.
        let mut s = Supervisor::new(tests_support::limits(), T);
        s.check(&moving(0)).unwrap();
    }

    #[test]
    fn range_check_on_raw_volts_and_amperes() {
        let mut s = sup();
        let mut o = Observation::at_rest(1.3);
        o.lvdt_v[3] = 10.5;
        assert!(matches!(
            s.check(&o),
            Err(FaultReason::OutOfRange {
                kind: ChannelKind::Lvdt,
                leg: 3,
                ..
            })
        ));
        let mut o = Observation::at_rest(1.3);
        o.hall_a[1] = -7.0;
        assert!(matches!(
            s.check(&o),
            Err(FaultReason::OutOfRange {
                kind: ChannelKind::Hall,
                leg: 1,
                ..
            })
        ));
        // Just inside passes.
        let mut o = Observation::at_rest(1.3);
        o.hall_a[1] = -5.99;
        assert!(sup().check(&o).is_ok());
    }

    #[test]
    fn rate_of_change_trips_on_a_jump_not_on_fast_motion() {
        let mut s = sup();
        let mut o = Observation::at_rest(1.3);
        o.desired_length_m = None;
        s.check(&o).unwrap();
        // 1.9 mm in 1 ms = 1.9 m/s: possible.
        for k in 1..4 {
            let mut n = o;
            n.leg_length_m[2] += 0.0019 * k as f64;
            n.lvdt_v[2] += 0.0019 * k as f64 / 0.03;
            n.lvdt_v[0] += 1e-5 * k as f64; // keep others from looking identical
            s.check(&n).unwrap();
        }
        let mut n = o;
        n.leg_length_m[2] += 0.0019 * 3.0 + 0.003;
        n.lvdt_v[2] += 0.1;
        let e = s.check(&n).unwrap_err();
        assert!(matches!(e, FaultReason::RateOfChange { leg: 2, .. }), "{e}");
    }

    #[test]
    fn missed_periods_widen_the_rate_bound() {
        let mut s = sup();
        s.check(&Observation::at_rest(1.3)).unwrap();
        let mut n = Observation::at_rest(1.3 + 0.005);
        n.tick.missed = 2; // 3 ms elapsed: 6 mm possible
        s.check(&n).unwrap();
    }

    #[test]
    fn identical_readings_trip_stuck_after_the_count() {
        let mut s = sup();
        let o = Observation::at_rest(1.3);
        for _ in 0..STUCK_IDENTICAL_SAMPLES {
            s.check(&o).unwrap();
        }
        assert_eq!(
            s.check(&o),
            Err(FaultReason::Stuck {
                leg: 0,
                identical: true
            })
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
            if let Err(e) = s.check(&o) {
                tripped = Some((k, e));
                break;
            }
            k += 1;
        }
        let (k, e) = tripped.unwrap();
        assert_eq!(
            e,
            FaultReason::Stuck {
                leg: 5,
                identical: false
            }
        );
        // 50 ms window at 1 ms.
        assert!((49..=51).contains(&k), "{k}");
    }

    #[test]
    fn force_and_fk_residual() {
        let mut s = sup();
        let mut o = Observation::at_rest(1.3);
        o.lvdt_v[0] += 1e-3;
        o.leg_force_n[2] = -12500.0;
        assert!(matches!(
            s.check(&o),
            Err(FaultReason::Force { leg: 2, .. })
        ));
        let mut s = sup();
        let mut o = Observation::at_rest(1.3);
        o.fk_residual_m = Some(0.002);
        assert!(matches!(s.check(&o), Err(FaultReason::FkResidual { .. })));
        let mut s = sup();
        o.fk_residual_m = Some(f64::NAN);
        assert!(
            matches!(s.check(&o), Err(FaultReason::FkResidual { residual_m, .. }) if residual_m.is_infinite())
        );
        let mut s = sup();
        o.fk_residual_m = Some(0.0005);
        assert!(s.check(&o).is_ok());
    }

    #[test]
    fn following_error_trips_and_ramps() {
        let mut s = sup();
        run_ok(&mut s, 5);
        let mut o = moving(5);
        let d = o.desired_length_m.as_mut().unwrap();
        d[3] += 0.021;
        let e = s.check(&o).unwrap_err();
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
            s.check(&o).unwrap();
        }
        // Moving in at 0.1 m/s trips once the filtered velocity passes the creep speed.
        let mut s = sup();
        let mut tripped = None;
        for k in 0..100u64 {
            let mut o = Observation::at_rest(1.3);
            o.leg_length_m[1] = 1.009 - 0.0001 * k as f64;
            o.lvdt_v = o.leg_length_m.map(|y| (y - 1.3) / 0.03 + 1e-7 * k as f64);
            if let Err(e) = s.check(&o) {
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
        // A reference in the zone trips at once.
        let mut s = sup();
        let mut o = Observation::at_rest(1.3);
        let mut d = [1.3; LEGS];
        d[5] = 1.595;
        o.desired_length_m = Some(d);
        assert!(matches!(
            s.check(&o),
            Err(FaultReason::SoftEndStop {
                leg: 5,
                reference: true,
                ..
            })
        ));
    }

    #[test]
    fn consecutive_deadline_misses_trip() {
        let mut s = sup();
        let mut o = moving(0);
        s.check(&o).unwrap();
        for k in 1..=2 {
            o = moving(k);
            o.tick.missed = 1;
            s.check(&o).unwrap();
        }
        // A good period resets the streak.
        s.check(&moving(3)).unwrap();
        for k in 4..=5 {
            o = moving(k);
            o.tick.missed = 1;
            s.check(&o).unwrap();
        }
        o = moving(6);
        o.tick.missed = 1;
        o.tick.late_s = 0.0012;
        assert_eq!(
            s.check(&o),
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
