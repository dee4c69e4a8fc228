//! The plant's trajectory against the implementation it was optimised from.
//!
//! The plant step is rewritten for speed from time to time. A rewrite that
//! does the same floating-point operations in the same order must give
//! trajectories equal to the bit. These tests run three scenarios (the
//! shipped plant under open-loop commands, the same plant stalled on its end
//! stops so the stiffness guard splits steps, and a plant without leg parts)
//! and fold every 10 ms sample of the state and of the legs' forces into one
//! word. The expected words were recorded from the plant step before the
//! legs' terms were laid out over lanes (per-leg 3-vectors, the rank-1 mass
//! rows stored per leg). The commands are piecewise linear and the plant uses
//! only IEEE-754 arithmetic and square roots, so the words do not depend on
//! the platform's maths library. A change that alters the arithmetic on
//! purpose must re-derive its accuracy (`docs/plant.md`) and re-record them.
//! The three RK4 words run guarded RK4 at 2e-4 s (the scheme and step they
//! were recorded with); the exponential RK4 at 1e-3 s has its own word,
//! recorded when that scheme was added, and the shipped integrator (guarded
//! RK4 at `integrator.step_s` = 1e-3 s) its own, recorded when the shipped
//! step became 1e-3 s. The stall's and the exponential RK4's
//! words were re-recorded when the guard began to sub-step chambers below the
//! cavitation knee (`hal_sim::CAVITATION_LAMBDA_H`; the stall drains a
//! chamber there): the open-loop runs never go below the knee and kept theirs.

mod common;

use common::{datasheet, home, plant_config, platform};
use hal_sim::{IntegratorScheme, LegMasses, Plant, leg_hydraulics};

/// FNV-1a over bit patterns.
struct Fold(u64);

impl Fold {
    fn new() -> Self {
        Fold(0xcbf2_9ce4_8422_2325)
    }
    fn add(&mut self, v: f64) {
        self.0 = (self.0 ^ v.to_bits()).wrapping_mul(0x0100_0000_01b3);
    }
    fn add_plant(&mut self, plant: &Plant) {
        let x = plant.state();
        x.position_m.iter().for_each(|v| self.add(*v));
        x.orientation.coords.iter().for_each(|v| self.add(*v));
        x.velocity_mps.iter().for_each(|v| self.add(*v));
        x.angular_velocity_rad_s.iter().for_each(|v| self.add(*v));
        for l in &x.legs {
            [l.spool_pos, l.spool_vel, l.p1_pa, l.p2_pa]
                .iter()
                .for_each(|v| self.add(*v));
        }
        for o in &plant.legs().outputs {
            self.add(o.force_n);
        }
    }
}

/// A triangle wave of period 1 s between -1 and 1.
fn triangle(t: f64) -> f64 {
    let f = t - t.floor();
    if f < 0.5 {
        4.0 * f - 1.0
    } else {
        3.0 - 4.0 * f
    }
}

/// The shipped plant with the integrator these words were recorded with:
/// guarded RK4 at 2e-4 s, the guard at 2.5 (set here, not read from
/// configs/plant.toml, whose step is 1e-3 s: the words check the step's
/// arithmetic, which does not depend on the configured step).
fn plant(legs: &LegMasses) -> Plant {
    let mut p = plant_with(legs, IntegratorScheme::Rk4, 2e-4);
    p.set_stiffness_limit(2.5).unwrap();
    p
}

/// The shipped plant by `scheme` at `step_s`, the guard at its default.
fn plant_with(legs: &LegMasses, scheme: IntegratorScheme, step_s: f64) -> Plant {
    let pf = platform();
    let hyd = leg_hydraulics(&datasheet(), &plant_config());
    let g = &pf.geometry;
    let mut p =
        Plant::at_rest(g, pf.gravity_m_s2, &pf.payload, &hyd, legs, step_s, &home()).unwrap();
    p.set_scheme(scheme);
    p
}

/// Runs `plant` for `periods` periods of 10 ms with `command(t, hold)`,
/// folding each period's end state into `fold`.
fn run(
    plant: &mut Plant,
    periods: usize,
    fold: &mut Fold,
    command: impl Fn(f64, &[f64; 6]) -> [f64; 6],
) {
    let hold = *plant.holding_command_v();
    let per_period = hal_sim::substeps(0.01, plant.step_s()).unwrap();
    for k in 0..periods {
        let u = command(k as f64 * 0.01, &hold);
        plant.set_valve_commands_v(&u).unwrap();
        plant.advance_steps(per_period).unwrap();
        fold.add_plant(plant);
    }
}

fn open_loop(t: f64, hold: &[f64; 6]) -> [f64; 6] {
    let mut u = *hold;
    for (i, c) in u.iter_mut().enumerate() {
        *c += 2.0 * triangle(t + i as f64 / 6.0);
    }
    u
}

#[test]
fn open_loop_trajectory_equals_the_reference_to_the_bit() {
    let mut p = plant(&plant_config().legs);
    let mut fold = Fold::new();
    run(&mut p, 200, &mut fold, open_loop);
    assert_eq!(p.extra_substeps(), 0, "smooth run: no sub-steps");
    println!("open loop: {:016x}", fold.0);
    assert_eq!(fold.0, 0x81b1_c0ba_52f4_a34a, "open-loop trajectory moved");
}

#[test]
fn stall_trajectory_with_guard_substeps_equals_the_reference_to_the_bit() {
    let mut p = plant(&plant_config().legs);
    let mut fold = Fold::new();
    // Down into the retracted stops at full command, then away at full command.
    run(&mut p, 150, &mut fold, |_, _| [-10.0; 6]);
    run(&mut p, 30, &mut fold, |_, _| [10.0; 6]);
    assert!(p.extra_substeps() > 0, "the guard must have split steps");
    println!(
        "stall: {:016x}, extra sub-steps {}",
        fold.0,
        p.extra_substeps()
    );
    assert_eq!(fold.0, 0x9106_5f25_f421_8378, "stall trajectory moved");
}

#[test]
fn trajectory_without_leg_parts_equals_the_reference_to_the_bit() {
    let mut p = plant(&LegMasses::NONE);
    let mut fold = Fold::new();
    run(&mut p, 200, &mut fold, open_loop);
    println!("no leg parts: {:016x}", fold.0);
    assert_eq!(fold.0, 0x6ea1_a50a_09ab_7dcb, "trajectory moved");
}

/// Exponential RK4 at 1e-3 s: the open-loop run, then the stall.
#[test]
fn exp_rk4_trajectory_equals_its_reference_to_the_bit() {
    let mut p = plant_with(&plant_config().legs, IntegratorScheme::ExpRk4, 1e-3);
    let mut fold = Fold::new();
    run(&mut p, 200, &mut fold, open_loop);
    run(&mut p, 150, &mut fold, |_, _| [-10.0; 6]);
    run(&mut p, 30, &mut fold, |_, _| [10.0; 6]);
    assert!(p.extra_substeps() > 0, "the guard must have split steps");
    println!(
        "exp-RK4 at 1e-3 s: {:016x}, extra sub-steps {}",
        fold.0,
        p.extra_substeps()
    );
    assert_eq!(fold.0, 0xbc18_f53c_b749_0670, "exp-RK4 trajectory moved");
}

/// The shipped integrator (configs/plant.toml: guarded RK4 at 1e-3 s): the
/// open-loop run, then the stall, where the guard splits steps.
#[test]
fn shipped_integrator_trajectory_equals_its_reference_to_the_bit() {
    let c = plant_config();
    assert_eq!(
        (c.scheme, c.step_s, c.stiffness_limit),
        (IntegratorScheme::Rk4, 1e-3, 2.5),
        "configs/plant.toml's integrator is not the one this word was recorded with"
    );
    let mut p = plant_with(&c.legs, c.scheme, c.step_s);
    p.set_stiffness_limit(c.stiffness_limit).unwrap();
    let mut fold = Fold::new();
    run(&mut p, 200, &mut fold, open_loop);
    assert_eq!(p.extra_substeps(), 0, "smooth run: no sub-steps");
    run(&mut p, 150, &mut fold, |_, _| [-10.0; 6]);
    run(&mut p, 30, &mut fold, |_, _| [10.0; 6]);
    assert!(p.extra_substeps() > 0, "the guard must have split steps");
    println!(
        "shipped RK4 at 1e-3 s: {:016x}, extra sub-steps {}",
        fold.0,
        p.extra_substeps()
    );
    assert_eq!(
        fold.0, 0xf7bf_949c_b287_76c7,
        "shipped-integrator trajectory moved"
    );
}
