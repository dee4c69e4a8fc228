//! # afc-rig: the control loop on a rig PC
//!
//! The `afc-rig` binary: `rig-loop`'s supervised loop over `afc`'s
//! controller, run against the rig's hardware (`hal-linux`) or the simulated
//! plant served as a fake IIO tree.
//!
//! - [`app`]: what each subcommand does, one module each (the configs
//!   loaded and checked, the rig opened, the procedure run, the report);
//! - [`simtree`]: the simulated plant (`hal-sim`) served as a fake IIO tree in
//!   lock-step, for `afc-rig serve-sim` and the hardware-in-the-loop tests of
//!   the unmodified binary.
//!
//! The loop itself (runner, supervisor, lifecycle, host stream, calibration
//! and identification procedures, per-cycle log) is the crate `rig-loop`.
//! See `docs/rig.md`.
//!
//! ```
//! use afc_rig::app::common::error_chain;
//!
//! // What the binary prints when a subcommand fails: each cause once.
//! let e = anyhow::anyhow!("no space left on device").context("writing the run log");
//! assert_eq!(error_chain(&e), "writing the run log: no space left on device");
//! ```
#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

pub mod app;
pub mod simtree;
