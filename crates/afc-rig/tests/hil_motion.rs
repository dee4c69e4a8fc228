//! `afc-rig run --motion FILE` through the unmodified binary against the
//! simulated IIO tree (`afc-rig serve-sim`, lock-step): a trajectory file is
//! played shaped and tracked, and a bad file is refused before the rig is
//! touched, naming its line. (The host stream, `run --host`: hil_host.rs.)

mod common;

use std::path::Path;
use std::process::Output;

use common::{Log, configs, serve, workdir};

fn run(dir: &Path, file: &Path) -> Output {
    let log = dir.join("run.csv");
    common::afc_rig(
        &[
            "run",
            "--motion",
            file.to_str().unwrap(),
            "--log",
            log.to_str().unwrap(),
            "--model-error",
            "0.2",
        ],
        &dir.join("tree/rig.toml"),
    )
}

/// 3 s of heave and roll at irregular timestamps, starting at home.
fn file_rows() -> Vec<String> {
    let mut rows = vec!["time_s, x_m, y_m, z_m, roll_deg, pitch_deg, yaw_deg".to_string()];
    let (mut t, mut k) = (0.0_f64, 0);
    while t < 3.0 {
        let z = 1.17 + 0.03 * (std::f64::consts::TAU * 0.5 * t).sin();
        let roll = 1.5 * (std::f64::consts::TAU * 0.4 * t).sin();
        rows.push(format!("{t:.4}, 0.0, 0.0, {z:.6}, {roll:.5}, 0.0, 0.0"));
        t += 0.04 + 0.03 * f64::from((k * 3) % 4) / 3.0;
        k += 1;
    }
    rows
}

#[test]
fn a_trajectory_file_is_played_shaped_and_tracked_through_the_binary() {
    let dir = workdir();
    let file = dir.path().join("heave-roll.csv");
    std::fs::write(&file, file_rows().join("\n") + "\n").unwrap();
    let server = serve(dir.path(), &configs());
    let out = run(dir.path(), &file);
    let mut server = server;
    let _ = server.kill();
    let _ = server.wait();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let log = Log::read(&dir.path().join("run.csv"));
    let (z, roll, phase) = (
        log.col("ref_z_m"),
        log.col("ref_roll_rad"),
        log.col("phase"),
    );
    let legs: Vec<(usize, usize)> = (1..=6)
        .map(|i| {
            (
                log.col(&format!("leg_ref_m_{i}")),
                log.col(&format!("leg_meas_m_{i}")),
            )
        })
        .collect();
    let (mut zmin, mut zmax, mut rmax) = (f64::MAX, f64::MIN, 0.0_f64);
    let (mut sq, mut n) = (0.0, 0);
    for f in &log.rows {
        if !f[z].is_finite() {
            continue;
        }
        // The file's range while it plays (not the approach or the park ramp).
        if f[phase] == 2.0 {
            zmin = zmin.min(f[z]);
            zmax = zmax.max(f[z]);
            rmax = rmax.max(f[roll].abs());
        }
        for &(r, m) in &legs {
            let e_mm = (f[m] - f[r]) * 1e3;
            if e_mm.is_finite() {
                sq += e_mm * e_mm;
                n += 1;
            }
        }
    }
    let rms = (sq / f64::from(n.max(1))).sqrt();
    // The same figure as hil_host.rs's (the same motion from a host): from
    // 1 s into the file, while it plays.
    let t = log.col("t_loop_s");
    let playing: Vec<&Vec<f64>> = log.rows.iter().filter(|r| r[phase] == 2.0).collect();
    let t0 = playing.first().map_or(0.0, |r| r[t]);
    let (mut sq2, mut n2) = (0.0, 0.0);
    for f in playing.iter().filter(|r| r[t] > t0 + 1.0) {
        for &(r, m) in &legs {
            sq2 += ((f[m] - f[r]) * 1e3).powi(2);
            n2 += 1.0;
        }
    }
    let playing_rms = (sq2 / f64::max(n2, 1.0)).sqrt();
    eprintln!(
        "afc-rig run --motion: reference z {zmin:.4}..{zmax:.4} m, |roll| <= {rmax:.4} rad while the file plays; leg error RMS {rms:.3} mm over the run, {playing_rms:.3} mm from 1 s into the file"
    );
    // The file's heave (+-30 mm about 1.17 m) and roll (1.5 deg) reached the reference.
    assert!(zmax > 1.195 && zmin < 1.145, "{zmin} {zmax}");
    assert!(rmax > 0.02 && rmax < 0.03, "{rmax}");
    assert!(rms < 3.0, "leg error RMS {rms} mm");
}

#[test]
fn a_bad_file_is_refused_before_the_rig_is_touched() {
    let dir = workdir();
    let mut rows = file_rows();
    rows[12] = rows[12].replacen(", 0.0, 0.0,", ", nan, 0.0,", 1);
    let file = dir.path().join("bad.csv");
    std::fs::write(&file, rows.join("\n") + "\n").unwrap();
    // No plant served: the refusal comes before the rig is opened.
    let out = common::afc_rig(
        &["run", "--motion", file.to_str().unwrap()],
        &dir.path().join("rig.toml"),
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("refused before any motion"), "{err}");
    assert!(err.contains(&format!("{}:13:", file.display())), "{err}");
}
