//! Loading `configs/geometry.toml` (feature `std`).
//!
//! Every refusal names the file, the key, its line and the reason.

use std::path::Path;
use std::string::{String, ToString};
use std::vec::Vec;

use config_diag::Ctx;
use nalgebra::{Matrix3, Vector3};
use serde::Deserialize;
use toml::Spanned;

use crate::geometry::{JointCircle, JointSet, Pairing, pair_platform_joints};
use crate::{Geometry, GeometryError, InertialParams, LEGS, LegStroke, Pose};

/// Standard gravity, m/s^2: used when `gravity_m_s2` is absent from the file.
pub const STANDARD_GRAVITY_M_S2: f64 = 9.80665;

pub use config_diag::ConfigError;

/// Everything `configs/geometry.toml` holds: the validated geometry, the
/// nominal rigid body (platform + payload) and gravity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlatformConfig {
    /// Joints, stroke, home pose, singularity limit.
    pub geometry: Geometry,
    /// The nominal rigid body `theta` (table `[payload]`), about the platform origin in {P}.
    pub payload: InertialParams,
    /// Gravitational acceleration (acting along -z of {B}), m/s^2.
    pub gravity_m_s2: f64,
    /// Forward-kinematics settings (table `[forward_kinematics]`; defaults if absent).
    pub forward_kinematics: crate::FkOptions,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFile {
    gravity_m_s2: Option<Spanned<f64>>,
    base: RawJoints,
    platform: RawJoints,
    legs: RawLegs,
    home: RawHome,
    payload: Option<RawPayload>,
    forward_kinematics: Option<RawFk>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFk {
    tolerance_m: Spanned<f64>,
    max_iterations: Spanned<u32>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawJoints {
    radius_m: Option<Spanned<f64>>,
    z_m: Option<Spanned<f64>>,
    pair_centres_deg: Option<Spanned<[f64; 3]>>,
    pair_half_spread_deg: Option<Spanned<f64>>,
    joints_m: Option<Spanned<Vec<[f64; 3]>>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLegs {
    min_length_m: Spanned<f64>,
    max_length_m: Spanned<f64>,
    pairing: Option<Spanned<String>>,
    max_condition_number: Spanned<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawHome {
    position_m: Spanned<[f64; 3]>,
    attitude_deg: Spanned<[f64; 3]>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPayload {
    mass_kg: Spanned<f64>,
    com_m: Spanned<[f64; 3]>,
    inertia_about_com_kg_m2: Spanned<[[f64; 3]; 3]>,
}

const DEG: f64 = core::f64::consts::PI / 180.0;

impl PlatformConfig {
    /// Parses and validates the text of a geometry file; `file` names it in errors.
    pub fn from_toml_str(text: &str, file: &str) -> Result<Self, ConfigError> {
        let ctx = Ctx::new(file, text);
        let raw = parse(&ctx)?;
        let geometry = build_geometry(&ctx, &raw)?;
        let Some(payload) = &raw.payload else {
            return ctx.err(
                "payload",
                None,
                "missing table [payload] (mass_kg, com_m, inertia_about_com_kg_m2)",
            );
        };
        let payload = build_payload(&ctx, payload)?;
        let gravity_m_s2 = match &raw.gravity_m_s2 {
            None => STANDARD_GRAVITY_M_S2,
            Some(g) => {
                let v = *g.get_ref();
                if !(v.is_finite() && v >= 0.0) {
                    return ctx.err(
                        "gravity_m_s2",
                        Some(g.span()),
                        format!("{v} must be finite and >= 0"),
                    );
                }
                v
            }
        };
        let forward_kinematics = match &raw.forward_kinematics {
            None => crate::FkOptions::default(),
            Some(fk) => {
                let tolerance_m = *fk.tolerance_m.get_ref();
                if !(tolerance_m.is_finite() && tolerance_m >= 1e-13) {
                    return ctx.err(
                        "forward_kinematics.tolerance_m",
                        Some(fk.tolerance_m.span()),
                        format!("{tolerance_m} m must be finite and at least 1e-13 (rounding decides below that)"),
                    );
                }
                let max_iterations = *fk.max_iterations.get_ref();
                if max_iterations == 0 {
                    return ctx.err(
                        "forward_kinematics.max_iterations",
                        Some(fk.max_iterations.span()),
                        "must be at least 1",
                    );
                }
                crate::FkOptions {
                    tolerance_m,
                    max_iterations,
                }
            }
        };
        Ok(Self {
            geometry,
            payload,
            gravity_m_s2,
            forward_kinematics,
        })
    }

    /// Reads and validates a geometry file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ConfigError> {
        let path = path.as_ref();
        let text = config_diag::read_file(path)?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// The nominal rigid body: `[payload]` under `gravity_m_s2`.
    pub fn rigid_body(&self) -> crate::RigidBody {
        crate::RigidBody::new(self.payload, self.gravity_m_s2)
    }
}

impl Geometry {
    /// Parses and validates the geometry part of a geometry file (tables
    /// `[base]`, `[platform]`, `[legs]`, `[home]`); `file` names it in errors.
    /// The `[payload]` table, if present, is parsed but not required.
    pub fn from_toml_str(text: &str, file: &str) -> Result<Self, ConfigError> {
        let ctx = Ctx::new(file, text);
        let raw = parse(&ctx)?;
        let geometry = build_geometry(&ctx, &raw)?;
        if let Some(p) = &raw.payload {
            build_payload(&ctx, p)?;
        }
        Ok(geometry)
    }

    /// Reads and validates the geometry part of a geometry file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ConfigError> {
        let path = path.as_ref();
        let text = config_diag::read_file(path)?;
        Self::from_toml_str(&text, &path.display().to_string())
    }
}

fn parse(ctx: &Ctx<'_>) -> Result<RawFile, ConfigError> {
    ctx.parse()
}

fn finite(ctx: &Ctx<'_>, key: &str, v: &Spanned<f64>) -> Result<f64, ConfigError> {
    let x = *v.get_ref();
    if x.is_finite() {
        Ok(x)
    } else {
        ctx.err(key, Some(v.span()), format!("{x} is not a finite number"))
    }
}

fn finite3(ctx: &Ctx<'_>, key: &str, v: &Spanned<[f64; 3]>) -> Result<Vector3<f64>, ConfigError> {
    let a = *v.get_ref();
    if a.iter().all(|x| x.is_finite()) {
        Ok(Vector3::from(a))
    } else {
        ctx.err(key, Some(v.span()), format!("{a:?} has a non-finite entry"))
    }
}

/// The joints of one set, and whether they were generated from a circle.
fn joints(
    ctx: &Ctx<'_>,
    set: &str,
    raw: &RawJoints,
) -> Result<([Vector3<f64>; LEGS], bool), ConfigError> {
    let circle_keys = [
        raw.radius_m.as_ref().map(|s| s.span()),
        raw.pair_centres_deg.as_ref().map(|s| s.span()),
        raw.pair_half_spread_deg.as_ref().map(|s| s.span()),
        raw.z_m.as_ref().map(|s| s.span()),
    ];
    let any_circle = circle_keys.iter().any(Option::is_some);
    if let Some(explicit) = &raw.joints_m {
        if any_circle {
            return ctx.err(
                &format!("{set}.joints_m"),
                Some(explicit.span()),
                "give either joints_m or radius_m/pair_centres_deg/pair_half_spread_deg/z_m, not both",
            );
        }
        let list = explicit.get_ref();
        if list.len() != LEGS {
            return ctx.err(
                &format!("{set}.joints_m"),
                Some(explicit.span()),
                format!(
                    "needs {LEGS} joints [x, y, z] in metres, found {}",
                    list.len()
                ),
            );
        }
        let mut out = [Vector3::zeros(); LEGS];
        for (i, p) in list.iter().enumerate() {
            if !p.iter().all(|x| x.is_finite()) {
                return ctx.err(
                    &format!("{set}.joints_m"),
                    Some(explicit.span()),
                    format!("joint {} {p:?} has a non-finite coordinate", i + 1),
                );
            }
            out[i] = Vector3::from(*p);
        }
        return Ok((out, false));
    }
    let (Some(radius), Some(centres), Some(spread)) = (
        &raw.radius_m,
        &raw.pair_centres_deg,
        &raw.pair_half_spread_deg,
    ) else {
        return ctx.err(
            set,
            None,
            "needs either joints_m (six [x, y, z], metres) or radius_m, pair_centres_deg and pair_half_spread_deg",
        );
    };
    let radius_m = finite(ctx, &format!("{set}.radius_m"), radius)?;
    if radius_m <= 0.0 {
        return ctx.err(
            &format!("{set}.radius_m"),
            Some(radius.span()),
            format!("{radius_m} m must be positive"),
        );
    }
    let centres_deg = finite3(ctx, &format!("{set}.pair_centres_deg"), centres)?;
    let spread_deg = finite(ctx, &format!("{set}.pair_half_spread_deg"), spread)?;
    let z_m = match &raw.z_m {
        Some(z) => finite(ctx, &format!("{set}.z_m"), z)?,
        None => 0.0,
    };
    let circle = JointCircle {
        radius_m,
        pair_centres_rad: [
            centres_deg.x * DEG,
            centres_deg.y * DEG,
            centres_deg.z * DEG,
        ],
        pair_half_spread_rad: spread_deg * DEG,
        z_m,
    };
    Ok((circle.joints_m(), true))
}

fn build_geometry(ctx: &Ctx<'_>, raw: &RawFile) -> Result<Geometry, ConfigError> {
    let (base, base_generated) = joints(ctx, "base", &raw.base)?;
    let (platform, platform_generated) = joints(ctx, "platform", &raw.platform)?;
    let legs = &raw.legs;
    let pairing = match &legs.pairing {
        None if base_generated || platform_generated => Pairing::Nearest,
        None => Pairing::Index,
        Some(p) => match p.get_ref().as_str() {
            "nearest" => Pairing::Nearest,
            "index" => Pairing::Index,
            other => {
                return ctx.err(
                    "legs.pairing",
                    Some(p.span()),
                    format!("`{other}` is not a pairing: use \"nearest\" (zig-zag) or \"index\" (leg i joins joint i to joint i)"),
                );
            }
        },
    };
    let min_length_m = finite(ctx, "legs.min_length_m", &legs.min_length_m)?;
    let max_length_m = finite(ctx, "legs.max_length_m", &legs.max_length_m)?;
    let max_condition_number =
        finite(ctx, "legs.max_condition_number", &legs.max_condition_number)?;
    let home_position = finite3(ctx, "home.position_m", &raw.home.position_m)?;
    let home_attitude = finite3(ctx, "home.attitude_deg", &raw.home.attitude_deg)?;
    let home = Pose::new(
        home_position.x,
        home_position.y,
        home_position.z,
        home_attitude.x * DEG,
        home_attitude.y * DEG,
        home_attitude.z * DEG,
    );
    let stroke = LegStroke {
        min_length_m,
        max_length_m,
    };
    let set_key = |set: JointSet, generated_key: &str| {
        let generated = match set {
            JointSet::Base => base_generated,
            JointSet::Platform => platform_generated,
        };
        if generated {
            format!("{set}.{generated_key}")
        } else {
            format!("{set}.joints_m")
        }
    };
    let set_span = |set: JointSet, generated: bool| {
        let raw = match set {
            JointSet::Base => &raw.base,
            JointSet::Platform => &raw.platform,
        };
        if generated {
            raw.pair_half_spread_deg.as_ref().map(|s| s.span())
        } else {
            raw.joints_m.as_ref().map(|s| s.span())
        }
    };
    let refuse = |e: GeometryError| -> ConfigError {
        let (key, span) = match e {
            GeometryError::NonFiniteJoint { set, .. }
            | GeometryError::CoincidentJoints { set, .. } => {
                let generated = match set {
                    JointSet::Base => base_generated,
                    JointSet::Platform => platform_generated,
                };
                (
                    set_key(set, "pair_half_spread_deg"),
                    set_span(set, generated),
                )
            }
            GeometryError::InvalidRadius { set, .. } => (format!("{set}.radius_m"), None),
            GeometryError::NonFiniteAngle { set } => (format!("{set}.pair_centres_deg"), None),
            GeometryError::InvalidStroke { .. } => {
                if min_length_m > 0.0 {
                    (
                        "legs.max_length_m".to_string(),
                        Some(legs.max_length_m.span()),
                    )
                } else {
                    (
                        "legs.min_length_m".to_string(),
                        Some(legs.min_length_m.span()),
                    )
                }
            }
            GeometryError::AmbiguousPairing { .. } => (
                "legs.pairing".to_string(),
                legs.pairing.as_ref().map(|p| p.span()),
            ),
            GeometryError::InvalidConditionLimit(_) => (
                "legs.max_condition_number".to_string(),
                Some(legs.max_condition_number.span()),
            ),
            GeometryError::Home(_) => ("home".to_string(), Some(raw.home.position_m.span())),
        };
        let mut reason = e.to_string();
        if let GeometryError::Home(crate::KinError::Singular { .. }) = e {
            reason.push_str(": the legs cannot hold the platform in every direction at home (check the joint layout)");
        }
        ctx.invalid_at(&key, span, reason)
    };
    let platform = pair_platform_joints(pairing, &base, &platform).map_err(refuse)?;
    Geometry::new(base, platform, stroke, home, max_condition_number).map_err(refuse)
}

fn build_payload(ctx: &Ctx<'_>, raw: &RawPayload) -> Result<InertialParams, ConfigError> {
    let mass_kg = finite(ctx, "payload.mass_kg", &raw.mass_kg)?;
    if mass_kg <= 0.0 {
        return ctx.err(
            "payload.mass_kg",
            Some(raw.mass_kg.span()),
            format!("{mass_kg} kg must be positive"),
        );
    }
    let com_m = finite3(ctx, "payload.com_m", &raw.com_m)?;
    let rows = raw.inertia_about_com_kg_m2.get_ref();
    let span = Some(raw.inertia_about_com_kg_m2.span());
    let key = "payload.inertia_about_com_kg_m2";
    if !rows.iter().flatten().all(|v| v.is_finite()) {
        return ctx.err(key, span, "has a non-finite entry");
    }
    let ic = Matrix3::from_fn(|i, j| rows[i][j]);
    let params = InertialParams::from_mass_com_inertia(mass_kg, com_m, ic);
    let asymmetry = (ic - ic.transpose()).abs().max();
    if asymmetry > 1e-9 * (ic.abs().max() + 1.0) {
        return ctx.err(
            key,
            span,
            format!("must be symmetric (largest |I_ij - I_ji| = {asymmetry:.3e} kg m^2)"),
        );
    }
    if let Err(e) = params.check_physical() {
        return ctx.err(key, span, e);
    }
    Ok(params)
}
