//! What one test run recorded: the command and the measured motion on one
//! time base, the leg errors per control period. A simulation fills it from
//! the plant's truth, a rig from what it measures (`docs/acceptance.md`).

use std::io::Write;
use std::path::Path;

use crate::Error;

/// The command and the platform's motion at each sample, and the legs at
/// each control period. Times are from the test input's start, s.
#[derive(Debug, Default, Clone)]
pub struct Trace {
    /// The sampling period of `t_s`, s (uniform).
    pub dt_s: f64,
    /// Sample times, s.
    pub t_s: Vec<f64>,
    /// Commanded offsets from home, m and rad (the test input).
    pub cmd: Vec<[f64; 6]>,
    /// Commanded accelerations, m/s^2 and rad/s^2.
    pub cmd_acc: Vec<[f64; 6]>,
    /// The reference the controller was given after shaping, as offsets
    /// from home (empty when the input is not shaped: the simulation).
    pub shaped: Vec<[f64; 6]>,
    /// Measured offsets from home (the truth, or a rig's forward kinematics).
    pub meas: Vec<[f64; 6]>,
    /// Linear acceleration of the platform origin in {B}, m/s^2.
    pub acc: Vec<[f64; 3]>,
    /// Angular velocity in {B}, rad/s.
    pub omega: Vec<[f64; 3]>,
    /// Angular acceleration in {B}, rad/s^2.
    pub omega_dot: Vec<[f64; 3]>,
    /// Times of `leg_err`, s.
    pub leg_t_s: Vec<f64>,
    /// Leg errors (measured minus desired) at each control period, m.
    pub leg_err: Vec<[f64; 6]>,
}

impl Trace {
    /// Write as CSV: time, commanded and measured offsets, linear acceleration.
    pub fn write_csv(&self, path: &Path) -> Result<(), Error> {
        let io = |source| Error::Io {
            path: path.to_path_buf(),
            source,
        };
        let f = std::fs::File::create(path).map_err(io)?;
        let mut w = std::io::BufWriter::new(f);
        let ax = ["x_m", "y_m", "z_m", "roll_rad", "pitch_rad", "yaw_rad"];
        let mut h = vec!["time_s".to_string()];
        h.extend(ax.iter().map(|a| format!("cmd_{a}")));
        h.extend(ax.iter().map(|a| format!("meas_{a}")));
        h.extend(["acc_x_mps2", "acc_y_mps2", "acc_z_mps2"].map(String::from));
        writeln!(w, "{}", h.join(",")).map_err(io)?;
        for k in 0..self
            .t_s
            .len()
            .min(self.cmd.len())
            .min(self.meas.len())
            .min(self.acc.len())
        {
            let mut v = vec![self.t_s[k]];
            v.extend(self.cmd[k]);
            v.extend(self.meas[k]);
            v.extend(self.acc[k]);
            let s: Vec<String> = v.iter().map(|x| format!("{x:.6e}")).collect();
            writeln!(w, "{}", s.join(",")).map_err(io)?;
        }
        w.flush().map_err(io)
    }

    /// Differentiate the measured pose twice (central differences on the
    /// uniform time base; one-sided at the ends) into `acc` and `omega_dot`,
    /// and once into `omega` (the Euler-angle rates: for the small angles of
    /// the tests, the angular velocity to first order). A rig has no
    /// accelerometer: this is how its accelerations are made.
    pub fn differentiate_pose(&mut self) {
        let n = self.meas.len();
        let h = self.dt_s;
        let d1 = |k: usize, i: usize| -> f64 {
            let (a, b) = (k.saturating_sub(1), (k + 1).min(n - 1));
            (self.meas[b][i] - self.meas[a][i]) / ((b - a).max(1) as f64 * h)
        };
        let d2 = |k: usize, i: usize| -> f64 {
            let c = k.clamp(1, n.saturating_sub(2).max(1));
            if n < 3 {
                return 0.0;
            }
            (self.meas[c + 1][i] - 2.0 * self.meas[c][i] + self.meas[c - 1][i]) / (h * h)
        };
        self.acc = (0..n).map(|k| [d2(k, 0), d2(k, 1), d2(k, 2)]).collect();
        self.omega = (0..n).map(|k| [d1(k, 3), d1(k, 4), d1(k, 5)]).collect();
        self.omega_dot = (0..n).map(|k| [d2(k, 3), d2(k, 4), d2(k, 5)]).collect();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pose_differentiates_to_the_acceleration_of_a_parabola() {
        let mut t = Trace {
            dt_s: 1e-3,
            ..Trace::default()
        };
        for k in 0..100 {
            let s = k as f64 * 1e-3;
            t.t_s.push(s);
            t.meas
                .push([0.5 * 3.0 * s * s, 0.0, -s * s, 0.2 * s, 0.0, 0.0]);
        }
        t.differentiate_pose();
        for k in 0..100 {
            assert!((t.acc[k][0] - 3.0).abs() < 1e-6 && (t.acc[k][2] + 2.0).abs() < 1e-6);
            assert!((t.omega[k][0] - 0.2).abs() < 1e-9 && t.omega_dot[k][0].abs() < 1e-6);
        }
    }
}
