//! Closed loop on a 1-DOF model: a mass with viscous friction and a constant
//! load, `m x_ddot + b x_dot + w = u`, `theta = [m, b, w]`.
//!
//! The plant is integrated with RK4 at 1e-4 s and the controller runs at 0.01 s
//! with the force held between samples (zero-order hold), as on the platform.

use adaptive::{
    AdaptiveGains, AlphaBetaGamma, BoxBounds, LinearInParameters, Projection, Reference,
    RegressorSource, SlotineLi, StateEstimate,
};
use nalgebra::{SMatrix, Vector1, Vector3};

const TRUE_THETA: [f64; 3] = [2.0, 3.0, 2.0 * 9.81];

struct OneDof;

impl LinearInParameters<1, 3> for OneDof {
    type Error = core::convert::Infallible;
    fn regressor(
        &self,
        _q: &Vector1<f64>,
        _q_dot: &Vector1<f64>,
        q_dot_r: &Vector1<f64>,
        q_ddot_r: &Vector1<f64>,
        y: &mut SMatrix<f64, 1, 3>,
    ) -> Result<(), Self::Error> {
        *y = SMatrix::<f64, 1, 3>::new(q_ddot_r[0], q_dot_r[0], 1.0);
        Ok(())
    }
}

fn reference(t: f64) -> Reference<1> {
    use std::f64::consts::PI;
    let (w1, w2) = (2.0 * PI * 0.5, 2.0 * PI * 1.3);
    Reference {
        q: Vector1::new(0.1 * (w1 * t).sin() + 0.05 * (w2 * t).sin()),
        q_dot: Vector1::new(0.1 * w1 * (w1 * t).cos() + 0.05 * w2 * (w2 * t).cos()),
        q_ddot: Vector1::new(-0.1 * w1 * w1 * (w1 * t).sin() - 0.05 * w2 * w2 * (w2 * t).sin()),
    }
}

fn plant_rk4(x: [f64; 2], u: f64, h: f64) -> [f64; 2] {
    let [m, b, w] = TRUE_THETA;
    let f = |s: [f64; 2]| [s[1], (u - b * s[1] - w) / m];
    let k1 = f(x);
    let k2 = f([x[0] + 0.5 * h * k1[0], x[1] + 0.5 * h * k1[1]]);
    let k3 = f([x[0] + 0.5 * h * k2[0], x[1] + 0.5 * h * k2[1]]);
    let k4 = f([x[0] + h * k3[0], x[1] + h * k3[1]]);
    [
        x[0] + h / 6.0 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
        x[1] + h / 6.0 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
    ]
}

fn gains() -> AdaptiveGains<1, 3> {
    AdaptiveGains {
        lambda_per_s: Vector1::new(10.0),
        kd: Vector1::new(40.0),
        gamma: Vector3::new(20.0, 100.0, 300.0),
        adaptation_deadzone: 0.0,
    }
}

fn bounds() -> BoxBounds<3> {
    BoxBounds::new(
        Vector3::new(0.2, 0.0, -50.0),
        Vector3::new(10.0, 20.0, 50.0),
    )
    .unwrap()
}

#[path = "common/noise.rs"]
mod noise;
use noise::Noise;

struct Run {
    /// |e| per control sample.
    err: Vec<f64>,
    theta: Vec<Vector3<f64>>,
}

/// Simulate `seconds`; `sat` clamps |u|; `pause_on_sat` pauses adaptation then;
/// `noise_m` adds position noise and uses the alpha-beta velocity estimate.
fn run(seconds: f64, sat: f64, pause_on_sat: bool, noise_m: f64) -> Run {
    run_with(
        seconds,
        sat,
        pause_on_sat,
        noise_m,
        RegressorSource::Estimated,
        Vector3::new(1.0, 0.0, 0.0),
        reference,
    )
}

/// [`run`] with the regressor source, the initial estimate and the reference.
fn run_with(
    seconds: f64,
    sat: f64,
    pause_on_sat: bool,
    noise_m: f64,
    source: RegressorSource,
    theta0: Vector3<f64>,
    reference: fn(f64) -> Reference<1>,
) -> Run {
    let period = 0.01;
    let proj = bounds();
    let mut ctl = SlotineLi::new(gains(), period, theta0, &proj)
        .unwrap()
        .with_regressor(source);
    let mut filt = AlphaBetaGamma::<1>::new(period, 130.0).unwrap();
    let mut noise = Noise(0x9E37_79B9_7F4A_7C15);
    let mut x = [0.0, 0.0];
    let steps = (seconds / period).round() as usize;
    let mut out = Run {
        err: Vec::with_capacity(steps),
        theta: Vec::with_capacity(steps),
    };
    let mut u_prev_saturated = false;
    for k in 0..steps {
        let t = k as f64 * period;
        let state = if noise_m > 0.0 {
            let z = Vector1::new(x[0] + noise_m * noise.gauss());
            let (p, v) = filt.update(&z);
            StateEstimate { q: p, q_dot: v }
        } else {
            StateEstimate {
                q: Vector1::new(x[0]),
                q_dot: Vector1::new(x[1]),
            }
        };
        let r = reference(t);
        let o = ctl
            .step(&OneDof, &proj, &state, &r, pause_on_sat && u_prev_saturated)
            .unwrap();
        let u = o.tau_d[0].clamp(-sat, sat);
        u_prev_saturated = o.tau_d[0].abs() >= sat;
        out.err.push((x[0] - r.q[0]).abs());
        out.theta.push(*ctl.theta_hat());
        assert!(proj.contains(ctl.theta_hat()), "estimate left its bounds");
        for _ in 0..100 {
            x = plant_rk4(x, u, period / 100.0);
        }
    }
    out
}

fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
}

#[test]
fn error_converges_and_estimate_stays_bounded() {
    let r = run(40.0, f64::INFINITY, false, 0.0);
    let first = rms(&r.err[..200]);
    let last = rms(&r.err[r.err.len() - 500..]);
    println!("1-DOF: tracking error RMS first 2 s {first:.3e} m, last 5 s {last:.3e} m");
    assert!(first > 1e-3, "the initial estimate must matter: {first}");
    assert!(last < first / 20.0, "first {first}, last {last}");
    // Two sines are persistently exciting for three parameters: the estimate
    // converges, not just somewhere bounded. Mass and load converge to the
    // truth. The damping converges to what the *sampled* plant shows: the
    // zero-order hold delays the force by T/2, which looks like a damping
    // deficit of about m (T/2) w^2 (0.1 N s/m at 0.5 Hz, 0.67 N s/m at 1.3 Hz),
    // so b_hat settles between 2.3 and 2.9 instead of 3.0.
    let th = r.theta.last().unwrap();
    println!("1-DOF: theta_hat {:?} vs {:?}", th.as_slice(), TRUE_THETA);
    assert!(
        (th[0] - TRUE_THETA[0]).abs() < 0.05 * TRUE_THETA[0],
        "m {}",
        th[0]
    );
    assert!(
        (th[2] - TRUE_THETA[2]).abs() < 0.05 * TRUE_THETA[2],
        "w {}",
        th[2]
    );
    assert!(th[1] > 2.3 && th[1] < 2.9, "b {}", th[1]);
}

#[test]
fn error_converges_with_noisy_position_and_estimated_velocity() {
    // 30 um RMS position noise (LVDT-like), position and velocity from the
    // alpha-beta-gamma tracker at 130 rad/s (the alpha-beta tracker's velocity
    // lag of ~T (alpha / beta - 1/2) = 15-30 ms costs 5-20x more error here).
    let r = run(30.0, f64::INFINITY, false, 30e-6);
    let first = rms(&r.err[..200]);
    let last = rms(&r.err[r.err.len() - 500..]);
    println!("1-DOF noisy: first 2 s {first:.3e} m, last 5 s {last:.3e} m");
    assert!(last < first / 20.0, "first {first}, last {last}");
    assert!(last < 0.5e-3);
}

#[test]
fn pausing_on_saturation_prevents_wind_up() {
    // A force limit well below what the load and the initial transient need.
    let paused = run(3.0, 25.0, true, 0.0);
    let free = run(3.0, 25.0, false, 0.0);
    let dist = |th: &Vector3<f64>| {
        th.iter()
            .zip(TRUE_THETA)
            .map(|(a, b)| ((a - b) / b).powi(2))
            .sum::<f64>()
            .sqrt()
    };
    let worst_paused = paused.theta.iter().map(dist).fold(0.0, f64::max);
    let worst_free = free.theta.iter().map(dist).fold(0.0, f64::max);
    println!(
        "relative estimate error, worst: paused {worst_paused:.3}, not paused {worst_free:.3}"
    );
    assert!(
        worst_paused < worst_free,
        "paused {worst_paused} vs free {worst_free}"
    );
}

#[test]
fn non_finite_input_is_refused_and_state_kept() {
    let proj = bounds();
    let mut ctl = SlotineLi::new(gains(), 0.01, Vector3::new(1.0, 0.0, 0.0), &proj).unwrap();
    let before = *ctl.theta_hat();
    let state = StateEstimate {
        q: Vector1::new(f64::NAN),
        q_dot: Vector1::new(0.0),
    };
    let e = ctl
        .step(&OneDof, &proj, &state, &reference(0.0), false)
        .unwrap_err();
    assert_eq!(e.to_string(), "q_hat[0] is not finite");
    assert_eq!(*ctl.theta_hat(), before);
}

#[test]
fn desired_regressor_converges_too() {
    let r = run_with(
        30.0,
        f64::INFINITY,
        false,
        0.0,
        RegressorSource::Desired {
            window: f64::INFINITY,
        },
        Vector3::new(1.0, 0.0, 0.0),
        reference,
    );
    let first = rms(&r.err[..300]);
    let last = rms(&r.err[r.err.len() - 300..]);
    println!("desired regressor: |e| RMS first 3 s {first:.2e} m, last 3 s {last:.2e} m");
    assert!(last < 0.2 * first, "first {first}, last {last}");
    let th = r.theta.last().unwrap();
    // The load and the mass are identified from the reference's excitation.
    assert!(
        (th[2] - TRUE_THETA[2]).abs() < 0.1 * TRUE_THETA[2],
        "{th:?}"
    );
    assert!(
        (th[0] - TRUE_THETA[0]).abs() < 0.25 * TRUE_THETA[0],
        "{th:?}"
    );
}

fn hold(_t: f64) -> Reference<1> {
    Reference {
        q: Vector1::new(0.0),
        q_dot: Vector1::new(0.0),
        q_ddot: Vector1::new(0.0),
    }
}

/// Holding still with noisy position: nothing excites the mass, so a sound
/// law leaves its estimate alone. With the regressor at the estimate,
/// `Y_m s = q_ddot_r s` contains `-Lambda e_dot^2`, whose mean is negative
/// whatever the noise, and (15) integrates it: the mass estimate climbs. With
/// the regressor at the reference (`Y_m = q_ddot_d = 0`) it cannot.
#[test]
fn velocity_noise_pumps_the_mass_estimate_only_with_the_estimated_regressor() {
    let theta0 = Vector3::new(TRUE_THETA[0], TRUE_THETA[1], TRUE_THETA[2]);
    let est = run_with(
        60.0,
        f64::INFINITY,
        false,
        2e-4,
        RegressorSource::Estimated,
        theta0,
        hold,
    );
    let des = run_with(
        60.0,
        f64::INFINITY,
        false,
        2e-4,
        RegressorSource::Desired {
            window: f64::INFINITY,
        },
        theta0,
        hold,
    );
    let (m_est, m_des) = (est.theta.last().unwrap()[0], des.theta.last().unwrap()[0]);
    println!(
        "mass estimate after 60 s holding still: estimated regressor {m_est:.3} kg, desired {m_des:.3} kg (true {})",
        TRUE_THETA[0]
    );
    assert!(m_est > 1.3 * TRUE_THETA[0], "{m_est}");
    assert_eq!(m_des, TRUE_THETA[0]);
}

/// Outside its window the desired-regressor law does not adapt: a start 0.3 m
/// away from the reference (window 0.05 m) leaves the estimate untouched until
/// the error is inside the window.
#[test]
fn desired_regressor_adapts_only_inside_its_window() {
    fn far(t: f64) -> Reference<1> {
        let mut r = reference(t);
        r.q[0] += 0.3;
        r
    }
    let theta0 = Vector3::new(1.0, 0.0, 0.0);
    let r = run_with(
        5.0,
        f64::INFINITY,
        false,
        0.0,
        RegressorSource::Desired { window: 0.05 },
        theta0,
        far,
    );
    let first_inside = r.err.iter().position(|e| *e <= 0.05).unwrap();
    assert!(first_inside > 5, "{first_inside}");
    for th in &r.theta[..first_inside] {
        assert_eq!(*th, theta0);
    }
    assert_ne!(*r.theta.last().unwrap(), theta0);
}
