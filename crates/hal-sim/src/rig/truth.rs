//! What the loop cannot see, kept by the simulated rig itself: the plant's
//! true pose and leg lengths at each control tick ([`SimRig::record_truth`]),
//! its motion on a finer time base than the loop's
//! ([`SimRig::record_motion`], as an accelerometer would sample it),
//! and the wall-clock pacing of a simulation that keeps real time
//! ([`SimRig::pace_real_time`]). Neither changes what the loop reads.

use std::time::{Duration, Instant};

use hal_traits::LEGS;

use super::{SimError, SimRig};
use crate::config::substeps;

/// The plant's truth at one control tick (its samples latched then).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthSample {
    /// The tick ([`hal_traits::Tick::index`] of the period whose readings
    /// were latched with it).
    pub tick: u64,
    /// The platform's true pose (x, y, z, roll, pitch, yaw), m and rad.
    pub pose: [f64; 6],
    /// The legs' true lengths, m.
    pub leg_length_m: [f64; LEGS],
}

/// The plant's motion at one instant of [`SimRig::record_motion`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionTruth {
    /// The plant's time, s.
    pub t_s: f64,
    /// The platform's true pose (x, y, z, roll, pitch, yaw), m and rad.
    pub pose: [f64; 6],
    /// The twist's rate ([`crate::Plant::twist_rate`]): the origin's linear
    /// acceleration (m/s^2) and the angular acceleration (rad/s^2), in {B}.
    pub twist_rate: [f64; 6],
    /// The angular velocity in {B}, rad/s.
    pub angular_velocity_rad_s: [f64; 3],
}

/// A recording of the plant's motion every `every_steps` integrator steps.
#[derive(Debug, Clone, Default)]
pub(super) struct MotionRecord {
    every_steps: u32,
    steps: u32,
    samples: Vec<MotionTruth>,
}

/// How a simulation paced to the wall clock kept up
/// ([`SimRig::pacing_report`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PacingReport {
    /// Ticks that came more than a period after their wall-clock time (the
    /// simulation fell behind; the plant does not move meanwhile).
    pub late_periods: u64,
    /// The latest a tick came after its wall-clock time, s.
    pub max_late_s: f64,
}

/// The wall clock a paced rig keeps: tick `start_tick` at `start` (set by
/// the first tick after [`SimRig::pace_real_time`]).
#[derive(Debug, Clone, Copy)]
pub(super) struct Pacing {
    start: Option<Instant>,
    start_tick: u64,
    report: PacingReport,
}

impl SimRig {
    /// Keep the plant's truth at every tick from now on (this tick's
    /// included), for at most `ticks` ticks (reserved here: recording never
    /// allocates); a recording already kept is dropped.
    pub fn record_truth(&mut self, ticks: usize) {
        self.truth = Vec::with_capacity(ticks);
        self.keep_truth();
    }

    /// The truth kept since [`SimRig::record_truth`], one sample a tick in
    /// order (empty if not recording).
    pub fn truth(&self) -> &[TruthSample] {
        &self.truth
    }

    /// The truth kept at tick `tick`, if it was kept.
    pub fn truth_at(&self, tick: u64) -> Option<&TruthSample> {
        let first = self.truth.first()?.tick;
        let k = usize::try_from(tick.checked_sub(first)?).ok()?;
        self.truth.get(k)
    }

    /// Keep the plant's motion every `every_s` of plant time (a whole number
    /// of integrator steps) from now on (now included), for at most
    /// `samples` samples (reserved here: recording never allocates); a
    /// recording already kept is dropped.
    pub fn record_motion(&mut self, every_s: f64, samples: usize) -> Result<(), SimError> {
        let step_s = self.plant.step_s();
        let every_steps = substeps(every_s, step_s).ok_or(SimError::BadPeriod {
            period_s: every_s,
            step_s,
        })?;
        self.motion = MotionRecord {
            every_steps,
            steps: 0,
            samples: Vec::with_capacity(samples),
        };
        self.keep_motion_now();
        Ok(())
    }

    /// The motion kept since [`SimRig::record_motion`], in time order
    /// (empty if not recording).
    pub fn motion_truth(&self) -> &[MotionTruth] {
        &self.motion.samples
    }

    /// After an integrator step: the motion, when a sample is due and the
    /// reserved room lasts.
    pub(super) fn keep_motion(&mut self) {
        let m = &mut self.motion;
        if m.every_steps == 0 || m.samples.len() >= m.samples.capacity() {
            return;
        }
        m.steps += 1;
        if m.steps >= m.every_steps {
            m.steps = 0;
            self.keep_motion_now();
        }
    }

    fn keep_motion_now(&mut self) {
        if self.motion.samples.len() >= self.motion.samples.capacity() {
            return;
        }
        let p = &self.plant;
        let pose = p.pose().to_vector();
        let a = p.twist_rate();
        let w = p.state().angular_velocity_rad_s;
        self.motion.samples.push(MotionTruth {
            t_s: p.time_s(),
            pose: core::array::from_fn(|i| pose[i]),
            twist_rate: core::array::from_fn(|i| a[i]),
            angular_velocity_rad_s: [w[0], w[1], w[2]],
        });
    }

    /// This tick's truth, while the reserved room lasts.
    pub(super) fn keep_truth(&mut self) {
        if self.truth.len() >= self.truth.capacity() {
            return;
        }
        let pose = self.plant.pose().to_vector();
        self.truth.push(TruthSample {
            tick: self.tick,
            pose: core::array::from_fn(|i| pose[i]),
            leg_length_m: self.plant.legs().lengths_m,
        });
    }

    /// From the next tick on, [`hal_traits::TimeBase::wait_next_period`]
    /// returns no earlier than its tick's wall-clock time (the next tick's
    /// is when it comes: what happens before it, a loop's set-up, is not
    /// counted late): the simulation keeps real time, for a partner that
    /// does (a host on a socket). The plant stays lock-step with the loop: a tick that comes
    /// late is counted ([`SimRig::pacing_report`]), not made up, and the
    /// tick says it came on time (the plant did not move meanwhile).
    /// Replaces an external clock's pacing ([`SimRig::pace_by`]).
    pub fn pace_real_time(&mut self) {
        self.paced = super::pace::PacedBy::default();
        self.pacing = Some(Pacing {
            start: None,
            start_tick: 0,
            report: PacingReport::default(),
        });
    }

    /// How the pacing kept up (`None`: not paced).
    pub fn pacing_report(&self) -> Option<PacingReport> {
        self.pacing.map(|p| p.report)
    }

    /// Paced: sleep until this tick's wall-clock time, or count it late.
    pub(super) fn keep_pace(&mut self) {
        let (tick, period_s) = (self.tick, self.period_s);
        let Some(p) = &mut self.pacing else {
            return;
        };
        let Some(start) = p.start else {
            p.start = Some(Instant::now());
            p.start_tick = tick;
            return;
        };
        let ahead = tick.saturating_sub(p.start_tick) as f64 * period_s;
        let due = start + Duration::from_secs_f64(ahead);
        match due.checked_duration_since(Instant::now()) {
            Some(wait) => std::thread::sleep(wait),
            None => {
                let late_s = due.elapsed().as_secs_f64();
                p.report.max_late_s = p.report.max_late_s.max(late_s);
                if late_s > period_s {
                    p.report.late_periods += 1;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hal_traits::{TimeBase, ValveCommand, ValveOutputs};

    fn rig() -> SimRig {
        let configs = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs");
        SimRig::from_config_dir(configs, None).unwrap()
    }

    /// The kept truth is the plant's at each tick, keyed by the tick the
    /// loop is given, and stops at the room reserved.
    #[test]
    fn the_truth_is_the_plants_at_each_tick_up_to_the_room_reserved() {
        let mut r = rig();
        r.start_holding();
        let mut cmd = *r.plant().holding_command_v();
        cmd[0] += 2.0;
        r.write_valves(&ValveCommand::new(cmd).unwrap()).unwrap();
        r.record_truth(5);
        let mut seen = Vec::new();
        for _ in 0..8 {
            let t = r.wait_next_period().unwrap();
            seen.push((t.index, r.plant().legs().lengths_m));
        }
        assert_eq!(r.truth().len(), 5);
        assert_eq!(r.truth()[0].tick, 0);
        for (index, legs) in &seen[..4] {
            assert_eq!(r.truth_at(*index).unwrap().leg_length_m, *legs);
        }
        assert!(r.truth_at(seen[5].0).is_none());
        // Leg 1 moved: the record shows it.
        let l = |k: u64| r.truth_at(k).unwrap().leg_length_m[0];
        assert!(l(4) > l(0) + 1e-4, "{} -> {}", l(0), l(4));
    }

    /// The motion is kept every 1 ms of plant time from the call on, the
    /// sample at a tick is the plant's pose then, and it stops at the room
    /// reserved; a period that is not whole steps is refused.
    #[test]
    fn the_motion_is_kept_on_its_own_time_base() {
        let mut r = rig();
        r.set_period_s(0.01).unwrap();
        r.start_holding();
        let mut cmd = *r.plant().holding_command_v();
        cmd[0] += 2.0;
        r.write_valves(&ValveCommand::new(cmd).unwrap()).unwrap();
        assert!(r.record_motion(r.plant().step_s() * 0.5, 4).is_err());
        r.record_motion(1e-3, 26).unwrap();
        r.record_truth(4);
        for _ in 0..3 {
            r.wait_next_period().unwrap();
        }
        let m = r.motion_truth();
        assert_eq!(m.len(), 26);
        for (k, s) in m.iter().enumerate() {
            assert!((s.t_s - k as f64 * 1e-3).abs() < 1e-9, "{k}: {}", s.t_s);
        }
        assert_eq!(m[10].pose, r.truth_at(1).unwrap().pose);
        assert_eq!(m[20].pose, r.truth_at(2).unwrap().pose);
        // The platform moves: its pose and acceleration are not frozen.
        assert_ne!(m[25].pose, m[0].pose);
        assert!(
            m.iter()
                .any(|s| s.twist_rate.iter().any(|a| a.abs() > 1e-6))
        );
    }

    /// Paced, ten ticks of 10 ms after the first take at least 100 ms of
    /// wall time, and say they came on time; unpaced they take far less.
    #[test]
    fn a_paced_rig_keeps_the_wall_clock() {
        let mut r = rig();
        r.set_period_s(0.01).unwrap();
        let t0 = Instant::now();
        for _ in 0..10 {
            r.wait_next_period().unwrap();
        }
        let free = t0.elapsed();
        assert!(r.pacing_report().is_none());
        r.pace_real_time();
        r.wait_next_period().unwrap();
        let t0 = Instant::now();
        for _ in 0..10 {
            let t = r.wait_next_period().unwrap();
            assert_eq!((t.late_s, t.missed), (0.0, 0));
        }
        let paced = t0.elapsed();
        assert!(paced >= Duration::from_millis(95), "{paced:?}");
        assert!(free < paced, "{free:?} vs {paced:?}");
        assert!(r.pacing_report().unwrap().max_late_s < 0.05);
    }
}
