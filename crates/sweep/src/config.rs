//! `configs/sweep.toml`: what a Monte Carlo sweep draws, and the draws.
//!
//! Each draw `k` of seed `s` samples the plant's truth (payload, per-leg
//! hydraulics, oil, supply, LVDT truth, noise seed) and the controller's
//! knowledge (its initial payload estimate and nominal valve and oil) from
//! the distributions of the file, independently of each other. The generator
//! of draw `k` is ChaCha8 seeded from `s` on stream `k`, so a draw depends on
//! `(s, k)` only: not on the thread count, the shard or the machine. The
//! parameters are drawn in one fixed order ([`Draw::names`]), all of them
//! every time (a `fixed` distribution consumes its two numbers too), so
//! changing one distribution does not move the others.

use std::path::Path;

use config_diag::common::{CoordinateM, Scale};
use config_diag::{ConfigError, Ctx, Int, Interval, Plausible, Q};
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::{Rng, SeedableRng};
use serde::Deserialize;
use toml::Spanned;

/// One distribution: `{ uniform = [lo, hi] }`, `{ normal = [mean, sd] }`
/// (truncated at 3 sd, by clipping) or `{ fixed = x }`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Dist {
    /// Uniform on `[lo, hi]`.
    Uniform(f64, f64),
    /// Normal `(mean, sd)` clipped to `mean +- 3 sd`.
    Normal(f64, f64),
    /// Always this value.
    Fixed(f64),
}

impl Dist {
    /// Sample: two uniforms are consumed whatever the kind (Box-Muller for
    /// the normal), so every draw uses the same stream positions.
    fn sample(&self, rng: &mut ChaCha8Rng) -> f64 {
        let u1 = unit(rng);
        let u2 = unit(rng);
        match *self {
            Dist::Uniform(lo, hi) => lo + (hi - lo) * u1,
            Dist::Normal(m, sd) => {
                let z = (-2.0 * (1.0 - u1).ln()).sqrt() * (2.0 * core::f64::consts::PI * u2).cos();
                m + sd * z.clamp(-3.0, 3.0)
            }
            Dist::Fixed(x) => x,
        }
    }

    /// Smallest and largest value it can give.
    fn range(&self) -> (f64, f64) {
        match *self {
            Dist::Uniform(lo, hi) => (lo, hi),
            Dist::Normal(m, sd) => (m - 3.0 * sd, m + 3.0 * sd),
            Dist::Fixed(x) => (x, x),
        }
    }
}

/// A uniform number in `[0, 1)` from the top 53 bits.
fn unit(rng: &mut ChaCha8Rng) -> f64 {
    (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

config_diag::plausible! {
    /// The rigid body the legs carry.
    MassKg = [1.0, 1.0e5], "kg";
    /// A true LVDT offset against the calibration's.
    LvdtOffsetM = [-1.0, 1.0], "m";
    /// A normal distribution's standard deviation.
    Sd = [0.0, 1.0e6], "";
}

/// A distribution of quantity `R`: every value it can give (a normal's 3 sd
/// clip included) is inside `R`'s plausible range.
#[derive(Deserialize)]
#[serde(deny_unknown_fields, bound = "")]
struct RawDist<R: Plausible> {
    uniform: Option<Interval<R>>,
    normal: Option<(Q<R>, Q<Sd>)>,
    fixed: Option<Q<R>>,
}

/// The plant's truth, per draw.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantDists {
    /// Payload (platform + load) mass, kg.
    pub payload_mass_kg: Dist,
    /// Centre of mass offset from geometry.toml's, per axis of {P}, m.
    pub payload_com_offset_m: Dist,
    /// Factor on geometry.toml's inertia about the centre of mass.
    pub payload_inertia_scale: Dist,
    /// Per leg: factor on the datasheet flow gain `Kq`.
    pub flow_gain_scale: Dist,
    /// Per leg: factor on the internal leakage.
    pub leakage_scale: Dist,
    /// Per leg: factor on the Coulomb friction.
    pub coulomb_friction_scale: Dist,
    /// Factor on the datasheet bulk modulus.
    pub bulk_modulus_scale: Dist,
    /// Factor on the datasheet supply pressure.
    pub supply_pressure_scale: Dist,
    /// Per leg: true LVDT gain over calibration.toml's.
    pub lvdt_gain_scale: Dist,
    /// Per leg: true LVDT offset minus calibration.toml's, m.
    pub lvdt_offset_m: Dist,
}

/// The controller's knowledge, per draw (drawn independently of the plant).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerDists {
    /// Factor on geometry.toml's payload `theta` for the initial estimate.
    pub payload_theta_scale: Dist,
    /// Factor on the datasheet `Kq` in the nominal actuator model.
    pub flow_gain_scale: Dist,
    /// Factor on the datasheet bulk modulus in the nominal model.
    pub bulk_modulus_scale: Dist,
}

/// Everything in `configs/sweep.toml`.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepConfig {
    /// Base seed `s`.
    pub seed: u64,
    /// Number of draws.
    pub draws: u64,
    /// Scenario names (configs/scenarios/).
    pub scenarios: Vec<String>,
    /// Controller names, or `["all"]`.
    pub controllers: Vec<String>,
    /// How many parameters the influence plots show.
    pub influence_plots: usize,
    /// Whether each draw's plant is calibrated first (`[sweep] calibrated`,
    /// default true).
    pub calibrated: bool,
    /// Plant distributions.
    pub plant: PlantDists,
    /// Controller-knowledge distributions.
    pub controller: ControllerDists,
    /// The file's text (the merge checks that every shard ran the same).
    pub text: String,
}

type D<R> = Spanned<RawDist<R>>;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFile {
    sweep: RawSweep,
    plant: RawPlant,
    controller: RawController,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSweep {
    seed: Int<0, { i64::MAX }>,
    draws: Int<1, 1_000_000_000>,
    scenarios: Spanned<Vec<String>>,
    controllers: Spanned<Vec<String>>,
    influence_plots: Option<Int<0, 12>>,
    calibrated: Option<bool>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPlant {
    payload_mass_kg: D<MassKg>,
    payload_com_offset_m: D<CoordinateM>,
    payload_inertia_scale: D<Scale>,
    flow_gain_scale: D<Scale>,
    leakage_scale: D<Scale>,
    coulomb_friction_scale: D<Scale>,
    bulk_modulus_scale: D<Scale>,
    supply_pressure_scale: D<Scale>,
    lvdt_gain_scale: D<Scale>,
    lvdt_offset_m: D<LvdtOffsetM>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawController {
    payload_theta_scale: D<Scale>,
    flow_gain_scale: D<Scale>,
    bulk_modulus_scale: D<Scale>,
}

/// Exactly one kind given; a normal's clip inside the range.
fn dist<R: Plausible>(ctx: &Ctx<'_>, key: &str, v: &D<R>) -> Result<Dist, ConfigError> {
    let d = match v.get_ref() {
        RawDist {
            uniform: Some(u),
            normal: None,
            fixed: None,
        } => Dist::Uniform(u.get().0, u.get().1),
        RawDist {
            uniform: None,
            normal: Some((m, sd)),
            fixed: None,
        } => Dist::Normal(m.get(), sd.get()),
        RawDist {
            uniform: None,
            normal: None,
            fixed: Some(x),
        } => Dist::Fixed(x.get()),
        _ => {
            let why = "give exactly one of uniform = [lo, hi], normal = [mean, sd], fixed = x";
            return Err(ctx.invalid(key, v, why));
        }
    };
    let (lo, hi) = d.range();
    for end in [lo, hi] {
        Q::<R>::new(end)
            .map_err(|e| ctx.invalid(key, v, format!("can draw (3 sd for a normal) {e}")))?;
    }
    Ok(d)
}

impl SweepConfig {
    /// Load and validate `path`.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        config_diag::load_file(path, Self::from_toml_str)
    }

    /// Parse and validate TOML text (`file` names it in errors).
    pub fn from_toml_str(text: &str, file: &str) -> Result<Self, ConfigError> {
        let ctx = Ctx::new(file, text);
        let raw: RawFile = ctx.parse()?;
        let (p, c) = (&raw.plant, &raw.controller);
        let plant = PlantDists {
            payload_mass_kg: dist(&ctx, "plant.payload_mass_kg", &p.payload_mass_kg)?,
            payload_com_offset_m: dist(
                &ctx,
                "plant.payload_com_offset_m",
                &p.payload_com_offset_m,
            )?,
            payload_inertia_scale: dist(
                &ctx,
                "plant.payload_inertia_scale",
                &p.payload_inertia_scale,
            )?,
            flow_gain_scale: dist(&ctx, "plant.flow_gain_scale", &p.flow_gain_scale)?,
            leakage_scale: dist(&ctx, "plant.leakage_scale", &p.leakage_scale)?,
            coulomb_friction_scale: dist(
                &ctx,
                "plant.coulomb_friction_scale",
                &p.coulomb_friction_scale,
            )?,
            bulk_modulus_scale: dist(&ctx, "plant.bulk_modulus_scale", &p.bulk_modulus_scale)?,
            supply_pressure_scale: dist(
                &ctx,
                "plant.supply_pressure_scale",
                &p.supply_pressure_scale,
            )?,
            lvdt_gain_scale: dist(&ctx, "plant.lvdt_gain_scale", &p.lvdt_gain_scale)?,
            lvdt_offset_m: dist(&ctx, "plant.lvdt_offset_m", &p.lvdt_offset_m)?,
        };
        let controller = ControllerDists {
            payload_theta_scale: dist(
                &ctx,
                "controller.payload_theta_scale",
                &c.payload_theta_scale,
            )?,
            flow_gain_scale: dist(&ctx, "controller.flow_gain_scale", &c.flow_gain_scale)?,
            bulk_modulus_scale: dist(&ctx, "controller.bulk_modulus_scale", &c.bulk_modulus_scale)?,
        };
        let s = &raw.sweep;
        if s.scenarios.get_ref().is_empty() {
            return Err(ctx.invalid("sweep.scenarios", &s.scenarios, "name at least one"));
        }
        if s.controllers.get_ref().is_empty() {
            return Err(ctx.invalid(
                "sweep.controllers",
                &s.controllers,
                "name at least one (or \"all\")",
            ));
        }
        Ok(SweepConfig {
            seed: s.seed.get() as u64,
            draws: s.draws.get() as u64,
            scenarios: s.scenarios.get_ref().clone(),
            controllers: s.controllers.get_ref().clone(),
            influence_plots: s.influence_plots.map_or(3, |v| v.as_usize()),
            calibrated: s.calibrated.unwrap_or(true),
            plant,
            controller,
            text: text.to_string(),
        })
    }

    /// Draw `k`: a function of `(seed, k)` only.
    pub fn draw(&self, k: u64) -> Draw {
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        rng.set_stream(k);
        let p = &self.plant;
        let legs = |d: &Dist, rng: &mut ChaCha8Rng| -> [f64; 6] {
            core::array::from_fn(|_| d.sample(rng))
        };
        let payload_mass_kg = p.payload_mass_kg.sample(&mut rng);
        let payload_com_offset_m: [f64; 3] =
            core::array::from_fn(|_| p.payload_com_offset_m.sample(&mut rng));
        let payload_inertia_scale = p.payload_inertia_scale.sample(&mut rng);
        let flow_gain_scale = legs(&p.flow_gain_scale, &mut rng);
        let leakage_scale = legs(&p.leakage_scale, &mut rng);
        let coulomb_friction_scale = legs(&p.coulomb_friction_scale, &mut rng);
        let bulk_modulus_scale = p.bulk_modulus_scale.sample(&mut rng);
        let supply_pressure_scale = p.supply_pressure_scale.sample(&mut rng);
        let lvdt_gain_scale = legs(&p.lvdt_gain_scale, &mut rng);
        let lvdt_offset_m = legs(&p.lvdt_offset_m, &mut rng);
        let noise_seed = rng.next_u64();
        let c = &self.controller;
        Draw {
            k,
            payload_mass_kg,
            payload_com_offset_m,
            payload_inertia_scale,
            flow_gain_scale,
            leakage_scale,
            coulomb_friction_scale,
            bulk_modulus_scale,
            supply_pressure_scale,
            lvdt_gain_scale,
            lvdt_offset_m,
            noise_seed,
            ctl_payload_theta_scale: c.payload_theta_scale.sample(&mut rng),
            ctl_flow_gain_scale: c.flow_gain_scale.sample(&mut rng),
            ctl_bulk_modulus_scale: c.bulk_modulus_scale.sample(&mut rng),
        }
    }
}

/// One draw: the plant's truth and the controller's knowledge.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Draw {
    /// Its index `k`.
    pub k: u64,
    /// Plant payload mass, kg.
    pub payload_mass_kg: f64,
    /// Plant centre-of-mass offset (x, y, z of {P}), m.
    pub payload_com_offset_m: [f64; 3],
    /// Plant inertia factor.
    pub payload_inertia_scale: f64,
    /// Plant `Kq` factor per leg.
    pub flow_gain_scale: [f64; 6],
    /// Plant leakage factor per leg.
    pub leakage_scale: [f64; 6],
    /// Plant Coulomb friction factor per leg.
    pub coulomb_friction_scale: [f64; 6],
    /// Plant bulk modulus factor.
    pub bulk_modulus_scale: f64,
    /// Plant supply pressure factor.
    pub supply_pressure_scale: f64,
    /// True LVDT gain factor per leg.
    pub lvdt_gain_scale: [f64; 6],
    /// True LVDT offset error per leg, m.
    pub lvdt_offset_m: [f64; 6],
    /// Seed of the plant's noise streams.
    pub noise_seed: u64,
    /// Controller: initial `theta` factor.
    pub ctl_payload_theta_scale: f64,
    /// Controller: nominal `Kq` factor.
    pub ctl_flow_gain_scale: f64,
    /// Controller: nominal bulk modulus factor.
    pub ctl_bulk_modulus_scale: f64,
}

impl Draw {
    /// Column names of [`Draw::values`] (the per-draw table's parameters).
    pub fn names() -> Vec<String> {
        let mut v = vec!["payload_mass_kg".to_string()];
        for a in ["x", "y", "z"] {
            v.push(format!("payload_com_offset_{a}_m"));
        }
        v.push("payload_inertia_scale".into());
        for g in ["flow_gain_scale", "leakage_scale", "coulomb_friction_scale"] {
            v.extend((1..=6).map(|i| format!("{g}_{i}")));
        }
        v.push("bulk_modulus_scale".into());
        v.push("supply_pressure_scale".into());
        for g in ["lvdt_gain_scale", "lvdt_offset_m"] {
            v.extend((1..=6).map(|i| format!("{g}_{i}")));
        }
        v.push("ctl_payload_theta_scale".into());
        v.push("ctl_flow_gain_scale".into());
        v.push("ctl_bulk_modulus_scale".into());
        v
    }

    /// The drawn values in the order of [`Draw::names`] (without the noise seed).
    pub fn values(&self) -> Vec<f64> {
        let mut v = vec![self.payload_mass_kg];
        v.extend(self.payload_com_offset_m);
        v.push(self.payload_inertia_scale);
        v.extend(self.flow_gain_scale);
        v.extend(self.leakage_scale);
        v.extend(self.coulomb_friction_scale);
        v.push(self.bulk_modulus_scale);
        v.push(self.supply_pressure_scale);
        v.extend(self.lvdt_gain_scale);
        v.extend(self.lvdt_offset_m);
        v.push(self.ctl_payload_theta_scale);
        v.push(self.ctl_flow_gain_scale);
        v.push(self.ctl_bulk_modulus_scale);
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shipped() -> SweepConfig {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/sweep.toml");
        SweepConfig::load(&path).expect("the shipped sweep.toml loads")
    }

    #[test]
    fn a_draw_depends_on_seed_and_index_only() {
        let c = shipped();
        let a = c.draw(17);
        // Drawing others first (as another thread or shard would) changes nothing.
        for k in 0..40 {
            std::hint::black_box(c.draw(k));
        }
        assert_eq!(a, c.draw(17));
        assert_ne!(a, c.draw(18));
        let mut other = c.clone();
        other.seed += 1;
        assert_ne!(a.values(), other.draw(17).values());
        assert_eq!(a.values().len(), Draw::names().len());
    }

    #[test]
    fn changing_one_distribution_moves_only_its_parameter() {
        let c = shipped();
        let mut other = c.clone();
        other.plant.leakage_scale = Dist::Normal(1.0, 0.1);
        other.controller.flow_gain_scale = Dist::Fixed(1.2);
        for k in [0, 5, 99] {
            let (a, b) = (c.draw(k), other.draw(k));
            assert_ne!(a.leakage_scale, b.leakage_scale);
            assert_eq!(b.ctl_flow_gain_scale, 1.2);
            let same = Draw {
                leakage_scale: a.leakage_scale,
                ctl_flow_gain_scale: a.ctl_flow_gain_scale,
                ..b
            };
            assert_eq!(same, a, "draw {k}: another parameter moved");
        }
    }

    #[test]
    fn draws_fill_their_distributions() {
        let c = shipped();
        let (lo, hi) = c.plant.payload_mass_kg.range();
        let m: Vec<f64> = (0..400).map(|k| c.draw(k).payload_mass_kg).collect();
        assert!(m.iter().all(|&x| x >= lo && x <= hi));
        let mean = m.iter().sum::<f64>() / m.len() as f64;
        // Uniform mean within 4 standard errors.
        let se = (hi - lo) / 12f64.sqrt() / (m.len() as f64).sqrt();
        assert!((mean - 0.5 * (lo + hi)).abs() < 4.0 * se, "mean {mean}");
        // The per-leg values are drawn independently, not copied.
        let d = c.draw(3);
        assert!(d.flow_gain_scale.windows(2).any(|w| w[0] != w[1]));
    }

    #[test]
    fn a_bad_distribution_is_refused_with_its_line() {
        let good = shipped().text;
        let bad = good.replace(
            "leakage_scale = { uniform = [0.5, 2.0] }",
            "leakage_scale = { uniform = [-0.5, 2.0] }",
        );
        assert_ne!(bad, good, "the test edits the shipped leakage_scale line");
        let e = SweepConfig::from_toml_str(&bad, "sweep.toml").unwrap_err();
        assert_eq!(e.key, "plant.leakage_scale.uniform[0]");
        assert!(
            e.line.is_some() && e.reason.contains("plausible range"),
            "{e}"
        );
        // A normal whose 3 sd clip leaves the range.
        let bad = good.replace(
            "leakage_scale = { uniform = [0.5, 2.0] }",
            "leakage_scale = { normal = [1.0, 0.5] }",
        );
        let e = SweepConfig::from_toml_str(&bad, "sweep.toml").unwrap_err();
        assert_eq!(e.key, "plant.leakage_scale");
        assert!(
            e.line.is_some() && e.reason.contains("can draw (3 sd"),
            "{e}"
        );
        let e = SweepConfig::from_toml_str(
            &good.replace("payload_mass_kg = {", "payload_mas_kg = {"),
            "sweep.toml",
        )
        .unwrap_err();
        assert!(e.reason.contains("unknown field"), "{e}");
    }
}
