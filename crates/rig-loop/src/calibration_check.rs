//! The calibration in use, checked before any motion (its age is checked
//! when `afc-rig` loads it): its laws against the stroke and the LVDT's plausible range, the legs read at rest
//! against the rest pose; and how the procedures without the controller
//! (`check`, `calibrate`, `identify`) read the rig through it.

use std::path::PathBuf;

use afc::{Calibration, ForceSource, LoopSettings, Reading};
use hal_traits::LEGS;
use rig_config::RigConfig;
use stewart_kin::Pose;

/// Why the calibration was refused.
#[derive(Debug, thiserror::Error)]
pub enum CalibrationRefused {
    /// A leg's law does not map the LVDT's voltage range onto the stroke.
    #[error("{}: leg {}'s LVDT law maps [{:.1}, {:.1}] V onto [{lo_m:.3}, {hi_m:.3}] m, which does not cover the stroke [{min:.3}, {max:.3}] m (or is more than twice as wide): wrong gain or offset", path.display(), leg + 1, v[0], v[1])]
    StrokeMap {
        /// The file.
        path: PathBuf,
        /// The leg.
        leg: usize,
        /// The law's image of the voltage range, m.
        lo_m: f64,
        /// Its upper end, m.
        hi_m: f64,
        /// The voltage range (`supervisor.lvdt_range_v`), V.
        v: [f64; 2],
        /// Stroke min, m.
        min: f64,
        /// Stroke max, m.
        max: f64,
    },
    /// A leg read at rest disagrees with the rest pose.
    #[error("{}: at rest leg {} reads {length_m:.4} m through this calibration, the rest pose has {rest_m:.4} m ({:+.1} mm, tolerance {:.1} mm: rig.toml calibration.rest_tolerance_mm): an LVDT offset, a wrong channel, or the platform is not at its rest pose", path.display(), leg + 1, error_m * 1e3, tolerance_m * 1e3)]
    Rest {
        /// The file.
        path: PathBuf,
        /// The leg.
        leg: usize,
        /// What it reads, m.
        length_m: f64,
        /// Its length at the rest pose, m.
        rest_m: f64,
        /// The difference, m.
        error_m: f64,
        /// The tolerance, m.
        tolerance_m: f64,
    },
    /// A leg reads outside the stroke through this calibration.
    #[error("{}: with this calibration leg {} reads {length_m:.4} m, outside the stroke [{min:.3}, {max:.3}] m: wrong file or wrong wiring", path.display(), leg + 1)]
    Implausible {
        /// The file.
        path: PathBuf,
        /// The leg.
        leg: usize,
        /// What it reads, m.
        length_m: f64,
        /// Stroke min, m.
        min: f64,
        /// Stroke max, m.
        max: f64,
    },
}

/// The rest pose `rig.toml` gives is not reachable (`RestLengths::of`).
#[derive(Debug, thiserror::Error)]
#[error("{}: calibration.rest_position_m / rest_attitude_deg: the rest pose is not reachable: {source}", path.display())]
pub struct RestPoseUnreachable {
    /// The rig config.
    pub path: PathBuf,
    /// Why (the inverse kinematics' refusal).
    pub source: stewart_kin::KinError,
}

/// The rest pose's leg lengths and tolerance (`rig.toml` `[calibration]
/// rest_position_m`, `rest_attitude_deg`, `rest_tolerance_mm`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RestLengths {
    /// Leg lengths at the rest pose, m.
    pub lengths_m: [f64; LEGS],
    /// Largest disagreement of a leg read at rest, m.
    pub tolerance_m: f64,
}

impl RestLengths {
    /// The rest pose of `cfg` through `geometry` (`None`: the rig.toml has
    /// none); refused if the pose is not reachable.
    pub fn of(
        cfg: &RigConfig,
        geometry: &stewart_kin::Geometry,
    ) -> Result<Option<RestLengths>, RestPoseUnreachable> {
        let Some(rest) = cfg.calibration.rest else {
            return Ok(None);
        };
        let pose = Pose::from_vector(&stewart_kin::Vector6::from(rest.pose));
        let legs = geometry
            .inverse_kinematics_in_stroke(&pose)
            .map_err(|source| RestPoseUnreachable {
                path: cfg.path.clone(),
                source,
            })?;
        Ok(Some(RestLengths {
            lengths_m: legs.lengths_m.into(),
            tolerance_m: rest.tolerance_m,
        }))
    }

    /// The first leg whose length `legs_m` disagrees with the rest pose by
    /// more than the tolerance: (leg, its disagreement, m).
    pub fn worst(&self, legs_m: &[f64; LEGS]) -> Option<(usize, f64)> {
        (0..LEGS)
            .map(|i| (i, legs_m[i] - self.lengths_m[i]))
            .find(|(_, d)| d.is_nan() || d.abs() > self.tolerance_m)
    }
}

/// Check a calibration against the rig and live LVDT readings, before any
/// motion: each leg's law maps the LVDT's plausible voltage range
/// (`supervisor.lvdt_range_v`) onto the stroke (covering it, at most twice
/// as wide); every leg reads inside the stroke (with 5 mm of slack for the
/// end-stop cushions); and, with a rest pose, every leg reads its rest
/// length within the tolerance.
pub fn check_against_readings(
    cfg: &RigConfig,
    cal: &Calibration,
    r: &Reading,
    rest: Option<&RestLengths>,
) -> Result<(), CalibrationRefused> {
    let [min, max] = cfg.supervisor.leg_length_range_m;
    let [v0, v1] = cfg.supervisor.lvdt_range_v;
    for leg in 0..LEGS {
        let (a, b) = (cal.lvdt.gain_m_per_v[leg], cal.lvdt.offset_m[leg]);
        let (y0, y1) = (a * v0 + b, a * v1 + b);
        let (lo, hi) = (y0.min(y1), y0.max(y1));
        let slack = 0.005;
        if !(lo <= min + slack && hi >= max - slack && hi - lo <= 2.0 * (max - min)) {
            return Err(CalibrationRefused::StrokeMap {
                path: cfg.calibration.file.clone(),
                leg,
                lo_m: lo,
                hi_m: hi,
                v: [v0, v1],
                min,
                max,
            });
        }
    }
    let mut legs = [0.0; LEGS];
    cal.lvdt.apply(&r.raw.lvdt_v, &mut legs);
    if let Some((leg, d)) = rest.and_then(|x| x.worst(&legs)) {
        let rest = rest.map_or(0.0, |x| x.lengths_m[leg]);
        return Err(CalibrationRefused::Rest {
            path: cfg.calibration.file.clone(),
            leg,
            length_m: legs[leg],
            rest_m: rest,
            error_m: d,
            tolerance_m: cfg.calibration.rest.map_or(0.0, |x| x.tolerance_m),
        });
    }
    for (leg, &y) in legs.iter().enumerate() {
        if !(y >= min - 0.005 && y <= max + 0.005) {
            return Err(CalibrationRefused::Implausible {
                path: cfg.calibration.file.clone(),
                leg,
                length_m: y,
                min,
                max,
            });
        }
    }
    Ok(())
}

/// How the procedures without the controller (`check`, `calibrate`) read the
/// rig: through `cal`, the force from the Hall channel.
pub fn sensing_settings(cal: &Calibration) -> LoopSettings {
    LoopSettings {
        lvdt: cal.lvdt,
        hall: cal.hall,
        force_source: ForceSource::Hall,
        areas_m2: (0.0, 0.0),
        periods: 0,
    }
}
