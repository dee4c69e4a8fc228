//! The unsupervised closed loop `cargo xtask sim --cueing` runs on: the
//! controller driven here through [`afc::control_loop::ControlLoop`]'s
//! `sense` / `act` on hal-sim's [`SimRig`] (without the rig's supervisor and
//! lifecycle), the plant's truth sampled at 1 kHz between control periods.
//! `cargo xtask accept` runs through the rig's supervised runner instead
//! (`crate::rig`).

use afc::control_loop::ControlLoop;
use afc::{Controller, ControllerKind, ReferenceSample, Setup};
use anyhow::{Context, Result, anyhow, bail};
use hal_sim::SimRig;
use hal_traits::{TimeBase, ValveCommand, ValveOutputs};
use motion_accept::Trace;
use stewart_kin::{Pose, Vector6};

use crate::rig::TRUTH_DT_S;

fn a6(v: &Vector6) -> [f64; 6] {
    core::array::from_fn(|k| v[k])
}

/// A commanded motion as offsets from home (m, rad) with their derivatives.
pub trait Command {
    /// The reference for the controller at a control period's `t_s`
    /// (called once per period, in order).
    fn control(&mut self, t_s: f64) -> Result<([f64; 6], [f64; 6], [f64; 6])>;
    /// What to log as commanded (offset, acceleration) at a truth sample.
    fn logged(&self, t_s: f64) -> ([f64; 6], [f64; 6]);
    /// The reference after shaping, as an offset from home, when the command
    /// goes through a shaper (logged beside the command).
    fn shaped(&self) -> Option<[f64; 6]> {
        None
    }
}

/// Run `input` for `duration_s` with controller `kind` at `period_s` on the
/// simulated plant of `setup`, resting at home.
pub fn simulate<C: Command + ?Sized>(
    setup: &Setup,
    kind: ControllerKind,
    period_s: f64,
    model_error: f64,
    input: &mut C,
    duration_s: f64,
) -> Result<Trace> {
    let every = (period_s / TRUTH_DT_S).round() as u64;
    if every < 1 || (every as f64 * TRUTH_DT_S - period_s).abs() > 1e-12 {
        bail!(
            "--period {period_s}: must be a whole number of {TRUTH_DT_S} s (the truth's sampling)"
        );
    }
    let geometry = *setup.geometry();
    let home = geometry.home().to_vector();
    let error = setup.model_error(Some(model_error));
    let mut rig = SimRig::from_config_dir(&setup.dir, None)
        .with_context(|| format!("building the simulated plant from {}", setup.dir.display()))?;
    rig.set_period_s(TRUTH_DT_S)
        .context("the truth's sampling period")?;
    let mut controller = setup.controller(kind, period_s, &error)?;
    let mut estimator = setup.estimator(period_s)?;
    let ticks = (duration_s / TRUTH_DT_S).ceil() as u64;
    let settings = setup.loop_settings_for(kind, ticks / every);
    let mut tr = Trace {
        dt_s: TRUTH_DT_S,
        ..Trace::default()
    };
    for v in [&mut tr.cmd, &mut tr.cmd_acc, &mut tr.meas] {
        v.reserve(ticks as usize);
    }
    rig.write_valves(&ValveCommand::NULL)?;
    rig.set_valve_enable(true)?;
    controller.reset();
    let mut cycle = ControlLoop::new();
    let mut sample = ReferenceSample::default();
    let result = (|| -> Result<()> {
        for tick in 0..ticks {
            let t = tick as f64 * TRUTH_DT_S;
            if tick % every == 0 {
                let period = tick / every;
                cycle.sense(&mut rig, &settings, &mut estimator, period, t)?;
                commanded(&geometry, input.control(t)?, &mut sample)
                    .map_err(|e| anyhow!("t = {t:.3} s: the commanded pose: {e}"))?;
                cycle.act(&mut rig, &mut controller, &sample, period, t)?;
                let l = rig.plant().legs().lengths_m;
                tr.leg_t_s.push(period as f64 * period_s);
                tr.leg_err
                    .push(core::array::from_fn(|i| l[i] - sample.leg_length_m[i]));
            }
            record(&mut tr, t, rig.plant(), &home, &*input);
            rig.wait_next_period()
                .map_err(|e| anyhow!("t = {t:.3} s: the simulated plant: {e}"))?;
        }
        Ok(())
    })();
    let _ = rig.write_valves(&ValveCommand::NULL);
    let _ = rig.set_valve_enable(false);
    result.with_context(|| format!("{} at {period_s} s", kind.name()))?;
    Ok(tr)
}

/// The reference sample for the offsets from home `(q, q_dot, q_ddot)`:
/// the pose, its rates, and the legs by inverse kinematics.
fn commanded(
    geometry: &stewart_kin::Geometry,
    (q, qd, qdd): ([f64; 6], [f64; 6], [f64; 6]),
    sample: &mut ReferenceSample,
) -> Result<(), stewart_kin::KinError> {
    sample.q = geometry.home().to_vector() + Vector6::from(q);
    sample.q_dot = Vector6::from(qd);
    sample.q_ddot = Vector6::from(qdd);
    let legs = geometry.inverse_kinematics(&Pose::from_vector(&sample.q))?;
    sample.leg_length_m = legs.lengths_m;
    sample.leg_rate_mps = legs.jacobian_l() * sample.q_dot;
    Ok(())
}

/// One truth sample at `t` into `tr`: the command `input` logs (and its
/// shaped pose if any), the plant's pose from `home`, its linear
/// acceleration, angular rate and angular acceleration.
fn record<C: Command + ?Sized>(
    tr: &mut Trace,
    t: f64,
    p: &hal_sim::Plant,
    home: &Vector6,
    input: &C,
) {
    let pose = p.pose().to_vector() - home;
    let a = p.twist_rate();
    let w = p.state().angular_velocity_rad_s;
    let (q, qdd) = input.logged(t);
    tr.t_s.push(t);
    tr.cmd.push(q);
    tr.cmd_acc.push(qdd);
    if let Some(sh) = input.shaped() {
        tr.shaped.push(sh);
    }
    tr.meas.push(a6(&pose));
    tr.acc.push([a[0], a[1], a[2]]);
    tr.omega.push([w[0], w[1], w[2]]);
    tr.omega_dot.push([a[3], a[4], a[5]]);
}
