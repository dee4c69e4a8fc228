//! # fuzzy: one fuzzy system (Takagi-Sugeno and Mamdani) and the paper's tuner
//!
//! This crate is the fuzzy half of the adaptive fuzzy controller (AFC) of Chang,
//! Wang and Fu (IFAC 2005):
//!
//! - [`FuzzySystem`]: the fuzzy system, Takagi-Sugeno (constant and linear
//!   consequents, weighted average or sum (23)) or Mamdani ([`Mamdani`]:
//!   implication, aggregation, centroid / bisector / mean, smallest, largest
//!   of maximum, at a file's resolution or exactly), every membership
//!   function MATLAB and fuzzylite offer ([`Shape`]), any [`TNorm`] /
//!   [`SNorm`], AND and OR rules, negated and hedged premises ([`Hedges`]).
//!   `no_std` with `alloc`: storage is allocated when the system is built,
//!   [`FuzzySystem::evaluate`] allocates nothing (a reusable [`Workspace`]).
//!   Faster forms computing the same are compiled once (branch-free terms,
//!   the const-generic [`Engine`], the tuner's dense grid).
//! - [`Tuner`] / [`SixLegTuner`]: the paper's tuner of Section 5 for one leg or
//!   six, on a [`FuzzySystem`]. Each leg keeps the windowed means (8)-(10) of
//!   its position, velocity and torque (leg force) errors in a fixed ring
//!   buffer; the means, divided by the configured scales (torque by
//!   magnitude), go through the system (the 45 rules of Tables 1-3, or a
//!   `.fis` / `.fll` file) and give `F_i in [0, 1]`.
//! - [`Engine`]: the const-generic Takagi-Sugeno engine the TOML loader
//!   builds and checks, and one of the compiled forms.
//! - With the `std` feature (default): loading from TOML with errors that name
//!   the file, line, variable, term, rule or cell ([`ConfigError`]); `.fis`
//!   and FLL reading ([`FuzzySystem::from_file`]) and writing
//!   ([`system_to_fis`], [`system_to_fll`]).
//!
//! The paper's tuner lives in `configs/fuzzy_tuner.toml` as data, its three rule
//! tables written as tables. `docs/fuzzy.md` describes the file format and the
//! design.
//!
//! ```
//! use fuzzy::{Conjunction, Defuzzifier, Engine, Membership, OutOfRange, OutputTerm};
//!
//! // A one-input system: "if error is neg then u is -1; if error is pos then u is 1".
//! let mut sys = Engine::<1, 1, 4, 8>::new("demo", Conjunction::Product, Defuzzifier::WeightedAverage)?;
//! let e = sys.add_input("error", -1.0, 1.0, OutOfRange::Clamp)?;
//! let neg = sys.add_input_term(e, "neg", Membership::Trapezoid { a: f64::NEG_INFINITY, b: f64::NEG_INFINITY, c: -0.5, d: 0.5 })?;
//! let pos = sys.add_input_term(e, "pos", Membership::Trapezoid { a: -0.5, b: 0.5, c: f64::INFINITY, d: f64::INFINITY })?;
//! let u = sys.add_output("u", -1.0, 1.0, 0.0)?;
//! let minus = sys.add_output_term(u, "minus", OutputTerm::Constant(-1.0))?;
//! let plus = sys.add_output_term(u, "plus", OutputTerm::Constant(1.0))?;
//! sys.add_rule(&[Some(neg)], &[Some(minus)], 1.0)?;
//! sys.add_rule(&[Some(pos)], &[Some(plus)], 1.0)?;
//!
//! // At 0.25 the degrees are neg 0.25, pos 0.75: (0.25 * -1 + 0.75 * 1) / 1 = 0.5.
//! assert!((sys.evaluate_one(&[0.25])? - 0.5).abs() < 1e-15);
//! // Out of range clamps (policy Clamp); NaN is an error, never a NaN output.
//! assert_eq!(sys.evaluate_one(&[7.0])?, 1.0);
//! assert!(sys.evaluate_one(&[f64::NAN]).is_err());
//! # Ok::<(), fuzzy::FuzzyError>(())
//! ```
#![cfg_attr(not(feature = "std"), no_std)]
#![deny(missing_docs)]
#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

extern crate alloc;

mod compiled;
mod engine;
mod error;
mod mamdani;
mod membership;
mod name;
mod shape;
mod system;
mod tuner;

#[cfg(feature = "std")]
mod config;
#[cfg(feature = "std")]
mod fis;
#[cfg(feature = "std")]
mod fll;
#[cfg(feature = "std")]
mod system_fis;
#[cfg(feature = "std")]
mod system_fll;

pub use engine::{
    Conjunction, Defuzzifier, Engine, InputVariable, OutOfRange, OutputVariable, Rule,
};
pub use error::{FuzzyError, TunerQuantity};
pub use mamdani::{FALLBACK_RESOLUTION, Integral, Mamdani};
pub use membership::{Membership, MembershipError, OutputTerm};
pub use name::{MAX_NAME_LEN, Name, NameError};
pub use shape::{Hedge, Hedges, MAX_DISCRETE_POINTS, SNorm, Shape, TNorm};
pub use system::{
    Connective, Consequent, EvalError, FuzzySystem, Input, InvalidSystem, Output, Premise,
    RangePolicy, SystemRule, Workspace,
};
pub use tuner::{
    ErrorWindow, LEGS, MAX_WINDOW_SAMPLES, SixLegTuner, TUNER_INPUT_NAMES, Tuner, TunerCore,
    TunerEngine, TunerSettings,
};

#[cfg(feature = "std")]
pub use config::{ConfigError, ConfigErrorKind, STRING_LABEL, load_tuner_toml};
#[cfg(feature = "std")]
pub use fis::to_fis;
#[cfg(feature = "std")]
pub use fll::to_fll;
#[cfg(feature = "std")]
pub use system_fis::system_to_fis;
#[cfg(feature = "std")]
pub use system_fll::system_to_fll;

/// A general-purpose engine size for systems loaded from files (the xtask,
/// imports): up to 8 inputs, 4 outputs, 16 terms per variable, 512 rules.
/// About 40 kB: box it if stack space matters.
pub type System = Engine<8, 4, 16, 512, 8>;
