//! `afc-rig accept --tests omct` through the unmodified binary against the
//! simulated IIO tree (`afc-rig serve-sim`, lock-step), on a reduced
//! selection (the heave test at three of the OMCT's frequencies, a few
//! seconds of wall time each):
//!
//! - the verdict follows the criterion recomputed from `omct.json`'s own
//!   curve, and the exit code follows the verdict (0 on a pass, 3 on a fail,
//!   naming the test);
//! - on the plant's truth (`tree/truth.csv`): one enabled stretch per run,
//!   the enable line off at the end, every valve code within +-10 V, every
//!   true leg inside its stroke, and the true legs moving at the dwell's
//!   frequency;
//! - the rig's figures, computed from the LVDTs' pose, agree with the same
//!   analysis of the plant's true pose over the same periods (aligned on
//!   the run's `--traces` recording) within [`GAIN_TOL_DB`] and
//!   [`PHASE_TOL_DEG`]: what the rig measures is what the platform did.

mod common;

use std::path::Path;

use common::{Truth, configs, workdir};
use motion_accept::input::Dwell;
use motion_accept::omct;
use stewart_kin::Vector6;

/// The OMCT test run: 6, heave (input and output channel 2).
const TEST: &str = "6";
const CHANNEL: usize = 2;
/// The frequencies run, rad/s: three of the OMCT's twelve.
const FREQS: &str = "2.512,6.310,15.849";
/// The rig's figures against the truth's: gain, dB (the nominal
/// calibration against the plant's LVDTs and their noise; a tenth of the
/// criterion's 1 dB) ...
const GAIN_TOL_DB: f64 = 0.1;
/// ... and phase, deg (a fifth of the criterion's 15 deg).
const PHASE_TOL_DEG: f64 = 3.0;

/// A run's `--traces` recording: scenario times and measured poses.
struct RunTrace {
    w: f64,
    t_s: Vec<f64>,
    measured: Vec<Vector6>,
}

fn read_trace(path: &Path, w: f64) -> RunTrace {
    let log = common::Log::read(path);
    let t = log.col("t_s");
    let q0 = log.col("measured_x");
    RunTrace {
        w,
        t_s: log.rows.iter().map(|r| r[t]).collect(),
        measured: log
            .rows
            .iter()
            .map(|r| Vector6::from_fn(|i, _| r[q0 + i]))
            .collect(),
    }
}

/// The truth's true poses.
fn true_poses(truth: &Truth) -> Vec<Vector6> {
    let c = truth.col("true_x_m");
    truth
        .rows
        .iter()
        .map(|r| Vector6::from_fn(|i, _| r[c + i]))
        .collect()
}

/// The truth row where `tr`'s recording starts: the offset that matches its
/// measured heave to the true heave best (coarse every 20 samples, then
/// every row near the best).
fn align(tr: &RunTrace, truth: &[Vector6]) -> usize {
    let n = tr.measured.len();
    assert!(truth.len() > n, "the truth is shorter than a run");
    let cost = |o: usize, step: usize| -> f64 {
        (0..n)
            .step_by(step)
            .map(|k| (tr.measured[k][2] - truth[o + k][2]).powi(2))
            .sum()
    };
    let last = truth.len() - n;
    let c = (0..last)
        .step_by(10)
        .min_by(|&a, &b| cost(a, 20).total_cmp(&cost(b, 20)))
        .unwrap();
    (c.saturating_sub(10)..(c + 11).min(last))
        .min_by(|&a, &b| cost(a, 1).total_cmp(&cost(b, 1)))
        .unwrap()
}

/// How much each leg lengthens per metre of heave at home (central
/// difference of the inverse kinematics over +-1 mm).
fn legs_per_heave() -> [f64; 6] {
    let setup = afc::Setup::load(configs()).unwrap();
    let g = setup.geometry();
    let home = g.home().to_vector();
    let at = |dz: f64| {
        let mut q = home;
        q[2] += dz;
        g.inverse_kinematics(&stewart_kin::Pose::from_vector(&q))
            .unwrap()
            .lengths_m
    };
    let (up, down) = (at(1e-3), at(-1e-3));
    std::array::from_fn(|i| (up[i] - down[i]) / 2e-3)
}

/// The criterion of `motion_accept::omct::Curve::verdict`, recomputed from
/// a curve of `omct.json`.
fn meets_criterion(c: &serde_json::Value) -> bool {
    let f = |k: &str| -> Vec<f64> {
        c[k].as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap_or(f64::NAN))
            .collect()
    };
    let (g, p, r) = (f("gain_db"), f("phase_deg"), f("residual"));
    let (rg, rp) = (f("reference_gain_db"), f("reference_phase_deg"));
    let floor = c["reference_peak_db"].as_f64().unwrap() + 20.0 * omct::JUDGED_SHARE.log10();
    let judged: Vec<usize> = (0..g.len()).filter(|&k| rg[k] >= floor).collect();
    !judged.is_empty()
        && judged.iter().all(|&k| {
            let dp = (p[k] - rp[k] + 180.0).rem_euclid(360.0) - 180.0;
            r[k] <= omct::RESIDUAL_MAX
                && (g[k] - rg[k]).abs() <= omct::GAIN_TOL_DB
                && dp.abs() <= omct::PHASE_TOL_DEG
        })
}

/// The truth: one enabled stretch per run (`runs` of them), the enable off
/// at the end, valve codes in range, the true legs inside their stroke.
fn assert_outputs_safe(truth: &Truth, runs: usize) {
    let live: Vec<bool> = truth
        .rows
        .iter()
        .map(|r| truth.get(r, "valves_live") != 0.0)
        .collect();
    let stretches = live.windows(2).filter(|w| !w[0] && w[1]).count() + usize::from(live[0]);
    assert_eq!(stretches, runs, "enabled stretches");
    assert!(!live.last().unwrap(), "the enable line is on at the end");
    for r in &truth.rows {
        for i in 1..=6 {
            let v = truth.get(r, &format!("valve_v_{i}"));
            assert!(
                v.abs() <= 10.0 + 20.0 / 65536.0,
                "tick {}: valve {i} at {v} V",
                r[0]
            );
        }
    }
    truth.assert_inside([1.0, 1.6]);
}

/// The true legs move at the dwell's frequency, each by the heave the rig
/// measured (its gain `g_rig` over w^2, per unit of the cue) times the
/// leg's share of the heave, to 5 %; the run `tr` starts at the truth's row
/// `o`. Returns the dwell.
fn assert_legs_follow(truth: &Truth, tr: &RunTrace, o: usize, g_rig: f64) -> Dwell {
    let w = tr.w;
    let (d, _) = omct::dwell(CHANNEL, w);
    let (a, b) = omct::window(&d);
    let idx: Vec<usize> = (0..tr.t_s.len())
        .filter(|&i| tr.t_s[i] >= a && tr.t_s[i] < b)
        .collect();
    let t: Vec<f64> = idx.iter().map(|&i| tr.t_s[i]).collect();
    let cmd: Vec<f64> = idx.iter().map(|&i| d.at(tr.t_s[i]).0).collect();
    let heave_per_cue = 10f64.powf(g_rig / 20.0) / (w * w);
    for (leg, share) in legs_per_heave().iter().enumerate() {
        let l: Vec<f64> = idx
            .iter()
            .map(|&i| truth.legs(&truth.rows[o + i])[leg])
            .collect();
        let (g_leg, _, res) = motion_accept::analysis::dwell_response(&t, &cmd, &l, d.f_hz);
        let want = heave_per_cue * share;
        assert!(
            (g_leg / want - 1.0).abs() < 0.05 && res < omct::RESIDUAL_MAX,
            "{w} rad/s: leg {} {g_leg:.4e} m per m/s^2 (residual {res:.3}), the measured heave gives {want:.4e}",
            leg + 1
        );
    }
    d
}

#[test]
fn the_omct_on_the_simulated_rig_measures_what_the_platform_did() {
    let dir = workdir();
    let out_dir = dir.path().join("accept");
    let args = [
        "--tests",
        "omct",
        "--omct-tests",
        TEST,
        "--omct-freqs",
        FREQS,
        "--no-plots",
        "--traces",
    ];
    let (server, out) = common::accept_served(dir.path(), &args);
    common::finish(server);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    eprintln!("{stdout}\n{stderr}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("omct.json")).unwrap()).unwrap();

    // The verdict follows the criterion; the exit code follows the verdict.
    let curve = &json["reports"][0]["curves"][0];
    assert_eq!(curve["test"]["number"], 6, "{json}");
    let verdict = &json["verdicts"][0];
    let pass = meets_criterion(curve);
    assert_eq!(verdict["pass"], pass, "{verdict}\n{curve}");
    assert_eq!(json["all_pass"], pass, "{json}");
    assert_eq!(
        out.status.code(),
        Some(if pass { 0 } else { 3 }),
        "{stderr}"
    );
    if !pass {
        assert!(
            stderr.contains("failed their criterion") && stderr.contains("OMCT 6"),
            "{stderr}"
        );
    }

    let truth = Truth::read(dir.path());
    let freqs: Vec<f64> = FREQS.split(',').map(|s| s.parse().unwrap()).collect();
    assert_outputs_safe(&truth, freqs.len());

    // The rig's figures against the truth's over the same periods.
    let poses = true_poses(&truth);
    let params = washout::WashoutParams::load(configs().join("washout.toml")).unwrap();
    let period = 1e-3;
    let gains = curve["gain_db"].as_array().unwrap();
    let phases = curve["phase_deg"].as_array().unwrap();
    for (k, &w) in freqs.iter().enumerate() {
        let path = out_dir.join(format!("omct-{}-{w:.3}.csv", omct::CHANNELS[CHANNEL]));
        let tr = read_trace(&path, w);
        let o = align(&tr, &poses);
        let q = &poses[o..o + tr.measured.len()];
        let g_rig = gains[k].as_f64().unwrap();
        let d = assert_legs_follow(&truth, &tr, o, g_rig);
        let delivered =
            omct::delivered_from_poses(q, period, &params.reference_point_m, params.gravity_m_s2);
        let p = omct::measure(&d, CHANNEL, &tr.t_s, &delivered, period);
        let (g_true, ph_true) = (20.0 * p.gain.log10(), p.phase_rad.to_degrees());
        let ph_rig = phases[k].as_f64().unwrap();
        let dp = (ph_rig - ph_true + 180.0).rem_euclid(360.0) - 180.0;
        eprintln!(
            "{w} rad/s: rig {g_rig:.3} dB {ph_rig:.2} deg, truth {g_true:.3} dB {ph_true:.2} deg (residual {:.3})",
            p.residual
        );
        assert!((g_rig - g_true).abs() <= GAIN_TOL_DB, "{w} rad/s gain");
        assert!(dp.abs() <= PHASE_TOL_DEG, "{w} rad/s phase");
    }
}
