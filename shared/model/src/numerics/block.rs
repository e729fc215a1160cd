//! A block's tick as a linear map, and the series and parallel compositions the hybrid loop is
//! made of. Every stateful part of a tick (substructure, filters, compensators, rig) gives its own
//! map beside its implementation; the prediction composes them in the order the stages step them.

use nalgebra::DMatrix;

/// One tick of a block: the output y = C x + D u is read first, then the state steps to
/// x⁺ = Φ x + Γ u, u held.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearBlock {
    /// State transition over one tick.
    pub phi: DMatrix<f64>,
    /// Input to the next state.
    pub gamma: DMatrix<f64>,
    /// State to output.
    pub c: DMatrix<f64>,
    /// Input to output (feedthrough within the tick).
    pub d: DMatrix<f64>,
}

impl LinearBlock {
    /// A block from its four matrices (dimensions checked).
    pub fn new(phi: DMatrix<f64>, gamma: DMatrix<f64>, c: DMatrix<f64>, d: DMatrix<f64>) -> Self {
        let n = phi.nrows();
        assert!(
            phi.ncols() == n && gamma.nrows() == n && c.ncols() == n,
            "block: state sizes"
        );
        assert!(
            gamma.ncols() == d.ncols() && c.nrows() == d.nrows(),
            "block: io sizes"
        );
        LinearBlock { phi, gamma, c, d }
    }

    /// A memoryless gain y = D u.
    pub fn gain(d: DMatrix<f64>) -> Self {
        let (p, m) = d.shape();
        Self::new(
            DMatrix::zeros(0, 0),
            DMatrix::zeros(0, m),
            DMatrix::zeros(p, 0),
            d,
        )
    }

    /// The identity on `m` signals.
    pub fn identity(m: usize) -> Self {
        Self::gain(DMatrix::identity(m, m))
    }

    /// Number of states.
    pub fn states(&self) -> usize {
        self.phi.nrows()
    }

    /// Number of inputs.
    pub fn inputs(&self) -> usize {
        self.d.ncols()
    }

    /// Number of outputs.
    pub fn outputs(&self) -> usize {
        self.d.nrows()
    }

    /// `self` feeding `next` within the same tick: next's inputs are self's outputs.
    pub fn then(&self, next: &LinearBlock) -> LinearBlock {
        assert_eq!(self.outputs(), next.inputs(), "series: sizes");
        let (n1, n2, m) = (self.states(), next.states(), self.inputs());
        let n = n1 + n2;
        let mut phi = DMatrix::zeros(n, n);
        phi.view_mut((0, 0), (n1, n1)).copy_from(&self.phi);
        phi.view_mut((n1, 0), (n2, n1))
            .copy_from(&(&next.gamma * &self.c));
        phi.view_mut((n1, n1), (n2, n2)).copy_from(&next.phi);
        let mut gamma = DMatrix::zeros(n, m);
        gamma.view_mut((0, 0), (n1, m)).copy_from(&self.gamma);
        gamma
            .view_mut((n1, 0), (n2, m))
            .copy_from(&(&next.gamma * &self.d));
        let mut c = DMatrix::zeros(next.outputs(), n);
        c.view_mut((0, 0), (next.outputs(), n1))
            .copy_from(&(&next.d * &self.c));
        c.view_mut((0, n1), (next.outputs(), n2)).copy_from(&next.c);
        LinearBlock::new(phi, gamma, c, &next.d * &self.d)
    }

    /// `self` and `other` side by side on the same inputs, their outputs stacked.
    pub fn beside(&self, other: &LinearBlock) -> LinearBlock {
        assert_eq!(self.inputs(), other.inputs(), "parallel: inputs");
        let (n1, n2, m) = (self.states(), other.states(), self.inputs());
        let (p1, p2) = (self.outputs(), other.outputs());
        let n = n1 + n2;
        let mut phi = DMatrix::zeros(n, n);
        phi.view_mut((0, 0), (n1, n1)).copy_from(&self.phi);
        phi.view_mut((n1, n1), (n2, n2)).copy_from(&other.phi);
        let mut gamma = DMatrix::zeros(n, m);
        gamma.view_mut((0, 0), (n1, m)).copy_from(&self.gamma);
        gamma.view_mut((n1, 0), (n2, m)).copy_from(&other.gamma);
        let mut c = DMatrix::zeros(p1 + p2, n);
        c.view_mut((0, 0), (p1, n1)).copy_from(&self.c);
        c.view_mut((p1, n1), (p2, n2)).copy_from(&other.c);
        let mut d = DMatrix::zeros(p1 + p2, m);
        d.view_mut((0, 0), (p1, m)).copy_from(&self.d);
        d.view_mut((p1, 0), (p2, m)).copy_from(&other.d);
        LinearBlock::new(phi, gamma, c, d)
    }

    /// The same block with its inputs formed as `w` times new inputs (u = W v).
    pub fn inputs_as(&self, w: &DMatrix<f64>) -> LinearBlock {
        LinearBlock::new(
            self.phi.clone(),
            &self.gamma * w,
            self.c.clone(),
            &self.d * w,
        )
    }

    /// The same block with its outputs combined as `w` times them (y' = W y).
    pub fn outputs_as(&self, w: &DMatrix<f64>) -> LinearBlock {
        LinearBlock::new(
            self.phi.clone(),
            self.gamma.clone(),
            w * &self.c,
            w * &self.d,
        )
    }

    /// A block stepped on its own: the outputs of an input sequence from rest (for tests).
    pub fn simulate(&self, inputs: &[Vec<f64>]) -> Vec<Vec<f64>> {
        let mut x = nalgebra::DVector::zeros(self.states());
        inputs
            .iter()
            .map(|u| {
                let u = nalgebra::DVector::from_column_slice(u);
                let y = &self.c * &x + &self.d * &u;
                x = &self.phi * &x + &self.gamma * &u;
                y.as_slice().to_vec()
            })
            .collect()
    }
}

/// A row selecting signal `j` of `m`, as a 1 × m matrix.
pub fn pick(j: usize, m: usize) -> DMatrix<f64> {
    DMatrix::from_fn(1, m, |_, c| if c == j { 1.0 } else { 0.0 })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// y[k] = u[k-1]: one tick of delay.
    fn delay() -> LinearBlock {
        LinearBlock::new(
            DMatrix::zeros(1, 1),
            DMatrix::from_element(1, 1, 1.0),
            DMatrix::from_element(1, 1, 1.0),
            DMatrix::zeros(1, 1),
        )
    }

    #[test]
    fn two_delays_in_series_delay_by_two_and_beside_a_gain_stack_outputs() {
        let two = delay().then(&delay());
        let u: Vec<Vec<f64>> = (0..6).map(|k| vec![(k + 1) as f64]).collect();
        let y = two.simulate(&u);
        assert_eq!(
            y.iter().map(|v| v[0]).collect::<Vec<_>>(),
            [0.0, 0.0, 1.0, 2.0, 3.0, 4.0]
        );
        let both = delay().beside(&LinearBlock::gain(DMatrix::from_element(1, 1, 3.0)));
        let y = both.simulate(&u);
        assert_eq!(y[2], vec![2.0, 9.0]);
        let summed = both.outputs_as(&DMatrix::from_row_slice(1, 2, &[1.0, -1.0]));
        assert_eq!(summed.simulate(&u)[2], vec![2.0 - 9.0]);
        let scaled = delay().inputs_as(&DMatrix::from_row_slice(1, 2, &[2.0, 1.0]));
        assert_eq!(
            scaled.simulate(&[vec![1.0, 5.0], vec![0.0, 0.0]])[1],
            vec![7.0]
        );
    }
}
