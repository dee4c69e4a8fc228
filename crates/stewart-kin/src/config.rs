//! Loading `configs/geometry.toml` (feature `std`).
//!
//! Every refusal names the file, the key, its line and the reason.

use std::path::Path;
use std::string::ToString;
use std::vec::Vec;

use config_diag::common::{AttitudeDeg, CoordinateM, FkToleranceM, LegLengthM};
use config_diag::{Ctx, Int, Q};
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

config_diag::plausible! {
    /// Gravitational acceleration (0 for a test in orbit; Jupiter is 25).
    pub GravityMS2 = [0.0, 30.0], "m/s^2";
    /// A joint-circle radius.
    pub RadiusM = [0.01, 50.0], "m";
    /// An angle on a joint circle.
    pub CircleDeg = [-360.0, 720.0], "deg";
    /// A condition-number limit of the leg Jacobian.
    pub ConditionNumber = [1.0, 1.0e8], "";
    /// The mass of platform and payload.
    pub MassKg = [0.01, 1.0e6], "kg";
    /// An entry of an inertia tensor.
    pub InertiaKgM2 = [-1.0e7, 1.0e7], "kg m^2";
}

type S<T> = Spanned<T>;
type Xyz = [Q<CoordinateM>; 3];

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFile {
    gravity_m_s2: Option<Q<GravityMS2>>,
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
    tolerance_m: Q<FkToleranceM>,
    max_iterations: Int<1, 1000>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawJoints {
    radius_m: Option<Q<RadiusM>>,
    z_m: Option<Q<CoordinateM>>,
    pair_centres_deg: Option<[Q<CircleDeg>; 3]>,
    pair_half_spread_deg: Option<S<Q<CircleDeg>>>,
    joints_m: Option<S<Vec<Xyz>>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLegs {
    min_length_m: S<Q<LegLengthM>>,
    max_length_m: S<Q<LegLengthM>>,
    pairing: Option<S<PairingName>>,
    max_condition_number: S<Q<ConditionNumber>>,
}

#[derive(Deserialize, Clone, Copy)]
#[serde(rename_all = "lowercase")]
enum PairingName {
    Nearest,
    Index,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawHome {
    position_m: S<Xyz>,
    attitude_deg: [Q<AttitudeDeg>; 3],
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPayload {
    mass_kg: Q<MassKg>,
    com_m: Xyz,
    inertia_about_com_kg_m2: S<[[Q<InertiaKgM2>; 3]; 3]>,
}

fn vec3<R>(v: &[Q<R>; 3]) -> Vector3<f64> {
    Vector3::new(v[0].get(), v[1].get(), v[2].get())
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
        let gravity_m_s2 = raw.gravity_m_s2.map_or(STANDARD_GRAVITY_M_S2, |g| g.get());
        let forward_kinematics = match &raw.forward_kinematics {
            None => crate::FkOptions::default(),
            Some(fk) => crate::FkOptions {
                tolerance_m: fk.tolerance_m.get(),
                max_iterations: fk.max_iterations.get() as u32,
            },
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
        config_diag::load_file(path, Self::from_toml_str)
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
        config_diag::load_file(path, Self::from_toml_str)
    }
}

fn parse(ctx: &Ctx<'_>) -> Result<RawFile, ConfigError> {
    ctx.parse()
}

/// The joints of one set, and whether they were generated from a circle.
fn joints(
    ctx: &Ctx<'_>,
    set: &str,
    raw: &RawJoints,
) -> Result<([Vector3<f64>; LEGS], bool), ConfigError> {
    let any_circle = raw.radius_m.is_some()
        || raw.pair_centres_deg.is_some()
        || raw.pair_half_spread_deg.is_some()
        || raw.z_m.is_some();
    if let Some(explicit) = &raw.joints_m {
        let key = format!("{set}.joints_m");
        if any_circle {
            return ctx.err(
                &key,
                Some(explicit.span()),
                "give either joints_m or radius_m/pair_centres_deg/pair_half_spread_deg/z_m, not both",
            );
        }
        let list = explicit.get_ref();
        let Ok(list) = <&[Xyz; LEGS]>::try_from(list.as_slice()) else {
            let found = list.len();
            let why = format!("needs {LEGS} joints [x, y, z] in metres, found {found}");
            return ctx.err(&key, Some(explicit.span()), why);
        };
        return Ok((list.map(|p| vec3(&p)), false));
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
    let circle = JointCircle {
        radius_m: radius.get(),
        pair_centres_rad: centres.map(|c| c.get() * DEG),
        pair_half_spread_rad: spread.get_ref().get() * DEG,
        z_m: raw.z_m.map_or(0.0, |z| z.get()),
    };
    Ok((circle.joints_m(), true))
}

fn build_geometry(ctx: &Ctx<'_>, raw: &RawFile) -> Result<Geometry, ConfigError> {
    let (base, base_generated) = joints(ctx, "base", &raw.base)?;
    let (platform, platform_generated) = joints(ctx, "platform", &raw.platform)?;
    let legs = &raw.legs;
    let pairing = match legs.pairing.as_ref().map(|p| *p.get_ref()) {
        None if base_generated || platform_generated => Pairing::Nearest,
        None => Pairing::Index,
        Some(PairingName::Nearest) => Pairing::Nearest,
        Some(PairingName::Index) => Pairing::Index,
    };
    let min_length_m = legs.min_length_m.get_ref().get();
    let max_length_m = legs.max_length_m.get_ref().get();
    let max_condition_number = legs.max_condition_number.get_ref().get();
    let [x, y, z] = vec3(raw.home.position_m.get_ref()).into();
    let [roll, pitch, yaw] = vec3(&raw.home.attitude_deg).into();
    let home = Pose::new(x, y, z, roll * DEG, pitch * DEG, yaw * DEG);
    let stroke = LegStroke {
        min_length_m,
        max_length_m,
    };
    let generated = (base_generated, platform_generated);
    let refuse = |e| geometry_refusal(ctx, raw, generated, e);
    let platform = pair_platform_joints(pairing, &base, &platform).map_err(refuse)?;
    Geometry::new(base, platform, stroke, home, max_condition_number).map_err(refuse)
}

/// The configuration error for a geometry the file describes but
/// [`Geometry`] refuses: the key and span to blame, and the reason.
/// `generated` says whether the base and platform joints came from a circle.
fn geometry_refusal(
    ctx: &Ctx<'_>,
    raw: &RawFile,
    generated: (bool, bool),
    e: GeometryError,
) -> ConfigError {
    let legs = &raw.legs;
    let min_length_m = legs.min_length_m.get_ref().get();
    let (key, span) = match e {
        GeometryError::NonFiniteJoint { set, .. } | GeometryError::CoincidentJoints { set, .. } => {
            joint_set_blame(raw, generated, set)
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
}

/// The key and span to blame when joint set `set` is refused: its circle's
/// pair spread when `generated` (base, platform) says it came from a
/// circle, else its listed joints.
fn joint_set_blame(
    raw: &RawFile,
    (base_generated, platform_generated): (bool, bool),
    set: JointSet,
) -> (String, Option<core::ops::Range<usize>>) {
    let (generated, raw_set) = match set {
        JointSet::Base => (base_generated, &raw.base),
        JointSet::Platform => (platform_generated, &raw.platform),
    };
    if generated {
        (
            format!("{set}.pair_half_spread_deg"),
            raw_set.pair_half_spread_deg.as_ref().map(|s| s.span()),
        )
    } else {
        (
            format!("{set}.joints_m"),
            raw_set.joints_m.as_ref().map(|s| s.span()),
        )
    }
}

fn build_payload(ctx: &Ctx<'_>, raw: &RawPayload) -> Result<InertialParams, ConfigError> {
    let rows = raw.inertia_about_com_kg_m2.get_ref();
    let span = Some(raw.inertia_about_com_kg_m2.span());
    let key = "payload.inertia_about_com_kg_m2";
    let ic = Matrix3::from_fn(|i, j| rows[i][j].get());
    let params = InertialParams::from_mass_com_inertia(raw.mass_kg.get(), vec3(&raw.com_m), ic);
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
