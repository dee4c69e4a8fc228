//! One draw of the default sweep, as a user runs it: `xtask sweep --draws 1`
//! with the shipped `configs/sweep.toml` (both scenarios, every controller,
//! the drawn plant calibrated first), through the real binary, without plots,
//! on one rayon thread so that the wall time is the draw's CPU time.
//! `cargo bench -p xtask --bench draw`; docs/performance.md ("xtask sweep").
#![allow(missing_docs)]

use std::hint::black_box;
use std::path::Path;
use std::process::Command;

use criterion::{Criterion, criterion_group, criterion_main};

fn one_draw(root: &Path, out: &Path) {
    let status = Command::new(env!("CARGO_BIN_EXE_xtask"))
        .current_dir(root)
        .env("RAYON_NUM_THREADS", "1")
        .args(["sweep", "--draws", "1", "--no-plots", "--json", "--out"])
        .arg(out)
        .stdout(std::process::Stdio::null())
        .status()
        .expect("xtask runs");
    assert!(status.success(), "xtask sweep --draws 1 failed: {status}");
}

fn bench(c: &mut Criterion) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let out = tempfile::tempdir().expect("temporary directory");
    let mut g = c.benchmark_group("sweep");
    g.sample_size(10);
    g.bench_function(
        "one draw (paper-sine + multi-axis, five controllers, calibrated, 1 thread)",
        |b| b.iter(|| one_draw(black_box(&root), out.path())),
    );
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
