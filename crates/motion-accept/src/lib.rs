//! # motion-accept: the motion-system acceptance tests
//!
//! A motion platform is accepted by objective tests of the motion system
//! itself (14 CFR Part 60 Appendix A tests 3.a-3.f, ICAO 9625's
//! frequency-domain test, AGARD-AR-144): frequency response per degree of
//! freedom, turn-around bump, leg balance, repeatability, transport delay.
//! This crate is everything of those tests that does not depend on what
//! runs them: the [`plan`] (which runs, their [`input`]s), the [`analysis`]
//! of sampled signals, the [`figures`] of a recorded [`Trace`], and the
//! [`report`] (`report.md` with Bode SVGs, `report.json`, the summary table)
//! with a [`verdict`] per test against its criterion.
//!
//! Two programs run the same plan through it: `cargo xtask accept` on the
//! simulated platform (the plant's truth sampled at 1 kHz) and `afc-rig
//! accept` on a rig (the measured pose, its accelerations by differentiation,
//! through the rig's supervised runner and shaper). Definitions, and what a
//! rig's figures mean without an accelerometer: `docs/acceptance.md`.
//!
//! ```
//! use motion_accept::{Trace, figures, plan::Test};
//! use motion_accept::input::Envelope;
//!
//! // A platform that follows a heave step 12 ms late, sampled at 1 kHz.
//! let (input, duration_s) = Test::Step.input(&Envelope::SIM);
//! let mut trace = Trace { dt_s: 1e-3, ..Trace::default() };
//! for k in 0..=(duration_s / 1e-3) as usize {
//!     let t = k as f64 * 1e-3;
//!     let (cmd, _, cmd_acc) = input.at(t);
//!     let (late, _, _) = input.at(t - 0.012);
//!     trace.t_s.push(t);
//!     trace.cmd.push(cmd);
//!     trace.cmd_acc.push(cmd_acc);
//!     trace.meas.push(late);
//! }
//! trace.differentiate_pose();
//! let figures::Outcome::Step(delay) = figures::analyse(Test::Step, &input, &trace)? else {
//!     unreachable!("a step gives a delay");
//! };
//! assert!((delay.delay_ms.unwrap() - 12.0).abs() <= 1.5);
//! # Ok::<(), motion_accept::Error>(())
//! ```
#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

pub mod analysis;
pub mod figures;
mod font;
pub mod input;
pub mod omct;
pub mod plan;
pub mod report;
mod trace;
pub mod verdict;

pub use trace::Trace;

/// Why a test could not be analysed or its report not written.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file could not be written.
    #[error("writing {}: {source}", path.display())]
    Io {
        /// The file.
        path: std::path::PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The JSON report could not be encoded.
    #[error("encoding report.json: {0}")]
    Json(#[from] serde_json::Error),
    /// The Markdown report could not be formatted.
    #[error("formatting report.md: {0}")]
    Format(#[from] std::fmt::Error),
    /// A plot could not be drawn.
    #[error("drawing {}: {message}", path.display())]
    Plot {
        /// The plot's file.
        path: std::path::PathBuf,
        /// What plotters said.
        message: String,
    },
    /// The embedded font did not load.
    #[error("the embedded DejaVu Sans font did not load")]
    Font,
    /// A test name not in the plan.
    #[error("`{0}` names no acceptance test (known: {known})", known = plan::SELECTABLE)]
    UnknownTest(String),
    /// An OMCT selection (test numbers, frequencies) the OMCT does not hold.
    #[error("{0}")]
    OmctSelection(String),
    /// A trace that does not hold what its test needs.
    #[error("test {test}: {why}")]
    Analysis {
        /// The test.
        test: String,
        /// What is missing.
        why: &'static str,
    },
}
