//! # sweep: the controller comparison as distributions
//!
//! Monte Carlo over the plant's uncertainty and the controller's knowledge
//! (`cargo xtask sweep`): the sweep file `configs/sweep.toml` and its draws
//! ([`config`]), the runs of every draw ([`run`]), the plan of a sweep
//! ([`manifest`]), the per-draw table and the summary computed from it
//! ([`summary`]: a pure function of the sorted records, so merged shards
//! equal one run to the bit) and the plots ([`plot`]). The runs are
//! `sim-harness`'s.
//!
//! ```
//! use sweep::summary::{quantile, spearman};
//!
//! // The median and the lower quartile of sorted values (linear between
//! // order statistics), and a perfect rank correlation.
//! assert_eq!(quantile(&[1.0, 2.0, 4.0], 0.5), 2.0);
//! assert_eq!(quantile(&[1.0, 2.0, 4.0], 0.25), 1.5);
//! assert_eq!(spearman(&[1.0, 2.0, 3.0], &[10.0, 20.0, 40.0]), 1.0);
//! ```

pub mod config;
pub mod manifest;
pub mod plot;
pub mod run;
pub mod summary;
