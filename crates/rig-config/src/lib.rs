//! # rig-config: `configs/rig.toml`
//!
//! Which I/O backend, which converter channel each leg's LVDT, Hall and
//! valve is wired to, the GPIO lines, the real-time settings, the
//! supervisor's limits and where the calibration lives. Data only: the
//! backends that open what it names are `hal-linux`'s, the loop that obeys
//! its limits is `rig-loop`'s.
//!
//! [`RigConfig::load`] parses and checks the file; every refusal names the file,
//! the key and (where it can be found) the line. Every number is read through
//! `config_diag`'s validators against a plausible range declared below (wide
//! enough for any real rig: they catch typing slips, not unusual designs);
//! the checks left here relate keys to each other (wiring, end stops). Values
//! are converted to SI on load: a key that carries an engineer unit says so
//! (`following_error_max_mm`). Relative paths in the file are relative to the
//! file's own directory.
//!
//! ```
//! use rig_config::{Backend, RigConfig};
//! let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs/rig.toml")).unwrap();
//! let cfg = RigConfig::from_str(&text, "configs/rig.toml".as_ref()).unwrap();
//! assert_eq!(cfg.backend, Backend::Iio);
//! assert_eq!(cfg.legs.len(), 6);
//! ```
#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use hal_traits::LEGS;
use serde::Deserialize;

pub use config_diag::ConfigError;
use config_diag::common::{AttitudeDeg, CoordinateM, LegLengthM, PeriodS, VoltageV};
use config_diag::plausible::{q, signed};
use config_diag::{Ctx as Checker, Int, Interval, Q, Signed, read_file};

config_diag::plausible! {
    /// A Hall current sensor's sensitivity (either sign).
    pub HallVPerA = [1.0e-3, 100.0], "V/A";
    /// A converter's reference voltage.
    pub VrefV = [0.1, 20.0], "V";
    /// A leg current.
    pub CurrentA = [-1000.0, 1000.0], "A";
    /// A leg speed (the rate check, park and calibration moves).
    pub LegSpeedMS = [1.0e-4, 100.0], "m/s";
    /// The stuck detector's window.
    pub WindowS = [1.0e-4, 60.0], "s";
    /// A small length: a noise band, a residual, a tolerance.
    pub SmallMm = [1.0e-4, 1000.0], "mm";
    /// A margin inside an end stop (0: none).
    pub MarginMm = [0.0, 10_000.0], "mm";
    /// A valve command magnitude.
    pub CommandV = [1.0e-3, 100.0], "V";
    /// A leg deceleration.
    pub DecelMS2 = [1.0e-3, 1.0e4], "m/s^2";
    /// A false-alarm probability per sample (above 1e-3 a 1 kHz loop would
    /// trip about once a second on a healthy sensor).
    pub FalseAlarm = [1.0e-30, 1.0e-3], "";
    /// A leg force.
    pub ForceN = [1.0, 1.0e8], "N";
    /// A timeout.
    pub TimeoutS = [0.01, 3600.0], "s";
    /// The external watchdog relay's heartbeat timeout (a tenth of a
    /// millisecond to ten seconds).
    pub WatchdogTimeoutS = [1.0e-4, 10.0], "s";
    /// A log-likelihood threshold.
    pub Nats = [0.1, 1000.0], "nats";
    /// A model error, fraction of the modelled term.
    pub ModelError = [0.0, 10.0], "";
    /// A sensor channel's bandwidth.
    pub BandwidthHz = [0.1, 1.0e5], "Hz";
    /// A force sample's noise.
    pub ForceNoiseN = [1.0e-3, 1.0e6], "N";
    /// A pressure transducer's sensitivity (either sign).
    pub BarPerV = [1.0e-3, 1.0e4], "bar/V";
    /// A gauge pressure band (chamber pressures may read below zero).
    pub GaugeBar = [-1.013, 2000.0], "bar";
    /// The supply pressure band: above zero gauge.
    pub SupplyBandBar = [1.0e-3, 2000.0], "bar";
    /// A reference transducer's sensitivity (either sign).
    pub MPerV = [1.0e-6, 100.0], "m/V";
    /// The oldest calibration accepted.
    pub AgeDays = [1.0e-3, 3650.0], "days";
    /// A settling wait.
    pub SettleS = [0.0, 600.0], "s";
}

/// Which I/O backend drives the converters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Backend {
    /// Linux IIO drivers through sysfs (`in_voltageN_raw`, `out_voltageN_raw`).
    Iio,
    /// Direct SPI (spidev) with this crate's drivers.
    Spi,
}

/// A converter channel: a device named in `[iio.devices]` or `[spi.devices]`
/// and a channel number on it.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChannelRef {
    /// The device's name in this file.
    pub device: String,
    /// Channel number on the device (0-based, as the device numbers them).
    pub channel: u32,
}

/// The wiring of one leg.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LegChannels {
    /// The LVDT (leg length) input.
    pub lvdt: ChannelRef,
    /// The Hall current sensor input.
    pub hall: ChannelRef,
    /// The valve command output.
    pub valve: ChannelRef,
    /// Hall sensor sensitivity, volts per ampere (datasheet value).
    #[serde(deserialize_with = "signed::<HallVPerA, _>")]
    pub hall_v_per_a: f64,
}

/// How an IIO device is found under the sysfs root.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IioDeviceRef {
    /// Match the device's `name` attribute (the driver name, e.g. `ads8688`);
    /// must be unique among the devices present.
    #[serde(default)]
    pub name: Option<String>,
    /// Match the device's `label` attribute (from the device tree).
    #[serde(default)]
    pub label: Option<String>,
    /// The device directory, absolute or relative to `sysfs_root`
    /// (e.g. `iio:device0`).
    #[serde(default)]
    pub path: Option<PathBuf>,
}

/// `[iio]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IioConfig {
    /// Where the IIO devices are listed (default `/sys/bus/iio/devices`).
    #[serde(default = "default_sysfs_root")]
    pub sysfs_root: PathBuf,
    /// Devices by the names the legs use.
    pub devices: BTreeMap<String, IioDeviceRef>,
}

fn default_sysfs_root() -> PathBuf {
    PathBuf::from("/sys/bus/iio/devices")
}

/// ADS8688 input range in `rig.toml`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AdcRange {
    /// +-10.24 V.
    Bipolar10_24V,
    /// +-5.12 V.
    Bipolar5_12V,
    /// +-2.56 V.
    Bipolar2_56V,
    /// 0..10.24 V.
    Unipolar10_24V,
    /// 0..5.12 V.
    Unipolar5_12V,
}

impl From<AdcRange> for spi_converters::ads8688::Range {
    fn from(r: AdcRange) -> Self {
        use spi_converters::ads8688::Range as R;
        match r {
            AdcRange::Bipolar10_24V => R::Bipolar10_24V,
            AdcRange::Bipolar5_12V => R::Bipolar5_12V,
            AdcRange::Bipolar2_56V => R::Bipolar2_56V,
            AdcRange::Unipolar10_24V => R::Unipolar10_24V,
            AdcRange::Unipolar5_12V => R::Unipolar5_12V,
        }
    }
}

/// AD5754 data coding (how BIN/2sCOMP is strapped).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DacCoding {
    /// Offset binary.
    OffsetBinary,
    /// Two's complement.
    TwosComplement,
}

/// One SPI converter.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum SpiDevice {
    /// A TI ADS8688 ADC.
    Ads8688 {
        /// The spidev node, e.g. `/dev/spidev0.0`.
        spidev: PathBuf,
        /// SCLK, Hz (the ADS8688 takes up to 17 MHz).
        #[serde(deserialize_with = "spi_hz")]
        max_speed_hz: u32,
        /// Input range of every channel used.
        range: AdcRange,
        /// Reference voltage, volts (4.096 internal).
        #[serde(default = "default_ads_vref", deserialize_with = "q::<VrefV, _>")]
        vref_v: f64,
    },
    /// An AD5754 DAC.
    Ad5754 {
        /// The spidev node.
        spidev: PathBuf,
        /// SCLK, Hz (the AD5754 takes up to 30 MHz).
        #[serde(deserialize_with = "spi_hz")]
        max_speed_hz: u32,
        /// Data coding.
        coding: DacCoding,
        /// Reference voltage, volts (2.5 nominal).
        #[serde(default = "default_dac_vref", deserialize_with = "q::<VrefV, _>")]
        vref_v: f64,
    },
}

/// An SPI clock, 1 Hz to 100 MHz.
fn spi_hz<'de, D: serde::Deserializer<'de>>(d: D) -> Result<u32, D::Error> {
    Int::<1, 100_000_000>::deserialize(d).map(|v| v.get() as u32)
}

fn default_ads_vref() -> f64 {
    spi_converters::ads8688::INTERNAL_VREF_V
}
fn default_dac_vref() -> f64 {
    spi_converters::ad5754::NOMINAL_VREF_V
}

impl SpiDevice {
    fn channels(&self) -> u32 {
        match self {
            SpiDevice::Ads8688 { .. } => spi_converters::ads8688::CHANNELS as u32,
            SpiDevice::Ad5754 { .. } => spi_converters::ad5754::CHANNELS as u32,
        }
    }
    fn is_adc(&self) -> bool {
        matches!(self, SpiDevice::Ads8688 { .. })
    }
}

/// `[spi]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpiConfig {
    /// Devices by the names the legs use.
    pub devices: BTreeMap<String, SpiDevice>,
}

/// A digital line (an output, or the arm input).
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(untagged, deny_unknown_fields)]
pub enum GpioLine {
    /// A line of a GPIO character device.
    Cdev {
        /// The chip, e.g. `/dev/gpiochip0` or `gpiochip0`.
        chip: PathBuf,
        /// The line offset on the chip.
        line: u32,
        /// The line is active low (enable on, or armed, = physical low).
        #[serde(default)]
        active_low: bool,
    },
    /// A file of `0` / `1` (the simulated rig, or a test): an output writes
    /// it, the arm input reads it (`1` = armed).
    File {
        /// The file.
        file: PathBuf,
    },
}

/// `[gpio]` as written.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct GpioToml {
    valve_enable: GpioLine,
    #[serde(default)]
    heartbeat: Option<GpioLine>,
    #[serde(default)]
    arm: Option<GpioLine>,
    arm_debounce_periods: Option<Int<1, 10_000>>,
    #[serde(default)]
    watchdog_timeout_s: Option<Q<WatchdogTimeoutS>>,
}

/// The default of `gpio.arm_debounce_periods`: 20 periods (20 ms at the
/// shipped 1 kHz), longer than a key switch's or relay contact's bounce
/// (a few ms), short against an operator's hand.
pub const ARM_DEBOUNCE_PERIODS: u32 = 20;

/// The local arm input (`gpio.arm`): a key switch or the hydraulics-ready
/// contact, active (closed) = armed. The host's engage is refused unless it
/// is active; opening it while engaged is an operator stop.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ArmLine {
    /// The input line (a file of `0` / `1` in the simulated tree).
    pub line: GpioLine,
    /// Consecutive periods a new reading must agree before it counts
    /// (`gpio.arm_debounce_periods`).
    pub debounce_periods: u32,
}

/// `[gpio]`.
#[derive(Debug, Clone, PartialEq)]
pub struct GpioConfig {
    /// The valve-enable / interlock output (on = valves may move).
    pub valve_enable: GpioLine,
    /// The external watchdog's heartbeat input, toggled once per period.
    pub heartbeat: Option<GpioLine>,
    /// The external watchdog relay's timeout, s (`gpio.watchdog_timeout_s`):
    /// when the heartbeat has not toggled for this long the relay opens the
    /// valve enable until the enable line goes low. What the hardware is set
    /// to; the simulated tree and the dry run model it. Needs `heartbeat`.
    pub watchdog_timeout_s: Option<f64>,
    /// The local arm input, if the rig has one wired (`gpio.arm`).
    pub arm: Option<ArmLine>,
}

/// `[realtime]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RealtimeConfig {
    /// Control period, seconds.
    #[serde(deserialize_with = "q::<PeriodS, _>")]
    pub period_s: f64,
    /// SCHED_FIFO priority, 1..=99.
    #[serde(deserialize_with = "fifo_priority")]
    pub priority: i32,
    /// CPU to pin the loop thread to (none: leave the affinity alone).
    #[serde(default, deserialize_with = "cpu_index")]
    pub cpu: Option<usize>,
    /// Lock all current and future memory (mlockall).
    pub lock_memory: bool,
    /// Run anyway, with a warning, if the real-time settings cannot be applied.
    pub allow_unprivileged: bool,
    /// Hardware-in-the-loop only: instead of the clock, step in lock-step with
    /// a simulated plant served on this Unix socket (`afc-rig serve-sim`).
    #[serde(default)]
    pub lockstep_socket: Option<PathBuf>,
}

/// A SCHED_FIFO priority, 1..=99.
fn fifo_priority<'de, D: serde::Deserializer<'de>>(d: D) -> Result<i32, D::Error> {
    Int::<1, 99>::deserialize(d).map(|v| v.get() as i32)
}

/// A CPU index (up to 4095, Linux's usual `NR_CPUS` bound).
fn cpu_index<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<usize>, D::Error> {
    Int::<0, 4095>::deserialize(d).map(|v| Some(v.as_usize()))
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SupervisorToml {
    lvdt_range_v: Interval<VoltageV>,
    hall_range_a: Interval<CurrentA>,
    leg_length_range_m: Interval<LegLengthM>,
    max_leg_speed_m_per_s: Q<LegSpeedMS>,
    stuck_window_s: Q<WindowS>,
    lvdt_noise_band_mm: Q<SmallMm>,
    stuck_min_command_v: Q<CommandV>,
    lvdt_noise_rms_mm: Q<SmallMm>,
    stuck_max_decel_m_per_s2: Q<DecelMS2>,
    stuck_false_alarm_per_sample: Q<FalseAlarm>,
    /// At least 2: one repeat happens by chance all the time.
    stuck_rest_identical_samples: Option<Int<2, 1_000_000>>,
    #[serde(default)]
    lvdt_noise_excess: LvdtNoisePolicy,
    following_error_max_mm: Q<SmallMm>,
    soft_end_stop_mm: Q<SmallMm>,
    force_max_n: Q<ForceN>,
    fk_residual_max_mm: Q<SmallMm>,
    deadline_misses_max: Int<1, 1_000_000>,
    park_position_m: [Q<CoordinateM>; 3],
    park_attitude_deg: [Q<AttitudeDeg>; 3],
    park_speed_m_per_s: Q<LegSpeedMS>,
    park_tolerance_mm: Q<SmallMm>,
    park_timeout_s: Q<TimeoutS>,
    #[serde(default)]
    supply_residual: Option<SupplyResidualToml>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SupplyResidualToml {
    threshold_nats: Q<Nats>,
    window_periods: Int<1, 32>,
    model_error: Q<ModelError>,
    hall_bandwidth_hz: Q<BandwidthHz>,
    hall_noise_rms_n: Q<ForceNoiseN>,
}

/// The supply-loss residual check (see `rig_loop::supervisor`, "Supply loss
/// without transducers"): `[supervisor.supply_residual]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SupplyResidualLimits {
    /// Trip when the log-likelihood ratio "supply lost vs healthy" over the
    /// window reaches this, nats.
    pub threshold_nats: f64,
    /// Window of the residual, periods (1..=32).
    pub window_periods: usize,
    /// Relative error of the nominal valve model assumed healthy (flow gain,
    /// pressure estimate), fraction of the summed valve term.
    pub model_error_fraction: f64,
    /// Bandwidth of the Hall channel's first-order low-pass, Hz.
    pub hall_bandwidth_hz: f64,
    /// Noise of one leg-force sample after undoing that low-pass, N rms.
    pub hall_noise_rms_n: f64,
}

/// The supervisor's limits, SI.
#[derive(Debug, Clone, PartialEq)]
pub struct SupervisorLimits {
    /// Plausible raw LVDT voltage, `[min, max]` V (beyond: wire break, short).
    pub lvdt_range_v: [f64; 2],
    /// Plausible Hall current, `[min, max]` A.
    pub hall_range_a: [f64; 2],
    /// Leg length end stops, `[min, max]` m.
    pub leg_length_range_m: [f64; 2],
    /// Largest physically possible leg speed, m/s (rate-of-change check).
    pub max_leg_speed_m_per_s: f64,
    /// Stuck sensor: no change over this window while commanded hard, s.
    pub stuck_window_s: f64,
    /// The LVDT's noise band, m: a reading that stays within it over
    /// `stuck_window_s` is stuck; the rate check allows this much on top of
    /// `max_leg_speed_m_per_s * period`.
    pub lvdt_noise_band_m: f64,
    /// Stuck sensor: only checked when |valve command| exceeds this, V.
    pub stuck_min_command_v: f64,
    /// White noise of one LVDT sample, as leg length, m rms (the stuck
    /// detector's likelihood model: see `rig_loop::supervisor`).
    pub lvdt_noise_rms_m: f64,
    /// Largest deceleration of a leg the stuck detector assumes between its
    /// last moving readings and the present, m/s^2.
    pub stuck_max_decel_m_per_s2: f64,
    /// Stuck detector: false-alarm probability per leg and sample on a live
    /// sensor; the evidence threshold is `ln(1 / p)` nats.
    pub stuck_false_alarm_per_sample: f64,
    /// Stuck detector, at rest (no motion evidence): this many identical
    /// readings in a row trip (`afc-rig check` says how many the rig's
    /// sensors need).
    pub stuck_rest_identical_samples: u32,
    /// Largest tolerated leg following error, m.
    pub following_error_max_m: f64,
    /// Width of the soft end-stop zone inside each end stop, m.
    pub soft_end_stop_m: f64,
    /// Largest plausible |leg force|, N.
    pub force_max_n: f64,
    /// Largest tolerated forward-kinematics residual, m.
    pub fk_residual_max_m: f64,
    /// Consecutive missed deadlines that trip a fault.
    pub deadline_misses_max: u32,
    /// Park pose `[x, y, z, psi, theta, phi]`, m and rad.
    pub park_pose: [f64; 6],
    /// Speed of the ramp to the park pose, m/s (per leg).
    pub park_speed_m_per_s: f64,
    /// Park reached when every leg is within this, m.
    pub park_tolerance_m: f64,
    /// Give up ramping and cut the valves after this long, s.
    pub park_timeout_s: f64,
    /// Plausible supply pressure at each P port, `[min, max]` Pa: below, the
    /// leg's supply is lost; above, the transducer or the relief valve has
    /// failed. `None`: the rig has no supply transducers
    /// (`[supply_pressure].range_bar`).
    pub supply_range_pa: Option<[f64; 2]>,
    /// Plausible chamber pressure, `[min, max]` Pa (beyond: transducer
    /// fault). `None`: no chamber transducers (`[chamber_pressure].range_bar`).
    pub chamber_range_pa: Option<[f64; 2]>,
    /// The model-based supply-loss check for rigs without supply
    /// transducers (`None`: off).
    pub supply_residual: Option<SupplyResidualLimits>,
    /// What a run does when the LVDT noise it measures is well above
    /// `lvdt_noise_rms_m` (`supervisor.lvdt_noise_excess`).
    pub lvdt_noise_excess: LvdtNoisePolicy,
}

/// What a run does when a leg's LVDT noise, measured as it runs, is well
/// above what the stuck detector assumes (`supervisor.lvdt_noise_rms_mm`):
/// `supervisor.lvdt_noise_excess = "warn"` (default) or `"fault"`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LvdtNoisePolicy {
    /// A warning, once per leg; the run goes on.
    #[default]
    Warn,
    /// The warning, then a trip (the controlled stop: ramp to park).
    Fault,
}

/// Where `afc-rig calibrate` gets the known leg lengths from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ReferenceKind {
    /// The operator measures each leg (gauge, tape, laser) and types it in.
    Prompt,
    /// A reference transducer per leg on IIO channels (`reference_channels`).
    Iio,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct CalibrationToml {
    file: PathBuf,
    reference: ReferenceKind,
    #[serde(default)]
    reference_channels: Vec<ChannelRef>,
    reference_m_per_v: Option<Signed<MPerV>>,
    reference_offset_m: Option<Q<CoordinateM>>,
    max_age_days: Q<AgeDays>,
    tolerance_rms_mm: Q<SmallMm>,
    max_repeats: Int<1, 1000>,
    /// A line fit with a residual needs at least 3 positions.
    points: Int<3, 10_000>,
    settle_s: Q<SettleS>,
    move_speed_m_per_s: Q<LegSpeedMS>,
    stroke_margin_mm: Q<MarginMm>,
    #[serde(default)]
    rest_position_m: Option<[Q<CoordinateM>; 3]>,
    #[serde(default)]
    rest_attitude_deg: Option<[Q<AttitudeDeg>; 3]>,
    #[serde(default)]
    rest_tolerance_mm: Option<Q<SmallMm>>,
}

/// The pose the platform rests at before a run (`[calibration]
/// rest_position_m`, `rest_attitude_deg`, `rest_tolerance_mm`): the lengths
/// read at rest must agree with its leg lengths.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RestPose {
    /// `[x, y, z, psi, theta, phi]`, m and rad.
    pub pose: [f64; 6],
    /// Largest disagreement of a leg, m.
    pub tolerance_m: f64,
}

/// Calibration settings, SI.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationSettings {
    /// The calibration file (resolved against the config's directory).
    pub file: PathBuf,
    /// Where the known lengths come from.
    pub reference: ReferenceKind,
    /// With `reference = "iio"`: one channel per leg (in `[iio.devices]`).
    pub reference_channels: Vec<ChannelRef>,
    /// Reference transducer: length = `m_per_v * volts + offset_m`.
    pub reference_m_per_v: f64,
    /// Reference transducer offset, m.
    pub reference_offset_m: f64,
    /// Oldest calibration the loop accepts, seconds.
    pub max_age_s: f64,
    /// A leg's fit is accepted when its residual RMS is under this, m.
    pub tolerance_rms_m: f64,
    /// Fits tried per leg before calibration gives up.
    pub max_repeats: u32,
    /// Known positions visited per leg.
    pub points: u32,
    /// Wait at each position before sampling, s.
    pub settle_s: f64,
    /// Speed between positions, m/s.
    pub move_speed_m_per_s: f64,
    /// Stay this far inside the end stops, m.
    pub stroke_margin_m: f64,
    /// The known rest pose the lengths read at rest are checked against
    /// (`None`: not checked).
    pub rest: Option<RestPose>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RigToml {
    backend: Backend,
    #[serde(default)]
    iio: Option<IioConfig>,
    #[serde(default)]
    spi: Option<SpiConfig>,
    legs: Vec<LegChannels>,
    gpio: GpioToml,
    realtime: RealtimeConfig,
    supervisor: SupervisorToml,
    calibration: CalibrationToml,
    #[serde(default)]
    supply_pressure: Option<SupplyPressureToml>,
    #[serde(default)]
    chamber_pressure: Option<ChamberPressureToml>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SupplyPressureToml {
    channels: Vec<ChannelRef>,
    bar_per_v: Signed<BarPerV>,
    zero_v: Option<Q<VoltageV>>,
    range_bar: Interval<SupplyBandBar>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ChamberPressureToml {
    cap: Vec<ChannelRef>,
    rod: Vec<ChannelRef>,
    bar_per_v: Signed<BarPerV>,
    zero_v: Option<Q<VoltageV>>,
    range_bar: Interval<GaugeBar>,
}

/// A pressure transducer's law: gauge pressure `(volts - zero_v) * pa_per_v`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PressureTransducer {
    /// Sensitivity, Pa per volt.
    pub pa_per_v: f64,
    /// Output at zero gauge pressure, V.
    pub zero_v: f64,
}

impl PressureTransducer {
    /// Gauge pressure, Pa, from the transducer's output volts.
    pub fn pressure_pa(&self, volts: f64) -> f64 {
        (volts - self.zero_v) * self.pa_per_v
    }

    /// The output volts for a gauge pressure (what a simulated transducer
    /// serves).
    pub fn volts(&self, pressure_pa: f64) -> f64 {
        pressure_pa / self.pa_per_v + self.zero_v
    }
}

/// `[supply_pressure]`: a pressure transducer at each valve's P port. Optional:
/// a rig without them finds a lost supply only through its effects on the
/// motion (docs/rig.md).
#[derive(Debug, Clone, PartialEq)]
pub struct SupplyPressureConfig {
    /// One input per leg, leg 1 first. Legs fed by one manifold may share a
    /// transducer (the same channel repeated).
    pub channels: [ChannelRef; LEGS],
    /// The transducers' law.
    pub transducer: PressureTransducer,
}

/// `[chamber_pressure]`: transducers on both chambers of each cylinder.
/// Optional; `force_source = "pressure"` in `controller.toml` needs them
/// (the leg force is then `A1 P1 - A2 P2`, and the actuator loop uses the
/// measured pressures instead of estimating them from the force).
#[derive(Debug, Clone, PartialEq)]
pub struct ChamberPressureConfig {
    /// Cap-side (P1) inputs, leg 1 first.
    pub cap: [ChannelRef; LEGS],
    /// Rod-side (P2) inputs, leg 1 first.
    pub rod: [ChannelRef; LEGS],
    /// The transducers' law.
    pub transducer: PressureTransducer,
}

/// A checked `rig.toml`.
#[derive(Debug, Clone, PartialEq)]
pub struct RigConfig {
    /// The file it came from.
    pub path: PathBuf,
    /// The backend in use.
    pub backend: Backend,
    /// `[iio]` (present when `backend = "iio"`).
    pub iio: Option<IioConfig>,
    /// `[spi]` (present when `backend = "spi"`).
    pub spi: Option<SpiConfig>,
    /// The six legs' wiring, leg 1 first.
    pub legs: [LegChannels; LEGS],
    /// GPIO lines (paths resolved).
    pub gpio: GpioConfig,
    /// Real-time settings.
    pub realtime: RealtimeConfig,
    /// Supervisor limits.
    pub supervisor: SupervisorLimits,
    /// Calibration settings.
    pub calibration: CalibrationSettings,
    /// Supply pressure transducers, if the rig has them.
    pub supply_pressure: Option<SupplyPressureConfig>,
    /// Chamber pressure transducers, if the rig has them.
    pub chamber_pressure: Option<ChamberPressureConfig>,
}

impl RigConfig {
    /// Read and check `path`.
    pub fn load(path: &Path) -> Result<RigConfig, ConfigError> {
        let text = read_file(path)?;
        Self::from_str(&text, path)
    }

    /// Check `text` as if read from `path` (used for messages and to resolve
    /// relative paths).
    #[allow(clippy::should_implement_trait)]
    pub fn from_str(text: &str, path: &Path) -> Result<RigConfig, ConfigError> {
        let file = path.display().to_string();
        let ck = Checker::new(&file, text);
        let raw: RigToml = ck.parse()?;
        let base = path.parent().unwrap_or(Path::new("."));
        let resolve = |p: &Path| -> PathBuf {
            if p.is_absolute() {
                p.to_path_buf()
            } else {
                base.join(p)
            }
        };
        check_backend(&ck, &raw)?;
        let legs = check_legs(&ck, &raw)?;
        let fix = |l: &GpioLine| -> GpioLine {
            match l {
                GpioLine::File { file } => GpioLine::File {
                    file: resolve(file),
                },
                cdev => cdev.clone(),
            }
        };
        let gpio = GpioConfig {
            valve_enable: fix(&raw.gpio.valve_enable),
            heartbeat: raw.gpio.heartbeat.as_ref().map(fix),
            watchdog_timeout_s: check_watchdog(&ck, &raw.gpio)?,
            arm: check_arm(&ck, &raw.gpio)?.map(|a| ArmLine {
                line: fix(&a.line),
                ..a
            }),
        };
        let mut rt = raw.realtime.clone();
        rt.lockstep_socket = rt.lockstep_socket.as_deref().map(resolve);
        if rt.lockstep_socket.is_some() {
            check_lockstep_is_simulated(&ck, raw.backend, &gpio)?;
        }
        let mut supervisor = check_supervisor(&ck, &raw.supervisor)?;
        let (supply, chamber) = check_pressures(&ck, &raw)?;
        supervisor.supply_range_pa = supply.as_ref().map(|s| s.1);
        supervisor.chamber_range_pa = chamber.as_ref().map(|c| c.1);
        let mut calibration = check_calibration(&ck, &raw, &supervisor)?;
        calibration.file = resolve(&calibration.file);
        let iio = raw.iio.map(|mut i| {
            i.sysfs_root = resolve(&i.sysfs_root);
            i
        });
        Ok(RigConfig {
            path: path.to_path_buf(),
            backend: raw.backend,
            iio,
            spi: raw.spi,
            legs,
            gpio,
            realtime: rt,
            supervisor,
            calibration,
            supply_pressure: supply.map(|s| s.0),
            chamber_pressure: chamber.map(|c| c.0),
        })
    }
}

/// The backend's section is present; each IIO device is found one way.
fn check_backend(ck: &Checker<'_>, raw: &RigToml) -> Result<(), ConfigError> {
    match raw.backend {
        Backend::Iio => {
            let iio = raw.iio.as_ref().ok_or_else(|| {
                ck.invalid_key("backend", "backend = \"iio\" needs an [iio] section")
            })?;
            for (name, d) in &iio.devices {
                let n = [d.name.is_some(), d.label.is_some(), d.path.is_some()]
                    .iter()
                    .filter(|b| **b)
                    .count();
                if n != 1 {
                    return Err(ck.invalid_key(
                        &format!("iio.devices.{name}"),
                        "give exactly one of `name`, `label` or `path`",
                    ));
                }
            }
        }
        Backend::Spi => {
            raw.spi.as_ref().ok_or_else(|| {
                ck.invalid_key("backend", "backend = \"spi\" needs a [spi] section")
            })?;
        }
    }
    Ok(())
}

/// Six legs on known channels of the right kind, no channel used twice.
fn check_legs(ck: &Checker<'_>, raw: &RigToml) -> Result<[LegChannels; LEGS], ConfigError> {
    let mut seen: BTreeMap<(String, u32, bool), String> = BTreeMap::new();
    for (i, leg) in raw.legs.iter().enumerate() {
        for (what, c, input) in [
            ("lvdt", &leg.lvdt, true),
            ("hall", &leg.hall, true),
            ("valve", &leg.valve, false),
        ] {
            check_channel(ck, raw, &format!("legs[{i}].{what}"), i, what, c, input)?;
        }
    }
    if raw.legs.len() != LEGS {
        return Err(ck.invalid_key(
            "legs",
            format!(
                "a Stewart platform has {LEGS} legs; found {} [[legs]] entries",
                raw.legs.len()
            ),
        ));
    }
    for (i, leg) in raw.legs.iter().enumerate() {
        for (what, c, input) in [
            ("lvdt", &leg.lvdt, true),
            ("hall", &leg.hall, true),
            ("valve", &leg.valve, false),
        ] {
            let here = format!("leg {} {what}", i + 1);
            if let Some(prev) = seen.insert((c.device.clone(), c.channel, input), here.clone()) {
                return Err(ck.invalid_key(
                    &format!("legs[{i}].{what}.channel"),
                    format!(
                        "{here} uses {} channel {}, already used by {prev}",
                        c.device, c.channel
                    ),
                ));
            }
        }
    }
    raw.legs
        .clone()
        .try_into()
        .map_err(|_| ck.invalid_key("legs", "expected six legs"))
}

/// `gpio.watchdog_timeout_s`: only with a heartbeat line to watch.
fn check_watchdog(ck: &Checker<'_>, g: &GpioToml) -> Result<Option<f64>, ConfigError> {
    match (&g.watchdog_timeout_s, &g.heartbeat) {
        (Some(_), None) => Err(ck.invalid_key(
            "gpio.watchdog_timeout_s",
            "is the timeout of the watchdog on the heartbeat line, but there is no gpio.heartbeat: add the line or remove this key",
        )),
        (t, _) => Ok(t.as_ref().map(|t| t.get())),
    }
}

/// `gpio.arm` and its debounce: a debounce only with an arm line, the arm
/// line not one of the outputs.
fn check_arm(ck: &Checker<'_>, g: &GpioToml) -> Result<Option<ArmLine>, ConfigError> {
    let Some(line) = &g.arm else {
        return match g.arm_debounce_periods {
            Some(_) => Err(ck.invalid_key(
                "gpio.arm_debounce_periods",
                "debounces the arm input, but there is no gpio.arm: add the arm line or remove this key",
            )),
            None => Ok(None),
        };
    };
    let same = |a: &GpioLine, b: &GpioLine| match (a, b) {
        (
            GpioLine::Cdev { chip, line, .. },
            GpioLine::Cdev {
                chip: c, line: l, ..
            },
        ) => chip.file_name() == c.file_name() && line == l,
        (GpioLine::File { file }, GpioLine::File { file: f }) => file == f,
        _ => false,
    };
    for (name, out) in [
        ("gpio.valve_enable", Some(&g.valve_enable)),
        ("gpio.heartbeat", g.heartbeat.as_ref()),
    ] {
        if out.is_some_and(|o| same(o, line)) {
            return Err(ck.invalid_key(
                "gpio.arm",
                format!("the arm input is the same line as {name} (an output): wire it to a line of its own"),
            ));
        }
    }
    Ok(Some(ArmLine {
        line: line.clone(),
        debounce_periods: g
            .arm_debounce_periods
            .map_or(ARM_DEBOUNCE_PERIODS, |n| n.get() as u32),
    }))
}

/// `realtime.lockstep_socket` replaces the real-time clock with a simulated
/// plant's: it is for the simulated tree (`afc-rig serve-sim` writes it with
/// the IIO backend and file GPIO lines). A config that drives hardware (the
/// SPI converters, or a GPIO chip line for the valve enable or heartbeat)
/// with it set is refused, so a production `rig.toml` cannot enable it by
/// accident.
fn check_lockstep_is_simulated(
    ck: &Checker<'_>,
    backend: Backend,
    gpio: &GpioConfig,
) -> Result<(), ConfigError> {
    let hardware = if backend == Backend::Spi {
        Some("backend = \"spi\" drives the SPI converters")
    } else if matches!(gpio.valve_enable, GpioLine::Cdev { .. }) {
        Some("gpio.valve_enable is a GPIO chip line")
    } else if matches!(gpio.heartbeat, Some(GpioLine::Cdev { .. })) {
        Some("gpio.heartbeat is a GPIO chip line")
    } else if matches!(
        gpio.arm,
        Some(ArmLine {
            line: GpioLine::Cdev { .. },
            ..
        })
    ) {
        Some("gpio.arm is a GPIO chip line")
    } else {
        None
    };
    match hardware {
        None => Ok(()),
        Some(why) => Err(ck.invalid_key(
            "realtime.lockstep_socket",
            format!(
                "the lock-step socket is for the simulated plant only (hardware in the loop, `afc-rig serve-sim`), but this config drives real hardware ({why}): remove the key"
            ),
        )),
    }
}

/// `[calibration]` in SI, its IIO reference channels known and its margins
/// inside the supervisor's end stops.
fn check_calibration(
    ck: &Checker<'_>,
    raw: &RigToml,
    supervisor: &SupervisorLimits,
) -> Result<CalibrationSettings, ConfigError> {
    let c = &raw.calibration;
    if c.reference == ReferenceKind::Iio {
        if c.reference_channels.len() != LEGS {
            return Err(ck.invalid_key(
                "calibration.reference_channels",
                format!("reference = \"iio\" needs one channel per leg, {LEGS} in all"),
            ));
        }
        let known = raw.iio.as_ref().map(|i| &i.devices);
        for (i, r) in c.reference_channels.iter().enumerate() {
            if !known.is_some_and(|d| d.contains_key(&r.device)) {
                return Err(ck.invalid_key(
                    &format!("calibration.reference_channels[{i}].device"),
                    format!("leg {}: no device `{}` in [iio.devices]", i + 1, r.device),
                ));
            }
        }
    }
    let stroke_margin_m = c.stroke_margin_mm.get() * 1e-3;
    let [lo, hi] = supervisor.leg_length_range_m;
    if 2.0 * stroke_margin_m >= hi - lo {
        return Err(ck.invalid_key(
            "calibration.stroke_margin_mm",
            "the margins leave no stroke to calibrate over",
        ));
    }
    Ok(CalibrationSettings {
        file: c.file.clone(),
        reference: c.reference,
        reference_channels: c.reference_channels.clone(),
        reference_m_per_v: c.reference_m_per_v.map_or(1.0, |v| v.get()),
        reference_offset_m: c.reference_offset_m.map_or(0.0, |v| v.get()),
        max_age_s: c.max_age_days.get() * 86_400.0,
        tolerance_rms_m: c.tolerance_rms_mm.get() * 1e-3,
        max_repeats: c.max_repeats.get() as u32,
        points: c.points.get() as u32,
        settle_s: c.settle_s.get(),
        move_speed_m_per_s: c.move_speed_m_per_s.get(),
        stroke_margin_m,
        rest: rest_pose(ck, c)?,
    })
}

/// The rest pose: its three keys together or none.
fn rest_pose(ck: &Checker<'_>, c: &CalibrationToml) -> Result<Option<RestPose>, ConfigError> {
    match (
        &c.rest_position_m,
        &c.rest_attitude_deg,
        &c.rest_tolerance_mm,
    ) {
        (None, None, None) => Ok(None),
        (Some(p), Some(a), Some(t)) => {
            let [x, y, z] = p.map(|v| v.get());
            let [r, q, w] = a.map(|v| v.get().to_radians());
            Ok(Some(RestPose {
                pose: [x, y, z, r, q, w],
                tolerance_m: t.get() * 1e-3,
            }))
        }
        (p, a, _) => {
            let missing = if p.is_none() {
                "calibration.rest_position_m"
            } else if a.is_none() {
                "calibration.rest_attitude_deg"
            } else {
                "calibration.rest_tolerance_mm"
            };
            Err(ck.invalid_key(
                missing,
                "missing: the rest pose needs rest_position_m, rest_attitude_deg and rest_tolerance_mm together (or none of them)",
            ))
        }
    }
}

/// Identical LVDT readings in a row that trip "stuck" without any motion
/// evidence (the at-rest rule). A live LVDT at rest repeats its code with
/// probability p <= LSB / (sqrt(2 pi) sigma) per sample (0.125 for 1 mV rms
/// on a 0.3125 mV LSB); 25 in a row is p^25 <= 1e-12 for any p <= 0.33, i.e.
/// for noise down to 0.38 mV rms, 2.6 times below the shipped figure
/// (1e-12 with p = 0.125 alone would need 14). The default of
/// `supervisor.stuck_rest_identical_samples`; `afc-rig check` measures p and
/// says how many a quieter sensor needs: `ln P_fa / ln p`.
pub const STUCK_IDENTICAL_SAMPLES: u32 = 25;

/// `[supervisor]` in SI; the soft end-stop zones leave some stroke.
fn check_supervisor(ck: &Checker<'_>, s: &SupervisorToml) -> Result<SupervisorLimits, ConfigError> {
    let (lo, hi) = s.leg_length_range_m.get();
    let soft = s.soft_end_stop_mm.get() * 1e-3;
    if 2.0 * soft >= hi - lo {
        return Err(ck.invalid_key(
            "supervisor.soft_end_stop_mm",
            "the soft end-stop zones cover the whole stroke",
        ));
    }
    let [x, y, z] = s.park_position_m.map(|v| v.get());
    let [a, b, c] = s.park_attitude_deg.map(|v| v.get().to_radians());
    let mm = |v: Q<SmallMm>| v.get() * 1e-3;
    Ok(SupervisorLimits {
        lvdt_range_v: s.lvdt_range_v.get().into(),
        hall_range_a: s.hall_range_a.get().into(),
        leg_length_range_m: [lo, hi],
        max_leg_speed_m_per_s: s.max_leg_speed_m_per_s.get(),
        stuck_window_s: s.stuck_window_s.get(),
        lvdt_noise_band_m: mm(s.lvdt_noise_band_mm),
        stuck_min_command_v: s.stuck_min_command_v.get(),
        lvdt_noise_rms_m: mm(s.lvdt_noise_rms_mm),
        stuck_max_decel_m_per_s2: s.stuck_max_decel_m_per_s2.get(),
        stuck_false_alarm_per_sample: s.stuck_false_alarm_per_sample.get(),
        stuck_rest_identical_samples: s
            .stuck_rest_identical_samples
            .map_or(STUCK_IDENTICAL_SAMPLES, |v| v.get() as u32),
        following_error_max_m: mm(s.following_error_max_mm),
        soft_end_stop_m: soft,
        force_max_n: s.force_max_n.get(),
        fk_residual_max_m: mm(s.fk_residual_max_mm),
        deadline_misses_max: s.deadline_misses_max.get() as u32,
        park_pose: [x, y, z, a, b, c],
        park_speed_m_per_s: s.park_speed_m_per_s.get(),
        park_tolerance_m: mm(s.park_tolerance_mm),
        park_timeout_s: s.park_timeout_s.get(),
        supply_range_pa: None,
        chamber_range_pa: None,
        lvdt_noise_excess: s.lvdt_noise_excess,
        supply_residual: s.supply_residual.as_ref().map(|r| SupplyResidualLimits {
            threshold_nats: r.threshold_nats.get(),
            window_periods: r.window_periods.as_usize(),
            model_error_fraction: r.model_error.get(),
            hall_bandwidth_hz: r.hall_bandwidth_hz.get(),
            hall_noise_rms_n: r.hall_noise_rms_n.get(),
        }),
    })
}

/// A channel `c` (at `key`, of leg `leg`, a `what`) names a device of the
/// backend's section; on SPI also the right kind (ADC for inputs, DAC for
/// outputs) and a channel the device has.
fn check_channel(
    ck: &Checker<'_>,
    raw: &RigToml,
    key: &str,
    leg: usize,
    what: &str,
    c: &ChannelRef,
    want_adc: bool,
) -> Result<(), ConfigError> {
    let leg = leg + 1;
    match raw.backend {
        Backend::Iio => {
            if !raw
                .iio
                .as_ref()
                .is_some_and(|d| d.devices.contains_key(&c.device))
            {
                return Err(ck.invalid_key(
                    &format!("{key}.device"),
                    format!("leg {leg}: no device `{}` in [iio.devices]", c.device),
                ));
            }
        }
        Backend::Spi => {
            let Some(dev) = raw.spi.as_ref().and_then(|s| s.devices.get(&c.device)) else {
                return Err(ck.invalid_key(
                    &format!("{key}.device"),
                    format!("leg {leg}: no device `{}` in [spi.devices]", c.device),
                ));
            };
            if dev.is_adc() != want_adc {
                let kind = if want_adc {
                    "an ADC (ads8688)"
                } else {
                    "a DAC (ad5754)"
                };
                return Err(ck.invalid_key(
                    &format!("{key}.device"),
                    format!("leg {leg}: {what} needs {kind}, `{}` is not one", c.device),
                ));
            }
            if c.channel >= dev.channels() {
                return Err(ck.invalid_key(
                    &format!("{key}.channel"),
                    format!(
                        "leg {leg}: `{}` has channels 0..{}, not {}",
                        c.device,
                        dev.channels() - 1,
                        c.channel
                    ),
                ));
            }
        }
    }
    Ok(())
}

/// Six input channels of `section.name` (a per-leg list of transducers):
/// known devices, ADC inputs, none on a leg's LVDT or Hall input nor on one in
/// `taken`; repeats within the list only if `shared_ok`. The checked inputs
/// are added to `taken`.
#[allow(clippy::too_many_arguments)]
fn check_inputs(
    ck: &Checker<'_>,
    raw: &RigToml,
    section: &str,
    name: &str,
    what: &str,
    list: &[ChannelRef],
    shared_ok: bool,
    taken: &mut Vec<(ChannelRef, String)>,
) -> Result<[ChannelRef; LEGS], ConfigError> {
    let key = format!("{section}.{name}");
    if list.len() != LEGS {
        let hint = if shared_ok {
            " (repeat a channel for legs sharing a transducer)"
        } else {
            ""
        };
        return Err(ck.invalid_key(
            &key,
            format!(
                "one channel per leg, {LEGS} in all{hint}; found {}",
                list.len()
            ),
        ));
    }
    let mut mine: Vec<(ChannelRef, String)> = Vec::new();
    for (i, c) in list.iter().enumerate() {
        let ckey = format!("{key}[{i}]");
        check_channel(ck, raw, &ckey, i, what, c, true)?;
        let here = format!("leg {}'s {what}", i + 1);
        let legs = raw.legs.iter().enumerate().flat_map(|(j, l)| {
            [
                (&l.lvdt, format!("leg {}'s lvdt", j + 1)),
                (&l.hall, format!("leg {}'s hall", j + 1)),
            ]
        });
        let others = taken.iter().map(|(r, w)| (r, w.clone()));
        let repeats = mine
            .iter()
            .filter(|_| !shared_ok)
            .map(|(r, w)| (r, w.clone()));
        for (other, who) in legs.chain(others).chain(repeats) {
            if other == c {
                return Err(ck.invalid_key(
                    &format!("{ckey}.channel"),
                    format!(
                        "{here} uses {} channel {}, already {who}",
                        c.device, c.channel
                    ),
                ));
            }
        }
        mine.push((c.clone(), here));
    }
    taken.extend(mine);
    list.to_vec()
        .try_into()
        .map_err(|_| ck.invalid_key(&key, "expected six channels"))
}

/// A section's transducer law and plausible band, SI.
fn transducer(
    bar_per_v: Signed<BarPerV>,
    zero_v: Option<Q<VoltageV>>,
    (lo, hi): (f64, f64),
) -> (PressureTransducer, [f64; 2]) {
    let law = PressureTransducer {
        pa_per_v: bar_per_v.get() * 1e5,
        zero_v: zero_v.map_or(0.0, |v| v.get()),
    };
    (law, [lo * 1e5, hi * 1e5])
}

/// `[supply_pressure]` and `[chamber_pressure]`, checked against the backend's
/// devices, the legs' inputs and each other.
#[allow(clippy::type_complexity)]
fn check_pressures(
    ck: &Checker<'_>,
    raw: &RigToml,
) -> Result<
    (
        Option<(SupplyPressureConfig, [f64; 2])>,
        Option<(ChamberPressureConfig, [f64; 2])>,
    ),
    ConfigError,
> {
    let mut taken = Vec::new();
    let supply = match &raw.supply_pressure {
        Some(sp) => {
            let (sec, what) = ("supply_pressure", "supply transducer");
            let channels = check_inputs(
                ck,
                raw,
                sec,
                "channels",
                what,
                &sp.channels,
                true,
                &mut taken,
            )?;
            let (transducer, band) = transducer(sp.bar_per_v, sp.zero_v, sp.range_bar.get());
            Some((
                SupplyPressureConfig {
                    channels,
                    transducer,
                },
                band,
            ))
        }
        None => None,
    };
    let chamber = match &raw.chamber_pressure {
        Some(cp) => {
            let sec = "chamber_pressure";
            let cap = check_inputs(
                ck,
                raw,
                sec,
                "cap",
                "cap-side transducer",
                &cp.cap,
                false,
                &mut taken,
            )?;
            let rod = check_inputs(
                ck,
                raw,
                sec,
                "rod",
                "rod-side transducer",
                &cp.rod,
                false,
                &mut taken,
            )?;
            let (transducer, band) = transducer(cp.bar_per_v, cp.zero_v, cp.range_bar.get());
            Some((
                ChamberPressureConfig {
                    cap,
                    rod,
                    transducer,
                },
                band,
            ))
        }
        None => None,
    };
    Ok((supply, chamber))
}

#[cfg(test)]
mod tests {
    use super::*;
    use config_diag::ErrorKind;

    fn shipped() -> String {
        std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../configs/rig.toml"
        ))
        .unwrap()
    }

    fn load(text: &str) -> Result<RigConfig, ConfigError> {
        RigConfig::from_str(text, Path::new("/etc/afc/rig.toml"))
    }

    #[test]
    fn shipped_config_loads_and_converts_units() {
        let c = load(&shipped()).unwrap();
        assert_eq!(c.backend, Backend::Iio);
        assert_eq!(
            c.calibration.file,
            PathBuf::from("/etc/afc/calibration.toml")
        );
        assert!((c.supervisor.following_error_max_m - 0.01).abs() < 1e-12);
        assert!(c.calibration.max_age_s > 86_400.0);
        assert!(
            c.spi.is_some(),
            "the shipped file documents the SPI wiring too"
        );
    }

    /// The HIL-only lock-step socket in a production rig.toml (GPIO chip
    /// lines, or the SPI backend) is refused, naming the key and its line;
    /// with file lines (what `serve-sim` writes) it loads.
    #[test]
    fn the_lockstep_socket_is_refused_on_real_hardware() {
        let with_socket = shipped().replacen(
            "allow_unprivileged = false",
            "allow_unprivileged = false\nlockstep_socket = \"sim.sock\"",
            1,
        );
        let line = 1 + with_socket
            .lines()
            .position(|l| l.starts_with("lockstep_socket"))
            .unwrap();
        let e = load(&with_socket).unwrap_err();
        assert_eq!(e.line, Some(line), "{e}");
        let m = e.to_string();
        assert!(
            m.contains("realtime.lockstep_socket")
                && m.contains("gpio.valve_enable is a GPIO chip line"),
            "{m}"
        );
        let spi = with_socket.replacen("backend = \"iio\"", "backend = \"spi\"", 1);
        assert!(
            load(&spi)
                .unwrap_err()
                .to_string()
                .contains("backend = \"spi\"")
        );
        // File lines, as the simulated tree has: accepted.
        let sim = with_socket
            .replacen(
                "valve_enable = { chip = \"/dev/gpiochip0\", line = 17, active_low = false }",
                "valve_enable = { file = \"gpio/valve_enable\" }",
                1,
            )
            .replacen(
                "heartbeat = { chip = \"/dev/gpiochip0\", line = 27 }",
                "heartbeat = { file = \"gpio/heartbeat\" }",
                1,
            );
        // The arm input a chip line: refused too.
        let e = load(&sim).unwrap_err().to_string();
        assert!(e.contains("gpio.arm is a GPIO chip line"), "{e}");
        let sim = sim.replacen(
            "arm = { chip = \"/dev/gpiochip0\", line = 22, active_low = true }",
            "arm = { file = \"gpio/arm\" }",
            1,
        );
        let c = load(&sim).unwrap();
        assert_eq!(
            c.realtime.lockstep_socket,
            Some(PathBuf::from("/etc/afc/sim.sock"))
        );
        // Only the valve enable a chip line: still refused.
        let half = sim.replacen(
            "valve_enable = { file = \"gpio/valve_enable\" }",
            "valve_enable = { chip = \"gpiochip0\", line = 17 }",
            1,
        );
        assert!(load(&half).is_err());
    }

    /// `gpio.arm`: the shipped line and debounce, the default debounce, a
    /// file line resolved, and every refusal naming its key and line.
    #[test]
    fn the_arm_input_loads_debounced_and_bad_values_are_refused_with_the_line() {
        let c = load(&shipped()).unwrap();
        let arm = c
            .gpio
            .arm
            .as_ref()
            .expect("the shipped rig has an arm line");
        assert_eq!(
            arm.line,
            GpioLine::Cdev {
                chip: PathBuf::from("/dev/gpiochip0"),
                line: 22,
                active_low: true
            }
        );
        assert_eq!(arm.debounce_periods, 20);
        let arm_line = "arm = { chip = \"/dev/gpiochip0\", line = 22, active_low = true }";
        let t = shipped().replacen("arm_debounce_periods = 20\n", "", 1);
        assert_eq!(
            load(&t).unwrap().gpio.arm.unwrap().debounce_periods,
            ARM_DEBOUNCE_PERIODS
        );
        let t = shipped().replacen(arm_line, "arm = { file = \"gpio/arm\" }", 1);
        assert_eq!(
            load(&t).unwrap().gpio.arm.unwrap().line,
            GpioLine::File {
                file: PathBuf::from("/etc/afc/gpio/arm")
            }
        );
        // Without the line (and its debounce): no arm input.
        let t = shipped()
            .replacen(&format!("{arm_line}\n"), "", 1)
            .replacen("arm_debounce_periods = 20\n", "", 1);
        assert!(load(&t).unwrap().gpio.arm.is_none());
        let line_of =
            |t: &str, start: &str| 1 + t.lines().position(|l| l.starts_with(start)).unwrap();
        for (from, to, key, kind) in [
            (
                "arm_debounce_periods = 20",
                "arm_debounce_periods = 0",
                "gpio.arm_debounce_periods",
                ErrorKind::Invalid,
            ),
            (
                "arm_debounce_periods = 20",
                "arm_debounce_periods = 1.5",
                "gpio.arm_debounce_periods",
                ErrorKind::Parse,
            ),
            (
                arm_line,
                "arm = { chip = \"/dev/gpiochip0\", line = 17 }",
                "gpio.arm",
                ErrorKind::Invalid,
            ),
            (
                arm_line,
                "arm = { chip = \"/dev/gpiochip0\", line = -22 }",
                "gpio.arm",
                ErrorKind::Parse,
            ),
            (
                arm_line,
                "# no arm line",
                "gpio.arm_debounce_periods",
                ErrorKind::Invalid,
            ),
        ] {
            let t = shipped().replacen(from, to, 1);
            let e = load(&t).unwrap_err();
            assert_eq!((e.kind, e.key.as_str()), (kind, key), "{to}: {e}");
            let at = if key == "gpio.arm" {
                "arm ="
            } else {
                "arm_debounce"
            };
            assert_eq!(e.line, Some(line_of(&t, at)), "{to}: {e}");
        }
        // The same line as the valve enable: named.
        let t = shipped().replacen(arm_line, "arm = { chip = \"gpiochip0\", line = 17 }", 1);
        let e = load(&t).unwrap_err().to_string();
        assert!(e.contains("same line as gpio.valve_enable"), "{e}");
    }

    #[test]
    fn spi_backend_of_the_shipped_wiring_loads() {
        let t = shipped().replacen("backend = \"iio\"", "backend = \"spi\"", 1);
        let c = load(&t).unwrap();
        assert_eq!(c.backend, Backend::Spi);
    }

    #[test]
    fn syntax_error_names_line() {
        let t = shipped().replacen("priority = 80", "priority = = 80", 1);
        let line = 1 + t
            .lines()
            .position(|l| l.starts_with("priority = = 80"))
            .unwrap();
        let e = load(&t).unwrap_err();
        assert_eq!(e.kind, config_diag::ErrorKind::Parse);
        assert_eq!(e.line, Some(line));
        assert_eq!(e.key, "realtime.priority");
        assert!(
            e.to_string()
                .starts_with(&format!("/etc/afc/rig.toml:{line}:")),
            "{e}"
        );
    }

    #[test]
    fn stuck_detector_keys_convert_and_refuse_bad_values_with_the_line() {
        let c = load(&shipped()).unwrap();
        assert!((c.supervisor.lvdt_noise_rms_m - 3e-5).abs() < 1e-15);
        assert_eq!(c.supervisor.stuck_max_decel_m_per_s2, 10.0);
        assert_eq!(c.supervisor.stuck_false_alarm_per_sample, 1e-12);
        for (from, to, key) in [
            (
                "stuck_false_alarm_per_sample = 1e-12",
                "stuck_false_alarm_per_sample = 0.5",
                "supervisor.stuck_false_alarm_per_sample",
            ),
            (
                "stuck_false_alarm_per_sample = 1e-12",
                "stuck_false_alarm_per_sample = 0.0",
                "supervisor.stuck_false_alarm_per_sample",
            ),
            (
                "lvdt_noise_rms_mm = 0.03",
                "lvdt_noise_rms_mm = -0.03",
                "supervisor.lvdt_noise_rms_mm",
            ),
            (
                "stuck_max_decel_m_per_s2 = 10.0",
                "stuck_max_decel_m_per_s2 = 0.0",
                "supervisor.stuck_max_decel_m_per_s2",
            ),
        ] {
            let text = shipped();
            let at = text.find(from).unwrap();
            let t = text.replacen(from, to, 1);
            let want_line = text[..at].matches('\n').count() + 1;
            let e = load(&t).unwrap_err();
            assert_eq!(e.kind, ErrorKind::Invalid, "{key}: {e}");
            assert_eq!(e.key, key);
            assert_eq!(e.line, Some(want_line), "{key}");
        }
    }

    #[test]
    fn unknown_key_is_refused() {
        let t = shipped().replacen("priority = 80", "priority = 80\npriorty = 81", 1);
        let e = load(&t).unwrap_err().to_string();
        assert!(e.contains("priorty"), "{e}");
    }

    #[test]
    fn bad_channel_names_file_key_and_line() {
        let t = shipped().replacen("backend = \"iio\"", "backend = \"spi\"", 1);
        // Put leg 3's valve on DAC channel 7 (the AD5754 has 0..3).
        let idx = t.match_indices("\n[[legs]]\n").nth(2).unwrap().0;
        let (head, tail) = t.split_at(idx);
        let vpos = tail.find("valve = {").unwrap();
        let line_start = tail[vpos..].find("channel = ").unwrap() + vpos + "channel = ".len();
        let mut tail = tail.to_string();
        tail.replace_range(line_start..line_start + 1, "7");
        let t = format!("{head}{tail}");
        let err = load(&t).unwrap_err();
        let expected_line = t[..idx + line_start].matches('\n').count() + 1;
        assert_eq!(err.kind, ErrorKind::Invalid, "{err}");
        assert_eq!(err.key, "legs[2].valve.channel");
        assert_eq!(err.line, Some(expected_line), "{err}");
        assert!(err.reason.contains("leg 3"), "{}", err.reason);
    }

    #[test]
    fn duplicate_channel_is_refused() {
        let t = shipped();
        // Leg 2's LVDT on leg 1's LVDT channel.
        let idx = t.match_indices("\n[[legs]]\n").nth(1).unwrap().0;
        let (head, tail) = t.split_at(idx);
        let tail = tail.replacen(
            "lvdt = { device = \"adc_lvdt\", channel = 1 }",
            "lvdt = { device = \"adc_lvdt\", channel = 0 }",
            1,
        );
        let e = load(&format!("{head}{tail}")).unwrap_err().to_string();
        assert!(e.contains("already used by leg 1 lvdt"), "{e}");
    }

    #[test]
    fn five_legs_are_refused() {
        let t = shipped();
        let idx = t.match_indices("\n[[legs]]\n").nth(5).unwrap().0;
        let end = t[idx..].find("\n\n").map(|e| idx + e).unwrap_or(t.len());
        let t = format!("{}{}", &t[..idx], &t[end..]);
        let e = load(&t).unwrap_err().to_string();
        assert!(e.contains("found 5"), "{e}");
    }

    #[test]
    fn unknown_device_and_bad_limits() {
        let t = shipped().replacen("device = \"dac_valves\"", "device = \"dac_valvez\"", 1);
        assert!(load(&t).unwrap_err().to_string().contains("dac_valvez"));
        let t = shipped().replacen("priority = 80", "priority = 120", 1);
        assert!(load(&t).unwrap_err().to_string().contains("1..=99"));
        let t = shipped().replacen(
            "lvdt_range_v = [-10.2, 10.2]",
            "lvdt_range_v = [10.2, -10.2]",
            1,
        );
        assert!(
            load(&t)
                .unwrap_err()
                .to_string()
                .contains("supervisor.lvdt_range_v")
        );
        let t = shipped().replacen("points = 7", "points = 2", 1);
        let e = load(&t).unwrap_err();
        assert_eq!(e.key, "calibration.points");
        assert!(e.reason.contains("2 must be in 3..="), "{e}");
        // Absurd values the loader once took: refused with their range.
        for (from, to, key) in [
            ("period_s = 0.001", "period_s = 1e-300", "realtime.period_s"),
            (
                "force_max_n = 12000.0",
                "force_max_n = 1e300",
                "supervisor.force_max_n",
            ),
            (
                "hall_v_per_a = 1.0",
                "hall_v_per_a = nan",
                "legs[0].hall_v_per_a",
            ),
            (
                "max_age_days = 90",
                "max_age_days = inf",
                "calibration.max_age_days",
            ),
        ] {
            let e = load(&shipped().replacen(from, to, 1)).unwrap_err();
            assert_eq!((e.kind, e.key.as_str()), (ErrorKind::Invalid, key), "{e}");
            assert!(e.line.is_some(), "{e}");
        }
    }

    #[test]
    fn supply_transducers_load_in_si_and_bad_ones_are_refused() {
        let c = load(&shipped()).unwrap();
        let sp = c.supply_pressure.as_ref().unwrap();
        assert_eq!(sp.transducer.pa_per_v, 25e5);
        assert!((sp.transducer.pressure_pa(4.0) - 100e5).abs() < 1e-6);
        assert!((sp.transducer.volts(100e5) - 4.0).abs() < 1e-12);
        assert_eq!(c.supervisor.supply_range_pa, Some([70e5, 160e5]));
        // Optional: without the section, no transducers and no band.
        let start = shipped().find("[supply_pressure]").unwrap();
        let end = shipped().find("# Character-device GPIO").unwrap();
        let mut t = shipped();
        t.replace_range(start..end, "");
        let c = load(&t).unwrap();
        assert!(c.supply_pressure.is_none() && c.supervisor.supply_range_pa.is_none());

        let err = |t: &str| load(t).unwrap_err().to_string();
        let t = shipped().replacen("    { device = \"adc_supply\", channel = 5 },\n", "", 1);
        let e = err(&t);
        assert!(
            e.contains("supply_pressure.channels") && e.contains("found 5"),
            "{e}"
        );
        let t = shipped().replacen(
            "{ device = \"adc_supply\", channel = 2 }",
            "{ device = \"adc_lvdt\", channel = 4 }",
            1,
        );
        let e = err(&t);
        assert!(e.contains("already leg 5's lvdt"), "{e}");
        let t = shipped().replacen(
            "{ device = \"adc_supply\", channel = 2 }",
            "{ device = \"adc_suply\", channel = 2 }",
            1,
        );
        assert!(err(&t).contains("leg 3: no device `adc_suply`"));
        let t = shipped().replacen("range_bar = [70.0, 160.0]", "range_bar = [0.0, 160.0]", 1);
        let e = err(&t);
        assert!(
            e.contains("supply_pressure.range_bar")
                && e.contains("plausible range [0.001, 2000] bar"),
            "{e}"
        );
        let t = shipped().replacen("bar_per_v = 25.0", "bar_per_v = 0.0", 1);
        assert!(err(&t).contains("supply_pressure.bar_per_v"));
        // Legs sharing one manifold transducer: allowed.
        let mut t = shipped();
        for ch in 1..6 {
            t = t.replacen(
                &format!("{{ device = \"adc_supply\", channel = {ch} }}"),
                "{ device = \"adc_supply\", channel = 0 }",
                1,
            );
        }
        assert!(load(&t).is_ok());
        // On SPI, a transducer on a DAC is refused.
        let t = shipped()
            .replacen("backend = \"iio\"", "backend = \"spi\"", 1)
            .replacen(
                "{ device = \"adc_supply\", channel = 0 }",
                "{ device = \"dac_valves\", channel = 0 }",
                1,
            );
        let e = err(&t);
        let line = 1 + t
            .lines()
            .position(|l| l.trim() == "{ device = \"dac_valves\", channel = 0 },")
            .unwrap();
        assert!(
            e.contains("needs an ADC") && e.contains(&format!("rig.toml:{line}:")),
            "{e}"
        );
    }

    #[test]
    fn chamber_transducers_load_and_may_not_share_channels() {
        let section = |cap_dev: &str, rod_dev: &str| {
            let list = |d: &str| {
                (0..6)
                    .map(|c| format!("{{ device = \"{d}\", channel = {c} }}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            };
            shipped().replacen(
                "adc_supply = { label = \"supply\" }\n",
                "adc_supply = { label = \"supply\" }\nadc_cap = { label = \"cap\" }\nadc_rod = { label = \"rod\" }\n",
                1,
            ) + &format!(
                "\n[chamber_pressure]\ncap = [{}]\nrod = [{}]\nbar_per_v = 25.0\nrange_bar = [-1.0, 200.0]\n",
                list(cap_dev),
                list(rod_dev)
            )
        };
        let c = load(&section("adc_cap", "adc_rod")).unwrap();
        let cp = c.chamber_pressure.as_ref().unwrap();
        assert_eq!(cp.rod[3].device, "adc_rod");
        assert_eq!(cp.rod[3].channel, 3);
        assert_eq!(c.supervisor.chamber_range_pa, Some([-1e5, 200e5]));
        assert!(load(&shipped()).unwrap().chamber_pressure.is_none());
        // Cap and rod on the same inputs: refused, naming both.
        let e = load(&section("adc_cap", "adc_cap"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("chamber_pressure.rod[0].channel")
                && e.contains("leg 1's rod-side transducer uses adc_cap channel 0, already leg 1's cap-side transducer"),
            "{e}"
        );
        // On the supply transducers' inputs: refused.
        let e = load(&section("adc_supply", "adc_rod"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("already leg 1's supply transducer"), "{e}");
        // The band may start below zero but must be ordered.
        // (The appended section is the last `range_bar` in the text.)
        let mut t = section("adc_cap", "adc_rod");
        let at = t.rfind("range_bar = [-1.0, 200.0]").unwrap();
        t.replace_range(at.., "range_bar = [200.0, -1.0]\n");
        assert!(
            load(&t)
                .unwrap_err()
                .to_string()
                .contains("chamber_pressure.range_bar")
        );
    }

    #[test]
    fn missing_file_says_so() {
        let e = RigConfig::load(Path::new("/nonexistent/rig.toml"))
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("/nonexistent/rig.toml: cannot read the file"),
            "{e}"
        );
    }
}
