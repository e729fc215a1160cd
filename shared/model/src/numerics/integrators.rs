//! Second-order explicit integrators: CR (Chen & Ricles 2008) and KR-α (Kolay & Ricles 2014), for
//! M ẍ + C ẋ + K x = F u with the inputs u held over the step (docs/model.md §2a).
//!
//! Both are linear for a linear block, so each gives one step x⁺ = Φ x + Γ u, precomputed and
//! stepped by [`crate::numerics::dense::DiscreteDyn`] like RK4 and ZOH:
//! - CR: state [x; ẋ] (n DOFs: 2n states), the acceleration from equilibrium at each tick;
//! - KR-α: state [x; ẋ; ẍ] (3n states), the acceleration carried from step to step, with ρ∞ the
//!   spectral radius at infinite frequency (1: no numerical dissipation, 0: the most).

use crate::numerics::dense::{DiscreteDyn, mat_mul};
use crate::numerics::lti::Integrator;
use nalgebra::DMatrix;

/// How a second-order block (the numerical substructure) is stepped.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Method {
    /// Its first-order state space [x; ẋ] discretised by RK4 or ZOH.
    StateSpace(Integrator),
    /// The CR algorithm: state [x; ẋ].
    Cr,
    /// The KR-α algorithm with spectral radius `rho_infinity` at infinite frequency: state [x; ẋ; ẍ].
    KrAlpha {
        /// ρ∞ in [0, 1].
        rho_infinity: f64,
    },
}

impl From<Integrator> for Method {
    fn from(i: Integrator) -> Self {
        Method::StateSpace(i)
    }
}

impl Method {
    /// States per DOF: 2 ([x; ẋ]) or 3 (KR-α's [x; ẋ; ẍ]).
    pub fn states_per_dof(self) -> usize {
        match self {
            Method::KrAlpha { .. } => 3,
            Method::StateSpace(_) | Method::Cr => 2,
        }
    }

    /// M ẍ + C ẋ + K x = F u discretised at `dt`, at rest: by CR or KR-α from the matrices, by
    /// RK4 or ZOH from the first-order state space (A, B) that `state_space` builds.
    pub fn discretise(
        self,
        [m, c, k, f]: [&DMatrix<f64>; 4],
        dt: f64,
        state_space: impl FnOnce() -> (DMatrix<f64>, DMatrix<f64>),
    ) -> DiscreteDyn {
        let (phi, gamma) = match self {
            Method::StateSpace(i) => {
                let (a, b) = state_space();
                return DiscreteDyn::new(&a, &b, dt, i);
            }
            Method::Cr => cr(m, c, k, f, dt),
            Method::KrAlpha { rho_infinity } => kr_alpha(m, c, k, f, dt, rho_infinity),
        };
        DiscreteDyn::from_matrices(phi, gamma)
    }
}

/// The first-order state matrix of M ẍ + C ẋ + K x over [x; ẋ], [[0, I], [−M⁻¹K, −M⁻¹C]], from
/// M⁻¹ (the products in the order of the paper's fixed-size code).
pub fn state_matrix(m_inv: &DMatrix<f64>, k: &DMatrix<f64>, c: &DMatrix<f64>) -> DMatrix<f64> {
    let n = m_inv.nrows();
    let mut a = DMatrix::<f64>::zeros(2 * n, 2 * n);
    a.view_mut((0, n), (n, n))
        .copy_from(&DMatrix::identity(n, n));
    a.view_mut((n, 0), (n, n)).copy_from(&mat_mul(&-m_inv, k));
    a.view_mut((n, n), (n, n)).copy_from(&mat_mul(&-m_inv, c));
    a
}

/// `a⁻¹ b` by LU. Every `a` here is invertible for M positive definite and C, K semidefinite: M plus
/// positive multiples of C and K, or KR-α's M(I − α3) = M A⁻¹((1 − αm) M + (1 − αf)(γΔt C + βΔt² K)).
fn solve(a: &DMatrix<f64>, b: &DMatrix<f64>) -> DMatrix<f64> {
    a.clone()
        .lu()
        .solve(b)
        .expect("invertible for a positive definite M")
}

/// The CR step over state [x; ẋ]: α = 4 (4M + 2Δt C + Δt² K)⁻¹ M,
/// x⁺ = x + Δt ẋ + Δt² α ẍ, ẋ⁺ = ẋ + Δt α ẍ, with ẍ = M⁻¹ (F u − C ẋ − K x).
pub fn cr(
    m: &DMatrix<f64>,
    c: &DMatrix<f64>,
    k: &DMatrix<f64>,
    f: &DMatrix<f64>,
    dt: f64,
) -> (DMatrix<f64>, DMatrix<f64>) {
    let n = m.nrows();
    // α M⁻¹ = 4 (4M + 2Δt C + Δt² K)⁻¹: no inverse of M is needed.
    let d = m * 4.0 + c * (2.0 * dt) + k * (dt * dt);
    let w = solve(&d, &DMatrix::identity(n, n)) * 4.0;
    let (wk, wc, wf) = (&w * k, &w * c, &w * f);
    let id = DMatrix::<f64>::identity(n, n);
    let mut phi = DMatrix::zeros(2 * n, 2 * n);
    phi.view_mut((0, 0), (n, n))
        .copy_from(&(&id - &wk * (dt * dt)));
    phi.view_mut((0, n), (n, n))
        .copy_from(&(&id * dt - &wc * (dt * dt)));
    phi.view_mut((n, 0), (n, n)).copy_from(&(-&wk * dt));
    phi.view_mut((n, n), (n, n)).copy_from(&(&id - &wc * dt));
    let mut gamma = DMatrix::zeros(2 * n, f.ncols());
    gamma
        .view_mut((0, 0), (n, f.ncols()))
        .copy_from(&(&wf * (dt * dt)));
    gamma
        .view_mut((n, 0), (n, f.ncols()))
        .copy_from(&(&wf * dt));
    (phi, gamma)
}

/// KR-α's parameters [αm, αf, γ, β] for a spectral radius ρ∞ at infinite frequency (the paper's
/// convention: αm = (2ρ∞ − 1)/(ρ∞ + 1), αf = ρ∞/(ρ∞ + 1)).
pub fn kr_alpha_parameters(rho_infinity: f64) -> [f64; 4] {
    let r = rho_infinity;
    let am = (2.0 * r - 1.0) / (r + 1.0);
    let af = r / (r + 1.0);
    let gamma = 0.5 - am + af;
    let beta = (1.0 - am + af).powi(2) / 4.0;
    [am, af, gamma, beta]
}

/// The KR-α step over state [x; ẋ; ẍ]: with A = M + γΔt C + βΔt² K, α1 = A⁻¹M, α2 = (½ + γ) α1,
/// α3 = A⁻¹(αm M + αf γΔt C + αf βΔt² K),
/// x⁺ = x + Δt ẋ + Δt² α2 ẍ, ẋ⁺ = ẋ + Δt α1 ẍ, and ẍ⁺ from
/// M[(I − α3) ẍ⁺ + α3 ẍ] + C[(1 − αf) ẋ⁺ + αf ẋ] + K[(1 − αf) x⁺ + αf x] = F u.
pub fn kr_alpha(
    m: &DMatrix<f64>,
    c: &DMatrix<f64>,
    k: &DMatrix<f64>,
    f: &DMatrix<f64>,
    dt: f64,
    rho_infinity: f64,
) -> (DMatrix<f64>, DMatrix<f64>) {
    let n = m.nrows();
    let [am, af, gamma, beta] = kr_alpha_parameters(rho_infinity);
    let a = m + c * (gamma * dt) + k * (beta * dt * dt);
    let alpha1 = solve(&a, m);
    let alpha2 = &alpha1 * (0.5 + gamma);
    let alpha3 = solve(
        &a,
        &(m * am + c * (af * gamma * dt) + k * (af * beta * dt * dt)),
    );
    // (M − M α3) ẍ⁺ = F u − K x − (C + (1 − αf)Δt K) ẋ
    //                 − (M α3 + (1 − αf)Δt C α1 + (1 − αf)Δt² K α2) ẍ.
    let lead = m - m * &alpha3;
    let g = 1.0 - af;
    let on_x = -k;
    let on_v = -(c + k * (g * dt));
    let on_a = -(m * &alpha3 + c * &alpha1 * (g * dt) + k * &alpha2 * (g * dt * dt));
    let id = DMatrix::<f64>::identity(n, n);
    let mut phi = DMatrix::zeros(3 * n, 3 * n);
    phi.view_mut((0, 0), (n, n)).copy_from(&id);
    phi.view_mut((0, n), (n, n)).copy_from(&(&id * dt));
    phi.view_mut((0, 2 * n), (n, n))
        .copy_from(&(&alpha2 * (dt * dt)));
    phi.view_mut((n, n), (n, n)).copy_from(&id);
    phi.view_mut((n, 2 * n), (n, n)).copy_from(&(&alpha1 * dt));
    let mut rhs = DMatrix::zeros(n, 3 * n + f.ncols());
    rhs.view_mut((0, 0), (n, n)).copy_from(&on_x);
    rhs.view_mut((0, n), (n, n)).copy_from(&on_v);
    rhs.view_mut((0, 2 * n), (n, n)).copy_from(&on_a);
    rhs.view_mut((0, 3 * n), (n, f.ncols())).copy_from(f);
    let acc = solve(&lead, &rhs);
    phi.view_mut((2 * n, 0), (n, 3 * n))
        .copy_from(&acc.columns(0, 3 * n));
    let mut gamma_u = DMatrix::zeros(3 * n, f.ncols());
    gamma_u
        .view_mut((2 * n, 0), (n, f.ncols()))
        .copy_from(&acc.columns(3 * n, f.ncols()));
    (phi, gamma_u)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Complex;

    /// The tick of the SDOF tests, s (any: the amplification depends on Ω = ωΔt only).
    const H: f64 = 1.0 / 4096.0;

    /// (Φ, Γ) of m = 1, c = 2ξω, k = ω² (ω = Ω/Δt), F = 1 through the general matrix path.
    fn sdof(method: Method, omega_dt: f64, xi: f64) -> (DMatrix<f64>, DMatrix<f64>) {
        let w = omega_dt / H;
        let one = |v: f64| DMatrix::from_element(1, 1, v);
        let d = method.discretise(
            [&one(1.0), &one(2.0 * xi * w), &one(w * w), &one(1.0)],
            H,
            || unreachable!("CR and KR-α need no state space"),
        );
        (d.phi, d.gamma)
    }

    /// CR's amplification of the SDOF over [x, ẋ], written out: α = 4/(4 + 4ξΩ + Ω²).
    fn cr_closed_form(omega_dt: f64, xi: f64) -> ([[f64; 2]; 2], [f64; 2]) {
        let (o, h) = (omega_dt, H);
        let al = 4.0 / (4.0 + 4.0 * xi * o + o * o);
        (
            [
                [1.0 - al * o * o, h * (1.0 - 2.0 * al * xi * o)],
                [-al * o * o / h, 1.0 - 2.0 * al * xi * o],
            ],
            [h * h * al, h * al],
        )
    }

    /// KR-α's amplification of the SDOF over [x, ẋ, ẍ], written out with scalar α1, α2, α3.
    fn kr_closed_form(omega_dt: f64, xi: f64, rho: f64) -> ([[f64; 3]; 3], [f64; 3]) {
        let (o, h, w) = (omega_dt, H, omega_dt / H);
        let am = (2.0 * rho - 1.0) / (rho + 1.0);
        let af = rho / (rho + 1.0);
        let g = 0.5 - am + af;
        let b = (1.0 - am + af) * (1.0 - am + af) / 4.0;
        let den = 1.0 + 2.0 * g * xi * o + b * o * o;
        let a1 = 1.0 / den;
        let a2 = (0.5 + g) / den;
        let a3 = (am + 2.0 * af * g * xi * o + af * b * o * o) / den;
        let s = 1.0 - a3;
        let q = 1.0 - af;
        (
            [
                [1.0, h, h * h * a2],
                [0.0, 1.0, h * a1],
                [
                    -w * w / s,
                    -(2.0 * xi * w + q * h * w * w) / s,
                    -(a3 + 2.0 * q * xi * o * a1 + q * o * o * a2) / s,
                ],
            ],
            [0.0, 0.0, 1.0 / s],
        )
    }

    /// The generalised-α method's (Chung & Hulbert 1993, implicit) amplification of the SDOF over
    /// [x, Δt ẋ, Δt² ẍ]: KR-α's characteristic equation is this one's (CR's, the trapezoidal
    /// rule's: ρ∞ = 1).
    fn generalised_alpha(omega_dt: f64, xi: f64, rho: f64) -> DMatrix<f64> {
        let o = omega_dt;
        let am = (2.0 * rho - 1.0) / (rho + 1.0);
        let af = rho / (rho + 1.0);
        let g = 0.5 - am + af;
        let b = (1.0 - am + af) * (1.0 - am + af) / 4.0;
        let q = 1.0 - af;
        // (1 − αm) a⁺ + αm a + 2ξΩ [(1 − αf) v⁺ + αf v] + Ω² [(1 − αf) x⁺ + αf x] = 0 with Newmark's
        // x⁺ = x + v + (½ − β) a + β a⁺, v⁺ = v + (1 − γ) a + γ a⁺ (scaled: Δt = 1).
        let den = (1.0 - am) + q * (2.0 * xi * o * g + o * o * b);
        let acc = [
            -o * o / den,
            -(2.0 * xi * o + q * o * o) / den,
            -(am + q * (2.0 * xi * o * (1.0 - g) + o * o * (0.5 - b))) / den,
        ];
        DMatrix::from_fn(3, 3, |r, c| match r {
            0 => [1.0, 1.0, 0.5 - b][c] + b * acc[c],
            1 => [0.0, 1.0, 1.0 - g][c] + g * acc[c],
            _ => acc[c],
        })
    }

    /// A matrix similar to `a` by powers of two (exact), its rows and columns balanced
    /// (Parlett & Reinsch): the SDOF steps at large Ω mix entries of 1e-8 and 1e8, whose
    /// eigenvalues the QR iteration would otherwise get only to ~1e-8‖Φ‖.
    fn balanced(a: &DMatrix<f64>) -> DMatrix<f64> {
        let mut a = a.clone();
        let n = a.nrows();
        loop {
            let mut done = true;
            for i in 0..n {
                let off = |v: Vec<f64>| {
                    v.iter()
                        .enumerate()
                        .filter(|&(j, _)| j != i)
                        .map(|(_, x)| x.abs())
                        .sum::<f64>()
                };
                let mut c = off(a.column(i).iter().copied().collect());
                let r = off(a.row(i).iter().copied().collect());
                if c == 0.0 || r == 0.0 {
                    continue;
                }
                let s = c + r;
                let mut f = 1.0;
                while c < r / 2.0 {
                    f *= 2.0;
                    c *= 4.0;
                }
                while c >= r * 2.0 {
                    f /= 2.0;
                    c /= 4.0;
                }
                if (c + r) / f < 0.95 * s {
                    done = false;
                    a.row_mut(i).scale_mut(1.0 / f);
                    a.column_mut(i).scale_mut(f);
                }
            }
            if done {
                return a;
            }
        }
    }

    fn eigenvalues(phi: &DMatrix<f64>) -> Vec<Complex<f64>> {
        balanced(phi)
            .complex_eigenvalues()
            .iter()
            .copied()
            .collect()
    }

    fn spectral_radius(phi: &DMatrix<f64>) -> f64 {
        eigenvalues(phi)
            .iter()
            .map(|l| l.norm())
            .fold(0.0, f64::max)
    }

    /// [ξ̄, T̄/T − 1] of the principal root λ = e^{(−ξ̄ ± i)Ω̄}.
    fn damping_and_period_error(eig: &[Complex<f64>], omega_dt: f64) -> [f64; 2] {
        let l = eig
            .iter()
            .copied()
            .max_by(|a, b| a.im.total_cmp(&b.im))
            .expect("a root");
        assert!(
            l.im > 0.0,
            "complex principal roots at Ω = {omega_dt}: {eig:?}"
        );
        let w_bar = l.arg();
        [-l.norm().ln() / w_bar, omega_dt / w_bar - 1.0]
    }

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol * a.abs().max(b.abs()).max(1e-300)
    }

    #[test]
    fn the_sdof_step_of_the_matrix_path_is_the_scalar_amplification_matrix() {
        for xi in [0.0, 0.05] {
            for o in [1e-3, 0.1, 1.0, 10.0, 1e3, 1e4] {
                let (phi, gamma) = sdof(Method::Cr, o, xi);
                let (p, g) = cr_closed_form(o, xi);
                for r in 0..2 {
                    assert!(close(gamma[(r, 0)], g[r], 1e-12), "CR Γ Ω {o} ξ {xi}");
                    for c in 0..2 {
                        assert!(
                            close(phi[(r, c)], p[r][c], 1e-12)
                                || (phi[(r, c)] - p[r][c]).abs() < 1e-14,
                            "CR Φ[{r}{c}] Ω {o} ξ {xi}: {} vs {}",
                            phi[(r, c)],
                            p[r][c]
                        );
                    }
                }
                for rho in [0.0, 0.5, 1.0] {
                    let (phi, gamma) = sdof(Method::KrAlpha { rho_infinity: rho }, o, xi);
                    let (p, g) = kr_closed_form(o, xi, rho);
                    for r in 0..3 {
                        assert!(
                            close(gamma[(r, 0)], g[r], 1e-12),
                            "KR Γ Ω {o} ξ {xi} ρ {rho}"
                        );
                        for c in 0..3 {
                            let scale = p[r][c]
                                .abs()
                                .max(1e-9 * p[r].iter().fold(0.0, |m, v| v.abs().max(m)));
                            assert!(
                                (phi[(r, c)] - p[r][c]).abs() <= 1e-12 * scale,
                                "KR Φ[{r}{c}] Ω {o} ξ {xi} ρ {rho}: {} vs {}",
                                phi[(r, c)],
                                p[r][c]
                            );
                        }
                    }
                }
            }
        }
    }

    /// The rounding of Φ's entries moves its roots by up to ~ε·Ω²: where they meet (ρ∞ = 1 at
    /// large Ω, the triple root at −1) that much, elsewhere far less.
    fn rounding(omega_dt: f64) -> f64 {
        1e-12 + 8.0 * f64::EPSILON * omega_dt * omega_dt
    }

    #[test]
    fn at_large_frequency_kr_alpha_tends_to_rho_infinity_and_undamped_cr_stays_at_one() {
        for rho in [0.0, 0.5, 1.0] {
            let at = |o: f64| {
                let (phi, _) = sdof(Method::KrAlpha { rho_infinity: rho }, o, 0.0);
                let r = spectral_radius(&phi);
                // The generalised-α method with the same ρ∞ has the same characteristic equation.
                let want = spectral_radius(&generalised_alpha(o, 0.0, rho));
                assert!((r - want).abs() < 1e-6, "ρ∞ {rho} Ω {o}: {r} vs {want}");
                r
            };
            let (r3, r4) = (at(1e3), at(1e4));
            if rho < 1.0 {
                assert!(
                    (r4 - rho).abs() < (r3 - rho).abs() && (r3 - rho).abs() < 0.02,
                    "ρ∞ {rho}: {r3} at 1e3, {r4} at 1e4"
                );
                assert!((r4 - rho).abs() < 2.5e-3, "ρ∞ {rho}: {r4} at 1e4");
            } else {
                assert!((r3 - 1.0).abs() < rounding(1e3) && (r4 - 1.0).abs() < rounding(1e4));
            }
        }
        for o in [1e-3, 0.1, 1.0, 2.0, 10.0, 1e2, 1e3, 1e4] {
            let (phi, _) = sdof(Method::Cr, o, 0.0);
            let r = spectral_radius(&phi);
            assert!((r - 1.0).abs() < 1e-12, "CR Ω {o}: {r}");
        }
    }

    #[test]
    fn numerical_damping_and_period_error_match_the_closed_forms() {
        for xi in [0.0, 0.05] {
            for o in [0.1, 1.0] {
                // CR: the trapezoidal rule's roots, D λ² − 2(4 − Ω²) λ + (4 − 4ξΩ + Ω²) = 0 with
                // D = 4 + 4ξΩ + Ω².
                let d = 4.0 + 4.0 * xi * o + o * o;
                let (re, prod): (f64, f64) = ((4.0 - o * o) / d, (4.0 - 4.0 * xi * o + o * o) / d);
                let root = Complex::new(re, (prod - re * re).sqrt());
                let want = damping_and_period_error(&[root], o);
                let (phi, _) = sdof(Method::Cr, o, xi);
                let got = damping_and_period_error(&eigenvalues(&phi), o);
                for j in 0..2 {
                    assert!(
                        (got[j] - want[j]).abs() < 1e-9,
                        "CR ξ {xi} Ω {o}: {got:?} vs {want:?}"
                    );
                }
                if xi == 0.0 {
                    // ξ̄ = 0 and Ω̄ = 2 atan(Ω/2).
                    assert!(got[0].abs() < 1e-9, "{got:?}");
                    assert!((got[1] - (o / (2.0 * (o / 2.0).atan()) - 1.0)).abs() < 1e-9);
                }
                for rho in [0.0, 0.5, 1.0] {
                    let (phi, _) = sdof(Method::KrAlpha { rho_infinity: rho }, o, xi);
                    let got = damping_and_period_error(&eigenvalues(&phi), o);
                    let want =
                        damping_and_period_error(&eigenvalues(&generalised_alpha(o, xi, rho)), o);
                    for j in 0..2 {
                        assert!(
                            (got[j] - want[j]).abs() < 1e-9,
                            "KR-α ρ∞ {rho} ξ {xi} Ω {o}: {got:?} vs {want:?}"
                        );
                    }
                    if rho == 1.0 && xi == 0.0 {
                        assert!(got[0].abs() < 1e-9);
                        assert!((got[1] - (o / (2.0 * (o / 2.0).atan()) - 1.0)).abs() < 1e-9);
                    }
                }
            }
        }
        // Dissipation grows as ρ∞ falls: at Ω = 1, undamped, ξ̄ 0 (ρ∞ = 1) < ... < (ρ∞ = 0).
        let xi_bar = |rho: f64| {
            let (phi, _) = sdof(Method::KrAlpha { rho_infinity: rho }, 1.0, 0.0);
            damping_and_period_error(&eigenvalues(&phi), 1.0)[0]
        };
        assert!(
            xi_bar(1.0) < xi_bar(0.75) && xi_bar(0.75) < xi_bar(0.5) && xi_bar(0.5) < xi_bar(0.0)
        );
    }

    #[test]
    fn both_are_unconditionally_stable() {
        let omegas: Vec<f64> = (0..=140)
            .map(|j| 10f64.powf(-3.0 + 0.05 * j as f64))
            .collect();
        let mut methods = vec![Method::Cr];
        methods.extend(
            [0.0, 0.25, 0.5, 0.75, 0.9, 1.0].map(|rho_infinity| Method::KrAlpha { rho_infinity }),
        );
        for method in methods {
            for xi in [0.0, 0.05, 0.5] {
                for &o in &omegas {
                    let (phi, _) = sdof(method, o, xi);
                    let r = spectral_radius(&phi);
                    assert!(r <= 1.0 + rounding(o), "{method:?} ξ {xi} Ω {o}: {r}");
                }
            }
        }
    }
}
