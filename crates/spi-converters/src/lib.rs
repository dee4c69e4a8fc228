//! # spi-converters: `no_std` drivers for the rig's SPI ADC and DAC
//!
//! Drivers on embedded-hal 1.0's [`SpiDevice`](embedded_hal::spi::SpiDevice) for
//! the converters a rig PC (or a microcontroller) talks to directly:
//!
//! - [`ads8688::Ads8688`]: TI ADS8688, 8-channel 16-bit bipolar SAR ADC (LVDT and
//!   Hall channels), manual channel select, per-channel input range;
//! - [`ad5754::Ad5754`]: Analog Devices AD5754, quad 16-bit +-10 V DAC (valve
//!   commands).
//!
//! Both follow the rust-embedded driver pattern: register constants are private,
//! each driver has one error type wrapping the bus error, and `destroy()` hands
//! the bus back. Nothing here allocates or uses `std`; the tests check every
//! byte on the bus against embedded-hal-mock. `hal-linux`'s SPI backend
//! (`hal_linux::spi_rig`) drives them on spidev.
//!
//! ```
//! use spi_converters::ad5754::{Ad5754, Coding};
//! use embedded_hal_mock::eh1::spi::Mock;
//!
//! let dac = Ad5754::new(Mock::new(&[]), Coding::TwosComplement);
//! assert_eq!(dac.volts_to_code(-10.0).unwrap(), 0x8000);
//! dac.destroy().done();
//! ```
#![no_std]
#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

#[cfg(test)]
extern crate std;

pub mod ad5754;
pub mod ads8688;

#[cfg(any(test, feature = "test-util"))]
pub mod testutil {
    //! An SPI device whose every transfer fails, for the error paths of the
    //! drivers and of the backends on them (feature `test-util`;
    //! embedded-hal-mock's SPI mock cannot inject an error).
    use embedded_hal::spi::{ErrorKind, ErrorType, Operation, SpiDevice};

    /// Fails every transaction with `ErrorKind::Other`, counting them.
    #[derive(Debug, Default)]
    pub struct FailingSpi {
        /// Transactions attempted.
        pub attempts: usize,
    }

    impl ErrorType for FailingSpi {
        type Error = ErrorKind;
    }

    impl SpiDevice for FailingSpi {
        fn transaction(&mut self, _ops: &mut [Operation<'_, u8>]) -> Result<(), ErrorKind> {
            self.attempts += 1;
            Err(ErrorKind::Other)
        }
    }
}
