//! Run the bench's open-loop scenario (10 s simulated) a few times and print
//! the wall time per run; under `perf stat -e task-clock` this gives the CPU
//! time on a shared machine.
//! `cargo run --release -p hal-sim --example speed [runs [scheme step_s]]`:
//! `scheme` (`rk4` or `exp-rk4`) and `step_s` replace `integrator.scheme` and
//! `integrator.step_s` of the shipped plant.toml.
//! The final state's fingerprint (its 37 components' bits, folded) shows
//! whether a change to the plant kept its results to the bit.

use std::time::Instant;

use hal_sim::{IntegratorScheme, Plant, PlantConfig, PlantState, SimRig};
use hal_traits::{TimeBase, ValveCommand, ValveOutputs};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let runs: usize = std::env::args()
        .nth(1)
        .map(|a| a.parse())
        .transpose()
        .map_err(|e| format!("runs (first argument): {e}"))?
        .unwrap_or(3);
    let configs = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs");
    let platform = stewart_kin::PlatformConfig::load(format!("{configs}/geometry.toml"))?;
    let hydraulics = hydraulic_model::load_params(format!("{configs}/hydraulics.toml"))?;
    let mut config = PlantConfig::load(format!("{configs}/plant.toml"))?;
    let args: Vec<String> = std::env::args().skip(2).collect();
    match args.as_slice() {
        [] => {}
        [scheme, step] => {
            config.scheme = match scheme.as_str() {
                "rk4" => IntegratorScheme::Rk4,
                "exp-rk4" => IntegratorScheme::ExpRk4,
                other => return Err(format!("scheme {other:?}: rk4 or exp-rk4").into()),
            };
            config.step_s = step.parse().map_err(|e| format!("step_s {step:?}: {e}"))?;
        }
        _ => return Err("usage: speed [runs [scheme step_s]]".into()),
    }
    let home = platform.geometry.home();
    println!("{:?} at {:e} s", config.scheme, config.step_s);
    for _ in 0..runs {
        let t0 = Instant::now();
        let plant = Plant::from_configs_at_rest(&platform, &hydraulics, &config, &home)?;
        let mut rig = SimRig::new(plant, &config)?;
        rig.start_holding();
        let hold = *rig.plant().holding_command_v();
        for k in 0..1000 {
            let t = k as f64 * 0.01;
            let mut u = hold;
            for (i, c) in u.iter_mut().enumerate() {
                *c += 1.5 * (2.0 * std::f64::consts::PI * 0.5 * t + i as f64).sin();
            }
            rig.write_valves(&ValveCommand::new(u)?)?;
            rig.wait_next_period()?;
        }
        println!(
            "10 s simulated in {:.1} ms wall, z = {:.4} m, extra sub-steps {}, state fingerprint {:016x}",
            t0.elapsed().as_secs_f64() * 1e3,
            rig.plant().pose().position_m.z,
            rig.plant().extra_substeps(),
            fingerprint(rig.plant().state())
        );
    }
    Ok(())
}

/// The 37 state components' bit patterns folded into one word (FNV-1a).
fn fingerprint(x: &PlantState) -> u64 {
    x.components()
        .iter()
        .fold(0xcbf2_9ce4_8422_2325u64, |h, c| {
            (h ^ c.to_bits()).wrapping_mul(0x0100_0000_01b3)
        })
}
