//! The fuzzy system: Takagi-Sugeno or Mamdani, sized from its description
//! (every MATLAB and fuzzylite membership function, AND and OR rules, negated
//! and hedged premises, rule weights, any T-norm / S-norm, a NaN default),
//! with no capacity a file can exceed. Storage is allocated once when the
//! system is built; [`FuzzySystem::evaluate`] allocates nothing, using a
//! [`Workspace`] the caller creates once. `no_std` (with `alloc`).
//!
//! Evaluation runs compiled forms where they compute the same: branch-free
//! terms ([`crate::compiled`]) and the tuner's dense grid
//! ([`crate::TunerCore`]). `docs/fuzzy.md` describes the paths.

use alloc::boxed::Box;
use alloc::format;
use alloc::string::{String, ToString};
use alloc::vec;
use alloc::vec::Vec;

use crate::compiled::Compiled;
use crate::function::Program;
use crate::mamdani::{self, Activated, Integral, Mamdani, Scratch};
use crate::shape::{Hedges, MembershipError, SNorm, Shape, TNorm};

/// How a Takagi-Sugeno system's rule outputs combine into its output (23).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Defuzzifier {
    /// `y = sum(w y) / sum(w)` (the paper's (23), whose printed denominator
    /// `sum(y)` is a typo).
    WeightedAverage,
    /// `y = sum(w y)`.
    WeightedSum,
}

/// What an input of a [`FuzzySystem`] does with a value outside its range.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RangePolicy {
    /// Clamp to the range (fuzzylite `lock-range: true`).
    Clamp,
    /// Refuse the evaluation ([`EvalError::OutOfRange`]).
    Refuse,
    /// Evaluate the memberships at the value as given (MATLAB, fuzzylite
    /// `lock-range: false`); an infinite value is refused.
    Extend,
}

/// An input variable of a [`FuzzySystem`].
#[derive(Clone, Debug, PartialEq)]
pub struct Input {
    /// Identifier.
    pub name: String,
    /// `(min, max)`, `min <= max`, possibly infinite.
    pub range: (f64, f64),
    /// Out-of-range behaviour.
    pub policy: RangePolicy,
    /// `(name, shape)` per term.
    pub terms: Vec<(String, Shape)>,
}

/// A consequent: `y = constant` or `y = sum_i c_i x_i + constant`.
#[derive(Clone, Debug, PartialEq)]
pub enum Consequent {
    /// Singleton.
    Constant(f64),
    /// First order: one coefficient per input, then the constant.
    Linear(Vec<f64>, f64),
    /// A fuzzy set over the output's range (Mamdani systems only).
    Set(Shape),
    /// fuzzylite's `Function`: its text as written and its program over the
    /// input and output values (Takagi-Sugeno only; [`Program`]).
    Function(String, Box<Program>),
}

/// An output variable of a [`FuzzySystem`].
#[derive(Clone, Debug, PartialEq)]
pub struct Output {
    /// Identifier.
    pub name: String,
    /// `(min, max)`, `min <= max`, possibly infinite.
    pub range: (f64, f64),
    /// The output when no rule concluding on it fires; may be NaN (FLL
    /// `default: nan`).
    pub default: f64,
    /// Clamp the defuzzified value to the range (FLL `lock-range: true`).
    pub clamp: bool,
    /// `(name, consequent)` per term.
    pub terms: Vec<(String, Consequent)>,
}

/// A premise: term `term` of its input, possibly negated (`1 - mu`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Premise {
    /// Term index of the input.
    pub term: usize,
    /// `not`: the degree is `1 - mu`.
    pub negated: bool,
    /// Hedges applied to `mu` before the negation.
    pub hedges: Hedges,
}

/// How a rule's premises combine.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Connective {
    /// The system's T-norm.
    And,
    /// The system's S-norm.
    Or,
}

/// A rule of a [`FuzzySystem`].
#[derive(Clone, Debug, PartialEq)]
pub struct SystemRule {
    /// One entry per input (`None`: the input is not mentioned).
    pub premises: Vec<Option<Premise>>,
    /// Premises on output variables (fuzzylite's chained systems,
    /// `if Power is LOW then ...`), `(output index, premise on its term)`,
    /// any number per output; usually empty. The degree of "output `o` is
    /// term `t`" is, as fuzzylite computes it, the aggregation (Mamdani: the
    /// output's S-norm; Takagi-Sugeno: the sum) of the strengths with which
    /// the rules *before* this one concluded `o is t` in the same
    /// evaluation, 0 if none did. They combine with the input premises by
    /// the rule's connective, after them.
    pub output_premises: Vec<(usize, Premise)>,
    /// One entry per output (`None`: no conclusion on that output).
    pub conclusions: Vec<Option<usize>>,
    /// Hedges on the conclusions (fuzzylite's `then y is very B`): one entry
    /// per output, or empty for none. As fuzzylite computes them, each
    /// concluding output's hedges modify the rule's strength cumulatively in
    /// output order: the second conclusion sees the first one's hedges too.
    pub conclusion_hedges: Vec<Hedges>,
    /// In `[0, 1]`; multiplies the firing strength.
    pub weight: f64,
    /// AND or OR.
    pub connective: Connective,
}

impl SystemRule {
    /// A plain rule: each input's term (`None`: the input is not mentioned),
    /// none negated or hedged, joined by AND, concluding `conclusions`
    /// (no conclusion hedges, no output premises), of `weight`.
    pub fn and_of_terms(
        terms: &[Option<usize>],
        conclusions: Vec<Option<usize>>,
        weight: f64,
    ) -> Self {
        SystemRule {
            premises: terms
                .iter()
                .map(|t| {
                    t.map(|term| Premise {
                        term,
                        negated: false,
                        hedges: Hedges::NONE,
                    })
                })
                .collect(),
            conclusions,
            conclusion_hedges: Vec::new(),
            output_premises: Vec::new(),
            weight,
            connective: Connective::And,
        }
    }
}

/// A term prepared for evaluation: a branch-free form for trapezoid,
/// triangle, Gaussian and bell, else the defining formula.
#[derive(Clone, Copy, Debug)]
enum Hot {
    Fast(Compiled),
    Formula(Shape),
}

impl Hot {
    fn new(s: &Shape) -> Hot {
        match Compiled::new(s) {
            Some(c) => Hot::Fast(c),
            None => Hot::Formula(*s),
        }
    }

    #[inline(always)]
    fn degree(&self, x: f64) -> f64 {
        match self {
            Hot::Fast(c) => c.degree(x),
            Hot::Formula(s) => s.degree(x),
        }
    }
}

/// A refused [`FuzzySystem`] description: what is wrong and where.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct InvalidSystem(pub String);

/// Errors of [`FuzzySystem::evaluate`]; variables are named by index
/// (0-based) so that the error is `Copy` and allocation-free.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum EvalError {
    /// An input value is NaN.
    #[error("input {input} is NaN")]
    NotANumber {
        /// Input index.
        input: usize,
    },
    /// An input is outside its range and its policy refuses it (or it is
    /// infinite under [`RangePolicy::Extend`]).
    #[error("input {input} = {value} is outside its range")]
    OutOfRange {
        /// Input index.
        input: usize,
        /// The value.
        value: f64,
    },
    /// Wrong number of input values.
    #[error("expected {expected} input values, got {got}")]
    InputCount {
        /// Inputs of the system.
        expected: usize,
        /// Values passed.
        got: usize,
    },
    /// Wrong output buffer length.
    #[error("expected room for {expected} outputs, got {got}")]
    OutputCount {
        /// Outputs of the system.
        expected: usize,
        /// Buffer length.
        got: usize,
    },
    /// The workspace was made for another system.
    #[error("the workspace was made for another system")]
    Workspace,
}

/// Scratch storage for [`FuzzySystem::evaluate`], made once by
/// [`FuzzySystem::workspace`].
#[derive(Debug)]
pub struct Workspace {
    x: Vec<f64>,
    mu: Vec<f64>,
    y: Vec<f64>,
    num: Vec<f64>,
    den: Vec<f64>,
    /// Candidate rules (bitmask) and one input's accumulator.
    active: Vec<u64>,
    acc: Vec<u64>,
    /// Mamdani: per output term, its aggregated activation (maximum
    /// aggregation), or per conclusion `(term, strength)` in rule order.
    term_degree: Vec<f64>,
    fired: Vec<(usize, f64)>,
    /// Mamdani: one output's activated terms.
    list: Vec<Activated>,
    scratch: Scratch,
    /// Each output's value from the last evaluation (NaN before the first):
    /// what `Function` terms read of later outputs and `lock-previous` keeps.
    values: Vec<f64>,
}

/// A clone keeps the capacities evaluation relies on (`Vec::clone` would
/// not: it allocates only the length).
impl Clone for Workspace {
    fn clone(&self) -> Self {
        let with_room = |v: &Vec<(usize, f64)>| {
            let mut c = Vec::with_capacity(v.capacity());
            c.extend_from_slice(v);
            c
        };
        let mut list = Vec::with_capacity(self.list.capacity());
        list.extend_from_slice(&self.list);
        Workspace {
            x: self.x.clone(),
            mu: self.mu.clone(),
            y: self.y.clone(),
            num: self.num.clone(),
            den: self.den.clone(),
            active: self.active.clone(),
            acc: self.acc.clone(),
            term_degree: self.term_degree.clone(),
            fired: with_room(&self.fired),
            list,
            scratch: self.scratch.clone(),
            values: self.values.clone(),
        }
    }
}

/// A Takagi-Sugeno or Mamdani system of any size, built from validated
/// parts ([`FuzzySystem::new`], [`FuzzySystem::new_mamdani`]) or read from
/// TOML, `.fis` or FLL by `fuzzy-interchange`.
///
/// ```
/// use fuzzy_interchange::SystemFile; // the readers (std)
/// let fll = "Engine: demo
/// InputVariable: e
///   range: -1 1
///   lock-range: true
///   term: neg Ramp 0 -1
///   term: pos Ramp 0 1
/// OutputVariable: u
///   range: -1 1
///   default: nan
///   term: minus Constant -1
///   term: plus Constant 1
/// RuleBlock: r
///   rule: if e is neg then u is minus
///   rule: if e is pos then u is plus
/// ";
/// let sys = fuzzy::FuzzySystem::from_fll_str(fll)?;
/// let mut ws = sys.workspace(); // once; evaluate allocates nothing
/// let mut u = [0.0];
/// sys.evaluate(&[0.5], &mut u, &mut ws)?;
/// assert_eq!(u[0], 1.0); // only `pos` fires
/// sys.evaluate(&[0.0], &mut u, &mut ws)?;
/// assert!(u[0].is_nan()); // no rule fires: the file's `default: nan`
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Clone, Debug)]
pub struct FuzzySystem {
    name: String,
    and: TNorm,
    or: SNorm,
    defuzzifier: Defuzzifier,
    inputs: Vec<Input>,
    outputs: Vec<Output>,
    rules: Vec<SystemRule>,
    /// Flattened hot data: per input the offset of its first term in `mu`.
    mu_offset: Vec<usize>,
    shapes: Vec<Hot>,
    /// Per rule: its premises and conclusions in the flat lists, weight, OR.
    hot_rules: Vec<HotRule>,
    /// The consequents when all are constants (`has_linear` false).
    y_const: Vec<f64>,
    has_linear: bool,
    /// Some consequent is a [`Consequent::Function`]: its rules' strengths
    /// are summed per term (`Workspace::term_degree`) and the function is
    /// evaluated when its output is defuzzified.
    has_function: bool,
    /// Per output: a NaN value takes the previous evaluation's value before
    /// the default (FLL `lock-previous: true`).
    lock_previous: Vec<bool>,
    /// Some rule has an output premise: `mu` then holds, after the input
    /// terms' degrees, each output term's activation so far.
    chained: bool,
    /// A rule fires when its strength is positive and at least this
    /// (fuzzylite's C++ engine: 1e-6; [`FuzzySystem::with_firing_threshold`]).
    firing_threshold: f64,
    /// Per output: its Mamdani settings (the system's, or its own integral
    /// and resolution); empty for Takagi-Sugeno.
    output_mamdani: Vec<Mamdani>,
    flat_premises: Vec<(usize, bool, Hedges)>,
    flat_conclusions: Vec<(usize, usize)>,
    conclusion_hedges: Vec<Hedges>,
    /// Rule bitmasks, `words` 64-bit words each: `pos_masks[k]` the AND rules
    /// with the premise "term k" (candidates only if `mu_k > 0`), `neg_masks[k]`
    /// those with "not term k" (`mu_k < 1`), `dont_care[i]` the rules not
    /// constraining input `i` (OR rules constrain none), `present` all rules.
    words: usize,
    pos_masks: Vec<u64>,
    neg_masks: Vec<u64>,
    has_negated: bool,
    dont_care: Vec<u64>,
    present: Vec<u64>,
    /// Mamdani inference (outputs of [`Consequent::Set`] terms); `None`:
    /// Takagi-Sugeno.
    mamdani: Option<Mamdani>,
    /// Per output, the offset of its first term in the flat term list.
    y_offset: Vec<usize>,
}

impl PartialEq for FuzzySystem {
    /// Equal descriptions (the evaluation data is derived from them).
    fn eq(&self, other: &Self) -> bool {
        self.name == other.name
            && self.and == other.and
            && self.or == other.or
            && self.defuzzifier == other.defuzzifier
            && self.inputs == other.inputs
            && self.outputs == other.outputs
            && self.rules == other.rules
            && self.mamdani == other.mamdani
            && self.output_mamdani == other.output_mamdani
            && self.firing_threshold == other.firing_threshold
            && self.lock_previous == other.lock_previous
    }
}

/// Checks each input variable: its range, unique term names and valid
/// membership shapes.
fn check_inputs(inputs: &[Input]) -> Result<(), InvalidSystem> {
    for v in inputs {
        check_range("input", &v.name, v.range)?;
        check_unique(
            &format!("input `{}`", v.name),
            v.terms.iter().map(|t| t.0.as_str()),
        )?;
        for (t, shape) in &v.terms {
            shape.validate().map_err(|e: MembershipError| {
                InvalidSystem(format!("input `{}`, term `{t}`: {}", v.name, e.reason()))
            })?;
        }
    }
    Ok(())
}

/// Checks each output variable of a system with `n_inputs` inputs: its
/// range, non-empty term names, and consequents of the system's kind
/// (fuzzy sets when `sets`, else finite Takagi-Sugeno consequents).
fn check_outputs(outputs: &[Output], n_inputs: usize, sets: bool) -> Result<(), InvalidSystem> {
    for v in outputs {
        check_range("output", &v.name, v.range)?;
        // Output term names may repeat (MATLAB's ANFIS writes `out1mf`
        // for every term); rules name terms by index, FLL by the first.
        if v.terms.iter().any(|t| t.0.is_empty()) {
            return Err(InvalidSystem(format!(
                "output `{}`: an empty term name",
                v.name
            )));
        }
        for (t, c) in &v.terms {
            if let Consequent::Set(shape) = c {
                if !sets {
                    return Err(InvalidSystem(format!(
                        "output `{}`, term `{t}`: a fuzzy set in a Takagi-Sugeno system",
                        v.name
                    )));
                }
                shape.validate().map_err(|e| {
                    InvalidSystem(format!("output `{}`, term `{t}`: {}", v.name, e.reason()))
                })?;
                continue;
            }
            if sets {
                return Err(InvalidSystem(format!(
                    "output `{}`, term `{t}`: a Mamdani output's terms are fuzzy sets",
                    v.name
                )));
            }
            let ok = match c {
                Consequent::Set(_) => true,
                Consequent::Function(_, p) => {
                    let (i, o) = p.max_indices();
                    i.is_none_or(|i| i < n_inputs) && o.is_none_or(|o| o < outputs.len())
                }
                Consequent::Constant(k) => k.is_finite(),
                Consequent::Linear(cs, k) => {
                    cs.len() == n_inputs && k.is_finite() && cs.iter().all(|c| c.is_finite())
                }
            };
            if !ok {
                return Err(InvalidSystem(format!(
                    "output `{}`, term `{t}`: a consequent needs finite values, one coefficient per input ({}) and the constant; a function only this system's variables",
                    v.name, n_inputs
                )));
            }
        }
    }
    Ok(())
}

fn check_range(what: &str, name: &str, (min, max): (f64, f64)) -> Result<(), InvalidSystem> {
    // Ranges are informative but for clamping: empty (min == max) and
    // infinite ones are what some tools write, and clamp to them is defined.
    if min <= max {
        Ok(())
    } else {
        Err(InvalidSystem(format!(
            "{what} `{name}`: range [{min}, {max}] needs min <= max (and no NaN)"
        )))
    }
}

fn check_unique<'a>(what: &str, names: impl Iterator<Item = &'a str>) -> Result<(), InvalidSystem> {
    let mut seen: Vec<&str> = Vec::new();
    for n in names {
        if n.is_empty() {
            return Err(InvalidSystem(format!("{what}: an empty name")));
        }
        if seen.contains(&n) {
            return Err(InvalidSystem(format!("{what}: duplicate name `{n}`")));
        }
        seen.push(n);
    }
    Ok(())
}

impl FuzzySystem {
    /// Builds a system, checking every part: ranges with `min <= max`,
    /// shapes ([`Shape::validate`]), consequents finite with one coefficient
    /// per input, names unique per level, rules with one entry per input and
    /// output, at least one premise and conclusion, terms that exist, weights
    /// in `[0, 1]`.
    pub fn new(
        name: &str,
        and: TNorm,
        or: SNorm,
        defuzzifier: Defuzzifier,
        inputs: Vec<Input>,
        outputs: Vec<Output>,
        rules: Vec<SystemRule>,
    ) -> Result<Self, InvalidSystem> {
        let mut sys = Self::checked(name, and, or, defuzzifier, inputs, outputs, rules, false)?;
        sys.mamdani = None;
        sys.output_mamdani.clear();
        Ok(sys)
    }

    /// Builds a Mamdani system: as [`FuzzySystem::new`], but every output
    /// term is a [`Consequent::Set`] (checked as a shape), combined per
    /// `mamdani`.
    pub fn new_mamdani(
        name: &str,
        and: TNorm,
        or: SNorm,
        mamdani: Mamdani,
        inputs: Vec<Input>,
        outputs: Vec<Output>,
        rules: Vec<SystemRule>,
    ) -> Result<Self, InvalidSystem> {
        if mamdani.resolution == Some(0) {
            return Err(InvalidSystem("a resolution must be at least 1".into()));
        }
        let mut sys = Self::checked(
            name,
            and,
            or,
            Defuzzifier::WeightedAverage,
            inputs,
            outputs,
            rules,
            true,
        )?;
        sys.mamdani = Some(mamdani);
        sys.output_mamdani = vec![mamdani; sys.outputs.len()];
        Ok(sys)
    }

    #[allow(clippy::too_many_arguments)]
    fn checked(
        name: &str,
        and: TNorm,
        or: SNorm,
        defuzzifier: Defuzzifier,
        inputs: Vec<Input>,
        outputs: Vec<Output>,
        rules: Vec<SystemRule>,
        sets: bool,
    ) -> Result<Self, InvalidSystem> {
        check_unique(
            "variables",
            inputs
                .iter()
                .map(|v| v.name.as_str())
                .chain(outputs.iter().map(|v| v.name.as_str())),
        )?;
        check_inputs(&inputs)?;
        check_outputs(&outputs, inputs.len(), sets)?;
        for (k, r) in rules.iter().enumerate() {
            check_rule(k + 1, r, &inputs, &outputs)?;
        }
        Ok(Self::compile(
            name,
            and,
            or,
            defuzzifier,
            inputs,
            outputs,
            rules,
        ))
    }

    /// Builds the evaluation data (flat shapes, rule ranges, premise bit
    /// masks) of a checked system.
    fn compile(
        name: &str,
        and: TNorm,
        or: SNorm,
        defuzzifier: Defuzzifier,
        inputs: Vec<Input>,
        outputs: Vec<Output>,
        rules: Vec<SystemRule>,
    ) -> Self {
        let mut mu_offset = Vec::with_capacity(inputs.len());
        let mut shapes = Vec::new();
        for v in &inputs {
            mu_offset.push(shapes.len());
            shapes.extend(v.terms.iter().map(|t| Hot::new(&t.1)));
        }
        let terms = OutputTerms::new(&outputs);
        let flat = FlatRules::new(&rules, &mu_offset, &terms.y_offset, shapes.len());
        let chained = rules.iter().any(|r| !r.output_premises.is_empty());
        let masks = RuleMasks::new(&rules, &mu_offset, shapes.len(), inputs.len());
        let lock_previous = vec![false; outputs.len()];
        FuzzySystem {
            mamdani: None,
            output_mamdani: Vec::new(),
            chained,
            firing_threshold: 0.0,
            y_offset: terms.y_offset,
            words: masks.words,
            pos_masks: masks.pos,
            neg_masks: masks.neg,
            has_negated: masks.has_negated,
            dont_care: masks.dont_care,
            present: masks.present,
            name: name.to_string(),
            and,
            or,
            defuzzifier,
            inputs,
            outputs,
            rules,
            mu_offset,
            shapes,
            hot_rules: flat.hot_rules,
            y_const: terms.y_const,
            has_linear: terms.has_linear,
            has_function: terms.has_function,
            lock_previous,
            flat_premises: flat.premises,
            flat_conclusions: flat.conclusions,
            conclusion_hedges: flat.hedges,
        }
    }

    /// The system's name.
    pub fn name(&self) -> &str {
        &self.name
    }
    /// The T-norm of AND rules.
    pub fn and_norm(&self) -> TNorm {
        self.and
    }
    /// The S-norm of OR rules.
    pub fn or_norm(&self) -> SNorm {
        self.or
    }
    /// Weighted average or weighted sum (23).
    pub fn defuzzifier(&self) -> Defuzzifier {
        self.defuzzifier
    }
    /// The inputs in order.
    pub fn inputs(&self) -> &[Input] {
        &self.inputs
    }
    /// The outputs in order.
    pub fn outputs(&self) -> &[Output] {
        &self.outputs
    }
    /// The rules in order.
    pub fn rules(&self) -> &[SystemRule] {
        &self.rules
    }

    /// Scratch storage sized for this system (allocate once, reuse).
    pub fn workspace(&self) -> Workspace {
        Workspace {
            x: vec![0.0; self.inputs.len()],
            mu: vec![0.0; self.mu_len()],
            y: vec![0.0; self.n_consequents()],
            num: vec![0.0; self.outputs.len()],
            den: vec![0.0; self.outputs.len()],
            active: vec![0; self.words],
            acc: vec![0; self.words],
            term_degree: vec![0.0; self.n_consequents()],
            fired: Vec::with_capacity(self.flat_conclusions.len()),
            list: Vec::with_capacity(self.list_capacity()),
            scratch: Scratch::new(
                self.output_mamdani
                    .iter()
                    .map(Mamdani::samples)
                    .max()
                    .unwrap_or(0),
                self.list_capacity(),
            ),
            values: vec![f64::NAN; self.outputs.len()],
        }
    }

    /// Input term degrees, then (chained systems) output term activations.
    fn mu_len(&self) -> usize {
        self.shapes.len()
            + if self.chained {
                self.n_consequents()
            } else {
                0
            }
    }

    /// Most activated terms one Mamdani output can have at once.
    fn list_capacity(&self) -> usize {
        if self.mamdani.is_none() {
            0
        } else {
            self.n_consequents().max(self.flat_conclusions.len())
        }
    }

    /// The Mamdani settings, `None` for a Takagi-Sugeno system (each
    /// output's own integral and resolution: [`FuzzySystem::output_mamdani`]).
    pub fn mamdani(&self) -> Option<&Mamdani> {
        self.mamdani.as_ref()
    }

    /// Output `o`'s Mamdani settings (the system's, with the output's own
    /// integral and resolution); `None` for Takagi-Sugeno or no such output.
    pub fn output_mamdani(&self, o: usize) -> Option<&Mamdani> {
        self.output_mamdani.get(o)
    }

    /// The same Mamdani system with output `o` defuzzified by `integral` at
    /// `resolution` (fuzzylite gives each output its own defuzzifier).
    /// Make the [`Workspace`] after this call.
    pub fn with_output_integral(
        mut self,
        o: usize,
        integral: Integral,
        resolution: Option<usize>,
    ) -> Result<Self, InvalidSystem> {
        if resolution == Some(0) {
            return Err(InvalidSystem("a resolution must be at least 1".into()));
        }
        let Some(m) = self.output_mamdani.get_mut(o) else {
            return Err(InvalidSystem(format!(
                "output {o}: no such output of a Mamdani system"
            )));
        };
        m.integral = integral;
        m.resolution = resolution;
        Ok(self)
    }

    /// The smallest strength with which a rule fires (default 0: any
    /// positive strength). fuzzylite's C++ engine (6 and 7) fires a rule
    /// only when its strength is at least 1e-6 (`Op::isGt(w, 0)` at its
    /// tolerance); pyfuzzylite 8 fires at any positive strength. The FLL
    /// reader, and the `.fis` reader for files fuzzylite wrote, set 1e-6.
    pub fn with_firing_threshold(mut self, threshold: f64) -> Result<Self, InvalidSystem> {
        if !(threshold.is_finite() && (0.0..=1.0).contains(&threshold)) {
            return Err(InvalidSystem(format!(
                "the firing threshold {threshold} must be in [0, 1]"
            )));
        }
        self.firing_threshold = threshold;
        Ok(self)
    }

    /// The smallest strength with which a rule fires.
    pub fn firing_threshold(&self) -> f64 {
        self.firing_threshold
    }

    /// The same system with output `o` keeping its previous value when an
    /// evaluation gives it none (NaN: no rule fired), before its default
    /// (fuzzylite's `lock-previous: true`). The previous value lives in the
    /// [`Workspace`], so evaluations through one workspace are a sequence.
    pub fn with_lock_previous(mut self, o: usize, lock: bool) -> Result<Self, InvalidSystem> {
        let Some(slot) = self.lock_previous.get_mut(o) else {
            return Err(InvalidSystem(format!("output {o}: no such output")));
        };
        *slot = lock;
        Ok(self)
    }

    /// Whether output `o` keeps its previous value ([`Self::with_lock_previous`]).
    pub fn lock_previous(&self, o: usize) -> bool {
        self.lock_previous.get(o) == Some(&true)
    }

    /// Whether some output term is a [`Consequent::Function`].
    pub fn has_function(&self) -> bool {
        self.has_function
    }

    /// The same Mamdani system sampled at `resolution` midpoints (`None`:
    /// exact where possible); a Takagi-Sugeno system is returned unchanged.
    /// Make the [`Workspace`] after this call.
    pub fn with_resolution(mut self, resolution: Option<usize>) -> Result<Self, InvalidSystem> {
        if resolution == Some(0) {
            return Err(InvalidSystem("a resolution must be at least 1".into()));
        }
        if let Some(m) = &mut self.mamdani {
            m.resolution = resolution;
        }
        for m in &mut self.output_mamdani {
            m.resolution = resolution;
        }
        Ok(self)
    }

    fn n_consequents(&self) -> usize {
        self.outputs.iter().map(|o| o.terms.len()).sum()
    }

    /// Evaluates the system into `outputs` (one per output).
    ///
    /// Each input is checked (NaN is an error) and treated per its
    /// [`RangePolicy`]; every term's degree is computed once; rule `l` fires
    /// with `w_l = weight_l * T(mu...)` (AND, the system's T-norm, (24)) or
    /// `S(mu...)` (OR), a negated premise contributing `1 - mu`; each output is
    /// `sum(w y) / sum(w)` or `sum(w y)` (23) over the rules concluding on it,
    /// clamped to its range if it says so, or its default (possibly NaN) when
    /// their total strength is zero. Allocates nothing; on error `outputs` is
    /// unchanged.
    pub fn evaluate(
        &self,
        inputs: &[f64],
        outputs: &mut [f64],
        ws: &mut Workspace,
    ) -> Result<(), EvalError> {
        if inputs.len() != self.inputs.len() {
            return Err(EvalError::InputCount {
                expected: self.inputs.len(),
                got: inputs.len(),
            });
        }
        if outputs.len() != self.outputs.len() {
            return Err(EvalError::OutputCount {
                expected: self.outputs.len(),
                got: outputs.len(),
            });
        }
        if ws.x.len() != self.inputs.len()
            || ws.mu.len() != self.mu_len()
            || ws.y.len() != self.n_consequents()
            || ws.num.len() != self.outputs.len()
            || ws.den.len() != self.outputs.len()
            || ws.active.len() != self.words
            || ws.acc.len() != self.words
            || ws.term_degree.len() != self.n_consequents()
            || ws.values.len() != self.outputs.len()
            || ws.list.capacity() < self.list_capacity()
        {
            return Err(EvalError::Workspace);
        }
        for (i, ((var, &raw), x)) in self
            .inputs
            .iter()
            .zip(inputs)
            .zip(ws.x.iter_mut())
            .enumerate()
        {
            *x = accept(i, var, raw)?;
        }
        self.degrees(ws);
        if let Some(chain) = ws.mu.get_mut(self.shapes.len()..) {
            chain.iter_mut().for_each(|v| *v = 0.0);
        }
        if self.mamdani.is_some() {
            self.infer_mamdani(outputs, ws);
            return Ok(());
        }
        if self.has_linear {
            self.consequents(ws);
        }
        if self.has_function {
            ws.term_degree.iter_mut().for_each(|v| *v = 0.0);
        }
        self.fire(ws);
        self.takagi_sugeno_outputs(outputs, ws);
        Ok(())
    }

    /// Each Takagi-Sugeno output from its sums, in order (a function term
    /// reads the outputs before it from this evaluation).
    fn takagi_sugeno_outputs(&self, outputs: &mut [f64], ws: &mut Workspace) {
        for (o, (out, var)) in outputs.iter_mut().zip(&self.outputs).enumerate() {
            let (mut n, d) = (
                ws.num.get(o).copied().unwrap_or(0.0),
                ws.den.get(o).copied().unwrap_or(0.0),
            );
            if self.has_function {
                n += self.function_terms(o, ws);
            }
            let v = if d > 0.0 {
                let v = match self.defuzzifier {
                    Defuzzifier::WeightedAverage => n / d,
                    Defuzzifier::WeightedSum => n,
                };
                if var.clamp {
                    v.clamp(var.range.0, var.range.1)
                } else {
                    v
                }
            } else {
                f64::NAN
            };
            *out = self.settle(o, var, v, &mut ws.values);
        }
    }

    /// Output `o`'s function terms: each strength sum times the function at
    /// the inputs and the output values so far (earlier outputs: this
    /// evaluation's; the others: the previous one's, as in fuzzylite).
    fn function_terms(&self, o: usize, ws: &Workspace) -> f64 {
        let start = self.y_offset.get(o).copied().unwrap_or(0);
        let terms = self.outputs.get(o).map_or(&[][..], |v| &v.terms[..]);
        let mut sum = 0.0;
        for (t, (_, c)) in terms.iter().enumerate() {
            let w = ws.term_degree.get(start + t).copied().unwrap_or(0.0);
            if let (Consequent::Function(_, p), true) = (c, w > 0.0) {
                sum += w * p.eval(&ws.x, &ws.values);
            }
        }
        sum
    }

    /// Output `o`'s value from its defuzzified `v`: NaN (nothing fired, or
    /// no value) takes the previous value under `lock-previous`, then the
    /// default; kept in `values` for the next evaluation.
    #[inline]
    fn settle(&self, o: usize, var: &Output, v: f64, values: &mut [f64]) -> f64 {
        let mut v = v;
        if v.is_nan() && self.lock_previous.get(o) == Some(&true) {
            v = values.get(o).copied().unwrap_or(f64::NAN);
        }
        if v.is_nan() {
            v = var.default;
        }
        if let Some(slot) = values.get_mut(o) {
            *slot = v;
        }
        v
    }

    /// Every term's degree, and the candidate rules: the AND over inputs of
    /// (rules not constraining the input | rules whose premise on it is
    /// non-zero), without a branch on the degrees.
    fn degrees(&self, ws: &mut Workspace) {
        let words = self.words;
        ws.active.copy_from_slice(&self.present);
        for (i, &x) in ws.x.iter().enumerate() {
            let start = self.mu_offset.get(i).copied().unwrap_or(0);
            let end = self
                .mu_offset
                .get(i + 1)
                .copied()
                .unwrap_or(self.shapes.len());
            if let Some(dc) = self.dont_care.get(i * words..(i + 1) * words) {
                ws.acc.copy_from_slice(dc);
            }
            let shapes = self.shapes.get(start..end).unwrap_or(&[]);
            let pos = self
                .pos_masks
                .get(start * words..end * words)
                .unwrap_or(&[]);
            let neg = self
                .neg_masks
                .get(start * words..end * words)
                .unwrap_or(&[]);
            let mu = ws.mu.get_mut(start..end).unwrap_or(&mut []);
            for (((shape, m), pos_k), neg_k) in shapes
                .iter()
                .zip(mu.iter_mut())
                .zip(pos.chunks_exact(words))
                .zip(neg.chunks_exact(words))
            {
                let degree = shape.degree(x);
                *m = degree;
                let on = 0u64.wrapping_sub(u64::from(degree > 0.0));
                for (a, p) in ws.acc.iter_mut().zip(pos_k) {
                    *a |= p & on;
                }
                if self.has_negated {
                    let off = 0u64.wrapping_sub(u64::from(degree < 1.0));
                    for (a, n) in ws.acc.iter_mut().zip(neg_k) {
                        *a |= n & off;
                    }
                }
            }
            for (a, c) in ws.active.iter_mut().zip(&ws.acc) {
                *a &= c;
            }
        }
    }

    fn consequents(&self, ws: &mut Workspace) {
        let mut k = 0;
        for var in &self.outputs {
            for (_, c) in &var.terms {
                let v = match c {
                    Consequent::Constant(v) => *v,
                    Consequent::Linear(cs, c0) => {
                        cs.iter().zip(&ws.x).fold(*c0, |acc, (a, x)| acc + a * x)
                    }
                    Consequent::Set(_) | Consequent::Function(..) => 0.0,
                };
                if let Some(slot) = ws.y.get_mut(k) {
                    *slot = v;
                }
                k += 1;
            }
        }
    }

    fn fire(&self, ws: &mut Workspace) {
        ws.num.iter_mut().for_each(|v| *v = 0.0);
        ws.den.iter_mut().for_each(|v| *v = 0.0);
        let y = if self.has_linear {
            &ws.y
        } else {
            &self.y_const
        };
        for_each_set_bit(&ws.active, |r| {
            let sums = (
                ws.num.as_mut_slice(),
                ws.den.as_mut_slice(),
                ws.term_degree.as_mut_slice(),
            );
            self.fire_rule(r, &mut ws.mu, y, sums);
        });
    }

    /// A fired conclusion on output term `k` (flat) with strength `w`
    /// raises that term's activation seen by later output premises.
    #[inline]
    fn chain(&self, mu: &mut [f64], o: usize, k: usize, w: f64) {
        let agg = self
            .output_mamdani
            .get(o)
            .map_or(SNorm::UnboundedSum, |m| m.aggregation);
        if let Some(a) = mu.get_mut(self.shapes.len() + k) {
            *a = agg.apply(*a, w);
        }
    }

    /// Whether strength `w` fires a rule (positive, at least the threshold).
    #[inline(always)]
    fn fires(&self, w: f64) -> bool {
        w > 0.0 && w >= self.firing_threshold
    }

    /// Mamdani: the fired rules' strengths per conclusion, then each
    /// output's activated terms defuzzified (NaN: the output's default).
    fn infer_mamdani(&self, outputs: &mut [f64], ws: &mut Workspace) {
        ws.term_degree.iter_mut().for_each(|v| *v = 0.0);
        ws.fired.clear();
        for_each_set_bit(&ws.active, |r| {
            self.conclude(r, &mut ws.mu, |o, k, w| {
                if self.merges(o) {
                    if let Some(d) = ws.term_degree.get_mut(k) {
                        *d = d.max(w);
                    }
                } else if ws.fired.len() < ws.fired.capacity() {
                    ws.fired.push((k, w));
                }
            });
        });
        for (o, (out, var)) in outputs.iter_mut().zip(&self.outputs).enumerate() {
            let Some(m) = self.output_mamdani.get(o) else {
                continue;
            };
            self.activated(o, var, ws);
            let v = mamdani::defuzzify(m, &ws.list, var.range, &mut ws.scratch);
            let v = if var.clamp && !v.is_nan() {
                v.clamp(var.range.0, var.range.1)
            } else {
                v
            };
            *out = self.settle(o, var, v, &mut ws.values);
        }
    }

    /// Mamdani output `o`'s activated terms into `ws.list`: each term at its
    /// maximum strength when the output aggregates by maximum, else every
    /// fired conclusion on it in firing order.
    #[inline]
    fn activated(&self, o: usize, var: &Output, ws: &mut Workspace) {
        let start = self.y_offset.get(o).copied().unwrap_or(0);
        let end = start + var.terms.len();
        ws.list.clear();
        if self.merges(o) {
            for (t, (_, c)) in var.terms.iter().enumerate() {
                let degree = ws.term_degree.get(start + t).copied().unwrap_or(0.0);
                if let (Consequent::Set(shape), true) = (c, degree > 0.0) {
                    ws.list.push(Activated {
                        shape: *shape,
                        degree,
                    });
                }
            }
            return;
        }
        let shape_of = |k: usize| match var.terms.get(k.wrapping_sub(start)) {
            Some((_, Consequent::Set(s))) => Some(*s),
            _ => None,
        };
        for &(k, degree) in ws.fired.iter().filter(|(k, _)| (start..end).contains(k)) {
            if let (Some(shape), true) = (shape_of(k), ws.list.len() < ws.list.capacity()) {
                ws.list.push(Activated { shape, degree });
            }
        }
    }

    /// Fires rule `r` on the degrees `mu`: `each(output, flat term, strength)`
    /// for every conclusion, the strength through the conclusion's hedges
    /// and, in a chained system, into `mu` for later output premises.
    /// Nothing when the rule does not fire.
    #[inline(always)]
    fn conclude(&self, r: usize, mu: &mut [f64], mut each: impl FnMut(usize, usize, f64)) {
        let Some(rule) = self.hot_rules.get(r) else {
            return;
        };
        let mut w = rule.weight * self.strength(rule, mu);
        if !self.fires(w) {
            return;
        }
        for (c, &(o, k)) in self
            .flat_conclusions
            .get(rule.conclusions.clone())
            .unwrap_or(&[])
            .iter()
            .enumerate()
        {
            if rule.hedged {
                w = self.hedged(rule, c, w);
            }
            if self.chained {
                self.chain(mu, o, k, w);
            }
            each(o, k, w);
        }
    }

    /// Whether output `o` aggregates by maximum (kept per term, not listed).
    #[inline]
    fn merges(&self, o: usize) -> bool {
        self.output_mamdani
            .get(o)
            .is_some_and(|m| m.aggregation == SNorm::Maximum)
    }

    /// A rule's firing strength: its premises by the T-norm (AND) or
    /// S-norm (OR), a negated premise contributing `1 - mu`.
    #[inline]
    fn strength(&self, rule: &HotRule, mu: &[f64]) -> f64 {
        let premises = self
            .flat_premises
            .get(rule.premises.clone())
            .unwrap_or(&[])
            .iter()
            .map(|&(k, neg, hedges)| {
                let m = mu.get(k).copied().unwrap_or(0.0);
                let m = if hedges.is_empty() {
                    m
                } else {
                    hedges.apply(m)
                };
                if neg { 1.0 - m } else { m }
            });
        // The two MATLAB norms without the generic dispatch per premise.
        match (rule.or, self.and) {
            (false, TNorm::Product) => premises.fold(1.0, |acc, m| acc * m),
            (false, TNorm::Minimum) => premises.fold(1.0, f64::min),
            (false, t) => premises.fold(1.0, |acc, m| t.apply(acc, m)),
            (true, _) => premises.fold(0.0, |acc, m| self.or.apply(acc, m)),
        }
    }

    /// `w` through the hedges of conclusion `c` (0-based in the rule).
    #[cold]
    fn hedged(&self, rule: &HotRule, c: usize, w: f64) -> f64 {
        self.conclusion_hedges
            .get(rule.conclusions.start + c)
            .map_or(w, |h| if h.is_empty() { w } else { h.apply(w) })
    }

    #[inline]
    fn fire_rule(&self, r: usize, mu: &mut [f64], y: &[f64], sums: Sums<'_>) {
        let (num, den, per_term) = sums;
        self.conclude(r, mu, |o, k, w| {
            let y = y.get(k).copied().unwrap_or(0.0);
            if let (Some(n), Some(d)) = (num.get_mut(o), den.get_mut(o)) {
                *n += w * y;
                *d += w;
            }
            if self.has_function
                && let Some(t) = per_term.get_mut(k)
            {
                *t += w;
            }
        });
    }
}

/// The outputs' terms in one flat list: each output's first index in it,
/// the constant consequents' values (0 for the other kinds), and whether
/// any term is linear or a function.
struct OutputTerms {
    y_offset: Vec<usize>,
    y_const: Vec<f64>,
    has_linear: bool,
    has_function: bool,
}

impl OutputTerms {
    fn new(outputs: &[Output]) -> Self {
        let mut y_offset = Vec::with_capacity(outputs.len());
        let mut n_y = 0;
        for v in outputs {
            y_offset.push(n_y);
            n_y += v.terms.len();
        }
        let terms = || outputs.iter().flat_map(|v| v.terms.iter().map(|(_, c)| c));
        OutputTerms {
            y_offset,
            y_const: terms()
                .map(|c| match c {
                    Consequent::Constant(k) => *k,
                    Consequent::Linear(..) | Consequent::Set(_) | Consequent::Function(..) => 0.0,
                })
                .collect(),
            has_linear: terms().any(|c| matches!(c, Consequent::Linear(..))),
            has_function: terms().any(|c| matches!(c, Consequent::Function(..))),
        }
    }
}

/// `each` on the index of every set bit of `words` (bit `b` of word `i` is
/// `64 i + b`), lowest first.
#[inline(always)]
fn for_each_set_bit(words: &[u64], mut each: impl FnMut(usize)) {
    for (i, &word) in words.iter().enumerate() {
        let mut bits = word;
        while bits != 0 {
            each(i * 64 + bits.trailing_zeros() as usize);
            bits &= bits - 1;
        }
    }
}

/// Per output: the weighted sum and the strength sum; per output term, its
/// strength sum (function terms).
type Sums<'a> = (&'a mut [f64], &'a mut [f64], &'a mut [f64]);

/// A rule's evaluation data.
#[derive(Clone, Debug)]
struct HotRule {
    premises: core::ops::Range<usize>,
    conclusions: core::ops::Range<usize>,
    weight: f64,
    or: bool,
    /// Some conclusion carries hedges (`FlatRules::hedges`).
    hedged: bool,
}

/// The rules as ranges into flat lists of premises (shape index, negated)
/// and conclusions (output, output-term index).
struct FlatRules {
    hot_rules: Vec<HotRule>,
    premises: Vec<(usize, bool, Hedges)>,
    conclusions: Vec<(usize, usize)>,
    /// The hedges of each entry of `conclusions`.
    hedges: Vec<Hedges>,
}

impl FlatRules {
    /// Flattens `rules` (`mu_offset`, `y_offset`: each input's first shape and
    /// each output's first term in the flat lists).
    /// Output premises index `n_shapes + ` the output term's flat index.
    fn new(rules: &[SystemRule], mu_offset: &[usize], y_offset: &[usize], n_shapes: usize) -> Self {
        let mut hot_rules = Vec::with_capacity(rules.len());
        let mut flat_premises = Vec::new();
        let mut flat_conclusions = Vec::new();
        let mut hedges = Vec::new();
        for r in rules {
            let (p0, c0) = (flat_premises.len(), flat_conclusions.len());
            for (i, p) in r.premises.iter().enumerate() {
                if let (Some(p), Some(off)) = (p, mu_offset.get(i)) {
                    flat_premises.push((off + p.term, p.negated, p.hedges));
                }
            }
            for (o, p) in &r.output_premises {
                if let Some(off) = y_offset.get(*o) {
                    flat_premises.push((n_shapes + off + p.term, p.negated, p.hedges));
                }
            }
            for (o, c) in r.conclusions.iter().enumerate() {
                if let (Some(t), Some(off)) = (c, y_offset.get(o)) {
                    flat_conclusions.push((o, off + t));
                    hedges.push(r.conclusion_hedges.get(o).copied().unwrap_or_default());
                }
            }
            hot_rules.push(HotRule {
                premises: p0..flat_premises.len(),
                conclusions: c0..flat_conclusions.len(),
                weight: r.weight,
                or: r.connective == Connective::Or,
                hedged: r.conclusion_hedges.iter().any(|h| !h.is_empty()),
            });
        }
        FlatRules {
            hot_rules,
            premises: flat_premises,
            conclusions: flat_conclusions,
            hedges,
        }
    }
}

/// Per shape and per input, which rules (one bit each, `words` 64-bit words)
/// need the shape, its negation, or do not care about the input (OR rules
/// and absent premises); `present` marks the existing rules.
struct RuleMasks {
    words: usize,
    pos: Vec<u64>,
    neg: Vec<u64>,
    has_negated: bool,
    dont_care: Vec<u64>,
    present: Vec<u64>,
}

impl RuleMasks {
    /// The masks of `rules` over `n_shapes` shapes and `n_inputs` inputs.
    fn new(rules: &[SystemRule], mu_offset: &[usize], n_shapes: usize, n_inputs: usize) -> Self {
        let words = rules.len().div_ceil(64).max(1);
        let mut pos_masks = vec![0u64; n_shapes * words];
        let mut neg_masks = vec![0u64; n_shapes * words];
        let mut dont_care = vec![0u64; n_inputs * words];
        let mut present = vec![0u64; words];
        for (r, rule) in rules.iter().enumerate() {
            let (w, bit) = (r / 64, 1u64 << (r % 64));
            present[w] |= bit;
            for (i, p) in rule.premises.iter().enumerate() {
                match (rule.connective, p) {
                    // `any` holds whatever the degree: no constraint.
                    (Connective::And, Some(p)) if !p.hedges.has_any() => {
                        let k = mu_offset[i] + p.term;
                        let masks = if p.negated {
                            &mut neg_masks
                        } else {
                            &mut pos_masks
                        };
                        masks[k * words + w] |= bit;
                    }
                    _ => dont_care[i * words + w] |= bit,
                }
            }
        }
        let has_negated = neg_masks.iter().any(|&m| m != 0);
        RuleMasks {
            words,
            pos: pos_masks,
            neg: neg_masks,
            has_negated,
            dont_care,
            present,
        }
    }
}

fn accept(i: usize, var: &Input, raw: f64) -> Result<f64, EvalError> {
    if raw.is_nan() {
        return Err(EvalError::NotANumber { input: i });
    }
    let (min, max) = var.range;
    let out = EvalError::OutOfRange {
        input: i,
        value: raw,
    };
    match var.policy {
        RangePolicy::Clamp => Ok(raw.clamp(min, max)),
        RangePolicy::Refuse if raw < min || raw > max => Err(out),
        RangePolicy::Extend if raw.is_infinite() => Err(out),
        RangePolicy::Refuse | RangePolicy::Extend => Ok(raw),
    }
}

fn check_rule(
    number: usize,
    r: &SystemRule,
    inputs: &[Input],
    outputs: &[Output],
) -> Result<(), InvalidSystem> {
    let bad = |m: &str| Err(InvalidSystem(format!("rule {number}: {m}")));
    if r.premises.len() != inputs.len() {
        return bad("the premise must list one entry per input");
    }
    if r.conclusions.len() != outputs.len() {
        return bad("the conclusion must list one entry per output");
    }
    if r.premises.iter().all(Option::is_none) && r.output_premises.is_empty() {
        return bad("a rule needs at least one premise");
    }
    if r.conclusions.iter().all(Option::is_none) {
        return bad("a rule needs at least one conclusion");
    }
    if !(r.conclusion_hedges.is_empty() || r.conclusion_hedges.len() == outputs.len()) {
        return bad("the conclusions' hedges must list one entry per output, or none");
    }
    if !(r.weight.is_finite() && (0.0..=1.0).contains(&r.weight)) {
        return bad("the weight must be in [0, 1]");
    }
    for (p, v) in r.premises.iter().zip(inputs) {
        if let Some(p) = p
            && p.term >= v.terms.len()
        {
            return bad(&format!("input `{}` has no term {}", v.name, p.term + 1));
        }
    }
    for (o, p) in &r.output_premises {
        match outputs.get(*o) {
            None => return bad(&format!("a premise names output {o}, which does not exist")),
            Some(v) if p.term >= v.terms.len() => {
                return bad(&format!("output `{}` has no term {}", v.name, p.term + 1));
            }
            Some(_) => {}
        }
    }
    for (c, v) in r.conclusions.iter().zip(outputs) {
        if let Some(t) = c
            && *t >= v.terms.len()
        {
            return bad(&format!("output `{}` has no term {}", v.name, t + 1));
        }
    }
    Ok(())
}
