//! MATLAB `.fis` export and import (feature `std`).

use std::fmt::Write as _;
use std::path::Path;

use crate::config::{ConfigError, ConfigErrorKind, STRING_LABEL, Source, kind_of};
use crate::engine::{Conjunction, Defuzzifier, Engine, OutOfRange};
use crate::membership::{Membership, OutputTerm};

/// Prints `v` in the shortest decimal form that parses back to the same `f64`.
pub(crate) fn num(v: f64) -> String {
    if v == 0.0 {
        // Avoid "-0", which some readers mis-handle.
        return "0".to_string();
    }
    format!("{v}")
}

/// The membership with open shoulders replaced by finite corners one range
/// width beyond the range: identical degrees for every input in the range.
pub(crate) fn finite_membership(m: &Membership, min: f64, max: f64) -> Membership {
    match *m {
        Membership::Trapezoid { a, b, c, d } => {
            let width = max - min;
            let (a, b) = if a.is_infinite() {
                let low = (min - width).min(c);
                (low, low)
            } else {
                (a, b)
            };
            let (c, d) = if d.is_infinite() {
                let high = (max + width).max(b);
                (high, high)
            } else {
                (c, d)
            };
            Membership::Trapezoid { a, b, c, d }
        }
        other => other,
    }
}

/// The system as a MATLAB Fuzzy Logic Toolbox `.fis` file (`Type='sugeno'`).
///
/// Open shoulders are written as finite corners beyond the range (same degrees
/// on the range). What `.fis` cannot say: the out-of-range policy (MATLAB does
/// not clamp; this crate clamps or refuses), and the default output when no
/// rule fires (MATLAB returns the middle of the output range): keep inputs in
/// range and the default at mid-range for identical results in MATLAB.
pub fn to_fis<
    const NI: usize,
    const NO: usize,
    const NT: usize,
    const NR: usize,
    const NW: usize,
>(
    engine: &Engine<NI, NO, NT, NR, NW>,
) -> String {
    let mut s = String::new();
    let and_method = match engine.conjunction() {
        Conjunction::Product => "prod",
        Conjunction::Minimum => "min",
    };
    let defuzz = match engine.defuzzifier() {
        Defuzzifier::WeightedAverage => "wtaver",
        Defuzzifier::WeightedSum => "wtsum",
    };
    let _ = writeln!(s, "[System]");
    let _ = writeln!(s, "Name='{}'", engine.name());
    let _ = writeln!(s, "Type='sugeno'");
    let _ = writeln!(s, "Version=2.0");
    let _ = writeln!(s, "NumInputs={}", engine.inputs().len());
    let _ = writeln!(s, "NumOutputs={}", engine.outputs().len());
    let _ = writeln!(s, "NumRules={}", engine.rules().len());
    let _ = writeln!(s, "AndMethod='{and_method}'");
    let _ = writeln!(s, "OrMethod='probor'");
    let _ = writeln!(s, "ImpMethod='prod'");
    let _ = writeln!(s, "AggMethod='sum'");
    let _ = writeln!(s, "DefuzzMethod='{defuzz}'");
    for (i, var) in engine.inputs().iter().enumerate() {
        let (min, max) = var.range();
        let _ = writeln!(s);
        let _ = writeln!(s, "[Input{}]", i + 1);
        let _ = writeln!(s, "Name='{}'", var.name());
        let _ = writeln!(s, "Range=[{} {}]", num(min), num(max));
        let _ = writeln!(s, "NumMFs={}", var.term_count());
        for (k, (name, m)) in var.terms().enumerate() {
            let (kind, params) = match finite_membership(m, min, max) {
                Membership::Trapezoid { a, b, c, d } => ("trapmf", vec![a, b, c, d]),
                Membership::Triangle { a, b, c } => ("trimf", vec![a, b, c]),
                Membership::Gaussian { mean, sigma } => ("gaussmf", vec![sigma, mean]),
                Membership::Bell {
                    center,
                    width,
                    slope,
                } => ("gbellmf", vec![width, slope, center]),
            };
            let _ = writeln!(s, "MF{}='{}':'{}',[{}]", k + 1, name, kind, join(&params));
        }
    }
    let n_inputs = engine.inputs().len();
    for (o, var) in engine.outputs().iter().enumerate() {
        let (min, max) = var.range();
        let _ = writeln!(s);
        let _ = writeln!(s, "[Output{}]", o + 1);
        let _ = writeln!(s, "Name='{}'", var.name());
        let _ = writeln!(s, "Range=[{} {}]", num(min), num(max));
        let _ = writeln!(s, "NumMFs={}", var.term_count());
        for (k, (name, t)) in var.terms().enumerate() {
            let (kind, params) = match t {
                OutputTerm::Constant(v) => ("constant", vec![*v]),
                OutputTerm::Linear {
                    coefficients,
                    constant,
                } => {
                    let mut p: Vec<f64> = coefficients.iter().take(n_inputs).copied().collect();
                    p.push(*constant);
                    ("linear", p)
                }
            };
            let _ = writeln!(s, "MF{}='{}':'{}',[{}]", k + 1, name, kind, join(&params));
        }
    }
    let _ = writeln!(s);
    let _ = writeln!(s, "[Rules]");
    for rule in engine.rules() {
        let ant: Vec<String> = (0..n_inputs)
            .map(|i| rule.antecedent(i).map_or(0, |t| t + 1).to_string())
            .collect();
        let cons: Vec<String> = (0..engine.outputs().len())
            .map(|o| rule.consequent(o).map_or(0, |t| t + 1).to_string())
            .collect();
        let _ = writeln!(
            s,
            "{}, {} ({}) : 1",
            ant.join(" "),
            cons.join(" "),
            num(rule.weight())
        );
    }
    s
}

/// The message for a refused term, without repeating the context the error
/// already carries.
fn term_message(e: &crate::FuzzyError, what: &str, var: &str, term: &str) -> String {
    match e {
        crate::FuzzyError::InvalidMembership { .. }
        | crate::FuzzyError::InvalidOutputTerm { .. } => e.to_string(),
        crate::FuzzyError::DuplicateName { .. } => {
            format!("{what} `{var}`: duplicate term name `{term}`")
        }
        _ => format!("{what} `{var}`, term `{term}`: {e}"),
    }
}

fn join(v: &[f64]) -> String {
    v.iter().map(|x| num(*x)).collect::<Vec<_>>().join(" ")
}

/// Turns a `.fis` name into an identifier (other characters become `_`).
fn sanitize(name: &str) -> String {
    let mut out: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect();
    if out.is_empty() || out.starts_with(|c: char| c.is_ascii_digit()) {
        out.insert(0, '_');
    }
    out.truncate(crate::name::MAX_NAME_LEN);
    out
}

struct MfLine {
    name: String,
    kind: String,
    params: Vec<f64>,
    line: usize,
}

#[derive(Default)]
struct VarSection {
    name: Option<String>,
    range: Option<(f64, f64)>,
    mfs: Vec<MfLine>,
    line: usize,
}

fn unquote(v: &str) -> &str {
    v.trim().trim_matches('\'')
}

fn parse_numbers(v: &str) -> Option<Vec<f64>> {
    let inner = v.trim().strip_prefix('[')?.strip_suffix(']')?;
    inner
        .split(|c: char| c.is_whitespace() || c == ',')
        .filter(|t| !t.is_empty())
        .map(|t| match t {
            "Inf" | "inf" => Some(f64::INFINITY),
            "-Inf" | "-inf" => Some(f64::NEG_INFINITY),
            _ => t.parse::<f64>().ok(),
        })
        .collect()
}

/// Which section of a `.fis` file the reader is in.
#[derive(Clone, Copy, PartialEq)]
enum Section {
    None,
    System,
    Input,
    Output,
    Rules,
}

/// A `.fis` file as read, before any check of meaning: the `[System]` keys
/// (key, value, line), the variables' sections and the rule lines (text, line).
#[derive(Default)]
struct FisFile {
    system: Vec<(String, String, usize)>,
    inputs: Vec<VarSection>,
    outputs: Vec<VarSection>,
    rules: Vec<(String, usize)>,
}

impl FisFile {
    /// The `[System]` entry for `key`, if given.
    fn system_key(&self, key: &str) -> Option<&(String, String, usize)> {
        self.system.iter().find(|(k, _, _)| k == key)
    }
}

/// Reads `.fis` text into its sections (comments and blank lines skipped).
fn read_fis(src: &Source<'_>) -> Result<FisFile, ConfigError> {
    use ConfigErrorKind as K;
    let mut fis = FisFile::default();
    let mut section = Section::None;
    for (k, raw_line) in src.text.lines().enumerate() {
        let line_no = k + 1;
        let line = raw_line.trim();
        if line.is_empty() || line.starts_with('%') || line.starts_with('#') {
            continue;
        }
        if line.starts_with('[') && line.ends_with(']') {
            section = section_head(src, &mut fis, line, line_no)?;
            continue;
        }
        match section {
            Section::None => {
                return Err(src.error(
                    Some(line_no),
                    K::Syntax,
                    "text before the [System] section",
                ));
            }
            Section::Rules => fis.rules.push((line.to_string(), line_no)),
            Section::System => {
                let (key, value) = key_value(src, line, line_no)?;
                fis.system
                    .push((key.trim().to_string(), unquote(value).to_string(), line_no));
            }
            Section::Input | Section::Output => {
                let var = if section == Section::Input {
                    fis.inputs.last_mut()
                } else {
                    fis.outputs.last_mut()
                };
                let Some(var) = var else {
                    return Err(src.error(
                        Some(line_no),
                        K::Syntax,
                        "key outside a variable section",
                    ));
                };
                variable_key(src, var, line, line_no)?;
            }
        }
    }
    Ok(fis)
}

/// A section header `[System]`, `[InputN]`, `[OutputN]` or `[Rules]`: the
/// section it opens (a variable's sections must come in order 1, 2, ...).
fn section_head(
    src: &Source<'_>,
    fis: &mut FisFile,
    line: &str,
    line_no: usize,
) -> Result<Section, ConfigError> {
    let head = &line[1..line.len() - 1];
    if head == "System" {
        Ok(Section::System)
    } else if head == "Rules" {
        Ok(Section::Rules)
    } else if let Some(n) = head.strip_prefix("Input") {
        open_variable(src, &mut fis.inputs, "Input", n, line, line_no)?;
        Ok(Section::Input)
    } else if let Some(n) = head.strip_prefix("Output") {
        open_variable(src, &mut fis.outputs, "Output", n, line, line_no)?;
        Ok(Section::Output)
    } else {
        Err(src.error(
            Some(line_no),
            ConfigErrorKind::Syntax,
            format!("unknown section `{line}`"),
        ))
    }
}

/// Starts the section of variable number `n` (text after `Input`/`Output`,
/// `what`): it must be the next in order.
fn open_variable(
    src: &Source<'_>,
    vars: &mut Vec<VarSection>,
    what: &str,
    n: &str,
    line: &str,
    line_no: usize,
) -> Result<(), ConfigError> {
    use ConfigErrorKind as K;
    let index: usize = n
        .parse()
        .map_err(|_| src.error(Some(line_no), K::Syntax, format!("bad section `{line}`")))?;
    if index != vars.len() + 1 {
        return Err(src.error(
            Some(line_no),
            K::Syntax,
            format!(
                "section `{line}` out of order (expected [{what}{}])",
                vars.len() + 1
            ),
        ));
    }
    vars.push(VarSection {
        line: line_no,
        ..Default::default()
    });
    Ok(())
}

/// Splits `key=value` (both untrimmed).
fn key_value<'l>(
    src: &Source<'_>,
    line: &'l str,
    line_no: usize,
) -> Result<(&'l str, &'l str), ConfigError> {
    line.split_once('=').ok_or_else(|| {
        src.error(
            Some(line_no),
            ConfigErrorKind::Syntax,
            format!("expected key=value, found `{line}`"),
        )
    })
}

/// One `key=value` line of an input or output section: `Name`, `Range` or
/// `MFk` (others are skipped).
fn variable_key(
    src: &Source<'_>,
    var: &mut VarSection,
    line: &str,
    line_no: usize,
) -> Result<(), ConfigError> {
    let (key, value) = key_value(src, line, line_no)?;
    let key = key.trim();
    match key {
        "Name" => var.name = Some(unquote(value).to_string()),
        "Range" => {
            let r = parse_numbers(value).unwrap_or_default();
            let [min, max] = r.as_slice() else {
                return Err(src.error(
                    Some(line_no),
                    ConfigErrorKind::InvalidRange,
                    format!("Range `{}` is not [min max]", value.trim()),
                ));
            };
            var.range = Some((*min, *max));
        }
        "NumMFs" => {}
        _ if key.starts_with("MF") => var.mfs.push(mf_line(src, value, line, line_no)?),
        _ => {} // other keys (e.g. NumMFs) carry nothing we need
    }
    Ok(())
}

/// The value of `MFk='name':'type',[params]`.
fn mf_line(
    src: &Source<'_>,
    value: &str,
    line: &str,
    line_no: usize,
) -> Result<MfLine, ConfigError> {
    use ConfigErrorKind as K;
    let malformed = || {
        src.error(
            Some(line_no),
            K::Syntax,
            format!("expected MFk='name':'type',[params], found `{line}`"),
        )
    };
    let (name_part, rest) = value.split_once(':').ok_or_else(malformed)?;
    let (kind_part, params) = rest.split_once(',').ok_or_else(malformed)?;
    let params = parse_numbers(params).ok_or_else(|| {
        src.error(
            Some(line_no),
            K::Syntax,
            format!("bad parameter list `{}`", params.trim()),
        )
    })?;
    Ok(MfLine {
        name: unquote(name_part).to_string(),
        kind: unquote(kind_part).to_string(),
        params,
        line: line_no,
    })
}

/// The `[System]` section's conjunction and defuzzifier (refusing a
/// non-Sugeno `Type`).
fn fis_options(src: &Source<'_>, fis: &FisFile) -> Result<(Conjunction, Defuzzifier), ConfigError> {
    use ConfigErrorKind as K;
    if let Some((_, ty, line)) = fis.system_key("Type")
        && ty != "sugeno"
    {
        return Err(src.error(
            Some(*line),
            K::Unsupported,
            format!("Type='{ty}': only Takagi-Sugeno ('sugeno') systems are supported"),
        ));
    }
    let conjunction = match fis.system_key("AndMethod") {
        None => Conjunction::Product,
        Some((_, m, _)) if m == "prod" => Conjunction::Product,
        Some((_, m, _)) if m == "min" => Conjunction::Minimum,
        Some((_, m, line)) => {
            return Err(src.error(
                Some(*line),
                K::Unsupported,
                format!("AndMethod='{m}': only 'prod' and 'min' are supported"),
            ));
        }
    };
    let defuzzifier = match fis.system_key("DefuzzMethod") {
        None => Defuzzifier::WeightedAverage,
        Some((_, m, _)) if m == "wtaver" => Defuzzifier::WeightedAverage,
        Some((_, m, _)) if m == "wtsum" => Defuzzifier::WeightedSum,
        Some((_, m, line)) => {
            return Err(src.error(
                Some(*line),
                K::Unsupported,
                format!("DefuzzMethod='{m}': only 'wtaver' and 'wtsum' are supported"),
            ));
        }
    };
    Ok((conjunction, defuzzifier))
}

/// An input membership line as a [`Membership`] (MATLAB's parameter orders).
fn fis_membership(
    mf: &MfLine,
    src: &Source<'_>,
    vname: &str,
    tname: &str,
) -> Result<Membership, ConfigError> {
    use ConfigErrorKind as K;
    Ok(match (mf.kind.as_str(), mf.params.as_slice()) {
        ("trapmf", [a, b, c, d]) => Membership::Trapezoid {
            a: *a,
            b: *b,
            c: *c,
            d: *d,
        },
        ("trimf", [a, b, c]) => Membership::Triangle {
            a: *a,
            b: *b,
            c: *c,
        },
        ("gaussmf", [sigma, mean]) => Membership::Gaussian {
            mean: *mean,
            sigma: *sigma,
        },
        ("gbellmf", [width, slope, center]) => Membership::Bell {
            center: *center,
            width: *width,
            slope: *slope,
        },
        (kind @ ("trapmf" | "trimf" | "gaussmf" | "gbellmf"), p) => {
            return Err(src.error(
                Some(mf.line),
                K::InvalidMembership,
                format!(
                    "input `{vname}`, term `{tname}`: wrong number of parameters for {kind}: {}",
                    p.len()
                ),
            ));
        }
        (kind, _) => {
            return Err(src.error(Some(mf.line), K::Unsupported, format!("input `{vname}`, term `{tname}`: membership type '{kind}' is not supported (trapmf, trimf, gaussmf, gbellmf)")));
        }
    })
}

/// An output membership line as a Sugeno consequent (`constant` or `linear`
/// over `n_inputs` inputs).
fn fis_output_term<const NI: usize>(
    mf: &MfLine,
    src: &Source<'_>,
    vname: &str,
    tname: &str,
    n_inputs: usize,
) -> Result<OutputTerm<NI>, ConfigError> {
    use ConfigErrorKind as K;
    Ok(match (mf.kind.as_str(), mf.params.as_slice()) {
        ("constant", [c]) => OutputTerm::Constant(*c),
        ("linear", p) if p.len() == n_inputs + 1 => {
            let mut coefficients = [0.0; NI];
            for (slot, c) in coefficients.iter_mut().zip(p.iter().take(n_inputs)) {
                *slot = *c;
            }
            OutputTerm::Linear {
                coefficients,
                constant: p.last().copied().unwrap_or(0.0),
            }
        }
        (kind @ ("constant" | "linear"), p) => {
            return Err(src.error(
                Some(mf.line),
                K::InvalidValue,
                format!(
                    "output `{vname}`, term `{tname}`: wrong number of parameters for {kind}: {}",
                    p.len()
                ),
            ));
        }
        (kind, _) => {
            return Err(src.error(Some(mf.line), K::Unsupported, format!("output `{vname}`, term `{tname}`: '{kind}' is not a Sugeno consequent (constant, linear)")));
        }
    })
}

/// A rule's premise or conclusion part, `n` indices (1-based, 0 = absent;
/// fuzzylite writes `1.000`), as term indices.
fn rule_indices(
    src: &Source<'_>,
    (text, line): (&str, usize),
    part: &str,
    n: usize,
) -> Result<Vec<Option<usize>>, ConfigError> {
    use ConfigErrorKind as K;
    let bad = |m: String| src.error(Some(line), K::RuleSyntax, format!("rule `{text}`: {m}"));
    let v: Vec<i64> = part
        .split_whitespace()
        .map(|t| match t.parse::<f64>() {
            Ok(v) if v.fract() == 0.0 && v.abs() < 1e9 => Ok(v as i64),
            _ => Err(bad(format!("`{t}` is not an integer"))),
        })
        .collect::<Result<_, _>>()?;
    if v.len() != n {
        return Err(bad(format!("expected {n} indices, found {}", v.len())));
    }
    v.into_iter()
        .map(|t| match t {
            0 => Ok(None),
            t if t > 0 => Ok(Some((t - 1) as usize)),
            _ => Err(src.error(
                Some(line),
                K::Unsupported,
                format!("rule `{text}`: negated terms (NOT) are not supported"),
            )),
        })
        .collect()
}

impl<const NI: usize, const NO: usize, const NT: usize, const NR: usize, const NW: usize>
    Engine<NI, NO, NT, NR, NW>
{
    /// Imports a MATLAB `.fis` system (Sugeno type; `trapmf`, `trimf`, `gaussmf`,
    /// `gbellmf` inputs; `constant`, `linear` outputs; `AndMethod` `prod` or
    /// `min`; `DefuzzMethod` `wtaver` or `wtsum`; AND rules). Inputs clamp out of
    /// range; each output's default is the middle of its range (MATLAB's value
    /// when no rule fires). Names that are not identifiers get `_` for each
    /// other character. Errors name `file` and the line.
    pub fn from_fis_named(text: &str, file: &str) -> Result<Self, ConfigError> {
        let src = Source { file, text };
        let fis = read_fis(&src)?;
        let (conjunction, defuzzifier) = fis_options(&src, &fis)?;
        let name = sanitize(
            fis.system_key("Name")
                .map_or("imported", |(_, v, _)| v.as_str()),
        );
        let mut engine = Engine::new(&name, conjunction, defuzzifier).map_err(|e| {
            src.error(
                fis.system_key("Name").map(|(_, _, l)| *l),
                kind_of(&e),
                format!("system name: {e}"),
            )
        })?;
        for (i, var) in fis.inputs.iter().enumerate() {
            engine.add_fis_input(&src, i, var)?;
        }
        let n_inputs = fis.inputs.len();
        for (o, var) in fis.outputs.iter().enumerate() {
            engine.add_fis_output(&src, o, var, n_inputs)?;
        }
        let n_outputs = fis.outputs.len();
        for (text, line) in &fis.rules {
            engine.add_fis_rule(&src, (text, *line), (n_inputs, n_outputs))?;
        }
        Ok(engine)
    }

    /// Adds input number `i` (0-based) of a `.fis` file, clamping out of range.
    fn add_fis_input(
        &mut self,
        src: &Source<'_>,
        i: usize,
        var: &VarSection,
    ) -> Result<(), ConfigError> {
        let vname = sanitize(var.name.as_deref().unwrap_or(&format!("input{}", i + 1)));
        let (min, max) = var.range.ok_or_else(|| {
            src.error(
                Some(var.line),
                ConfigErrorKind::InvalidRange,
                format!("input `{vname}` has no Range"),
            )
        })?;
        let index = self
            .add_input(&vname, min, max, OutOfRange::Clamp)
            .map_err(|e| src.error(Some(var.line), kind_of(&e), format!("input `{vname}`: {e}")))?;
        for mf in &var.mfs {
            let tname = sanitize(&mf.name);
            let m = fis_membership(mf, src, &vname, &tname)?;
            self.add_input_term(index, &tname, m).map_err(|e| {
                src.error(
                    Some(mf.line),
                    kind_of(&e),
                    term_message(&e, "input", &vname, &tname),
                )
            })?;
        }
        Ok(())
    }

    /// Adds output number `o` (0-based) of a `.fis` file, its default the
    /// middle of its range.
    fn add_fis_output(
        &mut self,
        src: &Source<'_>,
        o: usize,
        var: &VarSection,
        n_inputs: usize,
    ) -> Result<(), ConfigError> {
        let vname = sanitize(var.name.as_deref().unwrap_or(&format!("output{}", o + 1)));
        let (min, max) = var.range.ok_or_else(|| {
            src.error(
                Some(var.line),
                ConfigErrorKind::InvalidRange,
                format!("output `{vname}` has no Range"),
            )
        })?;
        let index = self
            .add_output(&vname, min, max, 0.5 * (min + max))
            .map_err(|e| {
                src.error(
                    Some(var.line),
                    kind_of(&e),
                    format!("output `{vname}`: {e}"),
                )
            })?;
        for mf in &var.mfs {
            let tname = sanitize(&mf.name);
            let term = fis_output_term::<NI>(mf, src, &vname, &tname, n_inputs)?;
            self.add_output_term(index, &tname, term).map_err(|e| {
                src.error(
                    Some(mf.line),
                    kind_of(&e),
                    term_message(&e, "output", &vname, &tname),
                )
            })?;
        }
        Ok(())
    }

    /// Adds one `.fis` rule line `a b c, y (w) : 1` (AND rules only).
    fn add_fis_rule(
        &mut self,
        src: &Source<'_>,
        (text, line): (&str, usize),
        (n_inputs, n_outputs): (usize, usize),
    ) -> Result<(), ConfigError> {
        use ConfigErrorKind as K;
        let bad = |m: String| src.error(Some(line), K::RuleSyntax, format!("rule `{text}`: {m}"));
        let (body, connection) = text
            .split_once(':')
            .ok_or_else(|| bad("missing `: connection`".into()))?;
        if connection.trim().parse::<f64>() != Ok(1.0) {
            return Err(src.error(
                Some(line),
                K::Unsupported,
                format!("rule `{text}`: only AND rules (connection 1) are supported"),
            ));
        }
        let (body, weight) = match body.split_once('(') {
            Some((b, w)) => {
                let w = w.trim().trim_end_matches(')').trim();
                (
                    b,
                    w.parse::<f64>()
                        .map_err(|_| bad(format!("weight `{w}` is not a number")))?,
                )
            }
            None => (body, 1.0),
        };
        let (ant, cons) = body
            .split_once(',')
            .ok_or_else(|| bad("missing `,` between premise and conclusion".into()))?;
        let antecedent = rule_indices(src, (text, line), ant, n_inputs)?;
        let consequent = rule_indices(src, (text, line), cons, n_outputs)?;
        self.add_rule(&antecedent, &consequent, weight)
            .map_err(|e| {
                let kind = if matches!(e, crate::FuzzyError::Capacity { .. }) {
                    K::Capacity
                } else {
                    K::UnknownTerm
                };
                src.error(Some(line), kind, format!("rule `{text}`: {e}"))
            })?;
        Ok(())
    }

    /// Imports a `.fis` system from text (errors name the file as `<string>`).
    pub fn from_fis_str(text: &str) -> Result<Self, ConfigError> {
        Self::from_fis_named(text, STRING_LABEL)
    }

    /// Imports a `.fis` file.
    pub fn from_fis_file(path: impl AsRef<Path>) -> Result<Self, ConfigError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError {
            file: path.display().to_string(),
            line: None,
            kind: ConfigErrorKind::Io,
            message: format!("cannot read: {e}"),
        })?;
        Self::from_fis_named(&text, &path.display().to_string())
    }
}
