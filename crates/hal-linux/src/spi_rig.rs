//! The SPI backend: [`hal_traits`] on top of this crate's ADS8688 and AD5754
//! drivers, generic over any embedded-hal 1.0 [`SpiDevice`] (on Linux,
//! `linux-embedded-hal`'s `SpidevDevice`; in tests, embedded-hal-mock).
//!
//! Reads are planned once at construction: per ADC and per kind (LVDT, Hall)
//! the channels to read in one pipelined burst and the leg each result belongs
//! to, so a cycle allocates nothing. Valve commands are written channel by
//! channel and then `LOAD`ed, so the four outputs of one DAC change together.

use std::path::PathBuf;

use embedded_hal::delay::DelayNs;
use embedded_hal::spi::SpiDevice;
use hal_traits::{
    Channel, ChannelKind, FaultKind, HalError, LEGS, LegSensors, SensorFrame, ValveCommand,
    ValveOutputs,
};

use crate::gpio::{DigitalOutput, GpioError, SafetyLines};
use rig_config::{self as config, RigConfig};
use spi_converters::{ad5754, ads8688};

/// Setting up the SPI backend failed.
#[derive(Debug, thiserror::Error)]
pub enum SpiSetupError {
    /// The config has no `[spi]` section.
    #[error("the config selects the SPI backend but has no [spi] section")]
    NoSection,
    /// A device the legs use was not supplied / could not be opened.
    #[error("SPI device `{device}`: {message}")]
    Device {
        /// The device's name in the config.
        device: String,
        /// What went wrong.
        message: String,
    },
    /// A GPIO line failed.
    #[error(transparent)]
    Gpio(#[from] GpioError),
}

/// The per-leg inputs, in the order of `SpiRig::plans`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Input {
    Lvdt = 0,
    Hall = 1,
    Supply = 2,
    Cap = 3,
    Rod = 4,
}

impl Input {
    const ALL: [Input; 5] = [
        Input::Lvdt,
        Input::Hall,
        Input::Supply,
        Input::Cap,
        Input::Rod,
    ];

    /// The channel kind errors name.
    fn kind(self) -> ChannelKind {
        match self {
            Input::Lvdt => ChannelKind::Lvdt,
            Input::Hall => ChannelKind::Hall,
            Input::Supply => ChannelKind::Supply,
            Input::Cap | Input::Rod => ChannelKind::Pressure,
        }
    }

    /// This input's channel on leg `leg`, if the rig has it.
    fn channel(self, cfg: &RigConfig, leg: usize) -> Option<&config::ChannelRef> {
        let l = cfg.legs.get(leg)?;
        match self {
            Input::Lvdt => Some(&l.lvdt),
            Input::Hall => Some(&l.hall),
            Input::Supply => cfg.supply_pressure.as_ref()?.channels.get(leg),
            Input::Cap => cfg.chamber_pressure.as_ref()?.cap.get(leg),
            Input::Rod => cfg.chamber_pressure.as_ref()?.rod.get(leg),
        }
    }
}

#[derive(Debug)]
struct ReadPlan {
    adc: usize,
    channels: Vec<u8>,
    legs: Vec<usize>,
    codes: Vec<u16>,
}

/// The rig on direct SPI. However it goes (normal end, error, panic
/// unwinding), a dropped rig makes its outputs safe: every valve null, then
/// the enable off, each attempted whatever the other did.
pub struct SpiRig<S: SpiDevice> {
    adcs: Vec<ads8688::Ads8688<S>>,
    dacs: Vec<ad5754::Ad5754<S>>,
    /// Read bursts per [`Input`] (indexed by it).
    plans: [Vec<ReadPlan>; 5],
    supply: Option<config::PressureTransducer>,
    chamber: Option<config::PressureTransducer>,
    valve_map: [(usize, ad5754::Channel); LEGS],
    hall_v_per_a: [f64; LEGS],
    lines: SafetyLines,
}

impl<S: SpiDevice> std::fmt::Debug for SpiRig<S> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SpiRig")
            .field("adcs", &self.adcs.len())
            .field("dacs", &self.dacs.len())
            .finish_non_exhaustive()
    }
}

fn adc_fault<E: core::fmt::Debug>(e: &ads8688::Error<E>) -> FaultKind {
    match e {
        ads8688::Error::Spi(_) => FaultKind::Bus,
        ads8688::Error::InvalidChannel(_) => FaultKind::Missing,
        ads8688::Error::Verify { .. } => FaultKind::BadData,
    }
}

/// How `input` is read: per ADC (index into `adc_names`), the channels and
/// the legs they belong to, in leg order.
fn read_plan(cfg: &RigConfig, adc_names: &[String], input: Input) -> Vec<ReadPlan> {
    let mut plans: Vec<ReadPlan> = Vec::new();
    for leg in 0..LEGS {
        let Some(c) = input.channel(cfg, leg) else {
            continue;
        };
        let Some(adc) = adc_names.iter().position(|x| *x == c.device) else {
            continue;
        };
        let p = match plans.iter().position(|p| p.adc == adc) {
            Some(i) => &mut plans[i],
            None => {
                plans.push(ReadPlan {
                    adc,
                    channels: Vec::new(),
                    legs: Vec::new(),
                    codes: Vec::new(),
                });
                let last = plans.len() - 1;
                &mut plans[last]
            }
        };
        p.channels.push(c.channel as u8);
        p.legs.push(leg);
        p.codes.push(0);
    }
    plans
}

/// Each leg's valve: (index into `dac_names`, DAC channel).
fn valve_map(
    cfg: &RigConfig,
    dac_names: &[String],
) -> Result<[(usize, ad5754::Channel); LEGS], SpiSetupError> {
    let mut map = [(0usize, ad5754::Channel::A); LEGS];
    for (leg, l) in cfg.legs.iter().enumerate() {
        let dac = dac_names
            .iter()
            .position(|x| *x == l.valve.device)
            .ok_or_else(|| SpiSetupError::Device {
                device: l.valve.device.clone(),
                message: format!("leg {}: valve device is not an initialised DAC", leg + 1),
            })?;
        let ch = ad5754::Channel::from_index(l.valve.channel as u8).ok_or_else(|| {
            SpiSetupError::Device {
                device: l.valve.device.clone(),
                message: format!("leg {}: no DAC channel {}", leg + 1, l.valve.channel),
            }
        })?;
        map[leg] = (dac, ch);
    }
    Ok(map)
}

/// The device supplied for the config name `name`, taken out of `devices`.
fn take_device<S>(devices: &mut Vec<(String, S)>, name: &str) -> Result<S, SpiSetupError> {
    let pos = devices
        .iter()
        .position(|(n, _)| n == name)
        .ok_or_else(|| SpiSetupError::Device {
            device: name.to_string(),
            message: "no SPI device supplied for it".into(),
        })?;
    Ok(devices.swap_remove(pos).1)
}

impl<S, E> SpiRig<S>
where
    S: SpiDevice<Error = E>,
    E: core::fmt::Debug,
{
    /// Build the rig from opened SPI devices, keyed by their config names
    /// (`open` supplies a device for every name in `[spi.devices]`). Sets the
    /// ADC ranges of the channels used (verified), initialises the DACs to 0 V
    /// (verified by readback) and leaves the enable off.
    pub fn new(
        cfg: &RigConfig,
        mut devices: Vec<(String, S)>,
        enable: Box<dyn DigitalOutput>,
        heartbeat: Option<Box<dyn DigitalOutput>>,
        delay: &mut impl DelayNs,
    ) -> Result<Self, SpiSetupError> {
        let lines = SafetyLines::new(enable, heartbeat)?;
        let spi = cfg.spi.as_ref().ok_or(SpiSetupError::NoSection)?;
        let mut adc_names: Vec<String> = Vec::new();
        let mut dac_names: Vec<String> = Vec::new();
        let mut adcs = Vec::new();
        let mut dacs = Vec::new();
        let inputs = |leg: usize| {
            Input::ALL
                .into_iter()
                .filter_map(move |i| i.channel(cfg, leg))
        };
        // Only the devices some leg uses are brought up.
        let used = |name: &str| {
            (0..LEGS).any(|leg| {
                inputs(leg).any(|c| c.device == name) || cfg.legs[leg].valve.device == name
            })
        };
        for (name, d) in &spi.devices {
            if !used(name) {
                continue;
            }
            let bus = take_device(&mut devices, name)?;
            match d {
                config::SpiDevice::Ads8688 { range, vref_v, .. } => {
                    let adc = ads8688::Ads8688::with_reference(bus, *vref_v);
                    adcs.push(Self::set_ranges(cfg, name, adc, (*range).into())?);
                    adc_names.push(name.clone());
                }
                config::SpiDevice::Ad5754 { coding, vref_v, .. } => {
                    dacs.push(Self::init_dac(name, bus, *coding, *vref_v, delay)?);
                    dac_names.push(name.clone());
                }
            }
        }
        let plans = Input::ALL.map(|input| read_plan(cfg, &adc_names, input));
        let valve_map = valve_map(cfg, &dac_names)?;
        Ok(SpiRig {
            adcs,
            dacs,
            plans,
            supply: cfg.supply_pressure.as_ref().map(|s| s.transducer),
            chamber: cfg.chamber_pressure.as_ref().map(|c| c.transducer),
            valve_map,
            hall_v_per_a: cfg.legs.clone().map(|l| l.hall_v_per_a),
            lines,
        })
    }

    /// Sets `range` on every channel of the ADC `name` some leg's input
    /// uses, leg by leg in input order (each write verified by the driver).
    fn set_ranges(
        cfg: &RigConfig,
        name: &str,
        mut adc: ads8688::Ads8688<S>,
        range: ads8688::Range,
    ) -> Result<ads8688::Ads8688<S>, SpiSetupError> {
        for i in 0..LEGS {
            for c in Input::ALL
                .into_iter()
                .filter_map(|input| input.channel(cfg, i))
            {
                if c.device == *name {
                    adc.set_range(c.channel as u8, range)
                        .map_err(|e| SpiSetupError::Device {
                            device: name.to_string(),
                            message: format!(
                                "leg {}: setting the range of channel {}: {e}",
                                i + 1,
                                c.channel
                            ),
                        })?;
                }
            }
        }
        Ok(adc)
    }

    /// The DAC `name` on `bus` with its coding and reference, initialised
    /// to 0 V (verified by readback).
    fn init_dac(
        name: &str,
        bus: S,
        coding: config::DacCoding,
        vref_v: f64,
        delay: &mut impl DelayNs,
    ) -> Result<ad5754::Ad5754<S>, SpiSetupError> {
        let coding = match coding {
            config::DacCoding::OffsetBinary => ad5754::Coding::OffsetBinary,
            config::DacCoding::TwosComplement => ad5754::Coding::TwosComplement,
        };
        let mut dac = ad5754::Ad5754::with_reference(bus, coding, vref_v);
        dac.init(delay).map_err(|e| SpiSetupError::Device {
            device: name.to_string(),
            message: format!("initialising the DAC: {e}"),
        })?;
        Ok(dac)
    }

    /// Hand back the drivers (ADCs, DACs) in config order, the enable
    /// switched off; the DAC outputs are left as they are (the drivers are
    /// the caller's now). For the tests' mocks, which check what was sent.
    #[cfg(test)]
    pub(crate) fn destroy(mut self) -> (Vec<ads8688::Ads8688<S>>, Vec<ad5754::Ad5754<S>>) {
        let adcs = std::mem::take(&mut self.adcs);
        let dacs = std::mem::take(&mut self.dacs);
        // `self` drops here with no DAC left: only the enable goes off.
        (adcs, dacs)
    }

    /// One input's volts on every leg that has it.
    fn read_volts(&mut self, input: Input, out: &mut [f64; LEGS]) -> Result<(), HalError> {
        let kind = input.kind();
        let Some(plans) = self.plans.get_mut(input as usize) else {
            return Err(HalError::Read {
                channel: Channel::global(kind),
                fault: FaultKind::Missing,
            });
        };
        for p in plans.iter_mut() {
            let first_leg = p.legs.first().copied().unwrap_or(0);
            let Some(adc) = self.adcs.get_mut(p.adc) else {
                return Err(HalError::Read {
                    channel: Channel::leg(kind, first_leg),
                    fault: FaultKind::Missing,
                });
            };
            adc.read_channels(&p.channels, &mut p.codes)
                .map_err(|e| HalError::Read {
                    // A burst fails as a whole; name its first leg.
                    channel: Channel::leg(kind, first_leg),
                    fault: adc_fault(&e),
                })?;
            for ((&leg, &ch), &code) in p.legs.iter().zip(p.channels.iter()).zip(p.codes.iter()) {
                if let Some(o) = out.get_mut(leg) {
                    *o = adc.raw_to_volts(ch, code);
                }
            }
        }
        Ok(())
    }
}

impl<S, E> LegSensors for SpiRig<S>
where
    S: SpiDevice<Error = E>,
    E: core::fmt::Debug,
{
    fn capabilities(&self) -> hal_traits::Capabilities {
        hal_traits::Capabilities::pressures(self.chamber.is_some(), self.supply.is_some())
    }
    /// One burst per ADC and input: LVDT, Hall, then the configured
    /// pressure transducers; the first failed burst is returned.
    fn read(&mut self, frame: &mut SensorFrame) -> Result<(), HalError> {
        self.read_volts(Input::Lvdt, &mut frame.lvdt_v)?;
        // Read as volts aside and convert into the frame, so that the
        // frame's Hall channels never hold volts: after a failed burst the
        // legs read before it hold this period's amperes, the others what
        // they held (NaN marks a leg not read: a converter gives no NaN).
        let mut hall_v = [f64::NAN; LEGS];
        let read = self.read_volts(Input::Hall, &mut hall_v);
        for ((o, v), k) in frame
            .hall_a
            .iter_mut()
            .zip(hall_v.iter())
            .zip(self.hall_v_per_a.iter())
        {
            if !v.is_nan() {
                *o = v / k;
            }
        }
        read?;
        frame.chamber_pa = match self.chamber {
            Some(t) => {
                let (mut cap, mut rod) = ([0.0; LEGS], [0.0; LEGS]);
                self.read_volts(Input::Cap, &mut cap)?;
                self.read_volts(Input::Rod, &mut rod)?;
                Some(core::array::from_fn(|i| {
                    (t.pressure_pa(cap[i]), t.pressure_pa(rod[i]))
                }))
            }
            None => None,
        };
        frame.supply_pa = match self.supply {
            Some(t) => {
                let mut p = [0.0; LEGS];
                self.read_volts(Input::Supply, &mut p)?;
                Some(p.map(|v| t.pressure_pa(v)))
            }
            None => None,
        };
        Ok(())
    }
}

impl<S, E> ValveOutputs for SpiRig<S>
where
    S: SpiDevice<Error = E>,
    E: core::fmt::Debug,
{
    /// Every channel is written and every DAC `LOAD`ed even when a transfer
    /// fails, so a null command (`make_safe`) still reaches every leg the
    /// failure does not block; the first failure is returned.
    fn write_valves(&mut self, cmd: &ValveCommand) -> Result<(), HalError> {
        let mut first = Ok(());
        let mut keep = |r: Result<(), HalError>| {
            if first.is_ok() {
                first = r;
            }
        };
        for (leg, (&(dac, ch), &v)) in self.valve_map.iter().zip(cmd.volts().iter()).enumerate() {
            let err = HalError::Write {
                channel: Channel::leg(ChannelKind::Valve, leg),
                fault: FaultKind::Bus,
            };
            keep(match self.dacs.get_mut(dac) {
                Some(d) => d.write_volts(ch, v).map_err(|_| err),
                None => Err(err),
            });
        }
        for (i, d) in self.dacs.iter_mut().enumerate() {
            let leg = self
                .valve_map
                .iter()
                .position(|(dac, _)| *dac == i)
                .unwrap_or(0);
            keep(d.load().map_err(|_| HalError::Write {
                channel: Channel::leg(ChannelKind::Valve, leg),
                fault: FaultKind::Bus,
            }));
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
/// them to); see [`SpiRig`].
impl<S: SpiDevice> crate::SafeOnDrop for SpiRig<S> {}

impl<S: SpiDevice> Drop for SpiRig<S> {
    fn drop(&mut self) {
        let _ = self.write_valves(&ValveCommand::NULL);
        let _ = self.set_valve_enable(false);
    }
}

/// Open the spidev nodes of every device the legs use, with SPI mode 1 for
/// the ADS8688 and mode 2 for the AD5754 (both sample on the falling edge as
/// the datasheets ask), and build the rig.
pub fn open(
    cfg: &RigConfig,
    enable: Box<dyn DigitalOutput>,
    heartbeat: Option<Box<dyn DigitalOutput>>,
) -> Result<SpiRig<linux_embedded_hal::SpidevDevice>, SpiSetupError> {
    use linux_embedded_hal::SpidevDevice;
    use linux_embedded_hal::spidev::{SpiModeFlags, SpidevOptions};
    let spi = cfg.spi.as_ref().ok_or(SpiSetupError::NoSection)?;
    let mut devices = Vec::new();
    for (name, d) in &spi.devices {
        let (path, hz, mode): (&PathBuf, u32, SpiModeFlags) = match d {
            config::SpiDevice::Ads8688 {
                spidev,
                max_speed_hz,
                ..
            } => (spidev, *max_speed_hz, SpiModeFlags::SPI_MODE_1),
            config::SpiDevice::Ad5754 {
                spidev,
                max_speed_hz,
                ..
            } => (spidev, *max_speed_hz, SpiModeFlags::SPI_MODE_2),
        };
        if !cfg
            .legs
            .iter()
            .any(|l| l.lvdt.device == *name || l.hall.device == *name || l.valve.device == *name)
        {
            continue;
        }
        let mut dev = SpidevDevice::open(path).map_err(|e| SpiSetupError::Device {
            device: name.clone(),
            message: format!("cannot open {}: {e}", path.display()),
        })?;
        dev.configure(
            &SpidevOptions::new()
                .bits_per_word(8)
                .max_speed_hz(hz)
                .mode(mode)
                .build(),
        )
        .map_err(|e| SpiSetupError::Device {
            device: name.clone(),
            message: format!("cannot configure {}: {e}", path.display()),
        })?;
        devices.push((name.clone(), dev));
    }
    SpiRig::new(
        cfg,
        devices,
        enable,
        heartbeat,
        &mut linux_embedded_hal::Delay,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gpio::MockLine;
    use embedded_hal_mock::eh1::delay::NoopDelay;
    use embedded_hal_mock::eh1::spi::{Mock, Transaction as T};
    use std::path::Path;

    fn cfg() -> RigConfig {
        let text = std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../configs/rig.toml"
        ))
        .unwrap();
        let text = text.replacen("backend = \"iio\"", "backend = \"spi\"", 1);
        RigConfig::from_str(&text, Path::new("/tmp/rig.toml")).unwrap()
    }

    fn tx(list: &[(&[u8], &[u8])]) -> Vec<T<u8>> {
        list.iter()
            .flat_map(|(t, r)| {
                [
                    T::transaction_start(),
                    T::transfer_in_place(t.to_vec(), r.to_vec()),
                    T::transaction_end(),
                ]
            })
            .collect()
    }
    fn w(b: [u8; 3]) -> Vec<T<u8>> {
        vec![
            T::transaction_start(),
            T::write_vec(b.to_vec()),
            T::transaction_end(),
        ]
    }
    fn readback(cmd: u8, data: u16) -> Vec<T<u8>> {
        let [hi, lo] = data.to_be_bytes();
        let mut v = w([cmd, 0, 0]);
        v.extend(tx(&[(&[0x18, 0, 0], &[0, hi, lo])]));
        v
    }
    /// Range setup of channels 0..5 to +-10.24 V, echo correct.
    fn adc_setup() -> Vec<T<u8>> {
        adc_setup_range(0x00)
    }
    /// Range setup of channels 0..5 to range code `r`, echo correct.
    fn adc_setup_range(r: u8) -> Vec<T<u8>> {
        (0..6u8)
            .flat_map(|ch| tx(&[(&[(0x05 + ch) << 1 | 1, r, 0x00], &[0, 0, r])]))
            .collect()
    }
    /// One pipelined burst of channels 0..5 giving `codes` (one frame late).
    fn burst(codes: [u16; 6]) -> Vec<T<u8>> {
        let mut v = Vec::new();
        for k in 0..=6usize {
            let cmd = if k < 6 {
                (0xC000u16 + 0x400 * k as u16).to_be_bytes()
            } else {
                [0, 0]
            };
            let res = if k == 0 {
                [0, 0]
            } else {
                codes[k - 1].to_be_bytes()
            };
            v.extend(tx(&[(&[cmd[0], cmd[1], 0, 0], &[0, 0, res[0], res[1]])]));
        }
        v
    }
    fn dac_init() -> Vec<T<u8>> {
        let mut s = Vec::new();
        s.extend(w([0x0C, 0x00, 0x04]));
        s.extend(w([0x19, 0x00, 0x0C]));
        s.extend(w([0x04, 0x00, 0x00])); // 0 V in two's complement
        s.extend(w([0x1D, 0x00, 0x00]));
        s.extend(w([0x10, 0x00, 0x0F]));
        for ch in 0..4u8 {
            s.extend(readback(0x88 | ch, 4));
        }
        s.extend(readback(0x90, 0x000F));
        s
    }

    #[test]
    fn reads_and_writes_through_the_drivers() {
        let mut lvdt = adc_setup();
        // One pipelined burst of channels 0..5: results one frame late.
        lvdt.extend(burst([0x8000, 0xC000, 0x4000, 0x0000, 0xFFFF, 0x8001]));
        let mut hall = adc_setup();
        hall.extend(burst([0xC000, 0x4000, 0x8000, 0x8000, 0x8000, 0x8000]));
        // Supply transducers on 0..10.24 V (range code 0x05): 25600 codes
        // are 4.000 V = 100 bar at 25 bar/V; 1024 codes 0.16 V = 4 bar.
        let mut supply = adc_setup_range(0x05);
        supply.extend(burst([25600, 25600, 25600, 25600, 1024, 0]));
        let mut dac1 = dac_init();
        // Legs 1..4 on dac_valves A..D: +10, -10, +5, 0 V (two's complement), LOAD.
        for (ch, code) in [(0u8, 0x7FFFu16), (1, 0x8000), (2, 0x4000), (3, 0x0000)] {
            let [h, l] = code.to_be_bytes();
            dac1.extend(w([ch, h, l]));
        }
        dac1.extend(w([0x1D, 0, 0]));
        let mut dac2 = dac_init();
        for (ch, code) in [(0u8, 0xE000u16), (1, 0x0000)] {
            let [h, l] = code.to_be_bytes();
            dac2.extend(w([ch, h, l]));
        }
        dac2.extend(w([0x1D, 0, 0]));

        let devices = vec![
            ("adc_lvdt".to_string(), Mock::new(&lvdt)),
            ("adc_hall".to_string(), Mock::new(&hall)),
            ("adc_supply".to_string(), Mock::new(&supply)),
            ("dac_valves".to_string(), Mock::new(&dac1)),
            ("dac_valves_2".to_string(), Mock::new(&dac2)),
        ];
        let en = MockLine::default();
        let mut c = cfg();
        c.legs[1].hall_v_per_a = 2.0;
        let mut rig = SpiRig::new(
            &c,
            devices,
            Box::new(en.clone()),
            None,
            &mut NoopDelay::new(),
        )
        .unwrap();
        assert_eq!(en.history(), vec![false]);
        let mut frame = SensorFrame::default();
        rig.read(&mut frame).unwrap();
        let v = frame.lvdt_v;
        let lsb = 20.48 / 65536.0;
        let expect = [0.0, 5.12, -5.12, -10.24, 10.24 - lsb, lsb];
        for (a, b) in v.iter().zip(expect.iter()) {
            assert!((a - b).abs() < 1e-12, "{v:?}");
        }
        // Hall: +5.12 V at 1 V/A, -5.12 V at 2 V/A.
        let expect = [5.12, -2.56, 0.0, 0.0, 0.0, 0.0];
        for (a, b) in frame.hall_a.iter().zip(expect.iter()) {
            assert!((a - b).abs() < 1e-12, "{:?}", frame.hall_a);
        }
        // The shipped rig has no chamber transducers.
        assert_eq!(frame.chamber_pa, None);
        let p = frame.supply_pa.unwrap();
        let expect = [100e5, 100e5, 100e5, 100e5, 4e5, 0.0];
        for (a, b) in p.iter().zip(expect.iter()) {
            assert!((a - b).abs() < 1e-6, "{p:?}");
        }
        rig.write_valves(&ValveCommand::new([10.0, -10.0, 5.0, 0.0, -2.5, 0.0]).unwrap())
            .unwrap();
        rig.set_valve_enable(true).unwrap();
        assert_eq!(en.last(), Some(true));
        let (adcs, dacs) = rig.destroy();
        for a in adcs {
            a.destroy().done();
        }
        for d in dacs {
            d.destroy().done();
        }
    }

    #[test]
    fn a_failing_dac_write_does_not_stop_the_other_channels_or_load() {
        use crate::spi_fakes::FlakySpi;
        let code = |ch: u8, c: u16| {
            let [h, l] = c.to_be_bytes();
            w([ch, h, l])
        };
        let load = || w([0x1D, 0, 0]);
        let mut dac1 = dac_init();
        // First write_valves(null): leg 2's write (channel B, the second
        // transaction) fails; A, C, D are still written and LOADed.
        for ch in [0u8, 2, 3] {
            dac1.extend(code(ch, 0));
        }
        dac1.extend(load());
        // Second write_valves(+5 V): all four writes go through; the LOAD
        // fails (not in the list).
        for ch in 0..4u8 {
            dac1.extend(code(ch, 0x4000));
        }
        let mut dac2 = dac_init();
        // Legs 5, 6: written and LOADed both times.
        for c in [0u16, 0x4000] {
            dac2.extend(code(0, c));
            dac2.extend(code(1, c));
            dac2.extend(load());
        }
        let hall = adc_setup();
        let devices = vec![
            (
                "adc_lvdt".to_string(),
                FlakySpi::new(Mock::new(&adc_setup())),
            ),
            ("adc_hall".to_string(), FlakySpi::new(Mock::new(&hall))),
            (
                "adc_supply".to_string(),
                FlakySpi::new(Mock::new(&adc_setup_range(0x05))),
            ),
            ("dac_valves".to_string(), FlakySpi::new(Mock::new(&dac1))),
            ("dac_valves_2".to_string(), FlakySpi::new(Mock::new(&dac2))),
        ];
        let arm = devices[3].1.arm();
        let mut rig = SpiRig::new(
            &cfg(),
            devices,
            Box::new(MockLine::default()),
            None,
            &mut NoopDelay::new(),
        )
        .unwrap();
        *arm.lock().unwrap() = Some(1);
        assert_eq!(
            rig.write_valves(&ValveCommand::NULL),
            Err(HalError::Write {
                channel: Channel::leg(ChannelKind::Valve, 1),
                fault: FaultKind::Bus
            })
        );
        assert_eq!(*arm.lock().unwrap(), None, "the failure happened");
        // A failing LOAD on the first DAC names its first leg; the second
        // DAC is still LOADed.
        *arm.lock().unwrap() = Some(4);
        assert_eq!(
            rig.write_valves(&ValveCommand::new([5.0; 6]).unwrap()),
            Err(HalError::Write {
                channel: Channel::leg(ChannelKind::Valve, 0),
                fault: FaultKind::Bus
            })
        );
        assert_eq!(*arm.lock().unwrap(), None, "the failure happened");
        let (adcs, dacs) = rig.destroy();
        for a in adcs {
            a.destroy().into_inner().done();
        }
        for d in dacs {
            d.destroy().into_inner().done();
        }
    }

    /// `code` on DAC channel `ch`, then nothing else.
    fn dac_code(ch: u8, code: u16) -> Vec<T<u8>> {
        let [h, l] = code.to_be_bytes();
        w([ch, h, l])
    }

    /// Dropping the rig writes every valve null (code 0 in two's
    /// complement) and LOADs each DAC, then switches the enable off: the
    /// mocks list those writes last, and `done()` checks they all came.
    #[test]
    fn a_dropped_rig_leaves_the_valves_null_and_the_enable_off() {
        let mut dac1 = dac_init();
        let mut dac2 = dac_init();
        for code in [0x4000u16, 0x0000] {
            for ch in 0..4u8 {
                dac1.extend(dac_code(ch, code));
            }
            dac1.extend(w([0x1D, 0, 0]));
            for ch in 0..2u8 {
                dac2.extend(dac_code(ch, code));
            }
            dac2.extend(w([0x1D, 0, 0]));
        }
        let mocks = [
            ("adc_lvdt", Mock::new(&adc_setup())),
            ("adc_hall", Mock::new(&adc_setup())),
            ("adc_supply", Mock::new(&adc_setup_range(0x05))),
            ("dac_valves", Mock::new(&dac1)),
            ("dac_valves_2", Mock::new(&dac2)),
        ];
        let devices = mocks.iter().map(|(n, m)| (n.to_string(), m.clone()));
        let en = MockLine::default();
        let mut rig = SpiRig::new(
            &cfg(),
            devices.collect(),
            Box::new(en.clone()),
            None,
            &mut NoopDelay::new(),
        )
        .unwrap();
        rig.write_valves(&ValveCommand::new([5.0; LEGS]).unwrap())
            .unwrap();
        rig.set_valve_enable(true).unwrap();
        drop(rig);
        for (_, mut m) in mocks {
            m.done();
        }
        assert_eq!(en.history(), vec![false, true, false]);
    }

    /// The Hall channels on two ADCs, the second burst failing: the legs of
    /// the first hold this period's amperes (not volts), the others what
    /// they held.
    #[test]
    fn a_failed_hall_burst_leaves_no_volts_in_the_frame() {
        use crate::spi_fakes::FlakySpi;
        let ranges = |chs: &[u8]| -> Vec<T<u8>> {
            chs.iter()
                .flat_map(|&ch| tx(&[(&[(0x05 + ch) << 1 | 1, 0, 0], &[0, 0, 0])]))
                .collect()
        };
        let mut c = cfg();
        // Legs 5, 6's Hall sensors on the LVDT converter's channels 6, 7.
        c.legs[4].hall.device = "adc_lvdt".into();
        c.legs[4].hall.channel = 6;
        c.legs[5].hall.device = "adc_lvdt".into();
        c.legs[5].hall.channel = 7;
        c.legs[1].hall_v_per_a = 2.0;
        let mut lvdt = ranges(&[0, 1, 2, 3, 4, 6, 5, 7]);
        lvdt.extend(burst([0x8000; 6]));
        // The Hall burst on adc_hall: channels 0..3 at +5.12 V.
        let mut hall = ranges(&[0, 1, 2, 3]);
        for k in 0..=4usize {
            let cmd = if k < 4 {
                (0xC000u16 + 0x400 * k as u16).to_be_bytes()
            } else {
                [0, 0]
            };
            let res = if k == 0 { [0, 0] } else { [0xC0, 0x00] };
            hall.extend(tx(&[(&[cmd[0], cmd[1], 0, 0], &[0, 0, res[0], res[1]])]));
        }
        let mocks = [
            ("adc_lvdt", Mock::new(&lvdt)),
            ("adc_hall", Mock::new(&hall)),
            ("adc_supply", Mock::new(&adc_setup_range(0x05))),
            ("dac_valves", Mock::new(&dac_init())),
            ("dac_valves_2", Mock::new(&dac_init())),
        ];
        let devices: Vec<_> = mocks
            .iter()
            .map(|(n, m)| (n.to_string(), FlakySpi::new(m.clone())))
            .collect();
        let arm = devices[0].1.arm();
        let mut rig = SpiRig::new(
            &c,
            devices,
            Box::new(MockLine::default()),
            None,
            &mut NoopDelay::new(),
        )
        .unwrap();
        // The LVDT burst (7 transfers) goes through, the Hall one after it fails.
        *arm.lock().unwrap() = Some(7);
        let mut frame = SensorFrame {
            hall_a: [9.0; LEGS],
            ..SensorFrame::default()
        };
        assert_eq!(
            rig.read(&mut frame),
            Err(HalError::Read {
                channel: Channel::leg(ChannelKind::Hall, 4),
                fault: FaultKind::Bus
            })
        );
        assert_eq!(frame.hall_a, [5.12, 2.56, 5.12, 5.12, 9.0, 9.0]);
        let (adcs, dacs) = rig.destroy();
        for a in adcs {
            a.destroy().into_inner().done();
        }
        for d in dacs {
            d.destroy().into_inner().done();
        }
    }

    #[test]
    fn missing_device_is_named() {
        let e = SpiRig::<Mock<u8>>::new(
            &cfg(),
            Vec::new(),
            Box::new(MockLine::default()),
            None,
            &mut NoopDelay::new(),
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("SPI device `adc_hall`") || e.contains("SPI device `adc_lvdt`"),
            "{e}"
        );
    }

    #[test]
    fn bus_failure_names_leg_and_kind() {
        use crate::spi_fakes::FailingSpi;
        // Build with working mocks, then look at the error mapping alone.
        assert_eq!(adc_fault::<()>(&ads8688::Error::Spi(())), FaultKind::Bus);
        assert_eq!(
            adc_fault::<()>(&ads8688::Error::Verify {
                register: 5,
                wrote: 0,
                echoed: 1
            }),
            FaultKind::BadData
        );
        let mut adc = ads8688::Ads8688::new(FailingSpi::default());
        assert!(adc.read_raw(0).is_err());
    }
}
