//! `no_std` drivers for the SPI converters a rig PC (or a microcontroller) talks
//! to directly, on embedded-hal 1.0's [`SpiDevice`](embedded_hal::spi::SpiDevice):
//!
//! - [`ads8688::Ads8688`]: TI ADS8688, 8-channel 16-bit bipolar SAR ADC (LVDT and
//!   Hall channels), manual channel select, per-channel input range;
//! - [`ad5754::Ad5754`]: Analog Devices AD5754, quad 16-bit +-10 V DAC (valve
//!   commands).
//!
//! Both follow the rust-embedded driver pattern: register constants are private,
//! each driver has one error type wrapping the bus error, and `destroy()` hands
//! the bus back. Nothing here allocates or uses `std`; this module is all that
//! builds with `cargo build -p hal-linux --no-default-features`.

pub mod ad5754;
pub mod ads8688;

#[cfg(test)]
pub(crate) mod testutil {
    //! An SPI device whose every transfer fails, for the error paths
    //! (embedded-hal-mock's SPI mock cannot inject an error).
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

    /// An embedded-hal-mock SPI device that fails one chosen transaction:
    /// armed with `Some(n)` through [`FlakySpi::arm`]'s handle, the next `n`
    /// transactions go to the mock and the one after fails with
    /// `ErrorKind::Other` without reaching it (so the mock's expectations
    /// list only the transactions that happen). Fails once, then disarms.
    #[derive(Debug)]
    pub struct FlakySpi {
        inner: embedded_hal_mock::eh1::spi::Mock<u8>,
        fail_after: std::sync::Arc<std::sync::Mutex<Option<usize>>>,
    }

    impl FlakySpi {
        /// Wrap `inner`, disarmed.
        pub fn new(inner: embedded_hal_mock::eh1::spi::Mock<u8>) -> Self {
            FlakySpi {
                inner,
                fail_after: Default::default(),
            }
        }

        /// The handle that arms it: `*h.lock().unwrap() = Some(n)`.
        pub fn arm(&self) -> std::sync::Arc<std::sync::Mutex<Option<usize>>> {
            self.fail_after.clone()
        }

        /// The mock, to check with `done()`.
        pub fn into_inner(self) -> embedded_hal_mock::eh1::spi::Mock<u8> {
            self.inner
        }
    }

    impl ErrorType for FlakySpi {
        type Error = ErrorKind;
    }

    impl SpiDevice for FlakySpi {
        fn transaction(&mut self, ops: &mut [Operation<'_, u8>]) -> Result<(), ErrorKind> {
            let fail = {
                let mut f = self.fail_after.lock().unwrap();
                match *f {
                    Some(0) => {
                        *f = None;
                        true
                    }
                    Some(n) => {
                        *f = Some(n - 1);
                        false
                    }
                    None => false,
                }
            };
            if fail {
                return Err(ErrorKind::Other);
            }
            self.inner.transaction(ops).map_err(|_| ErrorKind::Other)
        }
    }
}
