//! fuzzylite's `Function` terms as Takagi-Sugeno consequents: an arithmetic
//! expression over the system's input values and output values
//! (`sin(inputX)/inputX`, `fabs(outputFx - trueFx)`).
//!
//! The expression is parsed once, when the file is read
//! (`fuzzy-interchange`), into a [`Program`]: a fixed array of at most
//! [`MAX_OPS`] postfix operations checked to need at most [`MAX_STACK`]
//! values. Evaluating it walks the array with a stack on the call stack, so
//! it allocates nothing and cannot fail: a domain error gives NaN, as the C
//! functions fuzzylite calls do. The operators and functions are
//! fuzzylite's (`FunctionFactory`), with its comparison tolerance
//! ([`TOLERANCE`]) for `eq`, `gt`, ... and for the logical operators.

use num_traits::Float;

use crate::system::InvalidSystem;

/// Most operations in one program.
pub const MAX_OPS: usize = 48;
/// Most values a program may need on its stack at once.
pub const MAX_STACK: usize = 16;
/// fuzzylite's `fuzzylite::macheps`: two values closer than this are equal.
pub const TOLERANCE: f64 = 1e-6;

/// One postfix operation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Op {
    /// Pushes a number.
    Num(f64),
    /// Pushes input `i`'s value (after its range policy).
    Input(usize),
    /// Pushes output `o`'s value: this evaluation's when `o` comes before
    /// the output being defuzzified, else the previous evaluation's (NaN
    /// before the first), as fuzzylite reads `OutputVariable::getValue`.
    Output(usize),
    /// Replaces the top value `a` by `f(a)`.
    Unary(Fn1),
    /// Replaces the top two values `a`, `b` (`b` on top) by `f(a, b)`.
    Binary(Fn2),
}

/// A function of one value (fuzzylite's unary operators and functions).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[allow(missing_docs)]
pub enum Fn1 {
    /// `~a` (and a leading `-`).
    Negate,
    /// `!a`: 1 unless `a` is 1 (within [`TOLERANCE`]), then 0.
    Not,
    Abs,
    Acos,
    Asin,
    Atan,
    Ceil,
    Cos,
    Cosh,
    Exp,
    Floor,
    Log,
    Log10,
    /// Half away from zero.
    Round,
    Sin,
    Sinh,
    Sqrt,
    Tan,
    Tanh,
    Acosh,
    Asinh,
    Atanh,
    Log1p,
}

/// A function of two values (fuzzylite's binary operators and functions).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[allow(missing_docs)]
pub enum Fn2 {
    Add,
    Sub,
    Mul,
    Div,
    /// `%` and `fmod`: the C remainder.
    Rem,
    /// `^` and `pow`.
    Pow,
    /// `and`: 1 when both are 1 (within [`TOLERANCE`]), else 0.
    And,
    /// `or`: 1 when either is 1 (within [`TOLERANCE`]), else 0.
    Or,
    Atan2,
    Eq,
    Neq,
    Gt,
    Ge,
    Lt,
    Le,
    Max,
    Min,
}

fn eq(a: f64, b: f64) -> bool {
    a == b || (a - b).abs() < TOLERANCE
}

fn truth(b: bool) -> f64 {
    if b { 1.0 } else { 0.0 }
}

impl Fn1 {
    /// `f(a)`.
    pub fn apply(self, a: f64) -> f64 {
        match self {
            Fn1::Negate => -a,
            Fn1::Not => truth(!eq(a, 1.0)),
            Fn1::Abs => Float::abs(a),
            Fn1::Acos => Float::acos(a),
            Fn1::Asin => Float::asin(a),
            Fn1::Atan => Float::atan(a),
            Fn1::Ceil => Float::ceil(a),
            Fn1::Cos => Float::cos(a),
            Fn1::Cosh => Float::cosh(a),
            Fn1::Exp => Float::exp(a),
            Fn1::Floor => Float::floor(a),
            Fn1::Log => Float::ln(a),
            Fn1::Log10 => Float::log10(a),
            Fn1::Round => Float::round(a),
            Fn1::Sin => Float::sin(a),
            Fn1::Sinh => Float::sinh(a),
            Fn1::Sqrt => Float::sqrt(a),
            Fn1::Tan => Float::tan(a),
            Fn1::Tanh => Float::tanh(a),
            Fn1::Acosh => Float::acosh(a),
            Fn1::Asinh => Float::asinh(a),
            Fn1::Atanh => Float::atanh(a),
            Fn1::Log1p => Float::ln_1p(a),
        }
    }
}

impl Fn2 {
    /// `f(a, b)`.
    pub fn apply(self, a: f64, b: f64) -> f64 {
        match self {
            Fn2::Add => a + b,
            Fn2::Sub => a - b,
            Fn2::Mul => a * b,
            Fn2::Div => a / b,
            Fn2::Rem => a % b,
            Fn2::Pow => Float::powf(a, b),
            Fn2::And => truth(eq(a, 1.0) && eq(b, 1.0)),
            Fn2::Or => truth(eq(a, 1.0) || eq(b, 1.0)),
            Fn2::Atan2 => Float::atan2(a, b),
            Fn2::Eq => truth(eq(a, b)),
            Fn2::Neq => truth(!eq(a, b)),
            Fn2::Gt => truth(!eq(a, b) && a > b),
            Fn2::Ge => truth(eq(a, b) || a > b),
            Fn2::Lt => truth(!eq(a, b) && a < b),
            Fn2::Le => truth(eq(a, b) || a < b),
            Fn2::Max => a.max(b),
            Fn2::Min => a.min(b),
        }
    }
}

/// A checked postfix program (see the module documentation).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Program {
    ops: [Op; MAX_OPS],
    len: usize,
}

impl Program {
    /// Checks `ops`: at most [`MAX_OPS`], never more than [`MAX_STACK`]
    /// values, an operand for every function, one value at the end.
    pub fn new(ops: &[Op]) -> Result<Program, InvalidSystem> {
        if ops.len() > MAX_OPS {
            return Err(InvalidSystem(alloc::format!(
                "a function of {} operations is longer than {MAX_OPS}",
                ops.len()
            )));
        }
        let mut depth = 0usize;
        for op in ops {
            depth = match op {
                Op::Num(_) | Op::Input(_) | Op::Output(_) => depth + 1,
                Op::Unary(_) if depth >= 1 => depth,
                Op::Binary(_) if depth >= 2 => depth - 1,
                _ => return Err(InvalidSystem("a function lacks an operand".into())),
            };
            if depth > MAX_STACK {
                return Err(InvalidSystem(alloc::format!(
                    "a function needs more than {MAX_STACK} values at once"
                )));
            }
        }
        if depth != 1 {
            return Err(InvalidSystem(
                "a function must leave exactly one value".into(),
            ));
        }
        let mut p = Program {
            ops: [Op::Num(0.0); MAX_OPS],
            len: ops.len(),
        };
        p.ops
            .get_mut(..ops.len())
            .unwrap_or(&mut [])
            .copy_from_slice(ops);
        Ok(p)
    }

    /// The operations.
    pub fn ops(&self) -> &[Op] {
        self.ops.get(..self.len).unwrap_or(&[])
    }

    /// The largest input and output index the program reads (`None`: none).
    pub fn max_indices(&self) -> (Option<usize>, Option<usize>) {
        let (mut i, mut o) = (None, None);
        for op in self.ops() {
            match *op {
                Op::Input(k) => i = i.max(Some(k)),
                Op::Output(k) => o = o.max(Some(k)),
                _ => {}
            }
        }
        (i, o)
    }

    /// The value at `inputs` and `outputs` (a missing value reads NaN).
    pub fn eval(&self, inputs: &[f64], outputs: &[f64]) -> f64 {
        let mut stack = [0.0; MAX_STACK];
        let mut top = 0usize;
        for op in self.ops() {
            let v = match *op {
                Op::Num(v) => v,
                Op::Input(i) => inputs.get(i).copied().unwrap_or(f64::NAN),
                Op::Output(o) => outputs.get(o).copied().unwrap_or(f64::NAN),
                Op::Unary(f) => {
                    if let Some(a) = stack.get_mut(top.wrapping_sub(1)) {
                        *a = f.apply(*a);
                    }
                    continue;
                }
                Op::Binary(f) => {
                    top = top.saturating_sub(1);
                    let b = stack.get(top).copied().unwrap_or(f64::NAN);
                    if let Some(a) = stack.get_mut(top.wrapping_sub(1)) {
                        *a = f.apply(*a, b);
                    }
                    continue;
                }
            };
            if let Some(slot) = stack.get_mut(top) {
                *slot = v;
            }
            top += 1;
        }
        stack.first().copied().unwrap_or(f64::NAN)
    }
}
