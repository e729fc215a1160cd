//! A compressed-row matrix for the products of a nonlinear step: a shear building's state matrix
//! has three entries a row (a few more with Rayleigh damping), so a stage of RK4 costs O(N), not
//! the dense form's O(N²). Built once from a dense matrix; the product never allocates.

use nalgebra::DMatrix;

/// The nonzero entries of a matrix, row by row.
#[derive(Debug, Clone, PartialEq)]
pub struct Sparse {
    rows: usize,
    cols: usize,
    /// Where each row's entries start in `col` and `val` (rows + 1 offsets).
    start: Vec<usize>,
    col: Vec<usize>,
    val: Vec<f64>,
}

impl Sparse {
    /// The nonzero entries of `a` (exact zeros left out).
    pub fn from_dense(a: &DMatrix<f64>) -> Self {
        let mut start = Vec::with_capacity(a.nrows() + 1);
        let (mut col, mut val) = (Vec::new(), Vec::new());
        start.push(0);
        for r in 0..a.nrows() {
            for c in 0..a.ncols() {
                if a[(r, c)] != 0.0 {
                    col.push(c);
                    val.push(a[(r, c)]);
                }
            }
            start.push(col.len());
        }
        Sparse {
            rows: a.nrows(),
            cols: a.ncols(),
            start,
            col,
            val,
        }
    }

    /// Number of rows.
    pub fn nrows(&self) -> usize {
        self.rows
    }

    /// Number of columns.
    pub fn ncols(&self) -> usize {
        self.cols
    }

    /// `y += A x`; no allocation.
    #[inline]
    pub fn mul_add(&self, x: &[f64], y: &mut [f64]) {
        debug_assert!(x.len() == self.cols && y.len() == self.rows);
        for (r, y) in y.iter_mut().enumerate() {
            let (a, b) = (self.start[r], self.start[r + 1]);
            let mut s = 0.0;
            for (c, v) in self.col[a..b].iter().zip(&self.val[a..b]) {
                s += v * x[*c];
            }
            *y += s;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_product_is_the_dense_one() {
        let a = DMatrix::from_fn(5, 4, |r, c| {
            if (r + c) % 3 == 0 {
                0.0
            } else {
                (r as f64) - 0.5 * c as f64
            }
        });
        let x = [1.5, -2.0, 0.25, 3.0];
        let mut y = vec![1.0; 5];
        Sparse::from_dense(&a).mul_add(&x, &mut y);
        let want = &a * nalgebra::DVector::from_column_slice(&x);
        for r in 0..5 {
            assert!((y[r] - 1.0 - want[r]).abs() < 1e-12, "{y:?} vs {want}");
        }
    }
}
