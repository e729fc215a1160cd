//! Bad input gets one clear line naming the item and the value, exit code 2, and no panic.

use crate::common::{paper, root, rths, stderr, write_config};
use rths_model::config::Config;

/// Runs `rths simulate` and checks it failed as bad input, returning the message.
fn rejected(args: &[&str]) -> String {
    let o = rths(args);
    let err = stderr(&o);
    assert_eq!(
        o.status.code(),
        Some(2),
        "expected exit 2 for {args:?}, got {:?}: {err}",
        o.status.code()
    );
    assert!(!err.contains("panicked"), "{err}");
    assert!(o.stdout.is_empty(), "nothing on stdout for a rejected run");
    err
}

/// The paper config with `edit` applied (a bad value, typically), written as `dir/bad.toml`.
fn config_with(dir: &std::path::Path, edit: impl FnOnce(&mut Config)) -> String {
    let mut c = paper();
    edit(&mut c);
    write_config(dir, "bad.toml", &c)
}

/// The text of paper.toml with `from` replaced by `to`, for what a `Config` cannot hold (an unknown
/// key, a missing one, a value of the wrong type), written as `dir/bad.toml`.
fn text_with(dir: &std::path::Path, from: &str, to: &str) -> String {
    let text = std::fs::read_to_string(root().join("configs/paper.toml")).unwrap();
    assert!(
        text.contains(from),
        "fixture text {from:?} not in paper.toml"
    );
    let text = text
        .replace(from, to)
        .replace("../data/", &format!("{}/data/", root().display()));
    let path = dir.join("bad.toml");
    std::fs::write(&path, text).unwrap();
    path.to_str().unwrap().to_string()
}

type Edit = fn(&mut Config);

#[test]
fn missing_config_file() {
    let err = rejected(&["simulate", "--config", "configs/nope.toml"]);
    assert!(err.contains("configs/nope.toml"), "{err}");
}

#[test]
fn negative_stiffness_unknown_key_missing_key_and_bad_fs() {
    let dir = tempfile::tempdir().unwrap();
    let check = |path: String, needle: &str| {
        let err = rejected(&["simulate", "--config", &path]);
        assert!(err.contains(needle), "{needle:?} not in {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
    };
    let bad_values: [(Edit, &str); 3] = [
        (
            |c| c.spring.kc_true_kn_per_mm = -0.5,
            "spring.kc_true_kn_per_mm` = -0.5",
        ),
        (|c| c.test.fs_hz = -4096.0, "test.fs_hz` = -4096"),
        (
            |c| c.structure.mass_kn_s2_per_mm[1] = 0.0,
            "structure.mass_kn_s2_per_mm[1]` = 0",
        ),
    ];
    for (edit, needle) in bad_values {
        check(config_with(dir.path(), edit), needle);
    }
    let bad_text = [
        ("[spring]", "[spring]\nstifness = 1.0", "stifness"),
        ("a3_per_s = 3.3\n", "", "a3_per_s"),
        ("seed = 0", "seed = \"zero\"", "seed"),
    ];
    for (from, to, needle) in bad_text {
        check(text_with(dir.path(), from, to), needle);
    }
}

#[test]
fn bad_records() {
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, text: &str| {
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        p.to_str().unwrap().to_string()
    };
    let nan = write("nan.csv", "time_s,accel_m_s2\n0,0\n0.02,0.1\n0.04,NaN\n");
    assert!(rejected(&["simulate", "--record", &nan]).contains("line 4"));
    let back = write("back.csv", "0,0\n0.02,0.1\n0.01,0.2\n");
    assert!(rejected(&["simulate", "--record", &back]).contains("does not increase"));
    let empty = write("empty.csv", "");
    assert!(rejected(&["simulate", "--record", &empty]).contains("at least 2 samples"));
    let lying = write(
        "lie.AT2",
        "PEER\nx\ng\nNPTS=   10, DT= .0100 SEC\n0.1 0.2\n",
    );
    assert!(rejected(&["simulate", "--record", &lying]).contains("NPTS = 10"));
    let columns = write("cols.csv", "0,0,1\n0.02,0.1,1\n");
    assert!(rejected(&["simulate", "--record", &columns]).contains("expected 2 columns"));
    // A sparse file: 300 MiB on paper, nothing on disk.
    let huge = dir.path().join("huge.csv");
    std::fs::File::create(&huge)
        .unwrap()
        .set_len(300 << 20)
        .unwrap();
    let e = rejected(&["simulate", "--record", huge.to_str().unwrap()]);
    assert!(e.contains("too large") && e.contains("300 MiB"), "{e}");
    let missing = rejected(&["simulate", "--record", "no/such/record.csv"]);
    assert!(missing.contains("no/such/record.csv"), "{missing}");
}

#[test]
fn a_missing_record_names_its_key_and_what_its_path_is_relative_to() {
    let dir = tempfile::tempdir().unwrap();
    // A config copied elsewhere keeps its relative record path: it now points beside the copy.
    let cfg = config_with(dir.path(), |c| {
        c.ground_motion.record = "data/elcentro_1940_ns.csv".into();
    });
    for command in ["simulate", "check-model", "predict"] {
        let o = rths(&[command, "--config", &cfg]);
        let e = stderr(&o);
        if command != "simulate" && o.status.success() {
            continue; // a command that needs no record need not read it
        }
        assert_eq!(o.status.code(), Some(2), "{command}: {e}");
        let beside = dir.path().join("data/elcentro_1940_ns.csv");
        assert!(
            e.contains(beside.to_str().unwrap())
                && e.contains("`ground_motion.record`")
                && e.contains("relative to the config file's directory"),
            "{command}: {e}"
        );
    }
}

#[test]
fn bad_arguments() {
    assert!(rejected(&["simulate", "--compensator", "pid"]).contains("pid"));
    assert!(rejected(&["simulate", "--scale=-1"]).contains("ground_motion.pga_fraction"));
    assert!(rejected(&["simulate", "--duration", "0"]).contains("test.duration_s"));
    // El Centro lasts 41.18 s: a test of 100 s would quietly end early.
    let longer = rejected(&["simulate", "--duration", "100"]);
    assert!(
        longer.contains("test.duration_s") && longer.contains("41.18"),
        "{longer}"
    );
    rejected(&["simulate", "--seed=-3"]);
}

#[test]
fn force_tracking_and_rig_settings_are_checked() {
    let dir = tempfile::tempdir().unwrap();
    let cases: [(Edit, &str); 6] = [
        (
            |c| c.compensator.spring_estimate.forgetting_factor = 1.5,
            "compensator.spring_estimate.forgetting_factor",
        ),
        (
            |c| c.compensator.ambc.robust.projection = [1.2, 1.3],
            "compensator.ambc.robust.projection",
        ),
        (
            |c| c.substructure.coupling.lead_ticks = -1.0,
            "substructure.coupling.lead_ticks",
        ),
        (|c| c.rig.udp.target = "rig.local".into(), "rig.udp.target"),
        (
            |c| c.rig.envelope.stroke_mm = -1.0,
            "rig.envelope.stroke_mm",
        ),
        (
            |c| c.health.tracking_indicator_min = 0.5,
            "health.tracking_indicator_min",
        ),
    ];
    for (edit, needle) in cases {
        let cfg = config_with(dir.path(), edit);
        let err = rejected(&["simulate", "--config", &cfg]);
        assert!(err.contains(needle), "{needle}: {err}");
    }
}

#[test]
fn a_monte_carlo_factor_naming_a_story_beyond_the_structure_is_refused_before_the_study_runs() {
    use rths_model::config::FactorSpec;
    let dir = tempfile::tempdir().unwrap();
    let path = config_with(dir.path(), |c| {
        c.montecarlo.factors = Some(vec![FactorSpec {
            parameter: "structure.stiffness[4]".into(),
            weight: 1.0,
        }]);
    });
    let out = dir.path().join("mc");
    let o = rths(&[
        "montecarlo",
        "--config",
        &path,
        "--n",
        "2",
        "--levels",
        "30",
        "--out",
        out.to_str().unwrap(),
    ]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("montecarlo.factors[0].parameter") && err.contains("structure.stiffness[4]"),
        "{err}"
    );
    assert!(err.contains("story 4, beyond"), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
    assert!(!out.join("runs.csv").exists(), "no study ran");
}

#[test]
fn force_based_studies_refuse_a_displacement_based_config() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("study");
    for study in ["montecarlo", "tune", "neighbourhood"] {
        let e = rejected(&[
            study,
            "--config",
            "configs/benchmark-case1.toml",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(
            e.contains("partition.kind") && e.contains("rths benchmark") && e.contains(study),
            "{study}: {e}"
        );
        assert!(!out.exists(), "{study} made its output before refusing");
    }
}

#[test]
fn bad_hysteresis_parameters_and_zoh_with_a_hysteretic_specimen_are_refused_naming_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let hysteresis = "[specimen.hysteresis]\nalpha = 0.1\na = 1.0\nbeta_per_mm_n = 78.125\ngamma_per_mm_n = 78.125\nn = 2.0\n\n[actuator]";
    for (from, to, needle) in [
        ("alpha = 0.1", "alpha = 1.5", "specimen.hysteresis.alpha"),
        ("n = 2.0", "n = 0.5", "specimen.hysteresis.n"),
        ("a = 1.0", "a = -1.0", "specimen.hysteresis.a"),
        (
            "beta_per_mm_n = 78.125",
            "beta_per_mm_n = -5.0",
            "specimen.hysteresis.beta_per_mm_n",
        ),
        (
            "gamma_per_mm_n = 78.125",
            "gamma_per_mm_n = -100.0",
            "specimen.hysteresis.gamma_per_mm_n",
        ),
        (
            "gamma_per_mm_n = 78.125",
            "gamma_per_mm_n = nan",
            "specimen.hysteresis.gamma_per_mm_n",
        ),
        ("n = 2.0", "n = 2.0\nk = 1.0", "k"),
    ] {
        let text = hysteresis.replace(from, to);
        let path = text_with(dir.path(), "[actuator]", &text);
        let err = rejected(&["simulate", "--config", &path]);
        assert!(err.contains(needle), "{needle:?} not in {err}");
    }
    let path = text_with(dir.path(), "[actuator]", hysteresis);
    let text = std::fs::read_to_string(&path)
        .unwrap()
        .replace("integrator = \"rk4\"", "integrator = \"zoh\"");
    std::fs::write(&path, text).unwrap();
    let err = rejected(&["simulate", "--config", &path]);
    assert!(
        err.contains("test.integrator") && err.contains("ZOH is exact only for a linear rig"),
        "{err}"
    );
}

#[test]
fn nan_or_softening_beyond_the_stroke_cubic_spring_is_refused_naming_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let cases: [(Edit, &[&str]); 4] = [
        (
            |c| c.spring.kc3_true_kn_per_mm3 = f64::NAN,
            &["spring.kc3_true_kn_per_mm3` = NaN"],
        ),
        (
            |c| c.spring.kc3_nominal_kn_per_mm3 = f64::NAN,
            &["spring.kc3_nominal_kn_per_mm3` = NaN"],
        ),
        // Tangent 0.5397 - 3·0.01·δ² is zero at δ = 4.241 mm, inside the 10 mm stroke.
        (
            |c| c.spring.kc3_nominal_kn_per_mm3 = -0.01,
            &[
                "spring.kc3_nominal_kn_per_mm3` = -0.01",
                "4.241 mm",
                "10 mm",
            ],
        ),
        (
            |c| {
                c.spring.kc3_true_kn_per_mm3 = 0.01054;
                c.test.integrator = rths_model::numerics::lti::Integrator::Zoh;
            },
            &["spring.kc3_true_kn_per_mm3` = 0.01054", "rk4"],
        ),
    ];
    for (edit, needles) in cases {
        let err = rejected(&["simulate", "--config", &config_with(dir.path(), edit)]);
        for needle in needles {
            assert!(err.contains(needle), "{needle:?} not in {err}");
        }
        assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
    }
    // Softening whose tangent stays positive over the stroke (zero at 10.3 mm) is taken.
    let mut c = paper();
    c.spring.kc3_true_kn_per_mm3 = -0.0017;
    c.spring.kc3_nominal_kn_per_mm3 = -0.0017;
    assert!(c.validate().is_ok());
}
