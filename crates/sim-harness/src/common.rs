//! What the runs driven by a trajectory file (`crate::motion`), a host
//! stream (`crate::host`) and the acceptance tests share: the shaping every
//! motion source passes through, the host config and key, the controllers
//! and the period of the command line, and the plant at rest at a pose.

use std::path::Path;

use afc::{ControllerKind, Scenario, Setup, ShapedSource};
use anyhow::{Context, Result, bail};
use hal_sim::SimRig;
use host_link::{AuthMode, HostConfig, Key};
use motion::{AxisLimits, MotionSource, ShapingConfig, WorkspaceCheck};
use stewart_kin::{Geometry, Pose, Vector6};

use crate::args::SimArgs;

/// The checks and limits every motion source passes through.
#[derive(Debug, Clone, Copy)]
pub struct Shaping {
    /// Pose limits (x, y, z, roll, pitch, yaw), `configs/shaping.toml`.
    pub limits: [AxisLimits; 6],
    /// Workspace check with `configs/host.toml` `motion.workspace_margin_mm`.
    pub check: WorkspaceCheck,
}

impl Shaping {
    /// Load the limits and the margin from the config directory.
    pub fn load(configs: &Path, geometry: &Geometry) -> Result<Self> {
        let path = configs.join("shaping.toml");
        let cfg = ShapingConfig::load(&path)
            .with_context(|| format!("loading the shaping limits {}", path.display()))?;
        let host = host_config(configs)?;
        Ok(Self {
            limits: cfg.pose,
            check: WorkspaceCheck::new(*geometry, host.workspace_margin_m),
        })
    }

    /// `source` shaped at `period_s`, starting at rest at `start`.
    pub fn shape<S: MotionSource>(
        &self,
        source: S,
        period_s: f64,
        start: &Vector6,
    ) -> Result<ShapedSource<S>> {
        ShapedSource::new(source, self.check, self.limits, period_s, start)
            .with_context(|| format!("shaper at period {period_s} s"))
    }
}

/// `<configs>/host.toml`.
pub fn host_config(configs: &Path) -> Result<HostConfig> {
    let path = configs.join("host.toml");
    HostConfig::load(&path).with_context(|| format!("loading {}", path.display()))
}

/// The key of `--key`, `--unauthenticated` or the config's `[auth]`.
pub fn host_key(args: &SimArgs, cfg: &HostConfig) -> Result<Key> {
    if args.unauthenticated {
        return Ok(Key::unauthenticated());
    }
    let path = match (&args.key, &cfg.auth) {
        (Some(p), _) => p.clone(),
        (None, AuthMode::Key(p)) => p.clone(),
        (None, AuthMode::Unauthenticated) => return Ok(Key::unauthenticated()),
    };
    host_link::load_key(&path).with_context(|| {
        format!(
            "the host link's key (create one: `head -c 32 /dev/urandom > {p}; chmod 600 {p}`, and give the host the same file; or --unauthenticated on loopback)",
            p = path.display()
        )
    })
}

/// A scenario record for a run that has no scenario file (the name, the
/// period and the duration for the table, the files and the plots).
pub fn pseudo_scenario(
    name: String,
    description: String,
    period_s: f64,
    duration_s: f64,
) -> Scenario {
    Scenario::record(name, description, period_s, duration_s)
}

/// The controllers of `--controller` (`all`: afc alone with `--host`).
pub fn kinds(args: &SimArgs, host: bool) -> Result<Vec<ControllerKind>> {
    Ok(match args.controller.as_str() {
        "all" if host => vec![ControllerKind::Afc],
        "all" => ControllerKind::ALL.to_vec(),
        n => vec![ControllerKind::from_name(n).with_context(|| {
            let names: Vec<&str> = ControllerKind::ALL.iter().map(|k| k.name()).collect();
            format!("--controller `{n}`: expected {} or all", names.join(", "))
        })?],
    })
}

/// `--period` (0.01 s by default), checked to lie in (0, 0.1] s.
pub fn period(args: &SimArgs) -> Result<f64> {
    let p = args.period.unwrap_or(0.01);
    if !(p > 0.0 && p <= 0.1) {
        bail!("--period {p}: must be in (0, 0.1] s");
    }
    Ok(p)
}

/// The simulated plant of `setup`'s configs at rest at `pose`, stepped every `period` s.
pub fn plant_at(setup: &Setup, pose: &Vector6, period: f64) -> Result<SimRig> {
    let mut sim = SimRig::from_config_dir(&setup.dir, Some(&Pose::from_vector(pose)))
        .with_context(|| format!("building the simulated plant from {}", setup.dir.display()))?;
    sim.set_period_s(period)
        .with_context(|| format!("control period {period} s"))?;
    Ok(sim)
}
