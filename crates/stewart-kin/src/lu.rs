//! LU factors of a 6x6 matrix (`J L`) with partial pivoting, on plain arrays:
//! one factorisation serves both `(J L) x = b` (a Newton step of forward
//! kinematics) and `(J L)^T f = tau` (leg forces from a generalized force).
//!
//! The elimination and the solve of `(J L) x = b` are nalgebra's `LU` step for
//! step (the same pivot choice, the same operations in the same order), so
//! they give its results to the bit, at about a fifth of its instructions
//! (no generic views, no bounds checks, no copies); `docs/performance.md`.

use crate::{LEGS, Matrix6, Vector6};

/// `P A = L U` of a 6x6 matrix `A`: `L` unit lower triangular, `U` upper
/// triangular, `P` the row swaps of partial pivoting. Allocation-free; a
/// singular matrix is factored too and its solves return `None`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lu6 {
    /// Row-major: `L` below the diagonal (its unit diagonal implied), `U` on
    /// and above it.
    lu: [[f64; LEGS]; LEGS],
    /// At elimination step `i` row `i` was swapped with row `swaps[i]` (`>= i`).
    swaps: [u8; LEGS],
}

impl Default for Lu6 {
    /// The factors of the identity.
    fn default() -> Self {
        Self::new(&Matrix6::identity())
    }
}

impl Lu6 {
    /// Factor `a` (Gaussian elimination with partial pivoting: the largest
    /// absolute value of the column, the first of equals). A column with no
    /// non-zero entry at or below the diagonal is skipped, as in nalgebra; the
    /// solves then return `None`.
    #[inline(always)]
    pub fn new(a: &Matrix6) -> Self {
        let mut f = Self::ZERO;
        f.factor(a);
        f
    }

    /// No factors (zeros, no swaps): a buffer for [`Lu6::factor`].
    pub(crate) const ZERO: Self = Self {
        lu: [[0.0; LEGS]; LEGS],
        swaps: [0, 1, 2, 3, 4, 5],
    };

    /// Become the factors of `a`, in place ([`Lu6::new`] without moving
    /// the result).
    #[inline(always)]
    pub fn factor(&mut self, a: &Matrix6) {
        let Self { lu, swaps } = self;
        for (r, row) in lu.iter_mut().enumerate() {
            for (c, v) in row.iter_mut().enumerate() {
                *v = a[(r, c)];
            }
        }
        *swaps = [0, 1, 2, 3, 4, 5];
        // One step per column, each with constant loop bounds (unrolled).
        eliminate::<0>(lu, swaps);
        eliminate::<1>(lu, swaps);
        eliminate::<2>(lu, swaps);
        eliminate::<3>(lu, swaps);
        eliminate::<4>(lu, swaps);
        eliminate::<5>(lu, swaps);
    }

    /// `x` with `A x = b`, or `None` if `A` is singular (a zero pivot) or `x`
    /// is not finite. Equal to the bit to nalgebra's `a.lu().solve(b)`.
    #[inline]
    pub fn solve(&self, b: &Vector6) -> Option<Vector6> {
        let lu = &self.lu;
        let mut x = [0.0; LEGS];
        x.copy_from_slice(b.as_slice());
        for (i, &s) in self.swaps.iter().enumerate() {
            x.swap(i, s as usize);
        }
        // L y = P b, column by column (unit diagonal).
        for i in 0..LEGS - 1 {
            let coeff = x[i];
            for r in i + 1..LEGS {
                x[r] -= coeff * lu[r][i];
            }
        }
        // U x = y, column by column from the last.
        for i in (0..LEGS).rev() {
            let diag = lu[i][i];
            if diag == 0.0 {
                return None;
            }
            x[i] /= diag;
            let coeff = x[i];
            for r in 0..i {
                x[r] -= coeff * lu[r][i];
            }
        }
        finite(x)
    }

    /// `y` with `A^T y = t` from the same factors (`A^T = U^T L^T P`), or
    /// `None` if `A` is singular or `y` is not finite. Equal to a
    /// factorisation of `A^T` up to round-off.
    #[inline]
    pub fn solve_transpose(&self, t: &Vector6) -> Option<Vector6> {
        let lu = &self.lu;
        let mut y = [0.0; LEGS];
        y.copy_from_slice(t.as_slice());
        // U^T w = t: forward.
        for i in 0..LEGS {
            let diag = lu[i][i];
            if diag == 0.0 {
                return None;
            }
            let mut v = y[i];
            for j in 0..i {
                v -= lu[j][i] * y[j];
            }
            y[i] = v / diag;
        }
        // L^T v = w: backward (unit diagonal).
        for i in (0..LEGS - 1).rev() {
            let mut v = y[i];
            for j in i + 1..LEGS {
                v -= lu[j][i] * y[j];
            }
            y[i] = v;
        }
        // y = P^T v: the swaps undone, last first.
        for (i, &s) in self.swaps.iter().enumerate().rev() {
            y.swap(i, s as usize);
        }
        finite(y)
    }
}

/// Elimination step `I`: the pivot (largest absolute value in column `I` at
/// or below the diagonal, the first of equals; none if all are zero), the
/// row swap, the multipliers `l = a / pivot` (as `a * (1 / pivot)`) and the
/// update `a_rc -= l_r u_c` of the rows below.
// Index loops with constant bounds: LLVM unrolls them fully (the iterator
// adapters it left as calls cost twice the instructions).
#[allow(clippy::needless_range_loop)]
#[inline(always)]
fn eliminate<const I: usize>(lu: &mut [[f64; LEGS]; LEGS], swaps: &mut [u8; LEGS]) {
    let mut piv = I;
    let mut max = lu[I][I].abs();
    for r in I + 1..LEGS {
        let v = lu[r][I].abs();
        if v > max {
            max = v;
            piv = r;
        }
    }
    let diag = lu[piv][I];
    if diag == 0.0 {
        return;
    }
    if piv != I {
        swaps[I] = piv as u8;
        lu.swap(I, piv);
    }
    let inv_diag = 1.0 / diag;
    let pivot_row = lu[I];
    for r in I + 1..LEGS {
        let l = lu[r][I] * inv_diag;
        lu[r][I] = l;
        for c in I + 1..LEGS {
            lu[r][c] -= l * pivot_row[c];
        }
    }
}

fn finite(x: [f64; LEGS]) -> Option<Vector6> {
    x.iter()
        .all(|v| v.is_finite())
        .then(|| Vector6::from_column_slice(&x))
}

#[cfg(test)]
mod tests {
    use super::Lu6;
    use crate::test_stream::stream;
    use crate::{Matrix6, Vector6};

    #[test]
    fn solve_equals_nalgebra_to_the_bit_and_transpose_to_round_off() {
        let mut rnd = stream(7);
        for case in 0..500 {
            let mut a = Matrix6::from_fn(|_, _| rnd());
            if case % 5 == 0 {
                // Repeated magnitudes and a zero: the pivot ties.
                a[(1, 0)] = -a[(0, 0)];
                a[(2, 1)] = 0.0;
            }
            let b = Vector6::from_fn(|_, _| rnd());
            let lu = Lu6::new(&a);
            let ours = lu.solve(&b).expect("regular");
            let theirs = a.lu().solve(&b).expect("regular");
            assert_eq!(ours, theirs, "case {case}");
            let y = lu.solve_transpose(&b).expect("regular");
            let theirs_t = a.transpose().lu().solve(&b).expect("regular");
            let scale = theirs_t.amax().max(1.0);
            assert!((y - theirs_t).amax() <= 1e-9 * scale, "case {case}");
            assert!(
                (a.transpose() * y - b).amax() <= 1e-9 * scale,
                "case {case}"
            );
        }
    }

    #[test]
    fn a_singular_matrix_has_no_solution() {
        let mut a = Matrix6::identity();
        a.set_column(3, &Vector6::zeros());
        let lu = Lu6::new(&a);
        let b = Vector6::repeat(1.0);
        assert_eq!(lu.solve(&b), None);
        assert_eq!(lu.solve_transpose(&b), None);
        // Two equal rows: a zero pivot after elimination.
        let mut c = Matrix6::from_fn(|r, k| (r * 6 + k) as f64 + ((r * k) % 5) as f64);
        let row = c.row(2).into_owned();
        c.set_row(4, &row);
        let finite = |x: &Vector6| x.iter().all(|v| v.is_finite());
        assert_eq!(Lu6::new(&c).solve(&b), c.lu().solve(&b).filter(finite));
        assert_eq!(Lu6::new(&Matrix6::zeros()).solve(&b), None);
        let nan = Matrix6::from_element(f64::NAN);
        assert_eq!(Lu6::new(&nan).solve(&b), None);
        assert_eq!(Lu6::new(&nan).solve_transpose(&b), None);
    }
}
