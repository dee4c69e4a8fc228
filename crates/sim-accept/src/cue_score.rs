//! The figures a washout is tuned by, from one `sim --cueing` run: per cue
//! channel the error in the band a person perceives as motion, the vibration
//! above it, the delivered-to-wanted magnitude ratio and the false cues
//! (`run_metrics::CueChannel`), and per pose axis the share of the
//! single-axis workspace the platform used (`motion::WorkspaceCheck::reach`).
//! Definitions and thresholds: `docs/acceptance.md`, "`cargo xtask sim
//! --cueing`".

use anyhow::{Context, Result};
use motion::WorkspaceCheck;
use run_metrics::CueChannel;
use washout::VehicleCue;

/// Top of the band perceived as motion, Hz: the vestibular organs' band;
/// above it a cue error is vibration.
pub const PERCEIVED_BAND_HZ: f64 = 10.0;
/// Perception threshold of a specific-force cue, m/s^2 (the otoliths':
/// 0.1-0.2 m/s^2, `configs/washout.toml`'s comments).
pub const SPECIFIC_FORCE_THRESHOLD_MPS2: f64 = 0.15;
/// Perception threshold of an angular-rate cue, deg/s (the semicircular
/// canals': 2-3 deg/s, the same comments).
pub const ANGULAR_RATE_THRESHOLD_DEG_S: f64 = 3.0;

/// Cue channels: specific force x, y, z (z as its deviation from 1 g),
/// roll, pitch and yaw rate.
pub const CHANNELS: [&str; 6] = ["f_x", "f_y", "f_z", "roll rate", "pitch rate", "yaw rate"];
/// Pose axes, as offsets from home.
pub const AXES: [&str; 6] = ["x", "y", "z", "roll", "pitch", "yaw"];

/// One cue channel's perceived-band figures (specific force in m/s^2, rates
/// in deg/s).
#[derive(Debug, Clone, serde::Serialize)]
pub struct ChannelFigures {
    /// Channel name.
    pub channel: &'static str,
    /// Unit of the figures.
    pub unit: &'static str,
    /// RMS of the perceived-band difference from the vehicle's own
    /// (unscaled) cue: what the occupant misses of the vehicle.
    pub vehicle_error_rms: f64,
    /// The same from the scaled cue: what the platform misses of what the
    /// washout asked.
    pub perceived_error_rms: f64,
    /// Largest magnitude of the same.
    pub perceived_error_max: f64,
    /// RMS of the error above the band.
    pub vibration_rms: f64,
    /// RMS delivered over RMS wanted in the band; absent when nothing was wanted.
    pub magnitude_ratio: Option<f64>,
    /// Counted samples with a wrong-sign cue (`run_metrics::CueChannel`), %.
    pub wrong_sign_pct: f64,
    /// Counted samples with a spurious cue (`run_metrics::CueChannel`), %.
    pub spurious_pct: f64,
}

/// One pose axis's use of its single-axis workspace, % of the reach each way.
#[derive(Debug, Clone, serde::Serialize)]
pub struct AxisUse {
    /// Axis name.
    pub axis: &'static str,
    /// Largest use towards the positive end, %.
    pub positive_pct: f64,
    /// Largest use towards the negative end, %.
    pub negative_pct: f64,
}

/// The channels' accumulators over a run.
pub struct Scorer {
    channels: [CueChannel; 6],
    vehicle: [CueChannel; 6],
    gravity_m_s2: f64,
}

impl Scorer {
    /// Samples every `dt_s`, counted from `settle_s` on.
    pub fn new(dt_s: f64, settle_s: f64, gravity_m_s2: f64) -> Result<Self> {
        let one = |k: usize| {
            let thr = if k < 3 {
                SPECIFIC_FORCE_THRESHOLD_MPS2
            } else {
                ANGULAR_RATE_THRESHOLD_DEG_S.to_radians()
            };
            CueChannel::new(dt_s, PERCEIVED_BAND_HZ, thr, settle_s)
                .context("the perceived band must lie below the truth's Nyquist frequency")
        };
        let channels = [one(0)?, one(1)?, one(2)?, one(3)?, one(4)?, one(5)?];
        Ok(Self {
            channels,
            vehicle: channels,
            gravity_m_s2,
        })
    }

    /// The next sample: the vehicle's cue, the cue wanted (scaled) and the
    /// cue delivered.
    pub fn push(&mut self, vehicle: &VehicleCue, wanted: &VehicleCue, got: &VehicleCue) {
        let g = self.gravity_m_s2;
        let value = |c: &VehicleCue, k: usize| match k {
            0 | 1 => c.specific_force_mps2[k],
            2 => c.specific_force_mps2[2] - g,
            _ => c.angular_velocity_rad_s[k - 3],
        };
        for k in 0..6 {
            self.channels[k].push(value(wanted, k), value(got, k));
            self.vehicle[k].push(value(vehicle, k), value(got, k));
        }
    }

    /// The figures per channel.
    pub fn figures(&self) -> Vec<ChannelFigures> {
        self.channels
            .iter()
            .enumerate()
            .zip(&self.vehicle)
            .map(|((k, c), v)| {
                let (scale, unit) = if k < 3 {
                    (1.0, "m/s^2")
                } else {
                    (1f64.to_degrees(), "deg/s")
                };
                ChannelFigures {
                    channel: CHANNELS[k],
                    unit,
                    vehicle_error_rms: v.error_rms() * scale,
                    perceived_error_rms: c.error_rms() * scale,
                    perceived_error_max: c.error_max() * scale,
                    vibration_rms: c.vibration_rms() * scale,
                    magnitude_ratio: c.magnitude_ratio(),
                    wrong_sign_pct: 100.0 * c.wrong_sign_fraction(),
                    spurious_pct: 100.0 * c.spurious_fraction(),
                }
            })
            .collect()
    }
}

/// Each pose axis's largest excursion each way over `offsets` (from home), in
/// % of what `check` allows along that axis alone.
pub fn workspace_use(check: &WorkspaceCheck, offsets: &[[f64; 6]]) -> Result<Vec<AxisUse>> {
    (0..6)
        .map(|k| {
            let reach = |positive| {
                check
                    .reach(k, positive)
                    .context("home is outside the workspace margin")
            };
            let (up, down) = (reach(true)?, reach(false)?);
            let hi = offsets.iter().map(|q| q[k]).fold(0.0_f64, f64::max);
            let lo = offsets.iter().map(|q| -q[k]).fold(0.0_f64, f64::max);
            Ok(AxisUse {
                axis: AXES[k],
                positive_pct: 100.0 * hi / up,
                negative_pct: 100.0 * lo / down,
            })
        })
        .collect()
}
