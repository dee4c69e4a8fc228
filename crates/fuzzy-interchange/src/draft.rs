//! A system being assembled from a TOML file: inputs, outputs and rules
//! added one at a time, each checked as it comes (names, ranges, shapes,
//! consequents, rules), then built into a [`FuzzySystem`].

use std::fmt;

use fuzzy::{
    Consequent, Defuzzifier, FuzzySystem, Input, InvalidSystem, Output, RangePolicy, SNorm, Shape,
    SystemRule, TNorm,
};

/// Longest name of a system, variable or term, in bytes.
pub const MAX_NAME_LEN: usize = 32;

/// Why a part refused by [`Draft`].
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum DraftError {
    /// Not an identifier `[A-Za-z_][A-Za-z0-9_]*` of at most 32 bytes.
    InvalidName(&'static str),
    /// Two variables, or two terms of one variable, share this name.
    DuplicateName(String),
    /// The variable's range is not finite with `min < max`.
    InvalidRange(String),
    /// The output's default is not finite.
    InvalidDefault(String),
    /// `input `{variable}`, term `{term}``: why.
    InvalidMembership {
        variable: String,
        term: String,
        reason: &'static str,
    },
    /// An output term with a non-finite parameter.
    InvalidOutputTerm { variable: String, term: String },
    /// A malformed rule (1-based number).
    InvalidRule {
        rule_number: usize,
        reason: &'static str,
    },
}

impl fmt::Display for DraftError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DraftError::InvalidName(why) => write!(f, "invalid name: {why}"),
            DraftError::DuplicateName(n) => write!(f, "duplicate name `{n}`"),
            DraftError::InvalidRange(v) => {
                write!(f, "variable `{v}`: range must be finite with min < max")
            }
            DraftError::InvalidDefault(v) => {
                write!(f, "output `{v}`: the default value must be finite")
            }
            DraftError::InvalidMembership {
                variable,
                term,
                reason,
            } => write!(f, "input `{variable}`, term `{term}`: {reason}"),
            DraftError::InvalidOutputTerm { variable, term } => {
                write!(
                    f,
                    "output `{variable}`, term `{term}`: parameters must be finite"
                )
            }
            DraftError::InvalidRule {
                rule_number,
                reason,
            } => write!(f, "rule {rule_number}: {reason}"),
        }
    }
}

/// Checks an identifier `[A-Za-z_][A-Za-z0-9_]*` of at most [`MAX_NAME_LEN`] bytes.
pub(crate) fn check_name(s: &str) -> Result<(), DraftError> {
    let b = s.as_bytes();
    let Some(first) = b.first() else {
        return Err(DraftError::InvalidName("a name must not be empty"));
    };
    if b.len() > MAX_NAME_LEN {
        return Err(DraftError::InvalidName(
            "a name must be at most 32 bytes long",
        ));
    }
    if !(first.is_ascii_alphabetic() || *first == b'_')
        || !b.iter().all(|c| c.is_ascii_alphanumeric() || *c == b'_')
    {
        return Err(DraftError::InvalidName(
            "a name must match [A-Za-z_][A-Za-z0-9_]* (letters, digits, underscore; no leading digit)",
        ));
    }
    Ok(())
}

/// The index of term `name` in `terms`.
pub(crate) fn term_index<T>(terms: &[(String, T)], name: &str) -> Option<usize> {
    terms.iter().position(|(n, _)| n == name)
}

/// The system so far.
pub(crate) struct Draft {
    name: String,
    and: TNorm,
    defuzzifier: Defuzzifier,
    inputs: Vec<Input>,
    outputs: Vec<Output>,
    rules: Vec<SystemRule>,
}

impl Draft {
    /// An empty system named `name`.
    pub(crate) fn new(
        name: &str,
        and: TNorm,
        defuzzifier: Defuzzifier,
    ) -> Result<Self, DraftError> {
        check_name(name)?;
        Ok(Draft {
            name: name.to_string(),
            and,
            defuzzifier,
            inputs: Vec::new(),
            outputs: Vec::new(),
            rules: Vec::new(),
        })
    }

    pub(crate) fn inputs(&self) -> &[Input] {
        &self.inputs
    }

    pub(crate) fn outputs(&self) -> &[Output] {
        &self.outputs
    }

    pub(crate) fn input_index(&self, name: &str) -> Option<usize> {
        self.inputs.iter().position(|v| v.name == name)
    }

    pub(crate) fn output_index(&self, name: &str) -> Option<usize> {
        self.outputs.iter().position(|v| v.name == name)
    }

    fn new_variable(&self, name: &str, min: f64, max: f64) -> Result<(), DraftError> {
        check_name(name)?;
        if self.input_index(name).is_some() || self.output_index(name).is_some() {
            return Err(DraftError::DuplicateName(name.to_string()));
        }
        if !(min.is_finite() && max.is_finite() && min < max) {
            return Err(DraftError::InvalidRange(name.to_string()));
        }
        Ok(())
    }

    /// Adds an input; returns its index.
    pub(crate) fn add_input(
        &mut self,
        name: &str,
        min: f64,
        max: f64,
        policy: RangePolicy,
    ) -> Result<usize, DraftError> {
        self.new_variable(name, min, max)?;
        self.inputs.push(Input {
            name: name.to_string(),
            range: (min, max),
            policy,
            terms: Vec::new(),
        });
        Ok(self.inputs.len() - 1)
    }

    /// Adds a term to input `input` (an index [`Draft::add_input`] returned).
    pub(crate) fn add_input_term(
        &mut self,
        input: usize,
        name: &str,
        shape: Shape,
    ) -> Result<(), DraftError> {
        check_name(name)?;
        let Some(var) = self.inputs.get_mut(input) else {
            return Err(DraftError::InvalidRange(format!("#{input}")));
        };
        if term_index(&var.terms, name).is_some() {
            return Err(DraftError::DuplicateName(name.to_string()));
        }
        shape
            .validate()
            .map_err(|e| DraftError::InvalidMembership {
                variable: var.name.clone(),
                term: name.to_string(),
                reason: e.reason(),
            })?;
        var.terms.push((name.to_string(), shape));
        Ok(())
    }

    /// Adds an output with the value `default` when no rule fires.
    pub(crate) fn add_output(
        &mut self,
        name: &str,
        min: f64,
        max: f64,
        default: f64,
    ) -> Result<usize, DraftError> {
        self.new_variable(name, min, max)?;
        if !default.is_finite() {
            return Err(DraftError::InvalidDefault(name.to_string()));
        }
        self.outputs.push(Output {
            name: name.to_string(),
            range: (min, max),
            default,
            clamp: false,
            terms: Vec::new(),
        });
        Ok(self.outputs.len() - 1)
    }

    /// Adds a consequent to output `output`.
    pub(crate) fn add_output_term(
        &mut self,
        output: usize,
        name: &str,
        consequent: Consequent,
    ) -> Result<(), DraftError> {
        check_name(name)?;
        let Some(var) = self.outputs.get_mut(output) else {
            return Err(DraftError::InvalidRange(format!("#{output}")));
        };
        if term_index(&var.terms, name).is_some() {
            return Err(DraftError::DuplicateName(name.to_string()));
        }
        let finite = match &consequent {
            Consequent::Constant(k) => k.is_finite(),
            Consequent::Linear(cs, k) => k.is_finite() && cs.iter().all(|c| c.is_finite()),
            Consequent::Set(_) | Consequent::Function(..) => false,
        };
        if !finite {
            return Err(DraftError::InvalidOutputTerm {
                variable: var.name.clone(),
                term: name.to_string(),
            });
        }
        var.terms.push((name.to_string(), consequent));
        Ok(())
    }

    /// Adds an AND rule: `antecedent[i]` the term of input `i` (`None`: not
    /// mentioned), `consequent[o]` the term of output `o`, `weight` in `[0, 1]`.
    pub(crate) fn add_rule(
        &mut self,
        antecedent: &[Option<usize>],
        consequent: &[Option<usize>],
        weight: f64,
    ) -> Result<(), DraftError> {
        let rule_number = self.rules.len() + 1;
        let bad = |reason| DraftError::InvalidRule {
            rule_number,
            reason,
        };
        if antecedent.iter().all(Option::is_none) {
            return Err(bad("a rule needs at least one premise"));
        }
        if consequent.iter().all(Option::is_none) {
            return Err(bad("a rule needs at least one conclusion"));
        }
        if !(weight.is_finite() && (0.0..=1.0).contains(&weight)) {
            return Err(bad("the weight must be in [0, 1]"));
        }
        self.rules.push(SystemRule::and_of_terms(
            antecedent,
            consequent.to_vec(),
            weight,
        ));
        Ok(())
    }

    /// The system (every part was checked as it was added).
    pub(crate) fn build(self) -> Result<FuzzySystem, InvalidSystem> {
        FuzzySystem::new(
            &self.name,
            self.and,
            SNorm::Maximum,
            self.defuzzifier,
            self.inputs,
            self.outputs,
            self.rules,
        )
    }
}
