//! Files as MATLAB, Octave's fuzzy-logic-toolkit and fuzzylite 6 / 7 write
//! them (`tests/data/`, written by hand in each tool's layout: MATLAB's
//! `writefis`, Octave's `writefis` (`mat2str` ranges, `%.4f` weights),
//! fuzzylite's FisExporter (`1.000` indices, `#` header) and FllExporter),
//! opened with `FuzzySystem` and evaluated against references computed here
//! from the defining formulas, rule by rule, to 1e-9.

#[path = "../../fuzzy/tests/common/mod.rs"]
mod common;
use common::Rng;
use common::formulas::{bell, gauss, gauss2, sig, smf, trapmf, zmf};
use fuzzy::FuzzySystem;
use fuzzy_interchange::ConfigErrorKind;
#[allow(unused_imports)]
use fuzzy_interchange::{SystemFile, TunerToml};

fn open(name: &str) -> FuzzySystem {
    let path = format!("{}/tests/data/{name}", env!("CARGO_MANIFEST_DIR"));
    FuzzySystem::from_file(&path).unwrap_or_else(|e| panic!("{e}"))
}

/// Compares the system with `reference` on random points over and beyond
/// the ranges (NaN must match NaN).
fn compare(sys: &FuzzySystem, reference: impl Fn(&[f64]) -> Vec<f64>, seed: u64) {
    let mut rng = Rng::new(seed);
    let mut ws = sys.workspace();
    let mut out = vec![0.0; sys.outputs().len()];
    for _ in 0..4000 {
        let x: Vec<f64> = sys
            .inputs()
            .iter()
            .map(|v| {
                let (lo, hi) = v.range;
                rng.range(lo - 0.3 * (hi - lo), hi + 0.3 * (hi - lo))
            })
            .collect();
        sys.evaluate(&x, &mut out, &mut ws).unwrap();
        let want = reference(&x);
        for (g, w) in out.iter().zip(&want) {
            assert!(
                (g.is_nan() && w.is_nan()) || (g - w).abs() <= 1e-9,
                "{}: {g} vs reference {w} at {x:?}",
                sys.name()
            );
        }
    }
}

/// A rule's strength as fuzzylite's C++ engine fires it: not below 1e-6
/// (the FLL files and the `.fis` file with fuzzylite's header).
fn fl(w: f64) -> f64 {
    if w >= 1e-6 { w } else { 0.0 }
}

fn wtaver(pairs: &[(f64, f64)], default: f64) -> f64 {
    let den: f64 = pairs.iter().map(|p| p.0).sum();
    if den > 0.0 {
        pairs.iter().map(|p| p.0 * p.1).sum::<f64>() / den
    } else {
        default
    }
}

#[test]
fn matlab_sugeno_file() {
    let sys = open("matlab_tank.fis");
    assert_eq!(sys.rules().len(), 6);
    compare(
        &sys,
        |x| {
            let (l, r) = (x[0], x[1]);
            let high = zmf(-0.8, 0.2, l);
            let okay = gauss2(0.2, -0.1, 0.3, 0.1, l);
            let low = smf(-0.2, 0.8, l);
            let neg = sig(-60.0, 0.0, r);
            let none = smf(-0.08, -0.02, r) * zmf(0.02, 0.08, r);
            let pos = sig(60.0, 0.0, r) * sig(-60.0, 0.09, r);
            let close_slow = 0.5 * l - 2.0 * r - 0.3;
            vec![wtaver(
                &[
                    (okay, 0.0),
                    (low, 0.9),
                    (high, -0.9),
                    (0.5 * okay * pos, close_slow),
                    (okay + neg - okay * neg, 0.3),
                    (0.8 * (1.0 - okay) * none, 0.0),
                ],
                0.0,
            )]
        },
        1,
    );
    // By hand at level 0.8, rate 0.1: high 0, low 1, okay = exp(-0.7^2 /
    // 0.18), neg = 1/(1+e^6), none 0, pos = 1/(1+e^-6) / (1+e^0.6).
    let okay = (-0.49f64 / 0.18).exp();
    let neg = 1.0 / (1.0 + 6f64.exp());
    let pos = 1.0 / (1.0 + (-6f64).exp()) / (1.0 + 0.6f64.exp());
    let w = [okay, 1.0, 0.5 * okay * pos, okay + neg - okay * neg];
    let y = [0.0, 0.9, 0.4 - 0.2 - 0.3, 0.3];
    let want = w.iter().zip(&y).map(|(w, y)| w * y).sum::<f64>() / w.iter().sum::<f64>();
    let mut out = [0.0];
    sys.evaluate(&[0.8, 0.1], &mut out, &mut sys.workspace())
        .unwrap();
    assert!((out[0] - want).abs() < 1e-12, "{} vs {want}", out[0]);
}

#[test]
fn octave_sugeno_file_with_two_outputs() {
    let sys = open("octave_heater.fis");
    compare(
        &sys,
        |x| {
            let (t, h) = (x[0], x[1]);
            let cold = trapmf(-10.0, 0.0, 10.0, 20.0, t);
            let mild = trapmf(10.0, 20.0, 20.0, 30.0, t);
            let hot = bell(8.0, 3.0, 40.0, t);
            let dry = gauss(0.0, 0.25, h);
            let wet = (sig(12.0, 0.6, h) - sig(12.0, 1.4, h)).abs();
            let full = -0.01 * t + 0.2 * h + 0.9;
            let w1 = cold;
            let w2 = 0.5 * mild.min(dry);
            let w3 = hot.max(wet);
            let w4 = 0.25 * (1.0 - hot).min(1.0 - dry);
            let w5 = wet;
            // wtsum, default mid-range 0.5 when nothing concludes.
            let power = if w1 + w2 + w3 + w4 > 0.0 {
                w1 * full + 0.5 * (w2 + w4)
            } else {
                0.5
            };
            let fan = if w1 + w3 + w5 > 0.0 {
                0.2 * w1 + 0.8 * (w3 + w5)
            } else {
                0.5
            };
            vec![power, fan]
        },
        2,
    );
}

#[test]
fn fuzzylite_fis_file_with_decimal_indices() {
    let sys = open("fuzzylite6_mixer.fis");
    let einstein = |a: f64, b: f64| a * b / (2.0 - (a + b - a * b));
    let hamacher = |a: f64, b: f64| {
        if a * b == 1.0 {
            1.0
        } else {
            (a + b - 2.0 * a * b) / (1.0 - a * b)
        }
    };
    compare(
        &sys,
        |x| {
            let (f, t) = (x[0], x[1]);
            let low = ((0.6 - f) / 0.5).clamp(0.0, 1.0);
            let high = ((f - 0.3) / 0.6).clamp(0.0, 1.0);
            let cool = zmf(20.0, 50.0, t);
            let warm = smf(30.0, 45.0, t) * zmf(55.0, 70.0, t);
            let hot = smf(50.0, 80.0, t);
            let balanced = 0.2 * f + 0.004 * t + 0.1;
            vec![wtaver(
                &[
                    (fl(einstein(low, cool)), 0.9),
                    (fl(einstein(high, hot)), 0.1),
                    (fl(0.7 * warm), balanced),
                    (fl(hamacher(1.0 - low, 1.0 - warm)), balanced),
                ],
                0.5,
            )]
        },
        3,
    );
}

#[test]
fn fuzzylite7_fll_file_with_nan_default() {
    let sys = open("fuzzylite7_approx.fll");
    assert!(sys.outputs()[0].default.is_nan());
    let nilpotent = |a: f64, b: f64| if a + b > 1.0 { a.min(b) } else { 0.0 };
    compare(
        &sys,
        |x| {
            let xv = x[0];
            let y = x[1].clamp(-1.0, 1.0); // lock-range: true
            let near1 = trapmf(0.0, 1.0, 1.0, 2.0, xv);
            let near5 = trapmf(3.0, 4.0, 6.0, 7.0, xv);
            let near9 = trapmf(8.0, 9.0, 9.0, 10.0, xv);
            let neg = zmf(-0.5, 0.5, y);
            let pos = gauss2(0.2, 0.5, 0.3, 0.7, y);
            let b = 0.2 * xv - 0.5 * y - 0.1;
            let v = wtaver(
                &[
                    (fl(near1), 0.84),
                    (fl(0.6 * nilpotent(near5, 1.0 - neg)), b),
                    (fl(nilpotent(near9, pos)), -0.99),
                    (fl(0.3 * (near1 + neg).min(1.0)), -0.99),
                ],
                f64::NAN,
            );
            vec![v.clamp(-1.0, 1.0)] // output lock-range (NaN stays NaN)
        },
        4,
    );
    // Nothing fires at x = 2.5, y = 0.8: fuzzylite's `default: nan`.
    let mut out = [0.0];
    sys.evaluate(&[2.5, 0.8], &mut out, &mut sys.workspace())
        .unwrap();
    assert!(out[0].is_nan());
}

#[test]
fn fuzzylite6_fll_file_with_drastic_norms_and_shoulders() {
    let sys = open("fuzzylite6_shower.fll");
    let drastic_t = |a: f64, b: f64| if a.max(b) == 1.0 { a.min(b) } else { 0.0 };
    let drastic_s = |a: f64, b: f64| if a.min(b) == 0.0 { a.max(b) } else { 1.0 };
    compare(
        &sys,
        |x| {
            let (t, f) = (x[0], x[1]);
            let cold = sig(-0.4, -5.0, t);
            let good = (sig(1.5, -6.0, t) - sig(1.5, 6.0, t)).abs();
            let hot = sig(0.6, 5.0, t) * sig(-2.0, 30.0, t);
            let soft = if f <= -0.5 {
                1.0
            } else {
                (-f / 0.5).clamp(0.0, 1.0)
            };
            let hard = zmf(0.0, 1.0, f);
            let up = -0.01 * t + 0.5 * f + 0.2;
            let w = [
                fl(drastic_t(cold, soft)),
                fl(0.5 * good),
                fl(drastic_s(hot, 1.0 - hard)),
            ];
            // WeightedSum; default 0 when nothing fires.
            vec![if w.iter().sum::<f64>() > 0.0 {
                w[0] * up - 0.5 * w[2]
            } else {
                0.0
            }]
        },
        5,
    );
}

#[test]
fn refusals_name_the_line_and_reason() {
    let base = std::fs::read_to_string(format!(
        "{}/tests/data/octave_heater.fis",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap();
    let cases = [
        // Hedges are fractional indices (`1.20` very); `.70` is none.
        (
            "1 0, 3 1 (1) : 1",
            "1.70 0, 3 1 (1) : 1",
            "no hedge",
            ConfigErrorKind::RuleSyntax,
        ),
        (
            "Type='sugeno'",
            "Type='tsukamoto'",
            "'mamdani' and 'sugeno'",
            ConfigErrorKind::Unsupported,
        ),
        (
            "AndMethod='min'",
            "AndMethod='my_and'",
            "AndMethod='my_and'",
            ConfigErrorKind::Unsupported,
        ),
        (
            "'gbellmf',[8 3 40]",
            "'gbellmf',[0 3 40]",
            "term `hot`",
            ConfigErrorKind::InvalidMembership,
        ),
        (
            "0 2, 0 2 (1) : 1",
            "0 2, 0 3 (1) : 1",
            "no term 3",
            ConfigErrorKind::UnknownTerm,
        ),
    ];
    for (from, to, says, kind) in cases {
        let text = base.replacen(from, to, 1);
        let line = text.lines().position(|l| l.contains(to)).unwrap() + 1;
        let err = FuzzySystem::from_fis_named(&text, "h.fis").unwrap_err();
        assert_eq!((err.line, err.kind), (Some(line), kind), "{err}");
        assert!(err.to_string().contains(says), "{err}");
    }
    let fll = "Engine: e\nInputVariable: x\n  range: 0 1\n  term: a SShape 0.8 0.2\n";
    let err = FuzzySystem::from_fll_str(fll).unwrap_err();
    assert_eq!(err.line, Some(4), "{err}");
    let fll = "Engine: e\nInputVariable: x\n  range: 0 1\n  term: a Ramp 0 1\nOutputVariable: y\n  range: 0 1\n  term: b Constant 1\nRuleBlock: r\n  rule: if x is very a and x is a then y is b\n";
    let err = FuzzySystem::from_fll_str(fll).unwrap_err();
    assert!(
        err.line == Some(9) && err.to_string().contains("appears twice"),
        "{err}"
    );
}

/// More than the const-generic `System`'s 16 terms per variable and 512
/// rules: the storage follows the file.
#[test]
fn no_fixed_ceiling() {
    let mut fis = String::from(
        "[System]\nName='big'\nType='sugeno'\nNumInputs=2\nNumOutputs=1\nAndMethod='prod'\nDefuzzMethod='wtaver'\n",
    );
    let n = 40;
    for i in 1..=2 {
        fis += &format!("[Input{i}]\nName='x{i}'\nRange=[0 {n}]\nNumMFs={n}\n");
        for k in 1..=n {
            fis += &format!("MF{k}='t{k}':'trimf',[{} {} {}]\n", k as i64 - 2, k - 1, k);
        }
    }
    fis += &format!("[Output1]\nName='y'\nRange=[0 {n}]\nNumMFs={n}\n");
    for k in 1..=n {
        fis += &format!("MF{k}='c{k}':'constant',[{}]\n", k - 1);
    }
    fis += "[Rules]\n";
    for a in 1..=n {
        for b in 1..=n {
            fis += &format!("{a} {b}, {} (1) : 1\n", (a + b) / 2);
        }
    }
    let sys = FuzzySystem::from_fis_str(&fis).unwrap();
    assert_eq!(sys.rules().len(), n * n);
    // At integer points exactly one rule fires: y = c((a + b) / 2).
    let mut out = [0.0];
    let mut ws = sys.workspace();
    sys.evaluate(&[10.0, 20.0], &mut out, &mut ws).unwrap();
    assert_eq!(out[0], ((11 + 21) / 2 - 1) as f64);
}

/// Ranges tools write that are not a finite `min < max`: empty (genfis on
/// constant data) and infinite. Ranges only matter for clamping, so both are
/// read; an infinite output range has no middle: the no-rule value is NaN.
#[test]
fn empty_and_infinite_ranges() {
    let fis = "[System]\nName='r'\nType='sugeno'\nAndMethod='prod'\n[Input1]\nName='x'\nRange=[-Inf Inf]\nNumMFs=1\nMF1='a':'gaussmf',[1 0]\n[Output1]\nName='y'\nRange=[2 2]\nNumMFs=1\nMF1='c':'constant',[2]\n[Output2]\nName='z'\nRange=[0 Inf]\nNumMFs=1\nMF1='c':'constant',[1]\n[Rules]\n1, 1 0 (1) : 1\n";
    let sys = FuzzySystem::from_fis_str(fis).unwrap();
    assert_eq!(sys.inputs()[0].range, (f64::NEG_INFINITY, f64::INFINITY));
    assert_eq!(sys.outputs()[0].default, 2.0);
    assert!(sys.outputs()[1].default.is_nan());
    let mut out = [0.0; 2];
    sys.evaluate(&[3.0], &mut out, &mut sys.workspace())
        .unwrap();
    assert_eq!(out[0], 2.0);
    assert!(out[1].is_nan(), "nothing concludes on z");
    let text = fuzzy_interchange::system_to_fis(&sys);
    assert!(text.contains("Range=[-Inf Inf]"), "{text}");
    let back = FuzzySystem::from_fis_str(&text).unwrap();
    assert_eq!(format!("{back:?}"), format!("{sys:?}"));
    let bad = fis.replace("Range=[2 2]", "Range=[3 2]");
    let err = FuzzySystem::from_fis_str(&bad).unwrap_err();
    assert_eq!(err.kind, ConfigErrorKind::InvalidRange, "{err}");
}
