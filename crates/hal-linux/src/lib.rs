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
//!   in `configs/rig.toml` ([`config`]); [`gpio`] for the valve enable and the
//!   watchdog heartbeat; [`arm`] for the debounced local arm input;
//! - [`rt`]: SCHED_FIFO, locked memory, CPU affinity and the absolute-deadline
//!   clock;
//! - [`lifecycle`]: the states as types (no valve command outside `Active`),
//!   generic over the reason a fault latches; [`mock_rig`]: a recording rig
//!   for tests.
//!
//! Nothing here assumes the hardware is present: the IIO backend is tested
//! against a fake sysfs tree and the SPI backend against embedded-hal-mock. See
//! `docs/rig.md`.
//!
//! ```
//! use hal_linux::lifecycle::{Configured, LatchReason};
//! use hal_linux::mock_rig::MockRig;
//! use hal_traits::{HalError, ValveCommand};
//!
//! #[derive(Debug, Clone, Copy, PartialEq)]
//! enum Why { Operator, Hardware(HalError) }
//! impl LatchReason for Why {
//!     fn hardware(e: HalError) -> Self { Why::Hardware(e) }
//!     fn operator() -> Self { Why::Operator }
//! }
//!
//! let rig = MockRig::default();
//! let log = rig.log();
//! let cfg = Configured::<_, Why>::new(rig).unwrap();
//! let mut active = cfg.start_calibration().unwrap().accept().unwrap().activate().unwrap();
//! active.write_valves(&ValveCommand::new([1.0; 6]).unwrap()).unwrap();
//! let fault = active.trip(Why::Operator);
//! assert_eq!(fault.reason(), Why::Operator);
//! assert_eq!(log.lock().unwrap().last_valves, ValveCommand::NULL);
//! ```
#![deny(missing_docs)]
#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

pub mod arm;
pub mod config;
pub mod gpio;
pub mod iio;
pub mod lifecycle;
pub mod mock_rig;
pub mod rt;
#[cfg(test)]
mod spi_fakes;
pub mod spi_rig;
