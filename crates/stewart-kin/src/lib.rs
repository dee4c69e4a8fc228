//! # stewart-kin
//!
//! Stewart platform kinematics and rigid-body dynamics (issue: workspace and stewart-kin).
//!
//! Not implemented yet: this crate is a placeholder in the workspace so that the
//! layout builds; see the open issue that fills it.
#![cfg_attr(not(feature = "std"), no_std)]
