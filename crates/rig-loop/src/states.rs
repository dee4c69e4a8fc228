//! The lifecycle states of [`crate::lifecycle`] with the supervisor's
//! [`FaultReason`] as what a fault latches: the names the rest of the binary
//! uses.

use crate::supervisor::FaultReason;

pub use crate::lifecycle::StateName;

/// Hardware open, outputs safe.
pub type Configured<R> = crate::lifecycle::Configured<R, FaultReason>;
/// Establishing the calibration: sensors only.
pub type Calibrating<R> = crate::lifecycle::Calibrating<R, FaultReason>;
/// Sensors supervised, valves null, enable off.
pub type Inactive<R> = crate::lifecycle::Inactive<R, FaultReason>;
/// Enable on, commands written.
pub type Active<R> = crate::lifecycle::Active<R, FaultReason>;
/// Latched fault: valves null, enable off.
pub type Fault<R> = crate::lifecycle::Fault<R, FaultReason>;
