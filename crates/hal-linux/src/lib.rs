//! # hal-linux: the rig side of the control stack
//!
//! What a rig PC needs to run the project's control loop against real LVDT, Hall
//! and valve hardware, all behind [`hal_traits`]:
//!
//! - [`drivers`]: `no_std` SPI drivers on embedded-hal 1.0 for a TI ADS8688 ADC
//!   and an AD5754 +-10 V DAC (the only part that builds without `std`).
//!
//! Nothing here assumes the hardware is present: the drivers are tested byte for
//! byte against embedded-hal-mock, the IIO backend against a fake sysfs tree, and
//! the whole binary against the simulated plant.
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
#[cfg(feature = "std")]
pub mod tomlspan;
