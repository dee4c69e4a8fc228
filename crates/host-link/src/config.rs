//! `configs/host.toml` (feature `std`): where the controller listens, which
//! hosts it reads, how it authenticates them (the key file, or the loopback
//! development mode), how often it answers, the session's watchdog, hold,
//! tolerances and replay window, and the workspace margin of every motion
//! source. Every number is a `config_diag` [`Q`] of a quantity below (ranges
//! wide enough for any host and rig); a bad file is refused with file, line,
//! key and reason.

use std::net::{IpAddr, SocketAddr};
use std::path::{Path, PathBuf};

use config_diag::{ConfigError, Ctx, Q};
use serde::Deserialize;
use toml::Spanned;

use crate::codec::Key;
use crate::key_file::{KeyError, load_key};
use crate::session::LinkSettings;

/// How datagrams are authenticated (`auth.mode`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum AuthMode {
    /// HMAC-SHA-256 with the key in this file (`auth.key_file`, relative
    /// to the config file's directory).
    Key(PathBuf),
    /// The unauthenticated development mode (the published all-zero key):
    /// loopback only, announced at start-up.
    Unauthenticated,
}

config_diag::plausible! {
    /// The rate of status datagrams.
    pub StatusRateHz = [0.1, 10_000.0], "Hz";
    /// The session's watchdog.
    pub WatchdogMs = [1.0, 60_000.0], "ms";
    /// The hold before the park ramp of a controlled stop.
    pub HoldS = [0.0, 600.0], "s";
    /// How far above a shaping velocity limit a setpoint's speed may be.
    pub SpeedTolerance = [0.0, 10.0], "";
    /// The park tolerance.
    pub ParkToleranceMm = [1.0e-3, 100.0], "mm";
    /// A distance kept from the stroke ends.
    pub MarginMm = [0.0, 1000.0], "mm";
    /// How much later than the stream's smallest transit delay a datagram may arrive.
    pub MaxAgeMs = [0.1, 60_000.0], "ms";
}

/// The host link's configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct HostConfig {
    /// Default listening address (`udp.bind`).
    pub bind: SocketAddr,
    /// IPs other than loopback that may be bound (`udp.allowed_interfaces`).
    pub allowed_interfaces: Vec<IpAddr>,
    /// The hosts datagrams are read from (`udp.hosts`); port 0: any port.
    pub hosts: Vec<SocketAddr>,
    /// Authentication (`[auth]`).
    pub auth: AuthMode,
    /// Status datagrams per second (`udp.status_rate_hz`).
    pub status_rate_hz: f64,
    /// The session's settings (`[session]`).
    pub session: LinkSettings,
    /// Margin of every motion source (host setpoints, file rows) to both
    /// stroke ends, m (`motion.workspace_margin_mm`).
    pub workspace_margin_m: f64,
    /// The washout of the host's cueing mode (`cueing.washout`, relative to
    /// the config file's directory; `None`: no `[cueing]`, and cue setpoints
    /// are dropped).
    pub cueing_washout: Option<PathBuf>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Raw {
    udp: RawUdp,
    auth: RawAuth,
    session: RawSession,
    motion: RawMotion,
    cueing: Option<RawCueing>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCueing {
    washout: Spanned<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawMotion {
    workspace_margin_mm: Q<MarginMm>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawUdp {
    bind: Spanned<String>,
    allowed_interfaces: Vec<Spanned<String>>,
    hosts: Vec<Spanned<String>>,
    status_rate_hz: Q<StatusRateHz>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawAuth {
    mode: Spanned<String>,
    key_file: Spanned<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSession {
    watchdog_ms: Q<WatchdogMs>,
    hold_s: Q<HoldS>,
    speed_tolerance: Q<SpeedTolerance>,
    park_tolerance_mm: Q<ParkToleranceMm>,
    max_age_ms: Q<MaxAgeMs>,
}

impl HostConfig {
    /// Load and check `path`.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ConfigError> {
        config_diag::load_file(path, Self::from_toml_str)
    }

    /// The key of `auth`: loaded from its file (refused when its group or
    /// others can access it, or not [`crate::codec::KEY_LEN`] bytes), or
    /// [`Key::unauthenticated`].
    pub fn key(&self) -> Result<Key, KeyError> {
        match &self.auth {
            AuthMode::Key(path) => load_key(path),
            AuthMode::Unauthenticated => Ok(Key::unauthenticated()),
        }
    }

    /// The washout parameters of the cueing mode, loaded from
    /// `cueing.washout` (`None` without `[cueing]`).
    pub fn washout(&self) -> Result<Option<washout::WashoutParams>, ConfigError> {
        self.cueing_washout
            .as_ref()
            .map(washout::WashoutParams::load)
            .transpose()
    }

    /// Parse and check `text` (named `file` in errors; a relative
    /// `auth.key_file` or `cueing.washout` is taken from `file`'s directory).
    pub fn from_toml_str(text: &str, file: &str) -> Result<Self, ConfigError> {
        let ctx = Ctx::new(file, text);
        let raw: Raw = ctx.parse()?;
        let (bind, allowed_interfaces) = bind_address(&ctx, &raw.udp)?;
        let hosts = hosts(&ctx, &raw.udp.hosts)?;
        let auth = auth(&ctx, &raw.auth, file)?;
        if auth == AuthMode::Unauthenticated {
            let stranger = hosts.iter().find(|h| !h.ip().is_loopback());
            if !bind.ip().is_loopback() || stranger.is_some() {
                return Err(ctx.invalid(
                    "auth.mode",
                    &raw.auth.mode,
                    "\"none\" (unauthenticated) is for loopback only: `udp.bind` and every `udp.hosts` entry must be loopback addresses",
                ));
            }
        }
        let dir = Path::new(file).parent().unwrap_or(Path::new(""));
        let cueing_washout = match &raw.cueing {
            None => None,
            Some(c) if c.washout.get_ref().is_empty() => {
                return Err(ctx.invalid(
                    "cueing.washout",
                    &c.washout,
                    "empty: name the washout's config (e.g. washout.toml), or remove [cueing]",
                ));
            }
            Some(c) => Some(dir.join(c.washout.get_ref())),
        };
        let s = &raw.session;
        Ok(Self {
            bind,
            allowed_interfaces,
            hosts,
            auth,
            status_rate_hz: raw.udp.status_rate_hz.get(),
            session: LinkSettings {
                watchdog_s: s.watchdog_ms.get() * 1e-3,
                hold_s: s.hold_s.get(),
                speed_tolerance: s.speed_tolerance.get(),
                park_tolerance: s.park_tolerance_mm.get() * 1e-3,
                max_age_s: s.max_age_ms.get() * 1e-3,
            },
            workspace_margin_m: raw.motion.workspace_margin_mm.get() * 1e-3,
            cueing_washout,
        })
    }
}

/// `udp.bind` and `udp.allowed_interfaces`: the bind address must be a
/// loopback address or one of the allowed interfaces.
fn bind_address(ctx: &Ctx, udp: &RawUdp) -> Result<(SocketAddr, Vec<IpAddr>), ConfigError> {
    let bind = udp.bind.get_ref().parse::<SocketAddr>().map_err(|e| {
        ctx.invalid(
            "udp.bind",
            &udp.bind,
            format!("not an IP:port address ({e})"),
        )
    })?;
    let mut allowed_interfaces = Vec::new();
    for v in &udp.allowed_interfaces {
        allowed_interfaces.push(v.get_ref().parse::<IpAddr>().map_err(|e| {
            ctx.invalid(
                "udp.allowed_interfaces",
                v,
                format!("not an IP address ({e})"),
            )
        })?);
    }
    if !bind.ip().is_loopback() && !allowed_interfaces.contains(&bind.ip()) {
        return Err(ctx.invalid(
            "udp.bind",
            &udp.bind,
            "not a loopback address and not in `udp.allowed_interfaces`",
        ));
    }
    Ok((bind, allowed_interfaces))
}

/// `udp.hosts`: "IP" (any port) or "IP:PORT", at least one.
fn hosts(ctx: &Ctx, raw: &[Spanned<String>]) -> Result<Vec<SocketAddr>, ConfigError> {
    let mut hosts = Vec::with_capacity(raw.len());
    for v in raw {
        let text = v.get_ref();
        let addr = text
            .parse::<SocketAddr>()
            .or_else(|_| text.parse::<IpAddr>().map(|ip| SocketAddr::new(ip, 0)))
            .map_err(|_| {
                ctx.invalid(
                    "udp.hosts",
                    v,
                    format!("`{text}` is neither an IP address (any port) nor IP:PORT"),
                )
            })?;
        hosts.push(addr);
    }
    if hosts.is_empty() {
        return Err(ctx.invalid_key(
            "udp.hosts",
            "empty: name at least one host address (datagrams from any other are dropped)",
        ));
    }
    Ok(hosts)
}

fn auth(ctx: &Ctx, raw: &RawAuth, file: &str) -> Result<AuthMode, ConfigError> {
    match raw.mode.get_ref().as_str() {
        "hmac-sha256" => {
            let key_file = raw.key_file.get_ref();
            if key_file.is_empty() {
                return Err(ctx.invalid(
                    "auth.key_file",
                    &raw.key_file,
                    "empty: name the key file (e.g. /etc/afc-rig/host.key)",
                ));
            }
            let dir = Path::new(file).parent().unwrap_or(Path::new(""));
            Ok(AuthMode::Key(dir.join(key_file)))
        }
        "none" => Ok(AuthMode::Unauthenticated),
        m => Err(ctx.invalid(
            "auth.mode",
            &raw.mode,
            format!("`{m}`: expected \"hmac-sha256\" or \"none\" (unauthenticated, loopback only)"),
        )),
    }
}
