//! A small dense solver for the 6x6 systems of a control step.

use crate::{Matrix6, Vector6};

/// Solves `a x = b` by Gaussian elimination with partial pivoting, on the
/// stack. `None` if a pivot is zero or below `1e-14` of the largest entry
/// (numerically singular) or the result is not finite.
#[allow(clippy::needless_range_loop)]
pub(crate) fn solve6(a: &Matrix6, b: &Vector6) -> Option<Vector6> {
    let mut m = [[0.0f64; 6]; 6];
    let mut x = [0.0f64; 6];
    let mut scale: f64 = 0.0;
    for i in 0..6 {
        for j in 0..6 {
            m[i][j] = a[(i, j)];
            scale = scale.max(m[i][j].abs());
        }
        x[i] = b[i];
    }
    if !(scale.is_finite() && scale > 0.0) {
        return None;
    }
    let tiny = 1e-14 * scale;
    for k in 0..6 {
        let mut p = k;
        for i in k + 1..6 {
            if m[i][k].abs() > m[p][k].abs() {
                p = i;
            }
        }
        if m[p][k].abs() <= tiny {
            return None;
        }
        if p != k {
            m.swap(p, k);
            x.swap(p, k);
        }
        let inv = 1.0 / m[k][k];
        for i in k + 1..6 {
            let f = m[i][k] * inv;
            if f != 0.0 {
                for j in k + 1..6 {
                    m[i][j] -= f * m[k][j];
                }
                x[i] -= f * x[k];
            }
        }
    }
    for k in (0..6).rev() {
        let mut s = x[k];
        for j in k + 1..6 {
            s -= m[k][j] * x[j];
        }
        x[k] = s / m[k][k];
    }
    let out = Vector6::from(x);
    out.iter().all(|v| v.is_finite()).then_some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solves_and_refuses_singular() {
        let a = Matrix6::from_fn(|i, j| {
            1.0 / (1.0 + i as f64 + 2.0 * j as f64) + if i == j { 2.0 } else { 0.0 }
        });
        let x = Vector6::new(1.0, -2.0, 3.0, -4.0, 5.0, -6.0);
        let b = a * x;
        let got = solve6(&a, &b).unwrap();
        assert!((got - x).amax() < 1e-12);
        // Needs pivoting: zero leading entry.
        let mut p = Matrix6::identity();
        p.swap_rows(0, 3);
        assert!((solve6(&p, &x).unwrap() - p.transpose() * x).amax() < 1e-15);
        let mut s = a;
        s.set_row(4, &a.row(1).clone_owned());
        assert!(solve6(&s, &b).is_none());
        assert!(solve6(&Matrix6::from_element(f64::NAN), &b).is_none());
    }
}
