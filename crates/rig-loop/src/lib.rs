//! # rig-loop: the supervised control loop, on any rig
//!
//! `afc`'s controller run against anything behind [`hal_traits`] (the rig's
//! Linux backends in `hal-linux`, the simulated plant in `hal-sim`) under a
//! safety supervisor, with the limits of `configs/rig.toml` (crate
//! `rig-config`). Nothing here knows Linux: the GPIO arm input comes in as a
//! [`hal_traits::ArmSwitch`], the calibration reference as a
//! [`calibrate::ReferenceLengths`], the log writer's thread set-up as a
//! callback. The `afc-rig` binary puts the pieces together.
//!
//! - [`supervisor`]: the safety checks and latched fault reasons, one
//!   concern a file (limits, deadlines, stuck detector, supply residual);
//!   [`lifecycle`]: the states as types (no valve command outside
//!   `Active`), generic over the reason a fault latches; [`states`]: those
//!   states latching the supervisor's reasons;
//! - [`runner`]: the supervised loop over `afc`'s controller, stopped by the
//!   operator's stop flag it is given; [`host`]: the host stream's end
//!   on the rig (`run --host`), whose commands are the runner's transitions;
//! - [`needs`]: the capability checks (which transducers a run needs);
//!   [`polarity`]: the polarity and identity pulse test run when the valves
//!   are first enabled; [`noise`]: each leg's LVDT noise over a run against
//!   what the stuck detector assumes;
//! - [`calibration`] and [`calibrate`]: the paper's Section 7 line fit and the
//!   procedure, with the atomic writer of `configs/calibration.toml`;
//!   [`calibration_check`]: the calibration in use checked before any motion;
//!   [`identify`]: the valve identification on the rig; [`procedure`]: what
//!   the two share (into and out of `Active`, the supervised position
//!   mover, [`procedure::ProcedureError`]).
//!
//! See `docs/rig.md`.
//!
//! ```
//! use rig_loop::supervisor::{FaultReason, StopKind};
//!
//! // An operator stop ramps to the park pose; a stuck sensor holds.
//! assert_eq!(FaultReason::Operator.stop_kind(), StopKind::Ramp);
//! let stuck = FaultReason::Stuck {
//!     leg: 0, identical: true, periods: 5, speed_m_per_s: 0.0, evidence_nats: 0.0,
//! };
//! assert_eq!(stuck.stop_kind(), StopKind::Hold);
//! ```
#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

pub mod calibrate;
pub mod calibration;
pub mod calibration_check;
pub mod host;
pub mod identify;
pub mod lifecycle;
pub mod needs;
pub mod noise;
pub mod polarity;
pub mod procedure;
pub mod runner;
pub mod states;
pub mod supervisor;
