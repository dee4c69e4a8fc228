//! `configs/hydraulics.toml`: the shipped file loads to the reference leg, and
//! bad files are refused with file, key, line and reason.

use config_diag::ErrorKind;
use hydraulic_model::{ActuatorParams, load_params, params_from_toml_str};

const SHIPPED: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs/hydraulics.toml");

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * (a.abs() + b.abs())
}

/// The named fields of two parameter sets, side by side: `(name, a, b)`.
macro_rules! field_pairs {
    ($a:ident, $b:ident; $($($field:ident).+),+ $(,)?) => {
        [$((stringify!($($field).+), $a.$($field).+, $b.$($field).+)),+]
    };
}

#[test]
fn shipped_file_is_the_reference_leg() {
    let p = load_params(SHIPPED).unwrap();
    let r = ActuatorParams::reference();
    let pairs = field_pairs!(p, r;
        cylinder.cap_area_m2, cylinder.annulus_area_m2, cylinder.stroke_m,
        cylinder.cap_dead_volume_m3, cylinder.rod_dead_volume_m3,
        oil.bulk_modulus_pa, oil.density_kg_m3, oil.cavitation_knee_pa, oil.vapour_pressure_pa,
        supply.supply_pa, supply.return_pa,
        valve.flow_gain_m3_s_per_sqrt_pa, valve.discharge_coefficient, valve.laminar_band_pa,
        valve.spool_natural_frequency_rad_s, valve.spool_damping_ratio,
        valve.command_full_scale_v, valve.spool_limit,
        internal_leakage_m3_s_per_pa,
        friction.viscous_n_s_per_m, friction.coulomb_n, friction.coulomb_smoothing_m_s,
        end_stops.stiffness_n_per_m, end_stops.damping_n_s_per_m, end_stops.damping_ramp_m,
    );
    for (field, a, b) in pairs {
        assert!(close(a, b), "{field}: {a} vs {b}");
    }
    // The design values: Ci = 1e-13 m^3/(s Pa), Kq = 5.35e-7.
    assert!(close(p.internal_leakage_m3_s_per_pa, 1e-13));
}

fn shipped_text() -> String {
    std::fs::read_to_string(SHIPPED).unwrap()
}

fn line_of(text: &str, needle: &str) -> usize {
    text.lines().position(|l| l.starts_with(needle)).unwrap() + 1
}

#[test]
fn implausible_values_name_key_line_value_and_range() {
    for (from, to, key, said) in [
        (
            "bore_mm = 32.0",
            "bore_mm = -32.0",
            "cylinder.bore_mm",
            "-32 mm",
        ),
        (
            "bulk_modulus_bar = 7000.0",
            "bulk_modulus_bar = 1e300",
            "oil.bulk_modulus_bar",
            "1e300 bar is outside the plausible range [100, 25000] bar",
        ),
        (
            "bulk_modulus_bar = 7000.0",
            "bulk_modulus_bar = nan",
            "oil.bulk_modulus_bar",
            "not a finite number",
        ),
        (
            "supply_pressure_bar = 100.0",
            "supply_pressure_bar = 0.0",
            "supply.supply_pressure_bar",
            "0 bar is outside",
        ),
    ] {
        let text = shipped_text().replace(from, to);
        let e = params_from_toml_str(&text, "h.toml").unwrap_err();
        assert_eq!((e.file.as_str(), e.key.as_str()), ("h.toml", key), "{e}");
        assert_eq!(e.kind, ErrorKind::Invalid, "{e}");
        let needle = from.split(' ').next().unwrap();
        assert_eq!(e.line, Some(line_of(&text, needle)), "{e}");
        assert!(e.reason.contains(said), "{e}");
        assert!(e.to_string().starts_with("h.toml:"), "{e}");
    }
}

#[test]
fn a_study_value_passes_only_through_the_explicit_override() {
    let text = shipped_text().replace(
        "bulk_modulus_bar = 7000.0",
        "bulk_modulus_bar = { value = 5e4, outside_plausible_range = \"stiff-oil study\" }",
    );
    let p = params_from_toml_str(&text, "h.toml").unwrap();
    assert!(close(p.oil.bulk_modulus_pa, 5e9));
}

#[test]
fn cross_checks() {
    let text = shipped_text().replace("rod_mm = 20.0", "rod_mm = 40.0");
    let e = params_from_toml_str(&text, "h.toml").unwrap_err();
    assert!(
        e.kind == ErrorKind::Invalid && e.key == "cylinder.rod_mm",
        "{e}"
    );

    let text = shipped_text().replace("return_pressure_bar = 2.0", "return_pressure_bar = 100.0");
    let e = params_from_toml_str(&text, "h.toml").unwrap_err();
    assert!(
        e.kind == ErrorKind::Invalid && e.key == "supply.return_pressure_bar",
        "{e}"
    );

    let text = shipped_text().replace(
        "discharge_coefficient = 0.61",
        "discharge_coefficient = 1.5",
    );
    let e = params_from_toml_str(&text, "h.toml").unwrap_err();
    assert!(
        e.kind == ErrorKind::Invalid && e.key == "valve.discharge_coefficient",
        "{e}"
    );
}

#[test]
fn missing_unknown_and_malformed_keys() {
    let text = shipped_text().replace("stroke_mm = 600.0", "");
    let e = params_from_toml_str(&text, "h.toml").unwrap_err();
    assert!(
        e.kind == ErrorKind::Parse && e.reason.contains("stroke_mm"),
        "{e}"
    );

    let text = shipped_text().replace("stroke_mm = 600.0", "stroke_m = 0.6");
    let e = params_from_toml_str(&text, "h.toml").unwrap_err();
    assert_eq!(e.kind, ErrorKind::Parse, "{e:?}");
    assert!(e.reason.contains("stroke_m"), "{}", e.reason);
    assert_eq!(e.line, Some(line_of(&text, "stroke_m")));

    let text = shipped_text().replace("coulomb_n = 50.0", "coulomb_n = \"fifty\"");
    let e = params_from_toml_str(&text, "h.toml").unwrap_err();
    assert!(
        e.kind == ErrorKind::Parse && e.line == Some(line_of(&text, "coulomb_n")),
        "{e}"
    );

    let e = load_params("/nonexistent/hydraulics.toml").unwrap_err();
    assert!(matches!(e.kind, ErrorKind::Io(_)), "{e:?}");
    assert!(e.to_string().contains("/nonexistent/hydraulics.toml"));
}
