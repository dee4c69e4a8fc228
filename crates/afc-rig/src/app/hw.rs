//! Opening the rig a `rig.toml` describes: its I/O backend (IIO or SPI) and
//! its clock (real time, or lock-step with a simulated plant), as one
//! [`HwRig`]: the pair of them.

use std::time::Duration;

use hal_traits::{LegSensors, TimeBase, ValveOutputs};

use crate::simtree::LockstepClock;
use hal_linux::SafeOnDrop;
use hal_linux::gpio::open_line;
use hal_linux::iio::IioRig;
use hal_linux::rt::RtClock;
use rig_config::{Backend, RigConfig};

/// Sensors and outputs of a rig, whatever the backend: one that makes its
/// outputs safe when dropped ([`SafeOnDrop`]).
pub trait RigIo: LegSensors + ValveOutputs + SafeOnDrop + Send {}
impl<T: LegSensors + ValveOutputs + SafeOnDrop + Send> RigIo for T {}

/// A rig: its I/O and its clock, two parts chosen at run time (the
/// backend; the real-time or lock-step clock), a [`hal_traits::Rig`] as a
/// pair. Dropping it drops the I/O first, and both backends make their
/// outputs safe when dropped (every valve null, enable off: [`RigIo`]
/// requires [`SafeOnDrop`]), however the process leaves the rig (normal end,
/// error, panic unwinding). A `SIGKILL` skips that; the systemd unit's
/// `ExecStopPost=afc-rig safe` and the external watchdog cover it.
pub type HwRig = (Box<dyn RigIo>, Box<dyn TimeBase + Send>);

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
    Ok((io, clock))
}
