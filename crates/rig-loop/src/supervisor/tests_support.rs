//! Limits and observations for examples, tests and benches: the shipped
//! `configs/rig.toml` limits, except the supply pressure band, left `None`
//! here.
use super::{Demand, FaultReason, Supervisor};
use afc::Reading;
use hal_traits::{LEGS, SensorFrame};
use rig_config::SupervisorLimits;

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
        let raw = SensorFrame {
            lvdt_v: [(length_m - 1.30) / 0.03; LEGS],
            ..SensorFrame::default()
        };
        let reading = Reading {
            raw,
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

/// The shipped limits (`configs/rig.toml`'s `[supervisor]`, read at compile
/// time), but for the supply band: `None`, so that tests whose observations
/// carry no pressures do not trip (the tests of that check set the shipped
/// band themselves).
#[allow(clippy::expect_used)]
pub fn limits() -> SupervisorLimits {
    let text = include_str!("../../../../configs/rig.toml");
    let rig = rig_config::RigConfig::from_str(text, std::path::Path::new("configs/rig.toml"))
        .expect("the shipped configs/rig.toml loads");
    SupervisorLimits {
        supply_range_pa: None,
        ..rig.supervisor
    }
}

#[cfg(test)]
mod tests {
    use rig_config::RigConfig;

    /// `limits()` says it holds the shipped values: it does, but for the
    /// supply band (None there, so tests that do not build an observation
    /// with pressures do not trip); the shipped file has no chamber band.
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
