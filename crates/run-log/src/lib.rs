//! # run-log: one record per control period, simulated or on a rig
//!
//! A run of the control loop (`cargo xtask sim`, `afc-rig run --log`) is logged
//! as one [`Record`] per period: the reference, the estimate, the measured legs
//! and forces, the valve commands and the controller's internals (`u_a`, `u_f`,
//! the fuzzy output `F_i`, the inertial estimate `theta_hat` of the paper's
//! (14), the flow-gain fit). What only one side has is the record's extension,
//! so the columns are honest by type: a simulated run carries the plant's
//! [`Truth`], a rig run its raw channels and supervisor state ([`RigChannels`])
//! and no truth column at all.
//!
//! The record is written and read through the same type: as CSV with the `csv`
//! crate ([`CsvLog`], [`read_csv`]; `# key = value` lines above the header hold
//! the [`Meta`]), and as MCAP with one JSON-schema channel per group
//! ([`McapLog`]), which Foxglove opens as it is (File > Open local file). The
//! channels are listed in [`mcap_log`].
//!
//! ```
//! use run_log::{CsvLog, Meta, Record, Truth, read_csv_from};
//!
//! let meta = Meta::new("paper-sine", "afc", 0.01, "configs");
//! let mut log = CsvLog::<_, Truth>::new(Vec::new(), &meta).unwrap();
//! let mut r = Record::<Truth>::default();
//! r.t_s = 0.01;
//! r.ext.leg_length_m[2] = 1.3;
//! log.write(&r).unwrap();
//! let bytes = log.finish().unwrap();
//!
//! let (back_meta, rows) = read_csv_from::<Truth>(&bytes[..], "mem.csv").unwrap();
//! assert_eq!(back_meta, meta);
//! assert_eq!(rows, vec![r]);
//! // A simulated log is not a rig log: refused, naming the kind.
//! assert!(read_csv_from::<run_log::RigChannels>(&bytes[..], "mem.csv").is_err());
//! ```

mod csv_log;
pub mod mcap_log;
mod record;

pub use csv_log::{CsvLog, Meta, read_csv, read_csv_from};
pub use mcap_log::McapLog;
pub use record::{Extension, LEGS, POSE_AXES, Record, RigChannels, Truth};

use std::path::PathBuf;

/// Why a log could not be written or read.
///
/// A message names the file (and the line where there is one); the cause
/// (the OS, `csv`, `serde_json` or `mcap` error) is the error's `source()`
/// and is not repeated in the message, so a program that prints the chain
/// (anyhow's `{:#}`, or walking `source()`) says each cause once.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// The file could not be opened, read or written.
    #[error("{}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What the system said (the error's `source()`, not repeated in
        /// its message).
        #[source]
        source: std::io::Error,
    },
    /// A CSV line could not be written or parsed as a record.
    #[error("{}: line {line}", path.display())]
    Csv {
        /// The file.
        path: PathBuf,
        /// 1-based line, 0 when unknown.
        line: u64,
        /// What the csv crate said (the error's `source()`, not repeated
        /// in its message).
        #[source]
        source: csv::Error,
    },
    /// The `# key = value` lines are not a log of the expected kind.
    #[error("{}: line {line}: `{key}`: {reason}", path.display())]
    Meta {
        /// The file.
        path: PathBuf,
        /// 1-based line (of the header when a key is missing).
        line: u64,
        /// The key.
        key: String,
        /// What is wrong.
        reason: String,
    },
    /// The column header is not this kind's.
    #[error(
        "{}: line {line}: column {} is `{found}`, expected `{expected}` (not a {kind} run log of this version)",
        path.display(),
        column + 1
    )]
    Header {
        /// The file.
        path: PathBuf,
        /// 1-based line of the header.
        line: u64,
        /// 0-based column.
        column: usize,
        /// The kind expected.
        kind: &'static str,
        /// The column the schema has there (empty past its end).
        expected: String,
        /// The column the file has there (empty past its end).
        found: String,
    },
    /// A message could not be encoded as JSON.
    #[error("{}: JSON", path.display())]
    Json {
        /// The file.
        path: PathBuf,
        /// What serde_json said (the error's `source()`).
        #[source]
        source: serde_json::Error,
    },
    /// The MCAP writer failed.
    #[error("{}: MCAP", path.display())]
    Mcap {
        /// The file.
        path: PathBuf,
        /// What the mcap crate said (the error's `source()`).
        #[source]
        source: mcap::McapError,
    },
}
