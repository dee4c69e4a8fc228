//! `cargo xtask accept`: the motion-system acceptance tests on the simulated
//! platform (crate `sim-accept`).

pub use sim_accept::accept::run;
pub use sim_accept::rig::AcceptArgs;
