//! `cargo xtask`: the project's tasks, one module per task.
//!
//! The alias in `.cargo/config.toml` runs this binary in the release profile, so
//! simulations and numerics never run in a debug build.

mod accept;
mod fuzzy;
mod sim;
#[cfg(test)]
mod sim_logs_test;
mod sweep;
mod tune;

use anyhow::Result;
use clap::{Parser, Subcommand};

mod deploy;
mod kin;
mod plot;

/// The project's tasks.
#[derive(Parser)]
#[command(name = "cargo xtask", version, about)]
struct Cli {
    #[command(subcommand)]
    task: Task,
}

#[derive(Subcommand)]
enum Task {
    /// Run the paper's controller comparison in simulation.
    Sim(sim::SimArgs),
    /// Monte Carlo sweep of the comparison over the plant's uncertainty (`merge` combines shards).
    Sweep(sweep::SweepArgs),
    /// Tune the controllers as users would: valve identification, gains, the PID grid.
    Tune(tune::TuneArgs),
    /// Kinematics of the platform: ik, fk, jacobian, workspace.
    Kin(kin::KinArgs),
    /// Fuzzy systems: evaluate, export (FLL, .fis), draw control surfaces.
    Fuzzy(fuzzy::FuzzyArgs),
    /// Motion-system acceptance tests (sim): frequency response, turn-around, leg balance, repeatability, delay.
    Accept(accept::AcceptArgs),
    /// Draw an `afc-rig` per-cycle log with the simulation's plots.
    Plot(plot::PlotArgs),
    /// Build the rig archive (binary, configs, systemd unit, install script); `--host` installs it.
    Deploy(deploy::DeployArgs),
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    let done = match cli.task {
        Task::Sim(args) => sim::run(args),
        Task::Sweep(args) => sweep::run(args),
        Task::Tune(args) => tune::run(args),
        Task::Kin(args) => kin::run(args),
        Task::Fuzzy(args) => fuzzy::run(args),
        Task::Plot(args) => plot::run(args),
        Task::Accept(args) => accept::run(args),
        Task::Deploy(args) => deploy::run(args),
    };
    // A host session's fault exits as the rig binary's does.
    if let Some(f) = done
        .as_ref()
        .err()
        .and_then(|e| e.downcast_ref::<sim_harness::motion::HostFault>())
    {
        eprintln!("{f}");
        std::process::exit(sim_harness::motion::HostFault::EXIT_CODE)
    }
    done
}
