//! The cubic compliance spring (configs/nonlinear-spring.toml): every compensator and the
//! force-tracking variants complete against it, and a zero cubic term changes no sample.

use crate::common::{root, rths, stderr, summary, write_config};
use rths_model::config::Config;
use std::path::Path;

/// The first seconds only: the record's strong motion (|x_p| up to 3.4 mm) is in its first 8 s.
const SECONDS: &str = "8";

/// `rths simulate` on `config` with `extra` switches, its samples written to `out`; the summary.
fn simulate(config: &str, extra: &[&str], out: &Path) -> serde_json::Value {
    let out_s = out.to_str().unwrap();
    let mut args = vec![
        "simulate",
        "--config",
        config,
        "--duration",
        SECONDS,
        "--out",
        out_s,
        "--json",
    ];
    args.extend_from_slice(extra);
    let o = rths(&args);
    assert!(o.status.success(), "{args:?}: {}", stderr(&o));
    summary(&o)
}

fn metric(s: &serde_json::Value, key: &str) -> f64 {
    s[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} missing in {s}"))
}

fn samples(out: &Path) -> Vec<u8> {
    std::fs::read(out.join("samples.csv")).unwrap()
}

#[test]
fn a_zero_cubic_term_gives_the_linear_springs_samples_byte_for_byte() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(root().join("configs/paper.toml")).unwrap();
    let zero = text
        .replace(
            "kc_true_kn_per_mm = 0.5397\n",
            "kc_true_kn_per_mm = 0.5397\nkc3_nominal_kn_per_mm3 = 0.0\nkc3_true_kn_per_mm3 = 0.0\n",
        )
        .replace("../data/", &format!("{}/data/", root().display()));
    assert_ne!(zero, text, "the [spring] lines of paper.toml moved");
    let zero_path = dir.path().join("zero.toml");
    std::fs::write(&zero_path, zero).unwrap();
    let zero_path = zero_path.to_str().unwrap();
    for (name, extra) in [
        ("iff", &["--compensator", "iff"][..]),
        ("ambc+", &["--compensator", "ambc", "--force-tracking"][..]),
    ] {
        let (a, b, c) = (
            dir.path().join(format!("{name}-paper")),
            dir.path().join(format!("{name}-zero")),
            dir.path().join(format!("{name}-cubic")),
        );
        simulate("configs/paper.toml", extra, &a);
        simulate(zero_path, extra, &b);
        simulate("configs/nonlinear-spring.toml", extra, &c);
        assert!(
            samples(&a) == samples(&b),
            "{name}: kc3 = 0 changed the samples"
        );
        // And the comparison can fail: the cubic spring's samples are not the linear one's.
        assert!(
            samples(&a) != samples(&c),
            "{name}: the cubic term changed nothing"
        );
    }
}

#[test]
fn none_iff_ambc_and_force_tracking_complete_against_the_cubic_spring() {
    let dir = tempfile::tempdir().unwrap();
    let config = "configs/nonlinear-spring.toml";
    // The outer force loop on top of force tracking, a setting of its own.
    let mut c = Config::load(&root().join(config)).unwrap();
    assert!(c.spring.kc3_true_kn_per_mm3 > 0.0 && c.spring.kc3_nominal_kn_per_mm3 > 0.0);
    c.compensator.force_loop.enabled = true;
    let with_loop = write_config(dir.path(), "loop.toml", &c);
    let mut j2 = std::collections::BTreeMap::new();
    for kind in ["none", "iff", "ambc"] {
        for (variant, file, extra) in [
            ("", config, &[][..]),
            ("+", config, &["--force-tracking"][..]),
            ("+loop", with_loop.as_str(), &["--force-tracking"][..]),
        ] {
            let name = format!("{kind}{variant}");
            let mut args = vec!["--compensator", kind];
            args.extend_from_slice(extra);
            let s = simulate(file, &args, &dir.path().join(&name));
            assert_eq!(s["status"], "completed", "{name}: {s}");
            assert_eq!(s["ticks"], 8 * 4096 + 1, "{name}: 8 s and tick 0");
            let (e, a2) = (metric(&s, "j2_pct"), metric(&s, "a2_pct"));
            assert!(e.is_finite() && a2.is_finite(), "{name}: J2 {e}, A2 {a2}");
            j2.insert(name, e);
        }
    }
    // Compensation still removes most of the error against the stiffening spring.
    for name in ["iff", "ambc", "iff+", "ambc+", "iff+loop", "ambc+loop"] {
        assert!(j2[name] < 0.2 * j2["none"], "{name}: {j2:?}");
    }
}
