//! `cargo xtask kin`: inverse and forward kinematics, the Jacobian and the
//! workspace of the platform in `configs/geometry.toml`, for a person (tables)
//! or another program (`--json`: full precision, SI units, radians).

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use serde_json::{Value, json};
use stewart_kin::{
    FkOptions, Geometry, KinError, LEGS, Matrix6, PlatformConfig, Pose, Vector6, condition_number,
};

/// Kinematics of the Stewart platform.
#[derive(Args)]
pub struct KinArgs {
    /// Geometry file [default: configs/geometry.toml in the repository].
    #[arg(long, global = true, value_name = "FILE")]
    geometry: Option<PathBuf>,
    /// Print JSON for another program (SI units, radians, full precision).
    #[arg(long, global = true)]
    json: bool,
    /// Angles in radians instead of degrees (input and human output).
    #[arg(long, global = true)]
    rad: bool,
    #[command(subcommand)]
    command: KinCommand,
}

#[derive(Subcommand)]
enum KinCommand {
    /// Leg lengths and unit vectors at a pose; fails if a leg is out of stroke.
    Ik {
        /// x,y,z,roll,pitch,yaw: metres, then degrees (radians with --rad).
        #[arg(long, allow_hyphen_values = true, value_name = "X,Y,Z,ROLL,PITCH,YAW")]
        pose: String,
    },
    /// The pose from six leg lengths (Newton-Raphson from home or --guess).
    Fk {
        /// l1,...,l6 in metres.
        #[arg(long, allow_hyphen_values = true, value_name = "L1,...,L6")]
        legs: String,
        /// Initial pose x,y,z,roll,pitch,yaw [default: the home pose].
        #[arg(long, allow_hyphen_values = true, value_name = "X,Y,Z,ROLL,PITCH,YAW")]
        guess: Option<String>,
    },
    /// J and J L at a pose, with their condition numbers.
    Jacobian {
        /// x,y,z,roll,pitch,yaw: metres, then degrees (radians with --rad).
        #[arg(long, allow_hyphen_values = true, value_name = "X,Y,Z,ROLL,PITCH,YAW")]
        pose: String,
    },
    /// Heave range at zero attitude, and how far each axis goes from home.
    Workspace,
}

/// `m` as a table under the heading `name`: a row per leg, a column per
/// entry of `cols`.
fn matrix_text(o: &mut String, name: &str, m: &Matrix6, cols: [&str; 6]) -> std::fmt::Result {
    writeln!(o, "{name}")?;
    write!(o, "leg ")?;
    for c in cols {
        write!(o, "{c:>11}")?;
    }
    writeln!(o)?;
    for i in 0..6 {
        write!(o, "{:>3} ", i + 1)?;
        for k in 0..6 {
            write!(o, "{:>11.6}", m[(i, k)])?;
        }
        writeln!(o)?;
    }
    Ok(())
}

const AXES: [&str; 6] = ["x", "y", "z", "roll", "pitch", "yaw"];

/// Runs `cargo xtask kin ...`.
pub fn run(args: KinArgs) -> Result<()> {
    let path = args.geometry.clone().unwrap_or_else(|| {
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../configs/geometry.toml")
    });
    let config = PlatformConfig::load(&path)
        .context("loading the geometry (pass another file with --geometry)")?;
    let kin = Kin {
        geometry: config.geometry,
        fk: config.forward_kinematics,
        json: args.json,
        rad: args.rad,
    };
    match &args.command {
        KinCommand::Ik { pose } => kin.ik(&kin.parse_pose(pose)?),
        KinCommand::Fk { legs, guess } => {
            let guess = match guess {
                Some(g) => kin.parse_pose(g)?,
                None => kin.geometry.home(),
            };
            kin.fk(
                &parse_numbers::<6>(legs, "--legs", "l1,...,l6 in metres")?,
                &guess,
            )
        }
        KinCommand::Jacobian { pose } => kin.jacobian(&kin.parse_pose(pose)?),
        KinCommand::Workspace => kin.workspace(),
    }
}

/// Writes the finished output; a closed pipe (`| head`) is not an error.
fn emit(text: &str) -> Result<()> {
    let mut stdout = std::io::stdout().lock();
    match stdout
        .write_all(text.as_bytes())
        .and_then(|()| stdout.flush())
    {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(e).context("writing to stdout"),
        _ => Ok(()),
    }
}

struct Kin {
    geometry: Geometry,
    fk: FkOptions,
    json: bool,
    rad: bool,
}

fn parse_numbers<const N: usize>(text: &str, flag: &str, what: &str) -> Result<[f64; N]> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    if parts.len() != N {
        bail!(
            "{flag} takes {N} comma-separated numbers ({what}), got {}: `{text}`",
            parts.len()
        );
    }
    let mut out = [0.0; N];
    for (i, p) in parts.iter().enumerate() {
        out[i] = p
            .parse::<f64>()
            .with_context(|| format!("{flag}: entry {} `{p}` is not a number ({what})", i + 1))?;
        if !out[i].is_finite() {
            bail!("{flag}: entry {} `{p}` is not finite", i + 1);
        }
    }
    Ok(out)
}

fn matrix_json(m: &Matrix6) -> Value {
    Value::from(
        (0..6)
            .map(|i| Value::from((0..6).map(|j| m[(i, j)]).collect::<Vec<f64>>()))
            .collect::<Vec<Value>>(),
    )
}

fn pose_json(p: &Pose) -> Value {
    json!({
        "x_m": p.position_m.x, "y_m": p.position_m.y, "z_m": p.position_m.z,
        "roll_rad": p.roll_rad, "pitch_rad": p.pitch_rad, "yaw_rad": p.yaw_rad,
    })
}

impl Kin {
    fn angle_unit(&self) -> &'static str {
        if self.rad { "rad" } else { "deg" }
    }

    fn angle_out(&self, rad: f64) -> f64 {
        if self.rad { rad } else { rad.to_degrees() }
    }

    fn parse_pose(&self, text: &str) -> Result<Pose> {
        let unit = self.angle_unit();
        let v = parse_numbers::<6>(
            text,
            "--pose",
            &format!("x,y,z in m, roll,pitch,yaw in {unit}"),
        )?;
        let a = |x: f64| if self.rad { x } else { x.to_radians() };
        Ok(Pose::new(v[0], v[1], v[2], a(v[3]), a(v[4]), a(v[5])))
    }

    fn pose_text(&self, p: &Pose) -> String {
        let u = self.angle_unit();
        format!(
            "x {:.6} m, y {:.6} m, z {:.6} m, roll {:.5} {u}, pitch {:.5} {u}, yaw {:.5} {u}",
            p.position_m.x,
            p.position_m.y,
            p.position_m.z,
            self.angle_out(p.roll_rad),
            self.angle_out(p.pitch_rad),
            self.angle_out(p.yaw_rad)
        )
    }

    fn ik(&self, pose: &Pose) -> Result<()> {
        let g = &self.geometry;
        let legs = g.inverse_kinematics(pose).context("inverse kinematics")?;
        let reach = g.check_pose(pose);
        if self.json {
            let reason = reach.as_ref().err().map(|e| e.to_string());
            if let Some(reason) = reason {
                bail!("the pose is unreachable: {reason}");
            }
            let out = json!({
                "pose": pose_json(pose),
                "leg_lengths_m": legs.lengths_m.as_slice(),
                "unit_vectors": legs.unit_vectors.iter().map(|n| vec![n.x, n.y, n.z]).collect::<Vec<_>>(),
                "leg_vectors_m": legs.vectors_m.iter().map(|n| vec![n.x, n.y, n.z]).collect::<Vec<_>>(),
                "stroke_m": [g.stroke().min_length_m, g.stroke().max_length_m],
                "condition_number_j": reach.as_ref().map(|r| r.1).ok(),
            });
            emit(&(serde_json::to_string_pretty(&out)? + "\n"))?;
            return Ok(());
        }
        let s = g.stroke();
        let mut o = String::new();
        writeln!(o, "pose: {}", self.pose_text(pose))?;
        writeln!(o, "leg  length [m]   extension [mm]   unit vector in {{B}}")?;
        for i in 0..LEGS {
            let n = legs.unit_vectors[i];
            writeln!(
                o,
                "{:>3}  {:>10.6}   {:>14.2}   [{:+.5}, {:+.5}, {:+.5}]",
                i + 1,
                legs.lengths_m[i],
                (legs.lengths_m[i] - s.min_length_m) * 1e3,
                n.x,
                n.y,
                n.z
            )?;
        }
        match reach {
            Ok((_, condition)) => {
                writeln!(
                    o,
                    "all legs inside the stroke ({:.3} m to {:.3} m); condition number of J {:.3}",
                    s.min_length_m, s.max_length_m, condition
                )?;
                emit(&o)
            }
            Err(e) => {
                emit(&o)?;
                bail!("the pose is unreachable: {e}")
            }
        }
    }

    fn fk(&self, lengths: &[f64; 6], guess: &Pose) -> Result<()> {
        let g = &self.geometry;
        let lengths = Vector6::from(*lengths);
        let sol = g.forward_kinematics(&lengths, guess, &self.fk)?;
        let stroke = g.check_stroke(&lengths);
        if let Err(e) = stroke {
            bail!(
                "the leg lengths are outside the stroke: {e} (the geometric solution would be {})",
                self.pose_text(&sol.pose)
            );
        }
        let condition = g.check_singularity(&sol.pose, &sol.legs);
        if self.json {
            let out = json!({
                "pose": pose_json(&sol.pose),
                "iterations": sol.iterations,
                "residual_m": sol.residual_m,
                "condition_number_j": condition.as_ref().ok(),
                "singular": condition.as_ref().err().map(|e| e.to_string()),
            });
            emit(&(serde_json::to_string_pretty(&out)? + "\n"))?;
        } else {
            let mut o = String::new();
            writeln!(o, "pose: {}", self.pose_text(&sol.pose))?;
            writeln!(
                o,
                "{} Newton iterations, largest leg residual {:.3e} m",
                sol.iterations, sol.residual_m
            )?;
            match &condition {
                Ok(c) => writeln!(o, "condition number of J {c:.3}")?,
                Err(e) => writeln!(o, "warning: {e}")?,
            }
            emit(&o)?;
        }
        Ok(())
    }

    fn jacobian(&self, pose: &Pose) -> Result<()> {
        let g = &self.geometry;
        let legs = g.inverse_kinematics(pose).context("inverse kinematics")?;
        if let Err(e) = legs.check_stroke(&g.stroke()) {
            bail!("the pose is unreachable: {e}");
        }
        let j = legs.jacobian();
        let jl = legs.jacobian_l();
        let singular = g.check_singularity(pose, &legs).err();
        if self.json {
            let out = json!({
                "pose": pose_json(pose),
                "j": matrix_json(&j),
                "jl": matrix_json(&jl),
                "condition_number_j": condition_number(&j),
                "condition_number_jl": condition_number(&jl),
                "singular": singular.map(|e| e.to_string()),
            });
            emit(&(serde_json::to_string_pretty(&out)? + "\n"))?;
            return Ok(());
        }
        let mut o = String::new();
        writeln!(o, "pose: {}", self.pose_text(pose))?;
        matrix_text(
            &mut o,
            "J (leg rates from the twist [v; omega] in {B}; omega columns in m/rad):",
            &j,
            ["vx", "vy", "vz", "wx", "wy", "wz"],
        )?;
        matrix_text(
            &mut o,
            "J L (leg rates from q_dot; angle columns in m/rad):",
            &jl,
            ["x", "y", "z", "roll", "pitch", "yaw"],
        )?;
        writeln!(
            o,
            "condition number: J {:.4}, J L {:.4} (limit for J {})",
            condition_number(&j),
            condition_number(&jl),
            g.max_condition_number()
        )?;
        emit(&o)?;
        if let Some(e) = singular {
            bail!("the pose is singular: {e}");
        }
        Ok(())
    }

    /// The largest move along `dq_unit` from `start` that keeps the pose
    /// usable, with the reason it stops: scan in `step` increments to `range`,
    /// then bisect to 1e-9.
    fn limit(
        &self,
        start: &Pose,
        dq_unit: &Vector6,
        step: f64,
        range: f64,
    ) -> (f64, Option<KinError>) {
        let usable = |a: f64| {
            self.geometry
                .check_pose(&start.offset(&(dq_unit * a)))
                .err()
        };
        let mut good = 0.0;
        let mut bad = None;
        let mut a = step;
        while a <= range {
            if usable(a).is_some() {
                bad = Some(a);
                break;
            }
            good = a;
            a += step;
        }
        let Some(mut bad) = bad else {
            return (range, None);
        };
        while bad - good > 1e-9 {
            let mid = 0.5 * (good + bad);
            if usable(mid).is_some() {
                bad = mid;
            } else {
                good = mid;
            }
        }
        (good, usable(bad))
    }

    fn workspace(&self) -> Result<()> {
        let g = &self.geometry;
        let home = g.home();
        let level = Pose::new(
            home.position_m.x,
            home.position_m.y,
            home.position_m.z,
            0.0,
            0.0,
            0.0,
        );
        if let Err(e) = g.check_pose(&level) {
            bail!("the home position at zero attitude is not usable: {e}");
        }
        let mut z_dir = Vector6::zeros();
        z_dir[2] = 1.0;
        let (up, up_reason) = self.limit(&level, &z_dir, 1e-3, 5.0);
        let (down, down_reason) = self.limit(&level, &(-z_dir), 1e-3, level.position_m.z);
        let z_min = level.position_m.z - down;
        let z_max = level.position_m.z + up;
        let heave_legs = |z: f64| {
            g.leg_lengths(&Pose::new(
                level.position_m.x,
                level.position_m.y,
                z,
                0.0,
                0.0,
                0.0,
            ))
        };

        let axes = self.axis_limits(&home);
        let stroke = g.stroke();
        let reason_text = |r: &Option<KinError>| limit_text(&stroke, r);
        if self.json {
            let out = json!({
                "heave_at_zero_attitude": {
                    "z_min_m": z_min, "z_max_m": z_max,
                    "legs_at_z_min_m": heave_legs(z_min).ok().map(|l| l.as_slice().to_vec()),
                    "legs_at_z_max_m": heave_legs(z_max).ok().map(|l| l.as_slice().to_vec()),
                    "limit_low": reason_text(&down_reason), "limit_high": reason_text(&up_reason),
                },
                "home": pose_json(&home),
                "from_home": axes.iter().map(|(name, k, minus, mr, plus, pr)| {
                    let unit = if *k < 3 { "m" } else { "rad" };
                    json!({
                        "axis": name, "unit": unit,
                        "negative": -minus, "positive": plus,
                        "limit_negative": reason_text(mr), "limit_positive": reason_text(pr),
                    })
                }).collect::<Vec<_>>(),
            });
            emit(&(serde_json::to_string_pretty(&out)? + "\n"))?;
            return Ok(());
        }
        let heave = (z_min, z_max, &down_reason, &up_reason);
        emit(&self.workspace_text(heave, &home, &axes, &stroke)?)
    }

    /// Per axis the limits from `home` both ways, each with what stopped it.
    fn axis_limits(&self, home: &Pose) -> Vec<AxisLimit> {
        let mut axes = Vec::new();
        for (k, name) in AXES.iter().enumerate() {
            let mut dir = Vector6::zeros();
            dir[k] = 1.0;
            let (step, range) = if k < 3 { (1e-3, 5.0) } else { (1e-3, 1.5) };
            let (plus, plus_reason) = self.limit(home, &dir, step, range);
            let (minus, minus_reason) = self.limit(home, &(-dir), step, range);
            axes.push((*name, k, minus, minus_reason, plus, plus_reason));
        }
        axes
    }

    /// `kin workspace`'s text: the heave range at zero attitude and the
    /// per-axis limits from home, each with what stopped it.
    fn workspace_text(
        &self,
        (z_min, z_max, down_reason, up_reason): (f64, f64, &Option<KinError>, &Option<KinError>),
        home: &Pose,
        axes: &[AxisLimit],
        stroke: &stewart_kin::LegStroke,
    ) -> Result<String> {
        let reason_text = |r: &Option<KinError>| limit_text(stroke, r);
        let mut o = String::new();
        writeln!(
            o,
            "heave at zero attitude: z {z_min:.4} m to {z_max:.4} m ({:.1} mm)",
            (z_max - z_min) * 1e3
        )?;
        writeln!(o, "  low end:  {}", reason_text(down_reason))?;
        writeln!(o, "  high end: {}", reason_text(up_reason))?;
        writeln!(
            o,
            "from home ({}), one axis at a time:",
            self.pose_text(home)
        )?;
        writeln!(
            o,
            "axis        negative        positive   limited by (negative | positive)"
        )?;
        for (name, k, minus, mr, plus, pr) in axes {
            let (scale, unit) = if *k < 3 {
                (1e3, "mm")
            } else if self.rad {
                (1.0, "rad")
            } else {
                (1.0f64.to_degrees(), "deg")
            };
            let who = limit_word;
            writeln!(
                o,
                "{name:<6} {:>10.3} {unit:<3} {:>10.3} {unit:<3}  {} | {}",
                -minus * scale,
                plus * scale,
                who(mr),
                who(pr)
            )?;
        }
        Ok(o)
    }
}

/// One axis's reach from home: name, index, negative and positive extent
/// (m or rad) and what stopped each.
type AxisLimit = (
    &'static str,
    usize,
    f64,
    Option<KinError>,
    f64,
    Option<KinError>,
);

/// What stopped a workspace search, in words (the JSON's and the heave
/// line's form): which leg reached which end of `stroke`.
fn limit_text(stroke: &stewart_kin::LegStroke, r: &Option<KinError>) -> String {
    match r {
        Some(KinError::OutOfStroke { leg, length_m, .. }) if *length_m > stroke.max_length_m => {
            format!(
                "leg {} fully extended ({:.3} m)",
                leg + 1,
                stroke.max_length_m
            )
        }
        Some(KinError::OutOfStroke { leg, .. }) => {
            format!(
                "leg {} fully retracted ({:.3} m)",
                leg + 1,
                stroke.min_length_m
            )
        }
        Some(e) => e.to_string(),
        None => "no limit within the search range".to_string(),
    }
}

/// What stopped a workspace search, short (the per-axis table's form).
fn limit_word(r: &Option<KinError>) -> String {
    match r {
        Some(KinError::OutOfStroke {
            leg,
            length_m,
            max_length_m,
            ..
        }) => {
            format!(
                "leg {} {}",
                leg + 1,
                if length_m > max_length_m {
                    "long"
                } else {
                    "short"
                }
            )
        }
        Some(KinError::Singular { .. }) => "singular".to_string(),
        Some(KinError::EulerSingularity { .. }) => "Euler singularity".to_string(),
        Some(e) => e.to_string(),
        None => "search range".to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        kin: KinArgs,
    }

    fn parse(args: &[&str]) -> KinArgs {
        Cli::try_parse_from(std::iter::once("kin").chain(args.iter().copied()))
            .unwrap()
            .kin
    }

    #[test]
    fn negative_numbers_parse_as_typed() {
        let args = parse(&["ik", "--pose", "-0.05,0,1.2,-3,0,0"]);
        let KinCommand::Ik { pose } = &args.command else {
            panic!("not ik");
        };
        let kin = Kin {
            geometry: PlatformConfig::load(
                PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../configs/geometry.toml"),
            )
            .unwrap()
            .geometry,
            fk: FkOptions::default(),
            json: args.json,
            rad: args.rad,
        };
        let p = kin.parse_pose(pose).unwrap();
        assert_eq!(p.position_m.x, -0.05);
        assert!((p.roll_rad + 3f64.to_radians()).abs() < 1e-15);
        let args = parse(&["fk", "--legs", "-1,1,1,1,1,1", "--json", "--rad"]);
        assert!(args.json && args.rad);
        assert!(matches!(args.command, KinCommand::Fk { .. }));
    }

    #[test]
    fn unreachable_pose_is_an_error_with_the_reason() {
        let args = parse(&["--json", "ik", "--pose", "0,0,1.6,0,0,0"]);
        let err = run(args).unwrap_err().to_string();
        assert!(
            err.contains("unreachable") && err.contains("mm too long"),
            "{err}"
        );
        assert!(parse_numbers::<6>("1,2,3", "--pose", "x").is_err());
        assert!(parse_numbers::<6>("1,2,3,4,5,nan", "--pose", "x").is_err());
    }
}
