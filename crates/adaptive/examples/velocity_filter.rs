//! Lag and noise of the velocity estimators on the paper-sine leg motion.
//!
//! `cargo run --release -p adaptive --example velocity_filter`
//!
//! Signal: 0.10 m amplitude, 0.5 Hz sine (one leg of `paper-sine`). Sensor:
//! LVDT-like, 1 mV RMS white noise on a +-10 V channel read by a 16-bit ADC
//! (0.305 mV LSB), calibrated at 0.03 m/V: 30 um RMS noise plus 9.2 um steps.
//! For each filter and bandwidth: the velocity lag (phase of the fitted
//! fundamental, ms), its gain, the velocity noise RMS (noisy run minus
//! noise-free run) and the total velocity error RMS against the true velocity.

use adaptive::{AlphaBeta, AlphaBetaGamma};
use nalgebra::Vector1;
use std::f64::consts::PI;

#[path = "../tests/common/noise.rs"]
mod noise;
use noise::Noise;

const AMP_M: f64 = 0.10;
const FREQ_HZ: f64 = 0.5;
const GAIN_M_PER_V: f64 = 0.03;
const NOISE_V: f64 = 1e-3;
const LSB_V: f64 = 20.0 / 65536.0;

fn lvdt(x_m: f64, noise: &mut Noise) -> f64 {
    let v = x_m / GAIN_M_PER_V + NOISE_V * noise.gauss();
    (v / LSB_V).round() * LSB_V * GAIN_M_PER_V
}

#[derive(Clone, Copy)]
enum Kind {
    Ab,
    Abg,
    Diff,
}

fn run(kind: Kind, period: f64, bw: f64, noisy: bool) -> Vec<f64> {
    let mut ab = AlphaBeta::<1>::new(period, bw.clamp(1.0, 1.99 / period)).unwrap();
    let mut abg = AlphaBetaGamma::<1>::new(period, bw.clamp(1.0, 1.99 / period)).unwrap();
    let mut noise = Noise(0xD1B5_4A32_D192_ED03);
    let w = 2.0 * PI * FREQ_HZ;
    let n = (20.0 / period) as usize;
    let mut prev = 0.0;
    (0..n)
        .map(|k| {
            let t = k as f64 * period;
            let x = AMP_M * (w * t).sin();
            let z = if noisy { lvdt(x, &mut noise) } else { x };
            match kind {
                Kind::Ab => ab.update(&Vector1::new(z)).1[0],
                Kind::Abg => abg.update(&Vector1::new(z)).1[0],
                Kind::Diff => {
                    let v = if k == 0 { 0.0 } else { (z - prev) / period };
                    prev = z;
                    v
                }
            }
        })
        .collect()
}

fn main() {
    let w = 2.0 * PI * FREQ_HZ;
    println!("0.5 Hz, 0.10 m sine; LVDT 1 mV RMS + 16-bit ADC at 0.03 m/V (30 um RMS)");
    println!(
        "{:>8} {:>6} {:>9} {:>9} {:>7} {:>12} {:>12}",
        "period", "filter", "bw rad/s", "lag ms", "gain", "noise mm/s", "error mm/s"
    );
    for period in [0.01, 0.001] {
        for (kind, name) in [(Kind::Diff, "diff"), (Kind::Ab, "ab"), (Kind::Abg, "abg")] {
            let bws: &[f64] = match kind {
                Kind::Diff => &[0.0],
                _ => &[30.0, 60.0, 100.0, 130.0, 190.0, 300.0, 600.0],
            };
            for &bw in bws {
                if bw * period >= 2.0 {
                    continue;
                }
                let clean = run(kind, period, bw, false);
                let noisy = run(kind, period, bw, true);
                // Fit the last 10 s.
                let start = clean.len() / 2;
                let (mut scc, mut sss, mut scs, mut svc, mut svs) = (0.0, 0.0, 0.0, 0.0, 0.0);
                let (mut noise2, mut err2) = (0.0, 0.0);
                for k in start..clean.len() {
                    let t = k as f64 * period;
                    let (c, s) = ((w * t).cos(), (w * t).sin());
                    scc += c * c;
                    sss += s * s;
                    scs += c * s;
                    svc += clean[k] * c;
                    svs += clean[k] * s;
                    noise2 += (noisy[k] - clean[k]).powi(2);
                    err2 += (noisy[k] - AMP_M * w * c).powi(2);
                }
                let m = (clean.len() - start) as f64;
                let det = scc * sss - scs * scs;
                let a = (svc * sss - svs * scs) / det;
                let b = (svs * scc - svc * scs) / det;
                let gain = (a * a + b * b).sqrt() / (AMP_M * w);
                let phase = (-b).atan2(a);
                println!(
                    "{:>8} {:>6} {:>9} {:>9.2} {:>7.4} {:>12.2} {:>12.2}",
                    period,
                    name,
                    if bw > 0.0 {
                        format!("{bw}")
                    } else {
                        "-".into()
                    },
                    -phase / w * 1e3,
                    gain,
                    (noise2 / m).sqrt() * 1e3,
                    (err2 / m).sqrt() * 1e3
                );
            }
        }
    }
}
