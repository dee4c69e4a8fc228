//! `cargo xtask deploy [--target TRIPLE] [--out DIR] [--host USER@HOST]`: one
//! archive with everything a rig PC needs: the release `afc-rig` binary, the
//! configs, a systemd unit with the real-time and memory-lock limits, udev
//! rules for the converters and GPIO, and an install script. `--host` copies
//! it over with scp and runs the install script over ssh (sudo).
//! `--host-stream [ADDR]` writes the unit for host mode (`afc-rig run --host`:
//! a host computer drives the platform, docs/host-protocol.md) instead of
//! the scenario; either unit can also be switched later with a drop-in
//! (`systemctl edit afc-rig`, see the unit's comments).

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result, bail};
use clap::Args;

/// Options of `cargo xtask deploy`.
#[derive(Args, Debug, Clone)]
pub struct DeployArgs {
    /// Target triple to build for (default: this machine's); needs the target's
    /// standard library (`rustup target add`) and a linker for it.
    #[arg(long)]
    pub target: Option<String>,
    /// Output directory (default: `deploy/` in the workspace's target
    /// directory, `CARGO_TARGET_DIR` if set).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Copy the archive to this host and install it there (ssh/scp, sudo).
    #[arg(long, value_name = "USER@HOST")]
    pub host: Option<String>,
    /// Config directory to ship (default: the workspace's `configs/`).
    #[arg(long)]
    pub configs: Option<PathBuf>,
    /// Use this already built binary instead of building.
    #[arg(long)]
    pub binary: Option<PathBuf>,
    /// Write the systemd unit for host mode: the service runs `afc-rig run
    /// --host [ADDR]` (ADDR default: the rig's `host.toml` `udp.bind`) and
    /// is ready for the next session after each clean park.
    #[arg(long, value_name = "ADDR")]
    pub host_stream: Option<Option<String>>,
}

/// What the service runs.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ServiceMode {
    /// A scenario by name (`afc-rig run --scenario NAME`); never restarted.
    Scenario(String),
    /// A host stream (`afc-rig run --host [ADDR]`); restarted after a clean
    /// end (the host parked), never after a fault.
    Host(Option<String>),
}

impl ServiceMode {
    /// The mode `--host-stream` asks for (else the shipped scenario).
    pub fn from_args(host_stream: &Option<Option<String>>) -> Result<Self> {
        Ok(match host_stream {
            None => ServiceMode::Scenario("paper-sine-1ms".into()),
            Some(None) => ServiceMode::Host(None),
            Some(Some(a)) => {
                a.parse::<std::net::SocketAddr>().with_context(|| {
                    format!("--host-stream {a}: expected IP:PORT, e.g. 127.0.0.1:7400")
                })?;
                ServiceMode::Host(Some(a.clone()))
            }
        })
    }
}

/// The systemd unit for `mode`. A fault is never restarted automatically:
/// after a supervisor stop the platform stays in its fault until a person
/// restarts the service (`Restart=no` for a scenario; `Restart=on-success`
/// for a host stream, which restarts only after the host's clean park).
pub fn unit(mode: &ServiceMode) -> String {
    let (exec, restart) = match mode {
        ServiceMode::Scenario(name) => (
            format!("--scenario {name}"),
            "# A fault latches: never restart automatically, a person resets by starting again.\nRestart=no",
        ),
        ServiceMode::Host(addr) => (
            match addr {
                Some(a) => format!("--host {a}"),
                None => "--host".into(),
            },
            "# Host mode: after the host's park (exit 0) the service is ready for the next\n# session; a fault (exit 2, a lost host too) latches: a person starts it again.\nRestart=on-success\nRestartSec=1",
        ),
    };
    UNIT_TEMPLATE
        .replace("{exec}", &exec)
        .replace("{restart}", restart)
}

/// [`unit`]'s text, `{exec}` and `{restart}` to fill.
const UNIT_TEMPLATE: &str = "\
[Unit]
Description=afc-rig: hydraulic Stewart platform control loop (adaptive fuzzy controller)
Documentation=file:///opt/afc-rig/README-rig.md
After=local-fs.target

[Service]
Type=simple
User=afc-rig
Group=afc-rig
WorkingDirectory=/var/lib/afc-rig
# What to run: `cargo xtask deploy` writes a scenario's unit, `--host-stream [ADDR]`
# one for a host stream. Change it with `systemctl edit afc-rig`, a drop-in with
#   [Service]
#   ExecStart=
#   ExecStart=/opt/afc-rig/bin/afc-rig run --configs /etc/afc-rig --host --log /var/log/afc-rig/run.csv
#   Restart=on-success
# (host mode; or `--scenario NAME` and Restart=no). Host mode is armed by the
# rig's arm input (rig.toml gpio.arm, the key switch): the host's engage is
# refused while it is open, and opening it while engaged is an operator stop
# (exit 2). On a rig without gpio.arm host mode never engages unless `--arm`
# arms the service whenever it runs (docs/host-protocol.md).
ExecStart=/opt/afc-rig/bin/afc-rig run --configs /etc/afc-rig {exec} --log /var/log/afc-rig/run.csv
# `systemctl stop` sends SIGTERM: the loop makes an operator stop (ramp to the
# park pose, then null and enable off). The ramp over the whole 0.6 m stroke
# at park_speed 0.05 m/s takes 18 s (a smoothstep ramp peaks at 1.5 x its mean
# speed), park_timeout_s adds 20 s: give it 60 s before SIGKILL (after which
# ExecStopPost still nulls the outputs).
KillSignal=SIGTERM
TimeoutStopSec=60
# However the loop ended (stop, fault, crash, kill): every valve null, enable off.
ExecStopPost=/opt/afc-rig/bin/afc-rig safe --configs /etc/afc-rig
{restart}
# Real time: SCHED_FIFO priorities and locked memory for the loop thread.
LimitRTPRIO=99
LimitMEMLOCK=infinity
AmbientCapabilities=CAP_SYS_NICE CAP_IPC_LOCK
CapabilityBoundingSet=CAP_SYS_NICE CAP_IPC_LOCK
NoNewPrivileges=yes
ProtectSystem=strict
ReadWritePaths=/var/log/afc-rig /var/lib/afc-rig /etc/afc-rig /sys/bus/iio/devices /sys/devices
ProtectHome=yes
PrivateTmp=yes

[Install]
WantedBy=multi-user.target
";

/// udev rules: the converters, spidev and GPIO chips to the `afc-rig` group.
pub const UDEV: &str = "\
# afc-rig: let the service user reach the rig's converters and GPIO lines.
SUBSYSTEM==\"gpio\", KERNEL==\"gpiochip*\", GROUP=\"afc-rig\", MODE=\"0660\"
SUBSYSTEM==\"spidev\", KERNEL==\"spidev*\", GROUP=\"afc-rig\", MODE=\"0660\"
SUBSYSTEM==\"iio\", ACTION==\"add\", RUN+=\"/bin/sh -c 'chgrp -R afc-rig /sys%p; chmod -R g+w /sys%p'\"
";

/// The install script (run as root on the rig PC from the unpacked archive).
pub const INSTALL: &str = r#"#!/bin/sh
# Install afc-rig from this directory. Run as root: sudo ./install.sh
# DESTDIR=/some/dir ./install.sh stages the same tree under /some/dir without
# root: no service user, no ownership, no udev or systemd reload.
set -eu
here=$(cd "$(dirname "$0")" && pwd)
root=${DESTDIR:-}
if [ -z "$root" ]; then
    getent group afc-rig >/dev/null || groupadd --system afc-rig
    id -u afc-rig >/dev/null 2>&1 || useradd --system --gid afc-rig --home-dir /var/lib/afc-rig --shell /usr/sbin/nologin afc-rig
    owner="-o afc-rig -g afc-rig"
else
    echo "staging under DESTDIR=$root (no user, no ownership, no reloads)"
    owner=""
fi
install -d -m 0755 "$root/opt/afc-rig/bin"
install -m 0755 "$here/bin/afc-rig" "$root/opt/afc-rig/bin/afc-rig"
install -m 0644 "$here/README-rig.md" "$root/opt/afc-rig/README-rig.md"
# shellcheck disable=SC2086 # $owner is two options or nothing
install -d $owner -m 0755 "$root/var/lib/afc-rig" "$root/var/log/afc-rig"
install -d -m 0755 "$root/etc/afc-rig" "$root/etc/afc-rig/scenarios"
# Configs: never overwrite what the rig already has (its rig.toml and its
# calibration are its own); new versions land beside them as *.new.
for f in "$here"/configs/*.toml "$here"/configs/scenarios/*.toml; do
    rel=${f#"$here"/configs/}
    dst=$root/etc/afc-rig/$rel
    if [ -e "$dst" ]; then
        cmp -s "$f" "$dst" || install -m 0644 "$f" "$dst.new"
    else
        install -m 0644 "$f" "$dst"
    fi
done
install -d -m 0755 "$root/etc/systemd/system" "$root/etc/udev/rules.d"
install -m 0644 "$here/systemd/afc-rig.service" "$root/etc/systemd/system/afc-rig.service"
install -m 0644 "$here/udev/60-afc-rig.rules" "$root/etc/udev/rules.d/60-afc-rig.rules"
if [ -z "$root" ]; then
    chown afc-rig:afc-rig /etc/afc-rig /etc/afc-rig/calibration.toml 2>/dev/null || true
    udevadm control --reload-rules 2>/dev/null && udevadm trigger 2>/dev/null || true
    systemctl daemon-reload 2>/dev/null || true
fi
echo "installed. Next: edit /etc/afc-rig/rig.toml, run"
echo "  sudo -u afc-rig /opt/afc-rig/bin/afc-rig --dry-run --configs /etc/afc-rig"
echo "  sudo -u afc-rig /opt/afc-rig/bin/afc-rig calibrate --configs /etc/afc-rig"
echo "then: sudo systemctl start afc-rig   (journalctl -u afc-rig -f)"
"#;

/// Lay out the deployment directory `stage` from a built binary and a config
/// directory. Returns the files written (relative paths).
pub fn stage(
    stage: &Path,
    binary: &Path,
    configs: &Path,
    readme: &str,
    mode: &ServiceMode,
) -> Result<Vec<PathBuf>> {
    if stage.exists() {
        std::fs::remove_dir_all(stage).with_context(|| format!("clearing {}", stage.display()))?;
    }
    let mut files = Vec::new();
    let mut put = |rel: &str, bytes: &[u8], exec: bool| -> Result<()> {
        let p = stage.join(rel);
        if let Some(d) = p.parent() {
            std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
        }
        std::fs::write(&p, bytes).with_context(|| format!("writing {}", p.display()))?;
        if exec {
            use std::os::unix::fs::PermissionsExt;
            std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o755))?;
        }
        files.push(PathBuf::from(rel));
        Ok(())
    };
    let bin = std::fs::read(binary)
        .with_context(|| format!("reading the binary {}", binary.display()))?;
    put("bin/afc-rig", &bin, true)?;
    put("systemd/afc-rig.service", unit(mode).as_bytes(), false)?;
    put("udev/60-afc-rig.rules", UDEV.as_bytes(), false)?;
    put("install.sh", INSTALL.as_bytes(), true)?;
    put("README-rig.md", readme.as_bytes(), false)?;
    for sub in ["", "scenarios"] {
        let dir = configs.join(sub);
        let mut names: Vec<PathBuf> = std::fs::read_dir(&dir)
            .with_context(|| format!("reading {}", dir.display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "toml"))
            .collect();
        names.sort();
        for p in names {
            let rel = Path::new("configs")
                .join(sub)
                .join(p.file_name().unwrap_or_default());
            let bytes = std::fs::read(&p).with_context(|| format!("reading {}", p.display()))?;
            put(&rel.to_string_lossy(), &bytes, false)?;
        }
    }
    Ok(files)
}

fn run_cmd(c: &mut Command) -> Result<()> {
    let what = format!("{c:?}");
    let s = c.status().with_context(|| format!("starting {what}"))?;
    if !s.success() {
        bail!("{what} failed ({s})");
    }
    Ok(())
}

/// The workspace root: the parent of xtask's own manifest directory, so the
/// task finds the tree wherever it is started from.
pub fn workspace_root() -> PathBuf {
    let xtask = Path::new(env!("CARGO_MANIFEST_DIR"));
    xtask.parent().unwrap_or(xtask).to_path_buf()
}

/// Where cargo puts the build: `CARGO_TARGET_DIR` (`target_dir_env`) if set
/// and not empty, a relative one taken from the workspace root (the build runs
/// there), else `target/` in the workspace root.
pub fn target_dir(workspace: &Path, target_dir_env: Option<std::ffi::OsString>) -> PathBuf {
    match target_dir_env.filter(|v| !v.is_empty()) {
        Some(v) => workspace.join(PathBuf::from(v)),
        None => workspace.join("target"),
    }
}

/// The release binary's path in `target` for `triple` (None: the host).
pub fn built_binary(target: &Path, triple: Option<&str>) -> PathBuf {
    match triple {
        Some(t) => target.join(t).join("release/afc-rig"),
        None => target.join("release/afc-rig"),
    }
}

/// The operator guide's "Running on a rig" section (`docs/operator.md`),
/// shipped as README-rig.md.
fn readme_section(workspace: &Path) -> String {
    let guide = std::fs::read_to_string(workspace.join("docs/operator.md")).unwrap_or_default();
    section(&guide)
}

fn section(readme: &str) -> String {
    match readme.find("## Running on a rig") {
        Some(i) => {
            let rest = &readme[i..];
            // Up to and with the newline before the next `## ` heading.
            let end = rest[3..].find("\n## ").map(|e| e + 4).unwrap_or(rest.len());
            rest[..end].to_string()
        }
        None => "See docs/rig.md in the source tree.\n".into(),
    }
}

/// Entry point.
pub fn run(args: DeployArgs) -> Result<()> {
    let mode = ServiceMode::from_args(&args.host_stream)?;
    let target = args.target.clone();
    let workspace = workspace_root();
    let target_root = target_dir(&workspace, std::env::var_os("CARGO_TARGET_DIR"));
    let binary = match &args.binary {
        Some(b) => b.clone(),
        None => build_release(&workspace, &target_root, target.as_deref())?,
    };
    let configs = args
        .configs
        .clone()
        .unwrap_or_else(|| workspace.join("configs"));
    let triple = target.unwrap_or_else(|| format!("{}-linux", std::env::consts::ARCH));
    let version = env!("CARGO_PKG_VERSION");
    let name = format!("afc-rig-{version}-{triple}");
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| target_root.join("deploy"));
    let dir = out.join(&name);
    let files = stage(&dir, &binary, &configs, &readme_section(&workspace), &mode)?;
    let archive = out.join(format!("{name}.tar.gz"));
    run_cmd(
        Command::new("tar")
            .arg("-czf")
            .arg(&archive)
            .arg("-C")
            .arg(&out)
            .arg(&name),
    )?;
    println!("{} ({} files):", archive.display(), files.len());
    for f in &files {
        println!("  {name}/{}", f.display());
    }
    if let Some(host) = &args.host {
        install(host, &archive, &name)?;
    }
    Ok(())
}

/// Build the rig binary in release for `target` (the host's when None)
/// from the workspace root; its path under `target_root`.
fn build_release(workspace: &Path, target_root: &Path, target: Option<&str>) -> Result<PathBuf> {
    let mut c = Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()));
    // From the workspace root, so a relative CARGO_TARGET_DIR means
    // the same directory to cargo as to `target_dir`.
    c.current_dir(workspace)
        .args(["build", "--release", "-p", "afc-rig", "--bin", "afc-rig"]);
    if let Some(t) = target {
        c.args(["--target", t]);
    }
    run_cmd(&mut c)?;
    Ok(built_binary(target_root, target))
}

/// Copy `archive` (the package `name`) to `host` and run its installer
/// there.
fn install(host: &str, archive: &Path, name: &str) -> Result<()> {
    let remote = format!("/tmp/{name}.tar.gz");
    run_cmd(
        Command::new("scp")
            .arg(archive)
            .arg(format!("{host}:{remote}")),
    )?;
    run_cmd(Command::new("ssh").arg(host).arg(format!(
        "set -e; cd /tmp && tar -xzf {remote} && sudo /tmp/{name}/install.sh"
    )))?;
    println!("installed on {host}");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn target_dir_honours_cargo_target_dir() {
        let ws = Path::new("/src/afc");
        assert_eq!(target_dir(ws, None), Path::new("/src/afc/target"));
        assert_eq!(
            target_dir(ws, Some("".into())),
            Path::new("/src/afc/target")
        );
        assert_eq!(
            target_dir(ws, Some("/scratch/t".into())),
            Path::new("/scratch/t")
        );
        assert_eq!(
            target_dir(ws, Some("build/t".into())),
            Path::new("/src/afc/build/t")
        );
        assert_eq!(
            built_binary(Path::new("/t"), Some("aarch64-unknown-linux-gnu")),
            Path::new("/t/aarch64-unknown-linux-gnu/release/afc-rig")
        );
        assert_eq!(
            built_binary(Path::new("/t"), None),
            Path::new("/t/release/afc-rig")
        );
    }

    #[test]
    fn the_readme_section_comes_from_the_workspace_root() {
        assert!(workspace_root().join("Cargo.toml").is_file());
        assert!(workspace_root().join("xtask").is_dir());
        let s = readme_section(&workspace_root());
        assert!(s.starts_with("## Running on a rig"), "{s}");
        assert!(!s[3..].contains("\n## "), "one section only: {s}");
        assert_eq!(
            section("# T\n## A\na\n## Running on a rig\nr\n## B\nb\n"),
            "## Running on a rig\nr\n"
        );
        assert!(section("no such section").contains("docs/rig.md"));
    }

    #[test]
    fn stage_lays_out_everything_a_rig_needs() {
        let d = tempfile::tempdir().unwrap();
        let bin = d.path().join("fake-afc-rig");
        std::fs::write(&bin, b"#!/bin/sh\n").unwrap();
        let configs = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs");
        let scenario = ServiceMode::from_args(&None).unwrap();
        let files = stage(&d.path().join("stage"), &bin, &configs, "readme", &scenario).unwrap();
        for f in [
            "bin/afc-rig",
            "install.sh",
            "systemd/afc-rig.service",
            "udev/60-afc-rig.rules",
            "configs/rig.toml",
            "configs/calibration.toml",
            "configs/geometry.toml",
            "configs/scenarios/paper-sine-1ms.toml",
        ] {
            assert!(
                files.iter().any(|p| p == Path::new(f)),
                "{f} missing: {files:?}"
            );
            assert!(d.path().join("stage").join(f).exists());
        }
        // The unit carries the RT and memlock limits and does not restart after a fault.
        let written =
            std::fs::read_to_string(d.path().join("stage/systemd/afc-rig.service")).unwrap();
        assert_eq!(written, unit(&scenario));
        let unit = written;
        assert!(unit.contains(
            "\nExecStart=/opt/afc-rig/bin/afc-rig run --configs /etc/afc-rig --scenario paper-sine-1ms --log /var/log/afc-rig/run.csv\n"
        ));
        assert!(unit.contains("LimitRTPRIO=99") && unit.contains("LimitMEMLOCK=infinity"));
        assert!(unit.contains("\nRestart=no\n"));
        assert!(!unit.contains('{'), "a placeholder left: {unit}");
        // systemd's stop is the loop's operator stop, with time to park.
        assert!(unit.contains("KillSignal=SIGTERM") && unit.contains("TimeoutStopSec=60"));
        // After any stop, the outputs are made safe by the binary's `safe`.
        assert!(
            unit.contains("\nExecStopPost=/opt/afc-rig/bin/afc-rig safe --configs /etc/afc-rig\n")
        );
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(d.path().join("stage/install.sh"))
            .unwrap()
            .permissions()
            .mode();
        assert_eq!(mode & 0o111, 0o111);
        // The install script is valid sh.
        let ok = Command::new("sh")
            .arg("-n")
            .arg(d.path().join("stage/install.sh"))
            .status()
            .unwrap();
        assert!(ok.success());
    }

    #[test]
    fn the_unit_can_run_a_host_stream() {
        for (arg, exec) in [
            (Some(None), "--host --log"),
            (
                Some(Some("127.0.0.1:7401".to_string())),
                "--host 127.0.0.1:7401 --log",
            ),
        ] {
            let mode = ServiceMode::from_args(&arg).unwrap();
            let u = unit(&mode);
            let line = u.lines().find(|l| l.starts_with("ExecStart=")).unwrap();
            assert_eq!(
                line,
                format!(
                    "ExecStart=/opt/afc-rig/bin/afc-rig run --configs /etc/afc-rig {exec} /var/log/afc-rig/run.csv"
                )
            );
            assert!(!line.contains("--scenario"));
            // Ready for the next session after a clean park, never after a fault.
            assert!(u.contains("\nRestart=on-success\n") && !u.contains("\nRestart=no\n"));
            // The same safety as the scenario's unit.
            assert!(
                u.contains("\nExecStopPost=/opt/afc-rig/bin/afc-rig safe --configs /etc/afc-rig\n")
            );
            assert!(u.contains("KillSignal=SIGTERM") && u.contains("LimitRTPRIO=99"));
            assert!(!u.contains('{'), "a placeholder left: {u}");
        }
        let e = ServiceMode::from_args(&Some(Some("localhost".into()))).unwrap_err();
        assert!(
            format!("{e:#}").contains("--host-stream localhost"),
            "{e:#}"
        );
    }
}
