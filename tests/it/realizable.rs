//! Commands a real rig can take: the rig-ready config runs every case realizable, the paper's reading
//! does not, and a record that does not start at rest is refused or tapered in.

use crate::common::{root, rths, stderr, summary};

fn run(config: &str, extra: &[&str]) -> serde_json::Value {
    let mut args = vec!["simulate", "--config", config, "--seed", "0", "--json"];
    args.extend_from_slice(extra);
    summary(&rths(&args))
}

fn f(s: &serde_json::Value, key: &str) -> f64 {
    s[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} missing in {s}"))
}

#[test]
fn lab_config_runs_every_case_realizable_and_quiet() {
    let cases: [(&str, &[&str]); 5] = [
        ("none", &["--compensator", "none"]),
        ("iff", &["--compensator", "iff"]),
        ("ambc", &["--compensator", "ambc"]),
        ("iff+", &["--compensator", "iff", "--force-tracking"]),
        ("ambc+", &["--compensator", "ambc", "--force-tracking"]),
    ];
    for (name, args) in cases {
        let s = run("configs/lab.toml", args);
        let r = &s["realizability"];
        assert_eq!(s["status"], "completed", "{name}: {s}");
        assert_eq!(r["realizable"], true, "{name}: {}", r["reason"]);
        assert_eq!(r["clipped_ticks"], 0, "{name}");
        // Smooth commands: no spikes far above the target, no chatter in the quiet tail.
        let (peak_c, peak_t) = (f(r, "peak_x_c_mm"), f(r, "peak_x_t_mm"));
        assert!(
            peak_c < 1.6 * peak_t,
            "{name}: x_c {peak_c} against x_t {peak_t}"
        );
        // The paper's reading has 1-6 mm of it (the test below).
        let chatter = f(r, "quiet_tail_chatter_rms_mm");
        assert!(chatter < 0.1, "{name}: chatter {chatter} mm");
        if name != "none" {
            assert!(f(&s, "j2_pct") < 1.5, "{name}: J2 {}", s["j2_pct"]);
            assert!(f(&s, "a2_pct") < 1.7, "{name}: A2 {}", s["a2_pct"]);
        }
        assert_eq!(s["record_reading"]["interpolation"], "cubic-spline");
    }
}

#[test]
fn in_the_quiet_tail_the_command_is_what_the_rigs_inverse_needs_to_track_the_ringing() {
    // El Centro's tail (t >= 35 s) is not at rest: the structure rings in its first mode, lightly
    // damped. A command that makes x_p follow x_t there must be x_t / G, so x_c - x_t is the rig's
    // |1/G - 1| at that mode times x_t's rms, whatever the compensator. Noise off, so that what is
    // left is that and nothing else.
    let path = root().join("configs/lab.toml");
    let config = rths_model::config::Config::load(&path).unwrap();
    let f1 = rths_model::structure::Structure::from_section(&config.structure)
        .natural_frequencies_hz()[0];
    let g = rths_model::rig::RigModel::from_config(&config).piston_response_at_hz(f1);
    let need = (g.inv() - 1.0).norm();
    for name in ["iff", "ambc"] {
        let s = run("configs/lab.toml", &["--compensator", name, "--no-noise"]);
        let r = &s["realizability"];
        let (activity, target) = (
            f(r, "quiet_tail_activity_rms_mm"),
            f(r, "quiet_tail_target_rms_mm"),
        );
        let floor = need * target;
        assert!(
            (activity / floor - 1.0).abs() < 0.15,
            "{name}: tail activity {activity} mm against |1/G - 1| = {need:.3} at {f1:.2} Hz times \
             x_t's {target} mm = {floor} mm"
        );
        // Tracking a ringing of this size takes more than 0.05 mm of command activity.
        assert!(floor > 0.05, "{name}: {floor}");
    }
}

#[test]
fn the_papers_reading_spikes_the_command_beyond_any_converter() {
    let s = run("configs/paper.toml", &["--compensator", "ambc"]);
    let r = &s["realizability"];
    assert_eq!(r["realizable"], false, "{r}");
    // The third difference of x_t on the linear record's kinks: tens of mm against a 3.4 mm target.
    assert!(f(r, "peak_x_c_mm") > 10.0 * f(r, "peak_x_t_mm"), "{r}");
    assert!(f(r, "clipped_ticks") > 100.0, "{r}");
    assert!(r["reason"].as_str().unwrap().contains("±3.8 mm"), "{r}");
    assert!(f(r, "quiet_tail_chatter_rms_mm") > 0.5, "{r}");
}

/// A config whose record starts at `first_m_s2` (then El Centro's own motion), with `edits`.
fn record_not_at_rest(dir: &std::path::Path, edits: &[(&str, &str)]) -> std::path::PathBuf {
    let el = std::fs::read_to_string(root().join("data/elcentro_1940_ns.csv")).unwrap();
    let mut text = String::from("time_s,accel_m_s2\n");
    for (i, line) in el.lines().skip(1).take(600).enumerate() {
        let (t, a) = line.split_once(',').unwrap();
        // 0.19 m/s² at the first sample (152 mm/s² at 80 %), fading out over the first half second.
        let offset = 0.19 * (1.0 - i as f64 / 25.0).max(0.0);
        text += &format!("{t},{}\n", a.parse::<f64>().unwrap() + offset);
    }
    let record = dir.join("cut.csv");
    std::fs::write(&record, text).unwrap();
    let mut cfg = std::fs::read_to_string(root().join("configs/paper.toml")).unwrap();
    cfg = cfg.replace("../data/elcentro_1940_ns.csv", record.to_str().unwrap());
    for (from, to) in edits {
        assert!(cfg.contains(from), "{from}");
        cfg = cfg.replacen(from, to, 1);
    }
    let path = dir.join("cut.toml");
    std::fs::write(&path, cfg).unwrap();
    path
}

#[test]
fn a_record_not_at_rest_is_refused_or_tapered_in_never_stepped() {
    let dir = tempfile::tempdir().unwrap();
    let refused = record_not_at_rest(dir.path(), &[]);
    let o = rths(&[
        "simulate",
        "--config",
        refused.to_str().unwrap(),
        "--compensator",
        "ambc",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.contains("not at rest") && e.contains("152.0000 mm/s²") && e.contains("taper_in_s"),
        "{e}"
    );
    let tapered = record_not_at_rest(dir.path(), &[("taper_in_s = 0.0 ", "taper_in_s = 1.0 ")]);
    let out = dir.path().join("run");
    let s = summary(&rths(&[
        "simulate",
        "--config",
        tapered.to_str().unwrap(),
        "--compensator",
        "ambc",
        "--no-noise", // so that the first commands show the step alone, not the noise's differences
        "--json",
        "--out",
        out.to_str().unwrap(),
    ]));
    assert_eq!(s["status"], "completed", "{s}");
    assert_eq!(s["record_reading"]["taper_in_s"], 1.0);
    // The first ticks move by nothing like the 430 mm step the untapered record gave.
    let text = std::fs::read_to_string(out.join("samples.csv")).unwrap();
    let first: Vec<f64> = text
        .lines()
        .skip(1)
        .take(50)
        .map(|l| l.split(',').nth(5).unwrap().parse().unwrap())
        .collect();
    assert!(first.iter().all(|x: &f64| x.abs() < 0.01), "{first:?}");
}
