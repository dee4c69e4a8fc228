//! The Linux IIO backend: converters driven by the kernel's own drivers
//! (e.g. `ti-ads8688`, `ad7606`, `ad5755`), reached through sysfs.
//!
//! IIO semantics: an input channel `N` of a device directory has
//! `in_voltageN_raw`, and a scale and offset either per channel
//! (`in_voltageN_scale`, `in_voltageN_offset`) or shared by the type
//! (`in_voltage_scale`, `in_voltage_offset`). The value in millivolts is
//! `(raw + offset) * scale`; a missing offset is 0, a missing scale is an error
//! (the raw number alone means nothing), and so is a scale that is not a
//! finite, non-zero number or an offset that is not finite (checked when the
//! channel is opened, naming the file). Outputs are the same with `out_`,
//! written as `raw = value / scale - offset`, rounded.
//!
//! Each attribute file is opened once; a cycle reads each input with one
//! `pread` at offset 0 into a stack buffer and parses it without allocating.
//! Errors at run time name the channel (leg and kind) via [`HalError`].
//!
//! ```
//! use hal_linux::iio::IioInput;
//! use hal_traits::{Channel, ChannelKind};
//! let dir = tempfile::tempdir().unwrap();
//! std::fs::write(dir.path().join("in_voltage3_raw"), "40000\n").unwrap();
//! std::fs::write(dir.path().join("in_voltage_scale"), "0.3125\n").unwrap();
//! std::fs::write(dir.path().join("in_voltage_offset"), "-32768\n").unwrap();
//! let ch = IioInput::open(dir.path(), 3, Channel::leg(ChannelKind::Lvdt, 0)).unwrap();
//! assert!((ch.read_mv().unwrap() - 2260.0).abs() < 1e-9);
//! ```

use std::fs::{File, OpenOptions};
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};

use hal_traits::{
    Channel, ChannelKind, FaultKind, HalError, LEGS, LegSensors, SensorFrame, ValveCommand,
    ValveOutputs,
};

use crate::gpio::{DigitalOutput, GpioError, SafetyLines, open_line};
use rig_config::{ChannelRef, IioConfig, IioDeviceRef, RigConfig};

/// Setting up the IIO backend failed.
#[derive(Debug, thiserror::Error)]
pub enum IioError {
    /// A device named in the config is not under the sysfs root.
    #[error("IIO device `{device}` ({wanted}) not found under {}", root.display())]
    DeviceNotFound {
        /// The name the config gives it.
        device: String,
        /// How it was looked for.
        wanted: String,
        /// Where.
        root: PathBuf,
    },
    /// More than one device matches.
    #[error("IIO device `{device}`: {wanted} matches {count} devices under {}; use `label` or `path`", root.display())]
    Ambiguous {
        /// The name the config gives it.
        device: String,
        /// How it was looked for.
        wanted: String,
        /// Where.
        root: PathBuf,
        /// How many matched.
        count: usize,
    },
    /// An attribute file is missing or unreadable.
    #[error("{channel}: cannot open {}: {source}", path.display())]
    Attribute {
        /// The channel it belongs to.
        channel: Channel,
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// An attribute file does not hold a number.
    #[error("{channel}: {} holds {text:?}, not a number", path.display())]
    NotANumber {
        /// The channel it belongs to.
        channel: Channel,
        /// The file.
        path: PathBuf,
        /// What it holds.
        text: String,
    },
    /// A scale attribute is not a finite, non-zero number: every reading
    /// would be 0, infinite or NaN, every output code saturated.
    #[error("{channel}: {} holds {value}, not a usable scale (must be finite and non-zero)", path.display())]
    BadScale {
        /// The channel it belongs to.
        channel: Channel,
        /// The file.
        path: PathBuf,
        /// What it holds.
        value: f64,
    },
    /// An offset attribute is not a finite number.
    #[error("{channel}: {} holds {value}, not a usable offset (must be finite)", path.display())]
    BadOffset {
        /// The channel it belongs to.
        channel: Channel,
        /// The file.
        path: PathBuf,
        /// What it holds.
        value: f64,
    },
    /// The config has no `[iio]` section.
    #[error("the config selects the IIO backend but has no [iio] section")]
    NoSection,
    /// A GPIO line could not be opened.
    #[error(transparent)]
    Gpio(#[from] GpioError),
}

/// Find the device directory a config entry names.
pub fn find_device(root: &Path, name: &str, dev: &IioDeviceRef) -> Result<PathBuf, IioError> {
    if let Some(p) = &dev.path {
        let p = if p.is_absolute() {
            p.clone()
        } else {
            root.join(p)
        };
        return if p.is_dir() {
            Ok(p)
        } else {
            Err(IioError::DeviceNotFound {
                device: name.into(),
                wanted: format!("path {}", p.display()),
                root: root.to_path_buf(),
            })
        };
    }
    let (attr, value) = match (&dev.name, &dev.label) {
        (Some(n), _) => ("name", n.as_str()),
        (None, Some(l)) => ("label", l.as_str()),
        (None, None) => ("name", ""),
    };
    let wanted = format!("{attr} = {value:?}");
    let mut found = Vec::new();
    if let Ok(entries) = std::fs::read_dir(root) {
        for e in entries.flatten() {
            let p = e.path();
            if let Ok(t) = std::fs::read_to_string(p.join(attr))
                && t.trim_end() == value
            {
                found.push(p);
            }
        }
    }
    found.sort();
    match found.len() {
        0 => Err(IioError::DeviceNotFound {
            device: name.into(),
            wanted,
            root: root.to_path_buf(),
        }),
        1 => Ok(found.remove(0)),
        count => Err(IioError::Ambiguous {
            device: name.into(),
            wanted,
            root: root.to_path_buf(),
            count,
        }),
    }
}

fn read_number(channel: Channel, path: &Path) -> Result<f64, IioError> {
    let text = std::fs::read_to_string(path).map_err(|source| IioError::Attribute {
        channel,
        path: path.to_path_buf(),
        source,
    })?;
    text.trim()
        .parse::<f64>()
        .map_err(|_| IioError::NotANumber {
            channel,
            path: path.to_path_buf(),
            text: text.trim().to_string(),
        })
}

/// Scale and offset of channel `n` of type `dir_prefix` (`in_voltage`,
/// `out_voltage`): per channel if present, else shared.
fn scale_offset(
    dev: &Path,
    prefix: &str,
    n: u32,
    channel: Channel,
) -> Result<(f64, f64), IioError> {
    let pick = |what: &str| -> Option<PathBuf> {
        let own = dev.join(format!("{prefix}{n}_{what}"));
        if own.exists() {
            return Some(own);
        }
        let shared = dev.join(format!("{prefix}_{what}"));
        shared.exists().then_some(shared)
    };
    let scale = match pick("scale") {
        Some(p) => {
            let value = read_number(channel, &p)?;
            // 0 or not finite: every reading 0 / NaN, every output code
            // saturated (`raw_for_mv` divides by it).
            if !(value.is_finite() && value != 0.0) {
                return Err(IioError::BadScale {
                    channel,
                    path: p,
                    value,
                });
            }
            value
        }
        None => {
            return Err(IioError::Attribute {
                channel,
                path: dev.join(format!("{prefix}{n}_scale")),
                source: std::io::Error::new(
                    std::io::ErrorKind::NotFound,
                    "no per-channel or shared scale",
                ),
            });
        }
    };
    let offset = match pick("offset") {
        Some(p) => {
            let value = read_number(channel, &p)?;
            if !value.is_finite() {
                return Err(IioError::BadOffset {
                    channel,
                    path: p,
                    value,
                });
            }
            value
        }
        None => 0.0,
    };
    Ok((scale, offset))
}

/// Parse an IIO raw value (an integer, optionally followed by a newline and,
/// in the simulated tree, leftovers of a longer earlier value) from `buf`.
fn parse_raw(buf: &[u8]) -> Option<i64> {
    let end = buf
        .iter()
        .position(|&b| b == b'\n' || b == 0)
        .unwrap_or(buf.len());
    let s = core::str::from_utf8(buf.get(..end)?).ok()?.trim();
    s.parse::<i64>().ok()
}

/// One IIO input channel (`in_voltageN_raw`).
#[derive(Debug)]
pub struct IioInput {
    file: File,
    scale: f64,
    offset: f64,
    channel: Channel,
}

impl IioInput {
    /// Open channel `n` of device directory `dev` and read its scale/offset.
    pub fn open(dev: &Path, n: u32, channel: Channel) -> Result<Self, IioError> {
        let path = dev.join(format!("in_voltage{n}_raw"));
        let file = File::open(&path).map_err(|source| IioError::Attribute {
            channel,
            path: path.clone(),
            source,
        })?;
        let (scale, offset) = scale_offset(dev, "in_voltage", n, channel)?;
        Ok(IioInput {
            file,
            scale,
            offset,
            channel,
        })
    }

    /// Read the channel, millivolts: `(raw + offset) * scale`.
    pub fn read_mv(&self) -> Result<f64, HalError> {
        let mut buf = [0u8; 32];
        let n = self.file.read_at(&mut buf, 0).map_err(|_| HalError::Read {
            channel: self.channel,
            fault: FaultKind::Bus,
        })?;
        let raw = buf.get(..n).and_then(parse_raw).ok_or(HalError::Read {
            channel: self.channel,
            fault: FaultKind::BadData,
        })?;
        Ok((raw as f64 + self.offset) * self.scale)
    }
}

/// One IIO output channel (`out_voltageN_raw`).
///
/// The attribute is opened for each write (one `open`, `write`, `close` on a
/// path prepared at start-up, no allocation): like kernfs after a driver
/// unbind, an attribute that has vanished or been replaced makes the write
/// fail instead of going into a stale file.
#[derive(Debug)]
pub struct IioOutput {
    path: std::ffi::CString,
    scale: f64,
    offset: f64,
    channel: Channel,
}

impl IioOutput {
    /// Check channel `n` of device directory `dev` is writable and read its
    /// scale/offset. If the channel has a `powerdown` attribute, the output is
    /// powered up.
    pub fn open(dev: &Path, n: u32, channel: Channel) -> Result<Self, IioError> {
        let path = dev.join(format!("out_voltage{n}_raw"));
        OpenOptions::new()
            .write(true)
            .open(&path)
            .map_err(|source| IioError::Attribute {
                channel,
                path: path.clone(),
                source,
            })?;
        let (scale, offset) = scale_offset(dev, "out_voltage", n, channel)?;
        let pd = dev.join(format!("out_voltage{n}_powerdown"));
        if pd.exists() {
            std::fs::write(&pd, "0\n").map_err(|source| IioError::Attribute {
                channel,
                path: pd,
                source,
            })?;
        }
        let c = std::ffi::CString::new(path.as_os_str().as_encoded_bytes()).map_err(|_| {
            IioError::Attribute {
                channel,
                path: path.clone(),
                source: std::io::Error::new(
                    std::io::ErrorKind::InvalidInput,
                    "path contains a NUL byte",
                ),
            }
        })?;
        Ok(IioOutput {
            path: c,
            scale,
            offset,
            channel,
        })
    }

    /// The raw code for `mv` millivolts: `mv / scale - offset`, rounded.
    pub fn raw_for_mv(&self, mv: f64) -> i64 {
        (mv / self.scale - self.offset).round() as i64
    }

    /// Write `mv` millivolts.
    pub fn write_mv(&self, mv: f64) -> Result<(), HalError> {
        use nix::fcntl::{OFlag, open};
        use nix::sys::stat::Mode;
        let raw = self.raw_for_mv(mv);
        let mut buf = [0u8; 24];
        let n = format_i64(raw, &mut buf);
        let bytes = buf.get(..n).unwrap_or(&[]);
        let err = HalError::Write {
            channel: self.channel,
            fault: FaultKind::Bus,
        };
        let fd = open(
            self.path.as_c_str(),
            OFlag::O_WRONLY | OFlag::O_CLOEXEC,
            Mode::empty(),
        )
        .map_err(|_| err)?;
        match nix::unistd::write(&fd, bytes) {
            Ok(w) if w == n => Ok(()),
            _ => Err(err),
        }
    }
}

/// Format `v` as decimal plus `\n` into `buf`, returning the length.
fn format_i64(v: i64, buf: &mut [u8; 24]) -> usize {
    let mut digits = [0u8; 20];
    let mut n = 0;
    let neg = v < 0;
    let mut u = v.unsigned_abs();
    loop {
        if let Some(d) = digits.get_mut(n) {
            *d = b'0' + (u % 10) as u8;
        }
        n += 1;
        u /= 10;
        if u == 0 || n >= digits.len() {
            break;
        }
    }
    let mut len = 0;
    if neg {
        buf[0] = b'-';
        len = 1;
    }
    for i in (0..n).rev() {
        if let (Some(b), Some(d)) = (buf.get_mut(len), digits.get(i)) {
            *b = *d;
        }
        len += 1;
    }
    if let Some(b) = buf.get_mut(len) {
        *b = b'\n';
    }
    len + 1
}

/// The rig on IIO: six LVDT and six Hall inputs, six valve outputs, the
/// valve-enable and heartbeat lines. However it goes (normal end, error,
/// panic unwinding), a dropped rig makes its outputs safe: every valve null,
/// then the enable off, each attempted whatever the other did.
pub struct IioRig {
    lvdt: [IioInput; LEGS],
    hall: [IioInput; LEGS],
    hall_v_per_a: [f64; LEGS],
    valves: [IioOutput; LEGS],
    supply: Option<([IioInput; LEGS], rig_config::SupplyPressureConfig)>,
    chamber: Option<ChamberInputs>,
    lines: SafetyLines,
}

/// The chamber transducers: cap side, rod side, their law.
struct ChamberInputs {
    cap: [IioInput; LEGS],
    rod: [IioInput; LEGS],
    transducer: rig_config::PressureTransducer,
}

impl std::fmt::Debug for IioRig {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("IioRig")
            .field("enable", &self.lines.describe())
            .finish_non_exhaustive()
    }
}

impl IioRig {
    /// Open every channel the config names, with the GPIO lines from the
    /// config. Valves are written to 0 V and the enable is left off.
    pub fn open(cfg: &RigConfig) -> Result<IioRig, IioError> {
        let enable = open_line(&cfg.gpio.valve_enable, "afc-rig valve enable")?;
        let heartbeat = match &cfg.gpio.heartbeat {
            Some(l) => Some(open_line(l, "afc-rig heartbeat")?),
            None => None,
        };
        Self::open_with_lines(cfg, enable, heartbeat)
    }

    /// As [`IioRig::open`], with the digital outputs supplied (tests).
    pub fn open_with_lines(
        cfg: &RigConfig,
        enable: Box<dyn DigitalOutput>,
        heartbeat: Option<Box<dyn DigitalOutput>>,
    ) -> Result<IioRig, IioError> {
        let lines = SafetyLines::new(enable, heartbeat)?;
        let iio: &IioConfig = cfg.iio.as_ref().ok_or(IioError::NoSection)?;
        let dev = |name: &str| -> Result<PathBuf, IioError> {
            let r = iio
                .devices
                .get(name)
                .ok_or_else(|| IioError::DeviceNotFound {
                    device: name.into(),
                    wanted: "an entry in [iio.devices]".into(),
                    root: iio.sysfs_root.clone(),
                })?;
            find_device(&iio.sysfs_root, name, r)
        };
        let open = |kind, refs: [&ChannelRef; LEGS]| open_inputs(kind, refs, &dev);
        let lvdt = open(ChannelKind::Lvdt, cfg.legs.each_ref().map(|l| &l.lvdt))?;
        let hall = open(ChannelKind::Hall, cfg.legs.each_ref().map(|l| &l.hall))?;
        let valves = open_valves(cfg, &dev)?;
        let supply = match &cfg.supply_pressure {
            Some(sp) => Some((
                open(ChannelKind::Supply, sp.channels.each_ref())?,
                sp.clone(),
            )),
            None => None,
        };
        let chamber = match &cfg.chamber_pressure {
            Some(cp) => Some(ChamberInputs {
                cap: open(ChannelKind::Pressure, cp.cap.each_ref())?,
                rod: open(ChannelKind::Pressure, cp.rod.each_ref())?,
                transducer: cp.transducer,
            }),
            None => None,
        };
        let rig = IioRig {
            lvdt,
            hall,
            hall_v_per_a: cfg.legs.clone().map(|l| l.hall_v_per_a),
            valves,
            supply,
            chamber,
            lines,
        };
        null_valves(&rig.valves)?;
        Ok(rig)
    }
}

/// The six valve outputs, leg `i` on `legs[i].valve`; `dev` finds a
/// device's directory.
fn open_valves(
    cfg: &RigConfig,
    dev: &dyn Fn(&str) -> Result<PathBuf, IioError>,
) -> Result<[IioOutput; LEGS], IioError> {
    let mut valves = Vec::with_capacity(LEGS);
    for (i, leg) in cfg.legs.iter().enumerate() {
        valves.push(IioOutput::open(
            &dev(&leg.valve.device)?,
            leg.valve.channel,
            Channel::leg(ChannelKind::Valve, i),
        )?);
    }
    Ok(match valves.try_into() {
        Ok(a) => a,
        Err(_) => unreachable!("six legs are pushed above"),
    })
}

/// Valves to null before anything else can happen: every channel, even
/// after one fails; the first failure is reported.
fn null_valves(valves: &[IioOutput; LEGS]) -> Result<(), IioError> {
    let mut first = Ok(());
    for v in valves {
        if v.write_mv(0.0).is_err() && first.is_ok() {
            first = Err(IioError::Attribute {
                channel: v.channel,
                path: PathBuf::from(format!("out_voltage_raw of {}", v.channel)),
                source: std::io::Error::other("cannot write null command"),
            });
        }
    }
    first
}

/// One input per leg, leg `i` on `refs[i]`, of `kind`; `dev` finds a
/// device's directory.
fn open_inputs(
    kind: ChannelKind,
    refs: [&ChannelRef; LEGS],
    dev: &dyn Fn(&str) -> Result<PathBuf, IioError>,
) -> Result<[IioInput; LEGS], IioError> {
    let mut inputs = Vec::with_capacity(LEGS);
    for (i, c) in refs.iter().enumerate() {
        inputs.push(IioInput::open(
            &dev(&c.device)?,
            c.channel,
            Channel::leg(kind, i),
        )?);
    }
    match inputs.try_into() {
        Ok(a) => Ok(a),
        Err(_) => unreachable!("one input per leg is pushed above"),
    }
}

impl IioRig {
    /// The chamber pressures `(P1, P2)`, Pa, when the rig has them.
    fn read_chamber(&self) -> Result<Option<[(f64, f64); LEGS]>, HalError> {
        let Some(c) = &self.chamber else {
            return Ok(None);
        };
        let t = c.transducer;
        let mut p = [(0.0, 0.0); LEGS];
        for ((o, cap), rod) in p.iter_mut().zip(c.cap.iter()).zip(c.rod.iter()) {
            *o = (
                t.pressure_pa(cap.read_mv()? * 1e-3),
                t.pressure_pa(rod.read_mv()? * 1e-3),
            );
        }
        Ok(Some(p))
    }

    /// The supply pressures, Pa, when the rig has them.
    fn read_supply(&self) -> Result<Option<[f64; LEGS]>, HalError> {
        let Some((inputs, sp)) = &self.supply else {
            return Ok(None);
        };
        let mut p = [0.0; LEGS];
        for (o, ch) in p.iter_mut().zip(inputs.iter()) {
            *o = sp.transducer.pressure_pa(ch.read_mv()? * 1e-3);
        }
        Ok(Some(p))
    }
}

impl LegSensors for IioRig {
    fn capabilities(&self) -> hal_traits::Capabilities {
        hal_traits::Capabilities::pressures(self.chamber.is_some(), self.supply.is_some())
    }

    /// The LVDT, Hall and configured pressure inputs, one sysfs read each;
    /// the first failed input is returned (those read before it hold this
    /// period's values).
    fn read(&mut self, frame: &mut SensorFrame) -> Result<(), HalError> {
        for (o, ch) in frame.lvdt_v.iter_mut().zip(self.lvdt.iter()) {
            *o = ch.read_mv()? * 1e-3;
        }
        let hall = self.hall.iter().zip(self.hall_v_per_a.iter());
        for (a, (ch, k)) in frame.hall_a.iter_mut().zip(hall) {
            *a = ch.read_mv()? * 1e-3 / k;
        }
        frame.chamber_pa = self.read_chamber()?;
        frame.supply_pa = self.read_supply()?;
        Ok(())
    }
}

impl ValveOutputs for IioRig {
    /// Every channel is written even when one fails, so a null command
    /// (`make_safe`) still reaches the legs wired after a broken one; the
    /// first failure is returned.
    fn write_valves(&mut self, cmd: &ValveCommand) -> Result<(), HalError> {
        let mut first = Ok(());
        for (v, ch) in cmd.volts().iter().zip(self.valves.iter()) {
            let r = ch.write_mv(v * 1e3);
            if first.is_ok() {
                first = r;
            }
        }
        first
    }

    fn set_valve_enable(&mut self, enabled: bool) -> Result<(), HalError> {
        self.lines.set_enable(enabled)
    }

    fn heartbeat(&mut self) -> Result<(), HalError> {
        self.lines.heartbeat()
    }
}

/// Valves null, then enable off, errors ignored (there is no one to report
/// them to); see [`IioRig`].
impl crate::SafeOnDrop for IioRig {}

impl Drop for IioRig {
    fn drop(&mut self) {
        let _ = self.write_valves(&ValveCommand::NULL);
        let _ = self.set_valve_enable(false);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gpio::MockLine;
    use std::fs;

    /// A fake sysfs tree like the kernel's ti-ads8688 (in: raw, shared scale
    /// and offset) and ad5755-like DACs (out: raw, per-channel scale, offset).
    fn tree(root: &Path) {
        let mk = |dev: &str, name: &str, label: &str| {
            let d = root.join(dev);
            fs::create_dir_all(&d).unwrap();
            fs::write(d.join("name"), format!("{name}\n")).unwrap();
            fs::write(d.join("label"), format!("{label}\n")).unwrap();
            d
        };
        for (dev, label) in [("iio:device0", "lvdt"), ("iio:device1", "hall")] {
            let d = mk(dev, "ads8688", label);
            fs::write(d.join("in_voltage_scale"), "0.312500000\n").unwrap();
            fs::write(d.join("in_voltage_offset"), "-32768\n").unwrap();
            for n in 0..8 {
                fs::write(d.join(format!("in_voltage{n}_raw")), "32768\n").unwrap();
            }
        }
        // Supply transducers on a unipolar 0..10.24 V ADS8688.
        let d = mk("iio:device4", "ads8688", "supply");
        fs::write(d.join("in_voltage_scale"), "0.156250000\n").unwrap();
        fs::write(d.join("in_voltage_offset"), "0\n").unwrap();
        for n in 0..8 {
            fs::write(d.join(format!("in_voltage{n}_raw")), "25600\n").unwrap();
        }
        for (dev, label) in [("iio:device2", "valves"), ("iio:device3", "valves2")] {
            let d = mk(dev, "ad5755", label);
            for n in 0..4 {
                fs::write(d.join(format!("out_voltage{n}_raw")), "0\n").unwrap();
                fs::write(d.join(format!("out_voltage{n}_scale")), "0.305175781\n").unwrap();
                fs::write(d.join(format!("out_voltage{n}_offset")), "-32768\n").unwrap();
                fs::write(d.join(format!("out_voltage{n}_powerdown")), "1\n").unwrap();
            }
        }
    }

    fn config(root: &Path) -> RigConfig {
        let text = fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../configs/rig.toml"
        ))
        .unwrap();
        let text = text.replacen(
            "sysfs_root = \"/sys/bus/iio/devices\"",
            &format!("sysfs_root = {:?}", root),
            1,
        );
        RigConfig::from_str(&text, Path::new("/tmp/rig.toml")).unwrap()
    }

    fn open(root: &Path) -> (IioRig, MockLine, MockLine) {
        let en = MockLine::default();
        let hb = MockLine::default();
        let rig = IioRig::open_with_lines(
            &config(root),
            Box::new(en.clone()),
            Some(Box::new(hb.clone())),
        )
        .unwrap();
        (rig, en, hb)
    }

    #[test]
    fn reads_apply_iio_scale_and_offset() {
        let d = tempfile::tempdir().unwrap();
        tree(d.path());
        // Leg 2's LVDT is adc_lvdt channel 1; leg 4's Hall is adc_hall channel 3.
        fs::write(d.path().join("iio:device0/in_voltage1_raw"), "65535\n").unwrap();
        fs::write(d.path().join("iio:device1/in_voltage3_raw"), "0\n").unwrap();
        let (mut rig, _, _) = open(d.path());
        // Supply: 25600 codes x 0.15625 mV = 4 V = 100 bar at 25 bar/V; leg 5
        // (channel 4) reads 640 codes = 0.1 V = 2.5 bar.
        fs::write(d.path().join("iio:device4/in_voltage4_raw"), "640\n").unwrap();
        let mut frame = SensorFrame::default();
        rig.read(&mut frame).unwrap();
        let v = frame.lvdt_v;
        assert!(
            (v[1] - (65535.0 - 32768.0) * 0.3125e-3).abs() < 1e-12,
            "{v:?}"
        );
        assert_eq!(v[0], 0.0);
        let v = frame.hall_a;
        // hall_v_per_a = 1: -10.24 V -> -10.24 A.
        assert!((v[3] + 10.24).abs() < 1e-12, "{v:?}");
        let v = frame.supply_pa.unwrap();
        for (i, p) in v.iter().enumerate() {
            let want = if i == 4 { 2.5e5 } else { 100e5 };
            assert!((p - want).abs() < 1e-6, "{v:?}");
        }
    }

    #[test]
    fn without_supply_transducers_the_backend_says_so() {
        let d = tempfile::tempdir().unwrap();
        tree(d.path());
        let mut cfg = config(d.path());
        cfg.supply_pressure = None;
        let mut rig = IioRig::open_with_lines(&cfg, Box::new(MockLine::default()), None).unwrap();
        let mut frame = SensorFrame::default();
        rig.read(&mut frame).unwrap();
        assert_eq!(frame.supply_pa, None);
        assert!(!rig.capabilities().supply_pressures);
        let (mut rig, _, _) = open(d.path());
        assert!(rig.capabilities().supply_pressures);
        rig.read(&mut frame).unwrap();
        assert!(frame.supply_pa.is_some());
    }

    #[test]
    fn per_channel_scale_wins_over_shared() {
        let d = tempfile::tempdir().unwrap();
        tree(d.path());
        fs::write(d.path().join("iio:device0/in_voltage0_scale"), "1.0\n").unwrap();
        fs::write(d.path().join("iio:device0/in_voltage0_offset"), "0\n").unwrap();
        fs::write(d.path().join("iio:device0/in_voltage0_raw"), "1500\n").unwrap();
        let (mut rig, _, _) = open(d.path());
        let mut frame = SensorFrame::default();
        rig.read(&mut frame).unwrap();
        assert!((frame.lvdt_v[0] - 1.5).abs() < 1e-12);
    }

    #[test]
    fn writes_valve_codes_and_nulls_on_open() {
        let d = tempfile::tempdir().unwrap();
        tree(d.path());
        fs::write(d.path().join("iio:device3/out_voltage1_raw"), "12345\n").unwrap();
        let (mut rig, en, _) = open(d.path());
        let raw = |dev: &str, n: u32| {
            fs::read_to_string(d.path().join(format!("{dev}/out_voltage{n}_raw"))).unwrap()
        };
        // Opened: all null (raw 32768 = 0 mV with offset -32768), powered up, enable off.
        assert_eq!(parse_raw(raw("iio:device3", 1).as_bytes()), Some(32768));
        assert_eq!(
            fs::read_to_string(d.path().join("iio:device2/out_voltage0_powerdown")).unwrap(),
            "0\n"
        );
        assert_eq!(en.history(), vec![false]);
        let cmd = ValveCommand::new([10.0, -10.0, 5.0, 0.0, -2.5, 1e-4]).unwrap();
        rig.write_valves(&cmd).unwrap();
        let scale = 0.305175781;
        let expect = |mv: f64| (mv / scale + 32768.0).round() as i64;
        assert_eq!(
            parse_raw(raw("iio:device2", 0).as_bytes()),
            Some(expect(10_000.0))
        );
        assert_eq!(
            parse_raw(raw("iio:device2", 1).as_bytes()),
            Some(expect(-10_000.0))
        );
        assert_eq!(
            parse_raw(raw("iio:device2", 2).as_bytes()),
            Some(expect(5_000.0))
        );
        assert_eq!(
            parse_raw(raw("iio:device3", 0).as_bytes()),
            Some(expect(-2_500.0))
        );
        assert_eq!(parse_raw(raw("iio:device3", 1).as_bytes()), Some(32768));
        // Shorter value written over a longer one: the first line is the value.
        assert_eq!(expect(-10_000.0), 0);
        rig.set_valve_enable(true).unwrap();
        assert_eq!(en.last(), Some(true));
    }

    /// Dropping the rig nulls every valve it can and switches the enable
    /// off, a broken valve channel notwithstanding.
    #[test]
    fn a_dropped_rig_leaves_the_valves_null_and_the_enable_off() {
        let d = tempfile::tempdir().unwrap();
        tree(d.path());
        let (mut rig, en, _) = open(d.path());
        let raw = |dev: &str, n: u32| {
            let p = d.path().join(format!("{dev}/out_voltage{n}_raw"));
            parse_raw(fs::read_to_string(p).unwrap_or_default().as_bytes())
        };
        let outputs = [(2, 0), (2, 1), (2, 2), (2, 3), (3, 0), (3, 1)];
        rig.write_valves(&ValveCommand::new([5.0; LEGS]).unwrap())
            .unwrap();
        rig.set_valve_enable(true).unwrap();
        for &(dev, n) in &outputs {
            assert_ne!(raw(&format!("iio:device{dev}"), n), Some(32768));
        }
        // Leg 1's DAC channel breaks before the drop.
        let broken = d.path().join("iio:device2/out_voltage0_raw");
        fs::remove_file(&broken).unwrap();
        fs::create_dir(&broken).unwrap();
        drop(rig);
        for &(dev, n) in &outputs[1..] {
            assert_eq!(
                raw(&format!("iio:device{dev}"), n),
                Some(32768),
                "{dev}/{n}"
            );
        }
        assert_eq!(en.history(), vec![false, true, false]);
    }

    #[test]
    fn heartbeat_toggles() {
        let d = tempfile::tempdir().unwrap();
        tree(d.path());
        let (mut rig, _, hb) = open(d.path());
        for _ in 0..4 {
            rig.heartbeat().unwrap();
        }
        assert_eq!(hb.history(), vec![true, false, true, false]);
    }

    #[test]
    fn garbage_names_the_channel() {
        let d = tempfile::tempdir().unwrap();
        tree(d.path());
        let (mut rig, _, _) = open(d.path());
        fs::write(d.path().join("iio:device0/in_voltage4_raw"), "nan\n").unwrap();
        let e = rig.read(&mut SensorFrame::default()).unwrap_err();
        assert_eq!(
            e,
            HalError::Read {
                channel: Channel::leg(ChannelKind::Lvdt, 4),
                fault: FaultKind::BadData
            }
        );
        assert_eq!(
            e.to_string(),
            "reading the LVDT channel of leg 5 failed: device returned malformed data"
        );
    }

    #[test]
    fn write_failure_names_the_channel() {
        let d = tempfile::tempdir().unwrap();
        tree(d.path());
        let (mut rig, _, _) = open(d.path());
        // The DAC channel of leg 6 disappears (replaced by a directory, as the
        // simulated tree does to inject a DAC fault).
        let p = d.path().join("iio:device3/out_voltage1_raw");
        fs::remove_file(&p).unwrap();
        fs::create_dir(&p).unwrap();
        let e = rig.write_valves(&ValveCommand::NULL).unwrap_err();
        assert_eq!(
            e,
            HalError::Write {
                channel: Channel::leg(ChannelKind::Valve, 5),
                fault: FaultKind::Bus
            }
        );
    }

    #[test]
    fn a_failing_channel_does_not_stop_the_later_ones() {
        let d = tempfile::tempdir().unwrap();
        tree(d.path());
        let (mut rig, _, _) = open(d.path());
        let raw = |dev: &str, n: u32| {
            parse_raw(
                fs::read_to_string(d.path().join(format!("{dev}/out_voltage{n}_raw")))
                    .unwrap()
                    .as_bytes(),
            )
        };
        rig.write_valves(&ValveCommand::new([1.0, 2.0, 3.0, 4.0, 5.0, 6.0]).unwrap())
            .unwrap();
        assert_ne!(raw("iio:device3", 0), Some(32768));
        assert_ne!(raw("iio:device3", 1), Some(32768));
        // Leg 4's DAC channel (dac_valves channel 3) goes away, as the
        // simulated tree's `dac-error:4` does it.
        let p = d.path().join("iio:device2/out_voltage3_raw");
        fs::remove_file(&p).unwrap();
        fs::create_dir(&p).unwrap();
        let e = rig.write_valves(&ValveCommand::NULL).unwrap_err();
        assert_eq!(
            e,
            HalError::Write {
                channel: Channel::leg(ChannelKind::Valve, 3),
                fault: FaultKind::Bus
            }
        );
        // Every other leg, before and after the failing one, reads null.
        for (dev, n) in [
            ("iio:device2", 0),
            ("iio:device2", 1),
            ("iio:device2", 2),
            ("iio:device3", 0),
            ("iio:device3", 1),
        ] {
            assert_eq!(raw(dev, n), Some(32768), "{dev} channel {n}");
        }
        // And a second failure later on: the first one is reported.
        let p = d.path().join("iio:device3/out_voltage1_raw");
        fs::remove_file(&p).unwrap();
        fs::create_dir(&p).unwrap();
        let e = rig
            .write_valves(&ValveCommand::new([1.0; 6]).unwrap())
            .unwrap_err();
        assert_eq!(
            e,
            HalError::Write {
                channel: Channel::leg(ChannelKind::Valve, 3),
                fault: FaultKind::Bus
            }
        );
        assert_ne!(raw("iio:device3", 0), Some(32768));
    }

    /// A scale file holding `text` (shared by the LVDT ADC) refused at open.
    fn bad_attribute(file: &str, text: &str) -> String {
        let d = tempfile::tempdir().unwrap();
        tree(d.path());
        fs::write(d.path().join("iio:device0").join(file), text).unwrap();
        IioRig::open_with_lines(&config(d.path()), Box::new(MockLine::default()), None)
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn non_finite_or_zero_scale_and_non_finite_offset_are_refused() {
        for text in ["nan\n", "inf\n", "-inf\n", "0\n", "-0.0\n", "0.000\n"] {
            let e = bad_attribute("in_voltage_scale", text);
            assert!(
                e.contains("LVDT channel of leg 1")
                    && e.contains("iio:device0/in_voltage_scale")
                    && e.contains("not a usable scale"),
                "{text:?}: {e}"
            );
        }
        for text in ["nan\n", "inf\n", "-inf\n"] {
            let e = bad_attribute("in_voltage_offset", text);
            assert!(
                e.contains("LVDT channel of leg 1")
                    && e.contains("iio:device0/in_voltage_offset")
                    && e.contains("not a usable offset"),
                "{text:?}: {e}"
            );
        }
        // A per-channel output scale too, and the open of an input alone.
        let d = tempfile::tempdir().unwrap();
        tree(d.path());
        fs::write(d.path().join("iio:device3/out_voltage1_scale"), "NaN\n").unwrap();
        let e = IioRig::open_with_lines(&config(d.path()), Box::new(MockLine::default()), None)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("valve channel of leg 6") && e.contains("out_voltage1_scale"),
            "{e}"
        );
        fs::write(d.path().join("iio:device0/in_voltage_scale"), "0\n").unwrap();
        let e = IioInput::open(
            &d.path().join("iio:device0"),
            2,
            Channel::leg(ChannelKind::Lvdt, 2),
        )
        .unwrap_err();
        assert!(matches!(e, IioError::BadScale { .. }), "{e}");
        // A negative scale is a real (inverting) one, and an offset of 0 is fine.
        fs::write(d.path().join("iio:device0/in_voltage_scale"), "-0.3125\n").unwrap();
        fs::write(d.path().join("iio:device0/in_voltage_offset"), "0\n").unwrap();
        fs::write(d.path().join("iio:device0/in_voltage2_raw"), "100\n").unwrap();
        let ch = IioInput::open(
            &d.path().join("iio:device0"),
            2,
            Channel::leg(ChannelKind::Lvdt, 2),
        )
        .unwrap();
        assert!((ch.read_mv().unwrap() + 31.25).abs() < 1e-12);
    }

    #[test]
    fn setup_errors_name_device_and_file() {
        let d = tempfile::tempdir().unwrap();
        tree(d.path());
        fs::remove_file(d.path().join("iio:device1/in_voltage_scale")).unwrap();
        let e = IioRig::open_with_lines(&config(d.path()), Box::new(MockLine::default()), None)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("Hall channel of leg 1") && e.contains("in_voltage0_scale"),
            "{e}"
        );

        fs::remove_dir_all(d.path().join("iio:device3")).unwrap();
        let e = find_device(
            d.path(),
            "dac_valves_2",
            &IioDeviceRef {
                name: None,
                label: Some("valves2".into()),
                path: None,
            },
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("dac_valves_2") && e.contains("label = \"valves2\""),
            "{e}"
        );
        // Three ADS8688: the name is ambiguous.
        let e = find_device(
            d.path(),
            "adc",
            &IioDeviceRef {
                name: Some("ads8688".into()),
                label: None,
                path: None,
            },
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("matches 3 devices"), "{e}");
    }

    #[test]
    fn raw_parsing_and_formatting() {
        assert_eq!(parse_raw(b"123\n"), Some(123));
        assert_eq!(parse_raw(b"-5\n34\n"), Some(-5));
        assert_eq!(parse_raw(b" 7 "), Some(7));
        assert_eq!(parse_raw(b"x"), None);
        assert_eq!(parse_raw(b""), None);
        for v in [0i64, 1, -1, 65535, -32768, i64::MAX, i64::MIN + 1] {
            let mut b = [0u8; 24];
            let n = format_i64(v, &mut b);
            assert_eq!(std::str::from_utf8(&b[..n]).unwrap(), format!("{v}\n"));
        }
    }
}
