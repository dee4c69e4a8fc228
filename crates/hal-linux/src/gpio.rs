//! Digital outputs (valve enable, watchdog heartbeat) and inputs (the local
//! arm, [`crate::arm`]) behind two small traits, so the rest of the crate
//! never knows whether a line is a character-device GPIO, a file of the
//! simulated rig, or a test double.
//!
//! ```
//! use hal_linux::gpio::{DigitalOutput, MockLine};
//! let line = MockLine::default();
//! let mut out: Box<dyn DigitalOutput> = Box::new(line.clone());
//! out.set(true).unwrap();
//! out.set(false).unwrap();
//! assert_eq!(line.history(), vec![true, false]);
//! ```

use std::fs::{File, OpenOptions};
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use rig_config::GpioLine;

/// A digital output line. `set(true)` means *active* (enable on, heartbeat
/// high); polarity is the implementation's business.
pub trait DigitalOutput: Send {
    /// Drive the line.
    fn set(&mut self, active: bool) -> Result<(), GpioError>;
    /// What the line is, for messages.
    fn describe(&self) -> String;
}

/// The rig's two digital safety outputs, as both I/O backends drive them:
/// the valve enable (interlock) and the optional watchdog heartbeat, toggled
/// once per period.
pub struct SafetyLines {
    enable: Box<dyn DigitalOutput>,
    heartbeat: Option<Box<dyn DigitalOutput>>,
    beat: bool,
}

impl SafetyLines {
    /// Take the lines; the enable is driven off first (an error if it cannot
    /// be: nothing may run then).
    pub fn new(
        mut enable: Box<dyn DigitalOutput>,
        heartbeat: Option<Box<dyn DigitalOutput>>,
    ) -> Result<Self, GpioError> {
        enable.set(false)?;
        Ok(SafetyLines {
            enable,
            heartbeat,
            beat: false,
        })
    }

    /// The enable line, for messages.
    pub fn describe(&self) -> String {
        self.enable.describe()
    }

    /// Drive the valve enable (`hal_traits::ValveOutputs::set_valve_enable`).
    pub fn set_enable(&mut self, enabled: bool) -> Result<(), hal_traits::HalError> {
        self.enable
            .set(enabled)
            .map_err(|_| write_error(hal_traits::ChannelKind::Enable))
    }

    /// Toggle the heartbeat, if there is one (`ValveOutputs::heartbeat`).
    pub fn heartbeat(&mut self) -> Result<(), hal_traits::HalError> {
        if let Some(h) = self.heartbeat.as_mut() {
            self.beat = !self.beat;
            h.set(self.beat)
                .map_err(|_| write_error(hal_traits::ChannelKind::Heartbeat))?;
        }
        Ok(())
    }
}

fn write_error(kind: hal_traits::ChannelKind) -> hal_traits::HalError {
    hal_traits::HalError::Write {
        channel: hal_traits::Channel::global(kind),
        fault: hal_traits::FaultKind::Bus,
    }
}

/// A GPIO line could not be opened or driven.
#[derive(Debug, thiserror::Error)]
pub enum GpioError {
    /// Requesting the line from the GPIO character device failed.
    #[error("cannot request GPIO line {line} on {}: {message}", chip.display())]
    Request {
        /// The chip.
        chip: PathBuf,
        /// The line offset.
        line: u32,
        /// What gpiocdev said.
        message: String,
    },
    /// Setting the line failed.
    #[error("cannot drive {what}: {message}")]
    Set {
        /// The line.
        what: String,
        /// The OS error.
        message: String,
    },
    /// A file line could not be opened.
    #[error("cannot open GPIO file {}: {source}", path.display())]
    File {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
}

/// A line requested on a GPIO character device (`/dev/gpiochipN`): an
/// output driven inactive at first ([`CdevLine`], `OUTPUT`) or an input
/// ([`CdevInput`]). The kernel keeps the request for the life of this value;
/// on drop the line is released (and typically returns to its default).
pub struct Cdev<const OUTPUT: bool> {
    request: gpiocdev::Request,
    line: u32,
    chip: PathBuf,
}

/// One output line of a GPIO character device, requested inactive.
pub type CdevLine = Cdev<true>;

/// One input line of a GPIO character device.
pub type CdevInput = Cdev<false>;

impl<const OUTPUT: bool> Cdev<OUTPUT> {
    /// Request `line` on `chip` (an output initially inactive, or an input;
    /// `active_low`: physical low is active).
    pub fn open(
        chip: &Path,
        line: u32,
        active_low: bool,
        consumer: &str,
    ) -> Result<Self, GpioError> {
        let chip = chip_path(chip);
        let mut b = gpiocdev::Request::builder();
        b.on_chip(&chip).with_consumer(consumer).with_line(line);
        if OUTPUT {
            b.as_output(gpiocdev::line::Value::Inactive);
        } else {
            b.as_input();
        }
        if active_low {
            b.as_active_low();
        }
        let request = b.request().map_err(|e| GpioError::Request {
            chip: chip.clone(),
            line,
            message: e.to_string(),
        })?;
        Ok(Cdev {
            request,
            line,
            chip,
        })
    }

    fn name(&self) -> String {
        format!("GPIO {} line {}", self.chip.display(), self.line)
    }
}

impl DigitalOutput for CdevLine {
    fn set(&mut self, active: bool) -> Result<(), GpioError> {
        let v = if active {
            gpiocdev::line::Value::Active
        } else {
            gpiocdev::line::Value::Inactive
        };
        self.request
            .set_value(self.line, v)
            .map_err(|e| GpioError::Set {
                what: self.name(),
                message: e.to_string(),
            })
    }
    fn describe(&self) -> String {
        self.name()
    }
}

/// A line that is a file holding `0` or `1` (the simulated rig's tree; a
/// legacy sysfs GPIO `value` file works the same way). Written in place at
/// offset 0, without allocating.
pub struct FileLine {
    file: File,
    path: PathBuf,
}

impl FileLine {
    /// Open (creating it if needed) and drive it inactive.
    pub fn open(path: &Path) -> Result<Self, GpioError> {
        let file = OpenOptions::new()
            .write(true)
            .create(true)
            .truncate(false)
            .open(path)
            .map_err(|source| GpioError::File {
                path: path.to_path_buf(),
                source,
            })?;
        let mut l = FileLine {
            file,
            path: path.to_path_buf(),
        };
        l.set(false)?;
        Ok(l)
    }
}

impl DigitalOutput for FileLine {
    fn set(&mut self, active: bool) -> Result<(), GpioError> {
        let b: &[u8] = if active { b"1\n" } else { b"0\n" };
        self.file
            .write_at(b, 0)
            .map(|_| ())
            .map_err(|e| GpioError::Set {
                what: self.describe(),
                message: e.to_string(),
            })
    }
    fn describe(&self) -> String {
        format!("GPIO file {}", self.path.display())
    }
}

/// A test double: records every value set; can be told to fail.
#[derive(Debug, Clone, Default)]
pub struct MockLine {
    inner: Arc<Mutex<MockState>>,
}

#[derive(Debug, Default)]
struct MockState {
    history: Vec<bool>,
    fail: bool,
}

impl MockLine {
    /// Every value set so far, oldest first.
    pub fn history(&self) -> Vec<bool> {
        self.inner
            .lock()
            .map(|s| s.history.clone())
            .unwrap_or_default()
    }
    /// The last value set (`None` if never set).
    pub fn last(&self) -> Option<bool> {
        self.inner
            .lock()
            .ok()
            .and_then(|s| s.history.last().copied())
    }
    /// Make every following `set` fail (or succeed again).
    pub fn set_failing(&self, fail: bool) {
        if let Ok(mut s) = self.inner.lock() {
            s.fail = fail;
        }
    }
}

impl DigitalOutput for MockLine {
    fn set(&mut self, active: bool) -> Result<(), GpioError> {
        let mut s = self.inner.lock().map_err(|_| GpioError::Set {
            what: "mock line".into(),
            message: "poisoned".into(),
        })?;
        if s.fail {
            return Err(GpioError::Set {
                what: "mock line".into(),
                message: "injected failure".into(),
            });
        }
        s.history.push(active);
        Ok(())
    }
    fn describe(&self) -> String {
        "mock line".into()
    }
}

/// A digital input line read once per period. `read` answers *active*
/// (polarity is the implementation's business) and neither allocates nor
/// blocks; a failure is a [`ReadFault`] (`Copy`, no message to format).
pub trait DigitalInput: Send {
    /// Read the line.
    fn read(&mut self) -> Result<bool, ReadFault>;
    /// What the line is, for messages.
    fn describe(&self) -> String;
}

/// Why reading an input line failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ReadFault {
    /// The OS refused the read (a file line).
    #[error("the read failed ({0})")]
    Io(std::io::ErrorKind),
    /// A file line holds neither `0` nor `1` (its first byte; empty: `None`).
    #[error("the file holds {0:?}, not 0 or 1")]
    NotABit(Option<u8>),
    /// The GPIO character device refused the read.
    #[error("the GPIO character device refused the read")]
    Cdev,
}

impl DigitalInput for CdevInput {
    fn read(&mut self) -> Result<bool, ReadFault> {
        match self.request.value(self.line) {
            Ok(v) => Ok(v == gpiocdev::line::Value::Active),
            Err(_) => Err(ReadFault::Cdev),
        }
    }
    fn describe(&self) -> String {
        self.name()
    }
}

/// An input that is a file holding `0` or `1` (the simulated rig's tree; a
/// legacy sysfs GPIO `value` file works the same way), read in place at
/// offset 0 into a stack buffer.
pub struct FileInput {
    file: File,
    path: PathBuf,
}

impl FileInput {
    /// Open the file for reading (it must exist: the simulated tree or the
    /// kernel made it).
    pub fn open(path: &Path) -> Result<Self, GpioError> {
        let file = File::open(path).map_err(|source| GpioError::File {
            path: path.to_path_buf(),
            source,
        })?;
        Ok(FileInput {
            file,
            path: path.to_path_buf(),
        })
    }
}

impl DigitalInput for FileInput {
    fn read(&mut self) -> Result<bool, ReadFault> {
        let mut b = [0u8; 1];
        match self.file.read_at(&mut b, 0) {
            Ok(0) => Err(ReadFault::NotABit(None)),
            Ok(_) => match b[0] {
                b'0' => Ok(false),
                b'1' => Ok(true),
                other => Err(ReadFault::NotABit(Some(other))),
            },
            Err(e) => Err(ReadFault::Io(e.kind())),
        }
    }
    fn describe(&self) -> String {
        format!("GPIO file {}", self.path.display())
    }
}

/// A test double of an input: answers what it is told (a value or a fault).
#[derive(Debug, Clone)]
pub struct MockInput {
    inner: Arc<Mutex<Result<bool, ReadFault>>>,
}

impl Default for MockInput {
    fn default() -> Self {
        MockInput {
            inner: Arc::new(Mutex::new(Ok(false))),
        }
    }
}

impl MockInput {
    /// What every following `read` answers.
    pub fn answer(&self, r: Result<bool, ReadFault>) {
        if let Ok(mut s) = self.inner.lock() {
            *s = r;
        }
    }
}

impl DigitalInput for MockInput {
    fn read(&mut self) -> Result<bool, ReadFault> {
        self.inner
            .lock()
            .map_or(Err(ReadFault::Io(std::io::ErrorKind::Other)), |s| *s)
    }
    fn describe(&self) -> String {
        "mock input".into()
    }
}

/// A chip given by name (`gpiochip0`) is under `/dev`.
fn chip_path(chip: &Path) -> PathBuf {
    if chip.is_absolute() {
        chip.to_path_buf()
    } else {
        Path::new("/dev").join(chip)
    }
}

/// Open the input line a config names.
pub fn open_input(line: &GpioLine, consumer: &str) -> Result<Box<dyn DigitalInput>, GpioError> {
    Ok(match line {
        GpioLine::Cdev {
            chip,
            line,
            active_low,
        } => Box::new(CdevInput::open(chip, *line, *active_low, consumer)?),
        GpioLine::File { file } => Box::new(FileInput::open(file)?),
    })
}

/// Open the line a config names.
pub fn open_line(line: &GpioLine, consumer: &str) -> Result<Box<dyn DigitalOutput>, GpioError> {
    Ok(match line {
        GpioLine::Cdev {
            chip,
            line,
            active_low,
        } => Box::new(CdevLine::open(chip, *line, *active_low, consumer)?),
        GpioLine::File { file } => Box::new(FileLine::open(file)?),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn file_line_writes_in_place() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("enable");
        let mut l = FileLine::open(&p).unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "0\n");
        l.set(true).unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "1\n");
        l.set(false).unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "0\n");
    }

    /// A missing chip is refused naming the chip and the line, for an
    /// output and for an input.
    #[test]
    fn missing_chip_is_a_clear_error() {
        let chip = Path::new("/nonexistent/gpiochip9");
        let output = CdevLine::open(chip, 3, false, "test").err().unwrap();
        let input = CdevInput::open(chip, 22, true, "test").err().unwrap();
        for (e, line) in [
            (output.to_string(), "line 3"),
            (input.to_string(), "line 22"),
        ] {
            assert!(
                e.contains("/nonexistent/gpiochip9") && e.contains(line),
                "{e}"
            );
        }
    }

    #[test]
    fn file_input_reads_the_bit_in_place_and_refuses_anything_else() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("arm");
        assert!(FileInput::open(&p).is_err(), "a missing file is refused");
        std::fs::write(&p, "0\n").unwrap();
        let mut l = FileInput::open(&p).unwrap();
        assert_eq!(l.read(), Ok(false));
        std::fs::write(&p, "1\n").unwrap();
        assert_eq!(l.read(), Ok(true));
        std::fs::write(&p, "x\n").unwrap();
        assert_eq!(l.read(), Err(ReadFault::NotABit(Some(b'x'))));
        std::fs::write(&p, "").unwrap();
        assert_eq!(l.read(), Err(ReadFault::NotABit(None)));
    }

    #[test]
    fn mock_can_fail() {
        let m = MockLine::default();
        let mut l = m.clone();
        l.set(true).unwrap();
        m.set_failing(true);
        assert!(l.set(false).is_err());
        assert_eq!(m.history(), vec![true]);
    }
}
