//! SPI devices that fail on purpose, for the SPI backend's error paths
//! (embedded-hal-mock's SPI mock cannot inject an error): always
//! (`spi-converters`' own), or one chosen transaction.

use embedded_hal::spi::{ErrorKind, ErrorType, Operation, SpiDevice};

pub use spi_converters::testutil::FailingSpi;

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
