//! What every subcommand shares: the options, the configs loaded and checked
//! before the rig is touched (`prepare`), the calibration's age and
//! plausibility checks, and the operator stop signals.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::time::SystemTime;

use afc::{ControllerKind, Scenario, Setup};
use stewart_kin::Pose;

use rig_config::RigConfig;

/// `source` of the calibration file shipped with the software.
pub const NOMINAL_SOURCE: &str = "nominal";

/// Options of `afc-rig run`.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Config directory (geometry, hydraulics, controller, fuzzy tuner, scenarios).
    pub configs: PathBuf,
    /// The rig file.
    pub rig: PathBuf,
    /// Scenario name or file.
    pub scenario: String,
    /// Controller.
    pub controller: ControllerKind,
    /// Per-cycle log file (CSV).
    pub log: Option<PathBuf>,
    /// Per-cycle log file (MCAP).
    pub mcap: Option<PathBuf>,
    /// Ramp to park at the end.
    pub park_at_end: bool,
    /// Inactive settling before activation, s.
    pub settle_s: f64,
    /// Scenario duration override, s.
    pub duration_s: Option<f64>,
    /// Set from a signal handler: make an operator stop.
    pub stop_request: Option<&'static AtomicBool>,
    /// Deliberate model error in the controller's nominal model (the
    /// simulation studies' "20 %"), as a fraction. `None`: none, the
    /// datasheet as it is, which is what a rig runs; `controller.toml`'s
    /// `[model_error]` and a scenario's fraction are not applied to a rig.
    pub model_error_fraction: Option<f64>,
    /// Play this trajectory file (shaped) instead of the scenario.
    pub motion: Option<PathBuf>,
    /// Follow a host stream instead of the scenario: `Some(None)` listens
    /// on `configs/host.toml` `udp.bind`, `Some(Some(addr))` on `addr`.
    pub host: Option<Option<std::net::SocketAddr>>,
    /// The local arm of a host stream (`--arm`) on a rig without an arm
    /// input (`rig.toml` `gpio.arm`; with one, `--arm` is refused): without
    /// it the host's engage is refused.
    pub arm: bool,
}

impl RunOptions {
    /// A plain run of `scenario` with `controller`: no logs, parked at the
    /// end after a 0.5 s settle, the scenario's own duration, no stop
    /// request, no model error, no motion file or host stream, no local arm.
    pub fn new(
        configs: PathBuf,
        rig: PathBuf,
        scenario: String,
        controller: ControllerKind,
    ) -> Self {
        RunOptions {
            configs,
            rig,
            scenario,
            controller,
            log: None,
            mcap: None,
            park_at_end: true,
            settle_s: 0.5,
            duration_s: None,
            stop_request: None,
            model_error_fraction: None,
            motion: None,
            host: None,
            arm: false,
        }
    }
}

/// The pose shaping limits (`configs/shaping.toml` `[pose.*]`) and the host
/// config (`configs/host.toml`, whose `motion.workspace_margin_mm` is every
/// motion source's workspace margin) of `configs`.
pub(crate) fn shaping(
    configs: &Path,
    geometry: &stewart_kin::Geometry,
) -> anyhow::Result<(
    [motion::AxisLimits; 6],
    motion::WorkspaceCheck,
    host_link::HostConfig,
)> {
    use anyhow::Context;
    let shaping = configs.join("shaping.toml");
    let limits = motion::ShapingConfig::load(&shaping)
        .with_context(|| format!("loading the shaping limits {}", shaping.display()))?
        .pose;
    let path = configs.join("host.toml");
    let host = host_link::HostConfig::load(&path)
        .with_context(|| format!("loading {}", path.display()))?;
    let check = motion::WorkspaceCheck::new(*geometry, host.workspace_margin_m);
    Ok((limits, check, host))
}

/// The deceleration the shaper can command a leg, m/s^2: the largest of the
/// shaping file's leg limit (`[legs] acceleration_m_per_s2`) and its
/// translational pose limits (`[pose.x]`, `[pose.y]`, `[pose.z]`
/// `acceleration_m_per_s2`; a translation along a leg's axis is that leg's
/// acceleration).
pub fn shaper_leg_decel_m_per_s2(shaping: &motion::ShapingConfig) -> f64 {
    shaping.pose[..3]
        .iter()
        .chain(shaping.legs.iter())
        .map(motion::AxisLimits::acceleration)
        .fold(0.0, f64::max)
}

/// The rig's stuck detector must assume at least the deceleration the
/// shaper can command (`rig.toml` `supervisor.stuck_max_decel_m_per_s2`
/// against [`shaper_leg_decel_m_per_s2`] of `configs/shaping.toml`): one
/// that assumes less takes a leg the shaper brakes harder for a stuck
/// sensor. Refused naming both keys.
pub fn check_stuck_decel(rig: &RigConfig, configs: &Path) -> anyhow::Result<()> {
    use anyhow::Context;
    let path = configs.join("shaping.toml");
    let shaping = motion::ShapingConfig::load(&path)
        .with_context(|| format!("loading the shaping limits {}", path.display()))?;
    let shaper = shaper_leg_decel_m_per_s2(&shaping);
    let assumed = rig.supervisor.stuck_max_decel_m_per_s2;
    if assumed < shaper {
        anyhow::bail!(
            "{}: supervisor.stuck_max_decel_m_per_s2 = {assumed} m/s^2 is less than the {shaper} m/s^2 the shaper can brake a leg at ({} acceleration_m_per_s2, [legs] and [pose.x/y/z]): the stuck-LVDT detector would take a leg braked that hard for a stuck sensor; set it to at least {shaper}",
            rig.path.display(),
            path.display()
        );
    }
    Ok(())
}

/// A host stream to follow (`run --host`): where to listen, the session's
/// settings, and the same checks and shaping as a trajectory file's.
#[derive(Debug, Clone)]
pub struct HostPlan {
    /// Where to listen.
    pub addr: std::net::SocketAddr,
    /// `configs/host.toml`.
    pub config: host_link::HostConfig,
    /// The workspace check of every setpoint and shaped sample.
    pub check: motion::WorkspaceCheck,
    /// The pose shaping limits.
    pub limits: [motion::AxisLimits; 6],
    /// The park pose (rig.toml `[supervisor]`): where the session starts
    /// and parks.
    pub park: stewart_kin::Vector6,
    /// The key the host's datagrams are sealed with (`[auth]`).
    pub key: host_link::Key,
    /// The washout of the host's cueing mode (`cueing.washout`; `None`:
    /// cue setpoints are dropped).
    pub cueing: Option<washout::WashoutParams>,
    /// Where the local arm comes from.
    pub arm: ArmSource,
}

/// Where a host run's local arm comes from (opened by [`HostPlan::bind`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ArmSource {
    /// `--arm` (or not) on a rig without an arm input.
    Flag(bool),
    /// The rig's arm input, `rig.toml` `gpio.arm`.
    Line(rig_config::ArmLine),
}

impl ArmSource {
    /// The arm of `rig` run with the `--arm` flag `flag`: its arm input
    /// (`gpio.arm`) when it has one, and then `--arm` is refused (a second
    /// arm that could override the key switch would be no arm at all).
    pub fn choose(rig: &RigConfig, flag: bool) -> anyhow::Result<Self> {
        match (&rig.gpio.arm, flag) {
            (Some(_), true) => anyhow::bail!(
                "--arm: {} wires an arm input (gpio.arm), and it alone arms the platform: close the key switch (or the hydraulics-ready contact) instead and run without --arm (--arm is for a rig without gpio.arm)",
                rig.path.display()
            ),
            (Some(line), false) => Ok(ArmSource::Line(line.clone())),
            (None, flag) => Ok(ArmSource::Flag(flag)),
        }
    }
}

impl HostPlan {
    /// Load the configs of `configs`; listen on `addr` or `udp.bind`. The
    /// park pose must pass the workspace check (the session parks there).
    pub fn load(
        configs: &Path,
        geometry: &stewart_kin::Geometry,
        addr: Option<std::net::SocketAddr>,
        park: stewart_kin::Vector6,
        arm: ArmSource,
    ) -> anyhow::Result<Self> {
        use anyhow::Context;
        let (limits, check, config) = shaping(configs, geometry)?;
        let key = config.key().with_context(|| {
            "the host link's key (configs/host.toml [auth] key_file: 32 bytes readable by its owner only; create one with `head -c 32 /dev/urandom > FILE; chmod 600 FILE` and give the host the same file)"
        })?;
        let at_rest = motion::MotionSample {
            pose: park,
            velocity: stewart_kin::Vector6::zeros(),
            acceleration: stewart_kin::Vector6::zeros(),
        };
        check.check(0.0, &at_rest).map_err(|e| {
            anyhow::anyhow!(
                "the park pose (rig.toml supervisor.park_position_m / park_attitude_deg) is outside the host stream's workspace (configs/host.toml motion.workspace_margin_mm): {e}"
            )
        })?;
        let cueing = config.washout().with_context(
            || "the washout of the host's cueing mode (configs/host.toml cueing.washout)",
        )?;
        Ok(Self {
            addr: addr.unwrap_or(config.bind),
            cueing,
            config,
            check,
            limits,
            park,
            key,
            arm,
        })
    }

    /// Bind the socket and start the session shaped at `period_s`.
    pub fn bind(&self, period_s: f64) -> anyhow::Result<rig_loop::host::HostStream> {
        use anyhow::Context;
        use rig_loop::host::LocalArm;
        let (arm, says) = match &self.arm {
            ArmSource::Flag(true) => (
                LocalArm::Flag(true),
                "armed locally (--arm): the host may engage".to_string(),
            ),
            ArmSource::Flag(false) => (
                LocalArm::Flag(false),
                "NOT armed (no --arm): the host's engage will be refused".to_string(),
            ),
            ArmSource::Line(line) => {
                let input = hal_linux::arm::ArmInput::open(line, "afc-rig arm")
                    .context("opening the arm input (rig.toml gpio.arm)")?;
                let says = format!(
                    "the local arm is {} (rig.toml gpio.arm, debounced over {} periods): the host may engage only while it is closed; opening it while engaged is an operator stop",
                    input.describe(),
                    line.debounce_periods
                );
                (LocalArm::Input(Box::new(input)), says)
            }
        };
        let stream = rig_loop::host::HostStream::bind(
            self.addr,
            &self.config,
            self.key.clone(),
            arm,
            self.limits,
            self.check,
            &self.park,
            period_s,
            self.cueing,
        )
        .with_context(|| format!("afc-rig run --host {}", self.addr))?;
        if !stream.authenticated() {
            eprintln!(
                "afc-rig: WARNING: UNAUTHENTICATED host link (configs/host.toml auth.mode = \"none\"): any process on this machine can command motion; loopback only"
            );
        }
        eprintln!("afc-rig: {says}");
        Ok(stream)
    }
}

/// A trajectory file ready to play: checked whole against the workspace
/// (`configs/host.toml` `motion.workspace_margin_mm`) and the shaping limits
/// (`configs/shaping.toml` `[pose.*]`), which also shape it on the rig.
#[derive(Debug, Clone)]
pub struct MotionPlan {
    /// The file, played from its first row.
    pub playback: motion::Playback,
    /// The workspace check of every target and shaped sample.
    pub check: motion::WorkspaceCheck,
    /// The pose shaping limits.
    pub limits: [motion::AxisLimits; 6],
}

impl MotionPlan {
    /// Load and check `file` with the limits and margin of `configs`.
    pub fn load(
        configs: &Path,
        geometry: &stewart_kin::Geometry,
        file: &Path,
    ) -> anyhow::Result<Self> {
        use anyhow::Context;
        let (limits, check, _) = shaping(configs, geometry)?;
        // (the file's error names the file)
        let traj = motion::TrajectoryFile::load(file, &check, &limits)
            .context("trajectory file refused before any motion")?;
        Ok(Self {
            playback: motion::Playback::new(traj),
            check,
            limits,
        })
    }

    /// The reference of the run (the file through the shaper at
    /// `period_s`) and its first pose.
    pub fn reference(
        &self,
        period_s: f64,
    ) -> anyhow::Result<(afc::ShapedSource<motion::Playback>, stewart_kin::Vector6)> {
        let mut play = self.playback.clone();
        let q0 = play.file_sample(0.0)?.pose;
        let shaped = afc::ShapedSource::new(play, self.check, self.limits, period_s, &q0)?;
        Ok((shaped, q0))
    }
}

/// Find a scenario by name (in `configs/scenarios/`) or path.
pub fn resolve_scenario(configs: &Path, s: &str) -> anyhow::Result<Scenario> {
    let path = Scenario::file_of(configs, s);
    if !path.exists() {
        anyhow::bail!("scenario `{s}`: neither a file nor {}", path.display());
    }
    Ok(Scenario::load(&path)?)
}

/// Everything that is built from the configs before the rig is touched.
pub struct Prepared {
    /// The controllers' setup (with the rig's calibration in it).
    pub setup: Setup,
    /// The scenario.
    pub scenario: Scenario,
    /// The rig config.
    pub rig: RigConfig,
    /// The trajectory file to play instead of the scenario (`--motion`).
    pub motion: Option<MotionPlan>,
    /// The host stream to follow instead of the scenario (`--host`).
    pub host: Option<HostPlan>,
}

/// Load and check the configs for a run; the calibration is the one rig.toml
/// names, checked for age.
pub fn prepare(opts: &RunOptions, now: SystemTime) -> anyhow::Result<Prepared> {
    use anyhow::Context;
    let rig = RigConfig::load(&opts.rig)?;
    check_stuck_decel(&rig, &opts.configs)?;
    let mut setup = Setup::load(&opts.configs).with_context(|| {
        format!(
            "loading the controller configs from {}",
            opts.configs.display()
        )
    })?;
    setup.calibration = super::calibration_file::load_calibration(&rig, now)
        .context("the loop refuses to start on this calibration")?;
    let park_pose = stewart_kin::Vector6::from(rig.supervisor.park_pose);
    let (mut scenario, motion, host) = match (&opts.motion, opts.host) {
        (Some(_), Some(_)) => anyhow::bail!("--motion and --host: give one motion source"),
        (None, None) => (resolve_scenario(&opts.configs, &opts.scenario)?, None, None),
        (Some(file), None) => {
            let plan = MotionPlan::load(&opts.configs, setup.geometry(), file)?;
            let s = motion_scenario(file, plan.playback.duration_s(), rig.realtime.period_s);
            (s, Some(plan), None)
        }
        (None, Some(addr)) => {
            let arm = ArmSource::choose(&rig, opts.arm)?;
            let plan = HostPlan::load(&opts.configs, setup.geometry(), addr, park_pose, arm)?;
            let s = host_scenario(&plan, rig.realtime.period_s);
            (s, None, Some(plan))
        }
    };
    if (scenario.period_s - rig.realtime.period_s).abs() > 1e-12 {
        anyhow::bail!(
            "scenario `{}` is written for a {} s period but {} runs the loop at realtime.period_s = {} s: pick the scenario for that period (e.g. `{}-1ms`) or change rig.toml",
            scenario.name,
            scenario.period_s,
            rig.path.display(),
            rig.realtime.period_s,
            scenario.name
        );
    }
    if let Some(d) = opts.duration_s {
        scenario.duration_s = d;
    }
    check_pressure_need(opts, &setup, &rig)?;
    let park = Pose::from_vector(&stewart_kin::Vector6::from(rig.supervisor.park_pose));
    setup
        .geometry()
        .inverse_kinematics_in_stroke(&park)
        .map_err(|e| anyhow::anyhow!("{}: supervisor.park_position_m / park_attitude_deg: the park pose is not reachable: {e}", rig.path.display()))?;
    Ok(Prepared {
        setup,
        scenario,
        rig,
        motion,
        host,
    })
}

/// Refuse a controller setting that reads the chamber pressures on a rig
/// whose `rig.toml` has no `[chamber_pressure]` section.
fn check_pressure_need(opts: &RunOptions, setup: &Setup, rig: &RigConfig) -> anyhow::Result<()> {
    let need = controller_need(setup, opts.controller);
    if need.force_source() != afc::ForceSource::Pressure || rig.chamber_pressure.is_some() {
        return Ok(());
    }
    if opts.controller.needs_chamber_pressures() {
        anyhow::bail!(
            "{} reads the chamber pressures every period, but {} has no [chamber_pressure] section: add the transducers' channels there, or pick another controller",
            need.setting(),
            rig.path.display()
        );
    }
    anyhow::bail!(
        "{}: force_source = \"pressure\" takes the leg force from chamber pressure transducers, but {} has no [chamber_pressure] section: add the transducers' channels there, or set force_source = \"hall\"",
        opts.configs.join("controller.toml").display(),
        rig.path.display()
    );
}

/// The scenario record of a host run (name and period for the log; the
/// host's `Park` ends it, not a duration).
fn host_scenario(plan: &HostPlan, period_s: f64) -> Scenario {
    Scenario {
        name: "host".into(),
        description: format!("host stream on {}, shaped", plan.addr),
        duration_s: 0.0,
        ..motion_scenario(Path::new("host"), 0.0, period_s)
    }
}

/// The scenario record of a file run (name, period, duration: the file and
/// 1 s at its last pose); its trajectory is not used.
fn motion_scenario(file: &Path, file_duration_s: f64, period_s: f64) -> Scenario {
    let stem = file
        .file_stem()
        .map_or("file".into(), |s| s.to_string_lossy().into_owned());
    Scenario::record(
        format!("motion-{stem}"),
        format!("{}, shaped", file.display()),
        period_s,
        file_duration_s + 1.0,
    )
}

/// What `kind` asks of the rig with `setup`'s `controller.toml`.
pub(crate) fn controller_need(
    setup: &Setup,
    kind: ControllerKind,
) -> rig_loop::needs::ControllerNeed {
    rig_loop::needs::ControllerNeed {
        kind,
        configured: setup.loop_settings(0).force_source,
    }
}

/// The operator's stop request, set by `SIGTERM`, `SIGINT` and `SIGHUP`
/// ([`install_stop_signals`]): the runner, given it as its stop request,
/// makes an operator stop (ramp to park, valves null, enable off); the
/// calibration and identification procedures, which read it every period,
/// abort with the platform held; `check` ends its watch.
pub static STOP_REQUESTED: AtomicBool = AtomicBool::new(false);

/// Route `SIGTERM` (systemd's stop), `SIGINT` (Ctrl-C) and `SIGHUP` to
/// [`STOP_REQUESTED`] instead of killing the process mid-period.
pub fn install_stop_signals() -> anyhow::Result<&'static AtomicBool> {
    use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
    for sig in [SIGTERM, SIGINT, SIGHUP] {
        signal_hook::flag::register(sig, &STOP_REQUESTED)
            .map_err(|e| anyhow::anyhow!("installing the handler of signal {sig}: {e}"))?;
    }
    Ok(&STOP_REQUESTED)
}

/// `e` and its causes as one line, `outer: cause: cause`, each cause said
/// once: a cause whose text the message so far already ends with (an error
/// that prints its source and also returns it as `source()`, as
/// `thiserror`'s `{source}` fields do) is not repeated.
pub fn error_chain(e: &anyhow::Error) -> String {
    join_chain(e.chain())
}

/// A library error as one line: `e` and every `source()` below it
/// (e.g. a `run_log::LogError`, whose message names the file and whose
/// source is the OS error).
pub fn source_chain(e: &(dyn std::error::Error + 'static)) -> String {
    join_chain(std::iter::successors(Some(e), |c| c.source()))
}

/// The messages of `chain`, outermost first, joined by ": ", each said once.
pub fn join_chain<'a>(
    chain: impl Iterator<Item = &'a (dyn std::error::Error + 'static)>,
) -> String {
    let mut text = String::new();
    for cause in chain {
        let c = cause.to_string();
        if text.is_empty() {
            text = c;
        } else if !text.ends_with(&c) {
            text.push_str(": ");
            text.push_str(&c);
        }
    }
    text
}

#[cfg(test)]
mod decel_tests {
    use super::{check_stuck_decel, shaper_leg_decel_m_per_s2};
    use rig_config::RigConfig;
    use std::path::{Path, PathBuf};

    fn shipped() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs")
    }

    /// The shipped rig.toml agrees with the shipped shaper; one whose stuck
    /// detector assumes less than the shaper can brake is refused naming
    /// the key; a faster shaper file is refused against the shipped rig.
    #[test]
    fn the_stuck_detector_assumes_at_least_the_shapers_deceleration() {
        let configs = shipped();
        let mut rig = RigConfig::load(&configs.join("rig.toml")).unwrap();
        check_stuck_decel(&rig, &configs).unwrap();
        let shaping = motion::ShapingConfig::load(configs.join("shaping.toml")).unwrap();
        let shaper = shaper_leg_decel_m_per_s2(&shaping);
        assert!(shaper > 0.0);
        rig.supervisor.stuck_max_decel_m_per_s2 = 0.5 * shaper;
        let e = check_stuck_decel(&rig, &configs).unwrap_err().to_string();
        assert!(e.contains("supervisor.stuck_max_decel_m_per_s2"), "{e}");
        // A shaping file that brakes a leg harder than the shipped rig assumes.
        let dir = tempfile::tempdir().unwrap();
        let text = std::fs::read_to_string(configs.join("shaping.toml")).unwrap();
        let faster = text.replace(
            &format!("acceleration_m_per_s2 = {shaper:.1}"),
            &format!("acceleration_m_per_s2 = {:.1}", 4.0 * shaper),
        );
        assert_ne!(faster, text);
        std::fs::write(dir.path().join("shaping.toml"), faster).unwrap();
        let rig = RigConfig::load(&configs.join("rig.toml")).unwrap();
        assert!(check_stuck_decel(&rig, dir.path()).is_err());
    }
}

#[cfg(test)]
mod chain_tests {
    use super::error_chain;

    #[derive(Debug, thiserror::Error)]
    #[error("calibration.toml: {source}")]
    struct Outer {
        source: std::io::Error,
    }

    /// The calibration's `Age` refusal names the file and returns the age as
    /// its source: a walk over the chain (the binary's printer, or anyone
    /// else's, which does not drop repeats) says the age once.
    #[test]
    fn the_age_refusal_says_its_cause_once_along_the_chain() {
        let now = std::time::SystemTime::now();
        let source =
            super::super::calibration_file::check_age("2020-01-01T00:00:00Z", now, 86_400.0)
                .unwrap_err();
        let e = super::super::calibration_file::CalibrationFileRefused::Age {
            path: "calibration.toml".into(),
            source,
        };
        let mut all = Vec::new();
        let mut at: Option<&(dyn std::error::Error + 'static)> = Some(&e);
        while let Some(c) = at {
            all.push(c.to_string());
            at = c.source();
        }
        let all = all.join(": ");
        assert_eq!(all.matches("days old").count(), 1, "{all}");
        assert!(
            all.starts_with("calibration.toml: calibration is "),
            "{all}"
        );
        assert_eq!(super::source_chain(&e), all);
    }

    #[test]
    fn a_cause_the_message_already_says_is_said_once() {
        let io = || std::io::Error::from(std::io::ErrorKind::NotFound);
        let e = anyhow::Error::new(Outer { source: io() }).context("loading the calibration");
        let text = error_chain(&e);
        assert_eq!(text.matches(&io().to_string()).count(), 1, "{text}");
        assert!(text.starts_with("loading the calibration: calibration.toml: "));
        // A cause not yet said is kept.
        let e = anyhow::Error::new(io()).context("loading the calibration");
        assert_eq!(
            error_chain(&e),
            format!("loading the calibration: {}", io())
        );
    }
}
