//! The plan of a sweep or of one shard of it (`manifest.json`): what
//! `sweep merge` checks the shards agree on.

use serde::{Deserialize, Serialize};

/// What a sweep (or one shard of it) runs: written as `manifest.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// `sweep.toml`'s text.
    pub sweep_toml: String,
    /// Base seed.
    pub seed: u64,
    /// Draws of the whole sweep.
    pub draws: u64,
    /// Scenarios, in report order.
    pub scenarios: Vec<String>,
    /// Controllers, in report order.
    pub controllers: Vec<String>,
    /// Duration override, s.
    pub duration_s: Option<f64>,
    /// Whether each draw's sensors were calibrated first.
    pub calibrated: bool,
    /// Whether each draw's valves were identified on its plant first (a
    /// calibrated sweep in a setting with identified valves); absent in a
    /// manifest written before it existed, read as `false`.
    #[serde(default)]
    pub valves_identified: bool,
    /// The loop the runs went through (`sim_harness::run::Driver::name`:
    /// `supervised`, `unsupervised`); absent in a manifest written before
    /// it existed, read as `unsupervised` (the only loop then). Shards that
    /// differ in it ran different sweeps.
    #[serde(default = "unsupervised")]
    pub driver: String,
    /// How many influential parameters the plots show.
    pub influence_plots: usize,
    /// This shard `(K, N)`.
    pub shard: (u64, u64),
}

/// The driver of a manifest that does not name one.
fn unsupervised() -> String {
    "unsupervised".into()
}

impl Manifest {
    /// The draws this shard runs.
    pub fn shard_draws(&self) -> impl Iterator<Item = u64> + '_ {
        (0..self.draws).filter(|k| k % self.shard.1 == self.shard.0)
    }
    /// The same plan, shard aside.
    pub(crate) fn same_plan(&self, o: &Manifest) -> bool {
        Manifest {
            shard: o.shard,
            ..self.clone()
        } == *o
    }
}
