//! # hal-sim
//!
//! Not implemented yet: this crate is a placeholder in the workspace so that the
//! layout builds; see the open issue that fills it.
