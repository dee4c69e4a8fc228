//! Pacing the simulated rig by an external clock ([`SimRig::pace_by`]):
//! the clock sleeps to each deadline, then the plant is stepped through
//! every period that really passed, as a real plant keeps moving while a
//! stalled loop sleeps; and what the plant truly did meanwhile
//! ([`PlantWatch`], kept every plant period, paced or not).

use core::any::Any;

use hal_traits::{HalError, LEGS, Tick, TimeBase};

use super::{SimError, SimRig};

/// A clock that can pace a [`SimRig`]: any time base that can be sent to
/// another thread and handed back by type ([`SimRig::take_pacer`]).
pub trait Pacer: TimeBase + Send + Any {}

impl<T: TimeBase + Send + Any> Pacer for T {}

/// The external clock of a paced rig and the plant periods stepped since
/// it was given.
struct Paced {
    clock: Box<dyn Pacer>,
    stepped: u64,
}

/// A rig's external clock, if paced. A clone of a rig is not paced: one
/// clock paces one loop (its deadlines and its latency record are that
/// loop's), so the clone steps one period a tick until given its own.
#[derive(Default)]
pub(super) struct PacedBy(Option<Paced>);

impl Clone for PacedBy {
    fn clone(&self) -> Self {
        PacedBy(None)
    }
}

impl core::fmt::Debug for PacedBy {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match &self.0 {
            Some(p) => f
                .debug_struct("Paced")
                .field("period_s", &p.clock.period_s())
                .field("stepped", &p.stepped)
                .finish_non_exhaustive(),
            None => f.write_str("Unpaced"),
        }
    }
}

/// The plant's truth, watched every plant period since the rig was built
/// (a clone carries its original's watch on)
/// ([`SimRig::plant_watch`]), a paced rig's catch-up periods included: what
/// a stalled loop did to the platform.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantWatch {
    /// Each leg's shortest and longest true length, m.
    pub leg_m: [[f64; 2]; LEGS],
    /// Plant periods in which the enable was on but the watchdog's relay
    /// held the spools at null.
    pub relay_open_periods: u64,
    /// Whether the enable line was on at the last plant period.
    pub enabled: bool,
}

impl PlantWatch {
    /// Nothing seen yet.
    pub const NEW: PlantWatch = PlantWatch {
        leg_m: [[f64::INFINITY, f64::NEG_INFINITY]; LEGS],
        relay_open_periods: 0,
        enabled: false,
    };

    /// One plant period: the legs' true lengths at its end, whether the
    /// enable was on and whether the spools saw it.
    pub(super) fn see(&mut self, legs_m: &[f64; LEGS], enabled: bool, live: bool) {
        for (m, &l) in self.leg_m.iter_mut().zip(legs_m) {
            *m = [m[0].min(l), m[1].max(l)];
        }
        self.enabled = enabled;
        if enabled && !live {
            self.relay_open_periods += 1;
        }
    }

    /// The shortest and the longest true length of any leg, m.
    pub fn extremes_m(&self) -> [f64; 2] {
        self.leg_m
            .iter()
            .fold([f64::INFINITY, f64::NEG_INFINITY], |a, m| {
                [a[0].min(m[0]), a[1].max(m[1])]
            })
    }
}

impl Default for PlantWatch {
    fn default() -> Self {
        Self::NEW
    }
}

/// Whether two periods are the same to within float rounding, or to
/// within a clock that keeps its period in whole nanoseconds (half of one).
fn same_period(a: f64, b: f64) -> bool {
    (a - b).abs() <= (1e-9 * a.abs().max(b.abs())).max(0.5e-9)
}

impl SimRig {
    /// From now on [`TimeBase::wait_next_period`] waits on `clock` (the
    /// rig PC's real-time clock, say) and then steps the plant through
    /// every period that passed since the last wait, on the held command,
    /// as a real plant moves while the loop sleeps; the tick returned is
    /// the clock's (its lateness and missed periods included). The clock's
    /// period must be the rig's. Replaces [`SimRig::pace_real_time`]'s
    /// pacing and any clock given before. Get the clock back with
    /// [`SimRig::take_pacer`]; a clone of the rig is not paced.
    pub fn pace_by(&mut self, clock: impl Pacer) -> Result<(), SimError> {
        let pacer_s = clock.period_s();
        if !same_period(pacer_s, self.period_s) {
            return Err(SimError::PacerPeriod {
                pacer_s,
                period_s: self.period_s,
            });
        }
        self.pacing = None;
        self.paced = PacedBy(Some(Paced {
            clock: Box::new(clock),
            stepped: 0,
        }));
        Ok(())
    }

    /// The clock given to [`SimRig::pace_by`], if it is a `C`: the rig is
    /// not paced by it any more. `None` (and the rig still paced) when the
    /// clock is of another type; `None` when not paced.
    pub fn take_pacer<C: Any>(&mut self) -> Option<C> {
        let any: &dyn Any = &*self.paced.0.as_ref()?.clock;
        if !any.is::<C>() {
            return None;
        }
        let any: Box<dyn Any> = self.paced.0.take()?.clock;
        any.downcast::<C>().ok().map(|c| *c)
    }

    /// Whether an external clock paces the rig ([`SimRig::pace_by`]).
    pub fn is_paced(&self) -> bool {
        self.paced.0.is_some()
    }

    /// What the plant truly did, every plant period since the rig was built
    /// (for a clone: since its original was).
    pub fn plant_watch(&self) -> &PlantWatch {
        &self.watch
    }

    /// Refuse a new control period that is not the pacing clock's.
    pub(super) fn check_pacer_period(&self, period_s: f64) -> Result<(), SimError> {
        match &self.paced.0 {
            Some(p) if !same_period(p.clock.period_s(), period_s) => Err(SimError::PacerPeriod {
                pacer_s: p.clock.period_s(),
                period_s,
            }),
            _ => Ok(()),
        }
    }

    /// The next period: on the pacing clock when paced, the plant stepped
    /// through the periods that passed; else one plant period.
    pub(super) fn next_period(&mut self) -> Result<Tick, HalError> {
        let Some(mut p) = self.paced.0.take() else {
            return self.step_period();
        };
        let r = self.paced_period(&mut p);
        self.paced.0 = Some(p);
        r
    }

    fn paced_period(&mut self, p: &mut Paced) -> Result<Tick, HalError> {
        let t = p.clock.wait_next_period()?;
        let due = plant_periods_due(t.index, t.late_s, self.period_s);
        while p.stepped < due {
            self.step_period()?;
            p.stepped += 1;
        }
        Ok(t)
    }
}

/// How many plant periods are due when the loop wakes at tick `index`,
/// `late_s` after its deadline: one past the tick, and through the periods
/// a late wake-up slept through except the one it woke in. The clock gives
/// the next tick that period's index (it counts the periods between as
/// missed), so that tick steps it: every tick steps the plant at least one
/// period, as a real converter samples afresh at every read. Counting the
/// period the loop woke in here as well left the tick after a late wake-up
/// with nothing to step and its LVDT reading identical to the last, which
/// the stuck detector took for a stuck LVDT on a moving leg.
fn plant_periods_due(index: u64, late_s: f64, period_s: f64) -> u64 {
    let slept = if late_s.is_finite() && late_s > 0.0 && period_s > 0.0 {
        (late_s / period_s).floor() as u64
    } else {
        0
    };
    index.saturating_add(slept.max(1))
}

#[cfg(test)]
mod tests {
    use super::*;
    use hal_traits::{FaultKind, ValveCommand, ValveOutputs};

    /// A loop on `RtClock`'s tick rule (1 ms periods, deadline k at k ms):
    /// at each call it sleeps to its deadline, or skips to the last one
    /// passed when the next is already gone; it wakes `stall_ms[i]` late
    /// on call i and works 0.04 ms. Returns, per tick, the plant periods
    /// stepped and the plant's lead over the wall clock in periods.
    fn run(stall_ms: &[f64]) -> Vec<(u64, i64)> {
        let (mut next, mut now, mut stepped) = (0u64, 0.0f64, 0u64);
        let mut out = Vec::new();
        for stall in stall_ms {
            let mut k = next;
            if now > k as f64 + 1.0 {
                k += (now - k as f64).floor() as u64;
            }
            let woke = now.max(k as f64) + stall;
            let due = plant_periods_due(k, (woke - k as f64) * 1e-3, 1e-3);
            let steps = due.saturating_sub(stepped);
            stepped = stepped.max(due);
            out.push((steps, stepped as i64 - (woke.floor() as i64 + 1)));
            next = k + 1;
            now = woke + 0.04;
        }
        out
    }

    #[test]
    fn every_tick_steps_the_plant_and_the_plant_keeps_real_time() {
        // On time; the CI run's 2.66 ms late wake-up; a 500 ms stall.
        for stall in [0.0, 0.3, 1.5, 2.66, 3.2, 500.0] {
            let mut stalls = vec![0.02; 20];
            stalls[8] = stall;
            let ticks = run(&stalls);
            for (i, (steps, lead)) in ticks.iter().enumerate() {
                assert!(*steps >= 1, "stall {stall} ms: tick {i} stepped nothing");
                assert!(
                    (-1..=0).contains(lead),
                    "stall {stall} ms: tick {i} lead {lead}"
                );
            }
            // The stall's periods were stepped before the loop read the
            // plant, on the last command, as a real plant moves.
            assert!(
                ticks[8].0 as f64 >= stall.floor(),
                "stall {stall} ms: {ticks:?}"
            );
        }
    }

    /// A clock that does not sleep: it gives the ticks it was scripted
    /// with, then fails.
    struct Script {
        period_s: f64,
        ticks: Vec<Tick>,
        next: usize,
    }

    impl TimeBase for Script {
        fn period_s(&self) -> f64 {
            self.period_s
        }
        fn wait_next_period(&mut self) -> Result<Tick, HalError> {
            let t = self.ticks.get(self.next).copied();
            self.next += 1;
            t.ok_or(HalError::Clock {
                fault: FaultKind::Timeout,
            })
        }
    }

    fn rig() -> SimRig {
        let configs = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs");
        let mut r = SimRig::from_config_dir(configs, None).unwrap();
        r.start_holding();
        let mut cmd = *r.plant().holding_command_v();
        cmd[0] += 2.0;
        cmd[3] -= 1.0;
        r.write_valves(&ValveCommand::new(cmd).unwrap()).unwrap();
        r
    }

    /// Paced by a clock whose second wake-up is 3.5 periods late, the plant
    /// is stepped through every period that passed (7 for the clock's last
    /// tick, index 6), the ticks returned are the clock's, and the plant
    /// ends where an unpaced twin stepped 7 times ends, its watch too: the
    /// pacing changes when the plant moves, not how.
    #[test]
    fn a_paced_rig_steps_the_plant_through_the_periods_that_passed() {
        let mut r = rig();
        let p = r.period_s();
        let script = |ticks: Vec<Tick>| Script {
            period_s: p,
            ticks,
            next: 0,
        };
        let wrong = Script {
            period_s: 2.0 * p,
            ..script(vec![])
        };
        assert!(matches!(
            r.pace_by(wrong),
            Err(SimError::PacerPeriod { .. })
        ));
        assert!(!r.is_paced());
        let tick = |index, late: f64, missed| Tick {
            index,
            t_s: index as f64 * p,
            late_s: late * p,
            missed,
        };
        let ticks = vec![
            tick(0, 0.0, 0),
            tick(1, 3.5, 0),
            tick(5, 0.1, 3),
            tick(6, 0.0, 0),
        ];
        r.pace_by(script(ticks.clone())).unwrap();
        let mut twin = r.clone();
        assert!(r.is_paced() && !twin.is_paced(), "{twin:?}");
        assert!(r.set_period_s(2.0 * p).is_err());
        let mut steps = Vec::new();
        for expect in &ticks {
            let before = r.tick();
            assert_eq!(r.wait_next_period().unwrap(), *expect);
            steps.push(r.tick() - before);
        }
        assert_eq!(steps, [1, 3, 2, 1]);
        for _ in 0..7 {
            twin.wait_next_period().unwrap();
        }
        assert_eq!(r.plant().legs().lengths_m, twin.plant().legs().lengths_m);
        assert_eq!(r.plant_watch(), twin.plant_watch());
        let [lo, hi] = r.plant_watch().extremes_m();
        assert!(hi - lo > 1e-4, "the legs moved: {lo}..{hi}");
        // The clock failing is the wait failing; the plant does not move.
        assert!(r.wait_next_period().is_err());
        assert_eq!(r.tick(), 7);
        // Only the clock's own type takes it back.
        assert!(r.take_pacer::<hal_traits::Tick>().is_none() && r.is_paced());
        let clock = r.take_pacer::<Script>().unwrap();
        assert_eq!(clock.next, 5);
        assert!(!r.is_paced());
        assert_eq!(r.wait_next_period().unwrap().index, 8);
        // The wall-clock pacing and an external clock replace each other.
        r.pace_real_time();
        r.pace_by(script(vec![])).unwrap();
        assert!(r.is_paced() && r.pacing_report().is_none());
        r.pace_real_time();
        assert!(!r.is_paced() && r.pacing_report().is_some());
    }

    /// The watch counts the plant periods the watchdog's relay held the
    /// spools with the enable on (none after the enable goes off), keeps
    /// the enable of the last period and brackets every leg's length.
    #[test]
    fn the_plant_watch_sees_the_relay_open_and_the_enable() {
        let mut r = rig();
        assert_eq!(*r.plant_watch(), PlantWatch::NEW);
        r.set_watchdog_timeout_s(Some(3.0 * r.period_s()));
        for _ in 0..10 {
            r.wait_next_period().unwrap();
        }
        assert!(!r.valves_live());
        assert_eq!(r.plant_watch().relay_open_periods, 7);
        assert!(r.plant_watch().enabled);
        r.set_valve_enable(false).unwrap();
        r.wait_next_period().unwrap();
        let w = *r.plant_watch();
        assert_eq!((w.relay_open_periods, w.enabled), (7, false));
        for (m, l) in w.leg_m.iter().zip(r.plant().legs().lengths_m) {
            assert!(m[0] <= l && l <= m[1], "{m:?} {l}");
        }
    }
}
