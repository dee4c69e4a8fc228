//! A driver for counting a control period's instructions: `N` periods of one
//! controller on the shipped configs, the same input as the `afc_step`
//! bench (a 0.5 Hz heave sine sampled every 10 ms, its inverse kinematics
//! as the measured legs, 400 N per leg), so that valgrind's callgrind can
//! count them without the load of a shared machine skewing the figure.
//!
//! ```text
//! cargo build --profile bench -p afc --example step_count
//! valgrind --tool=callgrind --toggle-collect=step_count::run \
//!     target/release/examples/step_count afc 1000
//! ```
//!
//! Collection is on only inside `run` (the periods and their input), so the
//! count divided by `N` is one period; `callgrind_annotate` splits it by
//! function. The controller is `afc`, `adaptive`, `pid`, `afc-gain` or
//! `backstepping`. The last line printed is a checksum of the commands (the
//! same build and input give the same one).

use afc::{ControlOutput, Controller, ControllerKind, Estimate, ReferenceSample, Setup};
use anyhow::{Context, bail};
use std::hint::black_box;
use stewart_kin::{Pose, Vector6};

const PERIOD_S: f64 = 0.01;

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let name = args.next().unwrap_or_else(|| "afc".into());
    let kind = ControllerKind::from_name(&name)
        .with_context(|| format!("no controller named {name:?}"))?;
    let n: u64 = match args.next() {
        Some(s) => s.parse().with_context(|| format!("periods: {s:?}"))?,
        None => 1000,
    };
    if n == 0 {
        bail!("at least one period");
    }
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs");
    let setup = Setup::load(dir).context("configs load")?;
    let err = setup.model_error(None);
    let mut ctl = setup.controller(kind, PERIOD_S, &err)?;
    let mut est = setup.estimator(PERIOD_S)?;
    let checksum = run(&setup, kind, &mut ctl, &mut est, n)?;
    println!("{name}: {n} periods, command checksum {checksum:.17e}");
    Ok(())
}

/// `n` periods: the input (one inverse kinematics), the estimator and the
/// controller, as the bench times them. Returns the sum of every command.
#[inline(never)]
fn run(
    setup: &Setup,
    kind: ControllerKind,
    ctl: &mut impl Controller,
    est: &mut afc::StateEstimator,
    n: u64,
) -> anyhow::Result<f64> {
    let geometry = setup.geometry();
    let home = geometry.home();
    let pressures = kind
        .needs_chamber_pressures()
        .then_some([(5.2e6, 4.9e6); 6]);
    let mut e = Estimate::default();
    let mut out = ControlOutput::default();
    let mut sum = 0.0;
    for k in 1..=n {
        let t = (k % 200) as f64 * PERIOD_S;
        let dz = 0.05 * (std::f64::consts::TAU * 0.5 * t).sin();
        let pose = Pose::new(0.0, 0.0, home.position_m.z + dz, 0.0, 0.0, 0.0);
        let legs = geometry.leg_lengths(&pose)?;
        est.update(black_box(&legs), &Vector6::repeat(400.0), pressures, &mut e)?;
        let mut r = ReferenceSample {
            q: pose.to_vector(),
            ..Default::default()
        };
        r.leg_length_m = legs;
        ctl.step(black_box(&e), &r, &mut out)?;
        sum += black_box(&out).command.volts().iter().sum::<f64>();
    }
    Ok(sum)
}
