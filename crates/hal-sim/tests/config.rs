//! `configs/plant.toml` loads; bad values are refused with key, line, reason.

#![allow(clippy::needless_range_loop)]

mod common;

use common::CONFIGS;
use config_diag::ErrorKind;
use hal_sim::{HallForceSource, IntegratorScheme, PlantConfig, substeps};

fn text() -> String {
    std::fs::read_to_string(format!("{CONFIGS}/plant.toml")).unwrap()
}

fn line_of(text: &str, needle: &str) -> usize {
    text.lines().position(|l| l.starts_with(needle)).unwrap() + 1
}

#[test]
fn shipped_plant_toml() {
    let c = PlantConfig::load(format!("{CONFIGS}/plant.toml")).unwrap();
    assert_eq!(c.scheme, IntegratorScheme::Rk4);
    assert_eq!(c.step_s, 1e-3);
    assert_eq!(c.stiffness_limit, 2.5);
    assert_eq!(substeps(c.control_period_s, c.step_s), Some(10));
    assert_eq!(c.legs.rod_mass_kg, 4.0);
    assert_eq!(c.legs.barrel_mass_kg, 8.0);
    assert_eq!(c.hall.force_source, HallForceSource::Net);
    assert!((c.pressure_noise_rms_pa - 5000.0).abs() < 1e-9);
    // True LVDT laws are near the nominal 0.03 m/V, 1.30 m.
    for i in 0..6 {
        assert!((c.lvdt.gain_m_per_v[i] / 0.03 - 1.0).abs() < 0.02);
        assert!((c.lvdt.offset_m[i] - 1.30).abs() < 0.005);
    }
}

/// A `plant.toml` written before `integrator.scheme` existed loads, with
/// the integrator it had then (RK4); a wrong scheme name is refused.
#[test]
fn a_plant_toml_without_the_scheme_key_integrates_by_rk4() {
    let t = text();
    assert!(t.contains("\nscheme = \"rk4\"\n"));
    let without = t.replace("\nscheme = \"rk4\"\n", "\n");
    let c = PlantConfig::from_toml_str(&without, "p.toml").unwrap();
    assert_eq!(c.scheme, IntegratorScheme::Rk4);
    let exp = t.replace("\nscheme = \"rk4\"\n", "\nscheme = \"exp-rk4\"\n");
    let c = PlantConfig::from_toml_str(&exp, "p.toml").unwrap();
    assert_eq!(c.scheme, IntegratorScheme::ExpRk4);
}

#[test]
fn bad_values_name_key_and_line() {
    let t = text().replace("noise_rms_v = 0.001", "noise_rms_v = -0.001");
    let e = PlantConfig::from_toml_str(&t, "p.toml").unwrap_err();
    assert_eq!(e.kind, ErrorKind::Invalid, "{e:?}");
    assert_eq!(e.file, "p.toml");
    assert_eq!(e.key, "lvdt.noise_rms_v");
    assert_eq!(e.line, Some(line_of(&t, "noise_rms_v")));
    let t = text().replace("control_period_s = 0.01", "control_period_s = 0.01005");
    let e = PlantConfig::from_toml_str(&t, "p.toml").unwrap_err();
    assert!(e.to_string().contains("integrator.control_period_s"), "{e}");
    let t = text().replace("step_s = 1.0e-3", "step_s = 0.01");
    assert_ne!(t, text(), "the step key was not replaced");
    assert!(
        PlantConfig::from_toml_str(&t, "p.toml")
            .unwrap_err()
            .to_string()
            .contains("plausible range [1e-7, 0.001] s")
    );
    let t = text().replace("scheme = \"rk4\"", "scheme = \"euler\"");
    assert!(
        PlantConfig::from_toml_str(&t, "p.toml")
            .unwrap_err()
            .to_string()
            .contains("integrator.scheme")
    );
    let t = text().replace("force_source = \"net\"", "force_source = \"current\"");
    assert!(
        PlantConfig::from_toml_str(&t, "p.toml")
            .unwrap_err()
            .to_string()
            .contains("hall.force_source")
    );
    let t = text().replace("adc_bits = 16", "adc_bits = 40");
    assert!(
        PlantConfig::from_toml_str(&t, "p.toml")
            .unwrap_err()
            .to_string()
            .contains("adc_bits")
    );
    let t = text().replace("gain_m_per_v = [0.0302,", "gain_m_per_v = [0.0,");
    let e = PlantConfig::from_toml_str(&t, "p.toml").unwrap_err();
    assert!(e.to_string().contains("lvdt.gain_m_per_v[0]"), "{e}");
    // Five entries instead of six: a parse error on that line.
    let t = text().replace(
        "leakage_scale = [1.0, 1.2, 0.8, 1.1, 0.9, 1.0]",
        "leakage_scale = [1.0, 1.2, 0.8, 1.1, 0.9]",
    );
    let e = PlantConfig::from_toml_str(&t, "p.toml").unwrap_err();
    assert_eq!(e.kind, ErrorKind::Parse, "{e:?}");
    assert_eq!(e.line, Some(line_of(&t, "leakage_scale")));
    let t = text().replace("seed = 20050704", "seed = 20050704\nmystery = 1");
    assert_eq!(
        PlantConfig::from_toml_str(&t, "p.toml").unwrap_err().kind,
        ErrorKind::Parse
    );
}

#[test]
fn implausible_sensor_truths_are_refused_with_value_and_range() {
    for (from, to, key, range) in [
        (
            "noise_rms_v = 0.001",
            "noise_rms_v = 1e300",
            "lvdt.noise_rms_v",
            "[0, 1] V rms",
        ),
        (
            "offset_m = [1.3020,",
            "offset_m = [1e300,",
            "lvdt.offset_m[0]",
            "[0, 5] m",
        ),
        (
            "adc_range_v = 10.24",
            "adc_range_v = 1e300",
            "lvdt.adc_range_v",
            "[0.1, 100] V",
        ),
    ] {
        let t = text().replacen(from, to, 1);
        let e = PlantConfig::from_toml_str(&t, "p.toml").unwrap_err();
        assert_eq!((e.file.as_str(), e.key.as_str()), ("p.toml", key), "{e}");
        assert_eq!(
            e.line,
            Some(line_of(&t, from.split(' ').next().unwrap())),
            "{e}"
        );
        assert!(
            e.reason.contains("1e300") && e.reason.contains(range),
            "{e}"
        );
    }
}

#[test]
fn adc_quantises_and_clips() {
    let a = hal_sim::Adc {
        bits: 16,
        range: 10.24,
    };
    assert!((a.lsb() - 20.48 / 65536.0).abs() < 1e-15);
    assert!((a.quantise(1.0) - 1.0).abs() <= 0.5 * a.lsb());
    assert_eq!(a.quantise(50.0), 10.24 - a.lsb());
    assert_eq!(a.quantise(-50.0), -10.24);
}
