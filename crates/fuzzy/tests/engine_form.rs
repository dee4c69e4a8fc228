//! `FuzzySystem` evaluates a system that fits the const-generic engine
//! exactly through the engine's compiled form (`uses_engine`), and the rest
//! through its general path. Both paths must agree to 1e-12 on random systems
//! that fit (every engine shape, both conjunctions and defuzzifiers, linear
//! consequents, weights, clamp and refuse, inputs outside the ranges and on
//! corners), and with the `Engine` the system came from.

mod common;
use common::{Rng, TUNER_TOML, build, random_desc, random_inputs};
use fuzzy::{
    Connective, Consequent, Defuzzifier, FuzzySystem, Input, Output, Premise, RangePolicy, SNorm,
    Shape, SystemRule, TNorm,
};

/// Both paths and the engine: the same outputs, or the same error kind.
fn agree(engine: &fuzzy::System, sys: &FuzzySystem, general: &FuzzySystem, x: &[f64]) {
    let n = sys.outputs().len();
    let (mut a, mut b, mut c) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let (mut wa, mut wb) = (sys.workspace(), general.workspace());
    let ra = sys.evaluate(x, &mut a, &mut wa);
    let rb = general.evaluate(x, &mut b, &mut wb);
    let rc = engine.evaluate(x, &mut c);
    assert_eq!(ra, rb, "fast and general paths differ in result at {x:?}");
    assert_eq!(ra.is_ok(), rc.is_ok(), "FuzzySystem vs Engine at {x:?}");
    if ra.is_ok() {
        for ((a, b), c) in a.iter().zip(&b).zip(&c) {
            assert!((a - b).abs() <= 1e-12, "fast {a} vs general {b} at {x:?}");
            assert!((a - c).abs() <= 1e-12, "fast {a} vs engine {c} at {x:?}");
        }
    }
}

#[test]
fn random_fitting_systems_agree_on_both_paths() {
    let mut rng = Rng::new(0xfa57);
    let mut fired = 0usize;
    for _ in 0..300 {
        let midpoint = rng.below(2) == 0;
        let desc = random_desc(&mut rng, midpoint);
        let engine = build(&desc);
        let sys = FuzzySystem::from_engine(&engine);
        assert!(sys.uses_engine(), "an engine's system fits the engine");
        let general = sys.clone().with_general_path();
        assert!(!general.uses_engine());
        for _ in 0..40 {
            let x = random_inputs(&mut rng, &desc);
            agree(&engine, &sys, &general, &x);
            fired += 1;
        }
    }
    assert_eq!(fired, 300 * 40);
}

#[test]
fn the_tuner_agrees_on_both_paths() {
    let engine = fuzzy::System::from_toml_str(TUNER_TOML).unwrap();
    let sys = FuzzySystem::from_engine(&engine);
    assert!(sys.uses_engine());
    let general = sys.clone().with_general_path();
    let mut rng = Rng::new(3);
    for _ in 0..5000 {
        let x = [
            rng.range(-2.0, 2.0),
            rng.range(-2.0, 2.0),
            rng.range(-1.0, 2.0),
        ];
        agree(&engine, &sys, &general, &x);
    }
}

fn one_input(policy: RangePolicy, shape: Shape) -> Input {
    Input {
        name: "x".into(),
        range: (-1.0, 1.0),
        policy,
        terms: vec![
            (
                "lo".into(),
                Shape::Triangle {
                    a: -2.0,
                    b: -1.0,
                    c: 1.0,
                },
            ),
            ("other".into(), shape),
        ],
    }
}

fn output(default: f64, clamp: bool) -> Output {
    Output {
        name: "y".into(),
        range: (-1.0, 1.0),
        default,
        clamp,
        terms: vec![
            ("a".into(), Consequent::Constant(-0.5)),
            ("b".into(), Consequent::Linear(vec![2.0], 0.25)),
        ],
    }
}

fn rule(term: usize, negated: bool, connective: Connective) -> SystemRule {
    SystemRule {
        premises: vec![Some(Premise {
            term,
            negated,
            hedges: fuzzy::Hedges::NONE,
        })],
        conclusions: vec![Some(term)],
        weight: 1.0,
        connective,
    }
}

fn system(and: TNorm, input: Input, out: Output, rules: Vec<SystemRule>) -> FuzzySystem {
    FuzzySystem::new(
        "s",
        and,
        SNorm::Maximum,
        Defuzzifier::WeightedAverage,
        vec![input],
        vec![out],
        rules,
    )
    .unwrap()
}

/// What the engine cannot mean takes the general path; what it can, the
/// engine's.
#[test]
fn only_what_fits_takes_the_engine_path() {
    let tri = Shape::Triangle {
        a: -1.0,
        b: 1.0,
        c: 2.0,
    };
    let and_rules = || {
        vec![
            rule(0, false, Connective::And),
            rule(1, false, Connective::And),
        ]
    };
    let fits = system(
        TNorm::Product,
        one_input(RangePolicy::Clamp, tri),
        output(0.0, false),
        and_rules(),
    );
    assert!(fits.uses_engine());
    let nan = fits.evaluate(&[f64::NAN], &mut [0.0], &mut fits.workspace());
    assert_eq!(nan, Err(fuzzy::EvalError::NotANumber { input: 0 }));
    let cases = [
        (
            "a sigmoid",
            system(
                TNorm::Product,
                one_input(
                    RangePolicy::Clamp,
                    Shape::Sigmoid {
                        slope: 3.0,
                        center: 0.0,
                    },
                ),
                output(0.0, false),
                and_rules(),
            ),
        ),
        (
            "an OR rule",
            system(
                TNorm::Product,
                one_input(RangePolicy::Clamp, tri),
                output(0.0, false),
                vec![
                    rule(0, false, Connective::And),
                    rule(1, false, Connective::Or),
                ],
            ),
        ),
        (
            "a negated premise",
            system(
                TNorm::Minimum,
                one_input(RangePolicy::Clamp, tri),
                output(0.0, false),
                vec![
                    rule(0, false, Connective::And),
                    rule(1, true, Connective::And),
                ],
            ),
        ),
        (
            "the Einstein product",
            system(
                TNorm::Einstein,
                one_input(RangePolicy::Clamp, tri),
                output(0.0, false),
                and_rules(),
            ),
        ),
        (
            "a NaN default",
            system(
                TNorm::Product,
                one_input(RangePolicy::Clamp, tri),
                output(f64::NAN, false),
                and_rules(),
            ),
        ),
        (
            "a clamped output",
            system(
                TNorm::Product,
                one_input(RangePolicy::Clamp, tri),
                output(0.0, true),
                and_rules(),
            ),
        ),
        (
            "a clamped input with an infinite range",
            system(
                TNorm::Product,
                Input {
                    range: (f64::NEG_INFINITY, 1.0),
                    ..one_input(RangePolicy::Clamp, tri)
                },
                output(0.0, false),
                and_rules(),
            ),
        ),
    ];
    for (what, sys) in &cases {
        assert!(!sys.uses_engine(), "{what} must take the general path");
    }
    // The fitting ones (clamp, refuse, extend) compute what their general
    // path computes, inside and outside the range, where no rule fires, and
    // refuse the same values.
    for policy in [RangePolicy::Clamp, RangePolicy::Refuse, RangePolicy::Extend] {
        let fits = system(
            TNorm::Product,
            one_input(policy, tri),
            output(0.0, false),
            and_rules(),
        );
        assert!(fits.uses_engine(), "{policy:?}");
        let general = fits.clone().with_general_path();
        let (mut a, mut b) = ([0.0], [0.0]);
        let (mut wa, mut wb) = (fits.workspace(), general.workspace());
        for k in 0..=60 {
            let x = -3.0 + 0.1 * f64::from(k);
            let ra = fits.evaluate(&[x], &mut a, &mut wa);
            assert_eq!(ra, general.evaluate(&[x], &mut b, &mut wb));
            assert!((a[0] - b[0]).abs() <= 1e-12, "{} vs {} at {x}", a[0], b[0]);
        }
        for x in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 1.5] {
            let ra = fits.evaluate(&[x], &mut a, &mut wa);
            assert_eq!(
                ra,
                general.evaluate(&[x], &mut b, &mut wb),
                "{policy:?} {x}"
            );
            assert!(ra.is_ok() || !matches!(policy, RangePolicy::Clamp) || x.is_nan());
        }
    }
}

const PLAIN_FIS: &str = "[System]
Name='plain'
Type='sugeno'
NumInputs=2
NumOutputs=1
NumRules=4
AndMethod='prod'
OrMethod='max'
ImpMethod='prod'
AggMethod='sum'
DefuzzMethod='wtaver'

[Input1]
Name='e'
Range=[-1 1]
NumMFs=3
MF1='neg':'trapmf',[-2 -1 -0.5 0]
MF2='zero':'trimf',[-0.5 0 0.5]
MF3='pos':'gbellmf',[0.5 2 1]

[Input2]
Name='de'
Range=[-2 2]
NumMFs=2
MF1='slow':'gaussmf',[0.8 0]
MF2='fast':'trimf',[0 2 4]

[Output1]
Name='u'
Range=[-1 1]
NumMFs=3
MF1='down':'constant',[-0.8]
MF2='hold':'linear',[0.3 -0.1 0.05]
MF3='up':'constant',[0.8]

[Rules]
1 1, 1 (1) : 1
2 0, 2 (0.5) : 1
3 1, 3 (1) : 1
3 2, 2 (0.7) : 1
";

/// A `.fis` file of the kind that opened before `FuzzySystem` existed
/// (engine shapes, product, AND rules) loads onto the engine path and
/// computes what the general path computes; a file with MATLAB shapes the
/// engine lacks does not.
#[test]
fn a_plain_fis_file_takes_the_engine_path() {
    let tank = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/matlab_tank.fis"
    ))
    .unwrap();
    assert!(!FuzzySystem::from_fis_str(&tank).unwrap().uses_engine());
    let sys = FuzzySystem::from_fis_str(PLAIN_FIS).unwrap();
    assert!(sys.uses_engine());
    let general = sys.clone().with_general_path();
    let mut rng = Rng::new(11);
    let (mut a, mut b) = ([0.0], [0.0]);
    let (mut wa, mut wb) = (sys.workspace(), general.workspace());
    let mut distinct = 0;
    for _ in 0..2000 {
        let x = [rng.range(-1.5, 1.5), rng.range(-3.0, 3.0)];
        sys.evaluate(&x, &mut a, &mut wa).unwrap();
        general.evaluate(&x, &mut b, &mut wb).unwrap();
        assert!(
            (a[0] - b[0]).abs() <= 1e-12,
            "{} vs {} at {x:?}",
            a[0],
            b[0]
        );
        distinct += usize::from(a[0] != 0.0);
    }
    assert!(distinct > 1000, "the rules fire over most of the inputs");
}
