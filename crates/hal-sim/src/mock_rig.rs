//! A rig double for tests and examples: sensors return what it is told, every
//! output call is logged, and outputs can be made to fail.
//!
//! ```
//! use hal_sim::mock_rig::MockRig;
//! use hal_traits::{LegSensors, SensorFrame, ValveOutputs, ValveCommand};
//! let mut rig = MockRig::default();
//! let log = rig.log();
//! log.lock().unwrap().lvdt_v = [1.0; 6];
//! let mut frame = SensorFrame::default();
//! rig.read(&mut frame).unwrap();
//! assert_eq!(frame.lvdt_v, [1.0; 6]);
//! assert_eq!(frame.supply_pa, None); // no pressure transducers
//! rig.set_valve_enable(true).unwrap();
//! assert_eq!(log.lock().unwrap().events, vec!["enable true"]);
//! ```

use std::sync::{Arc, Mutex};

use hal_traits::{
    Capabilities, Channel, ChannelKind, FaultKind, HalError, LEGS, LegSensors, SensorFrame, Tick,
    TimeBase, ValveCommand, ValveOutputs,
};

/// What the mock shows and what it saw.
#[derive(Debug, Clone, Default)]
pub struct MockLog {
    /// LVDT volts it returns.
    pub lvdt_v: [f64; LEGS],
    /// Hall amperes it returns.
    pub hall_a: [f64; LEGS],
    /// Output calls, in order: `valves <first leg's volts>`, `enable <bool>`.
    pub events: Vec<String>,
    /// Every valve command written.
    pub commands: Vec<ValveCommand>,
    /// The last valve command written.
    pub last_valves: ValveCommand,
    /// The enable line.
    pub enabled: bool,
    /// Valve writes fail (the DAC is gone).
    pub fail_valves: bool,
    /// Sensor reads fail.
    pub fail_reads: bool,
    /// Ticks given so far.
    pub ticks: u64,
    /// Heartbeats toggled so far.
    pub heartbeats: u64,
}

/// The rig double. Clones share the log.
#[derive(Debug, Clone, Default)]
pub struct MockRig {
    log: Arc<Mutex<MockLog>>,
    period_s: Option<f64>,
}

impl MockRig {
    /// The shared log.
    pub fn log(&self) -> Arc<Mutex<MockLog>> {
        self.log.clone()
    }
    /// Use `period_s` as the control period (default 1 ms).
    pub fn with_period(mut self, period_s: f64) -> Self {
        self.period_s = Some(period_s);
        self
    }
    fn with<T>(&self, f: impl FnOnce(&mut MockLog) -> T) -> Option<T> {
        self.log.lock().ok().map(|mut l| f(&mut l))
    }
}

impl LegSensors for MockRig {
    fn capabilities(&self) -> Capabilities {
        Capabilities::NONE
    }
    /// The LVDT and Hall values it was told; with `fail_reads`, a bus error
    /// on the first LVDT channel.
    fn read(&mut self, frame: &mut SensorFrame) -> Result<(), HalError> {
        let r = self.with(|l| (l.fail_reads, l.lvdt_v, l.hall_a));
        match r {
            Some((false, lvdt_v, hall_a)) => {
                frame.lvdt_v = lvdt_v;
                frame.hall_a = hall_a;
                Ok(())
            }
            _ => Err(HalError::Read {
                channel: Channel::leg(ChannelKind::Lvdt, 0),
                fault: FaultKind::Bus,
            }),
        }
    }
}

impl ValveOutputs for MockRig {
    fn write_valves(&mut self, cmd: &ValveCommand) -> Result<(), HalError> {
        let ok = self
            .with(|l| {
                if l.fail_valves {
                    return false;
                }
                l.events.push(format!("valves {}", cmd.volts()[0]));
                l.commands.push(*cmd);
                l.last_valves = *cmd;
                true
            })
            .unwrap_or(false);
        if ok {
            Ok(())
        } else {
            Err(HalError::Write {
                channel: Channel::leg(ChannelKind::Valve, 0),
                fault: FaultKind::Bus,
            })
        }
    }
    fn set_valve_enable(&mut self, enabled: bool) -> Result<(), HalError> {
        self.with(|l| {
            l.events.push(format!("enable {enabled}"));
            l.enabled = enabled;
        });
        Ok(())
    }
    fn heartbeat(&mut self) -> Result<(), HalError> {
        self.with(|l| l.heartbeats += 1);
        Ok(())
    }
}

impl TimeBase for MockRig {
    fn period_s(&self) -> f64 {
        self.period_s.unwrap_or(0.001)
    }
    fn wait_next_period(&mut self) -> Result<Tick, HalError> {
        let t = self.period_s();
        let index = self
            .with(|l| {
                l.ticks += 1;
                l.ticks
            })
            .unwrap_or(0);
        Ok(Tick {
            index,
            t_s: index as f64 * t,
            late_s: 0.0,
            missed: 0,
        })
    }
}
