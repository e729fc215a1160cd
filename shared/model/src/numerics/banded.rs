//! The Cholesky factor of a symmetric positive definite band matrix, for the solves of the explicit
//! second-order steps (docs/model.md §10a): a shear building's M, C and K are tridiagonal, and so is
//! every combination of them CR and KR-α invert, whose inverses are full. Applying a full inverse
//! costs O(N²) a tick; solving with the band factor costs O(N·b) for half-bandwidth b. Factored
//! once; the solve never allocates.

use nalgebra::DMatrix;

/// L with L Lᵀ = A, A symmetric positive definite of half-bandwidth b, stored row by row.
#[derive(Debug, Clone, PartialEq)]
pub struct BandCholesky {
    n: usize,
    b: usize,
    /// Row i's entries L[i, i−b ..= i] at `l[i(b+1) ..][..b+1]` (the diagonal last; entries left
    /// of column 0 are zero).
    l: Vec<f64>,
    /// 1 / L[i, i]: the solve multiplies where it would divide.
    inv_diag: Vec<f64>,
}

/// The half-bandwidth of `a`: the largest |i − j| of a nonzero entry.
pub fn half_bandwidth(a: &DMatrix<f64>) -> usize {
    let mut b = 0;
    for j in 0..a.ncols() {
        for i in 0..a.nrows() {
            if a[(i, j)] != 0.0 {
                b = b.max(i.abs_diff(j));
            }
        }
    }
    b
}

impl BandCholesky {
    /// The factor of `a` within half-bandwidth `b`, or none when `a` is not square, not exactly
    /// symmetric, has an entry outside the band, or is not positive definite.
    pub fn new(a: &DMatrix<f64>, b: usize) -> Option<Self> {
        let n = a.nrows();
        if a.ncols() != n || a != &a.transpose() || half_bandwidth(a) > b {
            return None;
        }
        let w = b + 1;
        let mut l = vec![0.0; n * w];
        let mut inv_diag = vec![0.0; n];
        // Index of L[i, j] for i − b ≤ j ≤ i.
        let at = |i: usize, j: usize| i * w + b - (i - j);
        for i in 0..n {
            for j in i.saturating_sub(b)..=i {
                let mut s = a[(i, j)];
                // Columns k < j where both rows i and j have entries.
                for k in i.saturating_sub(b)..j {
                    s -= l[at(i, k)] * l[at(j, k)];
                }
                if i == j {
                    if s <= 0.0 || !s.is_finite() {
                        return None;
                    }
                    l[at(i, i)] = s.sqrt();
                    inv_diag[i] = 1.0 / l[at(i, i)];
                } else {
                    l[at(i, j)] = s * inv_diag[j];
                }
            }
        }
        Some(BandCholesky { n, b, l, inv_diag })
    }

    /// The order n.
    pub fn order(&self) -> usize {
        self.n
    }

    /// `x ← A⁻¹ x` (forward then back substitution); no allocation.
    #[inline]
    pub fn solve_in_place(&self, x: &mut [f64]) {
        debug_assert_eq!(x.len(), self.n);
        let (b, w) = (self.b, self.b + 1);
        // L y = x.
        for i in 0..self.n {
            let j0 = i.saturating_sub(b);
            let row = &self.l[i * w + b - (i - j0)..i * w + b];
            let mut s = x[i];
            for (l, y) in row.iter().zip(&x[j0..i]) {
                s -= l * y;
            }
            x[i] = s * self.inv_diag[i];
        }
        // Lᵀ x = y: column i of Lᵀ below the diagonal is row i of L's transpose, L[j, i], j > i.
        for i in (0..self.n).rev() {
            let mut s = x[i];
            let end = (i + w).min(self.n);
            for (j, x) in (i + 1..end).zip(&x[i + 1..end]) {
                s -= self.l[j * w + b - (j - i)] * x;
            }
            x[i] = s * self.inv_diag[i];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A symmetric positive definite pentadiagonal matrix (diagonally dominant).
    fn pentadiagonal(n: usize) -> DMatrix<f64> {
        DMatrix::from_fn(n, n, |i, j| match i.abs_diff(j) {
            0 => 6.0 + i as f64,
            1 => -1.5 + 0.1 * (i + j) as f64,
            2 => 0.5,
            _ => 0.0,
        })
    }

    #[test]
    fn the_solve_inverts_the_matrix() {
        let a = pentadiagonal(9);
        assert_eq!(half_bandwidth(&a), 2);
        let f = BandCholesky::new(&a, 2).expect("positive definite");
        let want: Vec<f64> = (0..9).map(|i| (i as f64 * 0.7).sin() - 0.2).collect();
        // x = A⁻¹ (A want) must give want back.
        let mut x: Vec<f64> = (&a * nalgebra::DVector::from_column_slice(&want))
            .iter()
            .copied()
            .collect();
        f.solve_in_place(&mut x);
        for (x, w) in x.iter().zip(&want) {
            assert!((x - w).abs() < 1e-13, "{x} against {w}");
        }
    }

    #[test]
    fn what_it_cannot_factor_is_refused() {
        let a = pentadiagonal(6);
        assert!(
            BandCholesky::new(&a, 1).is_none(),
            "entries outside the band"
        );
        let mut asym = a.clone();
        asym[(0, 1)] += 1e-9;
        assert!(BandCholesky::new(&asym, 2).is_none(), "not symmetric");
        let indefinite = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
        assert!(BandCholesky::new(&indefinite, 1).is_none(), "eigenvalue −1");
        let diagonal = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![2.0, 4.0]));
        let mut x = [1.0, 1.0];
        BandCholesky::new(&diagonal, 0)
            .expect("a diagonal M")
            .solve_in_place(&mut x);
        assert!(
            (x[0] - 0.5).abs() < 1e-15 && (x[1] - 0.25).abs() < 1e-15,
            "{x:?}"
        );
    }
}
