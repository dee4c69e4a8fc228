//! `configs/washout.toml`: the washout's parameters (units in the key names,
//! degrees where the key says so). Every number is a `config_diag` [`Q`] of a
//! quantity below, with a plausible range wide enough for any motion platform;
//! a bad file is refused with file, line, key and reason
//! ([`config_diag::ConfigError`]). The checks left here are the filter orders
//! and the keys each order needs. The shipped file cites where each default
//! comes from.

use std::path::Path;

use config_diag::common::{CoordinateM, Fraction};
use config_diag::{ConfigError, Ctx, Q};
use serde::Deserialize;
use toml::Spanned;

use crate::params::{
    RotationalAxis, RotationalHighPass, Tilt, TranslationalAxis, TranslationalHighPass,
    WashoutParams,
};

config_diag::plausible! {
    /// Standard gravity anywhere on Earth's surface.
    pub GravityMS2 = [9.7, 9.9], "m/s^2";
    /// A break frequency of a washout filter.
    pub OmegaRadS = [1.0e-3, 1000.0], "rad/s";
    /// A filter's damping ratio.
    pub Zeta = [0.01, 10.0], "";
    /// A specific-force clamp.
    pub ForceLimitMS2 = [1.0e-3, 100.0], "m/s^2";
    /// An angular rate limit.
    pub RateDegS = [1.0e-3, 1000.0], "deg/s";
    /// An angular acceleration limit.
    pub AccelerationDegS2 = [1.0e-3, 1.0e5], "deg/s^2";
    /// An angular jerk limit.
    pub JerkDegS3 = [1.0e-3, 1.0e7], "deg/s^3";
    /// The largest tilt of tilt coordination.
    pub TiltDeg = [0.1, 45.0], "deg";
    /// The engage and disengage fade time (0: none).
    pub FadeS = [0.0, 30.0], "s";
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Raw {
    gravity_m_s2: Q<GravityMS2>,
    reference_point_m: [Q<CoordinateM>; 3],
    translational: RawTrans,
    tilt: RawTilt,
    rotational: RawRot,
    fade_s: Q<FadeS>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTrans {
    x: RawTransAxis,
    y: RawTransAxis,
    z: RawTransAxis,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTransAxis {
    scale: Q<Fraction>,
    limit_mps2: Q<ForceLimitMS2>,
    order: Spanned<u8>,
    omega_rad_s: Q<OmegaRadS>,
    zeta: Q<Zeta>,
    omega_b_rad_s: Option<Spanned<Q<OmegaRadS>>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTilt {
    enabled: bool,
    omega_rad_s: Q<OmegaRadS>,
    zeta: Q<Zeta>,
    rate_limit_deg_s: Q<RateDegS>,
    acceleration_limit_deg_s2: Q<AccelerationDegS2>,
    jerk_limit_deg_s3: Q<JerkDegS3>,
    max_tilt_deg: Q<TiltDeg>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRot {
    roll: RawRotAxis,
    pitch: RawRotAxis,
    yaw: RawRotAxis,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRotAxis {
    scale: Q<Fraction>,
    limit_deg_s: Q<RateDegS>,
    order: Spanned<u8>,
    omega_rad_s: Q<OmegaRadS>,
    zeta: Option<Spanned<Q<Zeta>>>,
}

/// Value checks with the key's location.
struct Check<'a> {
    ctx: Ctx<'a>,
}

impl Check<'_> {
    fn trans(&self, name: &str, a: &RawTransAxis) -> Result<TranslationalAxis, ConfigError> {
        let key = |k: &str| format!("translational.{name}.{k}");
        let omega_rad_s = a.omega_rad_s.get();
        let zeta = a.zeta.get();
        let high_pass = match (*a.order.get_ref(), &a.omega_b_rad_s) {
            (2, None) => TranslationalHighPass::Second { omega_rad_s, zeta },
            (3, Some(b)) => TranslationalHighPass::Third {
                omega_rad_s,
                zeta,
                omega_b_rad_s: b.get_ref().get(),
            },
            (3, None) => {
                return Err(self.ctx.invalid(
                    &key("order"),
                    &a.order,
                    "order 3 needs omega_b_rad_s (the first-order break)",
                ));
            }
            (2, Some(b)) => {
                return Err(self.ctx.invalid(
                    &key("omega_b_rad_s"),
                    b,
                    "only order 3 has a first-order break: remove it or set order = 3",
                ));
            }
            (o, _) => {
                return Err(self.ctx.invalid(
                    &key("order"),
                    &a.order,
                    format!("{o}: the translational high-pass is of order 2 or 3"),
                ));
            }
        };
        Ok(TranslationalAxis {
            scale: a.scale.get(),
            limit_mps2: a.limit_mps2.get(),
            high_pass,
        })
    }

    fn rot(&self, name: &str, a: &RawRotAxis) -> Result<RotationalAxis, ConfigError> {
        let key = |k: &str| format!("rotational.{name}.{k}");
        let omega_rad_s = a.omega_rad_s.get();
        let high_pass = match (*a.order.get_ref(), &a.zeta) {
            (1, None) => RotationalHighPass::First { omega_rad_s },
            (2, Some(z)) => RotationalHighPass::Second {
                omega_rad_s,
                zeta: z.get_ref().get(),
            },
            (2, None) => {
                return Err(self
                    .ctx
                    .invalid(&key("order"), &a.order, "order 2 needs zeta"));
            }
            (1, Some(z)) => {
                return Err(self.ctx.invalid(
                    &key("zeta"),
                    z,
                    "a first-order high-pass has no damping: remove it or set order = 2",
                ));
            }
            (o, _) => {
                return Err(self.ctx.invalid(
                    &key("order"),
                    &a.order,
                    format!("{o}: the rotational high-pass is of order 1 or 2"),
                ));
            }
        };
        Ok(RotationalAxis {
            scale: a.scale.get(),
            limit_rad_s: a.limit_deg_s.get().to_radians(),
            high_pass,
        })
    }

    fn tilt(&self, t: &RawTilt) -> Option<Tilt> {
        let tilt = Tilt {
            omega_rad_s: t.omega_rad_s.get(),
            zeta: t.zeta.get(),
            rate_limit_rad_s: t.rate_limit_deg_s.get().to_radians(),
            acceleration_limit_rad_s2: t.acceleration_limit_deg_s2.get().to_radians(),
            jerk_limit_rad_s3: t.jerk_limit_deg_s3.get().to_radians(),
            max_tilt_rad: t.max_tilt_deg.get().to_radians(),
        };
        t.enabled.then_some(tilt)
    }
}

impl WashoutParams {
    /// Load and check a washout config file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ConfigError> {
        config_diag::load_file(path, Self::from_toml_str)
    }

    /// Parse and check the text of a washout config (`file` names it in errors).
    pub fn from_toml_str(text: &str, file: &str) -> Result<Self, ConfigError> {
        let ctx = Ctx::new(file, text);
        let raw: Raw = ctx.parse()?;
        let c = Check { ctx };
        let tr = &raw.translational;
        let ro = &raw.rotational;
        Ok(Self {
            gravity_m_s2: raw.gravity_m_s2.get(),
            reference_point_m: raw.reference_point_m.map(|v| v.get()),
            translational: [
                c.trans("x", &tr.x)?,
                c.trans("y", &tr.y)?,
                c.trans("z", &tr.z)?,
            ],
            tilt: c.tilt(&raw.tilt),
            rotational: [
                c.rot("roll", &ro.roll)?,
                c.rot("pitch", &ro.pitch)?,
                c.rot("yaw", &ro.yaw)?,
            ],
            fade_s: raw.fade_s.get(),
        })
    }
}
