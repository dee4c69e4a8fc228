//! Opening the rig a `rig.toml` describes: its I/O backend (IIO or SPI) and
//! its clock (real time, or lock-step with a simulated plant), as one
//! [`HwRig`] that makes its outputs safe when dropped.

use std::time::Duration;

use hal_traits::{HalError, LegSensors, SensorFrame, Tick, TimeBase, ValveCommand, ValveOutputs};

use crate::simtree::LockstepClock;
use hal_linux::gpio::open_line;
use hal_linux::iio::IioRig;
use hal_linux::rt::RtClock;
use rig_config::{Backend, RigConfig};

/// Sensors and outputs of a rig, whatever the backend.
pub trait RigIo: LegSensors + ValveOutputs + Send {}
impl<T: LegSensors + ValveOutputs + Send> RigIo for T {}

/// A rig: its I/O and its clock. It stays a wrapper because it joins two
/// parts chosen at run time (the backend, the real-time or lock-step clock)
/// into one [`hal_traits::Rig`] and makes the outputs safe when dropped.
pub struct HwRig {
    io: Box<dyn RigIo>,
    clock: Box<dyn TimeBase + Send>,
}

impl std::fmt::Debug for HwRig {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("HwRig")
            .field("period_s", &self.clock.period_s())
            .finish_non_exhaustive()
    }
}

impl HwRig {
    /// Put an I/O backend and a clock together.
    pub fn new(io: Box<dyn RigIo>, clock: Box<dyn TimeBase + Send>) -> Self {
        HwRig { io, clock }
    }
}

/// However the process leaves a rig (normal end, error, panic unwinding), the
/// outputs are made safe: every valve null, enable off. (A `SIGKILL` skips
/// this; the systemd unit's `ExecStopPost=afc-rig safe` and the external
/// watchdog cover that.)
impl Drop for HwRig {
    fn drop(&mut self) {
        let _ = self.io.write_valves(&ValveCommand::NULL);
        let _ = self.io.set_valve_enable(false);
    }
}

impl LegSensors for HwRig {
    fn capabilities(&self) -> hal_traits::Capabilities {
        self.io.capabilities()
    }
    fn read(&mut self, frame: &mut SensorFrame) -> Result<(), HalError> {
        self.io.read(frame)
    }
}
impl ValveOutputs for HwRig {
    fn write_valves(&mut self, cmd: &ValveCommand) -> Result<(), HalError> {
        self.io.write_valves(cmd)
    }
    fn set_valve_enable(&mut self, enabled: bool) -> Result<(), HalError> {
        self.io.set_valve_enable(enabled)
    }
    fn heartbeat(&mut self) -> Result<(), HalError> {
        self.io.heartbeat()
    }
}
impl TimeBase for HwRig {
    fn period_s(&self) -> f64 {
        self.clock.period_s()
    }
    fn wait_next_period(&mut self) -> Result<Tick, HalError> {
        self.clock.wait_next_period()
    }
}

/// Open the I/O backend the config names.
pub fn open_io(cfg: &RigConfig) -> anyhow::Result<Box<dyn RigIo>> {
    use anyhow::Context;
    Ok(match cfg.backend {
        Backend::Iio => Box::new(
            IioRig::open(cfg)
                .with_context(|| format!("opening the IIO rig of {}", cfg.path.display()))?,
        ),
        Backend::Spi => {
            let enable = open_line(&cfg.gpio.valve_enable, "afc-rig valve enable")?;
            let hb = match &cfg.gpio.heartbeat {
                Some(l) => Some(open_line(l, "afc-rig heartbeat")?),
                None => None,
            };
            Box::new(
                hal_linux::spi_rig::open(cfg, enable, hb)
                    .with_context(|| format!("opening the SPI rig of {}", cfg.path.display()))?,
            )
        }
    })
}

/// The clock the config names: lock-step with a simulated plant, or the
/// real-time clock.
pub fn open_clock(cfg: &RigConfig) -> anyhow::Result<Box<dyn TimeBase + Send>> {
    use anyhow::Context;
    Ok(match &cfg.realtime.lockstep_socket {
        Some(p) => Box::new(
            LockstepClock::connect(p, cfg.realtime.period_s, Duration::from_secs(10))
                .with_context(|| format!("connecting to the simulated plant at {}", p.display()))?,
        ),
        None => Box::new(RtClock::new(cfg.realtime.period_s)),
    })
}

/// The rig a procedure moves (`calibrate`, `identify`): I/O and clock opened,
/// the real-time settings applied (what was refused is warned about).
pub fn open_procedure_rig(cfg: &RigConfig) -> anyhow::Result<HwRig> {
    let io = open_io(cfg)?;
    let clock = open_clock(cfg)?;
    let rt = hal_linux::rt::apply(&cfg.realtime)?;
    for r in &rt.refused {
        eprintln!("afc-rig: WARNING: real-time refused, running anyway (allow_unprivileged): {r}");
    }
    Ok(HwRig::new(io, clock))
}
