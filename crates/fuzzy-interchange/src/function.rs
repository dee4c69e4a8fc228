//! fuzzylite's `Function` expressions (`sin(inputX)/inputX`) parsed, when a
//! file is read, into the fixed-size postfix [`Program`] that `fuzzy`
//! evaluates without allocating.
//!
//! The grammar is fuzzylite's `FunctionFactory`: numbers, the system's input
//! and output names, parentheses, the operators by falling precedence `!`
//! `~` (and a leading `-` or `+`), `^` (right to left), `*` `/` `%`, `+`
//! `-`, `and`, `or`, and its functions of one value (`abs acos acosh asin
//! asinh atan atanh ceil cos cosh exp fabs floor log log10 log1p round sin
//! sinh sqrt tan tanh`) and of two (`atan2 eq fmod ge gt le lt max min neq
//! pow`). Refused: `x` (the membership argument, which in a Takagi-Sugeno
//! consequent is the rule strength: not supported), unknown names and
//! functions, and programs longer than `fuzzy::MAX_OPS`.

use fuzzy::{Fn1, Fn2, Op, Program};

const UNARY: [(&str, Fn1); 22] = [
    ("abs", Fn1::Abs),
    ("fabs", Fn1::Abs),
    ("acos", Fn1::Acos),
    ("asin", Fn1::Asin),
    ("atan", Fn1::Atan),
    ("ceil", Fn1::Ceil),
    ("cos", Fn1::Cos),
    ("cosh", Fn1::Cosh),
    ("exp", Fn1::Exp),
    ("floor", Fn1::Floor),
    ("log", Fn1::Log),
    ("log10", Fn1::Log10),
    ("round", Fn1::Round),
    ("sin", Fn1::Sin),
    ("sinh", Fn1::Sinh),
    ("sqrt", Fn1::Sqrt),
    ("tan", Fn1::Tan),
    ("tanh", Fn1::Tanh),
    ("acosh", Fn1::Acosh),
    ("asinh", Fn1::Asinh),
    ("atanh", Fn1::Atanh),
    ("log1p", Fn1::Log1p),
];

const BINARY: [(&str, Fn2); 11] = [
    ("atan2", Fn2::Atan2),
    ("fmod", Fn2::Rem),
    ("pow", Fn2::Pow),
    ("eq", Fn2::Eq),
    ("neq", Fn2::Neq),
    ("gt", Fn2::Gt),
    ("ge", Fn2::Ge),
    ("lt", Fn2::Lt),
    ("le", Fn2::Le),
    ("max", Fn2::Max),
    ("min", Fn2::Min),
];

#[derive(Clone, Debug, PartialEq)]
enum Tok {
    Num(f64),
    Name(String),
    Sym(char),
}

fn tokens(text: &str) -> Result<Vec<Tok>, String> {
    let b = text.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while let Some(&c) = b.get(i) {
        let c = c as char;
        if c.is_ascii_whitespace() {
            i += 1;
        } else if c.is_ascii_digit() || c == '.' {
            let start = i;
            while let Some(&d) = b.get(i) {
                let d = d as char;
                let exp_sign =
                    (d == '+' || d == '-') && matches!(b.get(i.wrapping_sub(1)), Some(b'e' | b'E'));
                if d.is_ascii_digit() || d == '.' || d == 'e' || d == 'E' || exp_sign {
                    i += 1;
                } else {
                    break;
                }
            }
            let s = &text[start..i];
            out.push(Tok::Num(
                s.parse().map_err(|_| format!("`{s}` is not a number"))?,
            ));
        } else if c.is_ascii_alphabetic() || c == '_' {
            let start = i;
            while b
                .get(i)
                .is_some_and(|&d| d.is_ascii_alphanumeric() || d == b'_')
            {
                i += 1;
            }
            out.push(Tok::Name(text[start..i].to_string()));
        } else if "+-*/%^!~(),".contains(c) {
            out.push(Tok::Sym(c));
            i += 1;
        } else {
            return Err(format!("unexpected `{c}`"));
        }
    }
    Ok(out)
}

struct Parser<'a> {
    toks: Vec<Tok>,
    at: usize,
    inputs: &'a [&'a str],
    outputs: &'a [&'a str],
    ops: Vec<Op>,
}

impl Parser<'_> {
    fn peek(&self) -> Option<&Tok> {
        self.toks.get(self.at)
    }

    fn eat_sym(&mut self, c: char) -> bool {
        let hit = self.peek() == Some(&Tok::Sym(c));
        self.at += usize::from(hit);
        hit
    }

    fn eat_word(&mut self, w: &str) -> bool {
        let hit = matches!(self.peek(), Some(Tok::Name(n)) if n == w);
        self.at += usize::from(hit);
        hit
    }

    /// `level` 0: or, 1: and, 2: + -, 3: * / %.
    fn binary(&mut self, level: usize) -> Result<(), String> {
        if level == 4 {
            return self.power();
        }
        self.binary(level + 1)?;
        loop {
            let f = match level {
                0 if self.eat_word("or") => Fn2::Or,
                1 if self.eat_word("and") => Fn2::And,
                2 if self.eat_sym('+') => Fn2::Add,
                2 if self.eat_sym('-') => Fn2::Sub,
                3 if self.eat_sym('*') => Fn2::Mul,
                3 if self.eat_sym('/') => Fn2::Div,
                3 if self.eat_sym('%') => Fn2::Rem,
                _ => return Ok(()),
            };
            self.binary(level + 1)?;
            self.ops.push(Op::Binary(f));
        }
    }

    /// `unary [^ power]`, right to left.
    fn power(&mut self) -> Result<(), String> {
        self.unary()?;
        if self.eat_sym('^') {
            self.power()?;
            self.ops.push(Op::Binary(Fn2::Pow));
        }
        Ok(())
    }

    fn unary(&mut self) -> Result<(), String> {
        let f = if self.eat_sym('!') {
            Some(Fn1::Not)
        } else if self.eat_sym('~') || self.eat_sym('-') {
            Some(Fn1::Negate)
        } else if self.eat_sym('+') {
            return self.unary();
        } else {
            None
        };
        match f {
            Some(f) => {
                self.unary()?;
                self.ops.push(Op::Unary(f));
                Ok(())
            }
            None => self.primary(),
        }
    }

    fn primary(&mut self) -> Result<(), String> {
        let tok = self.peek().cloned();
        self.at += 1;
        match tok {
            Some(Tok::Num(v)) => self.ops.push(Op::Num(v)),
            Some(Tok::Sym('(')) => {
                self.binary(0)?;
                if !self.eat_sym(')') {
                    return Err("a `(` is not closed".into());
                }
            }
            Some(Tok::Name(n)) if self.peek() == Some(&Tok::Sym('(')) => self.call(&n)?,
            Some(Tok::Name(n)) => self.variable(&n)?,
            Some(t) => return Err(format!("unexpected {t:?}")),
            None => return Err("the expression ends too soon".into()),
        }
        Ok(())
    }

    fn call(&mut self, name: &str) -> Result<(), String> {
        self.at += 1; // `(`
        self.binary(0)?;
        let op = if let Some((_, f)) = UNARY.iter().find(|e| e.0 == name) {
            Op::Unary(*f)
        } else if let Some((_, f)) = BINARY.iter().find(|e| e.0 == name) {
            if !self.eat_sym(',') {
                return Err(format!("`{name}` takes two arguments"));
            }
            self.binary(0)?;
            Op::Binary(*f)
        } else {
            return Err(format!("unknown function `{name}`"));
        };
        if !self.eat_sym(')') {
            return Err(format!("`{name}(`: a `)` is missing"));
        }
        self.ops.push(op);
        Ok(())
    }

    fn variable(&mut self, name: &str) -> Result<(), String> {
        if let Some(i) = self.inputs.iter().position(|v| *v == name) {
            self.ops.push(Op::Input(i));
        } else if let Some(o) = self.outputs.iter().position(|v| *v == name) {
            self.ops.push(Op::Output(o));
        } else if name == "x" {
            return Err("`x` (the rule strength in a consequent) is not supported".into());
        } else {
            return Err(format!("`{name}` is not a variable of this system"));
        }
        Ok(())
    }
}

/// The most tokens a function's text may have: four per operation of the
/// longest program (an operation with its parentheses and separator).
const MAX_TOKENS: usize = 4 * fuzzy::MAX_OPS;

/// `text` as a program over the variables named `inputs` and `outputs`.
pub(crate) fn parse(text: &str, inputs: &[&str], outputs: &[&str]) -> Result<Program, String> {
    let toks = tokens(text)?;
    // The parser recurses once per nesting level: bound the input before it
    // (a program within the operation limit never needs this many tokens).
    if toks.len() > MAX_TOKENS {
        return Err(format!(
            "a function of {} tokens is longer than {MAX_TOKENS}",
            toks.len()
        ));
    }
    let mut p = Parser {
        toks,
        at: 0,
        inputs,
        outputs,
        ops: Vec::new(),
    };
    p.binary(0)?;
    if let Some(t) = p.peek() {
        return Err(format!("unexpected {t:?} after the expression"));
    }
    Program::new(&p.ops).map_err(|e| e.0)
}
