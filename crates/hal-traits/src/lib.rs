//! # hal-traits: the rig as the controller sees it
//!
//! The hydraulic Stewart platform is reached through exactly these interfaces,
//! whether it is the simulated plant (`hal-sim`) or a real rig PC (`hal-linux`):
//!
//! - the sensors, read once a period in one call ([`LegSensors::read`]) into
//!   one [`SensorFrame`]: six LVDT channels as raw volts (the calibrated leg
//!   length is `y = a x + b` per leg, [`LvdtCalibration`], the paper's
//!   Section 7), six Hall current channels on the valve driver board in
//!   amperes (what the current means as a leg force is a calibration of the
//!   controller's, not of the hardware), and the optional pressure
//!   transducers a rig has ([`Capabilities`]) as `Option`s;
//! - six valve command outputs in volts ([`ValveOutputs::write_valves`]). The
//!   +-10 V limit is the contract of the type [`ValveCommand`]: a command can only
//!   be built clamped and finite, so no caller can forget it and no driver can be
//!   handed a NaN;
//! - a valve-enable / interlock output ([`ValveOutputs::set_valve_enable`]);
//! - optionally, a local arm input ([`ArmSwitch`]);
//! - the loop's time base ([`TimeBase`]): on the rig, [`TimeBase::wait_next_period`]
//!   sleeps until the next absolute deadline; in the simulation, it advances the
//!   plant by one control period. This is what lets one control loop run in both
//!   worlds.
//!
//! embedded-hal 1.0 has no ADC or DAC traits, so a driver for an SPI converter
//! implements these traits on top of its `SpiDevice`; a Linux IIO sysfs backend
//! implements them on files. Errors ([`HalError`]) say which channel failed and how.
//!
//! The crate is `no_std` (build with `--no-default-features`) and allocates
//! nothing; the `alloc` feature (on with `std`) makes a `Box` of a sensor,
//! output or time base one too.
//!
//! ```
//! use hal_traits::{LvdtCalibration, ValveCommand, LEGS, VALVE_LIMIT_V};
//!
//! // A command is clamped by construction and NaN is refused.
//! let cmd = ValveCommand::new([12.0, -3.0, 0.0, 0.5, -11.0, 9.99]).unwrap();
//! assert_eq!(cmd.volts()[0], VALVE_LIMIT_V);
//! assert_eq!(cmd.volts()[4], -VALVE_LIMIT_V);
//! assert!(ValveCommand::new([f64::NAN; LEGS]).is_err());
//!
//! // Calibrated leg length y = a x + b.
//! let cal = LvdtCalibration { gain_m_per_v: [0.03; LEGS], offset_m: [1.3; LEGS] };
//! let mut lengths = [0.0; LEGS];
//! cal.apply(&[0.0, 1.0, -1.0, 0.0, 0.0, 10.0], &mut lengths);
//! assert!((lengths[1] - 1.33).abs() < 1e-12);
//! ```
#![cfg_attr(not(feature = "std"), no_std)]
#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

#[cfg(feature = "alloc")]
extern crate alloc;

/// Number of legs (and of each kind of channel) on a Stewart platform.
pub const LEGS: usize = 6;

/// Magnitude of the valve command range, volts: commands live in `[-10, 10]` V.
pub const VALVE_LIMIT_V: f64 = 10.0;

/// Which kind of channel an error or a reading concerns.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ChannelKind {
    /// LVDT leg displacement sensor (raw volts).
    Lvdt,
    /// Hall current sensor on the valve driver (amperes).
    Hall,
    /// Supply pressure transducer at a valve's P port (pascals), on rigs
    /// that have one.
    Supply,
    /// Chamber pressure transducers of a cylinder (pascals), on rigs that
    /// have them.
    Pressure,
    /// Valve command output (volts).
    Valve,
    /// Valve-enable / interlock output.
    Enable,
    /// Watchdog heartbeat output.
    Heartbeat,
    /// The loop's clock.
    Clock,
}

impl core::fmt::Display for ChannelKind {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            ChannelKind::Lvdt => "LVDT",
            ChannelKind::Hall => "Hall",
            ChannelKind::Supply => "supply pressure",
            ChannelKind::Pressure => "chamber pressure",
            ChannelKind::Valve => "valve",
            ChannelKind::Enable => "valve enable",
            ChannelKind::Heartbeat => "heartbeat",
            ChannelKind::Clock => "clock",
        })
    }
}

/// One channel: its kind and, for per-leg channels, the leg index (0-based).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Channel {
    /// The kind of channel.
    pub kind: ChannelKind,
    /// The leg (0..6) for per-leg channels, `None` for global ones.
    pub leg: Option<u8>,
}

impl Channel {
    /// A per-leg channel (`leg` is 0-based).
    pub const fn leg(kind: ChannelKind, leg: usize) -> Self {
        Channel {
            kind,
            leg: Some(leg as u8),
        }
    }
    /// A global channel (enable, heartbeat, clock).
    pub const fn global(kind: ChannelKind) -> Self {
        Channel { kind, leg: None }
    }
}

impl core::fmt::Display for Channel {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self.leg {
            // Legs are numbered 1..6 for people, as on the rig's wiring.
            Some(l) => write!(f, "{} channel of leg {}", self.kind, l as usize + 1),
            None => write!(f, "{} channel", self.kind),
        }
    }
}

/// How a channel failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FaultKind {
    /// The bus transfer (SPI, file read/write) failed.
    Bus,
    /// The device did not answer in time.
    Timeout,
    /// The device answered with something that is not a reading (parse error,
    /// bad frame, wrong channel id).
    BadData,
    /// The reading is not a finite number.
    NotFinite,
    /// The reading is outside what the converter can produce.
    OutOfRange,
    /// The device or channel is not there (unplugged, not configured).
    Missing,
    /// The backend does not offer this channel.
    Unsupported,
}

impl core::fmt::Display for FaultKind {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            FaultKind::Bus => "bus transfer failed",
            FaultKind::Timeout => "device timed out",
            FaultKind::BadData => "device returned malformed data",
            FaultKind::NotFinite => "reading is not finite",
            FaultKind::OutOfRange => "reading out of the converter's range",
            FaultKind::Missing => "device or channel missing",
            FaultKind::Unsupported => "not supported by this backend",
        })
    }
}

/// An error from the hardware layer: which channel, and how it failed.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum HalError {
    /// A read from a sensor channel failed.
    #[error("reading the {channel} failed: {fault}")]
    Read {
        /// The channel.
        channel: Channel,
        /// What went wrong.
        fault: FaultKind,
    },
    /// A write to an output channel failed.
    #[error("writing the {channel} failed: {fault}")]
    Write {
        /// The channel.
        channel: Channel,
        /// What went wrong.
        fault: FaultKind,
    },
    /// A valve command was refused before it reached the hardware because it
    /// was not a finite number.
    #[error("valve command for leg {} is not finite", leg + 1)]
    NonFiniteCommand {
        /// The leg (0-based) whose command was not finite.
        leg: usize,
    },
    /// The time base could not keep the period (the loop is late by this much).
    #[error("control period overrun by {late_s:.6} s")]
    Overrun {
        /// How late the wake-up was, seconds.
        late_s: f64,
    },
    /// The time base failed (clock read or sleep error).
    #[error("the loop's clock failed: {fault}")]
    Clock {
        /// What went wrong.
        fault: FaultKind,
    },
}

/// A set of six valve commands, in volts, clamped to `[-10, 10]` V and finite.
///
/// This is the only way to hand a command to [`ValveOutputs::write_valves`], so
/// the clamp is part of the interface's contract: a driver may rely on it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ValveCommand {
    volts: [f64; LEGS],
}

impl ValveCommand {
    /// All valves at null (0 V): spools centred, no flow.
    pub const NULL: ValveCommand = ValveCommand { volts: [0.0; LEGS] };

    /// Clamp six commands to `[-10, 10]` V. A NaN is refused with the leg it was
    /// found on; infinities are clamped like any other out-of-range value.
    pub fn new(volts: [f64; LEGS]) -> Result<Self, HalError> {
        let mut out = [0.0; LEGS];
        for (leg, (o, v)) in out.iter_mut().zip(volts.iter()).enumerate() {
            if v.is_nan() {
                return Err(HalError::NonFiniteCommand { leg });
            }
            *o = v.clamp(-VALVE_LIMIT_V, VALVE_LIMIT_V);
        }
        Ok(ValveCommand { volts: out })
    }

    /// The clamped commands, volts.
    pub const fn volts(&self) -> &[f64; LEGS] {
        &self.volts
    }

    /// Which legs were clamped when this command was built from `requested`.
    pub fn saturated(requested: &[f64; LEGS]) -> [bool; LEGS] {
        let mut s = [false; LEGS];
        for (o, r) in s.iter_mut().zip(requested.iter()) {
            *o = r.abs() >= VALVE_LIMIT_V;
        }
        s
    }
}

impl Default for ValveCommand {
    fn default() -> Self {
        Self::NULL
    }
}

/// The LVDT calibration of the paper's Section 7: leg length `y = a x + b`, with
/// `x` the raw LVDT voltage, per leg.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LvdtCalibration {
    /// Gain `a` per leg, metres per volt.
    pub gain_m_per_v: [f64; LEGS],
    /// Offset `b` per leg, metres.
    pub offset_m: [f64; LEGS],
}

impl LvdtCalibration {
    /// Calibrated leg lengths (m) from raw LVDT volts: `y = a x + b`.
    pub fn apply(&self, raw_v: &[f64; LEGS], leg_length_m: &mut [f64; LEGS]) {
        for i in 0..LEGS {
            leg_length_m[i] = self.gain_m_per_v[i] * raw_v[i] + self.offset_m[i];
        }
    }
}

/// One period's raw readings: every sensor channel of the rig, as the
/// converters give them. The optional transducers are `Option`s: a rig
/// fills the ones it has ([`LegSensors::read`]) and leaves the others
/// `None`.
///
/// A new kind of sensor is a field here and a line in each backend that
/// has it; code that does not use it is not touched.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SensorFrame {
    /// The six LVDT channels, raw volts.
    pub lvdt_v: [f64; LEGS],
    /// The six Hall current channels of the valve drivers, amperes.
    pub hall_a: [f64; LEGS],
    /// The six legs' chamber pressures `(P1, P2)`, pascals, on rigs that
    /// have the transducers.
    pub chamber_pa: Option<[(f64, f64); LEGS]>,
    /// The supply pressure at each leg's valve P port, pascals (gauge), on
    /// rigs that have the transducers. Several legs may share one
    /// transducer (a manifold).
    pub supply_pa: Option<[f64; LEGS]>,
}

impl SensorFrame {
    /// The frame before a read: NaN on every channel, each optional
    /// transducer `have` names as `Some` of NaN, the others `None`. A read
    /// that fails part-way into it leaves NaN, never an earlier period's
    /// value, on the channels it did not reach. (Every field is named here:
    /// a new channel does not compile until it has its line.)
    ///
    /// ```
    /// use hal_traits::{Capabilities, SensorFrame};
    /// let f = SensorFrame::unread(Capabilities::pressures(false, true));
    /// assert!(f.lvdt_v[0].is_nan() && f.chamber_pa.is_none());
    /// assert!(f.supply_pa.is_some_and(|p| p[5].is_nan()));
    /// ```
    pub const fn unread(have: Capabilities) -> SensorFrame {
        SensorFrame {
            lvdt_v: [f64::NAN; LEGS],
            hall_a: [f64::NAN; LEGS],
            chamber_pa: if have.chamber_pressures {
                Some([(f64::NAN, f64::NAN); LEGS])
            } else {
                None
            },
            supply_pa: if have.supply_pressures {
                Some([f64::NAN; LEGS])
            } else {
                None
            },
        }
    }

    /// The first channel whose reading is NaN or infinite (the LVDT
    /// channels, then the Hall channels, then the optional transducers the
    /// frame holds), or `None` when every reading is finite.
    ///
    /// ```
    /// use hal_traits::{Channel, ChannelKind, SensorFrame};
    /// let mut f = SensorFrame { supply_pa: Some([1e7; 6]), ..SensorFrame::default() };
    /// assert_eq!(f.first_non_finite(), None);
    /// f.supply_pa = Some([1e7, 1e7, f64::NAN, 1e7, 1e7, 1e7]);
    /// assert_eq!(f.first_non_finite(), Some(Channel::leg(ChannelKind::Supply, 2)));
    /// ```
    pub fn first_non_finite(&self) -> Option<Channel> {
        let bad = |x: &f64| !x.is_finite();
        let leg = |kind, i: Option<usize>| i.map(|i| Channel::leg(kind, i));
        let chamber = |p: [(f64, f64); LEGS]| p.iter().position(|(a, b)| bad(a) || bad(b));
        leg(ChannelKind::Lvdt, self.lvdt_v.iter().position(bad))
            .or_else(|| leg(ChannelKind::Hall, self.hall_a.iter().position(bad)))
            .or_else(|| leg(ChannelKind::Pressure, self.chamber_pa.and_then(chamber)))
            .or_else(|| {
                let supply = self.supply_pa.and_then(|p| p.iter().position(bad));
                leg(ChannelKind::Supply, supply)
            })
    }
}

/// The sensor side of the rig: six LVDT and six Hall channels, and the
/// optional transducers its [`Capabilities`] name.
///
/// Implementations return the readings as the converter gives them, converted to
/// volts (LVDT), amperes (Hall) and pascals (pressures). A reading that the
/// converter cannot produce is reported as an error naming the channel;
/// plausibility (finite values, rates, stuck channels, ranges of a working
/// leg) is the consumer's job, not the driver's.
pub trait LegSensors {
    /// Which optional channels this rig has. Fixed for the life of the rig;
    /// a loop checks it once, at start-up, against what its supervisor and
    /// controller need ([`Capabilities::missing`]).
    fn capabilities(&self) -> Capabilities;

    /// Read every channel this rig has into `frame`, once a period: the
    /// LVDT and Hall channels always, each optional transducer it has as
    /// `Some` (one it lacks is left as it is: `None` in a frame built with
    /// [`SensorFrame::default`]). On a failed channel the error names it
    /// (`HalError::Read { channel, fault }`); the channels read before it
    /// hold this period's values (a backend may read a kind of channel, the
    /// six chamber pressures say, all or nothing), the others what the caller
    /// put there
    /// (`afc`'s reading starts each read from [`SensorFrame::unread`], so
    /// they are NaN, never the last period's).
    fn read(&mut self, frame: &mut SensorFrame) -> Result<(), HalError>;
}

/// The optional channels of a rig (the LVDT, Hall and valve channels are
/// always there).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Capabilities {
    /// Chamber pressure transducers `(P1, P2)` on every leg.
    pub chamber_pressures: bool,
    /// A supply pressure transducer at every valve's P port.
    pub supply_pressures: bool,
}

impl Capabilities {
    /// No optional channel.
    pub const NONE: Capabilities = Capabilities {
        chamber_pressures: false,
        supply_pressures: false,
    };
    /// Every optional channel.
    pub const ALL: Capabilities = Capabilities {
        chamber_pressures: true,
        supply_pressures: true,
    };

    /// A rig with these pressure transducers and no other optional
    /// channel: what a backend answers from the transducers its config
    /// names (a channel kind added later is a field to set here, once).
    ///
    /// ```
    /// use hal_traits::Capabilities;
    /// assert_eq!(Capabilities::pressures(false, false), Capabilities::NONE);
    /// assert_eq!(Capabilities::pressures(true, true), Capabilities::ALL);
    /// assert!(Capabilities::pressures(false, true).supply_pressures);
    /// ```
    pub const fn pressures(chamber: bool, supply: bool) -> Capabilities {
        Capabilities {
            chamber_pressures: chamber,
            supply_pressures: supply,
        }
    }

    /// The first channel `need` asks for that `self` lacks, named for an
    /// operator, or `None` when everything needed is there.
    ///
    /// ```
    /// use hal_traits::Capabilities;
    /// let need = Capabilities { chamber_pressures: true, ..Capabilities::NONE };
    /// assert_eq!(Capabilities::ALL.missing(&need), None);
    /// assert_eq!(Capabilities::NONE.missing(&need), Some("chamber pressure transducers"));
    /// ```
    pub fn missing(&self, need: &Capabilities) -> Option<&'static str> {
        if need.chamber_pressures && !self.chamber_pressures {
            Some("chamber pressure transducers")
        } else if need.supply_pressures && !self.supply_pressures {
            Some("supply pressure transducers")
        } else {
            None
        }
    }

    /// The answer of a rig that lacks `kind`'s transducers.
    pub const fn unsupported(kind: ChannelKind) -> HalError {
        HalError::Read {
            channel: Channel::global(kind),
            fault: FaultKind::Unsupported,
        }
    }
}

/// The output side of the rig: six valve commands and the valve-enable line.
pub trait ValveOutputs {
    /// Write six valve commands. The values are already clamped and finite (the
    /// contract of [`ValveCommand`]).
    fn write_valves(&mut self, cmd: &ValveCommand) -> Result<(), HalError>;

    /// Switch the valve-enable / interlock output. With enable off, the valves
    /// must not move whatever is written to them (on a rig, the driver board
    /// cuts the coil current).
    fn set_valve_enable(&mut self, enabled: bool) -> Result<(), HalError>;

    /// Toggle the external watchdog heartbeat, once a period (the lifecycle
    /// does it as it waits for the period). Required: a backend without a
    /// watchdog line answers `Ok(())` in its own impl, and the blanket impls
    /// forward it, so none can drop a watchdog by forgetting the method.
    fn heartbeat(&mut self) -> Result<(), HalError>;
}

/// What the time base reports at each period boundary.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Tick {
    /// Index of the period that starts now (0 for the first).
    pub index: u64,
    /// Time since the loop started, seconds (the scheduled time, not the wake-up).
    pub t_s: f64,
    /// How late the wake-up was relative to the deadline, seconds (0 in the sim).
    pub late_s: f64,
    /// Periods missed since the previous tick (0 when on time).
    pub missed: u32,
}

/// The loop's time base.
///
/// On the rig, [`TimeBase::wait_next_period`] sleeps to the next absolute
/// deadline. In the simulation it advances the plant by one control period,
/// holding the last valve command. Either way, after it returns the sensors show
/// the world at the new tick.
pub trait TimeBase {
    /// The control period, seconds.
    fn period_s(&self) -> f64;

    /// Wait for (or simulate up to) the next period boundary.
    fn wait_next_period(&mut self) -> Result<Tick, HalError>;
}

/// A local arm input (a key switch or the hydraulics-ready contact), a
/// capability a rig may have: read once a period, debounced by the
/// implementation; a failed read is disarmed, counted, and kept for the
/// caller to report off the control step. No allocation, no panic per period.
pub trait ArmSwitch: core::fmt::Debug + Send {
    /// Once per period: read the input; whether the rig is armed.
    fn poll(&mut self) -> bool;
    /// Failed reads so far.
    fn read_errors(&self) -> u64;
    /// The last failed read's fault, for the log.
    fn last_fault(&self) -> Option<&dyn core::fmt::Display>;
}

/// Everything a control loop needs: sensors, valve outputs and a time base.
pub trait Rig: LegSensors + ValveOutputs + TimeBase {}

impl<T: LegSensors + ValveOutputs + TimeBase> Rig for T {}

/// The three traits through a pointer to an implementation (`$ptr`, a type
/// in `T`), each method forwarded to `**self`: written once for `&mut T`
/// and `Box<T>`.
macro_rules! through_pointer {
    ($(#[$attr:meta])* $ptr:ty) => {
        $(#[$attr])*
        impl<T: LegSensors + ?Sized> LegSensors for $ptr {
            fn capabilities(&self) -> Capabilities {
                (**self).capabilities()
            }
            fn read(&mut self, frame: &mut SensorFrame) -> Result<(), HalError> {
                (**self).read(frame)
            }
        }

        $(#[$attr])*
        impl<T: ValveOutputs + ?Sized> ValveOutputs for $ptr {
            fn write_valves(&mut self, cmd: &ValveCommand) -> Result<(), HalError> {
                (**self).write_valves(cmd)
            }
            fn set_valve_enable(&mut self, enabled: bool) -> Result<(), HalError> {
                (**self).set_valve_enable(enabled)
            }
            fn heartbeat(&mut self) -> Result<(), HalError> {
                (**self).heartbeat()
            }
        }

        $(#[$attr])*
        impl<T: TimeBase + ?Sized> TimeBase for $ptr {
            fn period_s(&self) -> f64 {
                (**self).period_s()
            }
            fn wait_next_period(&mut self) -> Result<Tick, HalError> {
                (**self).wait_next_period()
            }
        }
    };
}

// A borrowed rig is a rig: a procedure can run on `&mut rig` and hand the
// rig back to its owner afterwards, with no forwarding wrapper.
through_pointer!(&mut T);

// A boxed sensor side, output side or time base is one (feature `alloc`):
// a backend chosen at run time, `Box<dyn LegSensors>`, is used like the
// concrete one.
through_pointer!(
    #[cfg(feature = "alloc")]
    alloc::boxed::Box<T>
);

/// A rig is its I/O and its clock: a pair `(io, clock)` is a [`Rig`], the
/// sensors and outputs those of `io`, the time base `clock`'s. This is how
/// two parts chosen apart (a backend, and the real-time clock or a
/// lock-step one) make one rig with no wrapper type. The fields drop in
/// order, the I/O first: a backend that makes its outputs safe when
/// dropped does so before its clock goes. Not for a simulated plant: its
/// own time base is what steps it, so a pair with another clock would
/// never move it (`hal-sim`'s `SimRig::pace_by` paces a plant by a clock).
///
/// ```
/// use hal_traits::{
///     Capabilities, HalError, LegSensors, Rig, SensorFrame, Tick, TimeBase, ValveCommand,
///     ValveOutputs,
/// };
///
/// /// I/O that counts what it is asked to do.
/// #[derive(Default)]
/// struct Io { reads: u32, enabled: bool }
/// impl LegSensors for Io {
///     fn capabilities(&self) -> Capabilities { Capabilities::NONE }
///     fn read(&mut self, f: &mut SensorFrame) -> Result<(), HalError> {
///         self.reads += 1;
///         f.lvdt_v = [f64::from(self.reads); 6];
///         Ok(())
///     }
/// }
/// impl ValveOutputs for Io {
///     fn write_valves(&mut self, _: &ValveCommand) -> Result<(), HalError> { Ok(()) }
///     fn set_valve_enable(&mut self, on: bool) -> Result<(), HalError> {
///         self.enabled = on;
///         Ok(())
///     }
///     fn heartbeat(&mut self) -> Result<(), HalError> { Ok(()) }
/// }
/// /// A clock that only counts.
/// struct Clock(u64);
/// impl TimeBase for Clock {
///     fn period_s(&self) -> f64 { 0.002 }
///     fn wait_next_period(&mut self) -> Result<Tick, HalError> {
///         self.0 += 1;
///         Ok(Tick { index: self.0, t_s: self.0 as f64 * 0.002, ..Tick::default() })
///     }
/// }
///
/// fn one_period(rig: &mut impl Rig) -> Result<(u64, f64), HalError> {
///     let t = rig.wait_next_period()?;
///     let mut f = SensorFrame::default();
///     rig.read(&mut f)?;
///     rig.set_valve_enable(true)?;
///     Ok((t.index, f.lvdt_v[0]))
/// }
///
/// let mut rig = (Io::default(), Clock(0));
/// assert_eq!(one_period(&mut rig), Ok((1, 1.0)));
/// assert_eq!(one_period(&mut rig), Ok((2, 2.0)));
/// assert_eq!(rig.period_s(), 0.002);
/// assert!(rig.0.enabled && rig.0.reads == 2);
/// ```
impl<I: LegSensors, C> LegSensors for (I, C) {
    fn capabilities(&self) -> Capabilities {
        self.0.capabilities()
    }
    fn read(&mut self, frame: &mut SensorFrame) -> Result<(), HalError> {
        self.0.read(frame)
    }
}

/// See the [`LegSensors`] impl for `(I, C)`: the outputs are the I/O's.
impl<I: ValveOutputs, C> ValveOutputs for (I, C) {
    fn write_valves(&mut self, cmd: &ValveCommand) -> Result<(), HalError> {
        self.0.write_valves(cmd)
    }
    fn set_valve_enable(&mut self, enabled: bool) -> Result<(), HalError> {
        self.0.set_valve_enable(enabled)
    }
    fn heartbeat(&mut self) -> Result<(), HalError> {
        self.0.heartbeat()
    }
}

/// See the [`LegSensors`] impl for `(I, C)`: the time base is the clock's.
impl<I, C: TimeBase> TimeBase for (I, C) {
    fn period_s(&self) -> f64 {
        self.1.period_s()
    }
    fn wait_next_period(&mut self) -> Result<Tick, HalError> {
        self.1.wait_next_period()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clamp_is_the_contract() {
        let c =
            ValveCommand::new([10.5, -10.5, f64::INFINITY, f64::NEG_INFINITY, 3.0, -3.0]).unwrap();
        assert_eq!(c.volts(), &[10.0, -10.0, 10.0, -10.0, 3.0, -3.0]);
    }

    #[test]
    fn nan_names_the_leg() {
        let mut v = [0.0; LEGS];
        v[3] = f64::NAN;
        assert_eq!(
            ValveCommand::new(v),
            Err(HalError::NonFiniteCommand { leg: 3 })
        );
    }

    #[test]
    fn non_finite_names_channel() {
        let mut f = SensorFrame {
            chamber_pa: Some([(1e6, 2e6); LEGS]),
            ..SensorFrame::default()
        };
        assert_eq!(f.first_non_finite(), None);
        f.chamber_pa = Some([
            (1e6, 2e6),
            (1e6, 2e6),
            (1e6, f64::NAN),
            (1e6, 2e6),
            (1e6, 2e6),
            (1e6, 2e6),
        ]);
        assert_eq!(
            f.first_non_finite(),
            Some(Channel::leg(ChannelKind::Pressure, 2))
        );
        // A LVDT channel is named before any other.
        f.lvdt_v[5] = f64::INFINITY;
        let channel = f.first_non_finite().unwrap();
        assert_eq!(channel, Channel::leg(ChannelKind::Lvdt, 5));
        #[cfg(feature = "std")]
        assert_eq!(
            std::format!(
                "{}",
                HalError::Read {
                    channel,
                    fault: FaultKind::NotFinite
                }
            ),
            "reading the LVDT channel of leg 6 failed: reading is not finite"
        );
    }

    /// A clock whose period is its field, counting its ticks.
    struct Count(f64, u64);
    impl TimeBase for Count {
        fn period_s(&self) -> f64 {
            self.0
        }
        fn wait_next_period(&mut self) -> Result<Tick, HalError> {
            self.1 += 1;
            Ok(Tick {
                index: self.1,
                ..Tick::default()
            })
        }
    }

    /// I/O reading its field on every LVDT channel, keeping the enable.
    struct Io(f64, bool);
    impl LegSensors for Io {
        fn capabilities(&self) -> Capabilities {
            Capabilities::ALL
        }
        fn read(&mut self, frame: &mut SensorFrame) -> Result<(), HalError> {
            frame.lvdt_v = [self.0; LEGS];
            Ok(())
        }
    }
    impl ValveOutputs for Io {
        fn write_valves(&mut self, _: &ValveCommand) -> Result<(), HalError> {
            Err(HalError::Write {
                channel: Channel::leg(ChannelKind::Valve, 2),
                fault: FaultKind::Bus,
            })
        }
        fn set_valve_enable(&mut self, enabled: bool) -> Result<(), HalError> {
            self.1 = enabled;
            Ok(())
        }
        fn heartbeat(&mut self) -> Result<(), HalError> {
            Err(HalError::Clock {
                fault: FaultKind::Timeout,
            })
        }
    }

    fn is_rig<R: Rig>(r: R) -> R {
        r
    }

    /// A pair of boxed parts, chosen at run time, is a rig: every call
    /// reaches the part it belongs to, results and errors unchanged.
    #[cfg(feature = "alloc")]
    #[test]
    fn boxed_parts_make_a_rig() {
        use alloc::boxed::Box;
        trait IoPart: LegSensors + ValveOutputs {}
        impl<T: LegSensors + ValveOutputs> IoPart for T {}
        let io: Box<dyn IoPart> = Box::new(Io(1.5, false));
        let clock: Box<dyn TimeBase> = Box::new(Count(0.004, 7));
        let mut rig = is_rig((io, clock));
        assert_eq!(rig.period_s(), 0.004);
        assert_eq!(rig.wait_next_period().unwrap().index, 8);
        assert_eq!(rig.capabilities(), Capabilities::ALL);
        let mut f = SensorFrame::default();
        rig.read(&mut f).unwrap();
        assert_eq!(f.lvdt_v, [1.5; LEGS]);
        assert_eq!(
            rig.write_valves(&ValveCommand::NULL),
            Err(HalError::Write {
                channel: Channel::leg(ChannelKind::Valve, 2),
                fault: FaultKind::Bus
            })
        );
        assert!(rig.heartbeat().is_err());
        rig.set_valve_enable(true).unwrap();
        assert_eq!(rig.wait_next_period().unwrap().index, 9);
    }

    /// A pair takes the period from its clock, not its I/O, and a borrowed
    /// pair is still a rig.
    #[test]
    fn a_pair_is_a_rig_by_reference_too() {
        let mut rig = (Io(-2.0, false), Count(0.001, 0));
        let r = is_rig(&mut rig);
        r.set_valve_enable(true).unwrap();
        assert_eq!(r.wait_next_period().unwrap().index, 1);
        assert!(rig.0.1);
        assert_eq!(rig.1.1, 1);
    }

    #[test]
    fn saturated_flags() {
        let s = ValveCommand::saturated(&[10.0, 9.9, -12.0, 0.0, -10.0, 1.0]);
        assert_eq!(s, [true, false, true, false, true, false]);
    }
}
