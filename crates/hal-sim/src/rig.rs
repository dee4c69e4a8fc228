//! [`SimRig`]: the plant behind `hal-traits`, with sensor models, a valve
//! enable, a time base that advances the plant, and fault injection.

use std::path::Path;

use hal_traits::{
    Channel, ChannelKind, FaultKind, HalError, LEGS, LegSensors, SensorFrame, Tick, TimeBase,
    ValveCommand, ValveOutputs,
};
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::{Rng, SeedableRng};
use stewart_kin::{PlatformConfig, Pose};

use crate::config::{ConfigError, HallForceSource, PlantConfig, substeps};
use crate::plant::{LegReadout, Plant, PlantError};

mod pace;
mod reference;
mod truth;
pub use pace::{Pacer, PlantWatch};
pub use reference::LegLengthTap;
pub use truth::{MotionTruth, PacingReport, TruthSample};

/// A fault injected into one sensor channel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SensorFault {
    /// The reading freezes at the value it had when the fault was set.
    Stuck,
    /// The channel stops answering: reads return [`HalError::Read`] with
    /// [`FaultKind::Timeout`] naming the channel.
    Dropped,
    /// The reading is NaN (a misbehaving driver; a compliant backend would
    /// report an error instead, so this tests the consumer's own checks).
    NotANumber,
    /// A spike of `amplitude` (channel units) added to one sample in every
    /// `every_ticks` (1 = every sample), before the converter (so it clips).
    Spike {
        /// Added value, V or A.
        amplitude: f64,
        /// Period of the spikes in control ticks (0 is treated as 1).
        every_ticks: u32,
    },
    /// A constant offset (channel units) added before the converter.
    Offset(f64),
    /// The channel's white noise (`plant.toml`'s) times this factor.
    Noisy(f64),
}

/// Errors of the simulated rig's own API (the trait methods return [`HalError`]).
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// A config file was refused.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The plant refused (unreachable pose, cannot hold, bad parameter).
    #[error(transparent)]
    Plant(#[from] PlantError),
    /// No such channel for fault injection.
    #[error("no {kind} channel for leg index {leg} (legs are 0..5)")]
    NoSuchChannel {
        /// The kind asked for.
        kind: ChannelKind,
        /// The leg index given.
        leg: usize,
    },
    /// The control period is not a whole number of integrator steps.
    #[error("control period {period_s} s is not a whole number of {step_s} s integrator steps")]
    BadPeriod {
        /// Requested period, s.
        period_s: f64,
        /// Integrator step, s.
        step_s: f64,
    },
    /// A pacing clock whose period is not the rig's ([`SimRig::pace_by`]).
    #[error("the pacing clock's period {pacer_s} s is not the rig's control period {period_s} s")]
    PacerPeriod {
        /// The clock's period, s.
        pacer_s: f64,
        /// The rig's control period, s.
        period_s: f64,
    },
    /// A loop-gain multiplier that is not finite and positive.
    #[error("command gain {0}: must be finite and positive")]
    BadCommandGain(f64),
}

#[derive(Debug, Clone, Copy, Default)]
struct SensorChannel {
    /// Low-pass filter state, channel units.
    filtered: f64,
    /// Latched sample returned by reads.
    sample: f64,
    fault: Option<SensorFault>,
    stuck_value: f64,
}

/// A sensor's first-order low-pass `tau y' = u - y` (`tau = 1 / (2 pi f)`)
/// discretised exactly over one plant step `h` for an input that moves
/// linearly between the step's ends (a first-order hold):
/// `y1 = y0 + (1 - e) (u0 - y0) + s (u1 - u0)` with `e = exp(-h / tau)` and
/// `s = 1 - (1 - e) tau / h`. Its lag is the filter's own `tau` at any step;
/// holding the input at its start-of-step value (`s = 0`) would add `h / 2`.
#[derive(Debug, Clone, Copy)]
struct Lowpass {
    /// `1 - e`: the weight of the start-of-step input.
    hold: f64,
    /// `s`: the weight of the input's change over the step.
    ramp: f64,
}

impl Lowpass {
    fn new(bandwidth_hz: f64, h: f64) -> Self {
        let x = 2.0 * core::f64::consts::PI * bandwidth_hz * h;
        let hold = -(-x).exp_m1();
        Lowpass {
            hold,
            ramp: 1.0 - hold / x,
        }
    }

    /// The output at a step's end from `y` at its start, the input going
    /// from `u0` to `u1` over it.
    fn step(&self, y: f64, u0: f64, u1: f64) -> f64 {
        y + self.hold * (u0 - y) + self.ramp * (u1 - u0)
    }
}

/// Standard normal draw (Box-Muller, one value per two uniforms).
fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
    let scale = 1.0 / (1u64 << 53) as f64;
    let u1 = ((rng.next_u64() >> 11) as f64 + 1.0) * scale; // (0, 1]
    let u2 = (rng.next_u64() >> 11) as f64 * scale; // [0, 1)
    (-2.0 * u1.ln()).sqrt() * (2.0 * core::f64::consts::PI * u2).cos()
}

/// The simulated hydraulic Stewart platform as the control loop sees it.
///
/// - [`LegSensors`]: LVDT volts (true per-leg law `l = a x + b` from
///   `plant.toml`, first-order demodulator, white noise, ADC quantisation and
///   clipping), Hall amperes (`i = F / k + i0`, low-passed, noise, ADC), and the
///   chamber pressures (true + noise). Readings are latched at each tick, so
///   reading twice in a period gives the same values.
/// - The rig's external heartbeat watchdog, when set
///   ([`SimRig::set_watchdog_timeout_s`]): a relay in series with the valve
///   enable that opens when [`ValveOutputs::heartbeat`] has not been called
///   for the timeout, and stays open until the enable is switched off.
/// - [`ValveOutputs`]: the written command is latched by the "DAC" and applied
///   to the spools while the valve enable is on; with enable off the spool
///   command is null (0 V) whatever is written. The rig starts disabled with
///   the DAC at 0 V.
/// - [`TimeBase`]: [`TimeBase::wait_next_period`] integrates the plant over
///   one control period with the held command, then samples the sensors;
///   paced by an external clock ([`SimRig::pace_by`]), it waits on the
///   clock, then steps the plant through every period that passed.
/// - What the loop cannot see, kept by the rig: the truth per tick
///   ([`SimRig::record_truth`]), the motion ([`SimRig::record_motion`]) and
///   the leg extremes and watchdog relay every plant period
///   ([`SimRig::plant_watch`]).
///
/// Every noise stream is a ChaCha8 generator seeded from `plant.toml`: the
/// same seed and the same calls give bit-identical runs.
#[derive(Debug, Clone)]
pub struct SimRig {
    plant: Plant,
    config: PlantConfig,
    period_s: f64,
    substeps: u32,
    tick: u64,
    enabled: bool,
    dac_v: [f64; LEGS],
    dac_failing: [bool; LEGS],
    lvdt: [SensorChannel; LEGS],
    hall: [SensorChannel; LEGS],
    pressure: [(f64, f64); LEGS],
    supply: [f64; LEGS],
    lvdt_filter: Lowpass,
    hall_filter: Lowpass,
    rng_lvdt: ChaCha8Rng,
    rng_hall: ChaCha8Rng,
    rng_pressure: ChaCha8Rng,
    rng_supply: ChaCha8Rng,
    heartbeats: u64,
    watchdog: Option<Watchdog>,
    last_plant_error: Option<PlantError>,
    /// The plant's truth per tick, when recording ([`SimRig::record_truth`]).
    truth: Vec<TruthSample>,
    /// The plant's motion on a fine time base, when recording
    /// ([`SimRig::record_motion`]).
    motion: truth::MotionRecord,
    /// The wall clock kept, when paced ([`SimRig::pace_real_time`]).
    pacing: Option<truth::Pacing>,
    /// The external clock, when paced by one ([`SimRig::pace_by`]; a clone
    /// is not paced).
    paced: pace::PacedBy,
    /// The plant's truth, every plant period ([`SimRig::plant_watch`]).
    watch: PlantWatch,
    /// The true leg lengths published at each LVDT read, when tapped
    /// ([`SimRig::tap_leg_lengths`]).
    length_tap: Option<LegLengthTap>,
    /// Multiplier on every valve command on its way to the plant
    /// ([`SimRig::set_command_gain`]; 1: none).
    command_gain: f64,
}

/// The external watchdog relay: its timeout in control ticks, the tick of
/// the last heartbeat, and whether it has opened.
#[derive(Debug, Clone, Copy)]
struct Watchdog {
    timeout_ticks: u64,
    last_beat_tick: u64,
    open: bool,
}

impl SimRig {
    /// Wrap a plant with the sensors and time base of `config` (its control
    /// period, sensor truth and seed; the plant's own step is kept).
    pub fn new(plant: Plant, config: &PlantConfig) -> Result<Self, SimError> {
        let period_s = config.control_period_s;
        let n = substeps(period_s, plant.step_s()).ok_or(SimError::BadPeriod {
            period_s,
            step_s: plant.step_s(),
        })?;
        let h = plant.step_s();
        let seed = config.seed;
        let mut rig = SimRig {
            lvdt_filter: Lowpass::new(config.lvdt.bandwidth_hz, h),
            hall_filter: Lowpass::new(config.hall.bandwidth_hz, h),
            plant,
            config: *config,
            period_s,
            substeps: n,
            tick: 0,
            enabled: false,
            dac_v: [0.0; LEGS],
            dac_failing: [false; LEGS],
            lvdt: [SensorChannel::default(); LEGS],
            hall: [SensorChannel::default(); LEGS],
            pressure: [(0.0, 0.0); LEGS],
            supply: [0.0; LEGS],
            rng_lvdt: ChaCha8Rng::seed_from_u64(seed ^ 0x4C56_4454_0000_0001),
            rng_hall: ChaCha8Rng::seed_from_u64(seed ^ 0x4841_4C4C_0000_0002),
            rng_pressure: ChaCha8Rng::seed_from_u64(seed ^ 0x5052_4553_0000_0003),
            rng_supply: ChaCha8Rng::seed_from_u64(seed ^ 0x5355_5050_0000_0004),
            heartbeats: 0,
            watchdog: None,
            last_plant_error: None,
            truth: Vec::new(),
            motion: truth::MotionRecord::default(),
            pacing: None,
            paced: pace::PacedBy::default(),
            watch: PlantWatch::NEW,
            length_tap: None,
            command_gain: 1.0,
        };
        // Spools follow the (disabled) null command.
        let _ = rig.plant.set_valve_commands_v(&[0.0; LEGS]);
        // Filters start settled on the current truth.
        let now = rig.sensor_inputs(&rig.plant.legs());
        for i in 0..LEGS {
            rig.lvdt[i].filtered = now[i][0];
            rig.hall[i].filtered = now[i][1];
        }
        rig.sample();
        Ok(rig)
    }

    /// Load `geometry.toml`, `hydraulics.toml` and `plant.toml` from `dir` and
    /// build a rig at rest in static equilibrium at `pose` (the geometry's home
    /// pose if `None`).
    pub fn from_config_dir(dir: impl AsRef<Path>, pose: Option<&Pose>) -> Result<Self, SimError> {
        let dir = dir.as_ref();
        let platform = PlatformConfig::load(dir.join("geometry.toml"))?;
        let hydraulics = hydraulic_model::load_params(dir.join("hydraulics.toml"))?;
        let config = PlantConfig::load(dir.join("plant.toml"))?;
        let home = platform.geometry.home();
        let plant =
            Plant::from_configs_at_rest(&platform, &hydraulics, &config, pose.unwrap_or(&home))?;
        SimRig::new(plant, &config)
    }

    /// Change the control period (a whole number of integrator steps; the
    /// pacing clock's, when paced by one).
    pub fn set_period_s(&mut self, period_s: f64) -> Result<(), SimError> {
        self.check_pacer_period(period_s)?;
        let n = substeps(period_s, self.plant.step_s()).ok_or(SimError::BadPeriod {
            period_s,
            step_s: self.plant.step_s(),
        })?;
        self.period_s = period_s;
        self.substeps = n;
        Ok(())
    }

    /// Model the rig's external heartbeat watchdog (`None`: none): when no
    /// heartbeat has come for `timeout_s` (rounded up to whole control
    /// periods) while the enable is on, its relay opens and the spools see
    /// null until the enable is switched off and on again.
    pub fn set_watchdog_timeout_s(&mut self, timeout_s: Option<f64>) {
        self.watchdog = timeout_s.map(|t| Watchdog {
            timeout_ticks: (t / self.period_s - 1e-9).ceil().max(1.0) as u64,
            last_beat_tick: self.tick,
            open: false,
        });
        self.apply();
    }

    /// Whether the spools see the enable: the enable on and the watchdog's
    /// relay (if any) closed.
    pub fn valves_live(&self) -> bool {
        self.enabled && !self.watchdog.is_some_and(|w| w.open)
    }

    /// Latch the plant's static-equilibrium holding command in the DAC and
    /// switch the valves on: the platform stays at rest until the controller
    /// writes something else.
    pub fn start_holding(&mut self) {
        self.dac_v = *self.plant.holding_command_v();
        self.enabled = true;
        self.apply();
    }

    /// The plant (true state, for logging and tests).
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// The plant, mutable (tests; a control loop must not use this).
    pub fn plant_mut(&mut self) -> &mut Plant {
        &mut self.plant
    }

    /// From now on, publish the plant's true leg lengths at every LVDT
    /// read to the returned tap (and to every clone of it): a simulated
    /// reference instrument for the calibration, read beside the rig.
    pub fn tap_leg_lengths(&mut self) -> LegLengthTap {
        let tap = self.length_tap.get_or_insert_with(LegLengthTap::default);
        tap.set(&self.plant.legs().lengths_m);
        tap.clone()
    }

    /// Multiply every valve command by `gain` on its way to the plant from
    /// now on (clamped as any command is; 1: none): a change of loop gain
    /// the controller does not know of, as a stability margin's test makes.
    pub fn set_command_gain(&mut self, gain: f64) -> Result<(), SimError> {
        if !(gain.is_finite() && gain > 0.0) {
            return Err(SimError::BadCommandGain(gain));
        }
        self.command_gain = gain;
        Ok(())
    }

    /// The sensor truth and seed in use.
    pub fn config(&self) -> &PlantConfig {
        &self.config
    }

    /// Control ticks elapsed.
    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// Whether the valve enable is on.
    pub fn valves_enabled(&self) -> bool {
        self.enabled
    }

    /// The command latched in the DAC, V (applied only while enabled).
    pub fn dac_v(&self) -> &[f64; LEGS] {
        &self.dac_v
    }

    /// Heartbeats received.
    pub fn heartbeats(&self) -> u64 {
        self.heartbeats
    }

    /// The plant error behind the last failed [`TimeBase::wait_next_period`].
    pub fn last_plant_error(&self) -> Option<&PlantError> {
        self.last_plant_error.as_ref()
    }

    /// Inject (`Some`) or clear (`None`) a fault on an LVDT or Hall channel.
    pub fn set_sensor_fault(
        &mut self,
        kind: ChannelKind,
        leg: usize,
        fault: Option<SensorFault>,
    ) -> Result<(), SimError> {
        let ch = match kind {
            ChannelKind::Lvdt => self.lvdt.get_mut(leg),
            ChannelKind::Hall => self.hall.get_mut(leg),
            _ => None,
        }
        .ok_or(SimError::NoSuchChannel { kind, leg })?;
        ch.stuck_value = ch.sample;
        ch.fault = fault;
        Ok(())
    }

    /// Make writes to a leg's valve channel fail (or work again). A failing
    /// write returns [`HalError::Write`] naming the channel and leaves all six
    /// outputs at their previous values.
    pub fn set_dac_failing(&mut self, leg: usize, failing: bool) -> Result<(), SimError> {
        let f = self
            .dac_failing
            .get_mut(leg)
            .ok_or(SimError::NoSuchChannel {
                kind: ChannelKind::Valve,
                leg,
            })?;
        *f = failing;
        Ok(())
    }

    /// Lose (or restore) a leg's supply pressure.
    pub fn set_supply_lost(&mut self, leg: usize, lost: bool) -> Result<(), SimError> {
        if leg >= LEGS {
            return Err(SimError::NoSuchChannel {
                kind: ChannelKind::Valve,
                leg,
            });
        }
        let before = self.plant.supply_pressures_pa()[leg];
        self.plant.set_supply_lost(leg, lost);
        // A transducer at the P port sees the drop at once: move the latched
        // reading with it (same noise sample, so the streams stay aligned).
        self.supply[leg] += self.plant.supply_pressures_pa()[leg] - before;
        Ok(())
    }

    fn apply(&mut self) {
        let cmd = if self.valves_live() {
            self.dac_v
        } else {
            [0.0; LEGS]
        };
        // The DAC values came from a ValveCommand: finite, so this cannot fail.
        let _ = self.plant.set_valve_commands_v(&cmd);
    }

    fn lvdt_true_v(&self, i: usize, r: &LegReadout) -> f64 {
        (r.lengths_m[i] - self.config.lvdt.offset_m[i]) / self.config.lvdt.gain_m_per_v[i]
    }

    fn hall_true_a(&self, i: usize, r: &LegReadout) -> f64 {
        let h = &self.config.hall;
        let f = match h.force_source {
            HallForceSource::Net => r.outputs[i].force_n,
            HallForceSource::Pressure => r.outputs[i].hydraulic_force_n,
        };
        f / h.force_n_per_a[i] + h.offset_a[i]
    }

    /// The true LVDT volts and Hall amperes of each leg in `r` (the filters'
    /// inputs), `[lvdt, hall]` per leg.
    fn sensor_inputs(&self, r: &LegReadout) -> [[f64; 2]; LEGS] {
        core::array::from_fn(|i| [self.lvdt_true_v(i, r), self.hall_true_a(i, r)])
    }

    /// Advance the LVDT and Hall filters over one plant step, their inputs
    /// going from `from` to `to` (see [`Lowpass`]).
    fn filter(&mut self, from: &[[f64; 2]; LEGS], to: &[[f64; 2]; LEGS]) {
        for i in 0..LEGS {
            let (lvdt, hall) = (&mut self.lvdt[i], &mut self.hall[i]);
            lvdt.filtered = self.lvdt_filter.step(lvdt.filtered, from[i][0], to[i][0]);
            hall.filtered = self.hall_filter.step(hall.filtered, from[i][1], to[i][1]);
        }
    }

    /// Integrate the plant over one control period with the held command,
    /// the sensor filters following the state step by step: each step's
    /// input goes from the step's start readout to the next one's, the last
    /// to the state at the tick, so the samples latched at the tick hold no
    /// lag from the plant's step.
    /// Returns the legs' true lengths at the tick.
    fn advance_period(&mut self) -> Result<[f64; LEGS], PlantError> {
        let mut from = None;
        for _ in 0..self.substeps {
            let readout = self.plant.step()?;
            self.keep_motion();
            let start = self.sensor_inputs(&readout);
            if let Some(f) = &from {
                self.filter(f, &start);
            }
            from = Some(start);
        }
        let now = self.plant.legs();
        if let Some(f) = &from {
            let end = self.sensor_inputs(&now);
            self.filter(f, &end);
        }
        Ok(now.lengths_m)
    }

    fn sample(&mut self) {
        let tick = self.tick;
        let sample_one = |ch: &mut SensorChannel, noise: f64, adc: &crate::config::Adc| {
            let mut x = ch.filtered + noise;
            match ch.fault {
                Some(SensorFault::Spike {
                    amplitude,
                    every_ticks,
                }) if tick.is_multiple_of(u64::from(every_ticks.max(1))) => x += amplitude,
                Some(SensorFault::Offset(o)) => x += o,
                Some(SensorFault::Noisy(k)) => x += (k - 1.0) * noise,
                _ => {}
            }
            let q = adc.quantise(x);
            ch.sample = match ch.fault {
                Some(SensorFault::Stuck) => ch.stuck_value,
                Some(SensorFault::NotANumber) => f64::NAN,
                _ => q,
            };
        };
        // Always draw the same numbers, faults or not, so streams stay aligned.
        for i in 0..LEGS {
            let n = self.config.lvdt.noise_rms_v * gaussian(&mut self.rng_lvdt);
            sample_one(&mut self.lvdt[i], n, &self.config.lvdt.adc);
            let n = self.config.hall.noise_rms_a * gaussian(&mut self.rng_hall);
            sample_one(&mut self.hall[i], n, &self.config.hall.adc);
        }
        let sd = self.config.pressure_noise_rms_pa;
        for i in 0..LEGS {
            let l = &self.plant.state().legs[i];
            let n1 = sd * gaussian(&mut self.rng_pressure);
            let n2 = sd * gaussian(&mut self.rng_pressure);
            self.pressure[i] = (l.p1_pa + n1, l.p2_pa + n2);
        }
        // Supply transducers at the P ports: the same noise, their own stream.
        let ps = self.plant.supply_pressures_pa();
        for (s, p) in self.supply.iter_mut().zip(ps) {
            *s = p + sd * gaussian(&mut self.rng_supply);
        }
    }

    fn read_channels(
        channels: &[SensorChannel; LEGS],
        kind: ChannelKind,
        out: &mut [f64; LEGS],
    ) -> Result<(), HalError> {
        let mut err = None;
        for (i, (o, ch)) in out.iter_mut().zip(channels.iter()).enumerate() {
            *o = ch.sample;
            if ch.fault == Some(SensorFault::Dropped) && err.is_none() {
                err = Some(HalError::Read {
                    channel: Channel::leg(kind, i),
                    fault: FaultKind::Timeout,
                });
            }
        }
        err.map_or(Ok(()), Err)
    }
}

impl LegSensors for SimRig {
    /// The simulated plant has every transducer.
    fn capabilities(&self) -> hal_traits::Capabilities {
        hal_traits::Capabilities::ALL
    }

    /// The samples latched at the tick: LVDT and Hall channels, chamber
    /// pressures (true plus transducer noise) and the pressure at each
    /// valve's P port (supply, or return once the leg's supply is lost, plus
    /// noise; the transducer is taken as fast against the control period).
    /// On a dropped LVDT or Hall channel the error names the first dropped
    /// leg; that kind's other legs still hold their samples.
    fn read(&mut self, frame: &mut SensorFrame) -> Result<(), HalError> {
        if let Some(tap) = &self.length_tap {
            tap.set(&self.plant.legs().lengths_m);
        }
        SimRig::read_channels(&self.lvdt, ChannelKind::Lvdt, &mut frame.lvdt_v)?;
        SimRig::read_channels(&self.hall, ChannelKind::Hall, &mut frame.hall_a)?;
        frame.chamber_pa = Some(self.pressure);
        frame.supply_pa = Some(self.supply);
        Ok(())
    }
}

impl ValveOutputs for SimRig {
    fn write_valves(&mut self, cmd: &ValveCommand) -> Result<(), HalError> {
        if let Some(leg) = self.dac_failing.iter().position(|&f| f) {
            return Err(HalError::Write {
                channel: Channel::leg(ChannelKind::Valve, leg),
                fault: FaultKind::Bus,
            });
        }
        self.dac_v = if self.command_gain == 1.0 {
            *cmd.volts()
        } else {
            *ValveCommand::new(cmd.volts().map(|v| v * self.command_gain))?.volts()
        };
        self.apply();
        Ok(())
    }

    fn set_valve_enable(&mut self, enabled: bool) -> Result<(), HalError> {
        self.enabled = enabled;
        if let Some(w) = &mut self.watchdog
            && !enabled
        {
            // The relay re-arms when the enable goes low.
            w.open = false;
        }
        self.apply();
        Ok(())
    }

    fn heartbeat(&mut self) -> Result<(), HalError> {
        self.heartbeats += 1;
        if let Some(w) = &mut self.watchdog {
            w.last_beat_tick = self.tick;
        }
        Ok(())
    }
}

impl TimeBase for SimRig {
    fn period_s(&self) -> f64 {
        self.period_s
    }

    /// Integrate the plant over one control period with the held command, then
    /// latch new sensor samples. If the plant diverges the state stays at the
    /// last good step, the error is kept ([`SimRig::last_plant_error`]) and
    /// [`HalError::Clock`] with [`FaultKind::BadData`] is returned. Paced by
    /// an external clock ([`SimRig::pace_by`]): wait on it, then do that for
    /// every period that passed; the clock's tick is returned.
    fn wait_next_period(&mut self) -> Result<Tick, HalError> {
        self.next_period()
    }
}

impl SimRig {
    /// One plant period (the unpaced [`TimeBase::wait_next_period`]).
    fn step_period(&mut self) -> Result<Tick, HalError> {
        if let Some(w) = &mut self.watchdog
            && self.enabled
            && !w.open
            && self.tick.saturating_sub(w.last_beat_tick) >= w.timeout_ticks
        {
            w.open = true;
            self.apply();
        }
        let legs_m = match self.advance_period() {
            Ok(l) => l,
            Err(e) => {
                self.last_plant_error = Some(e);
                return Err(HalError::Clock {
                    fault: FaultKind::BadData,
                });
            }
        };
        self.watch.see(&legs_m, self.enabled, self.valves_live());
        self.tick += 1;
        self.sample();
        self.keep_truth();
        self.keep_pace();
        Ok(Tick {
            index: self.tick,
            t_s: self.tick as f64 * self.period_s,
            late_s: 0.0,
            missed: 0,
        })
    }
}
