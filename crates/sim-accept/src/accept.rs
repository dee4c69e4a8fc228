//! `cargo xtask accept`: the motion-system acceptance tests (14 CFR Part 60
//! Appendix A tests 3.a-3.f in spirit; ICAO 9625's frequency-domain test;
//! AGARD-AR-144) on the simulated platform, for afc, adaptive and pid:
//! frequency response per degree of freedom by sine dwells, turn-around bump,
//! leg balance, repeatability and transport delay. One report,
//! `target/accept/report.md` with Bode plots and `report.json`; a summary
//! table on standard output; a non-zero exit if a test could not run or a
//! criterion failed.
//!
//! Every test runs as `afc-rig accept` runs it on a rig
//! ([`afc_rig::app::accept::run_test_on`]): one run of the rig's supervised
//! runner, with the lifecycle and the supervisor of `configs/rig.toml`
//! `[supervisor]` (a limit breached here trips as on the rig, and the test
//! could not run, with the rig's fault text), settling, the approach to
//! home, the test input, and the park; each on a fresh hal-sim [`hal_sim::SimRig`]
//! at rest at home. The transport delay's step goes through the rig's
//! shaper (`configs/shaping.toml`: the delay includes it); the other tests
//! take the exact input ([`Shaping::Exact`], checked against the workspace
//! each period) at the simulation's envelope, so that they measure the
//! platform and its controller, not the shaper's lag. The figures
//! come from the plant's truth, which the simulated rig records at 1 kHz
//! ([`hal_sim::SimRig::record_motion`], a finer time base than the controller's, as
//! an accelerometer would sample), not from the LVDTs. The runs go in
//! parallel (rayon). The plan, its inputs, the analysis and the report are
//! crate `motion-accept`'s; definitions and results: `docs/acceptance.md`.

use std::time::Instant;

use afc::{ControllerKind, Setup};
use afc_rig::app::accept::{Shaping, run_test_on};
use afc_rig::app::common::Prepared;
use anyhow::{Context, Result, anyhow, bail};
use motion_accept::figures::{self, ControllerReport, Mode};
use motion_accept::input::{Envelope, Input};
use motion_accept::plan::{AXES, Test, plan};
use motion_accept::report::{self, Origin};
use rayon::prelude::*;
use rig_loop::runner::Ending;
use stewart_kin::Vector6;

use crate::rig::{
    AcceptArgs, SIM_NOTE, Trace, horizon_s, kinds, load_setup, prepared, recording_plant,
    run_options, stopped, truth_trace,
};

/// A test and what came of it.
type JobResult = (ControllerKind, Test, Result<(figures::Outcome, f64)>);

/// One test through the rig's supervised runner on a fresh simulated rig:
/// its trace from the plant's truth, its input and length.
fn supervised(
    p: &Prepared,
    kind: ControllerKind,
    a: &AcceptArgs,
    me: f64,
    test: Test,
) -> Result<(Trace, Input, f64)> {
    let (_, dur) = test.input(&Envelope::SIM);
    let mut sim = recording_plant(p, a.period, horizon_s(p, dur))?;
    // The delay's step through the shaper (the delay includes it, as on a
    // rig); the other tests' exact input (they measure the platform).
    let shaping = if test == Test::Step {
        Shaping::Rig
    } else {
        Shaping::Exact
    };
    let run = run_test_on(
        p,
        &run_options(&a.configs, kind, me),
        (test, shaping),
        &mut sim,
    )?;
    if !matches!(run.report.ending, Ending::Completed) {
        return Err(stopped(&run.report, &sim));
    }
    let home = p.setup.geometry().home().to_vector();
    let mut tr = truth_trace(
        &sim,
        &run.samples,
        (run.duration_s, Some(&run.input)),
        &home,
    )?;
    if shaping == Shaping::Exact {
        tr.shaped.clear();
    }
    Ok((tr, run.input, run.duration_s))
}

/// Run one test: through the supervised runner, write its trace if asked,
/// analyse it.
fn run_job(
    p: &Prepared,
    kind: ControllerKind,
    a: &AcceptArgs,
    me: f64,
    test: Test,
) -> Result<(figures::Outcome, f64)> {
    let (tr, input, dur) = supervised(p, kind, a, me, test)?;
    if a.traces {
        let dir = a.out.join(kind.name());
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        tr.write_csv(&dir.join(format!("{}.csv", test.name())))?;
    }
    Ok((figures::analyse(test, &input, &tr)?, dur))
}

/// Entry point.
pub fn run(args: AcceptArgs) -> Result<()> {
    let setup = load_setup(&args)?;
    let me = args
        .model_error
        .unwrap_or(setup.settings.model_error.fraction);
    let kinds = kinds(&args.controller)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let omct = args.tests.as_deref().map(str::trim) == Some("omct");
    if !omct && (args.omct_tests.is_some() || args.omct_freqs.is_some()) {
        bail!("--omct-tests and --omct-freqs go with --tests omct");
    }
    let p = prepared(setup, &args.configs, args.period)?;
    if omct {
        return crate::omct::run(&p, &args, &kinds, me);
    }
    let tests = match args.tests.as_deref() {
        None => plan(),
        Some(list) => motion_accept::plan::select(list).context("--tests")?,
    };
    let jobs: Vec<(ControllerKind, Test)> = kinds
        .iter()
        .flat_map(|&k| tests.iter().map(move |&j| (k, j)))
        .collect();
    let t0 = Instant::now();
    let results: Vec<JobResult> = jobs
        .par_iter()
        .map(|&(k, j)| (k, j, run_job(&p, k, &args, me, j)))
        .collect();
    let wall = t0.elapsed().as_secs_f64();
    let (reports, failures) = gather(&kinds, &args, me, results)?;
    let plant = hal_sim::PlantConfig::load(args.configs.join("plant.toml"))?;
    let modes = platform_modes(&p.setup, plant.legs.rod_mass_kg)?;
    let plots = if args.no_plots {
        vec![]
    } else {
        report::plots(&args.out, &reports)?
    };
    let origin = Origin {
        notes: vec![SIM_NOTE.into()],
        report_hint: args.out.join("report.md").display().to_string(),
        ..Origin::simulation()
    };
    report::write(
        &args.out, &origin, &reports, &modes, &failures, &plots, wall,
    )?;
    report::print_summary(&origin, &reports, &modes, wall);
    if !failures.is_empty() {
        for f in &failures {
            eprintln!("accept: test did not run: {f}");
        }
        bail!("{} acceptance test(s) could not run", failures.len());
    }
    check_verdicts(&reports, &args)
}

/// Each controller's report of the jobs that ran, and a line for each job
/// that could not run.
fn gather(
    kinds: &[ControllerKind],
    args: &AcceptArgs,
    me: f64,
    results: Vec<JobResult>,
) -> Result<(Vec<ControllerReport>, Vec<String>)> {
    let mut failures = Vec::new();
    let mut reports: Vec<ControllerReport> = kinds
        .iter()
        .map(|k| ControllerReport::new(k.name(), args.period, me))
        .collect();
    for (k, j, r) in results {
        let rep = reports
            .iter_mut()
            .find(|r| r.controller == k.name())
            .ok_or_else(|| anyhow!("no report for {}", k.name()))?;
        match r {
            Err(e) => failures.push(format!("{} {j:?}: {e:#}", k.name())),
            Ok((o, dur)) => rep.add(o, dur),
        }
    }
    Ok((reports, failures))
}

/// An error naming every test that failed its criterion, if any did.
fn check_verdicts(reports: &[ControllerReport], args: &AcceptArgs) -> Result<()> {
    let failed: Vec<String> = reports
        .iter()
        .flat_map(|r| {
            r.verdicts()
                .into_iter()
                .filter(|v| !v.pass)
                .map(|v| format!("{} {}", r.controller, v.test))
        })
        .collect();
    if !failed.is_empty() {
        bail!(
            "{} acceptance test(s) failed their criterion: {} (report: {})",
            failed.len(),
            failed.join(", "),
            args.out.join("report.md").display()
        );
    }
    Ok(())
}

/// The undamped modes of the platform at home on the legs' hydraulic
/// stiffness `k = beta (A1^2 / V1 + A2^2 / V2)` (Merritt; docs/design.md section 6):
/// `K = (J L)^T diag(k) (J L)` against the rigid body's `D(q)` plus the
/// rods' masses moving with the platform joints along the legs
/// (`m_rod J^T J`; the barrels' swing is left out). Valves closed: the
/// stiffness the controller has to live with.
pub fn platform_modes(setup: &Setup, rod_mass_kg: f64) -> Result<Vec<Mode>> {
    let g = setup.geometry();
    let home = g.home();
    let legs = g.inverse_kinematics(&home)?;
    let jl = legs.jacobian_l();
    let h = &setup.hydraulics;
    let c = &h.cylinder;
    let min = g.stroke().min_length_m;
    let mut kd = Vector6::zeros();
    for i in 0..6 {
        let s = legs.lengths_m[i] - min;
        let v1 = c.cap_dead_volume_m3 + c.cap_area_m2 * s;
        let v2 = c.rod_dead_volume_m3 + c.annulus_area_m2 * (c.stroke_m - s);
        kd[i] =
            h.oil.bulk_modulus_pa * (c.cap_area_m2.powi(2) / v1 + c.annulus_area_m2.powi(2) / v2);
    }
    let k = jl.transpose() * nalgebra::Matrix6::from_diagonal(&kd) * jl;
    let body = stewart_kin::RigidBody::new(setup.platform.payload, setup.platform.gravity_m_s2);
    let m = body.mass_matrix(&home) + jl.transpose() * jl * rod_mass_kg;
    let chol = m
        .cholesky()
        .ok_or_else(|| anyhow!("the platform's mass matrix is not positive definite"))?;
    let l_inv = chol
        .l()
        .try_inverse()
        .ok_or_else(|| anyhow!("the platform's mass matrix is singular"))?;
    let a = l_inv * k * l_inv.transpose();
    let eig = nalgebra::SymmetricEigen::new((a + a.transpose()) * 0.5);
    let mut modes: Vec<Mode> = (0..6)
        .map(|j| {
            let shape = l_inv.transpose() * eig.eigenvectors.column(j);
            let dom = (0..6)
                .max_by(|&p, &q| shape[p].abs().total_cmp(&shape[q].abs()))
                .unwrap_or(0);
            Mode {
                f_hz: eig.eigenvalues[j].max(0.0).sqrt() / std::f64::consts::TAU,
                dominant_axis: AXES[dom],
            }
        })
        .collect();
    modes.sort_by(|a, b| a.f_hz.total_cmp(&b.f_hz));
    Ok(modes)
}
