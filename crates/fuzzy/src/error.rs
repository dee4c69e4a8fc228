//! Errors of building and evaluating a system and of the tuner.

use crate::membership::MembershipError;
use crate::name::{Name, NameError};

/// Which windowed tuner input a sample or an error concerns ((8)-(10)).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TunerQuantity {
    /// Position error, desired minus actual (8).
    Position,
    /// Velocity error, desired minus actual (9).
    Velocity,
    /// Torque (leg force) error, measured minus desired (10).
    Torque,
}

impl TunerQuantity {
    /// The quantity as a lowercase word for messages.
    pub const fn as_str(self) -> &'static str {
        match self {
            TunerQuantity::Position => "position error",
            TunerQuantity::Velocity => "velocity error",
            TunerQuantity::Torque => "torque error",
        }
    }
}

impl core::fmt::Display for TunerQuantity {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Errors of the engine (building and evaluating) and of the tuner.
///
/// Every variant says what is wrong and where (variable, term, rule, leg). Legs
/// are numbered from 1 in messages (`leg_number`), as everywhere in the project.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum FuzzyError {
    /// An input value is NaN: the engine never turns it into an output.
    #[error("input `{input}` is NaN")]
    NotANumber {
        /// The input variable.
        input: Name,
    },
    /// An input lies outside its range and the variable refuses such values.
    #[error(
        "input `{input}` = {value} is outside its range [{min}, {max}] (the variable refuses out-of-range values)"
    )]
    OutOfRange {
        /// The input variable.
        input: Name,
        /// The offending value.
        value: f64,
        /// Lower end of the range.
        min: f64,
        /// Upper end of the range.
        max: f64,
    },
    /// The caller passed the wrong number of inputs.
    #[error("expected {expected} input values, got {got}")]
    InputCount {
        /// Number of inputs of the system.
        expected: usize,
        /// Number of values passed.
        got: usize,
    },
    /// The caller passed an output buffer of the wrong length.
    #[error("expected room for {expected} outputs, got {got}")]
    OutputCount {
        /// Number of outputs of the system.
        expected: usize,
        /// Length of the buffer passed.
        got: usize,
    },
    /// A fixed capacity of the engine type would be exceeded.
    #[error("too many {what}: this engine holds at most {max}")]
    Capacity {
        /// What ran out ("inputs", "terms of input `x`", "rules", ...).
        what: &'static str,
        /// The capacity.
        max: usize,
    },
    /// A name is not a valid identifier.
    #[error("invalid name: {}", .0.reason())]
    InvalidName(NameError),
    /// Two variables, or two terms of one variable, share a name.
    #[error("duplicate name `{name}`")]
    DuplicateName {
        /// The repeated name.
        name: Name,
    },
    /// A variable's range is not a finite interval with `min < max`.
    #[error("variable `{variable}`: range must be finite with min < max")]
    InvalidRange {
        /// The variable.
        variable: Name,
    },
    /// An output's default value is not finite.
    #[error("output `{variable}`: the default value must be finite")]
    InvalidDefault {
        /// The output variable.
        variable: Name,
    },
    /// A membership function's parameters are refused.
    #[error("input `{variable}`, term `{term}`: {}", .reason.reason())]
    InvalidMembership {
        /// The input variable.
        variable: Name,
        /// The term.
        term: Name,
        /// Why.
        reason: MembershipError,
    },
    /// An output term has a non-finite parameter.
    #[error("output `{variable}`, term `{term}`: parameters must be finite")]
    InvalidOutputTerm {
        /// The output variable.
        variable: Name,
        /// The term.
        term: Name,
    },
    /// A variable or term index does not exist.
    #[error("{what} index {index} does not exist")]
    UnknownIndex {
        /// What was indexed ("input", "output", "term of input `x`", ...).
        what: &'static str,
        /// The index (0-based).
        index: usize,
    },
    /// A rule is malformed (see `reason`). `rule` counts from 1.
    #[error("rule {rule_number}: {reason}")]
    InvalidRule {
        /// The rule's position, 1-based.
        rule_number: usize,
        /// Why.
        reason: &'static str,
    },
    /// The tuner's window holds no sample yet: push one before asking for an output.
    #[error("the tuner window of leg {leg_number} holds no sample yet")]
    EmptyWindow {
        /// The leg, 1-based (1 for a single-leg tuner).
        leg_number: usize,
    },
    /// A sample pushed into the tuner is NaN or infinite; it was not stored.
    #[error("leg {leg_number}: {quantity} sample {value} is not finite (not stored)")]
    NonFiniteSample {
        /// The leg, 1-based (1 for a single-leg tuner).
        leg_number: usize,
        /// Which quantity.
        quantity: TunerQuantity,
        /// The value.
        value: f64,
    },
    /// The windowed mean overflowed (samples near f64::MAX).
    #[error("leg {leg_number}: the windowed mean of the {quantity} is not finite")]
    NonFiniteMean {
        /// The leg, 1-based.
        leg_number: usize,
        /// Which quantity.
        quantity: TunerQuantity,
    },
    /// A leg index outside 0..6.
    #[error("leg index {index} does not exist (legs are 0..6 in code, 1..=6 in messages)")]
    UnknownLeg {
        /// The index passed (0-based).
        index: usize,
    },
    /// The tuner's settings are refused.
    #[error("tuner settings: {reason}")]
    InvalidTunerSettings {
        /// Why.
        reason: &'static str,
    },
    /// A system refused its inputs during evaluation.
    #[error("evaluation: {reason}")]
    Evaluation {
        /// Why.
        reason: &'static str,
    },
}
