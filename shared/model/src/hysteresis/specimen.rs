//! A Bouc-Wen specimen inside a small linear block (docs/model.md §8, §10): the block's linear part
//! holds α·k as the specimen's stiffness, and the rest of its restoring force, (1 − α)·k·z, enters
//! the rate of the specimen's velocity; the block's states and z take one RK4 step a tick with the
//! inputs held. The benchmark plant's specimen is stepped so.

use crate::hysteresis::BoucWen;
use nalgebra::{SMatrix, SVector};

/// The hysteretic specimen of a block: its law, where its velocity sits, and z.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BlockSpecimen {
    law: BoucWen,
    /// The state index of the specimen's velocity ẋ_e.
    velocity: usize,
    /// (1 − α)·k / m_e: the hysteretic force's share of the specimen's acceleration, 1/s².
    z_gain: f64,
    z: f64,
}

impl BlockSpecimen {
    /// The specimen of law `law` and mass `me` (kN·s²/mm) whose velocity is state `velocity`, at
    /// rest.
    pub fn new(law: BoucWen, me: f64, velocity: usize) -> Self {
        BlockSpecimen {
            law,
            velocity,
            z_gain: (1.0 - law.alpha) * law.k / me,
            z: 0.0,
        }
    }

    /// The law.
    pub fn law(&self) -> &BoucWen {
        &self.law
    }

    /// The hysteretic displacement z now, mm.
    pub fn z(&self) -> f64 {
        self.z
    }

    /// The restoring force at the specimen's displacement `x` (mm) now, kN.
    pub fn force(&self, x: f64) -> f64 {
        self.law.force(x, self.z)
    }

    /// The rates of the block's states and of z at (x, z) under the inputs u.
    #[inline]
    fn rates<const N: usize, const M: usize>(
        &self,
        (a, b): (&SMatrix<f64, N, N>, &SMatrix<f64, N, M>),
        x: &SVector<f64, N>,
        z: f64,
        u: &SVector<f64, M>,
    ) -> (SVector<f64, N>, f64) {
        let mut dx = a * x + b * u;
        dx[self.velocity] -= self.z_gain * z;
        (dx, self.law.z_rate(x[self.velocity], z))
    }

    /// One RK4 step over `h` of ẋ = A x + B u − e_v·(1 − α)·k·z/m_e with ż from the law, the
    /// inputs `u` held (`a`, `b` with α·k as the specimen's stiffness).
    #[inline]
    pub fn step<const N: usize, const M: usize>(
        &mut self,
        a: &SMatrix<f64, N, N>,
        b: &SMatrix<f64, N, M>,
        x: &mut SVector<f64, N>,
        u: &SVector<f64, M>,
        h: f64,
    ) {
        let ab = (a, b);
        let z = self.z;
        let (k1, l1) = self.rates(ab, x, z, u);
        let (k2, l2) = self.rates(ab, &(*x + k1 * (h / 2.0)), z + l1 * (h / 2.0), u);
        let (k3, l3) = self.rates(ab, &(*x + k2 * (h / 2.0)), z + l2 * (h / 2.0), u);
        let (k4, l4) = self.rates(ab, &(*x + k3 * h), z + l3 * h, u);
        *x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
        self.z = z + (l1 + 2.0 * l2 + 2.0 * l3 + l4) * (h / 6.0);
    }
}
