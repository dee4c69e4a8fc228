//! fuzzylite FLL export (feature `std`).

use std::fmt::Write as _;

use crate::engine::{Conjunction, Defuzzifier, Engine, OutOfRange};
use crate::fis::{finite_membership, num};
use crate::membership::{Membership, OutputTerm};

/// The system as fuzzylite's FLL text (fuzzylite 6 / 7).
///
/// Open shoulders are written with finite corners one range-width beyond the
/// range, which gives the same degrees on the whole range. Inputs that clamp
/// are exported with `lock-range: true` (fuzzylite clamps them the same way);
/// inputs that refuse out-of-range values have no FLL equivalent and are
/// exported with `lock-range: false`. Numbers are printed in the shortest form
/// that reads back to the same `f64`.
pub fn to_fll<
    const NI: usize,
    const NO: usize,
    const NT: usize,
    const NR: usize,
    const NW: usize,
>(
    engine: &Engine<NI, NO, NT, NR, NW>,
) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "Engine: {}", engine.name());
    write_inputs(&mut s, engine);
    write_outputs(&mut s, engine);
    write_rules(&mut s, engine);
    s
}

/// A membership as an FLL term's type and parameters.
fn fll_membership(m: &Membership) -> String {
    match *m {
        Membership::Trapezoid { a, b, c, d } => {
            format!("Trapezoid {} {} {} {}", num(a), num(b), num(c), num(d))
        }
        Membership::Triangle { a, b, c } => {
            format!("Triangle {} {} {}", num(a), num(b), num(c))
        }
        Membership::Gaussian { mean, sigma } => {
            format!("Gaussian {} {}", num(mean), num(sigma))
        }
        Membership::Bell {
            center,
            width,
            slope,
        } => {
            format!("Bell {} {} {}", num(center), num(width), num(slope))
        }
    }
}

/// The `InputVariable:` blocks (open shoulders made finite).
fn write_inputs<
    const NI: usize,
    const NO: usize,
    const NT: usize,
    const NR: usize,
    const NW: usize,
>(
    s: &mut String,
    engine: &Engine<NI, NO, NT, NR, NW>,
) {
    for var in engine.inputs() {
        let (min, max) = var.range();
        let _ = writeln!(s, "InputVariable: {}", var.name());
        let _ = writeln!(s, "  enabled: true");
        let _ = writeln!(s, "  range: {} {}", num(min), num(max));
        let _ = writeln!(
            s,
            "  lock-range: {}",
            var.out_of_range() == OutOfRange::Clamp
        );
        for (name, m) in var.terms() {
            let m = finite_membership(m, min, max);
            let _ = writeln!(s, "  term: {name} {}", fll_membership(&m));
        }
    }
}

/// The `OutputVariable:` blocks (`Constant` / `Linear` terms).
fn write_outputs<
    const NI: usize,
    const NO: usize,
    const NT: usize,
    const NR: usize,
    const NW: usize,
>(
    s: &mut String,
    engine: &Engine<NI, NO, NT, NR, NW>,
) {
    let defuzzifier = match engine.defuzzifier() {
        Defuzzifier::WeightedAverage => "WeightedAverage",
        Defuzzifier::WeightedSum => "WeightedSum",
    };
    let n_inputs = engine.inputs().len();
    for var in engine.outputs() {
        let (min, max) = var.range();
        let _ = writeln!(s, "OutputVariable: {}", var.name());
        let _ = writeln!(s, "  enabled: true");
        let _ = writeln!(s, "  range: {} {}", num(min), num(max));
        let _ = writeln!(s, "  lock-range: false");
        let _ = writeln!(s, "  aggregation: none");
        let _ = writeln!(s, "  defuzzifier: {defuzzifier}");
        let _ = writeln!(s, "  default: {}", num(var.default_value()));
        let _ = writeln!(s, "  lock-previous: false");
        for (name, t) in var.terms() {
            match t {
                OutputTerm::Constant(v) => {
                    let _ = writeln!(s, "  term: {name} Constant {}", num(*v));
                }
                OutputTerm::Linear {
                    coefficients,
                    constant,
                } => {
                    let mut line = format!("  term: {name} Linear");
                    for c in coefficients.iter().take(n_inputs) {
                        let _ = write!(line, " {}", num(*c));
                    }
                    let _ = writeln!(s, "{line} {}", num(*constant));
                }
            }
        }
    }
}

/// The `RuleBlock:` (the conjunction, then one `rule:` line per rule with
/// its weight when not 1).
fn write_rules<
    const NI: usize,
    const NO: usize,
    const NT: usize,
    const NR: usize,
    const NW: usize,
>(
    s: &mut String,
    engine: &Engine<NI, NO, NT, NR, NW>,
) {
    let _ = writeln!(s, "RuleBlock: rules");
    let _ = writeln!(s, "  enabled: true");
    let conjunction = match engine.conjunction() {
        Conjunction::Product => "AlgebraicProduct",
        Conjunction::Minimum => "Minimum",
    };
    let _ = writeln!(s, "  conjunction: {conjunction}");
    let _ = writeln!(s, "  disjunction: none");
    let _ = writeln!(s, "  implication: none");
    let _ = writeln!(s, "  activation: General");
    for rule in engine.rules() {
        let premise: Vec<String> = engine
            .inputs()
            .iter()
            .enumerate()
            .filter_map(|(i, var)| {
                let t = rule.antecedent(i)?;
                let (name, _) = var.terms().nth(t)?;
                Some(format!("{} is {}", var.name(), name))
            })
            .collect();
        let conclusion: Vec<String> = engine
            .outputs()
            .iter()
            .enumerate()
            .filter_map(|(o, var)| {
                let t = rule.consequent(o)?;
                let (name, _) = var.terms().nth(t)?;
                Some(format!("{} is {}", var.name(), name))
            })
            .collect();
        let mut line = format!(
            "  rule: if {} then {}",
            premise.join(" and "),
            conclusion.join(" and ")
        );
        if rule.weight() != 1.0 {
            let _ = write!(line, " with {}", num(rule.weight()));
        }
        let _ = writeln!(s, "{line}");
    }
}
