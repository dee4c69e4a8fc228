//! # fuzzy: one fuzzy system (Takagi-Sugeno and Mamdani) and the paper's tuner
//!
//! This crate is the fuzzy half of the adaptive fuzzy controller (AFC) of Chang,
//! Wang and Fu (IFAC 2005). `no_std` (with `alloc`): storage is allocated when
//! a system is built, evaluation allocates nothing.
//!
//! - [`FuzzySystem`]: the one fuzzy system, Takagi-Sugeno (constant and linear
//!   consequents, weighted average or sum (23)) or Mamdani ([`Mamdani`]:
//!   implication, aggregation, centroid / bisector / mean, smallest, largest
//!   of maximum, at a file's resolution or exactly), every membership
//!   function MATLAB and fuzzylite offer ([`Shape`]), any [`TNorm`] /
//!   [`SNorm`], AND and OR rules, negated and hedged premises ([`Hedges`]).
//!   [`FuzzySystem::evaluate`] uses a reusable [`Workspace`].
//! - [`Tuner`] / [`SixLegTuner`]: the paper's tuner of Section 5 for one leg or
//!   six, on a [`FuzzySystem`]. Each leg keeps the windowed means (8)-(10) of
//!   its position, velocity and torque (leg force) errors in a fixed ring
//!   buffer; the means, divided by the configured scales (torque by
//!   magnitude), go through the system (the 45 rules of Tables 1-3, or any
//!   system of the tuner's shape) and give `F_i in [0, 1]`. A system of the
//!   paper's shape runs through a compiled dense grid of the same system.
//!
//! Reading and writing systems (this project's TOML, MATLAB / Octave `.fis`,
//! fuzzylite FLL) is the `fuzzy-interchange` crate's (`std`); `docs/fuzzy.md`
//! describes the formats and the design.
//!
//! ```
//! use fuzzy::{
//!     Connective, Consequent, Defuzzifier, FuzzySystem, Hedges, Input, Output, Premise,
//!     RangePolicy, SNorm, Shape, SystemRule, TNorm,
//! };
//!
//! // "if error is neg then u is -1; if error is pos then u is 1".
//! let input = Input {
//!     name: "error".into(),
//!     range: (-1.0, 1.0),
//!     policy: RangePolicy::Clamp,
//!     terms: vec![
//!         ("neg".into(), Shape::Trapezoid { a: f64::NEG_INFINITY, b: f64::NEG_INFINITY, c: -0.5, d: 0.5 }),
//!         ("pos".into(), Shape::Trapezoid { a: -0.5, b: 0.5, c: f64::INFINITY, d: f64::INFINITY }),
//!     ],
//! };
//! let output = Output {
//!     name: "u".into(),
//!     range: (-1.0, 1.0),
//!     default: 0.0,
//!     clamp: false,
//!     terms: vec![("minus".into(), Consequent::Constant(-1.0)), ("plus".into(), Consequent::Constant(1.0))],
//! };
//! let rule = |term, conclusion| SystemRule {
//!     premises: vec![Some(Premise { term, negated: false, hedges: Hedges::NONE })],
//!     conclusions: vec![Some(conclusion)],
//!     conclusion_hedges: Vec::new(),
//!     output_premises: Vec::new(),
//!     weight: 1.0,
//!     connective: Connective::And,
//! };
//! let sys = FuzzySystem::new(
//!     "demo", TNorm::Product, SNorm::Maximum, Defuzzifier::WeightedAverage,
//!     vec![input], vec![output], vec![rule(0, 0), rule(1, 1)],
//! )?;
//! let mut ws = sys.workspace(); // once; evaluate allocates nothing
//! let mut u = [0.0];
//!
//! // At 0.25 the degrees are neg 0.25, pos 0.75: (0.25 * -1 + 0.75 * 1) / 1 = 0.5.
//! sys.evaluate(&[0.25], &mut u, &mut ws)?;
//! assert!((u[0] - 0.5).abs() < 1e-15);
//! // Out of range clamps (policy Clamp); NaN is an error, never a NaN output.
//! sys.evaluate(&[7.0], &mut u, &mut ws)?;
//! assert_eq!(u[0], 1.0);
//! assert!(sys.evaluate(&[f64::NAN], &mut u, &mut ws).is_err());
//! # Ok::<(), Box<dyn core::error::Error>>(())
//! ```
#![no_std]
#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

extern crate alloc;

mod compiled;
mod error;
mod function;
mod mamdani;
mod shape;
mod system;
mod tuner;

pub use error::{FuzzyError, TunerQuantity};
pub use function::{Fn1, Fn2, MAX_OPS, MAX_STACK, Op, Program, TOLERANCE};
pub use mamdani::{FALLBACK_RESOLUTION, Integral, Mamdani};
pub use shape::{Hedge, Hedges, MAX_DISCRETE_POINTS, MembershipError, SNorm, Shape, TNorm};
pub use system::{
    Connective, Consequent, Defuzzifier, EvalError, FuzzySystem, Input, InvalidSystem, Output,
    Premise, RangePolicy, SystemRule, Workspace,
};
pub use tuner::{
    ErrorWindow, LEGS, MAX_WINDOW_SAMPLES, SixLegTuner, TUNER_INPUT_NAMES, Tuner, TunerCore,
    TunerSettings,
};
