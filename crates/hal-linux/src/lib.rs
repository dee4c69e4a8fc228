//! # hal-linux: the rig PC's hardware behind `hal-traits`
//!
//! What a Linux rig PC needs to read its LVDT, Hall and pressure channels and
//! write its valve commands, all behind [`hal_traits`]; no controller, no plant
//! model (those are `afc` and `hal-sim`; the `afc-rig` binary puts them
//! together):
//!
//! - [`spi_rig`] and [`iio`]: the two backends (direct SPI on the
//!   `spi-converters` drivers, Linux IIO sysfs) for the LVDT, Hall and valve
//!   channels and the optional supply and chamber pressure transducers, chosen
//!   in `configs/rig.toml` (read by the crate `rig-config`); [`gpio`] for the valve enable and the
//!   watchdog heartbeat; [`arm`] for the debounced local arm input;
//! - [`rt`]: SCHED_FIFO, locked memory, CPU affinity and the absolute-deadline
//!   clock.
//!
//! Nothing here assumes the hardware is present: the IIO backend is tested
//! against a fake sysfs tree and the SPI backend against embedded-hal-mock.
//! What runs on top (the lifecycle, the supervisor and its limits' meaning,
//! the loop) is `rig-loop`'s. See `docs/rig.md`.
#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

/// A backend that makes its outputs safe when it is dropped (every valve
/// null, then the enable off, whatever the process is leaving by): what the
/// rig binary requires of the I/O it runs on. Implemented beside each
/// backend's `Drop`, so a new backend without one does not compile there.
pub trait SafeOnDrop {}

pub mod arm;
pub mod gpio;
pub mod iio;
pub mod rt;
#[cfg(test)]
mod spi_fakes;
pub mod spi_rig;
