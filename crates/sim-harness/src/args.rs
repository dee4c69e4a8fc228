//! The options of `cargo xtask sim` ([`SimArgs`]), which every simulated
//! run of this crate takes, and the check of `--duration`.

use std::path::PathBuf;

use clap::Args;
use config_diag::Q;
use config_diag::common::DurationS;

/// Options of `cargo xtask sim`.
#[derive(Args, Debug, Clone)]
pub struct SimArgs {
    /// Scenario name (in configs/scenarios/) or file; repeatable. Default: paper-sine and paper-step.
    #[arg(long = "scenario", value_name = "NAME|FILE")]
    pub scenarios: Vec<String>,
    /// Controller: afc, adaptive, pid, afc-gain, backstepping or all.
    #[arg(long, default_value = "all")]
    pub controller: String,
    /// Control period, s (overrides the scenario's; must be a whole number of plant steps).
    #[arg(long)]
    pub period: Option<f64>,
    /// Model error fraction (overrides the scenario and controller.toml).
    #[arg(long)]
    pub model_error: Option<f64>,
    /// Output directory (default target/sim/).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Config directory.
    #[arg(long, default_value = "configs")]
    pub configs: PathBuf,
    /// Print the summary as JSON on standard output, nothing else there.
    #[arg(long)]
    pub json: bool,
    /// Skip the plots (faster).
    #[arg(long)]
    pub no_plots: bool,
    /// Where the adaptive law evaluates its regressor (overrides
    /// `[adaptive] regressor` of controller.toml): `estimated` (the paper's
    /// (14)) or `desired` (Sadegh-Horowitz, no noise-driven parameter drift).
    #[arg(long, value_name = "estimated|desired")]
    pub regressor: Option<String>,
    /// Estimate each leg's valve flow gain online in afc and adaptive (the
    /// variant of `[actuator.flow_gain_adaptation]`, with its settings from
    /// controller.toml, or memory 2 s, 0.01 m/s, bounds [0.5, 2] if absent).
    #[arg(long)]
    pub flow_gain_adaptation: bool,
    /// Simulated duration, s (overrides the scenario's; e.g. 600 or 3600
    /// for the long runs of docs/results.md). With --host: the wall time
    /// after which the runner makes an operator stop (default 600 s).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Do not write the per-run timeseries.csv (long runs: about 2.5 MB per
    /// simulated minute and controller).
    #[arg(long)]
    pub no_timeseries: bool,
    /// Also write each run as `run.mcap` beside its CSV (the same records on
    /// typed JSON-schema channels: open it in Foxglove, File > Open local
    /// file; uncompressed, about 1.5 times the CSV's size).
    #[arg(long)]
    pub mcap: bool,
    /// Controller config to use instead of `<configs>/controller.toml` (e.g.
    /// the users' setting, `configs/tuned/controller.toml`).
    #[arg(long, value_name = "FILE")]
    pub controller_config: Option<PathBuf>,
    /// Calibration file to use instead of `<configs>/calibration.toml` (e.g.
    /// `configs/tuned/calibration.toml`, with the identified valves).
    #[arg(long, value_name = "FILE")]
    pub calibration: Option<PathBuf>,
    /// Play a trajectory file (e.g. configs/motion/ship-seaway.csv) instead of
    /// scenarios: the whole file checked first, then every sample through the
    /// workspace check and the shaper (configs/shaping.toml).
    #[arg(long, value_name = "FILE", conflicts_with_all = ["scenarios", "host"])]
    pub motion: Option<PathBuf>,
    /// Play the controller side of the host protocol (docs/host-protocol.md)
    /// on ADDR (default: configs/host.toml `udp.bind`) with one controller
    /// (default afc), in real time, through the rig's supervised runner
    /// (configs/rig.toml `[supervisor]`), until the host parks (exit 0) or a
    /// fault ends the run (exit 2) or --duration (default 600 s) passes
    /// (exit 1).
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "", conflicts_with = "scenarios")]
    pub host: Option<String>,
    /// With --host: arm the platform locally from the start (the simulator's
    /// stand-in for the rig's arm input). Without it the host's engage is
    /// refused and reported in the status (`not_armed`).
    #[arg(long, requires = "host")]
    pub arm: bool,
    /// With --host: the pre-shared key file instead of configs/host.toml
    /// `auth.key_file` (32 raw bytes, mode 600).
    #[arg(
        long,
        value_name = "FILE",
        requires = "host",
        conflicts_with = "unauthenticated"
    )]
    pub key: Option<PathBuf>,
    /// With --host: the unauthenticated development mode (no key; loopback
    /// only) instead of configs/host.toml `[auth]`.
    #[arg(long, requires = "host")]
    pub unauthenticated: bool,
    /// The loop the runs go through: `supervised` (the rig's runner with
    /// configs/rig.toml `[supervisor]`: a limit breached trips as on the
    /// rig, and the run counts as stopped) or `unsupervised` (the plain
    /// loop, the paper comparison's driver). Default: unsupervised for the
    /// scenarios (the paper's raw 0.5 m step trips the following-error
    /// limit at once), supervised for --motion.
    #[arg(long, value_enum, conflicts_with_all = ["host", "cueing"])]
    pub driver: Option<crate::run::DriverKind>,
    /// Shape the scenarios' references (jerk-limited, configs/shaping.toml)
    /// instead of running the paper's raw references.
    #[arg(long)]
    pub shape: bool,
    /// Calibrate the LVDTs first: run the procedure of `afc-rig calibrate`
    /// (rig.toml `[calibration]`) on the simulated plant, references from its
    /// true leg lengths, and compare the controllers on the calibration it
    /// gives instead of calibration.toml's.
    #[arg(long)]
    pub calibrate: bool,
    /// Cue a vehicle recording (CSV of specific force and body rates, e.g.
    /// `configs/cueing/car-braking-lane-change.csv`) through the classical
    /// washout (`configs/washout.toml`), the workspace check and the shaper,
    /// and compare what the platform delivers at the pilot's head.
    #[arg(
        long,
        value_name = "FILE",
        conflicts_with_all = ["scenarios", "motion", "host", "shape", "json", "mcap"]
    )]
    pub cueing: Option<PathBuf>,
    /// With --cueing: the washout parameters instead of
    /// `<configs>/washout.toml` (e.g. `configs/washout/car.toml`).
    #[arg(long, value_name = "FILE", requires = "cueing")]
    pub washout: Option<PathBuf>,
}

/// `--duration` checked as every config's duration is (finite, positive,
/// plausible), s.
pub fn duration_arg(d: f64) -> anyhow::Result<f64> {
    Ok(Q::<DurationS>::new(d)
        .map_err(|e| anyhow::anyhow!("--duration: {e}"))?
        .get())
}
