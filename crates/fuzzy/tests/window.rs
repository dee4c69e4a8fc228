//! The ring buffer of (8)-(10) against a plain mean of the last n samples.

use fuzzy::ErrorWindow;
use proptest::prelude::*;

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn window_mean_is_the_mean_of_the_last_n(
        n in 1usize..=64,
        samples in prop::collection::vec((-1e3f64..1e3, -1e3f64..1e3, -1e6f64..1e6), 1..400),
    ) {
        let mut w = ErrorWindow::new(n).unwrap();
        for (k, s) in samples.iter().enumerate() {
            w.push([s.0, s.1, s.2]).unwrap();
            let start = (k + 1).saturating_sub(n);
            let last = &samples[start..=k];
            let m = w.mean().unwrap();
            let count = last.len() as f64;
            let want = [
                last.iter().map(|s| s.0).sum::<f64>() / count,
                last.iter().map(|s| s.1).sum::<f64>() / count,
                last.iter().map(|s| s.2).sum::<f64>() / count,
            ];
            prop_assert_eq!(w.len(), last.len());
            for q in 0..3 {
                let scale = [1e3, 1e3, 1e6][q];
                prop_assert!((m[q] - want[q]).abs() <= 1e-12 * scale, "q {} k {}: {} vs {}", q, k, m[q], want[q]);
            }
        }
    }
}

#[test]
fn window_length_is_checked() {
    assert!(ErrorWindow::new(0).is_err());
    assert!(ErrorWindow::new(65).is_err());
    let mut w = ErrorWindow::new(3).unwrap();
    assert_eq!(w.mean(), None);
    w.push([1.0, 2.0, 3.0]).unwrap();
    assert_eq!(w.mean(), Some([1.0, 2.0, 3.0]));
    w.clear();
    assert!(w.is_empty());
}

/// A long run of samples with a large offset: the incremental sum does not drift.
#[test]
fn no_drift_over_a_million_pushes() {
    let mut w = ErrorWindow::new(7).unwrap();
    for k in 0..1_000_000u64 {
        let v = 1e6 + (k % 13) as f64 * 0.1;
        w.push([v, -v, 0.1]).unwrap();
    }
    // The last 7 of k % 13 for k = 999_993..=999_999.
    let want: f64 = (999_993u64..1_000_000)
        .map(|k| 1e6 + (k % 13) as f64 * 0.1)
        .sum::<f64>()
        / 7.0;
    let m = w.mean().unwrap();
    assert!(
        (m[0] - want).abs() < 1e-9 && (m[1] + want).abs() < 1e-9 && (m[2] - 0.1).abs() < 1e-15,
        "{m:?} vs {want}"
    );
}
