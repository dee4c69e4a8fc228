//! `afc-rig run`: the supervised loop on the rig, with its per-cycle log.

use std::time::SystemTime;

use afc::Reading;

use super::common::{NOMINAL_SOURCE, Prepared, RunOptions, controller_need, prepare};
use super::cycle_log::{CycleLog, LogMeta};
use super::hw::{HwRig, open_clock, open_io};
use hal_linux::rt::RtReport;
use rig_loop::calibration_check::{RestLengths, check_against_readings, sensing_settings};
use rig_loop::runner::{CycleRecord, Ending, LoopParts, RunPlan, RunReport, Source};
use rig_loop::states::{Configured, Inactive};
use rig_loop::supervisor::{FaultReason, Supervisor};
use std::sync::atomic::{AtomicBool, Ordering};

/// How a run went, for the binary's exit code and message.
#[derive(Debug, Clone)]
pub struct RunOutcome {
    /// The report.
    pub report: RunReport,
    /// Real-time setup.
    pub rt: Option<RtReport>,
    /// Log records written and dropped.
    pub log: (u64, u64),
    /// With `--host`: the link's counters (each by its name), its receive
    /// buffer and the authentic datagrams its mailbox overwrote.
    pub host_link: Option<String>,
    /// Why the log is incomplete, if it is.
    pub log_error: Option<String>,
}

/// The supervisor of a run with `force_source`: the supply-loss residual
/// models the Hall channel (its low-pass undone), so with the pressure force
/// source (`A1 P1 - A2 P2`) it stays off (a supply loss without supply
/// transducers is then found by the following error only).
pub(crate) fn supervisor_for(p: &Prepared, force_source: afc::ForceSource) -> Supervisor {
    let s = Supervisor::new(p.rig.supervisor.clone(), p.rig.realtime.period_s);
    if force_source == afc::ForceSource::Hall {
        s.with_hydraulics(p.setup.hydraulics)
    } else {
        s
    }
}

/// `Configured -> Calibrating -> Inactive`: the calibration (loaded and
/// checked for age) checked against what the legs read now; returns that
/// reading too.
pub(crate) fn calibrated<R: hal_traits::Rig>(
    p: &Prepared,
    rig: R,
) -> anyhow::Result<(Inactive<R>, Reading)> {
    let configured = Configured::new(rig)
        .map_err(|(_, e)| anyhow::anyhow!("making the outputs safe at start: {e}"))?;
    let mut calibrating = configured
        .start_calibration()
        .map_err(|f| anyhow::anyhow!("fault before calibration: {}", f.reason()))?;
    let mut r = Reading::default();
    let read = r.read(
        &mut calibrating.sensors(),
        &sensing_settings(&p.setup.calibration),
    );
    if let Err(e) = read {
        let f = calibrating.trip(FaultReason::Hardware(e));
        anyhow::bail!("fault while checking the calibration: {}", f.reason());
    }
    let rest = RestLengths::of(&p.rig, p.setup.geometry())?;
    if let Err(e) = check_against_readings(&p.rig, &p.setup.calibration, &r, rest.as_ref()) {
        let _ = calibrating.trip(FaultReason::Calibration);
        return Err(anyhow::anyhow!(e).context("the loop refuses to start on this calibration"));
    }
    let inactive = calibrating
        .accept()
        .map_err(|f| anyhow::anyhow!("fault after calibration: {}", f.reason()))?;
    Ok((inactive, r))
}

/// Run the supervised loop on `rig` (already opened) with prepared configs.
pub fn run_on<R: hal_traits::Rig>(
    p: &Prepared,
    opts: &RunOptions,
    rig: R,
    rt: Option<RtReport>,
) -> anyhow::Result<RunOutcome> {
    run_on_observed(p, opts, rig, rt, &mut |_| {})
}

/// [`run_on`], every logged period's record also given to `observe` (on
/// the loop's thread, after the period's valve write: it must not allocate
/// or block; the simulation keeps its rows with it).
pub fn run_on_observed<R: hal_traits::Rig>(
    p: &Prepared,
    opts: &RunOptions,
    rig: R,
    rt: Option<RtReport>,
    observe: &mut dyn FnMut(&CycleRecord),
) -> anyhow::Result<RunOutcome> {
    let error = p
        .setup
        .model_error(Some(opts.model_error_fraction.unwrap_or(0.0)));
    let period = p.rig.realtime.period_s;
    let mut controller = p.setup.controller(opts.controller, period, &error)?;
    let mut estimator = p.setup.estimator(period)?;
    let mut references = References::default();
    let source = references.source(p, period)?;
    // The loop's settings for this controller (its force source: the
    // pressures for one that reads them, whatever controller.toml says).
    let settings = p.setup.loop_settings_for(opts.controller, 0);
    let mut supervisor = supervisor_for(p, settings.force_source);
    // The optional channels, once: a missing transducer is refused here.
    let need = controller_need(&p.setup, opts.controller);
    rig_loop::needs::check(rig.capabilities(), &p.rig, Some(need))?;
    let mut log = start_log(p, opts)?;
    let (inactive, r) = calibrated(p, rig)?;
    // Set when the log's writer stops: the loop then makes its controlled
    // stop (docs/rig.md, "Run log").
    let log_failed = AtomicBool::new(false);
    warm_start(&mut estimator, p, &r);
    let mut parts = LoopParts {
        controller: &mut controller,
        estimator: &mut estimator,
        source,
        calibration: &p.setup.calibration,
        geometry: *p.setup.geometry(),
        supervisor: &mut supervisor,
        force_source: settings.force_source,
        areas_m2: settings.areas_m2,
        stop_request: opts.stop_request,
        log_failed: Some(&log_failed),
    };
    let plan = RunPlan {
        settle_s: opts.settle_s,
        scenario_periods: p.scenario.periods(),
        park_at_end: opts.park_at_end,
        hold_s: 0.0,
    };
    let (_after, report) = rig_loop::runner::run(inactive, &mut parts, &plan, &mut |rec| {
        observe(rec);
        if !log.push(rec) {
            log_failed.store(true, Ordering::Relaxed);
        }
    });
    let (log, log_error) = finish_log(log);
    Ok(RunOutcome {
        report,
        rt,
        log,
        log_error,
        host_link: references.host.as_ref().map(link_summary),
    })
}

/// Where a run's reference lives: the host stream, the shaped trajectory
/// file or the scenario's reference, whichever the run follows.
#[derive(Default)]
struct References {
    host: Option<rig_loop::host::HostStream>,
    file: Option<afc::ShapedSource<motion::Playback>>,
    scenario: Option<afc::ReferenceGenerator>,
}

impl References {
    /// The run's source, made here: the host stream with `--host` (bound,
    /// and announced, before anything else is touched), else the shaped
    /// trajectory file with `--motion`, else the scenario's reference.
    fn source(&mut self, p: &Prepared, period: f64) -> anyhow::Result<Source<'_>> {
        Ok(match (&p.motion, &p.host) {
            (_, Some(plan)) => {
                let stream = self.host.insert(plan.bind(period)?);
                // Before anything else is touched: a host (or a test) waits for it.
                eprintln!("afc-rig: host-link: listening on {}", stream.local_addr());
                Source::Host(stream)
            }
            (Some(plan), None) => {
                let (shaped, q0) = plan.reference(period)?;
                Source::Scripted {
                    reference: self.file.insert(shaped),
                    first_pose: Some(q0),
                }
            }
            (None, None) => {
                let reference = self.scenario.insert(p.setup.reference(&p.scenario)?);
                let q0 = reference.pose_at(0.0).ok().map(|(q, _, _)| q);
                Source::Scripted {
                    reference,
                    first_pose: q0,
                }
            }
        })
    }
}

/// The log writer thread's start: leave real-time scheduling and the loop's
/// CPU `loop_cpu` (the writer is spawned by the real-time thread and would
/// inherit both).
fn demote_log_thread(loop_cpu: Option<usize>) -> impl FnOnce() + Send + 'static {
    move || {
        if let Err(e) = hal_linux::rt::demote_current_thread(loop_cpu) {
            tracing::warn!(%e, "the log writer could not leave real-time scheduling");
        }
    }
}

/// The run's per-cycle log (CSV and/or MCAP, as `opts` asks), its metadata
/// naming the scenario, the controller, the period and the configs.
fn start_log(p: &Prepared, opts: &RunOptions) -> anyhow::Result<CycleLog> {
    let meta = LogMeta {
        scenario: p.scenario.name.clone(),
        controller: opts.controller.name().into(),
        period_s: p.rig.realtime.period_s,
        configs: std::fs::canonicalize(&opts.configs).unwrap_or_else(|_| opts.configs.clone()),
    };
    Ok(CycleLog::start(
        opts.log.as_deref(),
        opts.mcap.as_deref(),
        &meta,
        demote_log_thread(p.rig.realtime.cpu),
    )?)
}

/// Warm starts the estimator at the pose the leg lengths in `r` give (left
/// as it is where forward kinematics finds none).
fn warm_start(estimator: &mut afc::StateEstimator, p: &Prepared, r: &Reading) {
    if let Ok(solution) = estimator.forward_kinematics(
        &stewart_kin::Vector6::from(r.leg_length_m),
        &p.setup.geometry().home(),
    ) {
        estimator.reset(solution.pose);
    }
}

/// The log's end: records written and dropped, or (0, 0) and why it failed.
fn finish_log(log: CycleLog) -> ((u64, u64), Option<String>) {
    match log.finish() {
        Ok(counts) => (counts, None),
        Err(e) => ((0, 0), Some(super::common::source_chain(&e))),
    }
}

/// The host link's end-of-run line: its counters by name, its receive
/// buffer and the authentic datagrams its mailbox overwrote.
fn link_summary(h: &rig_loop::host::HostStream) -> String {
    let (buffer, overwritten) = h.link_figures();
    format!(
        "datagrams {}; receive buffer {} KiB, {overwritten} authentic datagrams overwritten in the mailbox",
        h.counters(),
        buffer / 1024
    )
}

/// `afc-rig run`: open the rig the config names and run.
pub fn run(opts: &RunOptions) -> anyhow::Result<RunOutcome> {
    let p = prepare(opts, SystemTime::now())?;
    // The shipped file is a datasheet guess, dated when it was written: fine
    // for the simulated tree, never for a real rig.
    if p.setup.calibration.source == NOMINAL_SOURCE && p.rig.realtime.lockstep_socket.is_none() {
        anyhow::bail!(
            "{}: this is the nominal calibration shipped with the software (source = \"nominal\"), not a measured one: run `afc-rig calibrate` on this rig first (`afc-rig check` works without it)",
            p.rig.calibration.file.display()
        );
    }
    let io = open_io(&p.rig)?;
    let clock = open_clock(&p.rig)?;
    let rt = hal_linux::rt::apply(&p.rig.realtime)?;
    let rig: HwRig = (io, clock);
    let out = run_on(&p, opts, rig, Some(rt));
    let _ = hal_linux::rt::leave_realtime();
    out
}

/// One line saying how a run ended: completed, an operator stop ("OPERATOR
/// STOP", a stop signal or the arm input opened) or a fault ("FAULT"), the
/// first trip's reason, and every stop executed, in order: a ramp to park
/// with the valves live (for how long, and whether it reached park), a later
/// trip and the hold it made.
pub fn describe_ending(r: &RunReport) -> String {
    use rig_loop::supervisor::StopKind;
    const HOLD: &str = "valves nulled at once, cylinders locked";
    let Ending::Faulted {
        reason,
        trip_period,
        parked,
        ..
    } = r.ending
    else {
        return "completed".into();
    };
    let kind = if reason.is_operator_stop() {
        "OPERATOR STOP"
    } else {
        "FAULT"
    };
    let trips: Vec<_> = r.trips().collect();
    let mut stops = Vec::new();
    for (k, t) in trips.iter().enumerate() {
        let then = if k == 0 {
            String::new()
        } else {
            format!("then at period {}: {}: ", t.period, t.reason)
        };
        let what = match (t.stop, trips.get(k + 1)) {
            (StopKind::Hold, _) => HOLD.to_string(),
            (StopKind::Ramp, Some(next)) => format!(
                "ramp to park with the valves live for {} periods",
                next.period - t.period
            ),
            (StopKind::Ramp, None) if parked => format!(
                "ramp to park, park reached after {} periods",
                r.periods.saturating_sub(t.period)
            ),
            (StopKind::Ramp, None) => format!(
                "ramp to park with the valves live for {} periods, park not reached in time, then {HOLD}",
                r.periods.saturating_sub(t.period)
            ),
        };
        stops.push(format!("{then}{what}"));
    }
    if stops.is_empty() {
        stops.push(HOLD.to_string());
    }
    format!(
        "{kind} at period {trip_period}: {reason} (controlled stop: {})",
        stops.join("; ")
    )
}
