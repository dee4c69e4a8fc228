//! What the `afc-rig` binary does, one module per subcommand, as functions
//! the binary calls; [`common`] holds what they share (options, the configs
//! loaded and checked before the rig is touched, the stop signals), [`hw`]
//! opens the rig a `rig.toml` describes and [`cycle_log`] writes a run's
//! per-cycle log off the loop thread.

pub mod accept;
pub mod accept_omct;
pub mod calibrate;
pub mod calibration_file;
pub mod check;
pub mod common;
pub mod cueing;
pub mod cycle_log;
pub mod dry_run;
pub mod hw;
pub mod identify;
pub mod run;
pub mod safe;
pub mod serve_sim;
