//! `Program`: the checks that make evaluation infallible, and evaluation.

use fuzzy::{Fn1, Fn2, MAX_OPS, MAX_STACK, Op, Program};

#[test]
fn programs_without_operands_or_with_too_deep_a_stack_are_refused() {
    assert!(Program::new(&[Op::Binary(Fn2::Add)]).is_err());
    assert!(Program::new(&[Op::Num(1.0), Op::Binary(Fn2::Add)]).is_err());
    assert!(
        Program::new(&[Op::Num(1.0), Op::Num(2.0)]).is_err(),
        "two values left"
    );
    assert!(Program::new(&[]).is_err());
    let deep: Vec<Op> = (0..=MAX_STACK)
        .map(|_| Op::Num(1.0))
        .chain((0..MAX_STACK).map(|_| Op::Binary(Fn2::Add)))
        .collect();
    assert!(
        Program::new(&deep).is_err(),
        "{} values at once",
        MAX_STACK + 1
    );
    let long: Vec<Op> = core::iter::once(Op::Num(0.0))
        .chain((0..MAX_OPS).map(|_| Op::Unary(Fn1::Negate)))
        .collect();
    assert!(Program::new(&long).is_err());
}

#[test]
fn a_program_reads_inputs_and_outputs_and_nan_for_missing_ones() {
    // (in0 - out1) * 2 ^ 3
    let p = Program::new(&[
        Op::Input(0),
        Op::Output(1),
        Op::Binary(Fn2::Sub),
        Op::Num(2.0),
        Op::Num(3.0),
        Op::Binary(Fn2::Pow),
        Op::Binary(Fn2::Mul),
    ])
    .unwrap();
    assert_eq!(p.eval(&[5.0], &[0.0, 1.5]), (5.0 - 1.5) * 8.0);
    assert!(p.eval(&[5.0], &[0.0]).is_nan());
    assert_eq!(p.max_indices(), (Some(0), Some(1)));
    assert_eq!(Fn2::Gt.apply(1.0 + 5e-7, 1.0), 0.0, "fuzzylite's tolerance");
    assert_eq!(Fn2::Ge.apply(1.0 - 5e-7, 1.0), 1.0);
    assert_eq!(Fn1::Round.apply(-2.5), -3.0, "half away from zero");
}
