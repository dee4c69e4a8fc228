//! The plan of a sweep or of one shard of it (`manifest.json`): what
//! `sweep merge` checks the shards agree on.

use serde::{Deserialize, Serialize};
use sim_harness::run::DriverKind;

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
    /// The loop the runs went through (`supervised`, `unsupervised`); absent in a manifest written before
    /// it existed, read as `unsupervised` (the only loop then). Shards that
    /// differ in it ran different sweeps.
    #[serde(default = "unsupervised")]
    pub driver: DriverKind,
    /// How many influential parameters the plots show.
    pub influence_plots: usize,
    /// This shard `(K, N)`.
    pub shard: (u64, u64),
}

/// The driver of a manifest that does not name one.
fn unsupervised() -> DriverKind {
    DriverKind::Unsupervised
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

#[cfg(test)]
mod tests {
    use super::*;

    fn manifest(driver: DriverKind, shard: (u64, u64)) -> Manifest {
        Manifest {
            sweep_toml: "[sweep]\n".into(),
            seed: 14,
            draws: 6,
            scenarios: vec!["paper-sine".into()],
            controllers: vec!["afc".into()],
            duration_s: None,
            calibrated: true,
            valves_identified: false,
            driver,
            influence_plots: 5,
            shard,
        }
    }

    /// Shards of one plan on different loops ran different sweeps (`sweep
    /// merge` refuses them); a manifest written before the loop was named
    /// reads as the unsupervised loop, the only one then, and merges with
    /// today's unsupervised shards.
    #[test]
    fn the_driver_is_part_of_the_plan() {
        let (a, b) = (
            manifest(DriverKind::Unsupervised, (0, 2)),
            manifest(DriverKind::Supervised, (1, 2)),
        );
        assert!(a.same_plan(&manifest(DriverKind::Unsupervised, (1, 2))));
        assert!(!a.same_plan(&b));
        let mut old = serde_json::to_value(&a).unwrap();
        old.as_object_mut().unwrap().remove("driver");
        let old: Manifest = serde_json::from_value(old).unwrap();
        assert_eq!(old.driver, DriverKind::Unsupervised);
        assert!(old.same_plan(&manifest(DriverKind::Unsupervised, (1, 2))));
        assert!(!old.same_plan(&b));
    }
}
