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
//!
//! `substructure_hysteretic`: configs/shear200.toml's building from its story arrays
//! (`paper_story_shear_building(200)`), dense (no truncation), with every numerical
//! story (2 to 200) Bouc-Wen, stepped by RK4, CR and KR-α (docs/model.md §10a). Beside criterion's
//! mean, each tick of 20 s of a yielding stand-in motion is timed alone and its p50, p99, p99.9 and
//! maximum printed, with the heap allocations counted over those ticks (there must be none).

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use nalgebra::{DMatrix, DVector};
use rths_model::config::{Config, Integrator, StoryHysteresis, SubstructureIntegrator};
use rths_model::numerics::dense::DiscreteDyn;
use rths_model::structure::{
    Structure, paper_story_shear_building, shear_stiffness, tapered_shear_building,
};
use rths_model::substructure::NumericalSubstructure;
use std::hint::black_box;

/// Counts allocations, to show the hysteretic tick makes none.
struct Counting;

static ALLOCATIONS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

// SAFETY: forwards every call to the system allocator unchanged; the counter has no effect on memory.
unsafe impl std::alloc::GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: std::alloc::Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        // SAFETY: the caller's contract for `alloc`, passed on unchanged.
        unsafe { std::alloc::System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: std::alloc::Layout) {
        // SAFETY: the caller's contract for `dealloc`, passed on unchanged.
        unsafe { std::alloc::System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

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

fn hysteretic(cr: &mut Criterion) {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs/shear200.toml");
    let mut base = Config::load(std::path::Path::new(path)).expect("the shipped shear200 config");
    // Its matrix files hold no stories: the same building from its story arrays (the paper's
    // stories above the wall), dense.
    let (mass, stiffness) = paper_story_shear_building(200);
    let st = &mut base.structure;
    st.mass_matrix_kn_s2_per_mm = None;
    st.stiffness_matrix_kn_per_mm = None;
    st.matrices = None;
    st.mass_kn_s2_per_mm = mass;
    st.stiffness_kn_per_mm = stiffness;
    st.truncation_hz = None;
    // The reference carries the law too: RK4 (shear200 steps its linear blocks by ZOH).
    base.test.integrator = Integrator::Rk4;
    // Every story above the interface's (story 1, the specimen), yielding at 0.2 mm of drift.
    base.structure.hysteresis = (2..=200)
        .map(|story| StoryHysteresis {
            story,
            alpha: 0.1,
            a: 1.0,
            beta_per_mm_n: 12.5,
            gamma_per_mm_n: 12.5,
            n: 2.0,
        })
        .collect();
    // A stand-in motion that yields the stories: 20 s of a 0.5 Hz ground and interface swing.
    let ticks = 20 * 4096;
    let u: Vec<[f64; 3]> = (0..ticks)
        .map(|k| {
            let t = k as f64 / 4096.0;
            let w = 2.0 * std::f64::consts::PI * 0.5;
            [
                3000.0 * (w * t).sin(),
                0.5 * (w * t).sin(),
                0.5 * w * (w * t).cos(),
            ]
        })
        .collect();
    let mut g = cr.benchmark_group("substructure_hysteretic");
    for (name, integrator, rho) in [
        ("rk4", SubstructureIntegrator::Rk4, None),
        ("cr", SubstructureIntegrator::Cr, None),
        ("kr-alpha", SubstructureIntegrator::KrAlpha, Some(0.5)),
    ] {
        let mut c = base.clone();
        c.substructure.integrator = Some(integrator);
        c.substructure.rho_infinity = rho;
        c.validate().expect("a valid hysteretic shear200");
        let mut ns = NumericalSubstructure::new(&c);
        let mut times = vec![0.0f64; ticks];
        let before = ALLOCATIONS.load(std::sync::atomic::Ordering::Relaxed);
        let mut peak = 0.0f64;
        for (k, [a, x, v]) in u.iter().enumerate() {
            let t0 = std::time::Instant::now();
            let target = ns.step(black_box(*a), *x, *v);
            times[k] = t0.elapsed().as_secs_f64() * 1e6;
            peak = peak.max((target.x_n[1] - target.x_n[0]).abs());
        }
        let allocations = ALLOCATIONS.load(std::sync::atomic::Ordering::Relaxed) - before;
        times.sort_by(f64::total_cmp);
        let at = |q: f64| times[((q * ticks as f64) as usize).min(ticks - 1)];
        println!(
            "substructure_hysteretic/shear200_dense/{name}: {ticks} ticks, p50 {:.1} µs, p99 {:.1} µs, \
             p99.9 {:.1} µs, max {:.1} µs (budget {:.1} µs at 4096 Hz); {allocations} allocations; \
             peak story-3 drift {peak:.2} mm",
            at(0.5),
            at(0.99),
            at(0.999),
            times[ticks - 1],
            1e6 / 4096.0
        );
        assert_eq!(allocations, 0, "{name}: the hysteretic tick allocated");
        let mut k = 0usize;
        g.bench_function(BenchmarkId::new("shear200_dense", name), |b| {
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
    targets = step, integrators, hysteretic
}
criterion_main!(benches);
