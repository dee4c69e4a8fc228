//! # sim-harness: the simulated runs behind `cargo xtask sim`
//!
//! The plant of `configs/plant.toml` (hal-sim's [`hal_sim::SimRig`]) and a
//! controller of `configs/controller.toml` in closed loop, as the command
//! line ([`args`]) asks for them: the scenarios of `configs/scenarios/` with
//! the command line's overrides ([`scenarios`]), one run on its driver (the
//! rig's supervised runner or the plain loop) and its metrics ([`run`]), a trajectory file ([`motion`]), a host stream
//! through the rig's supervised runner ([`host`]; what the two share is
//! [`common`]'s), the LVDT calibration of the simulated plant
//! ([`calibrate`]); each run's logs, the table on standard output and the
//! comparison plots ([`report`], [`plot`]). The sweeps (crate `sweep`), the
//! tuning (crate `tuning`) and the acceptance tests (crate `sim-accept`)
//! build on these runs; `xtask` is their command line.
//!
//! ```
//! use sim_harness::args::duration_arg;
//!
//! // `--duration` is checked as every config's duration is.
//! assert_eq!(duration_arg(2.5).unwrap(), 2.5);
//! assert!(duration_arg(-1.0).is_err());
//! assert!(duration_arg(f64::NAN).is_err());
//! ```

pub mod args;
pub mod calibrate;
pub mod common;
pub mod font;
pub mod host;
pub mod motion;
pub mod plot;
pub mod report;
pub mod run;
pub mod scenarios;
