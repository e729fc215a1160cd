//! A Bouc-Wen specimen inside a small linear block (docs/model.md §8, §10): the block's linear part
//! holds α·k as the specimen's stiffness, and the rest of its restoring force, (1 − α)·k·z, enters
//! the rate of the specimen's velocity; the block's states and z take one RK4 step a tick with the
//! inputs held. The benchmark plant's specimen and the virtual rig's (beside its cubic spring)
//! are stepped so.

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

    /// Sets z, mm (after a step of the block it sits in).
    #[inline]
    pub fn set_z(&mut self, z: f64) {
        self.z = z;
    }

    /// The restoring force at the specimen's displacement `x` (mm) now, kN.
    pub fn force(&self, x: f64) -> f64 {
        self.law.force(x, self.z)
    }

    /// Adds the hysteretic force's share to the rates `dx` of the block's states at (x, z) and
    /// returns ż.
    #[inline]
    pub fn add_rates<const N: usize>(
        &self,
        dx: &mut SVector<f64, N>,
        x: &SVector<f64, N>,
        z: f64,
    ) -> f64 {
        dx[self.velocity] -= self.z_gain * z;
        self.law.z_rate(x[self.velocity], z)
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
        self.z = rk4_with_z(x, self.z, h, |x, z| {
            let mut dx = a * x + b * u;
            let dz = self.add_rates(&mut dx, x, z);
            (dx, dz)
        });
    }
}

/// One RK4 step over `h` of states `x` and a hysteretic displacement `z` whose rates are
/// `rates(x, z)`; returns the new z.
#[inline]
pub fn rk4_with_z<const N: usize>(
    x: &mut SVector<f64, N>,
    z: f64,
    h: f64,
    rates: impl Fn(&SVector<f64, N>, f64) -> (SVector<f64, N>, f64),
) -> f64 {
    let (k1, l1) = rates(x, z);
    let (k2, l2) = rates(&(*x + k1 * (h / 2.0)), z + l1 * (h / 2.0));
    let (k3, l3) = rates(&(*x + k2 * (h / 2.0)), z + l2 * (h / 2.0));
    let (k4, l4) = rates(&(*x + k3 * h), z + l3 * h);
    *x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
    z + (l1 + 2.0 * l2 + 2.0 * l3 + l4) * (h / 6.0)
}
