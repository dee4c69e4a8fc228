//! `afc-rig identify`: the configs and the rig opened, the valve
//! identification of [`rig_loop::identify`] run on it under the supervisor, the
//! calibration file rewritten with its `[valve]` section and read back.

use std::path::Path;
use std::time::SystemTime;

use afc::Calibration;
use hal_traits::LEGS;
use stewart_kin::PlatformConfig;

use super::calibration_file::load_calibration;
use super::calibration_file::write_atomic;
use super::common::{NOMINAL_SOURCE, RunOptions};
use super::hw::open_procedure_rig;
use rig_config::RigConfig;
use rig_loop::calibration_check::RestLengths;
use rig_loop::identify::identify_on;

/// `afc-rig identify`: measure every valve, write the calibration file
/// (default: the one rig.toml names) with the identification, and return the
/// report.
pub fn run(opts: &RunOptions, out: Option<&Path>) -> anyhow::Result<String> {
    use anyhow::Context;
    let cfg = RigConfig::load(&opts.rig)?;
    super::common::check_stuck_decel(&cfg, &opts.configs)?;
    let platform = PlatformConfig::load(opts.configs.join("geometry.toml"))?;
    let hydraulics = hydraulic_model::load_params(opts.configs.join("hydraulics.toml"))?;
    let datasheet = afc::NominalActuator::new(hydraulics, platform.geometry.stroke().min_length_m);
    // The speeds are measured through the LVDT calibration (a 1 % gain error
    // is a 1 % flow-gain error): a measured, current one, as `run` demands.
    let cal = load_calibration(&cfg, SystemTime::now()).with_context(
        || "the identification needs calibrated LVDTs (run `afc-rig calibrate` first)",
    )?;
    if cal.source == NOMINAL_SOURCE && cfg.realtime.lockstep_socket.is_none() {
        anyhow::bail!(
            "{} is the shipped nominal calibration: run `afc-rig calibrate` first",
            cfg.calibration.file.display()
        );
    }
    let rig = open_procedure_rig(&cfg)?;
    let settings = afc::ValveIdSettings::default();
    let rest = RestLengths::of(&cfg, &platform.geometry)?;
    let res = identify_on(
        &cfg,
        rig,
        &cal,
        &datasheet,
        &settings,
        rig_loop::procedure::Safeguards {
            rest: rest.as_ref(),
            wiring: rig_loop::polarity::Wiring::Test,
            stop: &super::common::STOP_REQUESTED,
        },
        &mut |s| eprintln!("afc-rig identify: {s}"),
    );
    let _ = hal_linux::rt::leave_realtime();
    let (rec, id) = res?;
    let path = out
        .map(Path::to_path_buf)
        .unwrap_or_else(|| cfg.calibration.file.clone());
    write_atomic(&path, &rec.to_toml())?;
    let back = Calibration::load(&path)
        .with_context(|| format!("the file just written, {}, does not load", path.display()))?;
    anyhow::ensure!(
        back.valve == Some(id),
        "the file just written, {}, does not hold the identification",
        path.display()
    );
    Ok(identify_report(
        &path,
        &id,
        datasheet.params().valve.flow_gain_m3_s_per_sqrt_pa,
    ))
}

/// The report of an identification `id` written to `path`: each leg's
/// flow gains as multiples of the datasheet's `kq`, its null and deadband.
fn identify_report(path: &Path, id: &afc::ValveIdentification, kq: f64) -> String {
    let mut s = format!(
        "afc-rig identify: wrote {} (flow gains against the datasheet's {:.4e} m^3/s/sqrt(Pa))\n",
        path.display(),
        kq
    );
    for leg in 0..LEGS {
        s.push_str(&format!(
            "  leg {}: extend {:.4} +- {:.4}, retract {:.4} +- {:.4} x datasheet; null {:+.3} V, deadband {:+.3} V\n",
            leg + 1,
            id.flow_gain_extend[leg] / kq,
            id.flow_gain_extend_sigma[leg] / kq,
            id.flow_gain_retract[leg] / kq,
            id.flow_gain_retract_sigma[leg] / kq,
            id.null_offset_v[leg],
            id.deadband_v[leg]
        ));
    }
    s
}
