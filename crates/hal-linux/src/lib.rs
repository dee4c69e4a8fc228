//! # hal-linux: the rig side of the control stack
//!
//! What a rig PC needs to run the project's control loop against real LVDT, Hall
//! and valve hardware, all behind [`hal_traits`], and the `afc-rig` binary:
//!
//! - [`drivers`]: `no_std` SPI drivers on embedded-hal 1.0 for a TI ADS8688 ADC
//!   and an AD5754 +-10 V DAC (the only part that builds without `std`:
//!   `cargo build -p hal-linux --no-default-features`);
//! - [`spi_rig`] and [`iio`]: the two backends (direct SPI, Linux IIO sysfs)
//!   for the LVDT, Hall and valve channels and the optional supply and
//!   chamber pressure transducers, chosen in `configs/rig.toml` ([`config`]);
//!   [`gpio`] for the valve enable and the watchdog heartbeat;
//! - [`rt`]: SCHED_FIFO, locked memory, CPU affinity and the absolute-deadline
//!   clock; [`lifecycle`]: the states as types (no valve command outside
//!   `Active`); [`supervisor`]: the safety checks and latched fault reasons;
//!   [`runner`]: the supervised loop over `afc`'s controller, with the
//!   operator stop on `SIGTERM`;
//! - [`calibration`] and [`calibrate`]: the paper's Section 7 line fit and the
//!   procedure, with the atomic writer of `configs/calibration.toml`;
//! - [`simtree`]: the simulated plant served as a fake IIO tree in lock-step,
//!   for hardware-in-the-loop tests of the unmodified binary; [`app`]: what
//!   the binary does.
//!
//! Nothing here assumes the hardware is present: the drivers are tested byte for
//! byte against embedded-hal-mock, the IIO backend against a fake sysfs tree, and
//! the whole binary against the simulated plant. See `docs/rig.md`.
//!
//! ```
//! use hal_linux::drivers::ad5754::{Ad5754, Coding};
//! use embedded_hal_mock::eh1::spi::Mock;
//!
//! let dac = Ad5754::new(Mock::new(&[]), Coding::TwosComplement);
//! assert_eq!(dac.volts_to_code(-10.0).unwrap(), 0x8000);
//! dac.destroy().done();
//! ```
#![cfg_attr(not(feature = "std"), no_std)]
#![deny(missing_docs)]
#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

#[cfg(all(test, not(feature = "std")))]
extern crate std;

pub mod drivers;

#[cfg(feature = "std")]
pub mod app;
#[cfg(feature = "std")]
pub mod calibrate;
#[cfg(feature = "std")]
pub mod calibration;
#[cfg(feature = "std")]
pub mod config;
#[cfg(feature = "std")]
pub mod gpio;
#[cfg(feature = "std")]
pub mod iio;
#[cfg(feature = "std")]
pub mod lifecycle;
#[cfg(feature = "std")]
pub mod mock_rig;
#[cfg(feature = "std")]
pub mod rt;
#[cfg(feature = "std")]
pub mod runner;
#[cfg(feature = "std")]
pub mod simtree;
#[cfg(feature = "std")]
pub mod spi_rig;
#[cfg(feature = "std")]
pub mod supervisor;
