//! `afc-rig`: the control loop on a rig PC.
//!
//! ```text
//! afc-rig run        [--configs DIR] [--rig FILE] [--scenario NAME | --motion FILE | --host [ADDR]] [--controller afc|adaptive|pid|backstepping] [--log FILE] [--mcap FILE]
//! afc-rig accept     [--configs DIR] [--rig FILE] [--controller NAME] [--tests LIST] [--out DIR]
//! afc-rig check      [--configs DIR] [--rig FILE] [--duration-s 2]
//! afc-rig calibrate  [--configs DIR] [--rig FILE] [--out FILE]
//! afc-rig --dry-run  [--configs DIR] [--rig FILE] [--duration-s 60]
//! afc-rig serve-sim  --tree DIR [--configs DIR] [--scenario NAME] [--inject KIND:ARG@T_S]...
//! afc-rig safe       [--configs DIR] [--rig FILE]
//! ```
//!
//! Exit codes: 0 done, 1 refused to start (config, calibration, hardware),
//! 2 the platform was stopped before it was done: a fault (the reason is
//! printed after "FAULT"; a lost host in `run --host` is one) or an operator
//! stop (printed after "OPERATOR STOP": `SIGTERM`, `SIGINT` or `SIGHUP`, or
//! in `run --host` the rig's arm input, `rig.toml` `gpio.arm`, opened while
//! engaged), both the controlled stop: ramp to park (a lost host's and a
//! disarm's after a hold), then exit 2. A run log that cannot be written is
//! a fault too (the controlled stop, exit 2; the run report is printed).

use std::path::PathBuf;
use std::process::ExitCode;

use afc_rig::app::{self, common::RunOptions};
use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use rig_loop::runner::Ending;

#[derive(Parser)]
#[command(
    name = "afc-rig",
    version,
    about = "Run the adaptive fuzzy controller on a hydraulic Stewart platform rig"
)]
struct Cli {
    /// Run the loop against the simulated plant in real time and print the
    /// wake-up latency histogram (like cyclictest).
    #[arg(long)]
    dry_run: bool,
    /// Dry run length, s.
    #[arg(long, default_value_t = 60.0)]
    duration_s: f64,
    #[command(flatten)]
    common: Common,
    #[command(subcommand)]
    cmd: Option<Cmd>,
}

#[derive(clap::Args, Clone)]
struct Common {
    /// Config directory.
    #[arg(long, global = true, default_value = "configs")]
    configs: PathBuf,
    /// The rig file (default: CONFIGS/rig.toml).
    #[arg(long, global = true)]
    rig: Option<PathBuf>,
    /// Scenario name (in CONFIGS/scenarios/) or file.
    #[arg(long, global = true, default_value = "paper-sine-1ms")]
    scenario: String,
    /// Controller: afc, adaptive, pid, afc-gain or backstepping (which reads the
    /// chamber pressures: a rig with `[chamber_pressure]`).
    #[arg(long, global = true, default_value = "afc")]
    controller: String,
    /// Give the controller's nominal model this deliberate error (fraction,
    /// e.g. 0.2 for the simulation studies' 20 %); default none: a rig runs
    /// on the datasheet values.
    #[arg(long, global = true, value_name = "FRACTION")]
    model_error: Option<f64>,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run a scenario on the rig, supervised.
    Run(RunArgs),
    /// The motion-system acceptance tests of `cargo xtask accept` on the rig
    /// (docs/acceptance.md): each test one supervised run (settle, approach
    /// to home, the shaped test input, park); report.md and report.json in
    /// --out. Exit 1 if a test could not run, 2 if a run stopped on a fault,
    /// 3 if every test ran and one fails its criterion.
    Accept {
        /// Comma-separated tests: sweeps, sweep-AXIS (x y z roll pitch yaw),
        /// turnaround, balance, repeatability, delay (default: all), or omct
        /// (the objective motion cueing test of the whole cueing chain, run
        /// alone; report omct.md and omct.json).
        #[arg(long, default_value = "sweeps,turnaround,repeatability,delay")]
        tests: String,
        /// With --tests omct: the OMCT tests, comma-separated numbers 1-10
        /// (default all).
        #[arg(long, value_name = "LIST")]
        omct_tests: Option<String>,
        /// With --tests omct: the OMCT frequencies, rad/s, comma-separated,
        /// each one of the OMCT's twelve (default all).
        #[arg(long, value_name = "LIST")]
        omct_freqs: Option<String>,
        /// Output directory.
        #[arg(long, default_value = "accept")]
        out: PathBuf,
        /// Skip the Bode plots.
        #[arg(long)]
        no_plots: bool,
        /// Also write each test's recording (per period) as `<out>/<test>.csv`
        /// (with --tests omct: `<out>/omct-<channel>-<w>.csv` per run).
        #[arg(long)]
        traces: bool,
        /// Inactive settling before each test's activation, s.
        #[arg(long, default_value_t = 0.5)]
        settle_s: f64,
    },
    /// Read every channel with the valves off (Inactive) and report; nothing moves.
    Check {
        /// How long, s.
        #[arg(long, default_value_t = 2.0)]
        duration_s: f64,
    },
    /// Calibrate the LVDTs (y = a x + b per leg) and write the calibration file.
    Calibrate {
        /// Where to write (default: the file rig.toml names).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Identify every leg's valve flow gain (both directions), null offset
    /// and deadband from short voltage steps at mid-stroke, under the
    /// supervisor, and write them into the calibration file's `[valve]`
    /// section (needs calibrated LVDTs: run `calibrate` first).
    Identify {
        /// Where to write (default: the file rig.toml names).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Null every valve and switch the valve enable off, then exit (what the
    /// systemd unit runs after the service stops, however it stopped).
    Safe,
    /// Serve the simulated plant as a fake IIO sysfs tree (hardware in the loop).
    ServeSim(ServeSimArgs),
}

// The flags of `run` (the subcommand's help is its variant's doc).
#[derive(clap::Args)]
struct RunArgs {
    /// Per-cycle log (CSV; `cargo xtask plot LOG` draws it).
    #[arg(long)]
    log: Option<PathBuf>,
    /// The same per-cycle log as MCAP (Foxglove: File > Open local file).
    #[arg(long, value_name = "FILE")]
    mcap: Option<PathBuf>,
    /// Hold where the platform is at the end instead of ramping to park
    /// (not with --host: the host's park ends that run).
    #[arg(long, conflicts_with = "host")]
    hold_at_end: bool,
    /// Inactive settling before the valves are enabled, s.
    #[arg(long, default_value_t = 0.5)]
    settle_s: f64,
    /// Override the scenario's duration, s (not with --host: the host's
    /// park ends that run).
    #[arg(long, conflicts_with = "host")]
    duration_s: Option<f64>,
    /// Play this trajectory file (e.g. configs/motion/ship-seaway.csv)
    /// instead of the scenario: checked whole before anything moves, then
    /// shaped (configs/shaping.toml) like every reference on the rig
    /// should be (docs/motion.md).
    #[arg(long, value_name = "FILE", conflicts_with = "host")]
    motion: Option<PathBuf>,
    /// Follow a host stream instead of the scenario (docs/host-protocol.md):
    /// listen on ADDR (default: CONFIGS/host.toml `udp.bind`), wait for the
    /// host's engage, follow it shaped; the run ends parked on the host's
    /// park (exit 0) or in a fault (a lost host: exit 2).
    #[arg(long, value_name = "ADDR")]
    host: Option<Option<std::net::SocketAddr>>,
    /// With --host on a rig without an arm input (rig.toml gpio.arm: the
    /// simulated tree, development): the local arm, given by the operator
    /// who starts the run (without it the host's engage is refused and
    /// reported to the host). Refused when rig.toml has gpio.arm: that
    /// input alone arms the platform (docs/host-protocol.md).
    #[arg(long, requires = "host")]
    arm: bool,
}

// The flags of `serve-sim` (the subcommand's help is its variant's doc).
#[derive(clap::Args)]
struct ServeSimArgs {
    /// The tree's directory (created); `DIR/rig.toml` is the config to run against it.
    #[arg(long)]
    tree: PathBuf,
    /// Start the plant at this scenario's first pose.
    #[arg(long)]
    start_at_scenario: bool,
    /// Inject a fault: `lvdt-stuck:LEG@T`, `lvdt-nan:LEG@T`, `lvdt-noise:LEG@T` (the LVDT's noise five times the plant's), `dac-error:LEG@T`, `supply-lost:LEG@T`, `valve-stuck:LEG@T` (the valve's drive stuck at +3 V; leg 1..6, T in s); `clock-stall:MS@T` (one wake-up MS ms late), `clock-jitter:MS@T` (from T on, every wake-up up to MS ms late).
    #[arg(long)]
    inject: Vec<String>,
    /// Stop serving after this long (simulated), s.
    #[arg(long, default_value_t = 600.0)]
    max_s: f64,
    /// Only write the tree and its rig.toml, then exit.
    #[arg(long)]
    prepare_only: bool,
}

fn options(c: &Common) -> Result<RunOptions> {
    let controller = afc::ControllerKind::from_name(&c.controller).with_context(|| {
        format!(
            "--controller {}: expected afc, adaptive or pid",
            c.controller
        )
    })?;
    let rig = c.rig.clone().unwrap_or_else(|| c.configs.join("rig.toml"));
    Ok(RunOptions {
        model_error_fraction: c.model_error,
        ..RunOptions::new(c.configs.clone(), rig, c.scenario.clone(), controller)
    })
}

fn main() -> ExitCode {
    match real_main() {
        Ok(code) => code,
        Err(e) => {
            eprintln!("afc-rig: {}", app::common::error_chain(&e));
            ExitCode::from(1)
        }
    }
}

fn report_run(out: &app::run::RunOutcome) -> ExitCode {
    if let Some(rt) = &out.rt {
        for a in &rt.applied {
            eprintln!("afc-rig: real-time: {a}");
        }
        for r in &rt.refused {
            eprintln!(
                "afc-rig: WARNING: real-time refused, running anyway (allow_unprivileged): {r}"
            );
        }
    }
    let r = &out.report;
    println!(
        "afc-rig: {} after {} periods ({} missed, worst wake-up {:.1} us late); log: {} records, {} dropped",
        app::run::describe_ending(r),
        r.periods,
        r.missed_periods,
        r.max_late_s * 1e6,
        out.log.0,
        out.log.1
    );
    if let Some(link) = &out.host_link {
        println!("afc-rig: host-link: {link}");
    }
    if let Some(e) = &out.log_error {
        println!("afc-rig: the run log is incomplete: {e}");
    }
    match (r.ending, &out.log_error) {
        (Ending::Completed, None) => ExitCode::SUCCESS,
        _ => ExitCode::from(2),
    }
}

fn report_accept(out: &app::accept::AcceptOutcome) -> ExitCode {
    for f in &out.failures {
        eprintln!("afc-rig accept: test did not run: {f}");
    }
    if let Some(f) = &out.fault {
        eprintln!("afc-rig accept: {f}; the tests after it did not run");
        return ExitCode::from(2);
    }
    if !out.failures.is_empty() {
        return ExitCode::from(1);
    }
    println!("afc-rig accept: report: {}", out.report_md.display());
    let failed: Vec<String> = out
        .report
        .verdicts()
        .iter()
        .chain(&out.omct)
        .filter(|v| !v.pass)
        .map(|v| v.test.to_string())
        .collect();
    if failed.is_empty() {
        return ExitCode::SUCCESS;
    }
    eprintln!(
        "afc-rig accept: {} test(s) failed their criterion: {}",
        failed.len(),
        failed.join(", ")
    );
    ExitCode::from(3)
}

/// `afc-rig accept`'s OMCT selection: `Some` when `--tests` is `omct`
/// (alone), with the tests and frequencies `--omct-tests` and
/// `--omct-freqs` name; those two are refused without it.
fn accept_omct(
    tests: &str,
    omct_tests: Option<&str>,
    omct_freqs: Option<&str>,
) -> Result<Option<app::accept_omct::OmctOptions>> {
    use motion_accept::omct;
    let names: Vec<&str> = tests.split(',').map(str::trim).collect();
    if !names.contains(&"omct") {
        if omct_tests.is_some() || omct_freqs.is_some() {
            anyhow::bail!("--omct-tests and --omct-freqs go with --tests omct");
        }
        return Ok(None);
    }
    if names.len() > 1 {
        anyhow::bail!("--tests {tests}: omct runs alone (run the other tests separately)");
    }
    Ok(Some(app::accept_omct::OmctOptions {
        tests: match omct_tests {
            Some(l) => omct::select_tests(l).context("--omct-tests")?,
            None => omct::TESTS.to_vec(),
        },
        freqs: match omct_freqs {
            Some(l) => omct::select_freqs(l).context("--omct-freqs")?,
            None => omct::FREQ_RAD_S.to_vec(),
        },
        traces: None,
    }))
}

fn real_main() -> Result<ExitCode> {
    let cli = Cli::parse();
    // Messages go through a non-blocking writer: the real-time thread hands
    // them to a logging thread and never waits on the terminal or journal.
    let (writer, _guard) = tracing_appender::non_blocking(std::io::stderr());
    tracing_subscriber::fmt()
        .with_writer(writer)
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_env("AFC_RIG_LOG")
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .init();
    let mut opts = options(&cli.common)?;
    if !matches!(cli.cmd, Some(Cmd::ServeSim(_))) {
        opts.stop_request = Some(app::common::install_stop_signals()?);
    }
    if cli.dry_run {
        let d = app::dry_run::dry_run(&opts, cli.duration_s)?;
        let code = report_run(&d.outcome);
        print!("{}", app::dry_run::latency_report(&d));
        return Ok(code);
    }
    dispatch(cli.cmd, opts)
}

impl RunArgs {
    /// Puts the run's flags into the common options `opts`.
    fn apply(self, opts: &mut RunOptions) {
        opts.arm = self.arm;
        opts.log = self.log;
        opts.mcap = self.mcap;
        opts.motion = self.motion;
        opts.host = self.host;
        opts.park_at_end = !self.hold_at_end;
        opts.settle_s = self.settle_s;
        opts.duration_s = self.duration_s;
    }
}

impl ServeSimArgs {
    /// Serves the simulated tree (its injections parsed first) until its
    /// end, then says how many periods it served and where its trace is.
    fn serve(&self, opts: &RunOptions) -> Result<()> {
        let inj = self
            .inject
            .iter()
            .map(|s| app::serve_sim::parse_injection(s))
            .collect::<Result<Vec<_>>>()?;
        let n = app::serve_sim::serve_sim(
            opts,
            &self.tree,
            self.start_at_scenario,
            &inj,
            self.max_s,
            self.prepare_only,
        )?;
        eprintln!(
            "afc-rig serve-sim: served {n} periods; trace in {}",
            self.tree.join("truth.csv").display()
        );
        Ok(())
    }
}

/// Run the subcommand `cmd` with the common options `opts`; its exit code.
fn dispatch(cmd: Option<Cmd>, mut opts: RunOptions) -> Result<ExitCode> {
    match cmd {
        None => anyhow::bail!(
            "nothing to do: give a command (run, calibrate, serve-sim) or --dry-run; see --help"
        ),
        Some(Cmd::Run(a)) => {
            a.apply(&mut opts);
            let out = app::run::run(&opts)?;
            Ok(report_run(&out))
        }
        Some(Cmd::Accept {
            tests,
            omct_tests,
            omct_freqs,
            out,
            no_plots,
            traces,
            settle_s,
        }) => {
            opts.settle_s = settle_s;
            let mut omct = accept_omct(&tests, omct_tests.as_deref(), omct_freqs.as_deref())?;
            if let Some(o) = omct.as_mut().filter(|_| traces) {
                o.traces = Some(out.clone());
            }
            let a = app::accept::AcceptOptions {
                tests: match omct {
                    Some(_) => vec![],
                    None => motion_accept::plan::select(&tests).context("--tests")?,
                },
                out,
                no_plots,
                traces,
                omct,
            };
            Ok(report_accept(&app::accept::accept(&opts, &a)?))
        }
        Some(Cmd::Safe) => {
            println!("{}", app::safe::make_outputs_safe(&opts)?);
            Ok(ExitCode::SUCCESS)
        }
        Some(Cmd::Check { duration_s }) => {
            print!("{}", app::check::check(&opts, duration_s)?);
            Ok(ExitCode::SUCCESS)
        }
        Some(Cmd::Calibrate { out }) => {
            let rep = app::calibrate::run(&opts, out.as_deref())?;
            println!("{rep}");
            Ok(ExitCode::SUCCESS)
        }
        Some(Cmd::Identify { out }) => {
            let rep = app::identify::run(&opts, out.as_deref())?;
            println!("{rep}");
            Ok(ExitCode::SUCCESS)
        }
        Some(Cmd::ServeSim(a)) => {
            a.serve(&opts)?;
            Ok(ExitCode::SUCCESS)
        }
    }
}
