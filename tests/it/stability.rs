//! The hybrid loop's stability predicted before arming: an unstable loop refused by `rths simulate`
//! and by `scripts/run.sh` before anything moves, the prediction in the summary, and the prediction
//! against what the simulation does.

use crate::common;
use crate::common::{bench, root, rths, run_sh, stderr, summary};
use rths_model::config::CompensatorKind;
use rths_studies::stability_study::{evaluate, paper_variant, uniform_variant};

/// The uniform 20-story building of the paper's story-1 wall at 2 % of El Centro, uncompensated.
fn uniform20(dir: &std::path::Path) -> String {
    let v = uniform_variant(&root(), 20, CompensatorKind::None).unwrap();
    common::write_config(dir, "uniform20.toml", &v.config)
}

#[test]
fn an_unstable_loop_is_refused_before_arming_naming_the_mode_and_the_margins() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = uniform20(dir.path());
    let o = rths(&["simulate", "--config", &cfg]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    for words in [
        "predicted unstable",
        "least stable mode",
        "growing",
        "margins",
        "--allow-unstable",
    ] {
        assert!(e.contains(words), "{words:?} missing: {e}");
    }
    // Forced, it runs, and the loop does what was predicted: it grows until a check stops it.
    let forced = rths(&["simulate", "--config", &cfg, "--allow-unstable", "--json"]);
    assert_ne!(forced.status.code(), Some(0), "{}", stderr(&forced));
    let text = String::from_utf8_lossy(&forced.stdout);
    let s: serde_json::Value = serde_json::from_str(text.lines().last().unwrap()).unwrap();
    assert_eq!(s["prediction"]["stable"], false, "{s}");
    assert_ne!(s["status"], "completed", "{s}");
}

#[test]
fn run_sh_refuses_an_unstable_loop_before_the_daemons_start() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    let cfg = uniform20(dir.path());
    let out = dir.path().join("run");
    let o = run_sh(&[&cfg, "--out", out.to_str().unwrap()], "stab_");
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("predicted unstable"), "{}", stderr(&o));
    // Nothing ran: no daemon log, no samples; the prediction is kept for the lab to read.
    assert!(!out.join("plant-sim.log").exists() && !out.join("samples.csv").exists());
    let p: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("prediction.json")).unwrap())
            .unwrap();
    assert_eq!(p["stable"], false);
    assert!(
        p["least_stable"]["rate_per_s"].as_f64().unwrap() > 0.0,
        "{p}"
    );
}

#[test]
fn the_summary_carries_the_prediction_and_the_ambcs_verdict_at_its_end() {
    let s = summary(&rths(&["simulate", "--duration", "8", "--json"]));
    let p = &s["prediction"];
    assert_eq!(p["stable"], true, "{s}");
    let rho = p["spectral_radius"].as_f64().unwrap();
    assert!(rho < 1.0 && rho > 0.99, "{rho}");
    assert!(
        p["margins"]["stiffness_factor_above"].as_f64().unwrap() > 1.0,
        "{p}"
    );
    let end = &s["prediction_at_end"];
    assert_eq!(end["stable"], true, "{s}");
    // Frozen at where the adaptation took it, not at A_ini.
    assert_ne!(end["parameters"], p["parameters"], "{s}");
}

#[test]
fn the_prediction_agrees_with_the_simulation_on_a_stable_and_an_unstable_variant() {
    // Noise off, El Centro at 80 %: IFF on the paper's building completes; with stories 2-3 twice
    // as stiff the loop grows at the predicted rate until the envelope trips.
    for (stories, stable) in [(1.0, true), (2.0, false)] {
        let v = paper_variant(&root(), stories, 1.0, CompensatorKind::Iff).unwrap();
        let row = evaluate(&v).unwrap();
        assert_eq!(row.prediction.stable, stable, "{}", v.name);
        assert_eq!(row.completed, stable, "{}: {}", v.name, row.status);
        assert!(row.agrees(), "{}: {row:?}", v.name);
        if !stable {
            let (p, f) = (
                row.prediction.least_stable.rate_per_s,
                row.fitted_rate_per_s.unwrap(),
            );
            assert!(
                (f / p - 1.0).abs() < 0.1,
                "predicted {p} 1/s, fitted {f} 1/s"
            );
        }
    }
}
