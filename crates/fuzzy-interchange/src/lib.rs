//! # fuzzy-interchange: fuzzy systems in and out of files
//!
//! Reading and writing the `fuzzy` crate's one [`FuzzySystem`] (`std`; the
//! `fuzzy` crate itself is `no_std`):
//!
//! - this project's TOML (`configs/fuzzy_tuner.toml` is the worked example),
//!   with errors that name the file, line, variable, term, rule or table cell
//!   ([`ConfigError`]);
//! - MATLAB `.fis` as MATLAB, Octave's fuzzy-logic-toolkit and fuzzylite write
//!   it, read and written ([`system_to_fis`]);
//! - fuzzylite FLL, read and written ([`system_to_fll`]);
//! - the paper's tuner from its TOML, the system inline or from a `.fis` /
//!   `.fll` file named by `[tuner] system_file` ([`TunerToml`],
//!   [`load_tuner_toml`]).
//!
//! The readers are extension traits, so a reader reads as a constructor:
//! bring [`SystemFile`] or [`TunerToml`] into scope. `docs/fuzzy.md`
//! describes the formats, dialects and what each tool answers when no rule
//! fires.
//!
//! ```
//! use fuzzy_interchange::SystemFile;
//!
//! let fll = "Engine: demo
//! InputVariable: e
//!   range: -1 1
//!   lock-range: true
//!   term: neg Ramp 0 -1
//!   term: pos Ramp 0 1
//! OutputVariable: u
//!   range: -1 1
//!   default: nan
//!   term: minus Constant -1
//!   term: plus Constant 1
//! RuleBlock: r
//!   rule: if e is neg then u is minus
//!   rule: if e is pos then u is plus
//! ";
//! let sys = fuzzy::FuzzySystem::from_fll_str(fll)?;
//! let mut ws = sys.workspace(); // once; evaluate allocates nothing
//! let mut u = [0.0];
//! sys.evaluate(&[0.5], &mut u, &mut ws)?;
//! assert_eq!(u[0], 1.0); // only `pos` fires
//! sys.evaluate(&[0.0], &mut u, &mut ws)?;
//! assert!(u[0].is_nan()); // no rule fires: the file's `default: nan`
//!
//! // Written as .fis and read back, the system answers the same.
//! let again = fuzzy::FuzzySystem::from_fis_str(&fuzzy_interchange::system_to_fis(&sys))?;
//! let mut v = [0.0];
//! again.evaluate(&[0.5], &mut v, &mut again.workspace())?;
//! assert_eq!(v[0], 1.0);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

use std::path::Path;

use fuzzy::{FuzzySystem, SixLegTuner, Tuner};

mod draft;
mod fis;
mod fll;
mod function;
mod shapes;
mod toml;

pub use draft::MAX_NAME_LEN;
pub use fis::system_to_fis;
pub use fll::system_to_fll;
pub use toml::{ConfigError, ConfigErrorKind, STRING_LABEL, load_tuner_toml};

/// The smallest rule strength fuzzylite's C++ engine (6 and 7) fires a rule
/// at: `Rule::trigger` requires `Op::isGt(w, 0)`, false within its tolerance
/// `fuzzylite::macheps` = 1e-6. Systems read from FLL, and from `.fis`
/// files fuzzylite wrote, get it ([`FuzzySystem::with_firing_threshold`]).
pub const FUZZYLITE_FIRING_THRESHOLD: f64 = 1e-6;

/// Reads a system from a file by its extension: `.fll` (fuzzylite), `.toml`
/// (this project's format), anything else as `.fis`.
pub fn system_from_file(path: &Path) -> Result<FuzzySystem, ConfigError> {
    let ext = |e: &str| path.extension().is_some_and(|x| x.eq_ignore_ascii_case(e));
    let (text, file) = fis::read(path)?;
    if ext("fll") {
        fll::from_fll_named(&text, &file)
    } else if ext("toml") {
        toml::system_from_toml(&text, &file)
    } else {
        fis::from_fis_named(&text, &file)
    }
}

/// The readers as constructors of [`FuzzySystem`]: `FuzzySystem::from_fis_str(..)`
/// with this trait in scope.
pub trait SystemFile: Sized {
    /// Reads a `.fis` system (MATLAB, Octave or fuzzylite dialect; `Type`
    /// `sugeno` or `mamdani`, MATLAB's default); errors name `file` and the
    /// line. Inputs evaluate out of range as given (like MATLAB); each
    /// output's default (no rule fired) is the middle of its range, as MATLAB
    /// answers, or NaN in a file fuzzylite wrote, as fuzzylite answers.
    fn from_fis_named(text: &str, file: &str) -> Result<Self, ConfigError>;
    /// Reads a fuzzylite FLL system (fuzzylite 6 / 7); errors name `file`
    /// and the line. `lock-range` on inputs clamps, on outputs clamps the
    /// result; `default` is the output when no rule fires (`nan` allowed).
    fn from_fll_named(text: &str, file: &str) -> Result<Self, ConfigError>;
    /// Reads this project's TOML format; errors name `file` and the line.
    fn from_toml_named(text: &str, file: &str) -> Result<Self, ConfigError>;
    /// Reads a `.fis`, `.fll` or `.toml` file, by extension
    /// ([`system_from_file`]).
    fn from_file(path: impl AsRef<Path>) -> Result<Self, ConfigError>;

    /// [`SystemFile::from_fis_named`], the file named `<string>`.
    fn from_fis_str(text: &str) -> Result<Self, ConfigError> {
        Self::from_fis_named(text, STRING_LABEL)
    }
    /// [`SystemFile::from_fll_named`], the file named `<string>`.
    fn from_fll_str(text: &str) -> Result<Self, ConfigError> {
        Self::from_fll_named(text, STRING_LABEL)
    }
    /// [`SystemFile::from_toml_named`], the file named `<string>`.
    fn from_toml_str(text: &str) -> Result<Self, ConfigError> {
        Self::from_toml_named(text, STRING_LABEL)
    }
}

impl SystemFile for FuzzySystem {
    fn from_fis_named(text: &str, file: &str) -> Result<Self, ConfigError> {
        fis::from_fis_named(text, file)
    }
    fn from_fll_named(text: &str, file: &str) -> Result<Self, ConfigError> {
        fll::from_fll_named(text, file)
    }
    fn from_toml_named(text: &str, file: &str) -> Result<Self, ConfigError> {
        toml::system_from_toml(text, file)
    }
    fn from_file(path: impl AsRef<Path>) -> Result<Self, ConfigError> {
        system_from_file(path.as_ref())
    }
}

/// The tuner's loaders as constructors: `SixLegTuner::from_toml_file(..)`
/// with this trait in scope (`configs/fuzzy_tuner.toml`'s format).
pub trait TunerToml: Sized {
    /// A tuner from TOML text, naming the file `file` in errors; a
    /// `system_file` is relative to the working directory.
    fn from_toml_named(text: &str, file: &str) -> Result<Self, ConfigError>;
    /// A tuner from a TOML file (a `system_file` is relative to its
    /// directory).
    fn from_toml_file(path: impl AsRef<Path>) -> Result<Self, ConfigError>;
    /// [`TunerToml::from_toml_named`], the file named `<string>`.
    fn from_toml_str(text: &str) -> Result<Self, ConfigError> {
        Self::from_toml_named(text, STRING_LABEL)
    }
}

macro_rules! tuner_toml {
    ($t:ty) => {
        impl TunerToml for $t {
            fn from_toml_named(text: &str, file: &str) -> Result<Self, ConfigError> {
                let (system, settings) = load_tuner_toml(text, file, None)?;
                <$t>::new(system, settings).map_err(|e| toml::tuner_shape_error(file, e))
            }
            fn from_toml_file(path: impl AsRef<Path>) -> Result<Self, ConfigError> {
                let path = path.as_ref();
                let file = path.display().to_string();
                let text = toml::read(path)?;
                let (system, settings) = load_tuner_toml(&text, &file, path.parent())?;
                <$t>::new(system, settings).map_err(|e| toml::tuner_shape_error(&file, e))
            }
        }
    };
}

tuner_toml!(Tuner);
tuner_toml!(SixLegTuner);
