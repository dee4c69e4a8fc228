//! Uncontended timing of the per-step computations: the minimum over 2000
//! batches of 100 calls, for a shared machine where criterion's estimates are
//! inflated by other processes. `cargo run --profile bench -p stewart-kin --example kin_min_time`.

use std::hint::black_box;
use std::time::Instant;

use stewart_kin::{FkOptions, PlatformConfig, Pose, Vector6, regressor};

fn min_time<F: FnMut()>(name: &str, mut f: F) {
    let mut best = f64::INFINITY;
    for _ in 0..2000 {
        let t = Instant::now();
        for _ in 0..100 {
            f();
        }
        best = best.min(t.elapsed().as_secs_f64() / 100.0);
    }
    println!("{name:<40} {:>8.1} ns", best * 1e9);
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let cfg = PlatformConfig::from_toml_str(
        include_str!("../../../configs/geometry.toml"),
        "configs/geometry.toml",
    )?;
    let g = cfg.geometry;
    let fk = cfg.forward_kinematics;
    // The same pose and rates as benches/kin.rs.
    let pose = Pose::new(0.08, -0.06, 1.28, 0.07, -0.05, 0.15);
    let q_dot = Vector6::new(0.3, -0.2, 0.4, 0.3, -0.4, 0.5);
    let q_dot_r = Vector6::new(0.25, -0.15, 0.35, 0.2, -0.3, 0.45);
    let q_ddot_r = Vector6::new(1.0, -0.5, 2.0, 1.5, -1.0, 0.8);
    let previous = pose.offset(&(-q_dot * 0.01));
    let legs = g.inverse_kinematics(&pose)?;
    let lengths = legs.lengths_m;
    min_time("ik: lengths + unit vectors, 6 legs", || {
        black_box(g.inverse_kinematics(black_box(&pose)).ok());
    });
    min_time("J L from the IK result", || {
        black_box(black_box(&legs).jacobian_l());
    });
    min_time("ik + J L", || {
        black_box(
            g.inverse_kinematics(black_box(&pose))
                .map(|l| l.jacobian_l())
                .ok(),
        );
    });
    min_time("fk warm (from the pose 10 ms earlier)", || {
        black_box(
            g.forward_kinematics(black_box(&lengths), black_box(&previous), &fk)
                .ok(),
        );
    });
    min_time("fk cold (from home)", || {
        black_box(
            g.forward_kinematics_from_home(black_box(&lengths), &FkOptions::default())
                .ok(),
        );
    });
    min_time("regressor Y (6x10)", || {
        black_box(regressor(
            black_box(&pose),
            &q_dot,
            &q_dot_r,
            &q_ddot_r,
            cfg.gravity_m_s2,
        ));
    });
    let body = cfg.rigid_body();
    let tau = body.gravity_vector(&pose);
    min_time("forward dynamics", || {
        black_box(body.forward_dynamics(black_box(&pose), &q_dot, &tau).ok());
    });
    Ok(())
}
