//! # tuning: the controllers tuned in simulation as their users would
//!
//! `cargo xtask tune` ([`tune`]): the valve identification on the simulated
//! plant, the controllers' free gains by a bounded pattern search over the
//! tuning scenarios that keeps a gain margin, and the PID grid; every
//! controller's loop-gain margin ([`margin`]: the valve commands scaled on
//! their way to the plant until a kick rings). The runs are `sim-harness`'s.
//!
//! ```
//! use tuning::margin::{MAX_DB, RESOLUTION_DB, STEP_DB};
//!
//! // The margin search steps up to its ceiling, then bisects to its resolution.
//! assert!(STEP_DB > RESOLUTION_DB && MAX_DB > STEP_DB);
//! ```

pub mod margin;
pub mod tune;
