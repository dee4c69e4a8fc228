//! `afc-rig accept`: the motion-system acceptance tests of `cargo xtask
//! accept` (crate `motion-accept`: the same plan, inputs, analysis and
//! report) run on the rig through its supervised runner, the same path as
//! `run --motion FILE`: settle, approach to home, the test input as a motion
//! source through the workspace check and the shaper (`configs/shaping.toml`),
//! park; one runner run per test, from `Inactive` to `Inactive`.
//!
//! A rig has no truth: what is recorded each period is the measured pose (the
//! forward kinematics of the calibrated LVDTs, the estimator's `q_hat`), the
//! measured legs and the shaped reference; accelerations come from
//! differentiating the measured pose twice, then the same conditioning
//! low-pass as the simulation's truth. The sweeps' amplitudes are kept within
//! [`SHAPING_MARGIN`] of the shaping limits, so the shaper passes them through
//! (its share, the shaped reference over the command, is reported too). What
//! this means for the figures: `docs/acceptance.md`, "On a rig".

use std::path::PathBuf;
use std::time::{Instant, SystemTime};

use afc::{ControlError, Reference, ReferenceSample, ShapedSource};
use motion::{MotionError, MotionSample, MotionSource, WorkspaceCheck};
use motion_accept::Trace;
use motion_accept::figures::{self, ControllerReport};
use motion_accept::input::{Envelope, Input};
use motion_accept::plan::Test;
use motion_accept::report::{self, Origin};
use stewart_kin::Vector6;

use super::common::{NOMINAL_SOURCE, Prepared, RunOptions, controller_need, prepare, shaping};
use super::hw::{open_clock, open_io};
use super::run::{calibrated, describe_ending, supervisor_for};
use rig_loop::runner::{After, CycleRecord, Ending, LoopParts, Phase, RunPlan, Source};
use rig_loop::states::Inactive;
use rig_loop::supervisor::Supervisor;

/// The sweeps' dwells keep to this fraction of the shaping limits.
pub const SHAPING_MARGIN: f64 = 0.8;

/// Options of `afc-rig accept`.
#[derive(Debug, Clone)]
pub struct AcceptOptions {
    /// The tests to run, in plan order.
    pub tests: Vec<Test>,
    /// Where `report.md`, `report.json` (and the plots, traces) go.
    pub out: PathBuf,
    /// Skip the Bode plots.
    pub no_plots: bool,
    /// Also write each test's recording as `<out>/<test>.csv`.
    pub traces: bool,
    /// Run the OMCT (`--tests omct`) instead of `tests`.
    pub omct: Option<super::accept_omct::OmctOptions>,
}

/// How the acceptance run went.
#[derive(Debug, Clone)]
pub struct AcceptOutcome {
    /// The figures of the tests that ran.
    pub report: ControllerReport,
    /// The OMCT's verdicts, when it ran.
    pub omct: Vec<motion_accept::verdict::Verdict>,
    /// Tests that could not run or be analysed, with why.
    pub failures: Vec<String>,
    /// The run that stopped on a fault (the tests after it did not run).
    pub fault: Option<String>,
    /// The report's file.
    pub report_md: PathBuf,
}

/// The dwell envelope on a rig: the simulation's, within [`SHAPING_MARGIN`]
/// of `limits` (x, y, z, roll, pitch, yaw).
pub fn rig_envelope(limits: &[motion::AxisLimits; 6]) -> Envelope {
    let l = core::array::from_fn(|k| {
        [
            limits[k].velocity(),
            limits[k].acceleration(),
            limits[k].jerk(),
        ]
    });
    Envelope::SIM.within_shaping(&l, SHAPING_MARGIN)
}

/// A test input as a motion source: home plus the input's offsets.
struct TestSource {
    input: Input,
    home: Vector6,
}

impl MotionSource for TestSource {
    fn sample(&mut self, t_s: f64) -> Result<MotionSample, MotionError> {
        if !t_s.is_finite() {
            return Err(MotionError::NonFinite { t_s, what: "time" });
        }
        let (q, qd, qdd) = self.input.at(t_s);
        Ok(MotionSample {
            pose: self.home + Vector6::from(q),
            velocity: Vector6::from(qd),
            acceleration: Vector6::from(qdd),
        })
    }
}

/// A test input as the controller's reference without the shaper: each
/// period the exact input (the pose and its exact derivatives) checked
/// against the workspace, its legs by inverse kinematics.
struct ExactSource {
    source: TestSource,
    check: WorkspaceCheck,
}

impl Reference for ExactSource {
    fn sample(&mut self, t_s: f64, out: &mut ReferenceSample) -> Result<(), ControlError> {
        let c = self.check.sample(&mut self.source, t_s)?;
        out.q = c.sample.pose;
        out.q_dot = c.sample.velocity;
        out.q_ddot = c.sample.acceleration;
        out.leg_length_m = c.leg_length_m;
        out.leg_rate_mps = c.leg_rate_mps;
        Ok(())
    }
}

/// How a test input reaches the controller.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Shaping {
    /// Through the shaper (`configs/shaping.toml`), the sweeps' amplitudes
    /// within [`SHAPING_MARGIN`] of its limits: every rig run.
    Rig,
    /// The exact input, checked against the workspace each period, the
    /// sweeps at the simulation's envelope (`Envelope::SIM`): the
    /// simulation's acceptance, which measures the platform and its
    /// controller rather than the shaper.
    Exact,
}

/// What one period of a test leaves for the analysis.
#[derive(Debug, Clone, Copy)]
pub struct Sample {
    /// The period's tick ([`hal_traits::Tick::index`]).
    pub tick: u64,
    /// Scenario time, s (from the test input's start).
    pub t_s: f64,
    /// The measured pose (the estimator's, from the LVDTs).
    pub measured: Vector6,
    /// The measured leg lengths, m.
    pub legs_m: [f64; 6],
    /// The reference the controller was given (after the shaper).
    pub reference: Vector6,
    /// The reference's leg lengths, m.
    pub reference_legs_m: Vector6,
}

/// One test's run through the supervised runner ([`run_test_on`]).
#[derive(Debug, Clone)]
pub struct TestRun {
    /// The test's input (before the shaper).
    pub input: Input,
    /// The input's length, s.
    pub duration_s: f64,
    /// How the runner's run went (its ending: completed, or the fault).
    pub report: rig_loop::runner::RunReport,
    /// The periods of the test input, in order.
    pub samples: Vec<Sample>,
}

/// One test on `rig` (opened, at rest) as `afc-rig accept` runs each: the
/// calibration checked against the legs, one runner run (settle, approach
/// to home, the input through the workspace check and, with
/// [`Shaping::Rig`], the shaper with the rig's envelope; park) with a fresh
/// controller and estimator. The simulation's acceptance runs each test so,
/// on its own simulated rig.
pub fn run_test_on<R: hal_traits::Rig>(
    p: &Prepared,
    opts: &RunOptions,
    (test, shaping): (Test, Shaping),
    rig: R,
) -> anyhow::Result<TestRun> {
    let (mut bench, inactive, warm) = Bench::open(p, opts, rig)?;
    let mut t = bench.prepare_test(test, shaping)?;
    let (_after, report, samples) = bench.run_test(inactive, &mut t, &warm);
    Ok(TestRun {
        input: t.input,
        duration_s: t.duration_s,
        report,
        samples,
    })
}

/// Check the whole input against the workspace (every 10 ms), before anything moves.
fn check_input(source: &mut TestSource, check: &WorkspaceCheck, dur_s: f64) -> anyhow::Result<()> {
    let n = (dur_s / 0.01).ceil() as usize;
    for k in 0..=n {
        let t = (k as f64 * 0.01).min(dur_s);
        check.sample(source, t)?;
    }
    Ok(())
}

/// The recording of a test as the analysis's trace (times from the input's start).
fn trace_of(samples: &[Sample], input: &Input, home: &Vector6, period_s: f64) -> Trace {
    let off = |v: &Vector6| -> [f64; 6] { core::array::from_fn(|k| v[k] - home[k]) };
    let mut tr = Trace {
        dt_s: period_s,
        ..Trace::default()
    };
    for s in samples {
        let (q, _, qdd) = input.at(s.t_s);
        tr.t_s.push(s.t_s);
        tr.cmd.push(q);
        tr.cmd_acc.push(qdd);
        tr.shaped.push(off(&s.reference));
        tr.meas.push(off(&s.measured));
        tr.leg_t_s.push(s.t_s);
        tr.leg_err.push(core::array::from_fn(|i| {
            s.legs_m[i] - s.reference_legs_m[i]
        }));
    }
    tr.differentiate_pose();
    tr
}

/// What the tests share on one rig.
pub(super) struct Bench<'a> {
    pub(super) p: &'a Prepared,
    pub(super) opts: &'a RunOptions,
    pub(super) check: WorkspaceCheck,
    pub(super) limits: [motion::AxisLimits; 6],
    envelope: Envelope,
    supervisor: Supervisor,
    pub(super) home: Vector6,
    /// `configs/host.toml`.
    pub(super) host: host_link::HostConfig,
}

/// A reference to run, the controller and estimator to run it with.
pub(super) struct Drive<'r> {
    pub(super) reference: &'r mut dyn Reference,
    pub(super) duration_s: f64,
    pub(super) controller: &'r mut afc::AnyController,
    pub(super) estimator: &'r mut afc::StateEstimator,
    /// The hold at the reference's first pose before its `t = 0`, s
    /// (`rig_loop::runner::RunPlan::hold_s`).
    pub(super) hold_s: f64,
}

/// One test ready to run: its reference, controller and estimator.
struct Prepped {
    test: Test,
    reference: Box<dyn Reference>,
    input: Input,
    duration_s: f64,
    controller: afc::AnyController,
    estimator: afc::StateEstimator,
}

impl<'a> Bench<'a> {
    /// Check the rig and the configs, calibrate the LVDTs' readings and warm
    /// start at the measured pose: the bench, the rig inactive, the pose.
    pub(super) fn open<R: hal_traits::Rig>(
        p: &'a Prepared,
        opts: &'a RunOptions,
        rig: R,
    ) -> anyhow::Result<(Self, Inactive<R>, Vector6)> {
        let (limits, check, host) = shaping(&opts.configs, p.setup.geometry())?;
        rig_loop::needs::check(
            rig.capabilities(),
            &p.rig,
            Some(controller_need(&p.setup, opts.controller)),
        )?;
        let force_source = p.setup.loop_settings_for(opts.controller, 0).force_source;
        let bench = Bench {
            p,
            opts,
            check,
            limits,
            envelope: rig_envelope(&limits),
            supervisor: supervisor_for(p, force_source),
            home: p.setup.geometry().home().to_vector(),
            host,
        };
        let (inactive, r) = calibrated(p, rig)?;
        let warm = afc::StateEstimator::forward_kinematics(
            &p.setup.estimator(p.rig.realtime.period_s)?,
            &Vector6::from(r.leg_length_m),
            &p.setup.geometry().home(),
        )
        .map_or(bench.home, |s| s.pose.to_vector());
        Ok((bench, inactive, warm))
    }

    /// A fresh controller and estimator, as every simulated test has.
    pub(super) fn fresh_loop(&self) -> anyhow::Result<(afc::AnyController, afc::StateEstimator)> {
        let period = self.p.rig.realtime.period_s;
        let error = self
            .p
            .setup
            .model_error(Some(self.opts.model_error_fraction.unwrap_or(0.0)));
        Ok((
            self.p
                .setup
                .controller(self.opts.controller, period, &error)?,
            self.p.setup.estimator(period)?,
        ))
    }

    /// Build `test`'s input (checked whole against the workspace), its
    /// shaper from rest at home, a fresh controller and estimator (as every
    /// simulated test has).
    fn prepare_test(&self, test: Test, shaping: Shaping) -> anyhow::Result<Prepped> {
        let envelope = match shaping {
            Shaping::Rig => self.envelope,
            Shaping::Exact => Envelope::SIM,
        };
        let (input, duration_s) = test.input(&envelope);
        let mut source = TestSource {
            input: input.clone(),
            home: self.home,
        };
        check_input(&mut source, &self.check, duration_s)?;
        let period = self.p.rig.realtime.period_s;
        let reference: Box<dyn Reference> = match shaping {
            Shaping::Rig => Box::new(ShapedSource::new(
                source,
                self.check,
                self.limits,
                period,
                &self.home,
            )?),
            Shaping::Exact => Box::new(ExactSource {
                source,
                check: self.check,
            }),
        };
        let (controller, estimator) = self.fresh_loop()?;
        Ok(Prepped {
            test,
            reference,
            input,
            duration_s,
            controller,
            estimator,
        })
    }

    /// One runner run of a prepared test from `inactive`, the estimator warm
    /// started at `warm`.
    fn run_test<R: hal_traits::Rig>(
        &mut self,
        inactive: Inactive<R>,
        t: &mut Prepped,
        warm: &Vector6,
    ) -> (After<R>, rig_loop::runner::RunReport, Vec<Sample>) {
        let drive = Drive {
            reference: &mut *t.reference,
            duration_s: t.duration_s,
            controller: &mut t.controller,
            estimator: &mut t.estimator,
            hold_s: 0.0,
        };
        self.run_reference(inactive, drive, warm)
    }

    /// One runner run of `d`'s reference from `inactive` (settle, approach
    /// to home, the reference, park), the estimator warm started at `warm`;
    /// the periods of the reference recorded (preallocated: the sink does
    /// not allocate).
    pub(super) fn run_reference<R: hal_traits::Rig>(
        &mut self,
        inactive: Inactive<R>,
        d: Drive<'_>,
        warm: &Vector6,
    ) -> (After<R>, rig_loop::runner::RunReport, Vec<Sample>) {
        let p = self.p;
        let period = p.rig.realtime.period_s;
        let periods = (d.duration_s / period).ceil() as u64 + 2;
        d.estimator.reset(stewart_kin::Pose::from_vector(warm));
        let settings = p.setup.loop_settings_for(self.opts.controller, 0);
        let mut parts = LoopParts {
            controller: d.controller,
            estimator: d.estimator,
            source: Source::Scripted {
                reference: d.reference,
                first_pose: Some(self.home),
            },
            calibration: &p.setup.calibration,
            geometry: *p.setup.geometry(),
            supervisor: &mut self.supervisor,
            force_source: settings.force_source,
            areas_m2: settings.areas_m2,
            stop_request: self.opts.stop_request,
            log_failed: None,
        };
        let plan = RunPlan {
            settle_s: self.opts.settle_s,
            scenario_periods: periods,
            park_at_end: true,
            hold_s: d.hold_s,
        };
        let mut buf: Vec<Sample> = Vec::with_capacity(periods as usize + 16);
        let mut sink = |rec: &CycleRecord| {
            if rec.phase == Phase::Scenario && buf.len() < buf.capacity() {
                buf.push(Sample {
                    tick: rec.reading.tick.index,
                    t_s: rec.t_scenario_s,
                    measured: rec.reading.estimate.q,
                    legs_m: rec.reading.leg_length_m,
                    reference: rec.reference.q,
                    reference_legs_m: rec.reference.leg_length_m,
                });
            }
        };
        let (after, report) = rig_loop::runner::run(inactive, &mut parts, &plan, &mut sink);
        (after, report, buf)
    }
}

/// What the tests met, in order.
#[derive(Default)]
struct Tally {
    failures: Vec<String>,
    fault: Option<String>,
}

/// Run `a.tests` on `rig` (already opened), one runner run each; a run that
/// ends in a fault stops the series. Writes the report either way.
pub fn accept_on<R: hal_traits::Rig>(
    p: &Prepared,
    opts: &RunOptions,
    a: &AcceptOptions,
    rig: R,
) -> anyhow::Result<AcceptOutcome> {
    use anyhow::Context;
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let (mut bench, mut inactive, mut warm) = Bench::open(p, opts, rig)?;
    if let Some(o) = &a.omct {
        return super::accept_omct::omct_on(&mut bench, inactive, warm, a, o);
    }
    let period = p.rig.realtime.period_s;
    let me = opts.model_error_fraction.unwrap_or(0.0);
    let mut rep = ControllerReport::new(opts.controller.name(), period, me);
    let mut tally = Tally::default();
    let t0 = Instant::now();
    for &test in &a.tests {
        let mut t = match bench.prepare_test(test, Shaping::Rig) {
            Ok(t) => t,
            Err(e) => {
                tally.failures.push(format!(
                    "{}: not run: {}",
                    test.name(),
                    super::common::error_chain(&e)
                ));
                continue;
            }
        };
        let (after, run, samples) = bench.run_test(inactive, &mut t, &warm);
        inactive = match (after, run.ending) {
            (After::Inactive(i), Ending::Completed) => i,
            (_, _) => {
                let why = describe_ending(&run);
                tally.fault = Some(format!("{}: the run stopped: {why}", test.name()));
                break;
            }
        };
        warm = Vector6::from(p.rig.supervisor.park_pose);
        analyse(a, &bench.home, period, &t, &samples, &mut rep, &mut tally);
    }
    let wall = t0.elapsed().as_secs_f64();
    write_report(p, a, &rep, &tally, wall)
}

/// Analyse a test's recording into `rep` (a failure into `tally`).
fn analyse(
    a: &AcceptOptions,
    home: &Vector6,
    period_s: f64,
    t: &Prepped,
    samples: &[Sample],
    rep: &mut ControllerReport,
    tally: &mut Tally,
) {
    let tr = trace_of(samples, &t.input, home, period_s);
    if a.traces {
        let path = a.out.join(format!("{}.csv", t.test.name()));
        if let Err(e) = tr.write_csv(&path) {
            tally
                .failures
                .push(format!("{}: trace: {e}", t.test.name()));
        }
    }
    match figures::analyse(t.test, &t.input, &tr) {
        Ok(o) => rep.add(o, t.duration_s),
        Err(e) => tally.failures.push(format!("{}: {e}", t.test.name())),
    }
}

/// The rig report's notes: what the figures are on a rig.
fn notes(p: &Prepared, a: &AcceptOptions) -> Vec<String> {
    let names: Vec<String> = a.tests.iter().map(Test::name).collect();
    vec![
        format!(
            "Tests run: {}. Rig file: {}; controller period {} s.",
            names.join(", "),
            p.rig.path.display(),
            p.rig.realtime.period_s
        ),
        "Measured, not true: the pose is the forward kinematics of the calibrated LVDTs each period; \
         the accelerations are its second differences through the same zero-phase low-pass as the \
         simulation's truth (raw: noise-dominated). There is no accelerometer at the motion reference \
         point, which the Part 60 tests assume. Every input passed through the rig's shaper \
         (configs/shaping.toml): the figures include it; the sweeps' amplitudes are the simulation's \
         kept within 80 % of its limits per axis (docs/acceptance.md, \"On a rig\")."
            .into(),
    ]
}

fn write_report(
    p: &Prepared,
    a: &AcceptOptions,
    rep: &ControllerReport,
    tally: &Tally,
    wall_s: f64,
) -> anyhow::Result<AcceptOutcome> {
    let reports = std::slice::from_ref(rep);
    let plots = if a.no_plots {
        vec![]
    } else {
        report::plots(&a.out, reports)?
    };
    let md = a.out.join("report.md");
    let origin = Origin {
        platform: format!("rig, {}", p.rig.path.display()),
        command: "afc-rig accept".into(),
        time_word: "of test input run on the rig".into(),
        report_hint: md.display().to_string(),
        notes: notes(p, a),
    };
    let mut failures = tally.failures.clone();
    failures.extend(tally.fault.clone());
    report::write(&a.out, &origin, reports, &[], &failures, &plots, wall_s)?;
    report::print_summary(&origin, reports, &[], wall_s);
    Ok(AcceptOutcome {
        report: rep.clone(),
        omct: vec![],
        failures: tally.failures.clone(),
        fault: tally.fault.clone(),
        report_md: md,
    })
}

/// `afc-rig accept`: open the rig the config names and run the tests.
pub fn accept(opts: &RunOptions, a: &AcceptOptions) -> anyhow::Result<AcceptOutcome> {
    let p = prepare(opts, SystemTime::now())?;
    if p.setup.calibration.source == NOMINAL_SOURCE && p.rig.realtime.lockstep_socket.is_none() {
        anyhow::bail!(
            "{}: this is the nominal calibration shipped with the software (source = \"nominal\"), not a measured one: run `afc-rig calibrate` on this rig first",
            p.rig.calibration.file.display()
        );
    }
    let io = open_io(&p.rig)?;
    let clock = open_clock(&p.rig)?;
    let rt = hal_linux::rt::apply(&p.rig.realtime)?;
    for r in &rt.refused {
        eprintln!("afc-rig: WARNING: real-time refused, running anyway (allow_unprivileged): {r}");
    }
    let out = accept_on(&p, opts, a, (io, clock));
    let _ = hal_linux::rt::leave_realtime();
    out
}
