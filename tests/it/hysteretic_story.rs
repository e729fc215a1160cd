//! Bouc-Wen stories in the numerical substructure and the reference (docs/model.md §10a): bad
//! parameters refused naming the key, α = 1 the linear case, the shipped config's story yielding.

use crate::common;
use crate::common::{paper, rths, stderr, write_config};
use rths_model::config::{Config, StoryHysteresis, SubstructureIntegrator};
use rths_model::tick::virtual_test;

fn story(story: usize, alpha: f64) -> StoryHysteresis {
    StoryHysteresis {
        story,
        alpha,
        a: 1.0,
        beta_per_mm_n: 0.34722,
        gamma_per_mm_n: 0.34722,
        n: 2.0,
    }
}

/// `rths simulate` on `c` (written unchecked) exits 2 with one line, no panic; the message.
fn refused(dir: &std::path::Path, c: &Config) -> String {
    let path = write_config(dir, "bad.toml", c);
    let o = rths(&["simulate", "--config", &path]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "expected exit 2: {err}");
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
    err
}

#[test]
fn bad_story_hysteresis_is_refused_naming_the_key() {
    let dir = tempfile::tempdir().unwrap();
    type Edit = fn(&mut Config);
    let cases: [(Edit, &[&str]); 11] = [
        (
            |c| c.structure.hysteresis[0].alpha = 1.5,
            &["structure.hysteresis[0].alpha"],
        ),
        (
            |c| c.structure.hysteresis[0].n = 0.5,
            &["structure.hysteresis[0].n"],
        ),
        (
            |c| c.structure.hysteresis[0].a = f64::NAN,
            &["structure.hysteresis[0].a"],
        ),
        (
            |c| c.structure.hysteresis[0].beta_per_mm_n = -1.0,
            &["structure.hysteresis[0].beta_per_mm_n"],
        ),
        (
            |c| {
                c.structure.hysteresis[0].beta_per_mm_n = 0.0;
                c.structure.hysteresis[0].gamma_per_mm_n = 0.0;
            },
            &["structure.hysteresis[0].gamma_per_mm_n"],
        ),
        (
            |c| c.structure.hysteresis[0].story = 4,
            &["structure.hysteresis[0].story", "1 to 3"],
        ),
        (
            |c| c.structure.hysteresis[0].story = 1,
            &["structure.hysteresis[0].story", "[specimen.hysteresis]"],
        ),
        (
            |c| c.structure.hysteresis.push(story(2, 0.5)),
            &["structure.hysteresis[1].story", "twice"],
        ),
        (
            |c| c.substructure.integrator = Some(SubstructureIntegrator::Zoh),
            &[
                "substructure.integrator",
                "ZOH is exact only for a linear numerical substructure",
            ],
        ),
        (
            |c| c.test.integrator = rths_model::numerics::lti::Integrator::Zoh,
            &["test.integrator", "ZOH is exact only"],
        ),
        (
            |c| c.structure.truncation_hz = Some(30.0),
            &["structure.truncation_hz", "hysteretic stories"],
        ),
    ];
    for (edit, needles) in cases {
        let mut c = paper();
        c.structure.hysteresis = vec![story(2, 0.1)];
        edit(&mut c);
        let err = refused(dir.path(), &c);
        for needle in needles {
            assert!(err.contains(needle), "{needle:?} not in {err}");
        }
    }
    // A structure from matrix files has no stories.
    let d = dir.path();
    std::fs::write(d.join("m.csv"), "98.3e-6,0,0\n0,98.3e-6,0\n0,0,98.3e-6\n").unwrap();
    std::fs::write(
        d.join("k.csv"),
        "11.476,-0.686,0\n-0.686,1.37,-0.684\n0,-0.684,0.684\n",
    )
    .unwrap();
    let mut c = paper();
    c.structure.mass_kn_s2_per_mm.clear();
    c.structure.stiffness_kn_per_mm.clear();
    c.structure.mass_matrix_kn_s2_per_mm = Some(d.join("m.csv"));
    c.structure.stiffness_matrix_kn_per_mm = Some(d.join("k.csv"));
    c.structure.hysteresis = vec![story(2, 0.1)];
    let err = refused(d, &c);
    assert!(
        err.contains("structure.hysteresis") && err.contains("matrix files"),
        "{err}"
    );
}

/// Generated values of every parameter: validation returns an error naming the story's key or
/// accepts, never panics; an accepted one runs (stopped by the divergence bound if it must).
#[test]
fn generated_story_parameters_never_panic() {
    let values = [f64::NAN, f64::INFINITY, -1.0, 0.0, 0.3, 1.0, 2.0, 1e300];
    let mut accepted = 0;
    for (i, &v) in values.iter().enumerate() {
        for field in 0..5 {
            let mut c = paper();
            let mut h = story(2, 0.1);
            match field {
                0 => h.alpha = v,
                1 => h.a = v,
                2 => h.beta_per_mm_n = v,
                3 => h.gamma_per_mm_n = v,
                _ => h.n = values[(i + 3) % values.len()].max(v),
            }
            c.structure.hysteresis = vec![h];
            match c.validate() {
                Err(e) => assert!(
                    e.to_string().contains("structure.hysteresis[0]."),
                    "{h:?}: {e}"
                ),
                Ok(()) => {
                    accepted += 1;
                    let ag = virtual_test::ground_motion(&c).unwrap();
                    let r = virtual_test::run(&c, &ag[..4096]);
                    assert!(!r.samples.is_empty(), "{h:?}");
                }
            }
        }
    }
    assert!(accepted > 5, "{accepted}");
}

/// α = 1 on every story is the linear building: the samples of the paper's case, to 1e-12.
#[test]
fn alpha_one_on_every_story_gives_the_linear_samples() {
    let linear = paper();
    let mut c = paper();
    c.structure.hysteresis = vec![story(2, 1.0), story(3, 1.0)];
    c.validate().unwrap();
    let ag = virtual_test::ground_motion(&c).unwrap();
    let n = 4096 * 8;
    let a = virtual_test::run(&linear, &ag[..n]).samples;
    let b = virtual_test::run(&c, &ag[..n]).samples;
    assert_eq!(a.len(), b.len());
    let rel = |x: f64, y: f64, scale: f64| (x - y).abs() <= 1e-12 * scale;
    let scale =
        |f: fn(&virtual_test::Sample) -> f64| a.iter().fold(0.0f64, |m, s| m.max(f(s).abs()));
    for (name, f) in [
        ("f_t", (|s| s.f_t) as fn(&virtual_test::Sample) -> f64),
        ("x_e", |s| s.x_e),
        ("x2", |s| s.floors[0]),
        ("x2_ref", |s| s.floors_ref[0]),
        ("x1_ref", |s| s.x1_ref),
    ] {
        let sc = scale(f);
        assert!(sc > 0.0, "{name}");
        for (x, y) in a.iter().zip(&b) {
            assert!(rel(f(x), f(y), sc), "{name}: {} vs {}", f(x), f(y));
        }
    }
    // With α = 0.1 on story 2 the samples differ: the law is in the loop.
    c.structure.hysteresis = vec![story(2, 0.1)];
    c.validate().unwrap();
    let h = virtual_test::run(&c, &ag[..n]).samples;
    let worst = a.iter().zip(&h).fold(0.0f64, |m, (x, y)| {
        m.max((x.floors_ref[0] - y.floors_ref[0]).abs())
    });
    assert!(worst > 0.05, "{worst}");
}

/// The shipped config's story 2 yields in the reference (its drift past 1.2 mm) under every
/// substructure integrator, and the hybrid test follows the yielding reference.
#[test]
fn the_shipped_story_config_yields_story_2_under_each_integrator() {
    let base = Config::load(&common::root().join("configs/hysteretic-story.toml")).unwrap();
    let ag = virtual_test::ground_motion(&base).unwrap();
    let n = 4096 * 8;
    for (method, rho) in [
        (None, None),
        (Some(SubstructureIntegrator::Cr), None),
        (Some(SubstructureIntegrator::KrAlpha), Some(0.5)),
    ] {
        let mut c = base.clone();
        c.substructure.integrator = method;
        c.substructure.rho_infinity = rho;
        c.validate().unwrap();
        let r = virtual_test::run(&c, &ag[..n]);
        let peak = |f: fn(&virtual_test::Sample) -> f64| {
            r.samples.iter().fold(0.0f64, |m, s| m.max(f(s).abs()))
        };
        let drift_ref = peak(|s| s.floors_ref[0] - s.x1_ref);
        let drift = peak(|s| s.floors[0] - s.x_e);
        assert!(drift_ref > 1.2, "{method:?}: reference drift {drift_ref}");
        assert!(
            (drift - drift_ref).abs() < 0.2 * drift_ref,
            "{method:?}: hybrid {drift} against reference {drift_ref}"
        );
    }
}
