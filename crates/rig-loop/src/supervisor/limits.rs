//! The per-period limit checks: plausible raw ranges, supply and chamber
//! pressures, rate of change, force, the forward-kinematics residual, the
//! soft end stops and the following error.
//!
//! Each compares one period's [`Reading`] (and what the loop asks, the
//! [`Demand`]) against a bound of `[supervisor]` and trips with the value
//! and the bound it broke.

use afc::Reading;
use hal_traits::{Channel, ChannelKind, FaultKind, HalError, LEGS};

use super::{Demand, END_STOP_CREEP_M_PER_S, FaultReason, Supervisor};

impl Supervisor {
    /// The raw LVDT volts and Hall amperes inside their plausible bands.
    pub(super) fn check_ranges(&self, r: &Reading) -> Result<(), FaultReason> {
        let l = &self.limits;
        for leg in 0..LEGS {
            in_band(ChannelKind::Lvdt, leg, r.raw.lvdt_v[leg], l.lvdt_range_v)?;
            in_band(ChannelKind::Hall, leg, r.raw.hall_a[leg], l.hall_range_a)?;
        }
        Ok(())
    }

    /// Supply and chamber pressures inside their bands, where fitted.
    pub(super) fn check_pressures(&self, r: &Reading) -> Result<(), FaultReason> {
        let l = &self.limits;
        let missing = |kind| {
            // The config lists transducers but the backend gave no reading.
            Err(FaultReason::Hardware(HalError::Read {
                channel: Channel::global(kind),
                fault: FaultKind::Missing,
            }))
        };
        match (l.supply_range_pa, r.raw.supply_pa) {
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
        match (l.chamber_range_pa, r.raw.chamber_pa) {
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
    pub(super) fn check_rate(&self, r: &Reading, dt: f64) -> Result<(), FaultReason> {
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

    /// The leg forces under `force_max`, the FK residual under its bound.
    pub(super) fn check_force_and_fk(&self, r: &Reading) -> Result<(), FaultReason> {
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
    pub(super) fn check_end_stops_and_following(
        &self,
        r: &Reading,
        d: &Demand,
    ) -> Result<(), FaultReason> {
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
}

/// Channel `kind` of leg `leg` reads `value` inside `[min, max]`, or trips
/// naming the channel, the value and the band.
fn in_band(
    kind: ChannelKind,
    leg: usize,
    value: f64,
    [min, max]: [f64; 2],
) -> Result<(), FaultReason> {
    if value < min || value > max {
        return Err(FaultReason::OutOfRange {
            kind,
            leg,
            value,
            min,
            max,
        });
    }
    Ok(())
}
