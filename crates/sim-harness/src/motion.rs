//! `cargo xtask sim --motion FILE`: the simulated platform driven by a
//! trajectory file, with the same table, CSV and plots as the scenarios; and
//! `--host` (`crate::host`), which it dispatches to. (`--motion` runs on the
//! rig's supervised runner by default, `rig_loop::runner::run_from_reference`
//! with `configs/rig.toml` `[supervisor]`, or on `--driver unsupervised`'s
//! plain loop; what the two share is `crate::common`'s.)
//!
//! Every sample of either source reaches the controller through
//! `afc::ShapedSource`: the workspace check (`configs/host.toml`
//! `motion.workspace_margin_mm`), the jerk-limited shaper
//! (`configs/shaping.toml`, pose limits), the workspace check again. A file
//! is checked whole before anything moves (`motion::TrajectoryFile`).

use std::path::Path;
use std::time::Instant;

use afc::{ControllerKind, Scenario, Setup};
use anyhow::{Context, Result, bail};
use motion::{Playback, TrajectoryFile};
use rayon::prelude::*;

use crate::args::{SimArgs, duration_arg};
use crate::common::{Shaping, kinds, period, plant_at, pseudo_scenario};
use crate::host::Ending;
use crate::report::finish;
use crate::run::{Driver, RunData, run_reference};

/// Entry point of `--motion` and `--host`.
pub fn run(
    args: &SimArgs,
    setup: Setup,
    calibration_note: Option<String>,
    regressor: &str,
) -> Result<()> {
    let mut notes: Vec<String> = calibration_note.into_iter().collect();
    if let Some(path) = &args.motion {
        let (scenario, runs, wall, note) = run_file(args, &setup, path)?;
        notes.push(note);
        return finish(args, &setup, &[scenario], runs, wall, regressor, &notes);
    }
    let (scenario, data, ending, note, setup) = crate::host::run_host(args, setup)?;
    notes.push(note);
    let wall = data.metrics.wall_s;
    let written = finish(
        args,
        &setup,
        &[scenario],
        vec![data],
        wall,
        regressor,
        &notes,
    );
    match (ending, written) {
        (Ending::Faulted(why), written) => {
            if let Err(e) = written {
                eprintln!("error: {e:#}");
            }
            Err(HostFault(why.to_string()).into())
        }
        (_, Err(e)) => Err(e),
        (Ending::Parked, Ok(())) => Ok(()),
        (Ending::Timeout(d), Ok(())) => bail!(
            "the host session did not end within --duration {d} s (the host neither parked nor was lost)"
        ),
    }
}

/// A host session that ended in a supervisor fault (the run's files are
/// written): the command line exits with the rig binary's fault code
/// ([`HostFault::EXIT_CODE`]) on it.
#[derive(Debug)]
pub struct HostFault(pub String);

impl HostFault {
    /// `afc-rig`'s exit code of a fault.
    pub const EXIT_CODE: i32 = 2;
}

impl std::fmt::Display for HostFault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "host session ended in a fault: {}", self.0)
    }
}

impl std::error::Error for HostFault {}

type FileRuns = (Scenario, Vec<RunData>, f64, String);

fn run_file(args: &SimArgs, setup: &Setup, path: &Path) -> Result<FileRuns> {
    let shaping = Shaping::load(&args.configs, setup.geometry())?;
    let file = TrajectoryFile::load(path, &shaping.check, &shaping.limits).with_context(|| {
        format!(
            "trajectory file refused before any motion: {}",
            path.display()
        )
    })?;
    let period = period(args)?;
    let (t0, t1) = file.time_range_s();
    // The file, then 1 s at its last pose (the shaper and the platform settle).
    let duration = duration_arg(args.duration.unwrap_or(t1 - t0 + 1.0))?;
    let stem = path
        .file_stem()
        .map_or("file".into(), |s| s.to_string_lossy().into_owned());
    let scenario = pseudo_scenario(
        format!("motion-{stem}"),
        format!(
            "{} ({} rows, {:.1} s), shaped",
            path.display(),
            file.rows(),
            t1 - t0
        ),
        period,
        duration,
    );
    let model_error = args
        .model_error
        .unwrap_or(setup.settings.model_error.fraction);
    let driver = Driver::parse(args.driver, true, &args.configs)?;
    let start = Instant::now();
    let runs: Vec<(RunData, f64)> = kinds(args, false)?
        .par_iter()
        .map(|&kind| {
            let play = Playback::new(file.clone());
            let job = (kind, model_error);
            file_run(setup, &scenario, &shaping, play, job, &driver)
        })
        .collect::<Result<_>>()?;
    let wall = start.elapsed().as_secs_f64();
    let against: Vec<String> = runs
        .iter()
        .map(|(d, mm)| format!("{} {mm:.2} mm", d.metrics.controller))
        .collect();
    let note = format!(
        "{}: checked whole before motion; played shaped. Position error RMS against the file itself (shaping lag included): {}",
        path.display(),
        against.join(", ")
    );
    Ok((
        scenario,
        runs.into_iter().map(|(d, _)| d).collect(),
        wall,
        note,
    ))
}

/// One controller on the file `play`: its run, and the position error RMS
/// (mm) of the platform against the file itself (shaping lag included).
/// On `driver` (for a run that trips nothing both give the same figures).
fn file_run(
    setup: &Setup,
    scenario: &Scenario,
    shaping: &Shaping,
    mut play: Playback,
    (kind, model_error): (ControllerKind, f64),
    driver: &Driver,
) -> Result<(RunData, f64)> {
    let period = scenario.period_s;
    let q0 = play.file_sample(0.0)?.pose;
    let mut shaped = shaping.shape(play.clone(), period, &q0)?;
    let error = setup.model_error(Some(model_error));
    let sim = plant_at(setup, &q0, period)?;
    let mut data = run_reference(setup, scenario, kind, &error, sim, &mut shaped, driver)?;
    data.metrics.model_error = model_error;
    let mut sq = 0.0;
    for r in &data.rows {
        let q = play.file_sample(r.t_s)?.pose;
        sq += (0..3).map(|k| (r.ext.pose[k] - q[k]).powi(2)).sum::<f64>();
    }
    let rms_mm = (sq / data.rows.len().max(1) as f64).sqrt() * 1e3;
    Ok((data, rms_mm))
}

#[cfg(test)]
mod tests {
    use super::*;
    use motion::MotionSource;
    use stewart_kin::Vector6;

    #[test]
    fn file_playback_holds_the_last_pose_at_rest() {
        let configs = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs");
        let setup = Setup::load(&configs).unwrap();
        let sh = Shaping::load(&configs, setup.geometry()).unwrap();
        let file = TrajectoryFile::load(
            configs.join("motion/ship-seaway.csv"),
            &sh.check,
            &sh.limits,
        )
        .unwrap();
        let (t0, t1) = file.time_range_s();
        let mut p = Playback::new(file);
        let end = p.file_sample(t1 - t0).unwrap();
        let after = MotionSource::sample(&mut p, t1 - t0 + 5.0).unwrap();
        assert_eq!(after.pose, end.pose);
        assert_eq!(after.velocity, Vector6::zeros());
        // Inside: the file's own derivatives.
        let mid = MotionSource::sample(&mut p, 0.5 * (t1 - t0)).unwrap();
        assert_eq!(mid, p.file_sample(0.5 * (t1 - t0)).unwrap());
    }

    /// `--motion`'s default loop, the rig's supervised runner, trips
    /// nothing on the ship-seaway file with the shipped AFC and gives the
    /// plain loop's rows to the bit, and the same error against the file.
    #[test]
    fn a_motion_file_runs_the_same_on_the_supervised_runner_as_on_the_plain_loop() {
        let configs = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs");
        let setup = Setup::load(&configs).unwrap();
        let sh = Shaping::load(&configs, setup.geometry()).unwrap();
        let path = configs.join("motion/ship-seaway.csv");
        let file = TrajectoryFile::load(&path, &sh.check, &sh.limits).unwrap();
        let (t0, t1) = file.time_range_s();
        let scenario = pseudo_scenario("motion-ship".into(), "ship".into(), 0.01, t1 - t0 + 1.0);
        let supervised = Driver::parse(None, true, &configs).unwrap();
        assert_eq!(supervised.kind(), crate::run::DriverKind::Supervised);
        let run = |d: &Driver| {
            let play = Playback::new(file.clone());
            file_run(&setup, &scenario, &sh, play, (ControllerKind::Afc, 0.2), d).unwrap()
        };
        let ((a, ea), (b, eb)) = (run(&Driver::Unsupervised), run(&supervised));
        assert!(
            a.metrics.completed && b.metrics.completed,
            "{:?}",
            b.metrics.error
        );
        assert_eq!(a.rows.len() as u64, scenario.periods());
        crate::run::driver_tests::assert_same_rows(&a, &b);
        assert_eq!(ea.to_bits(), eb.to_bits());
    }
}
