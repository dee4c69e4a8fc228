//! `afc-rig calibrate`: the configs and the rig opened, the procedure of
//! [`rig_loop::calibrate`] run on it, the new file written and read back;
//! the reference transducers on IIO ([`IioReference`]).

use std::path::Path;

use afc::Calibration;
use hal_traits::LEGS;
use stewart_kin::PlatformConfig;

use super::calibration_file::write_atomic;
use super::common::RunOptions;
use super::hw::open_procedure_rig;
use hal_linux::iio::{IioError, IioInput, find_device};
use rig_config::{ReferenceKind, RigConfig};
use rig_loop::calibrate::{PromptReference, ReferenceLengths, calibrate_on};
use rig_loop::calibration_check::RestLengths;
use rig_loop::procedure::ReferenceError;

/// `afc-rig calibrate`: measure, write the calibration file (default: the
/// one rig.toml names), and return the report.
pub fn run(opts: &RunOptions, out: Option<&Path>) -> anyhow::Result<String> {
    use anyhow::Context;
    let cfg = RigConfig::load(&opts.rig)?;
    super::common::check_stuck_decel(&cfg, &opts.configs)?;
    // The geometry is checked even though heave needs none of it: a wrong
    // geometry file would be caught before anything moves.
    let platform = PlatformConfig::load(opts.configs.join("geometry.toml"))?;
    let hydraulics = hydraulic_model::load_params(opts.configs.join("hydraulics.toml"))?;
    let nominal = afc::NominalActuator::new(hydraulics, platform.geometry.stroke().min_length_m);
    let cal0 = match Calibration::load(&cfg.calibration.file) {
        Ok(c) => c,
        Err(e) => {
            eprintln!(
                "afc-rig calibrate: no usable previous calibration ({e}); moving with the nominal one"
            );
            Calibration::nominal()
        }
    };
    let mut reference: Box<dyn ReferenceLengths> = match cfg.calibration.reference {
        ReferenceKind::Iio => {
            Box::new(IioReference::open(&cfg).context("opening the reference transducers")?)
        }
        ReferenceKind::Prompt => Box::new(PromptReference::default()),
    };
    let rest = RestLengths::of(&cfg, &platform.geometry)?;
    let rig = open_procedure_rig(&cfg)?;
    let rec = calibrate_on(
        &cfg,
        rig,
        &cal0,
        &nominal,
        rig_loop::procedure::Safeguards {
            rest: rest.as_ref(),
            wiring: rig_loop::polarity::Wiring::Test,
            stop: &super::common::STOP_REQUESTED,
        },
        reference.as_mut(),
        &mut |s| eprintln!("afc-rig calibrate: {s}"),
    );
    let _ = hal_linux::rt::leave_realtime();
    let rec = rec?;
    let path = out
        .map(Path::to_path_buf)
        .unwrap_or_else(|| cfg.calibration.file.clone());
    write_atomic(&path, &rec.to_toml())?;
    // Read it back through the controller's own loader.
    Calibration::load(&path)
        .with_context(|| format!("the file just written, {}, does not load", path.display()))?;
    let mut s = format!("afc-rig calibrate: wrote {}\n", path.display());
    for leg in 0..LEGS {
        s.push_str(&format!(
            "  leg {}: a = {:.6} m/V, b = {:.5} m, residual {:.3} mm RMS\n",
            leg + 1,
            rec.gain_m_per_v[leg],
            rec.offset_m[leg],
            rec.residual_rms_m[leg] * 1e3
        ));
    }
    Ok(s)
}

/// Reference transducers on IIO input channels.
pub struct IioReference {
    inputs: Vec<IioInput>,
    m_per_v: f64,
    offset_m: f64,
}

impl IioReference {
    /// Open the channels `rig.toml` names.
    pub fn open(cfg: &RigConfig) -> Result<Self, IioError> {
        let iio = cfg.iio.as_ref().ok_or(IioError::NoSection)?;
        let mut inputs = Vec::new();
        for (leg, c) in cfg.calibration.reference_channels.iter().enumerate() {
            let r = iio
                .devices
                .get(&c.device)
                .ok_or_else(|| IioError::DeviceNotFound {
                    device: c.device.clone(),
                    wanted: "an entry in [iio.devices]".into(),
                    root: iio.sysfs_root.clone(),
                })?;
            let dir = find_device(&iio.sysfs_root, &c.device, r)?;
            inputs.push(IioInput::open(
                &dir,
                c.channel,
                hal_traits::Channel::leg(hal_traits::ChannelKind::Lvdt, leg),
            )?);
        }
        Ok(IioReference {
            inputs,
            m_per_v: cfg.calibration.reference_m_per_v,
            offset_m: cfg.calibration.reference_offset_m,
        })
    }
}

impl ReferenceLengths for IioReference {
    fn begin(&mut self, _k: usize, _n: usize, _setpoint_m: f64) {}
    fn poll(&mut self) -> Result<Option<[f64; LEGS]>, ReferenceError> {
        let mut out = [0.0; LEGS];
        for (o, i) in out.iter_mut().zip(self.inputs.iter()) {
            *o = self.m_per_v * i.read_mv().map_err(ReferenceError::Transducer)? * 1e-3
                + self.offset_m;
        }
        Ok(Some(out))
    }
}
