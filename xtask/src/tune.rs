//! `cargo xtask tune`: the controllers tuned as users would (crate `tuning`).

pub use tuning::tune::{TuneArgs, run};
