//! What the fuzzy benches and examples share: the shipped tuner and the
//! deterministic inputs they are measured on (the fuzzylite comparison,
//! `scripts/fuzzylite_tuner_bench.cpp`, draws the same ones).
#![allow(dead_code)]

/// The shipped tuner (`configs/fuzzy_tuner.toml`).
pub const TUNER_TOML: &str = include_str!("../../../../configs/fuzzy_tuner.toml");

/// A xorshift stream of numbers on [0, 1) from `seed`.
pub fn xorshift(seed: u64) -> impl FnMut() -> f64 {
    let mut s = seed;
    move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// `sys` evaluated at each of `xs` in turn (4096 of them), as `name` in
/// the group `g`.
pub fn bench_in_turn<const N: usize>(
    g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    name: &str,
    sys: &fuzzy::FuzzySystem,
    xs: &[[f64; N]],
) {
    g.bench_function(name, |b| {
        let mut ws = sys.workspace();
        let mut out = [0.0];
        let mut k = 0usize;
        b.iter(|| {
            k = (k + 1) & 4095;
            sys.evaluate(std::hint::black_box(&xs[k]), &mut out, &mut ws)
                .ok();
            out[0]
        })
    });
}

/// `n` deterministic inputs spread over (and a little beyond) the tuner's
/// universes, so every branch of the memberships is taken and the branch
/// predictor is not flattered by a fixed point.
pub fn tuner_inputs(n: usize) -> Vec<[f64; 3]> {
    let mut next = xorshift(0x1234_5678_9abc_def0);
    (0..n)
        .map(|_| [next() * 2.4 - 1.2, next() * 2.4 - 1.2, next() * 1.2 - 0.1])
        .collect()
}
