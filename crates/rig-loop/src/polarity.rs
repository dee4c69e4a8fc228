//! The polarity and identity test, run when the valves are first enabled
//! (`run`, `accept`, `calibrate`, `identify`): a small, short valve pulse on
//! each leg in turn, the others null, under the supervisor. The leg that
//! moves must be the one commanded, moving the commanded way (a positive
//! command extends a leg); otherwise the start is refused naming the leg.
//! This catches what no reading at rest can: a sign-flipped LVDT gain or
//! valve, and swapped LVDT or valve channels (the six lengths still agree
//! with a pose, so the supervisor's residual cannot see them).
//!
//! [`PulseTest`] is the procedure as a state machine, one period at a time:
//! it is given the period's leg lengths and answers the valve command to
//! write, until it is done or refuses. The caller reads, supervises, writes
//! and waits (the runner with its estimator, the calibration's mover with
//! its reading), so the test runs under the same checks as the motion that
//! follows.
//!
//! Before each pulse, with the valves null, each leg's own drift: its mean
//! reading over two consecutive windows of [`DRIFT_WINDOW_S`] (after the
//! previous pulse's measurement window, in which the leg just pulsed is
//! still coming to rest), the difference over the time between them (a leg
//! whose load its valve's null leaks away sinks at its own rate, which a
//! pulse on another leg changes; that is not a pulse's doing). Then per
//! leg: a command ramped from 0 V at [`RAMP_V_PER_S`] until the leg's reading,
//! less its drift, has moved by the detection threshold, or another leg's
//! by twice it (at most [`MAX_V`]; no motion by then: refused); then null,
//! and every leg's mean reading over [`MEASURE_S`] (about one period of the
//! platform's oscillation on its oil columns, which the pulse excites)
//! against the mean before the pulse, less each leg's drift over the time
//! between them and less the median of the other legs' remainders (what
//! the platform does as a whole is not the pulse's doing). Each leg's pulse
//! starts from a baseline and drift measured afresh. The leg is not driven back: each ends some
//! tenths of a millimetre out, and the approach is planned from there. The
//! threshold is the larger of [`DETECT_MIN_M`] and [`DETECT_NOISE_SIGMAS`]
//! LVDT noise sigmas (`supervisor.lvdt_noise_rms_mm`). See `docs/rig.md`,
//! "Polarity test", for the figures.

use hal_traits::LEGS;

/// The command ramp, V/s.
pub const RAMP_V_PER_S: f64 = 10.0;
/// The largest pulse command, V.
pub const MAX_V: f64 = 2.0;
/// The smallest detection threshold, m.
pub const DETECT_MIN_M: f64 = 2.0e-4;
/// The detection threshold in LVDT noise sigmas.
pub const DETECT_NOISE_SIGMAS: f64 = 7.0;
/// The detector's ring of recent readings, and the shortest window.
const AVERAGE_PERIODS: u32 = 8;
/// The time a position after a pulse is averaged over, s.
pub const MEASURE_S: f64 = 0.05;
/// Each of the two windows the drift before every pulse is measured
/// over, s: as [`MEASURE_S`], one period of the oil-column oscillation
/// (with 20 ms windows a drawn plant's oscillation just after the enable
/// passed for a drift, and the test refused it).
pub const DRIFT_WINDOW_S: f64 = MEASURE_S;
/// Another leg may move at most this fraction of the commanded one.
const OTHER_LEG_FRACTION: f64 = 0.5;

/// Whether a procedure that moves the platform (`calibrate_on`,
/// `identify_on`) first runs the polarity and identity test.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wiring {
    /// Test it: a rig, or the simulated IIO tree standing in for one.
    Test,
    /// Right by construction: an in-process study plant whose sensor and
    /// valve channels are its own (the sweeps' drawn plants). The test
    /// passes on those, but it is skipped there: with it each calibration
    /// starts where the pulses left the legs, which changes the sweeps'
    /// figures (`docs/rig.md`, "Before any motion").
    ByConstruction,
}

/// Why the test refused the start.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum PolarityError {
    /// No leg moved under a pulse up to the largest command.
    #[error("polarity test: leg {} did not move under its valve pulse (ramped to {max_v:.1} V): valve, supply or LVDT not connected?", leg + 1)]
    NoMotion {
        /// The leg pulsed.
        leg: usize,
        /// The largest command, V.
        max_v: f64,
    },
    /// Another leg moved more than the one pulsed.
    #[error("polarity test: a pulse on leg {}'s valve moved leg {} ({:+.2} mm) and leg {} only {:+.2} mm: valve or LVDT channels of legs {} and {} swapped?", leg + 1, moved + 1, moved_m * 1e3, leg + 1, own_m * 1e3, leg + 1, moved + 1)]
    WrongLeg {
        /// The leg pulsed.
        leg: usize,
        /// The leg that moved most.
        moved: usize,
        /// Its displacement, m.
        moved_m: f64,
        /// The pulsed leg's displacement, m.
        own_m: f64,
    },
    /// The leg pulsed moved, the wrong way.
    #[error("polarity test: leg {} moved {:+.2} mm under a {volts:+.2} V pulse that extends it: LVDT gain sign or valve polarity reversed", leg + 1, moved_m * 1e3)]
    WrongWay {
        /// The leg.
        leg: usize,
        /// Its displacement, m.
        moved_m: f64,
        /// The command when motion was detected, V.
        volts: f64,
    },
}

/// What the test found, per leg: the displacement of the pulse (m) and the
/// command at which it was detected (V).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PulseReport {
    /// Each leg's displacement under its own pulse, m.
    pub moved_m: [f64; LEGS],
    /// The command at which its motion was detected, V.
    pub volts: [f64; LEGS],
    /// Periods the test took.
    pub periods: u64,
}

/// Where the test is in a leg's sequence.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Stage {
    /// Averaging the readings at rest before the first pulse (`n` so far):
    /// the first window, then the second (`second`), which gives the drift.
    Baseline { n: u32, second: bool },
    /// Ramping the command up, `k` periods in.
    Push { k: u32 },
    /// Null, averaging the readings after the pulse (`n` so far).
    Measure { n: u32 },
}

/// The test's answer for a period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Step {
    /// Write this command and wait for the next period.
    Command([f64; LEGS]),
    /// Every leg passed: the valves are null, the motion may start.
    Done(PulseReport),
}

/// The polarity and identity test (see the module doc).
#[derive(Debug, Clone)]
pub struct PulseTest {
    period_s: f64,
    detect_m: f64,
    leg: usize,
    stage: Stage,
    sum: [f64; LEGS],
    base: [f64; LEGS],
    /// The period the base mean is centred on.
    base_at: f64,
    /// Each leg's drift with the valves null, m per period.
    drift: [f64; LEGS],
    recent: [[f64; LEGS]; AVERAGE_PERIODS as usize],
    volts: f64,
    report: PulseReport,
}

impl PulseTest {
    /// A test for a loop of `period_s`, on LVDTs with `lvdt_noise_rms_m` of
    /// noise per reading.
    pub fn new(period_s: f64, lvdt_noise_rms_m: f64) -> Self {
        PulseTest {
            period_s,
            detect_m: DETECT_MIN_M.max(DETECT_NOISE_SIGMAS * lvdt_noise_rms_m),
            leg: 0,
            stage: Stage::Baseline {
                n: 0,
                second: false,
            },
            sum: [0.0; LEGS],
            base: [0.0; LEGS],
            base_at: 0.0,
            drift: [0.0; LEGS],
            recent: [[0.0; LEGS]; AVERAGE_PERIODS as usize],
            volts: 0.0,
            report: PulseReport {
                moved_m: [0.0; LEGS],
                volts: [0.0; LEGS],
                periods: 0,
            },
        }
    }

    /// The detection threshold, m.
    pub fn detect_m(&self) -> f64 {
        self.detect_m
    }

    /// Each leg's drift with the valves null as last measured (before the
    /// pulse under way, or the last one), m/s (zero until the first).
    pub fn drift_m_per_s(&self) -> [f64; LEGS] {
        self.drift.map(|d| d / self.period_s)
    }

    /// Every leg's displacement from the base at `mean`, a mean centred on
    /// period `at`, less its drift since the base.
    fn displacement(&self, mean: &[f64; LEGS], at: f64) -> [f64; LEGS] {
        let dt = at - self.base_at;
        std::array::from_fn(|j| mean[j] - self.base[j] - self.drift[j] * dt)
    }

    /// The centre of the `n` periods up to this one.
    fn centre(&self, n: u32) -> f64 {
        self.report.periods as f64 - 0.5 * f64::from(n.max(1) - 1)
    }

    /// One period: this period's leg lengths in, the command to write out.
    pub fn step(&mut self, legs_m: &[f64; LEGS]) -> Result<Step, PolarityError> {
        self.report.periods += 1;
        let slot = (self.report.periods % u64::from(AVERAGE_PERIODS)) as usize;
        self.recent[slot] = *legs_m;
        let measure = ((MEASURE_S / self.period_s).ceil() as u32).max(AVERAGE_PERIODS);
        let window = ((DRIFT_WINDOW_S / self.period_s).ceil() as u32).max(AVERAGE_PERIODS);
        let mut cmd = [0.0; LEGS];
        match self.stage {
            Stage::Baseline { n, second } => self.stage = self.baseline(legs_m, n, second, window),
            Stage::Push { k } => self.stage = self.push(k, &mut cmd)?,
            Stage::Measure { n } => {
                if let Some(done) = self.measure(legs_m, n, measure)? {
                    return Ok(done);
                }
            }
        }
        Ok(Step::Command(cmd))
    }

    /// A baseline period `n` of `window`: the first window's mean is the
    /// base, the second's gives the drift; then the push.
    fn baseline(&mut self, legs_m: &[f64; LEGS], n: u32, second: bool, window: u32) -> Stage {
        self.add(legs_m, n);
        if n + 1 < window {
            Stage::Baseline { n: n + 1, second }
        } else if !second {
            self.base = self.mean(window);
            self.base_at = self.centre(window);
            Stage::Baseline { n: 0, second: true }
        } else {
            let mean = self.mean(window);
            let at = self.centre(window);
            let dt = at - self.base_at;
            self.drift = std::array::from_fn(|j| (mean[j] - self.base[j]) / dt);
            self.base = mean;
            self.base_at = at;
            Stage::Push { k: 0 }
        }
    }

    /// Push period `k`: the ramp on the leg under test into `cmd` until a
    /// leg moves past the detection threshold (then measure), or refused at
    /// the ramp's end.
    fn push(&mut self, k: u32, cmd: &mut [f64; LEGS]) -> Result<Stage, PolarityError> {
        let i = self.leg;
        let (recent, n) = self.recent_mean();
        let d = relative(i, &self.displacement(&recent, self.centre(n)));
        let moved = (0..LEGS).any(|j| {
            let limit = if j == i { 1.0 } else { 2.0 } * self.detect_m;
            d[j].abs() > limit
        });
        if moved {
            self.report.volts[i] = self.volts;
            Ok(Stage::Measure { n: 0 })
        } else if self.volts >= MAX_V {
            Err(PolarityError::NoMotion {
                leg: i,
                max_v: MAX_V,
            })
        } else {
            self.volts = (RAMP_V_PER_S * f64::from(k + 1) * self.period_s).min(MAX_V);
            cmd[i] = self.volts;
            Ok(Stage::Push { k: k + 1 })
        }
    }

    /// Measure period `n` of `measure`: at the end the displacement judged
    /// and the next leg's baseline begun; the report once every leg is done.
    fn measure(
        &mut self,
        legs_m: &[f64; LEGS],
        n: u32,
        measure: u32,
    ) -> Result<Option<Step>, PolarityError> {
        self.add(legs_m, n);
        if n + 1 < measure {
            self.stage = Stage::Measure { n: n + 1 };
            return Ok(None);
        }
        let i = self.leg;
        let after = self.mean(measure);
        let at = self.centre(measure);
        let d = relative(i, &self.displacement(&after, at));
        self.judge(&d)?;
        self.report.moved_m[i] = d[i];
        // The next leg's drift: over two windows more (in this one the leg
        // just pulsed is still coming to rest).
        self.volts = 0.0;
        self.leg += 1;
        self.stage = Stage::Baseline {
            n: 0,
            second: false,
        };
        Ok((self.leg == LEGS).then_some(Step::Done(self.report)))
    }

    /// Leg `self.leg` moved `d` (every leg's displacement): the right leg,
    /// the right way?
    fn judge(&self, d: &[f64; LEGS]) -> Result<(), PolarityError> {
        let i = self.leg;
        let (moved, moved_m) = (0..LEGS)
            .map(|j| (j, d[j]))
            .fold((i, d[i]), |a, b| if b.1.abs() > a.1.abs() { b } else { a });
        let others = (0..LEGS)
            .filter(|&j| j != i)
            .map(|j| d[j].abs())
            .fold(0.0, f64::max);
        if moved != i || others > OTHER_LEG_FRACTION * d[i].abs() {
            let (moved, moved_m) = if moved == i {
                let j = (0..LEGS)
                    .filter(|&j| j != i)
                    .fold(if i == 0 { 1 } else { 0 }, |a, j| {
                        if d[j].abs() > d[a].abs() { j } else { a }
                    });
                (j, d[j])
            } else {
                (moved, moved_m)
            };
            return Err(PolarityError::WrongLeg {
                leg: i,
                moved,
                moved_m,
                own_m: d[i],
            });
        }
        if d[i] < 0.5 * self.detect_m {
            return Err(PolarityError::WrongWay {
                leg: i,
                moved_m: d[i],
                volts: self.report.volts[i],
            });
        }
        Ok(())
    }

    fn add(&mut self, legs_m: &[f64; LEGS], n: u32) {
        if n == 0 {
            self.sum = [0.0; LEGS];
        }
        for (s, l) in self.sum.iter_mut().zip(legs_m) {
            *s += l;
        }
    }

    fn mean(&self, n: u32) -> [f64; LEGS] {
        self.sum.map(|s| s / f64::from(n))
    }

    /// The mean of the last few readings (the detector's window) and how
    /// many it took.
    fn recent_mean(&self) -> ([f64; LEGS], u32) {
        let n = self.report.periods.min(u64::from(AVERAGE_PERIODS)) as usize;
        let k = n.clamp(1, 3);
        let mut m = [0.0; LEGS];
        for back in 0..k {
            let slot = ((self.report.periods as usize) + AVERAGE_PERIODS as usize - back)
                % AVERAGE_PERIODS as usize;
            for (m, x) in m.iter_mut().zip(&self.recent[slot]) {
                *m += x / k as f64;
            }
        }
        (m, k as u32)
    }
}

/// Displacements `d` relative to the median of those of the legs other than
/// `pulsed`: what the platform does as a whole with the valves null (a slow
/// drift on the valves' null offsets and leakage) is not the pulse's doing.
/// The median, so that one other leg that truly moved (a swapped channel)
/// does not shift it.
fn relative(pulsed: usize, d: &[f64; LEGS]) -> [f64; LEGS] {
    let mut others = [0.0; LEGS - 1];
    let mut n = 0;
    for (j, x) in d.iter().enumerate() {
        if j != pulsed {
            others[n] = *x;
            n += 1;
        }
    }
    others.sort_by(f64::total_cmp);
    let median = others[(LEGS - 1) / 2];
    d.map(|x| x - median)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A toy rig: legs move at `gain` m/s per volt on the channels of
    /// `valve_to_leg`, read through `lvdt_of_leg` with a sign per leg.
    struct Toy {
        legs: [f64; LEGS],
        valve_to_leg: [usize; LEGS],
        lvdt_of: [usize; LEGS],
        sign: [f64; LEGS],
        gain: [f64; LEGS],
        /// Each leg's drift with its valve null, m/s.
        drift: [f64; LEGS],
    }

    impl Toy {
        fn nominal() -> Toy {
            Toy {
                legs: [1.3; LEGS],
                valve_to_leg: [0, 1, 2, 3, 4, 5],
                lvdt_of: [0, 1, 2, 3, 4, 5],
                sign: [1.0; LEGS],
                gain: [0.15; LEGS],
                drift: [0.5e-3; LEGS],
            }
        }
        fn read(&self) -> [f64; LEGS] {
            std::array::from_fn(|i| 1.3 + self.sign[i] * (self.legs[self.lvdt_of[i]] - 1.3))
        }
        fn run(&mut self) -> (Result<PulseReport, PolarityError>, f64) {
            self.run_test().0
        }
        fn run_test(&mut self) -> ((Result<PulseReport, PolarityError>, f64), PulseTest) {
            let mut t = PulseTest::new(0.001, 3e-5);
            let start = self.legs;
            let mut worst = 0.0f64;
            let mut k = 0.0;
            for _ in 0..100_000 {
                let cmd = match t.step(&self.read()) {
                    Ok(Step::Command(c)) => c,
                    Ok(Step::Done(r)) => return ((Ok(r), worst), t),
                    Err(e) => return ((Err(e), worst), t),
                };
                for (ch, u) in cmd.iter().enumerate() {
                    // The leg's drift with its valve null, and the
                    // channel's flow.
                    let leg = self.valve_to_leg[ch];
                    self.legs[leg] += (self.gain[ch] * u + self.drift[leg]) * 0.001;
                }
                // The travel beyond the drift: the test's own.
                k += 1.0;
                for ((l, l0), v) in self.legs.iter().zip(&start).zip(&self.drift) {
                    worst = worst.max((l - l0 - v * k * 1e-3).abs());
                }
            }
            panic!("the test never ended");
        }
    }

    #[test]
    fn a_healthy_rig_passes_moving_each_leg_under_a_millimetre() {
        let mut toy = Toy::nominal();
        let (r, worst) = toy.run();
        let r = r.unwrap();
        assert!(worst < 1e-3, "{worst}");
        for j in 0..LEGS {
            assert!(r.moved_m[j] > 2e-4 && r.moved_m[j] < 1e-3, "{r:?}");
        }
        // A few seconds at most.
        assert!(r.periods < 3000, "{}", r.periods);
    }

    /// Legs that drift each at its own rate with the valves null (a load
    /// that a valve's null leaks away): the drift measured before the
    /// pulses is each leg's, and taken out, the test passes; with it, the
    /// same wiring faults are still named.
    #[test]
    fn legs_drifting_each_its_own_way_pass_and_faults_are_still_named() {
        let drift = [4e-3, -4e-3, 2e-3, -1e-3, 0.0, 3e-3];
        let drifting = || Toy {
            drift,
            ..Toy::nominal()
        };
        let ((r, worst), test) = drifting().run_test();
        let r = r.unwrap();
        for (j, (seen, d)) in test.drift_m_per_s().iter().zip(drift).enumerate() {
            assert!((seen - d).abs() < 2e-4, "{j}");
            assert!(r.moved_m[j] > 2e-4 && r.moved_m[j] < 1e-3, "{r:?}");
        }
        assert!(worst < 1e-3, "{worst}");
        wiring_faults_are_named(drifting);
    }

    /// The three wiring faults on toys from `make`, each named: leg 2's
    /// gain flipped, the LVDTs of legs 1 and 2 swapped, the valves of legs 3
    /// and 5 swapped. Answers the worst excursion of the first two runs and
    /// the third's error.
    fn wiring_faults_are_named(make: impl Fn() -> Toy) -> (f64, f64, PolarityError) {
        let mut toy = make();
        toy.sign[1] = -1.0;
        let (r, worst_flipped) = toy.run();
        assert!(
            matches!(r, Err(PolarityError::WrongWay { leg: 1, .. })),
            "{r:?}"
        );
        let mut toy = make();
        toy.lvdt_of.swap(0, 1);
        let (r, worst_swapped) = toy.run();
        assert!(
            matches!(
                r,
                Err(PolarityError::WrongLeg {
                    leg: 0,
                    moved: 1,
                    ..
                })
            ),
            "{r:?}"
        );
        let mut toy = make();
        toy.valve_to_leg.swap(2, 4);
        let e = toy.run().0.unwrap_err();
        assert!(
            matches!(
                e,
                PolarityError::WrongLeg {
                    leg: 2,
                    moved: 4,
                    ..
                }
            ),
            "{e:?}"
        );
        (worst_flipped, worst_swapped, e)
    }

    #[test]
    fn a_flipped_gain_swapped_lvdts_swapped_valves_and_a_dead_valve_are_named() {
        let (worst_flipped, worst_swapped, e) = wiring_faults_are_named(Toy::nominal);
        assert!(worst_flipped < 1e-3 && worst_swapped < 1e-3);
        assert!(e.to_string().contains("legs 3 and 5 swapped"), "{e}");
        let mut toy = Toy::nominal();
        toy.gain[3] = 0.0;
        let (r, _) = toy.run();
        assert!(
            matches!(r, Err(PolarityError::NoMotion { leg: 3, .. })),
            "{r:?}"
        );
    }
}
