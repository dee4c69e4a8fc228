//! The shaping limits as data: `configs/shaping.toml` (feature `std`).
//!
//! Per pose DOF (`[pose.x]` .. `[pose.yaw]`, translations in m, rotations in
//! degrees) and per leg (`[legs]`, one set for the six identical legs):
//! velocity, acceleration and jerk, each key naming its unit, converted to SI on
//! load. Each is read as a `config_diag` [`Q`] of a quantity below, whose
//! plausible range is wide enough for any motion platform; a file with a
//! missing, unknown or implausible value is refused with its file, line, key,
//! the value and the range. The shipped values and their
//! derivation from the valves' flow limit and the payload are in the file's
//! comments and `docs/motion.md`.

use std::path::Path;

use config_diag::{Ctx, Plausible, Q};
use serde::Deserialize;

use crate::shaper::{AxisLimits, ShapeError, Shaper};

pub use config_diag::ConfigError;

config_diag::plausible! {
    /// A translational or leg velocity limit.
    pub VelocityMS = [1.0e-4, 100.0], "m/s";
    /// A translational or leg acceleration limit.
    pub AccelerationMS2 = [1.0e-3, 1.0e4], "m/s^2";
    /// A translational or leg jerk limit.
    pub JerkMS3 = [1.0e-2, 1.0e7], "m/s^3";
    /// An angular velocity limit.
    pub VelocityDegS = [1.0e-3, 1.0e5], "deg/s";
    /// An angular acceleration limit.
    pub AccelerationDegS2 = [1.0e-2, 1.0e6], "deg/s^2";
    /// An angular jerk limit.
    pub JerkDegS3 = [1.0e-1, 1.0e8], "deg/s^3";
}

const DEG: f64 = core::f64::consts::PI / 180.0;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFile {
    pose: RawPose,
    legs: RawLinear,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPose {
    x: RawLinear,
    y: RawLinear,
    z: RawLinear,
    roll: RawAngular,
    pitch: RawAngular,
    yaw: RawAngular,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLinear {
    velocity_m_per_s: Q<VelocityMS>,
    acceleration_m_per_s2: Q<AccelerationMS2>,
    jerk_m_per_s3: Q<JerkMS3>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawAngular {
    velocity_deg_per_s: Q<VelocityDegS>,
    acceleration_deg_per_s2: Q<AccelerationDegS2>,
    jerk_deg_per_s3: Q<JerkDegS3>,
}

/// The shaping limits of a config file, SI (m or rad per s^k).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShapingConfig {
    /// Limits per pose DOF, in the order `x, y, z, roll, pitch, yaw` (the order
    /// of `stewart_kin::Pose::to_vector`).
    pub pose: [AxisLimits; 6],
    /// Limits per leg length, legs 1..6.
    pub legs: [AxisLimits; 6],
}

impl ShapingConfig {
    /// Reads and validates a shaping file (e.g. `configs/shaping.toml`).
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ConfigError> {
        config_diag::load_file(path, Self::from_toml_str)
    }

    /// Parses and validates the text of a shaping file; `file` names it in errors.
    pub fn from_toml_str(text: &str, file: &str) -> Result<Self, ConfigError> {
        let ctx = Ctx::new(file, text);
        let raw: RawFile = ctx.parse()?;
        let p = &raw.pose;
        let pose = [
            linear(&ctx, "pose.x", &p.x)?,
            linear(&ctx, "pose.y", &p.y)?,
            linear(&ctx, "pose.z", &p.z)?,
            angular(&ctx, "pose.roll", &p.roll)?,
            angular(&ctx, "pose.pitch", &p.pitch)?,
            angular(&ctx, "pose.yaw", &p.yaw)?,
        ];
        let leg = linear(&ctx, "legs", &raw.legs)?;
        Ok(Self {
            pose,
            legs: [leg; 6],
        })
    }

    /// A shaper over the pose DOFs at rest at `start` (pose vector, m and rad),
    /// sampled every `period_s`.
    pub fn pose_shaper(&self, period_s: f64, start: [f64; 6]) -> Result<Shaper<6>, ShapeError> {
        Shaper::new(self.pose, period_s, start)
    }

    /// A shaper over the six leg lengths at rest at `start` (m), sampled every
    /// `period_s`.
    pub fn leg_shaper(&self, period_s: f64, start: [f64; 6]) -> Result<Shaper<6>, ShapeError> {
        Shaper::new(self.legs, period_s, start)
    }
}

/// Three limits of `table` times `scale` to SI (the validators made them
/// finite and positive, which is all [`AxisLimits::new`] asks).
fn limits<A: Plausible, B: Plausible, C: Plausible>(
    ctx: &Ctx<'_>,
    table: &str,
    (v, a, j): (Q<A>, Q<B>, Q<C>),
    scale: f64,
) -> Result<AxisLimits, ConfigError> {
    AxisLimits::new(v.get() * scale, a.get() * scale, j.get() * scale)
        .map_err(|e| ctx.invalid_key(table, format!("{e}")))
}

fn linear(ctx: &Ctx<'_>, table: &str, r: &RawLinear) -> Result<AxisLimits, ConfigError> {
    let t = (r.velocity_m_per_s, r.acceleration_m_per_s2, r.jerk_m_per_s3);
    limits(ctx, table, t, 1.0)
}

fn angular(ctx: &Ctx<'_>, table: &str, r: &RawAngular) -> Result<AxisLimits, ConfigError> {
    let t = (
        r.velocity_deg_per_s,
        r.acceleration_deg_per_s2,
        r.jerk_deg_per_s3,
    );
    limits(ctx, table, t, DEG)
}
