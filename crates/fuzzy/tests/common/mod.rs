//! Shared test helpers: a tiny deterministic PRNG, random system descriptions,
//! a deliberately naive evaluator that shares no code with the crate, and
//! [`System`]: a `FuzzySystem` with its workspace, read through the readers.
#![allow(dead_code, clippy::type_complexity)]

use std::cell::RefCell;

pub use fuzzy::Defuzzifier;
/// The four shapes the random systems use (trapezoid, triangle, Gaussian, bell).
pub use fuzzy::Shape as Membership;
/// The two MATLAB T-norms the random systems use.
pub use fuzzy::TNorm as Conjunction;
use fuzzy::{
    Consequent, EvalError, FuzzySystem, Input, Output, RangePolicy, SNorm, SystemRule, Workspace,
};
use fuzzy_interchange::{ConfigError, SystemFile};

/// A system and its workspace, evaluated through `&self`.
#[derive(Debug)]
pub struct System {
    pub sys: FuzzySystem,
    ws: RefCell<Workspace>,
}

impl System {
    pub fn new(sys: FuzzySystem) -> Self {
        let ws = RefCell::new(sys.workspace());
        System { sys, ws }
    }
    pub fn from_toml_named(text: &str, file: &str) -> Result<Self, ConfigError> {
        FuzzySystem::from_toml_named(text, file).map(System::new)
    }
    pub fn from_toml_str(text: &str) -> Result<Self, ConfigError> {
        FuzzySystem::from_toml_str(text).map(System::new)
    }
    pub fn from_fis_named(text: &str, file: &str) -> Result<Self, ConfigError> {
        FuzzySystem::from_fis_named(text, file).map(System::new)
    }
    pub fn from_fis_str(text: &str) -> Result<Self, ConfigError> {
        FuzzySystem::from_fis_str(text).map(System::new)
    }
    pub fn evaluate(&self, x: &[f64], out: &mut [f64]) -> Result<(), EvalError> {
        self.sys.evaluate(x, out, &mut self.ws.borrow_mut())
    }
    /// The first output.
    pub fn evaluate_one(&self, x: &[f64]) -> Result<f64, EvalError> {
        let mut out = vec![0.0; self.sys.outputs().len()];
        self.evaluate(x, &mut out)?;
        Ok(out[0])
    }
}

impl std::ops::Deref for System {
    type Target = FuzzySystem;
    fn deref(&self) -> &FuzzySystem {
        &self.sys
    }
}

pub fn to_fis(s: &System) -> String {
    fuzzy_interchange::system_to_fis(&s.sys)
}

pub fn to_fll(s: &System) -> String {
    fuzzy_interchange::system_to_fll(&s.sys)
}

pub const TUNER_TOML: &str = include_str!("../../../../configs/fuzzy_tuner.toml");

/// SplitMix64: small, deterministic, good enough for test inputs.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }
}

/// A plain description of a system, independent of the engine's storage.
#[derive(Clone, Debug)]
pub struct Desc {
    pub conjunction: Conjunction,
    pub defuzzifier: Defuzzifier,
    /// (min, max, clamp?, terms)
    pub inputs: Vec<(f64, f64, bool, Vec<Membership>)>,
    /// (min, max, default, terms as (coefficients per input, constant))
    pub outputs: Vec<(f64, f64, f64, Vec<(Vec<f64>, f64)>)>,
    /// (antecedent, consequent, weight)
    pub rules: Vec<(Vec<Option<usize>>, Vec<Option<usize>>, f64)>,
}

fn sorted<const N: usize>(mut v: [f64; N]) -> [f64; N] {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v
}

pub fn random_membership(rng: &mut Rng, min: f64, max: f64) -> Membership {
    let w = max - min;
    let p = |rng: &mut Rng| rng.range(min - 0.2 * w, max + 0.2 * w);
    match rng.below(7) {
        0 | 1 => {
            let [a, b, c, d] = sorted([p(rng), p(rng), p(rng), p(rng)]);
            Membership::Trapezoid { a, b, c, d }
        }
        2 => {
            let [c, d] = sorted([p(rng), p(rng)]);
            Membership::Trapezoid {
                a: f64::NEG_INFINITY,
                b: f64::NEG_INFINITY,
                c,
                d,
            }
        }
        3 => {
            let [a, b] = sorted([p(rng), p(rng)]);
            Membership::Trapezoid {
                a,
                b,
                c: f64::INFINITY,
                d: f64::INFINITY,
            }
        }
        4 => {
            let [a, b, c] = sorted([p(rng), p(rng), p(rng)]);
            Membership::Triangle { a, b, c }
        }
        5 => Membership::Gaussian {
            mean: p(rng),
            sigma: rng.range(0.05, 0.6) * w,
        },
        _ => Membership::Bell {
            center: p(rng),
            width: rng.range(0.05, 0.6) * w,
            slope: rng.range(0.3, 4.0),
        },
    }
}

/// A random system: 1-4 inputs, 1-3 outputs, 1-6 terms each, 1-60 rules with
/// don't-cares, weights, both conjunctions and defuzzifiers, linear consequents.
pub fn random_desc(rng: &mut Rng, midpoint_defaults: bool) -> Desc {
    let n_in = 1 + rng.below(4);
    let n_out = 1 + rng.below(3);
    let mut inputs = Vec::new();
    for _ in 0..n_in {
        let min = rng.range(-5.0, 1.0);
        let max = min + rng.range(0.5, 6.0);
        let n_terms = 1 + rng.below(6);
        let terms: Vec<_> = (0..n_terms)
            .map(|_| random_membership(rng, min, max))
            .collect();
        inputs.push((min, max, rng.below(4) != 0, terms));
    }
    let mut outputs = Vec::new();
    for _ in 0..n_out {
        let min = rng.range(-3.0, 0.0);
        let max = min + rng.range(0.5, 4.0);
        let default = if midpoint_defaults {
            0.5 * (min + max)
        } else {
            rng.range(min, max)
        };
        let n_terms = 1 + rng.below(6);
        let terms: Vec<_> = (0..n_terms)
            .map(|_| {
                if rng.below(3) == 0 {
                    (
                        (0..n_in).map(|_| rng.range(-1.0, 1.0)).collect(),
                        rng.range(-1.0, 1.0),
                    )
                } else {
                    (vec![0.0; n_in], rng.range(min, max))
                }
            })
            .collect();
        outputs.push((min, max, default, terms));
    }
    let n_rules = 1 + rng.below(60);
    let mut rules = Vec::new();
    for _ in 0..n_rules {
        let ant = random_terms(rng, inputs.iter().map(|(_, _, _, t)| t.len()));
        let cons = random_terms(rng, outputs.iter().map(|(_, _, _, t)| t.len()));
        let weight = if rng.below(2) == 0 { 1.0 } else { rng.unit() };
        rules.push((ant, cons, weight));
    }
    Desc {
        conjunction: if rng.below(2) == 0 {
            Conjunction::Product
        } else {
            Conjunction::Minimum
        },
        defuzzifier: random_defuzzifier(rng),
        inputs,
        outputs,
        rules,
    }
}

/// One term of each variable of `terms` terms (none one time in four), at
/// least one term in all.
fn random_terms(rng: &mut Rng, terms: impl Iterator<Item = usize>) -> Vec<Option<usize>> {
    let mut t: Vec<Option<usize>> = terms
        .map(|n| {
            if rng.below(4) == 0 {
                None
            } else {
                Some(rng.below(n))
            }
        })
        .collect();
    if t.iter().all(Option::is_none) {
        t[0] = Some(0);
    }
    t
}

/// The weighted sum one time in three, else the weighted average.
pub fn random_defuzzifier(rng: &mut Rng) -> Defuzzifier {
    if rng.below(3) == 0 {
        Defuzzifier::WeightedSum
    } else {
        Defuzzifier::WeightedAverage
    }
}

pub fn build(desc: &Desc) -> System {
    let n_in = desc.inputs.len();
    let inputs = desc
        .inputs
        .iter()
        .enumerate()
        .map(|(i, (min, max, clamp, terms))| Input {
            name: format!("x{i}"),
            range: (*min, *max),
            policy: if *clamp {
                RangePolicy::Clamp
            } else {
                RangePolicy::Refuse
            },
            terms: terms
                .iter()
                .enumerate()
                .map(|(t, m)| (format!("t{t}"), *m))
                .collect(),
        })
        .collect();
    let outputs = desc
        .outputs
        .iter()
        .enumerate()
        .map(|(o, (min, max, default, terms))| Output {
            name: format!("y{o}"),
            range: (*min, *max),
            default: *default,
            clamp: false,
            terms: terms
                .iter()
                .enumerate()
                .map(|(t, (coeffs, c))| {
                    let term = if coeffs.iter().all(|a| *a == 0.0) {
                        Consequent::Constant(*c)
                    } else {
                        let mut cs = coeffs.clone();
                        cs.resize(n_in, 0.0);
                        Consequent::Linear(cs, *c)
                    };
                    (format!("o{t}"), term)
                })
                .collect(),
        })
        .collect();
    let rules = desc
        .rules
        .iter()
        .map(|(ant, cons, w)| SystemRule::and_of_terms(ant, cons.clone(), *w))
        .collect();
    System::new(
        FuzzySystem::new(
            "random",
            desc.conjunction,
            SNorm::Maximum,
            desc.defuzzifier,
            inputs,
            outputs,
            rules,
        )
        .unwrap(),
    )
}

/// Reads a description back from a system's public accessors (data only).
pub fn describe(e: &FuzzySystem) -> Desc {
    let n_in = e.inputs().len();
    Desc {
        conjunction: e.and_norm(),
        defuzzifier: e.defuzzifier(),
        inputs: e
            .inputs()
            .iter()
            .map(|v| {
                (
                    v.range.0,
                    v.range.1,
                    v.policy == RangePolicy::Clamp,
                    v.terms.iter().map(|(_, m)| *m).collect(),
                )
            })
            .collect(),
        outputs: e
            .outputs()
            .iter()
            .map(|v| {
                let terms = v
                    .terms
                    .iter()
                    .map(|(_, t)| match t {
                        Consequent::Linear(cs, k) => (cs.clone(), *k),
                        Consequent::Constant(c) => (vec![0.0; n_in], *c),
                        Consequent::Set(_) | Consequent::Function(..) => (vec![0.0; n_in], 0.0),
                    })
                    .collect();
                (v.range.0, v.range.1, v.default, terms)
            })
            .collect(),
        rules: e
            .rules()
            .iter()
            .map(|r| {
                (
                    r.premises.iter().map(|p| p.map(|p| p.term)).collect(),
                    r.conclusions.clone(),
                    r.weight,
                )
            })
            .collect(),
    }
}

/// MATLAB-style trapezoid: min(rise, 1, fall) clipped at 0, with open shoulders.
pub fn naive_trapezoid(x: f64, a: f64, b: f64, c: f64, d: f64) -> f64 {
    let rise = if a == f64::NEG_INFINITY {
        1.0
    } else if b > a {
        (x - a) / (b - a)
    } else if x >= a {
        1.0
    } else {
        0.0
    };
    let fall = if d == f64::INFINITY {
        1.0
    } else if d > c {
        (d - x) / (d - c)
    } else if x <= d {
        1.0
    } else {
        0.0
    };
    rise.min(1.0).min(fall).max(0.0)
}

pub fn naive_membership(m: &Membership, x: f64) -> f64 {
    match *m {
        Membership::Trapezoid { a, b, c, d } => naive_trapezoid(x, a, b, c, d),
        Membership::Triangle { a, b, c } => naive_trapezoid(x, a, b, b, c),
        Membership::Gaussian { mean, sigma } => {
            (-(x - mean) * (x - mean) / (2.0 * sigma * sigma)).exp()
        }
        Membership::Bell {
            center,
            width,
            slope,
        } => 1.0 / (1.0 + ((x - center) / width).abs().powf(2.0 * slope)),
        _ => unreachable!("the random systems use four shapes"),
    }
}

/// Every rule, every membership, no shortcuts. `None` where the engine must
/// refuse (NaN, or out of range on a refusing input).
pub fn naive_eval(desc: &Desc, raw: &[f64]) -> Option<Vec<f64>> {
    let mut x = Vec::new();
    for ((min, max, clamp, _), v) in desc.inputs.iter().zip(raw) {
        if v.is_nan() {
            return None;
        }
        if *v < *min || *v > *max {
            if !*clamp {
                return None;
            }
            x.push(v.max(*min).min(*max));
        } else {
            x.push(*v);
        }
    }
    let mut out = Vec::new();
    for (o, (_, _, default, terms)) in desc.outputs.iter().enumerate() {
        let mut num = 0.0;
        let mut den = 0.0;
        for (ant, cons, weight) in &desc.rules {
            let Some(c) = cons[o] else { continue };
            let mut w = 1.0;
            for (i, t) in ant.iter().enumerate() {
                if let Some(t) = t {
                    let mu = naive_membership(&desc.inputs[i].3[*t], x[i]);
                    w = match desc.conjunction {
                        Conjunction::Product => w * mu,
                        _ => w.min(mu),
                    };
                }
            }
            w *= weight;
            let (coeffs, constant) = &terms[c];
            let y = constant + coeffs.iter().zip(&x).map(|(a, xi)| a * xi).sum::<f64>();
            num += w * y;
            den += w;
        }
        out.push(if den > 0.0 {
            match desc.defuzzifier {
                Defuzzifier::WeightedAverage => num / den,
                Defuzzifier::WeightedSum => num,
            }
        } else {
            *default
        });
    }
    Some(out)
}

/// Random input vector: mostly inside the ranges, sometimes outside, sometimes
/// exactly on a corner of some term.
pub fn random_inputs(rng: &mut Rng, desc: &Desc) -> Vec<f64> {
    desc.inputs
        .iter()
        .map(|(min, max, _, terms)| {
            let w = max - min;
            match rng.below(10) {
                0 => rng.range(min - w, max + w),
                1 => {
                    let corners: Vec<f64> = terms
                        .iter()
                        .flat_map(|m| match *m {
                            Membership::Trapezoid { a, b, c, d } => vec![a, b, c, d],
                            Membership::Triangle { a, b, c } => vec![a, b, c],
                            Membership::Gaussian { mean, .. } => vec![mean],
                            Membership::Bell { center, .. } => vec![center],
                            _ => vec![],
                        })
                        .filter(|v| v.is_finite())
                        .collect();
                    if corners.is_empty() {
                        *min
                    } else {
                        corners[rng.below(corners.len())]
                    }
                }
                _ => rng.range(*min, *max),
            }
        })
        .collect()
}

pub fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()))
}

/// Defining formulas of the membership functions (MATLAB's documented forms),
/// shared by the shape and dialect tests; no code shared with the crate.
pub mod formulas {
    pub fn sig(a: f64, c: f64, x: f64) -> f64 {
        1.0 / (1.0 + (-a * (x - c)).exp())
    }
    /// MATLAB smf; `a >= b`: the step `x >= (a + b) / 2`.
    pub fn smf(a: f64, b: f64, x: f64) -> f64 {
        let m = (a + b) / 2.0;
        if a >= b {
            return f64::from(u8::from(x >= m));
        }
        let t = (b - a).powi(2);
        if x <= a {
            0.0
        } else if x <= m {
            2.0 * (x - a).powi(2) / t
        } else if x <= b {
            1.0 - 2.0 * (b - x).powi(2) / t
        } else {
            1.0
        }
    }
    /// MATLAB zmf; `a >= b`: the step `x <= (a + b) / 2`.
    pub fn zmf(a: f64, b: f64, x: f64) -> f64 {
        let m = (a + b) / 2.0;
        if a >= b {
            return f64::from(u8::from(x <= m));
        }
        let t = (b - a).powi(2);
        if x <= a {
            1.0
        } else if x <= m {
            1.0 - 2.0 * (x - a).powi(2) / t
        } else if x <= b {
            2.0 * (b - x).powi(2) / t
        } else {
            0.0
        }
    }
    /// MATLAB trapmf: `max(min((x-a)/(b-a), 1, (d-x)/(d-c)), 0)`, a vertical
    /// edge counting as 1 from its corner on.
    pub fn trapmf(a: f64, b: f64, c: f64, d: f64, x: f64) -> f64 {
        let up = if x < a {
            0.0
        } else if x >= b {
            1.0
        } else {
            (x - a) / (b - a)
        };
        let down = if x > d {
            0.0
        } else if x <= c {
            1.0
        } else {
            (d - x) / (d - c)
        };
        up.min(down).max(0.0)
    }
    pub fn gauss(mean: f64, sigma: f64, x: f64) -> f64 {
        (-(x - mean).powi(2) / (2.0 * sigma * sigma)).exp()
    }
    /// MATLAB gauss2mf with `[sigma1 c1 sigma2 c2]`.
    pub fn gauss2(s1: f64, c1: f64, s2: f64, c2: f64, x: f64) -> f64 {
        let l = if x <= c1 { gauss(c1, s1, x) } else { 1.0 };
        let r = if x >= c2 { gauss(c2, s2, x) } else { 1.0 };
        l * r
    }
    /// MATLAB gbellmf with `[width slope center]`.
    pub fn bell(w: f64, s: f64, c: f64, x: f64) -> f64 {
        1.0 / (1.0 + ((x - c) / w).abs().powf(2.0 * s))
    }
}
