//! `cargo xtask sim --motion FILE` as a user meets it: a bad file (a
//! missing column, a NaN, time not increasing, an unreachable row, a row too
//! fast for the shaping limits) is refused before anything runs, naming its
//! line, with a non-zero exit and no run written; a valid file with irregular
//! timestamps, and a shipped example, track. `sim --cueing FILE`: a vehicle
//! recording through a vehicle class's washout reports its cue figures.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const XTASK: &str = env!("CARGO_BIN_EXE_xtask");

fn configs() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs")
}

fn sim(file: &Path, out: &Path) -> Output {
    Command::new(XTASK)
        .args([
            "sim",
            "--no-plots",
            "--controller",
            "afc",
            "--json",
            "--motion",
        ])
        .arg(file)
        .arg("--configs")
        .arg(configs())
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

/// Heave about home at irregular timestamps (steps of 37-83 ms), 4 s.
fn irregular_rows() -> Vec<String> {
    let mut rows = vec!["time_s, x_m, y_m, z_m, roll_deg, pitch_deg, yaw_deg".to_string()];
    let mut t = 0.0;
    let mut k = 0;
    while t < 4.0 {
        let z = 1.17 + 0.04 * (std::f64::consts::TAU * 0.4 * t).sin();
        let roll = 2.0 * (std::f64::consts::TAU * 0.3 * t).sin();
        rows.push(format!("{t:.4}, 0.0, 0.0, {z:.6}, {roll:.5}, 0.0, 0.0"));
        t += 0.037 + 0.046 * f64::from((k * 7) % 5) / 4.0;
        k += 1;
    }
    rows
}

#[test]
fn bad_files_are_refused_before_motion_with_their_line() {
    let dir = tempfile::tempdir().unwrap();
    let good = irregular_rows();
    // (what, edit of the rows, the line named: header is line 1, row i is line i + 1)
    // The spline is global: a row that leaves the workspace or is too fast
    // can make the interval before it fail first, so the row before is named.
    type Edit = Box<dyn Fn(&mut Vec<String>)>;
    let cases: Vec<(&str, Edit, &[usize], &str)> = vec![
        (
            "missing column",
            Box::new(|r| r[0] = "time_s, x_m, y_m, z_m, roll_deg, pitch_deg".into()),
            &[1],
            "missing column `yaw",
        ),
        (
            "NaN",
            Box::new(|r| r[10] = r[10].replacen(", 0.0, 0.0,", ", NaN, 0.0,", 1)),
            &[11],
            "NaN",
        ),
        (
            "time not increasing",
            Box::new(|r| {
                let prev: Vec<String> = r[20].split(',').map(String::from).collect();
                let mut row: Vec<String> = r[21].split(',').map(String::from).collect();
                row[0] = prev[0].clone();
                r[21] = row.join(",");
            }),
            &[22],
            "does not increase",
        ),
        (
            "unreachable row",
            Box::new(|r| {
                // From row 30 on, heave climbs 0.2 m/s past the top of the stroke.
                let t30: f64 = r[30].split(',').next().unwrap().parse().unwrap();
                for row in r.iter_mut().skip(30) {
                    let mut f: Vec<String> = row.split(',').map(String::from).collect();
                    let t: f64 = f[0].parse().unwrap();
                    let z: f64 = f[3].trim().parse().unwrap();
                    f[3] = format!(" {:.6}", z + 0.2 * (t - t30));
                    *row = f.join(",");
                }
            }),
            &[],
            "stroke",
        ),
        (
            "too fast",
            Box::new(|r| {
                // 80 mm of surge within one ~50 ms interval (> 0.75 m/s).
                let mut row: Vec<String> = r[40].split(',').map(String::from).collect();
                row[1] = " 0.08".into();
                r[40] = row.join(",");
            }),
            // Row 41 is the jump; the natural spline's curvature rings back
            // over a few intervals, so the first too-fast interval is earlier
            // (measured: line 38, acceleration).
            &[37, 38, 39, 40, 41],
            "exceeds the limit",
        ),
    ];
    for (what, edit, lines, words) in cases {
        let mut rows = good.clone();
        edit(&mut rows);
        let file = dir.path().join(format!("{}.csv", what.replace(' ', "-")));
        std::fs::write(&file, rows.join("\n") + "\n").unwrap();
        let out = dir.path().join(what.replace(' ', "-"));
        let o = sim(&file, &out);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{what}: accepted");
        assert!(err.contains("refused before any motion"), "{what}: {err}");
        assert!(err.contains(words), "{what}: {err}");
        let lines: Vec<usize> = if lines.is_empty() {
            // The rows whose heave is near the top of the stroke (0.87 -> 1.47 m
            // at zero attitude; the roll, the 10 mm margin and the heave sine shift it).
            (1..rows.len())
                .filter(|&i| {
                    let z: f64 = rows[i].split(',').nth(3).unwrap().trim().parse().unwrap();
                    (1.38..1.53).contains(&z)
                })
                .map(|i| i + 1)
                .collect()
        } else {
            lines.to_vec()
        };
        let named = lines
            .iter()
            .any(|l| err.contains(&format!("{}:{l}:", file.display())));
        assert!(named, "{what}: expected one of lines {lines:?} in {err}");
        assert!(!out.exists(), "{what}: a run was written");
    }
}

fn leg_rms_mm(stdout: &[u8]) -> (f64, f64, bool) {
    let v: serde_json::Value = serde_json::from_slice(stdout).unwrap();
    let m = &v[0];
    (
        m["leg_error_rms_mm"].as_f64().unwrap(),
        m["saturation_fraction"].as_f64().unwrap(),
        m["completed"].as_bool().unwrap(),
    )
}

#[test]
fn an_irregular_file_and_a_shipped_example_track() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("irregular.csv");
    std::fs::write(&file, irregular_rows().join("\n") + "\n").unwrap();
    let o = sim(&file, &dir.path().join("irregular"));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (rms, sat, done) = leg_rms_mm(&o.stdout);
    eprintln!("irregular file: leg error RMS {rms:.3} mm, saturation {sat}");
    assert!(done && rms < 2.0 && sat == 0.0, "{rms} {sat}");

    let ship = configs().join("motion/ship-seaway.csv");
    let o = sim(&ship, &dir.path().join("ship"));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (rms, sat, done) = leg_rms_mm(&o.stdout);
    eprintln!("ship-seaway.csv: leg error RMS {rms:.3} mm, saturation {sat}");
    assert!(done && rms < 3.0 && sat == 0.0, "{rms} {sat}");
}

/// `sim --cueing FILE` with a vehicle class's washout: summary.json has the
/// figures a washout is tuned by, per cue channel and per pose axis, all
/// finite and in range; the CSV holds the reference and the true pose, which
/// follow each other; and `--washout` is honoured (the car's set, with the
/// larger surge scale, uses more surge workspace than the generic one).
#[test]
fn a_cueing_run_reports_the_figures_a_washout_is_tuned_by() {
    let run = |washout: &str| {
        let out = tempfile::tempdir().unwrap();
        let o = Command::new(XTASK)
            .args(["sim", "--no-plots", "--controller", "adaptive", "--cueing"])
            .arg(configs().join("cueing/car-braking-lane-change.csv"))
            .arg("--washout")
            .arg(configs().join(washout))
            .arg("--configs")
            .arg(configs())
            .arg("--out")
            .arg(out.path())
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&o.stdout).into_owned();
        assert!(
            o.status.success(),
            "{text}{}",
            String::from_utf8_lossy(&o.stderr)
        );
        let dir = out.path().join("cueing");
        let s = std::fs::read_to_string(dir.join("summary.json")).unwrap();
        let v: serde_json::Value = serde_json::from_str(&s).unwrap();
        let csv = std::fs::read_to_string(dir.join("adaptive/cues.csv")).unwrap();
        (v[0].clone(), csv)
    };
    let (car, csv) = run("washout/car.toml");
    // No start-up jolt: the runner holds home after its approach, and the
    // washout fades the cue in (at most 3 m/s^2 in the first second).
    let startup = car["startup_specific_force_max_mps2"].as_f64().unwrap();
    assert!(
        startup < 3.0,
        "start-up specific-force error {startup} m/s^2"
    );
    // The tracking the cue asked of the legs, from the plant's truth: under
    // the LVDTs' calibration error of calibration.toml (about 2 mm), not 0.
    let legs = car["true_leg_error_rms_mm"].as_f64().unwrap();
    assert!(legs > 0.0 && legs < 3.0, "true leg error {legs} mm");
    let channels = car["channels"].as_array().unwrap();
    assert_eq!(channels.len(), 6, "{car}");
    for c in channels {
        for key in ["vehicle_error_rms", "perceived_error_rms", "vibration_rms"] {
            assert!(c[key].as_f64().unwrap().is_finite(), "{c}");
        }
        for key in ["wrong_sign_pct", "spurious_pct"] {
            assert!((0.0..=100.0).contains(&c[key].as_f64().unwrap()), "{c}");
        }
    }
    // The braking's sustained surge cue is delivered only in part (a
    // high-pass, and a tilt at its rate limit); the heave cue nearly whole.
    let ratio = |k: usize| channels[k]["magnitude_ratio"].as_f64().unwrap();
    assert!((0.2..0.8).contains(&ratio(0)), "surge {}", ratio(0));
    assert!((0.8..1.25).contains(&ratio(2)), "heave {}", ratio(2));
    let surge_use = |v: &serde_json::Value| v["workspace"][0]["negative_pct"].as_f64().unwrap();
    for a in car["workspace"].as_array().unwrap() {
        for key in ["positive_pct", "negative_pct"] {
            assert!((0.0..100.0).contains(&a[key].as_f64().unwrap()), "{a}");
        }
    }
    let (generic, _) = run("washout.toml");
    assert!(
        surge_use(&car) > 1.2 * surge_use(&generic),
        "{car}\n{generic}"
    );
    // The true pose follows the shaped reference: per translational axis,
    // the RMS difference under 5 mm (the tracking lag and the LVDT
    // calibration's residual), and on surge, the braking's 0.3 m, under 5 %
    // of the reference's own RMS.
    let mut lines = csv.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| head.iter().position(|h| *h == name).unwrap();
    let pairs: Vec<(usize, usize)> = ["x_m", "y_m", "z_m"]
        .iter()
        .map(|a| (col(&format!("ref_{a}")), col(&format!("true_{a}"))))
        .collect();
    let (mut diff, mut reference, mut rows) = ([0.0; 3], 0.0, 0);
    for line in lines {
        let v: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
        for (k, &(r, t)) in pairs.iter().enumerate() {
            diff[k] += (v[r] - v[t]).powi(2);
        }
        reference += v[pairs[0].0].powi(2);
        rows += 1;
    }
    let rms = |sum: f64| (sum / rows as f64).sqrt();
    for (k, d) in diff.iter().enumerate() {
        assert!(rms(*d) < 5e-3, "axis {k}: {} m", rms(*d));
    }
    assert!(
        rms(diff[0]) < 0.05 * rms(reference),
        "{} {}",
        rms(diff[0]),
        rms(reference)
    );
    assert!(rows > 10_000, "{rows}");
}

/// `sim --cueing` runs through the rig's supervised runner: the paper's PID
/// trips its following-error limit on the car recording (its 0.5 dB gain
/// margin), and the command says so, names what the plant's valve enable and
/// commands were at the end (off, null: the controlled stop's truth), and
/// exits non-zero, while the run that completed is still written.
#[test]
fn a_cueing_run_the_supervisor_stops_is_reported_and_fails_the_command() {
    let out = tempfile::tempdir().unwrap();
    let o = Command::new(XTASK)
        .args(["sim", "--no-plots", "--controller", "pid", "--cueing"])
        .arg(configs().join("cueing/car-braking-lane-change.csv"))
        .arg("--configs")
        .arg(configs())
        .arg("--out")
        .arg(out.path())
        .env("RUST_BACKTRACE", "0")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(
        err.contains("1 of 1 cueing runs did not complete") && err.contains("following error"),
        "{err}"
    );
    assert!(
        err.contains("valve enable off, valve commands at most 0.000 V"),
        "{err}"
    );
    let s = std::fs::read_to_string(out.path().join("cueing/summary.json")).unwrap();
    assert_eq!(
        serde_json::from_str::<serde_json::Value>(&s).unwrap(),
        serde_json::json!([])
    );
}
