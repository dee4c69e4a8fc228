//! Hardware in the loop without hardware: the simulated plant (`hal-sim`)
//! served as a fake IIO sysfs tree, stepping in lock-step with the loop.
//!
//! The tree mimics the kernel's: `iio:deviceN/` directories with `name`,
//! `label`, `in_voltageN_raw` + shared `in_voltage_scale` / `in_voltage_offset`
//! (an ADS8688 on +-10.24 V: 0.3125 mV per code, offset -32768) and
//! `out_voltageN_raw` + `_scale` / `_offset` (a 16-bit +-10 V DAC), plus
//! files for the valve-enable and heartbeat lines and, when `rig.toml` has
//! `gpio.arm`, the arm input (`gpio/arm`, created `0`: open; writing `1`
//! closes it). The rig binary runs against it unmodified; only its
//! `rig.toml` differs (see [`hil_rig_toml`]): the sysfs root, the GPIO lines
//! as files, and `realtime.lockstep_socket`.
//!
//! Lock-step protocol on a Unix stream socket: at each period boundary the
//! loop's [`LockstepClock`] sends one byte; the server reads the valve,
//! enable and heartbeat files, advances the plant one control period, writes
//! the new sensor values, applies injections due at the new tick, and answers
//! `k` and the wake-up's missed periods (u32) and lateness (u32, us), little
//! endian (`e` alone if the plant failed). A clock stall or jitter injection
//! advances the plant through the missed periods before it answers, the
//! loop's outputs as it left them: what a real plant does while the loop
//! sleeps. The rig's external heartbeat watchdog (`gpio.watchdog_timeout_s`)
//! is modelled in the plant ([`SimRig::set_watchdog_timeout_s`]): the server
//! feeds it each time the heartbeat file changes. When the loop disconnects
//! with the valves still live (killed), the server keeps stepping until the
//! watchdog has opened, and a little longer, so the trace shows it. Sensor files are rewritten in place (the loop
//! keeps them open, as sysfs allows); valve files are opened per write by the
//! loop, so replacing one by a directory makes the next write fail: that is
//! how a DAC fault is injected.

use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::io::{Read, Write};
use std::os::unix::fs::FileExt;
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use hal_sim::{SensorFault, SimRig};
use hal_traits::{
    Channel, ChannelKind, FaultKind, HalError, LEGS, LegSensors, SensorFrame, Tick, TimeBase,
    ValveCommand, ValveOutputs,
};

use rig_config::{ChannelRef, GpioLine, IioDeviceRef, RigConfig};

/// Input scale of the fake ADCs, mV per code (ADS8688 +-10.24 V).
pub const IN_SCALE_MV: f64 = 0.3125;
/// Input offset, codes.
pub const IN_OFFSET: f64 = -32768.0;
/// Output scale of the fake DACs, mV per code (+-10 V over 16 bits).
pub const OUT_SCALE_MV: f64 = 20_000.0 / 65_536.0;
/// Output offset, codes.
pub const OUT_OFFSET: f64 = -32768.0;
/// Scale of the reference-length device (a laser / encoder transducer per
/// leg, for calibration): 0.001 mV per code, so 1 um per code at 1 m/V.
pub const REF_SCALE_MV: f64 = 0.001;

/// The factor of an `lvdt-noise` injection on the LVDT's white noise.
pub const NOISY_LVDT_FACTOR: f64 = 5.0;

/// The drive of a valve stuck open ([`Injection::ValveStuckOpen`]), V.
pub const STUCK_OPEN_V: f64 = 3.0;

/// A fault to inject into the served plant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Injection {
    /// An LVDT reading freezes.
    LvdtStuck(usize),
    /// An LVDT reads NaN (served as `nan`, which no IIO driver would print:
    /// the loop must refuse it).
    LvdtNan(usize),
    /// A leg's valve output stops accepting writes.
    DacWriteError(usize),
    /// A leg loses its supply pressure.
    SupplyLost(usize),
    /// A leg's valve drive sticks at [`STUCK_OPEN_V`] whatever the loop
    /// writes (a failed amplifier or DAC channel): the enable line and the
    /// watchdog's relay still cut it.
    ValveStuckOpen(usize),
    /// An LVDT's white noise becomes [`NOISY_LVDT_FACTOR`] times
    /// `plant.toml`'s.
    LvdtNoisy(usize),
    /// The loop's clock stalls once for this long, s: the wake-up comes this
    /// late, the plant runs through the missed periods on the held outputs.
    ClockStall(f64),
    /// From now on every wake-up is late by a uniform pseudo-random time in
    /// `[0, max]`, s (a lateness over a period misses periods).
    ClockJitter(f64),
}

impl Injection {
    /// Parse `lvdt-stuck:3`, `lvdt-nan:3`, `lvdt-noise:3`, `dac-error:3`, `supply-lost:3`,
    /// `valve-stuck:3`
    /// (legs 1..6 as people number them), `clock-stall:MS` and
    /// `clock-jitter:MS` (milliseconds, 0..600000).
    pub fn parse(s: &str) -> Option<Injection> {
        let (kind, arg) = s.split_once(':')?;
        if let Some(clock) = match kind.trim() {
            "clock-stall" => Some(Injection::ClockStall as fn(f64) -> Injection),
            "clock-jitter" => Some(Injection::ClockJitter as fn(f64) -> Injection),
            _ => None,
        } {
            let ms: f64 = arg.trim().parse().ok()?;
            return (0.0..=600_000.0).contains(&ms).then(|| clock(ms * 1e-3));
        }
        let leg: usize = arg.trim().parse().ok()?;
        if !(1..=LEGS).contains(&leg) {
            return None;
        }
        let l = leg - 1;
        Some(match kind.trim() {
            "lvdt-stuck" => Injection::LvdtStuck(l),
            "lvdt-nan" => Injection::LvdtNan(l),
            "lvdt-noise" => Injection::LvdtNoisy(l),
            "dac-error" => Injection::DacWriteError(l),
            "supply-lost" => Injection::SupplyLost(l),
            "valve-stuck" => Injection::ValveStuckOpen(l),
            _ => return None,
        })
    }
}

/// One served period: what the loop wrote and what the plant truly did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TraceRow {
    /// Plant tick after the step.
    pub tick: u64,
    /// Time, s.
    pub t_s: f64,
    /// Whether the loop asked for this period (false: a period it missed in
    /// a stall, or one after it left).
    pub loop_served: bool,
    /// Valve enable as the loop left it before the step.
    pub enabled: bool,
    /// Whether the spools saw the enable after the step: the enable line on
    /// and the watchdog's relay closed.
    pub valves_live: bool,
    /// Valve commands as written by the loop (volts from the raw codes).
    pub valve_v: [f64; LEGS],
    /// Whether each valve file could be read (false after a DAC fault).
    pub valve_ok: [bool; LEGS],
    /// True leg lengths after the step, m.
    pub true_leg_m: [f64; LEGS],
    /// True pose after the step.
    pub true_pose: [f64; 6],
}

/// The server could not run.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    /// A file or socket operation failed.
    #[error("{what}: {source}")]
    Io {
        /// What was being done.
        what: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// The config does not fit a simulated tree.
    #[error("{0}")]
    Config(String),
    /// The loop did not connect in time.
    #[error("no loop connected to {} within {timeout_s} s", path.display())]
    NoClient {
        /// The socket.
        path: PathBuf,
        /// The wait, s.
        timeout_s: f64,
    },
}

fn io(what: impl Into<String>) -> impl FnOnce(std::io::Error) -> ServeError {
    let what = what.into();
    move |source| ServeError::Io { what, source }
}

/// Device directory names for the devices of `cfg` (by config name), in the
/// tree under `root`.
fn device_dir(root: &Path, index: usize, r: &IioDeviceRef) -> PathBuf {
    match &r.path {
        Some(p) if p.is_absolute() => p.clone(),
        Some(p) => root.join(p),
        None => root.join(format!("iio:device{index}")),
    }
}

/// Build the rig config for a tree at `tree`: the shipped `rig.toml` text with
/// the IIO backend, `sysfs_root` = the tree, the GPIO lines as files in the
/// tree, `realtime.lockstep_socket`, `allow_unprivileged = true`, and the
/// calibration file at `calibration` (absolute).
pub fn hil_rig_toml(shipped: &str, tree: &Path, calibration: &Path) -> Result<String, ServeError> {
    let mut t: toml::Table =
        toml::from_str(shipped).map_err(|e| ServeError::Config(format!("rig.toml: {e}")))?;
    let s = |p: &Path| toml::Value::String(p.display().to_string());
    t.insert("backend".into(), toml::Value::String("iio".into()));
    let iio = t
        .get_mut("iio")
        .and_then(|v| v.as_table_mut())
        .ok_or_else(|| ServeError::Config("rig.toml has no [iio] section".into()))?;
    iio.insert("sysfs_root".into(), s(tree));
    if let Some(devs) = iio.get_mut("devices").and_then(|v| v.as_table_mut()) {
        let mut r = toml::Table::new();
        r.insert("label".into(), toml::Value::String("reference".into()));
        devs.insert("reference".into(), toml::Value::Table(r));
    }
    let gpio = t
        .get_mut("gpio")
        .and_then(|v| v.as_table_mut())
        .ok_or_else(|| ServeError::Config("rig.toml has no [gpio] section".into()))?;
    let file = |p: PathBuf| {
        let mut m = toml::Table::new();
        m.insert("file".into(), toml::Value::String(p.display().to_string()));
        toml::Value::Table(m)
    };
    gpio.insert("valve_enable".into(), file(tree.join("gpio/valve_enable")));
    gpio.insert("heartbeat".into(), file(tree.join("gpio/heartbeat")));
    // The rig's arm input, if it has one: a file the test or the operator
    // writes ("1" armed), created open.
    if gpio.contains_key("arm") {
        gpio.insert("arm".into(), file(tree.join("gpio/arm")));
    }
    let rt = t
        .get_mut("realtime")
        .and_then(|v| v.as_table_mut())
        .ok_or_else(|| ServeError::Config("rig.toml has no [realtime] section".into()))?;
    rt.insert("lockstep_socket".into(), s(&tree.join("lockstep.sock")));
    rt.insert("allow_unprivileged".into(), toml::Value::Boolean(true));
    rt.remove("cpu");
    let cal = t
        .get_mut("calibration")
        .and_then(|v| v.as_table_mut())
        .ok_or_else(|| ServeError::Config("rig.toml has no [calibration] section".into()))?;
    cal.insert("file".into(), s(calibration));
    cal.insert("reference".into(), toml::Value::String("iio".into()));
    let chans: Vec<toml::Value> = (0..LEGS as i64)
        .map(|c| {
            let mut m = toml::Table::new();
            m.insert("device".into(), toml::Value::String("reference".into()));
            m.insert("channel".into(), toml::Value::Integer(c));
            toml::Value::Table(m)
        })
        .collect();
    cal.insert("reference_channels".into(), toml::Value::Array(chans));
    cal.insert("reference_m_per_v".into(), toml::Value::Float(1.0));
    cal.insert("reference_offset_m".into(), toml::Value::Float(0.0));
    let mut out = String::from(
        "# Generated by afc-rig serve-sim: the shipped rig.toml pointed at a simulated IIO tree.\n",
    );
    out.push_str(&toml::to_string(&t).map_err(|e| ServeError::Config(e.to_string()))?);
    Ok(out)
}

/// `text` (a rig.toml) with its rest pose (`calibration.rest_position_m`,
/// `rest_attitude_deg`) set to `pose` (`[x, y, z, psi, theta, phi]`, m and
/// rad), where the simulated plant starts; a config without a rest pose is
/// left without one.
pub fn with_rest_pose(text: &str, pose: &[f64; 6]) -> Result<String, ServeError> {
    let mut t: toml::Table =
        toml::from_str(text).map_err(|e| ServeError::Config(format!("rig.toml: {e}")))?;
    let cal = t
        .get_mut("calibration")
        .and_then(|v| v.as_table_mut())
        .ok_or_else(|| ServeError::Config("rig.toml has no [calibration] section".into()))?;
    if cal.contains_key("rest_tolerance_mm") {
        let list =
            |v: &[f64]| toml::Value::Array(v.iter().map(|x| toml::Value::Float(*x)).collect());
        cal.insert("rest_position_m".into(), list(&pose[..3]));
        let deg: Vec<f64> = pose[3..].iter().map(|a| a.to_degrees()).collect();
        cal.insert("rest_attitude_deg".into(), list(&deg));
    }
    let mut out = String::from(
        "# Generated by afc-rig serve-sim: the shipped rig.toml pointed at a simulated IIO tree.\n",
    );
    out.push_str(&toml::to_string(&t).map_err(|e| ServeError::Config(e.to_string()))?);
    Ok(out)
}

/// The plant behind a fake IIO tree.
pub struct SimServer {
    sim: SimRig,
    root: PathBuf,
    lvdt_files: Vec<File>,
    hall_files: Vec<File>,
    hall_v_per_a: [f64; LEGS],
    supply_files: Vec<File>,
    supply: Option<rig_config::SupplyPressureConfig>,
    chamber_files: Vec<(File, File)>,
    chamber: Option<rig_config::PressureTransducer>,
    ref_files: Vec<File>,
    ref_m_per_v: f64,
    ref_offset_m: f64,
    valve_paths: Vec<PathBuf>,
    enable_path: PathBuf,
    heartbeat_path: Option<PathBuf>,
    heartbeat_seen: Option<String>,
    watchdog_timeout_s: Option<f64>,
    socket: PathBuf,
    listener: UnixListener,
    injections: Vec<(u64, Injection)>,
    nan_lvdt: [bool; LEGS],
    /// Legs whose valve drive is stuck at [`STUCK_OPEN_V`].
    stuck_open: [bool; LEGS],
    /// A stall to serve at the next answer, s.
    stall_s: f64,
    /// Jitter: the largest lateness, s, and the generator's state.
    jitter: Option<(f64, u64)>,
    /// Every served period.
    pub trace: Vec<TraceRow>,
}

impl std::fmt::Debug for SimServer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SimServer")
            .field("root", &self.root)
            .finish_non_exhaustive()
    }
}

/// The simulated tree's device directories for `iio.devices`: ADCs are
/// those the LVDT, Hall and pressure channels use, DACs those the valves use.
fn write_devices(
    root: &Path,
    cfg: &RigConfig,
    iio: &rig_config::IioConfig,
) -> Result<std::collections::BTreeMap<String, PathBuf>, ServeError> {
    let mut dirs = std::collections::BTreeMap::new();
    for (k, (name, r)) in iio.devices.iter().enumerate() {
        let dir = device_dir(root, k, r);
        std::fs::create_dir_all(&dir).map_err(io(format!("creating {}", dir.display())))?;
        let is_dac = cfg.legs.iter().any(|l| l.valve.device == *name);
        let is_ref = cfg
            .calibration
            .reference_channels
            .iter()
            .any(|c| c.device == *name);
        let w = |f: &str, v: &str| {
            std::fs::write(dir.join(f), v).map_err(io(format!("writing {}", dir.join(f).display())))
        };
        w(
            "name",
            &format!(
                "{}\n",
                r.name.clone().unwrap_or_else(|| if is_dac {
                    "sim-dac".into()
                } else {
                    "sim-adc".into()
                })
            ),
        )?;
        if let Some(l) = &r.label {
            w("label", &format!("{l}\n"))?;
        }
        if is_dac {
            for n in 0..4 {
                w(&format!("out_voltage{n}_raw"), "32768\n")?;
                w(
                    &format!("out_voltage{n}_scale"),
                    &format!("{OUT_SCALE_MV}\n"),
                )?;
                w(
                    &format!("out_voltage{n}_offset"),
                    &format!("{OUT_OFFSET}\n"),
                )?;
                w(&format!("out_voltage{n}_powerdown"), "1\n")?;
            }
        } else {
            if is_ref {
                w("in_voltage_scale", &format!("{REF_SCALE_MV}\n"))?;
                w("in_voltage_offset", "0\n")?;
            } else {
                w("in_voltage_scale", &format!("{IN_SCALE_MV}\n"))?;
                w("in_voltage_offset", &format!("{IN_OFFSET}\n"))?;
            }
            for n in 0..8 {
                w(&format!("in_voltage{n}_raw"), "32768\n")?;
            }
        }
        dirs.insert(name.clone(), dir);
    }
    Ok(dirs)
}

/// The served channel files, opened once.
struct ChannelFiles {
    lvdt_files: Vec<File>,
    hall_files: Vec<File>,
    valve_paths: Vec<PathBuf>,
    ref_files: Vec<File>,
    supply_files: Vec<File>,
    chamber_files: Vec<(File, File)>,
}

/// The directory of device `name` among `dirs`.
fn named_device_dir(dirs: &BTreeMap<String, PathBuf>, name: &str) -> Result<PathBuf, ServeError> {
    dirs.get(name)
        .cloned()
        .ok_or_else(|| ServeError::Config(format!("no device `{name}`")))
}

/// Input channel `c`'s raw file, opened for reading and writing.
fn input_file(dirs: &BTreeMap<String, PathBuf>, c: &ChannelRef) -> Result<File, ServeError> {
    let p = named_device_dir(dirs, &c.device)?.join(format!("in_voltage{}_raw", c.channel));
    OpenOptions::new()
        .read(true)
        .write(true)
        .open(&p)
        .map_err(io(format!("opening {}", p.display())))
}

/// Open the files of every channel `cfg` names in the device `dirs`. Legs
/// sharing a supply channel get the same file (the served value is then
/// the last leg's).
fn open_channels(
    cfg: &RigConfig,
    dirs: &BTreeMap<String, PathBuf>,
) -> Result<ChannelFiles, ServeError> {
    let mut files = ChannelFiles {
        lvdt_files: Vec::new(),
        hall_files: Vec::new(),
        valve_paths: Vec::new(),
        ref_files: Vec::new(),
        supply_files: Vec::new(),
        chamber_files: Vec::new(),
    };
    for leg in &cfg.legs {
        files.lvdt_files.push(input_file(dirs, &leg.lvdt)?);
        files.hall_files.push(input_file(dirs, &leg.hall)?);
        let dir = named_device_dir(dirs, &leg.valve.device)?;
        files
            .valve_paths
            .push(dir.join(format!("out_voltage{}_raw", leg.valve.channel)));
    }
    for c in &cfg.calibration.reference_channels {
        files.ref_files.push(input_file(dirs, c)?);
    }
    if let Some(sp) = &cfg.supply_pressure {
        for c in &sp.channels {
            files.supply_files.push(input_file(dirs, c)?);
        }
    }
    if let Some(cp) = &cfg.chamber_pressure {
        for (cap, rod) in cp.cap.iter().zip(cp.rod.iter()) {
            files
                .chamber_files
                .push((input_file(dirs, cap)?, input_file(dirs, rod)?));
        }
    }
    Ok(files)
}

/// The GPIO line files (valve enable, heartbeat, the arm input if any)
/// written low (the arm open: disarmed); returns the enable's and the
/// heartbeat's paths.
fn write_gpio_lines(cfg: &RigConfig) -> Result<(PathBuf, Option<PathBuf>), ServeError> {
    let gpio_file = |l: &GpioLine| -> Result<PathBuf, ServeError> {
        match l {
            GpioLine::File { file } => Ok(file.clone()),
            GpioLine::Cdev { .. } => Err(ServeError::Config(
                "the simulated tree needs GPIO lines as files".into(),
            )),
        }
    };
    let enable_path = gpio_file(&cfg.gpio.valve_enable)?;
    let heartbeat_path = cfg.gpio.heartbeat.as_ref().map(gpio_file).transpose()?;
    for p in std::iter::once(enable_path.clone())
        .chain(heartbeat_path.clone())
        .chain(
            cfg.gpio
                .arm
                .as_ref()
                .map(|a| gpio_file(&a.line))
                .transpose()?,
        )
    {
        if let Some(dir) = p.parent() {
            std::fs::create_dir_all(dir).map_err(io(format!("creating {}", dir.display())))?;
        }
        std::fs::write(&p, "0\n").map_err(io(format!("writing {}", p.display())))?;
    }
    Ok((enable_path, heartbeat_path))
}

impl SimServer {
    /// Create the tree for `cfg` (a config made by [`hil_rig_toml`]) and bind
    /// the socket. The plant's sensors are written at once, so the loop can
    /// open the tree as soon as this returns.
    pub fn new(mut sim: SimRig, cfg: &RigConfig) -> Result<SimServer, ServeError> {
        let iio = cfg
            .iio
            .as_ref()
            .ok_or_else(|| ServeError::Config("the config has no [iio] section".into()))?;
        let root = iio.sysfs_root.clone();
        let period = cfg.realtime.period_s;
        sim.set_period_s(period)
            .map_err(|e| ServeError::Config(format!("control period {period} s: {e}")))?;
        sim.set_watchdog_timeout_s(cfg.gpio.watchdog_timeout_s);
        let socket = cfg
            .realtime
            .lockstep_socket
            .clone()
            .ok_or_else(|| ServeError::Config("realtime.lockstep_socket is not set".into()))?;
        std::fs::create_dir_all(&root).map_err(io(format!("creating {}", root.display())))?;
        let dirs = write_devices(&root, cfg, iio)?;
        let c = open_channels(cfg, &dirs)?;
        let ref_m_per_v = cfg.calibration.reference_m_per_v;
        let ref_offset_m = cfg.calibration.reference_offset_m;
        let (enable_path, heartbeat_path) = write_gpio_lines(cfg)?;
        let _ = std::fs::remove_file(&socket);
        let listener =
            UnixListener::bind(&socket).map_err(io(format!("binding {}", socket.display())))?;
        let mut s = SimServer {
            sim,
            root,
            lvdt_files: c.lvdt_files,
            hall_files: c.hall_files,
            hall_v_per_a: cfg.legs.clone().map(|l| l.hall_v_per_a),
            supply_files: c.supply_files,
            supply: cfg.supply_pressure.clone(),
            chamber_files: c.chamber_files,
            chamber: cfg.chamber_pressure.as_ref().map(|c| c.transducer),
            ref_files: c.ref_files,
            ref_m_per_v,
            ref_offset_m,
            valve_paths: c.valve_paths,
            enable_path,
            heartbeat_path,
            heartbeat_seen: None,
            watchdog_timeout_s: cfg.gpio.watchdog_timeout_s,
            socket,
            listener,
            injections: Vec::new(),
            nan_lvdt: [false; LEGS],
            stuck_open: [false; LEGS],
            stall_s: 0.0,
            jitter: None,
            trace: Vec::new(),
        };
        s.write_sensors()
            .map_err(io("writing the first sensor values"))?;
        Ok(s)
    }

    /// The simulated rig (true state for tests).
    pub fn sim(&self) -> &SimRig {
        &self.sim
    }

    /// The tree's root.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// Schedule `inj` to take effect at plant tick `tick` (after that step).
    pub fn inject_at(&mut self, tick: u64, inj: Injection) {
        self.injections.push((tick, inj));
    }

    fn write_sensors(&mut self) -> std::io::Result<()> {
        let mut frame = SensorFrame::default();
        // The sim's readings cannot fail unless a fault is injected into it;
        // a failed read is served as garbage, like a broken driver.
        let ok = self.sim.read(&mut frame).is_ok();
        let or_nan = |v: f64| if ok { v } else { f64::NAN };
        for leg in 0..LEGS {
            let v = if self.nan_lvdt[leg] {
                f64::NAN
            } else {
                or_nan(frame.lvdt_v[leg])
            };
            write_code(&self.lvdt_files[leg], v * 1e3)?;
            let h = or_nan(frame.hall_a[leg] * self.hall_v_per_a[leg]);
            write_code(&self.hall_files[leg], h * 1e3)?;
        }
        if let (Some(sp), Some(p)) = (&self.supply, frame.supply_pa) {
            for (f, pa) in self.supply_files.iter().zip(p) {
                // The transducer's output volts for this pressure.
                write_code(f, or_nan(sp.transducer.volts(pa)) * 1e3)?;
            }
        }
        if let (Some(t), Some(p)) = (self.chamber, frame.chamber_pa) {
            for ((cap, rod), (p1, p2)) in self.chamber_files.iter().zip(p) {
                write_code(cap, or_nan(t.volts(p1)) * 1e3)?;
                write_code(rod, or_nan(t.volts(p2)) * 1e3)?;
            }
        }
        let truth = self.sim.plant().legs().lengths_m;
        for (f, y) in self.ref_files.iter().zip(truth.iter()) {
            let mv = (y - self.ref_offset_m) / self.ref_m_per_v * 1e3;
            let raw = (mv / REF_SCALE_MV).round() as i64;
            f.write_at(format!("{raw}\n").as_bytes(), 0)?;
        }
        Ok(())
    }

    fn read_outputs(&mut self) -> (bool, [f64; LEGS], [bool; LEGS]) {
        let enabled = std::fs::read_to_string(&self.enable_path)
            .map(|t| t.trim_start().starts_with('1'))
            .unwrap_or(false);
        let mut v = *self.sim.dac_v();
        let mut ok = [false; LEGS];
        for leg in 0..LEGS {
            if let Ok(t) = std::fs::read_to_string(&self.valve_paths[leg])
                && let Some(raw) = t.lines().next().and_then(|l| l.trim().parse::<f64>().ok())
            {
                v[leg] = (raw + OUT_OFFSET) * OUT_SCALE_MV * 1e-3;
                ok[leg] = true;
            }
        }
        (enabled, v, ok)
    }

    fn apply(&mut self, inj: Injection) -> std::io::Result<()> {
        match inj {
            Injection::LvdtStuck(l) => {
                let _ = self
                    .sim
                    .set_sensor_fault(ChannelKind::Lvdt, l, Some(SensorFault::Stuck));
            }
            Injection::LvdtNan(l) => {
                if let Some(n) = self.nan_lvdt.get_mut(l) {
                    *n = true;
                }
            }
            Injection::DacWriteError(l) => {
                if let Some(p) = self.valve_paths.get(l) {
                    std::fs::remove_file(p)?;
                    std::fs::create_dir(p)?;
                }
            }
            Injection::SupplyLost(l) => {
                let _ = self.sim.set_supply_lost(l, true);
            }
            Injection::ValveStuckOpen(l) => {
                if let Some(x) = self.stuck_open.get_mut(l) {
                    *x = true;
                }
            }
            Injection::LvdtNoisy(l) => {
                let _ = self.sim.set_sensor_fault(
                    ChannelKind::Lvdt,
                    l,
                    Some(SensorFault::Noisy(NOISY_LVDT_FACTOR)),
                );
            }
            Injection::ClockStall(s) => self.stall_s += s,
            Injection::ClockJitter(max_s) => {
                self.jitter = Some((max_s, 0x9E37_79B9_7F4A_7C15));
            }
        }
        Ok(())
    }

    /// The heartbeat file changed since the last step: the watchdog is fed.
    fn feed_watchdog(&mut self) {
        let Some(p) = &self.heartbeat_path else {
            return;
        };
        let now = std::fs::read_to_string(p).ok();
        if now != self.heartbeat_seen {
            self.heartbeat_seen = now;
            let _ = self.sim.heartbeat();
        }
    }

    /// This wake-up's lateness, s: a pending stall, plus the jitter's draw.
    fn lateness_s(&mut self) -> f64 {
        let mut late = std::mem::take(&mut self.stall_s);
        if let Some((max_s, state)) = &mut self.jitter {
            // xorshift64: deterministic, good enough for a lateness.
            *state ^= *state << 13;
            *state ^= *state >> 7;
            *state ^= *state << 17;
            late += *max_s * (*state >> 11) as f64 / (1u64 << 53) as f64;
        }
        late
    }

    /// One period: outputs in, plant stepped, injections, sensors out.
    pub fn step(&mut self) -> Result<TraceRow, HalError> {
        self.feed_watchdog();
        let (enabled, v, ok) = self.read_outputs();
        let _ = self.sim.set_valve_enable(enabled);
        // The trace keeps what was written, even beyond the limit; the plant
        // gets it through the clamped type (a real DAC saturates too).
        let mut cmd_v = v;
        for (c, stuck) in cmd_v.iter_mut().zip(self.stuck_open) {
            if stuck {
                *c = STUCK_OPEN_V;
            } else if !c.is_finite() {
                *c = 0.0;
            }
        }
        if let Ok(c) = ValveCommand::new(cmd_v) {
            let _ = self.sim.write_valves(&c);
        }
        let t = self.sim.wait_next_period()?;
        let due: Vec<Injection> = self
            .injections
            .iter()
            .filter(|(k, _)| *k == t.index)
            .map(|(_, i)| *i)
            .collect();
        for inj in due {
            self.apply(inj).map_err(|_| HalError::Write {
                channel: Channel::global(ChannelKind::Clock),
                fault: FaultKind::Bus,
            })?;
        }
        self.write_sensors().map_err(|_| HalError::Write {
            channel: Channel::global(ChannelKind::Clock),
            fault: FaultKind::Bus,
        })?;
        let p = self.sim.plant();
        let q = p.pose().to_vector();
        Ok(TraceRow {
            tick: t.index,
            t_s: t.t_s,
            loop_served: false,
            enabled,
            valves_live: self.sim.valves_live(),
            valve_v: v,
            valve_ok: ok,
            true_leg_m: p.legs().lengths_m,
            true_pose: [q[0], q[1], q[2], q[3], q[4], q[5]],
        })
    }

    /// Serve one loop until it disconnects or `max_periods` have passed.
    pub fn serve(
        &mut self,
        connect_timeout: Duration,
        max_periods: u64,
    ) -> Result<u64, ServeError> {
        self.listener.set_nonblocking(true).map_err(io("socket"))?;
        let start = Instant::now();
        let mut stream = loop {
            match self.listener.accept() {
                Ok((s, _)) => break s,
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                    if start.elapsed() > connect_timeout {
                        return Err(ServeError::NoClient {
                            path: self.socket.clone(),
                            timeout_s: connect_timeout.as_secs_f64(),
                        });
                    }
                    std::thread::sleep(Duration::from_millis(5));
                }
                Err(e) => return Err(io("accepting the loop")(e)),
            }
        };
        stream.set_nonblocking(false).map_err(io("socket"))?;
        self.trace.reserve(max_periods.min(10_000_000) as usize);
        let mut n = 0;
        let mut b = [0u8; 1];
        while n < max_periods {
            match stream.read(&mut b) {
                Ok(0) | Err(_) => {
                    self.after_the_loop();
                    break;
                }
                Ok(_) => {}
            }
            let reply = match self.wake_up() {
                Ok((missed, late_s)) => {
                    let mut r = [0u8; 9];
                    r[0] = b'k';
                    r[1..5].copy_from_slice(&missed.to_le_bytes());
                    let late_us = (late_s * 1e6).round().clamp(0.0, f64::from(u32::MAX)) as u32;
                    r[5..9].copy_from_slice(&late_us.to_le_bytes());
                    r.to_vec()
                }
                Err(_) => vec![b'e'],
            };
            n += 1;
            // A loop killed between its request and this reply is gone too:
            // the plant goes on as after any disconnect.
            if stream.write_all(&reply).is_err() {
                self.after_the_loop();
                break;
            }
        }
        Ok(n)
    }

    /// One wake-up of the loop: a period, then the periods a stall or the
    /// jitter makes it miss (the plant running on the held outputs); returns
    /// the missed periods and the wake-up's lateness within its period, s.
    fn wake_up(&mut self) -> Result<(u32, f64), HalError> {
        let row = self.step()?;
        self.trace.push(TraceRow {
            loop_served: true,
            ..row
        });
        let late_s = self.lateness_s();
        let period = self.sim.period_s();
        let missed = (late_s / period + 1e-9)
            .floor()
            .min(f64::from(u32::MAX - 1)) as u32;
        for _ in 0..missed {
            let row = self.step()?;
            self.trace.push(row);
        }
        Ok((missed, (late_s - f64::from(missed) * period).max(0.0)))
    }

    /// The loop is gone: step once more so the trace shows what it left on
    /// the outputs (a stopped loop must leave them safe). If it left the
    /// valves live (it was killed), go on while they stay live, at most a
    /// second past the watchdog's timeout, then 0.1 s more: the trace shows
    /// the watchdog's relay open and the legs come to rest.
    fn after_the_loop(&mut self) {
        if let Ok(row) = self.step() {
            self.trace.push(row);
        }
        let period = self.sim.period_s();
        let timeout = self.watchdog_timeout_s.unwrap_or(0.0) + 1.0;
        let mut k = 0u64;
        let mut stepped = false;
        while self.sim.valves_live() && (k as f64) * period < timeout {
            let Ok(row) = self.step() else { return };
            self.trace.push(row);
            k += 1;
            stepped = true;
        }
        if stepped {
            for _ in 0..(0.1 / period).ceil() as u64 {
                let Ok(row) = self.step() else { return };
                self.trace.push(row);
            }
        }
    }

    /// Write the trace as CSV.
    pub fn write_trace(&self, path: &Path) -> std::io::Result<()> {
        let mut w = std::io::BufWriter::new(File::create(path)?);
        let mut h = vec![
            "tick".to_string(),
            "t_s".into(),
            "loop_served".into(),
            "enabled".into(),
            "valves_live".into(),
        ];
        for g in ["valve_v", "valve_ok", "true_leg_m"] {
            h.extend((1..=LEGS).map(|i| format!("{g}_{i}")));
        }
        h.extend(
            ["x_m", "y_m", "z_m", "roll_rad", "pitch_rad", "yaw_rad"].map(|a| format!("true_{a}")),
        );
        writeln!(w, "{}", h.join(","))?;
        for r in &self.trace {
            let mut s = vec![
                r.tick.to_string(),
                format!("{}", r.t_s),
                (r.loop_served as u8).to_string(),
                (r.enabled as u8).to_string(),
                (r.valves_live as u8).to_string(),
            ];
            s.extend(r.valve_v.iter().map(|v| format!("{v}")));
            s.extend(r.valve_ok.iter().map(|v| (*v as u8).to_string()));
            s.extend(r.true_leg_m.iter().map(|v| format!("{v}")));
            s.extend(r.true_pose.iter().map(|v| format!("{v}")));
            writeln!(w, "{}", s.join(","))?;
        }
        w.flush()
    }
}

fn write_code(f: &File, mv: f64) -> std::io::Result<()> {
    let text = if mv.is_finite() {
        let raw = (mv / IN_SCALE_MV - IN_OFFSET).round().clamp(0.0, 65535.0) as i64;
        format!("{raw}\n")
    } else {
        "nan\n".to_string()
    };
    f.write_at(text.as_bytes(), 0).map(|_| ())
}

/// The loop's side of the lock-step protocol: a [`TimeBase`] that asks the
/// server for each next period.
#[derive(Debug)]
pub struct LockstepClock {
    stream: UnixStream,
    period_s: f64,
    index: u64,
}

impl LockstepClock {
    /// Connect to the server's socket, retrying for up to `timeout`.
    pub fn connect(path: &Path, period_s: f64, timeout: Duration) -> Result<Self, std::io::Error> {
        let start = Instant::now();
        loop {
            match UnixStream::connect(path) {
                Ok(stream) => {
                    return Ok(LockstepClock {
                        stream,
                        period_s,
                        index: 0,
                    });
                }
                Err(e) if start.elapsed() < timeout => {
                    let _ = e;
                    std::thread::sleep(Duration::from_millis(10));
                }
                Err(e) => return Err(e),
            }
        }
    }
}

impl TimeBase for LockstepClock {
    fn period_s(&self) -> f64 {
        self.period_s
    }
    fn wait_next_period(&mut self) -> Result<Tick, HalError> {
        let err = HalError::Clock {
            fault: FaultKind::Bus,
        };
        self.stream.write_all(b"n").map_err(|_| err)?;
        let mut b = [0u8; 1];
        let bad = HalError::Clock {
            fault: FaultKind::BadData,
        };
        let lost = HalError::Clock {
            fault: FaultKind::Timeout,
        };
        self.stream.read_exact(&mut b).map_err(|_| lost)?;
        if b[0] != b'k' {
            return Err(bad);
        }
        let mut w = [0u8; 8];
        self.stream.read_exact(&mut w).map_err(|_| lost)?;
        let [m0, m1, m2, m3, l0, l1, l2, l3] = w;
        let missed = u32::from_le_bytes([m0, m1, m2, m3]);
        let late_us = u32::from_le_bytes([l0, l1, l2, l3]);
        self.index += 1 + u64::from(missed);
        Ok(Tick {
            index: self.index,
            t_s: self.index as f64 * self.period_s,
            late_s: f64::from(late_us) * 1e-6,
            missed,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hal_linux::iio::IioRig;

    fn configs() -> PathBuf {
        PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs"))
    }

    #[test]
    fn injections_parse() {
        assert_eq!(
            Injection::parse("lvdt-stuck:3"),
            Some(Injection::LvdtStuck(2))
        );
        assert_eq!(
            Injection::parse("dac-error:6"),
            Some(Injection::DacWriteError(5))
        );
        assert_eq!(
            Injection::parse("supply-lost:1"),
            Some(Injection::SupplyLost(0))
        );
        assert_eq!(
            Injection::parse("valve-stuck:2"),
            Some(Injection::ValveStuckOpen(1))
        );
        assert_eq!(Injection::parse("lvdt-nan:0"), None);
        assert_eq!(Injection::parse("bogus:1"), None);
    }

    /// A work directory and the shipped rig.toml pointed at a tree in it.
    fn tree_config() -> (tempfile::TempDir, RigConfig) {
        let d = tempfile::tempdir().unwrap();
        let shipped = std::fs::read_to_string(configs().join("rig.toml")).unwrap();
        let text = hil_rig_toml(
            &shipped,
            &d.path().join("tree"),
            &configs().join("calibration.toml"),
        )
        .unwrap();
        let cfg = RigConfig::from_str(&text, &d.path().join("rig.toml")).unwrap();
        (d, cfg)
    }

    /// The shipped rig's arm input becomes a file of the tree, created open.
    #[test]
    fn the_arm_input_is_a_file_of_the_tree_created_open() {
        let (dir, cfg) = tree_config();
        let arm = cfg.gpio.arm.as_ref().expect("the shipped rig has gpio.arm");
        let path = dir.path().join("tree/gpio/arm");
        assert_eq!(arm.line, GpioLine::File { file: path.clone() });
        let sim = SimRig::from_config_dir(configs(), None).unwrap();
        let _server = SimServer::new(sim, &cfg).unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "0\n");
    }

    #[test]
    fn the_iio_backend_reads_the_plant_through_the_tree() {
        let (_dir, cfg) = tree_config(); // the directory lives to the end of the test
        let sim = SimRig::from_config_dir(configs(), None).unwrap();
        let truth = sim.plant().legs().lengths_m;
        let gains = sim.config().lvdt.gain_m_per_v;
        let offsets = sim.config().lvdt.offset_m;
        let mut server = SimServer::new(sim, &cfg).unwrap();
        let mut rig = IioRig::open(&cfg).unwrap();
        let mut frame = SensorFrame::default();
        rig.read(&mut frame).unwrap();
        let v = frame.lvdt_v;
        for leg in 0..LEGS {
            let y = gains[leg] * v[leg] + offsets[leg];
            // 1 mV noise * 0.03 m/V plus quantisation: well under 0.3 mm.
            assert!(
                (y - truth[leg]).abs() < 3e-4,
                "leg {leg}: {y} vs {}",
                truth[leg]
            );
        }
        // A command written by the rig reaches the plant's DAC on the next step.
        rig.set_valve_enable(true).unwrap();
        rig.write_valves(&ValveCommand::new([1.0, -1.0, 2.0, 0.0, 0.5, -0.5]).unwrap())
            .unwrap();
        let row = server.step().unwrap();
        assert!(row.enabled);
        for (a, b) in row.valve_v.iter().zip([1.0, -1.0, 2.0, 0.0, 0.5, -0.5]) {
            assert!((a - b).abs() < 1e-3, "{:?}", row.valve_v);
        }
        assert!((server.sim().dac_v()[2] - 2.0).abs() < 1e-3);
        // DAC fault: the rig's next write to leg 4 fails, naming it.
        server.apply(Injection::DacWriteError(3)).unwrap();
        let e = rig.write_valves(&ValveCommand::NULL).unwrap_err();
        assert_eq!(
            e,
            HalError::Write {
                channel: Channel::leg(ChannelKind::Valve, 3),
                fault: FaultKind::Bus
            }
        );
        // NaN LVDT: refused as malformed data on that leg.
        server.apply(Injection::LvdtNan(1)).unwrap();
        server.write_sensors().unwrap();
        let e = rig.read(&mut frame).unwrap_err();
        assert_eq!(
            e,
            HalError::Read {
                channel: Channel::leg(ChannelKind::Lvdt, 1),
                fault: FaultKind::BadData
            }
        );
    }

    #[test]
    fn lockstep_round_trip() {
        let (_dir, cfg) = tree_config(); // the directory lives to the end of the test
        let sim = SimRig::from_config_dir(configs(), None).unwrap();
        let mut server = SimServer::new(sim, &cfg).unwrap();
        let sock = cfg.realtime.lockstep_socket.clone().unwrap();
        let h = std::thread::spawn(move || {
            let mut c = LockstepClock::connect(&sock, 0.001, Duration::from_secs(5)).unwrap();
            let mut last = 0;
            for _ in 0..50 {
                last = c.wait_next_period().unwrap().index;
            }
            last
        });
        let n = server.serve(Duration::from_secs(5), 1000).unwrap();
        assert_eq!(h.join().unwrap(), 50);
        assert_eq!(n, 50);
        // One more step after the loop disconnected, to show what it left.
        assert_eq!(server.trace.len(), 51);
        assert_eq!(server.sim().tick(), 51);
    }
}
