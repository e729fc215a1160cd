//! Cost of one tick of the numerical substructure (target force + one step) against its size:
//! N = 3 ... 2000 DOFs: dense exact, every mode kept (block-diagonal: exact for Rayleigh damping),
//! and truncated at 100 Hz, with the reference structure's step
//! (which the numerical-substructure daemon runs beside it) reported the same way.
//!
//! The structures are tapered shear buildings as `examples/shear_model.rs` writes them. The exact
//! form's tick is a (2(N-1))² mat-vec whatever the matrix holds, so for N ≥ 500 (whose exact
//! discretisation takes minutes to build here) it is measured on step matrices of the same size.
//!
//! `substructure_integrators`: configs/shear200.toml (199 numerical modes, all kept, Rayleigh
//! damping: independent blocks) with `[substructure] integrator` switched: RK4, ZOH and CR step
//! 2×2 blocks, KR-α 3×3 (docs/model.md §2a).

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use nalgebra::{DMatrix, DVector};
use rths_model::config::{Config, Integrator, SubstructureIntegrator};
use rths_model::numerics::dense::DiscreteDyn;
use rths_model::structure::{Structure, shear_stiffness, tapered_shear_building};
use rths_model::substructure::NumericalSubstructure;
use std::hint::black_box;

const SIZES: [usize; 7] = [3, 20, 100, 200, 500, 1000, 2000];
/// The truncated form keeps the numerical modes below this.
const CUTOFF_HZ: f64 = 100.0;

fn building(n: usize) -> Structure {
    let (mass, k) = tapered_shear_building(n);
    let m = DMatrix::from_diagonal(&DVector::from_vec(mass));
    let k = shear_stiffness(&k);
    let c = &m * 0.8 + &k * 2.0e-4;
    let load = &m * DVector::repeat(n, 1.0);
    Structure { m, c, k, load }
}

/// A stand-in input signal over one second of ticks.
fn inputs() -> Vec<[f64; 3]> {
    (0..4096)
        .map(|k| {
            let t = k as f64 / 4096.0;
            [
                2000.0 * (9.0 * t).sin(),
                0.05 * (19.0 * t).sin(),
                6.0 * (19.0 * t).cos(),
            ]
        })
        .collect()
}

fn step(cr: &mut Criterion) {
    let u = inputs();
    let h = 1.0 / 4096.0;
    let mut g = cr.benchmark_group("substructure_tick");
    for n in SIZES {
        let s = building(n);
        let mut truncated = NumericalSubstructure::split(
            &s,
            0,
            365.3e-6,
            10.79,
            h,
            Integrator::Zoh,
            Some(CUTOFF_HZ),
        );
        let kept = truncated.modes_integrated();
        let mut k = 0usize;
        g.bench_function(
            BenchmarkId::new(
                format!("truncated_{CUTOFF_HZ}hz"),
                format!("{n}dof_{kept}modes"),
            ),
            |b| {
                b.iter(|| {
                    let [a, x, v] = u[k % u.len()];
                    k += 1;
                    black_box(truncated.step(black_box(a), x, v))
                })
            },
        );
        let mut all =
            NumericalSubstructure::split(&s, 0, 365.3e-6, 10.79, h, Integrator::Zoh, Some(1e12));
        g.bench_function(
            BenchmarkId::new("modal_all_modes", format!("{n}dof")),
            |b| {
                b.iter(|| {
                    let [a, x, v] = u[k % u.len()];
                    k += 1;
                    black_box(all.step(black_box(a), x, v))
                })
            },
        );
        if n <= 200 {
            let mut exact =
                NumericalSubstructure::split(&s, 0, 365.3e-6, 10.79, h, Integrator::Zoh, None);
            g.bench_function(BenchmarkId::new("exact", format!("{n}dof")), |b| {
                b.iter(|| {
                    let [a, x, v] = u[k % u.len()];
                    k += 1;
                    black_box(exact.step(black_box(a), x, v))
                })
            });
        } else {
            let states = 2 * (n - 1);
            let phi = DMatrix::from_fn(states, states, |r, c| {
                if r == c {
                    0.999
                } else {
                    1e-6 / (1.0 + r.abs_diff(c) as f64)
                }
            });
            let mut d = DiscreteDyn::from_matrices(phi, DMatrix::from_element(states, 3, 1e-7));
            g.bench_function(BenchmarkId::new("exact", format!("{n}dof")), |b| {
                b.iter(|| {
                    let uk = u[k % u.len()];
                    k += 1;
                    d.step(black_box(&uk));
                    black_box(d.x[0])
                })
            });
        }
    }
    g.finish();
}

fn integrators(cr: &mut Criterion) {
    let u = inputs();
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs/shear200.toml");
    let base = Config::load(std::path::Path::new(path)).expect("the shipped shear200 config");
    let mut g = cr.benchmark_group("substructure_integrators");
    for (name, integrator, rho) in [
        ("rk4", SubstructureIntegrator::Rk4, None),
        ("zoh", SubstructureIntegrator::Zoh, None),
        ("cr", SubstructureIntegrator::Cr, None),
        ("kr-alpha", SubstructureIntegrator::KrAlpha, Some(0.5)),
    ] {
        let mut c = base.clone();
        c.substructure.integrator = Some(integrator);
        c.substructure.rho_infinity = rho;
        c.validate().expect("a valid integrator");
        let mut ns = NumericalSubstructure::new(&c);
        assert!(ns.decoupled(), "shear200 steps independent modal blocks");
        let mut k = 0usize;
        g.bench_function(BenchmarkId::new("shear200_modal", name), |b| {
            b.iter(|| {
                let [a, x, v] = u[k % u.len()];
                k += 1;
                black_box(ns.step(black_box(a), x, v))
            })
        });
    }
    g.finish();
}

criterion_group! {
    name = benches;
    // Numbers on the terminal; criterion's HTML plots fail on machines without its fonts.
    config = Criterion::default().without_plots().sample_size(30);
    targets = step, integrators
}
criterion_main!(benches);
