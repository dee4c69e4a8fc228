//! The control law's optional shaping filters (`[actuator]
//! force_error_smoothing`, `force_error_common_biquad`, `force_error_biquad`,
//! `command_biquad`; `[fuzzy] lowpass_second_hz`, `lowpass_passthrough`,
//! `biquad`): absent in the shipped file (the paper's law), read when set,
//! a value out of range, a biquad with a pole not inside the unit circle or
//! without DC gain refused on load, naming the key.

use std::path::PathBuf;

use afc::ControllerSettings;

fn configs() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../configs")
}

fn shipped() -> String {
    std::fs::read_to_string(configs().join("controller.toml")).unwrap()
}

fn with(text: &str, section: &str, line: &str) -> String {
    let head = format!("[{section}]\n");
    assert!(text.contains(&head), "{section}");
    text.replacen(&head, &format!("{head}{line}\n"), 1)
}

#[test]
fn filters_are_optional_read_and_checked() {
    let text = shipped();
    let none = ControllerSettings::from_toml_str(&text, "shipped").unwrap();
    assert_eq!(none.actuator.force_error_smoothing, 0.0);
    assert_eq!(none.actuator.force_error_common_biquad, None);
    assert_eq!(none.actuator.force_error_biquad, None);
    assert_eq!(none.actuator.command_biquad, None);
    assert_eq!(none.fuzzy.lowpass_second_hz, 0.0);
    assert_eq!(none.fuzzy.lowpass_passthrough, 0.0);
    assert_eq!(none.fuzzy.biquad, None);

    let set = with(&text, "actuator", "force_error_smoothing = 0.25");
    let set = with(
        &set,
        "actuator",
        "force_error_common_biquad = [0.5, 0.0, 0.0, 0.0, 0.0]",
    );
    let set = with(&set, "fuzzy", "lowpass_passthrough = 0.1");
    let s = ControllerSettings::from_toml_str(&set, "set").unwrap();
    assert_eq!(s.actuator.force_error_smoothing, 0.25);
    assert_eq!(
        s.actuator.force_error_common_biquad,
        Some([0.5, 0.0, 0.0, 0.0, 0.0])
    );
    assert_eq!(s.fuzzy.lowpass_passthrough, 0.1);
    assert_eq!(s.actuator.force_gain_per_s, none.actuator.force_gain_per_s);

    for (section, line) in [
        ("actuator", "force_error_smoothing = 1.5"),
        ("fuzzy", "lowpass_passthrough = -0.1"),
        ("actuator", "command_biquad = [1.0, 0.0, 0.0, 0.0, 50.0]"),
        // In range, but a pole on the unit circle, or no DC gain.
        ("actuator", "force_error_biquad = [1.0, 0.0, 0.0, 0.0, 1.0]"),
        ("fuzzy", "biquad = [1.0, -1.0, 0.0, 0.0, 0.0]"),
        // A sign flip (positive feedback), or a DC gain that would spend the
        // 6 dB margin (poles just inside the circle).
        (
            "actuator",
            "force_error_common_biquad = [-1.0, 0.0, 0.0, 0.0, 0.0]",
        ),
        (
            "actuator",
            "force_error_biquad = [1.0, 0.0, 0.0, -1.999, 0.9995]",
        ),
    ] {
        let bad = with(&text, section, line);
        let e = ControllerSettings::from_toml_str(&bad, "bad").unwrap_err();
        let key = line.split(' ').next().unwrap();
        assert!(e.to_string().contains(key), "{line}: {e}");
    }
}
