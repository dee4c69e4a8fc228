//! # sim-accept: acceptance tests and motion cueing on the simulated platform
//!
//! The motion-system acceptance tests of `cargo xtask accept` ([`accept`],
//! the OMCT in [`omct`]), each through the rig's supervised runner as
//! `afc-rig accept` runs it, and the motion-cueing runs of
//! `cargo xtask sim --cueing` ([`cueing`]: a vehicle cue recording through
//! the washout, the workspace check and the shaper, then the controller
//! against the plant, through the same runner). Both judge what the platform delivers from the
//! plant's truth sampled at 1 kHz ([`rig::TRUTH_DT_S`]); the cue errors
//! and the workspace use are [`cue_score`]'s. The plan, the analysis and the report of the acceptance
//! tests are crate `motion-accept`'s; the plant and the runs `sim-harness`'s.
//!
//! ```
//! use sim_accept::cue_score::Scorer;
//!
//! // A cue error scorer at 1 kHz after a 1 s settle, under standard gravity.
//! assert!(Scorer::new(1e-3, 1.0, 9.81).is_ok());
//! // The perceived band (10 Hz) must lie below the truth's Nyquist
//! // frequency: samples every 0.05 s (Nyquist 10 Hz) are refused.
//! assert!(Scorer::new(0.05, 1.0, 9.81).is_err());
//! ```

pub mod accept;
pub mod cue_score;
pub mod cueing;
pub mod omct;
pub mod rig;
