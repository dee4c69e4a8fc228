//! The fixed-capacity Takagi-Sugeno engine: data, builder and evaluation.

use crate::error::FuzzyError;
use crate::membership::{Membership, OutputTerm};
use crate::name::Name;
use num_traits::Float;

/// Marker for "this input does not appear in the rule" / "no consequent".
const NONE: u8 = u8::MAX;

/// How the degrees of a rule's premises combine into its firing strength (24).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Conjunction {
    /// Algebraic product `w = prod_i mu_i` (the paper's (24)).
    Product,
    /// Minimum `w = min_i mu_i`.
    Minimum,
}

/// How rule outputs combine into the system output (23).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Defuzzifier {
    /// `y = sum(w y) / sum(w)` (the paper's (23), whose printed denominator
    /// `sum(y)` is a typo).
    WeightedAverage,
    /// `y = sum(w y)`.
    WeightedSum,
}

/// What an input does with a value outside its range.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OutOfRange {
    /// Clamp the value to the range (`+-inf` clamp too); NaN is still an error.
    Clamp,
    /// Refuse the evaluation with [`FuzzyError::OutOfRange`].
    Refuse,
}

/// An input variable: range, out-of-range policy and its terms.
#[derive(Clone, Copy, Debug)]
pub struct InputVariable<const NT: usize> {
    name: Name,
    min: f64,
    max: f64,
    policy: OutOfRange,
    n_terms: usize,
    term_names: [Name; NT],
    terms: [Membership; NT],
}

impl<const NT: usize> InputVariable<NT> {
    const UNUSED: Self = InputVariable {
        name: Name::EMPTY,
        min: 0.0,
        max: 1.0,
        policy: OutOfRange::Clamp,
        n_terms: 0,
        term_names: [Name::EMPTY; NT],
        terms: [Membership::Triangle {
            a: 0.0,
            b: 0.0,
            c: 0.0,
        }; NT],
    };

    /// The variable's name.
    pub fn name(&self) -> &Name {
        &self.name
    }
    /// The range `(min, max)`.
    pub fn range(&self) -> (f64, f64) {
        (self.min, self.max)
    }
    /// What happens to a value outside the range.
    pub fn out_of_range(&self) -> OutOfRange {
        self.policy
    }
    /// Number of terms.
    pub fn term_count(&self) -> usize {
        self.n_terms
    }
    /// The terms in declaration order: `(name, membership)`.
    pub fn terms(&self) -> impl Iterator<Item = (&Name, &Membership)> {
        self.term_names
            .iter()
            .zip(self.terms.iter())
            .take(self.n_terms)
    }
    /// The index of the term called `name`.
    pub fn term_index(&self, name: &str) -> Option<usize> {
        self.term_names
            .iter()
            .take(self.n_terms)
            .position(|n| n.as_str() == name)
    }
    /// The input value the engine uses for `raw`: checked for NaN, then clamped
    /// or refused per the policy.
    #[inline]
    pub fn accept(&self, raw: f64) -> Result<f64, FuzzyError> {
        if raw.is_nan() {
            return Err(FuzzyError::NotANumber { input: self.name });
        }
        match self.policy {
            // Branch-free clamp (maxsd / minsd).
            OutOfRange::Clamp => {
                let v = if raw > self.min { raw } else { self.min };
                Ok(if v < self.max { v } else { self.max })
            }
            OutOfRange::Refuse => {
                if raw < self.min || raw > self.max {
                    Err(FuzzyError::OutOfRange {
                        input: self.name,
                        value: raw,
                        min: self.min,
                        max: self.max,
                    })
                } else {
                    Ok(raw)
                }
            }
        }
    }
}

/// An output variable: range (informative, used by exports), the default value
/// used when no rule fires, and its consequent terms.
#[derive(Clone, Copy, Debug)]
pub struct OutputVariable<const NI: usize, const NT: usize> {
    name: Name,
    min: f64,
    max: f64,
    default: f64,
    n_terms: usize,
    term_names: [Name; NT],
    terms: [OutputTerm<NI>; NT],
}

impl<const NI: usize, const NT: usize> OutputVariable<NI, NT> {
    const UNUSED: Self = OutputVariable {
        name: Name::EMPTY,
        min: 0.0,
        max: 1.0,
        default: 0.0,
        n_terms: 0,
        term_names: [Name::EMPTY; NT],
        terms: [OutputTerm::Constant(0.0); NT],
    };

    /// The variable's name.
    pub fn name(&self) -> &Name {
        &self.name
    }
    /// The declared range `(min, max)`. The engine does not clamp outputs to it.
    pub fn range(&self) -> (f64, f64) {
        (self.min, self.max)
    }
    /// The output when no rule fires (total firing strength zero).
    pub fn default_value(&self) -> f64 {
        self.default
    }
    /// Number of terms.
    pub fn term_count(&self) -> usize {
        self.n_terms
    }
    /// The terms in declaration order: `(name, consequent)`.
    pub fn terms(&self) -> impl Iterator<Item = (&Name, &OutputTerm<NI>)> {
        self.term_names
            .iter()
            .zip(self.terms.iter())
            .take(self.n_terms)
    }
    /// The index of the term called `name`.
    pub fn term_index(&self, name: &str) -> Option<usize> {
        self.term_names
            .iter()
            .take(self.n_terms)
            .position(|n| n.as_str() == name)
    }
}

/// One rule: `IF x_i is A_i AND ... THEN y_o is B_o ... (weight)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rule<const NI: usize, const NO: usize> {
    antecedent: [u8; NI],
    consequent: [u8; NO],
    weight: f64,
}

impl<const NI: usize, const NO: usize> Rule<NI, NO> {
    const UNUSED: Self = Rule {
        antecedent: [NONE; NI],
        consequent: [NONE; NO],
        weight: 0.0,
    };

    /// The term index this rule requires of input `input`, `None` if the rule
    /// does not mention that input.
    pub fn antecedent(&self, input: usize) -> Option<usize> {
        match self.antecedent.get(input) {
            Some(&t) if t != NONE => Some(usize::from(t)),
            _ => None,
        }
    }
    /// The term index this rule assigns to output `output`, if any.
    pub fn consequent(&self, output: usize) -> Option<usize> {
        match self.consequent.get(output) {
            Some(&t) if t != NONE => Some(usize::from(t)),
            _ => None,
        }
    }
    /// The rule weight in `[0, 1]`, multiplying the firing strength.
    pub fn weight(&self) -> f64 {
        self.weight
    }
}

type RuleSet<const NW: usize> = [u64; NW];

#[inline]
fn set_bit<const NW: usize>(set: &mut RuleSet<NW>, bit: usize) {
    if let Some(word) = set.get_mut(bit / 64) {
        *word |= 1u64 << (bit % 64);
    }
}

/// A membership function pre-processed for branch-free evaluation.
///
/// Piecewise-linear terms (trapezoids, triangles) without vertical edges:
/// `rise = (x - a) ra + rb`, `fall = (d - x) fd + fb`,
/// `mu = clamp(min(rise, fall), 0, 1)`. An open shoulder has slope 0 and
/// offset 1. The reciprocal slopes carry a relative bias of 4 ulp so that the
/// plateau corners `b`, `c` evaluate to exactly 1 (the feet `a`, `d` give
/// exactly 0); between corners the result is within a few ulp of
/// [`Membership::degree`]. A vertical edge (`a == b` or `c == d`) is a slope of
/// 1e300 with offset 1: 1 at and beyond the corner, 0 once `x` is more than
/// 1e-300 outside it (the exact step differs only for `|x - a| < 1e-300`).
/// No branch is taken on `x`.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Compiled {
    Linear {
        a: f64,
        ra: f64,
        rb: f64,
        d: f64,
        fd: f64,
        fb: f64,
    },
    Gaussian {
        mean: f64,
        inv_sigma: f64,
    },
    Bell {
        center: f64,
        inv_width: f64,
        two_slope: f64,
    },
}

impl Compiled {
    /// A term that is never active (for unused slots).
    const ZERO: Compiled = Compiled::Linear {
        a: 0.0,
        ra: 0.0,
        rb: 0.0,
        d: 0.0,
        fd: 0.0,
        fb: 0.0,
    };

    pub(crate) fn new(m: &Membership) -> Compiled {
        const BIAS: f64 = 1.0 + 4.0 * f64::EPSILON;
        // Slope of a vertical edge: a step within 1e-300 of its corner.
        const STEP: f64 = 1e300;
        let linear = |a: f64, b: f64, c: f64, d: f64| {
            let (a, ra, rb) = if !a.is_finite() {
                (0.0, 0.0, 1.0)
            } else if a == b {
                (a, STEP, 1.0)
            } else {
                (a, BIAS / (b - a), 0.0)
            };
            let (d, fd, fb) = if !d.is_finite() {
                (0.0, 0.0, 1.0)
            } else if c == d {
                (d, STEP, 1.0)
            } else {
                (d, BIAS / (d - c), 0.0)
            };
            Compiled::Linear {
                a,
                ra,
                rb,
                d,
                fd,
                fb,
            }
        };
        match *m {
            Membership::Trapezoid { a, b, c, d } => linear(a, b, c, d),
            Membership::Triangle { a, b, c } => linear(a, b, b, c),
            Membership::Gaussian { mean, sigma } => Compiled::Gaussian {
                mean,
                inv_sigma: 1.0 / sigma,
            },
            Membership::Bell {
                center,
                width,
                slope,
            } => Compiled::Bell {
                center,
                inv_width: 1.0 / width,
                two_slope: 2.0 * slope,
            },
        }
    }

    #[inline(always)]
    pub(crate) fn degree(&self, x: f64) -> f64 {
        match *self {
            Compiled::Linear {
                a,
                ra,
                rb,
                d,
                fd,
                fb,
            } => {
                let rise = (x - a) * ra + rb;
                let fall = (d - x) * fd + fb;
                rise.min(fall).clamp(0.0, 1.0)
            }
            Compiled::Gaussian { mean, inv_sigma } => {
                let z = (x - mean) * inv_sigma;
                Float::exp(-0.5 * z * z)
            }
            Compiled::Bell {
                center,
                inv_width,
                two_slope,
            } => {
                let z = Float::abs((x - center) * inv_width);
                1.0 / (1.0 + Float::powf(z, two_slope))
            }
        }
    }
}

/// A Takagi-Sugeno fuzzy system with fixed capacity, evaluated without
/// allocation.
///
/// Capacities are type parameters: at most `NI` inputs, `NO` outputs, `NT`
/// terms per variable, `NR` rules, and `NW` 64-bit words of rule bitmask
/// (`NR <= 64 * NW`, `NT < 255`; checked at compile time by [`Engine::new`]).
/// See [`TunerEngine`](crate::TunerEngine) and [`System`](crate::System) for the
/// two sizes this crate uses.
///
/// The system is data: build it with [`Engine::new`], [`Engine::add_input`],
/// [`Engine::add_input_term`], [`Engine::add_output`], [`Engine::add_output_term`]
/// and [`Engine::add_rule`] (or load it from TOML / `.fis` with the `std`
/// feature). Every builder call validates its arguments, so a built engine is
/// always consistent and [`Engine::evaluate`] cannot panic.
///
/// Evaluation computes each input's memberships once, forms the set of rules
/// whose premises are all non-zero with a bitmask per term (so only active
/// rules are visited), and combines them with (24) and (23). Systems of the
/// tuner's shape (three inputs, product, one output of constants, every rule
/// on all three inputs, trapezoids/triangles with at most two adjacent terms
/// active anywhere) take a branch-free path instead that sums the 2 x 2 x 2
/// rule cells around the active terms (same result up to addition order).
#[derive(Clone, Debug)]
pub struct Engine<
    const NI: usize,
    const NO: usize,
    const NT: usize,
    const NR: usize,
    const NW: usize = 1,
> {
    name: Name,
    conjunction: Conjunction,
    defuzzifier: Defuzzifier,
    n_inputs: usize,
    inputs: [InputVariable<NT>; NI],
    n_outputs: usize,
    outputs: [OutputVariable<NI, NT>; NO],
    n_rules: usize,
    rules: [Rule<NI, NO>; NR],
    /// `masks[i][t]`: rules whose premise on input `i` is term `t`.
    masks: [[RuleSet<NW>; NT]; NI],
    /// `dont_care[i]`: rules that do not mention input `i`.
    dont_care: [RuleSet<NW>; NI],
    /// Rules that exist.
    present: RuleSet<NW>,
    /// Hot copy of the input terms for evaluation.
    compiled: [[Compiled; NT]; NI],
    /// Hot copy of the constant consequents (linear ones are computed per call).
    constant_y: [[f64; NT]; NO],
    /// Whether any consequent is linear.
    has_linear: bool,
    /// Dense-grid fast path (see [`Grid`]), rebuilt by every builder call.
    grid: Grid<NT, NR>,
}

/// Dense rule grid for three-input, one-output, product, constant-consequent
/// systems whose rules all mention every input (the tuner's 5 x 3 x 3 shape).
///
/// Cell `(i, j, k)` (index `(i n_1 + j) n_2 + k`) holds the summed weights
/// `w` and weighted values `wy` of the rules on terms `(i, j, k)` (zero where
/// no rule is). Then (24) and (23) factor:
/// `sum(w y) = sum_i mu_0i sum_jk (mu_1j mu_2k) wy_ijk`, the same for `sum(w)`,
/// a fixed number of multiply-adds with no data-dependent branch. The terms
/// are the rule sums of the general path in another order (equal to rounding).
#[derive(Clone, Debug)]
struct Grid<const NT: usize, const NR: usize> {
    enabled: bool,
    n: [usize; 3],
    /// The inputs' terms as `[a, ra, rb, d, fd, fb]` of [`Compiled::Linear`].
    lin: [[[f64; 6]; NT]; 3],
    w: [f64; NR],
    wy: [f64; NR],
}

impl<const NI: usize, const NO: usize, const NT: usize, const NR: usize, const NW: usize>
    Engine<NI, NO, NT, NR, NW>
{
    /// An empty system called `name`.
    pub fn new(
        name: &str,
        conjunction: Conjunction,
        defuzzifier: Defuzzifier,
    ) -> Result<Self, FuzzyError> {
        const {
            assert!(NR <= 64 * NW, "NR rules need NW >= NR / 64 mask words");
            assert!(NT < 255, "at most 254 terms per variable");
            assert!(NR <= 1 << 16, "at most 65536 rules");
        }
        Ok(Engine {
            name: Name::new(name).map_err(FuzzyError::InvalidName)?,
            conjunction,
            defuzzifier,
            n_inputs: 0,
            inputs: [InputVariable::UNUSED; NI],
            n_outputs: 0,
            outputs: [OutputVariable::UNUSED; NO],
            n_rules: 0,
            rules: [Rule::UNUSED; NR],
            masks: [[[0; NW]; NT]; NI],
            dont_care: [[0; NW]; NI],
            present: [0; NW],
            compiled: [[Compiled::ZERO; NT]; NI],
            constant_y: [[0.0; NT]; NO],
            has_linear: false,
            grid: Grid {
                enabled: false,
                n: [0; 3],
                lin: [[[0.0; 6]; NT]; 3],
                w: [0.0; NR],
                wy: [0.0; NR],
            },
        })
    }

    /// Recomputes the dense-grid fast path after a builder change.
    fn rebuild_grid(&mut self) {
        let g = &mut self.grid;
        g.enabled = false;
        g.w = [0.0; NR];
        g.wy = [0.0; NR];
        let n = [0usize, 1, 2].map(|i| self.inputs.get(i).map_or(0, |v| v.n_terms));
        g.n = n;
        let [n0, n1, n2] = n;
        let shape_ok = self.conjunction == Conjunction::Product
            && !self.has_linear
            && self.n_inputs == 3
            && self.n_outputs == 1
            && n0 * n1 * n2 <= NR;
        if !shape_ok {
            return;
        }
        // Every input: piecewise-linear terms in order of support, at most two
        // adjacent ones active anywhere (supports of terms t and t + 2 apart).
        for var in self.inputs.iter().take(3) {
            if var.n_terms < 2 {
                return;
            }
            let mut supports = [(0.0f64, 0.0f64); NT];
            for (s, m) in supports.iter_mut().zip(var.terms.iter().take(var.n_terms)) {
                *s = match *m {
                    Membership::Trapezoid { a, d, .. } => (a, d),
                    Membership::Triangle { a, c, .. } => (a, c),
                    _ => return,
                };
            }
            let supports = supports.get(..var.n_terms).unwrap_or(&[]);
            let ordered = supports
                .windows(2)
                .all(|p| matches!(p, [s, t] if s.0 <= t.0 && s.1 <= t.1));
            // A vertical edge reaches 1e-300 beyond its corner: keep a margin.
            let apart = supports
                .windows(3)
                .all(|p| matches!(p, [s, _, u] if u.0 - s.1 > 1e-200));
            if !(ordered && apart) {
                return;
            }
        }
        for (lin_i, compiled_i) in g.lin.iter_mut().zip(self.compiled.iter()) {
            for (l, c) in lin_i.iter_mut().zip(compiled_i.iter()) {
                *l = match *c {
                    Compiled::Linear {
                        a,
                        ra,
                        rb,
                        d,
                        fd,
                        fb,
                    } => [a, ra, rb, d, fd, fb],
                    _ => return,
                };
            }
        }
        let Some(y) = self.constant_y.first() else {
            return;
        };
        for rule in self.rules.iter().take(self.n_rules) {
            let (Some(&i), Some(&j), Some(&k)) = (
                rule.antecedent.first(),
                rule.antecedent.get(1),
                rule.antecedent.get(2),
            ) else {
                return;
            };
            if i == NONE || j == NONE || k == NONE {
                return;
            }
            let Some(c) = rule.consequent.first() else {
                return;
            };
            // A rule without a conclusion contributes nothing.
            let Some(&y_c) = y.get(usize::from(*c)) else {
                continue;
            };
            let cell = (usize::from(i) * n1 + usize::from(j)) * n2 + usize::from(k);
            if let (Some(w), Some(wy)) = (g.w.get_mut(cell), g.wy.get_mut(cell)) {
                *w += rule.weight;
                *wy += rule.weight * y_c;
            } else {
                return;
            }
        }
        g.enabled = true;
    }

    /// Memberships of input `i`'s terms at `v` into `mu_i`, and the base term
    /// `b` such that every active term is `b` or `b + 1` (grid path only).
    #[inline(always)]
    fn grid_input(&self, i: usize, v: f64, mu_i: &mut [f64; NT]) -> usize {
        let n = self.grid.n.get(i).copied().unwrap_or(0);
        let mut lo = 0;
        if let Some(lin_i) = self.grid.lin.get(i) {
            for (&[a, ra, rb, d, fd, fb], m) in lin_i.iter().zip(mu_i.iter_mut()).take(n) {
                // The formula of `Compiled::degree`, without the dispatch.
                let rise = (v - a) * ra + rb;
                let fall = (d - v) * fd + fb;
                *m = rise.min(fall).clamp(0.0, 1.0);
            }
            // Leading inactive terms, counted without a branch.
            let mut all_zero = 1usize;
            for m in mu_i.iter().take(n) {
                all_zero &= usize::from(*m <= 0.0);
                lo += all_zero;
            }
        }
        lo.min(n.saturating_sub(2))
    }

    /// `(sum(w y), sum(w))` on the dense grid: the 2 x 2 x 2 cells around the
    /// base terms `b` (every other cell has a zero membership factor).
    #[inline(always)]
    fn grid_sums(&self, mu: &[[f64; NT]; 3], b: [usize; 3]) -> (f64, f64) {
        let g = &self.grid;
        let [_, n1, n2] = g.n;
        let [mu0, mu1, mu2] = mu;
        let m = |mu_i: &[f64; NT], t: usize| mu_i.get(t).copied().unwrap_or(0.0);
        let mut num = 0.0;
        let mut den = 0.0;
        for di in 0..2 {
            let i = b[0] + di;
            let m0 = m(mu0, i);
            let mut n_i = 0.0;
            let mut d_i = 0.0;
            for dj in 0..2 {
                let j = b[1] + dj;
                let m1 = m(mu1, j);
                let row = (i * n1 + j) * n2 + b[2];
                let m20 = m(mu2, b[2]);
                let m21 = m(mu2, b[2] + 1);
                let (w0, wy0) = (g.w.get(row), g.wy.get(row));
                let (w1, wy1) = (g.w.get(row + 1), g.wy.get(row + 1));
                let c = |x: Option<&f64>| x.copied().unwrap_or(0.0);
                n_i += m1 * (m20 * c(wy0) + m21 * c(wy1));
                d_i += m1 * (m20 * c(w0) + m21 * c(w1));
            }
            num += m0 * n_i;
            den += m0 * d_i;
        }
        (num, den)
    }

    /// The system's name.
    pub fn name(&self) -> &Name {
        &self.name
    }
    /// The conjunction (t-norm) of rule premises.
    pub fn conjunction(&self) -> Conjunction {
        self.conjunction
    }
    /// The defuzzifier.
    pub fn defuzzifier(&self) -> Defuzzifier {
        self.defuzzifier
    }
    /// The inputs, in declaration order.
    pub fn inputs(&self) -> &[InputVariable<NT>] {
        self.inputs.get(..self.n_inputs).unwrap_or(&[])
    }
    /// The outputs, in declaration order.
    pub fn outputs(&self) -> &[OutputVariable<NI, NT>] {
        self.outputs.get(..self.n_outputs).unwrap_or(&[])
    }
    /// The rules, in declaration order.
    pub fn rules(&self) -> &[Rule<NI, NO>] {
        self.rules.get(..self.n_rules).unwrap_or(&[])
    }
    /// The index of the input called `name`.
    pub fn input_index(&self, name: &str) -> Option<usize> {
        self.inputs().iter().position(|v| v.name == name)
    }
    /// The index of the output called `name`.
    pub fn output_index(&self, name: &str) -> Option<usize> {
        self.outputs().iter().position(|v| v.name == name)
    }

    fn check_new_variable_name(&self, name: Name) -> Result<(), FuzzyError> {
        let taken = self.inputs().iter().any(|v| v.name == name)
            || self.outputs().iter().any(|v| v.name == name);
        if taken {
            Err(FuzzyError::DuplicateName { name })
        } else {
            Ok(())
        }
    }

    /// Adds an input variable with range `[min, max]`; returns its index.
    ///
    /// Rules added earlier do not mention the new input.
    pub fn add_input(
        &mut self,
        name: &str,
        min: f64,
        max: f64,
        policy: OutOfRange,
    ) -> Result<usize, FuzzyError> {
        let name = Name::new(name).map_err(FuzzyError::InvalidName)?;
        self.check_new_variable_name(name)?;
        if !(min.is_finite() && max.is_finite() && min < max) {
            return Err(FuzzyError::InvalidRange { variable: name });
        }
        let index = self.n_inputs;
        let (Some(slot), Some(dont_care)) =
            (self.inputs.get_mut(index), self.dont_care.get_mut(index))
        else {
            return Err(FuzzyError::Capacity {
                what: "inputs",
                max: NI,
            });
        };
        *slot = InputVariable {
            name,
            min,
            max,
            policy,
            ..InputVariable::UNUSED
        };
        *dont_care = [0; NW];
        for r in 0..self.n_rules {
            set_bit(dont_care, r);
        }
        self.n_inputs += 1;
        self.rebuild_grid();
        Ok(index)
    }

    /// Adds a term to input `input`; returns the term's index.
    pub fn add_input_term(
        &mut self,
        input: usize,
        name: &str,
        membership: Membership,
    ) -> Result<usize, FuzzyError> {
        let term_name = Name::new(name).map_err(FuzzyError::InvalidName)?;
        let n_inputs = self.n_inputs;
        let var = self
            .inputs
            .get_mut(input)
            .filter(|_| input < n_inputs)
            .ok_or(FuzzyError::UnknownIndex {
                what: "input",
                index: input,
            })?;
        if var.term_index(name).is_some() {
            return Err(FuzzyError::DuplicateName { name: term_name });
        }
        membership
            .validate()
            .map_err(|reason| FuzzyError::InvalidMembership {
                variable: var.name,
                term: term_name,
                reason,
            })?;
        let index = var.n_terms;
        let (Some(n), Some(m)) = (var.term_names.get_mut(index), var.terms.get_mut(index)) else {
            return Err(FuzzyError::Capacity {
                what: "terms of one input",
                max: NT,
            });
        };
        *n = term_name;
        *m = membership;
        if let Some(slot) = self
            .compiled
            .get_mut(input)
            .and_then(|terms| terms.get_mut(index))
        {
            *slot = Compiled::new(&membership);
        }
        var.n_terms += 1;
        self.rebuild_grid();
        Ok(index)
    }

    /// Adds an output variable; `default` is its value when no rule fires.
    pub fn add_output(
        &mut self,
        name: &str,
        min: f64,
        max: f64,
        default: f64,
    ) -> Result<usize, FuzzyError> {
        let name = Name::new(name).map_err(FuzzyError::InvalidName)?;
        self.check_new_variable_name(name)?;
        if !(min.is_finite() && max.is_finite() && min < max) {
            return Err(FuzzyError::InvalidRange { variable: name });
        }
        if !default.is_finite() {
            return Err(FuzzyError::InvalidDefault { variable: name });
        }
        if self.n_rules > 0 {
            return Err(FuzzyError::InvalidRule {
                rule_number: self.n_rules,
                reason: "outputs must be declared before the rules",
            });
        }
        let index = self.n_outputs;
        let slot = self.outputs.get_mut(index).ok_or(FuzzyError::Capacity {
            what: "outputs",
            max: NO,
        })?;
        *slot = OutputVariable {
            name,
            min,
            max,
            default,
            ..OutputVariable::UNUSED
        };
        self.n_outputs += 1;
        self.rebuild_grid();
        Ok(index)
    }

    /// Adds a consequent term to output `output`; returns the term's index.
    ///
    /// A linear term's coefficients beyond the number of inputs must be zero.
    pub fn add_output_term(
        &mut self,
        output: usize,
        name: &str,
        term: OutputTerm<NI>,
    ) -> Result<usize, FuzzyError> {
        let term_name = Name::new(name).map_err(FuzzyError::InvalidName)?;
        let n_outputs = self.n_outputs;
        let n_inputs = self.n_inputs;
        let var = self
            .outputs
            .get_mut(output)
            .filter(|_| output < n_outputs)
            .ok_or(FuzzyError::UnknownIndex {
                what: "output",
                index: output,
            })?;
        if var.term_index(name).is_some() {
            return Err(FuzzyError::DuplicateName { name: term_name });
        }
        let unused_zero = match &term {
            OutputTerm::Constant(_) => true,
            OutputTerm::Linear { coefficients, .. } => {
                coefficients.iter().skip(n_inputs).all(|c| *c == 0.0)
            }
        };
        if !term.is_finite() || !unused_zero {
            return Err(FuzzyError::InvalidOutputTerm {
                variable: var.name,
                term: term_name,
            });
        }
        let index = var.n_terms;
        let (Some(n), Some(t)) = (var.term_names.get_mut(index), var.terms.get_mut(index)) else {
            return Err(FuzzyError::Capacity {
                what: "terms of one output",
                max: NT,
            });
        };
        *n = term_name;
        *t = term;
        match term {
            OutputTerm::Constant(v) => {
                if let Some(slot) = self
                    .constant_y
                    .get_mut(output)
                    .and_then(|ys| ys.get_mut(index))
                {
                    *slot = v;
                }
            }
            OutputTerm::Linear { .. } => self.has_linear = true,
        }
        var.n_terms += 1;
        self.rebuild_grid();
        Ok(index)
    }

    /// Adds a rule; returns its index.
    ///
    /// `antecedent[i]` is the term index required of input `i` (`None`: the rule
    /// does not mention input `i`), `consequent[o]` the term index assigned to
    /// output `o` (`None`: the rule says nothing about output `o`). The lengths
    /// must equal the numbers of inputs and outputs; at least one premise and one
    /// consequent are required; `weight` lies in `[0, 1]`.
    pub fn add_rule(
        &mut self,
        antecedent: &[Option<usize>],
        consequent: &[Option<usize>],
        weight: f64,
    ) -> Result<usize, FuzzyError> {
        let rule_number = self.n_rules + 1;
        let bad = |reason| FuzzyError::InvalidRule {
            rule_number,
            reason,
        };
        if antecedent.len() != self.n_inputs {
            return Err(bad("the premise must list one entry per input"));
        }
        if consequent.len() != self.n_outputs {
            return Err(bad("the conclusion must list one entry per output"));
        }
        if antecedent.iter().all(Option::is_none) {
            return Err(bad("a rule needs at least one premise"));
        }
        if consequent.iter().all(Option::is_none) {
            return Err(bad("a rule needs at least one conclusion"));
        }
        if !(weight.is_finite() && (0.0..=1.0).contains(&weight)) {
            return Err(bad("the weight must be in [0, 1]"));
        }
        let mut rule = Rule::UNUSED;
        rule.weight = weight;
        for ((slot, term), var) in rule
            .antecedent
            .iter_mut()
            .zip(antecedent)
            .zip(self.inputs())
        {
            if let Some(t) = *term {
                if t >= var.n_terms {
                    return Err(bad("a premise names a term the input does not have"));
                }
                *slot = t as u8;
            }
        }
        for ((slot, term), var) in rule
            .consequent
            .iter_mut()
            .zip(consequent)
            .zip(self.outputs())
        {
            if let Some(t) = *term {
                if t >= var.n_terms {
                    return Err(bad("a conclusion names a term the output does not have"));
                }
                *slot = t as u8;
            }
        }
        let index = self.n_rules;
        let slot = self.rules.get_mut(index).ok_or(FuzzyError::Capacity {
            what: "rules",
            max: NR,
        })?;
        *slot = rule;
        for ((term, masks), dont_care) in antecedent
            .iter()
            .zip(self.masks.iter_mut())
            .zip(self.dont_care.iter_mut())
        {
            match term.and_then(|t| masks.get_mut(t)) {
                Some(mask) => set_bit(mask, index),
                None => set_bit(dont_care, index),
            }
        }
        set_bit(&mut self.present, index);
        self.n_rules += 1;
        self.rebuild_grid();
        Ok(index)
    }

    /// Evaluates the system: `outputs[o]` receives output `o`.
    ///
    /// `inputs.len()` must equal the number of inputs and `outputs.len()` the
    /// number of outputs. Each input is checked (NaN is an error) and clamped or
    /// refused per its [`OutOfRange`] policy. Rule `l` fires with strength
    /// `w_l = weight_l * T(mu...)` (24) with `T` the [`Conjunction`]; each output
    /// is `sum(w y) / sum(w)` or `sum(w y)` (23) over the rules that conclude on
    /// it, or its default value when their total strength is zero.
    ///
    /// Allocates nothing, never panics; on error `outputs` is left unchanged.
    pub fn evaluate(&self, inputs: &[f64], outputs: &mut [f64]) -> Result<(), FuzzyError> {
        if inputs.len() != self.n_inputs {
            return Err(FuzzyError::InputCount {
                expected: self.n_inputs,
                got: inputs.len(),
            });
        }
        if outputs.len() != self.n_outputs {
            return Err(FuzzyError::OutputCount {
                expected: self.n_outputs,
                got: outputs.len(),
            });
        }
        if self.grid.enabled {
            return self.evaluate_grid(inputs, outputs);
        }
        let mut x = [0.0f64; NI];
        let mut mu = [[0.0f64; NT]; NI];
        let active = self.memberships(inputs, &mut x, &mut mu)?;
        let mut linear_y = [[0.0f64; NT]; NO];
        let y = self.consequent_values(&x, &mut linear_y);
        let (num, den) = self.rule_sums(&active, &mu, y);
        for ((out, var), (n, d)) in outputs
            .iter_mut()
            .zip(self.outputs.iter())
            .zip(num.iter().zip(den.iter()))
        {
            *out = self.defuzzify(*n, *d, var.default);
        }
        Ok(())
    }

    /// `n / d` or `n` (the defuzzifier), or `default` when no rule fired
    /// (`d` not positive).
    #[inline(always)]
    fn defuzzify(&self, n: f64, d: f64, default: f64) -> f64 {
        if d > 0.0 {
            match self.defuzzifier {
                Defuzzifier::WeightedAverage => n / d,
                Defuzzifier::WeightedSum => n,
            }
        } else {
            default
        }
    }

    /// [`Engine::evaluate`] of a grid-shaped system (inputs and outputs
    /// already counted).
    #[inline(always)]
    fn evaluate_grid(&self, inputs: &[f64], outputs: &mut [f64]) -> Result<(), FuzzyError> {
        let mut mu = [[0.0f64; NT]; 3];
        let mut base = [0usize; 3];
        for (i, ((var, &raw), (mu_i, b))) in self
            .inputs
            .iter()
            .zip(inputs)
            .zip(mu.iter_mut().zip(base.iter_mut()))
            .enumerate()
        {
            *b = self.grid_input(i, var.accept(raw)?, mu_i);
        }
        let (n, d) = self.grid_sums(&mu, base);
        if let (Some(out), Some(var)) = (outputs.first_mut(), self.outputs.first()) {
            *out = self.defuzzify(n, d, var.default);
        }
        Ok(())
    }

    /// Checks and clamps the inputs into `x`, their memberships into `mu`
    /// (once per input), and returns the active rule set: the AND over inputs
    /// of (rules not mentioning the input | rules on a term with mu > 0).
    #[inline(always)]
    fn memberships(
        &self,
        inputs: &[f64],
        x: &mut [f64; NI],
        mu: &mut [[f64; NT]; NI],
    ) -> Result<RuleSet<NW>, FuzzyError> {
        let mut active = self.present;
        for (((((var, &raw), xi), mu_i), compiled_i), (masks_i, dont_care_i)) in self
            .inputs
            .iter()
            .zip(inputs)
            .zip(x.iter_mut())
            .zip(mu.iter_mut())
            .zip(self.compiled.iter())
            .zip(self.masks.iter().zip(self.dont_care.iter()))
        {
            let v = var.accept(raw)?;
            *xi = v;
            let mut acc = *dont_care_i;
            for ((term, m), mask) in compiled_i
                .iter()
                .take(var.n_terms)
                .zip(mu_i.iter_mut())
                .zip(masks_i.iter())
            {
                let degree = term.degree(v);
                *m = degree;
                // Branch-free: all ones if the term is active, else zero.
                let on = 0u64.wrapping_sub(u64::from(degree > 0.0));
                for (a, b) in acc.iter_mut().zip(mask.iter()) {
                    *a |= *b & on;
                }
            }
            for (a, b) in active.iter_mut().zip(acc.iter()) {
                *a &= *b;
            }
        }
        Ok(active)
    }

    /// The consequent values: the stored constants, or (with linear terms)
    /// every term's value at `x`, written into `linear_y`.
    #[inline(always)]
    fn consequent_values<'a>(
        &'a self,
        x: &[f64; NI],
        linear_y: &'a mut [[f64; NT]; NO],
    ) -> &'a [[f64; NT]; NO] {
        if !self.has_linear {
            return &self.constant_y;
        }
        for ((var, y_o), c_o) in self
            .outputs
            .iter()
            .take(self.n_outputs)
            .zip(linear_y.iter_mut())
            .zip(self.constant_y.iter())
        {
            for ((term, y_t), c_t) in var
                .terms
                .iter()
                .take(var.n_terms)
                .zip(y_o.iter_mut())
                .zip(c_o.iter())
            {
                *y_t = match term {
                    OutputTerm::Constant(_) => *c_t,
                    linear => linear.value(x),
                };
            }
        }
        linear_y
    }

    /// Per output, `sum(w y)` and `sum(w)` over the active rules concluding
    /// on it (`w` the rule's weight times the conjunction of its premises).
    #[inline(always)]
    fn rule_sums(
        &self,
        active: &RuleSet<NW>,
        mu: &[[f64; NT]; NI],
        y: &[[f64; NT]; NO],
    ) -> ([f64; NO], [f64; NO]) {
        let mut num = [0.0f64; NO];
        let mut den = [0.0f64; NO];
        let n_inputs = self.n_inputs;
        let n_outputs = self.n_outputs;
        for (word_index, &word) in active.iter().enumerate() {
            let mut bits = word;
            while bits != 0 {
                let r = word_index * 64 + bits.trailing_zeros() as usize;
                bits &= bits - 1;
                let Some(rule) = self.rules.get(r) else {
                    continue;
                };
                let premises = mu
                    .iter()
                    .zip(rule.antecedent.iter())
                    .take(n_inputs)
                    .map(|(mu_i, &t)| mu_i.get(usize::from(t)).copied().unwrap_or(1.0));
                let strength = match self.conjunction {
                    Conjunction::Product => premises.fold(1.0, |acc, m| acc * m),
                    Conjunction::Minimum => premises.fold(1.0, f64::min),
                };
                let w = rule.weight * strength;
                for ((&c, y_o), (n, d)) in rule
                    .consequent
                    .iter()
                    .zip(y.iter())
                    .zip(num.iter_mut().zip(den.iter_mut()))
                    .take(n_outputs)
                {
                    if let Some(&y_c) = y_o.get(usize::from(c)) {
                        *n += w * y_c;
                        *d += w;
                    }
                }
            }
        }
        (num, den)
    }

    /// Evaluates a single-output system and returns its output (see
    /// [`Engine::evaluate`]).
    pub fn evaluate_one(&self, inputs: &[f64]) -> Result<f64, FuzzyError> {
        let mut out = [0.0f64; 1];
        self.evaluate(inputs, &mut out)?;
        Ok(out[0])
    }
}
