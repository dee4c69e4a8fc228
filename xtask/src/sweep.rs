//! `cargo xtask sweep`: the Monte Carlo sweep of the comparison (crate `sweep`).

pub use ::sweep::run::{SweepArgs, run};
