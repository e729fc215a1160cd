//! The compliance spring's law f_s = k·δ + k3·δ³ over the elongation δ = x_p - x_e (docs/model.md §3),
//! and its inverse, the elongation that carries a given force. The rig holds the true law, the
//! controller's target rule the nominal one; k3 = 0 is the linear spring and keeps its arithmetic.

/// A cubic spring law: linear stiffness `k` (kN/mm) and cubic coefficient `k3` (kN/mm³).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpringLaw {
    /// Stiffness at rest, kN/mm.
    pub k: f64,
    /// Cubic coefficient, kN/mm³ (> 0 hardening, < 0 softening).
    pub k3: f64,
}

/// Newton steps of the inverse: from its starting point the root is reached to round-off in at most
/// six (tested), two to spare.
const NEWTON_STEPS: usize = 8;

impl SpringLaw {
    /// The linear spring of stiffness `k`.
    pub const fn linear(k: f64) -> Self {
        SpringLaw { k, k3: 0.0 }
    }

    /// The force at elongation `d`, kN.
    #[inline]
    pub fn force(&self, d: f64) -> f64 {
        if self.k3 == 0.0 {
            self.k * d
        } else {
            self.k * d + self.k3 * d * d * d
        }
    }

    /// The tangent stiffness df_s/dδ at elongation `d`, kN/mm.
    #[inline]
    pub fn tangent(&self, d: f64) -> f64 {
        self.k + 3.0 * self.k3 * d * d
    }

    /// The elongation where a softening law's tangent reaches zero, mm (infinite when k3 ≥ 0).
    pub fn peak_elongation(&self) -> f64 {
        if self.k3 < 0.0 {
            (-self.k / (3.0 * self.k3)).sqrt()
        } else {
            f64::INFINITY
        }
    }

    /// The elongation carrying force `f`: the root of k·δ + k3·δ³ = f (f/k when k3 = 0).
    ///
    /// The law is odd and, for k3 ≥ 0, increasing and convex for δ > 0: Newton from the smaller of the
    /// two over-estimates f/k and ∛(f/k3) (at most ∛2 times the root) comes down to it monotonically.
    /// For k3 < 0 Newton from f/k climbs to it from below (concave), and a force beyond the law's peak
    /// gives the peak's elongation. A fixed number of steps, no allocation: deterministic.
    #[inline]
    pub fn elongation(&self, f: f64) -> f64 {
        let linear = f / self.k;
        if self.k3 == 0.0 {
            return linear;
        }
        let mut d = if self.k3 > 0.0 {
            let cubic = (f / self.k3).cbrt();
            if linear.abs() < cubic.abs() {
                linear
            } else {
                cubic
            }
        } else {
            let peak = self.peak_elongation();
            if f.abs() >= self.force(peak) {
                return peak.copysign(f);
            }
            linear
        };
        for _ in 0..NEWTON_STEPS {
            let step = (self.force(d) - f) / self.tangent(d);
            d -= step;
        }
        d
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The paper's spring with the nonlinear-spring.toml cubic: 20 % stiffer (secant) at 3.2 mm.
    const HARD: SpringLaw = SpringLaw {
        k: 0.5397,
        k3: 0.01054,
    };

    fn forces_over(law: SpringLaw, stroke: f64) -> impl Iterator<Item = f64> {
        (-1000..=1000).map(move |i| law.force(stroke * i as f64 / 1000.0))
    }

    #[test]
    fn inverse_meets_the_law_to_1e_12_over_the_stroke() {
        let soft = SpringLaw {
            k: 0.5397,
            k3: -0.0017, // tangent zero at 10.3 mm, just beyond the envelope's 10 mm stroke
        };
        for law in [
            HARD,
            soft,
            SpringLaw { k3: 1e-9, ..HARD },
            SpringLaw { k3: 5.0, ..HARD },
        ] {
            for f in forces_over(law, 10.0) {
                let d = law.elongation(f);
                let err = (law.force(d) - f).abs();
                assert!(err <= 1e-12, "{law:?}: f = {f}, δ = {d}, off by {err:e}");
                // And the root is the one inside the stroke (unique there).
                assert!(d.abs() <= 10.0 + 1e-9, "{law:?}: f = {f}, δ = {d}");
            }
        }
    }

    #[test]
    fn newton_has_converged_two_steps_before_the_last() {
        for law in [HARD, SpringLaw { k3: 5.0, ..HARD }] {
            for f in forces_over(law, 10.0) {
                let d = law.elongation(f);
                // Two more steps from the result change it by round-off at most.
                let mut e = d;
                for _ in 0..2 {
                    e -= (law.force(e) - f) / law.tangent(e);
                }
                assert!((e - d).abs() <= 4.0 * f64::EPSILON * d.abs().max(1e-300));
            }
        }
    }

    #[test]
    fn linear_law_keeps_the_linear_arithmetic() {
        let law = SpringLaw::linear(0.5397);
        for f in [-1.75, -0.3, 0.0, 1e-9, 0.7, 1.75] {
            assert_eq!(law.elongation(f).to_bits(), (f / 0.5397).to_bits());
            assert_eq!(law.force(f).to_bits(), (0.5397 * f).to_bits());
        }
        assert!(law.elongation(f64::NAN).is_nan() && HARD.elongation(f64::NAN).is_nan());
    }

    #[test]
    fn softening_beyond_its_peak_gives_the_peak() {
        let soft = SpringLaw {
            k: 1.0,
            k3: -1.0 / 300.0,
        };
        assert!((soft.peak_elongation() - 10.0).abs() < 1e-12);
        assert!(soft.tangent(10.0).abs() < 1e-12);
        assert_eq!(soft.elongation(100.0), 10.0);
        assert_eq!(soft.elongation(-100.0), -10.0);
        assert_eq!(HARD.peak_elongation(), f64::INFINITY);
    }

    #[test]
    fn the_cubic_is_20_percent_stiffer_secant_at_3_2_mm() {
        let secant = HARD.force(3.2) / 3.2 / HARD.k;
        assert!((secant - 1.2).abs() < 1e-4, "{secant}");
    }
}
