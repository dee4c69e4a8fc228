//! A simulated reference instrument: the plant's true leg lengths as of the
//! last LVDT read, shared with whoever holds a [`LegLengthTap`] (the
//! calibration's reference transducers of `reference = "iio"`, simulated).
//! The rig itself stays the only thing the procedure talks to; the tap is
//! read beside it, the way a reference transducer is read beside the LVDTs.

use core::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use hal_traits::LEGS;

/// The plant's true leg lengths at the last LVDT read, m (see
/// [`crate::SimRig::tap_leg_lengths`]).
#[derive(Debug, Clone, Default)]
pub struct LegLengthTap(Arc<[AtomicU64; LEGS]>);

impl LegLengthTap {
    /// The lengths, m (as of the last LVDT read, or of the tap's creation
    /// before it).
    pub fn lengths_m(&self) -> [f64; LEGS] {
        core::array::from_fn(|i| f64::from_bits(self.0[i].load(Ordering::Relaxed)))
    }

    /// Publish `lengths_m`.
    pub(super) fn set(&self, lengths_m: &[f64; LEGS]) {
        for (a, l) in self.0.iter().zip(lengths_m) {
            a.store(l.to_bits(), Ordering::Relaxed);
        }
    }
}
