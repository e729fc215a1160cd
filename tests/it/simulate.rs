//! The offline virtual test on the paper's case, through the real `rths` binary.

use crate::common;
use crate::common::{paper, root, rows, rths, stderr, summary, write_config};

fn metric(s: &serde_json::Value, key: &str) -> f64 {
    s[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} missing in {s}"))
}

#[test]
fn paper_case_reproduces_the_papers_ranges() {
    let run = |c| {
        summary(&rths(&[
            "simulate",
            "--config",
            "configs/paper.toml",
            "--compensator",
            c,
            "--seed",
            "0",
            "--json",
        ]))
    };
    let (none, iff, ambc) = (run("none"), run("iff"), run("ambc"));
    for s in [&none, &iff, &ambc] {
        assert_eq!(s["status"], "completed");
        assert_eq!(s["ticks"], 168_674, "41.18 s at 4096 Hz");
        let snr = metric(s, "snr_db");
        assert!((38.0..46.0).contains(&snr), "SNR {snr} dB");
    }
    assert_eq!(none["compensator"], "none");
    let (j2, a2) = (metric(&none, "j2_pct"), metric(&none, "a2_pct"));
    assert!(
        (60.0..80.0).contains(&j2) && (60.0..80.0).contains(&a2),
        "none: J2 {j2}, A2 {a2}"
    );
    assert!(metric(&iff, "j2_pct") < 2.0, "IFF J2 {}", iff["j2_pct"]);
    assert!(metric(&ambc, "j2_pct") < 1.2, "AMBC J2 {}", ambc["j2_pct"]);
    // Compensation removes most of the uncompensated delay.
    assert!(
        metric(&none, "tau_d_ms") > 10.0
            && metric(&iff, "tau_d_ms").abs() < 1.0
            && metric(&ambc, "tau_d_ms").abs() < 1.0
    );
}

#[test]
fn same_seed_gives_identical_samples_and_another_seed_does_not() {
    let dir = tempfile::tempdir().unwrap();
    let out = |name: &str, seed: &str| {
        let d = dir.path().join(name);
        let o = rths(&[
            "simulate",
            "--duration",
            "6",
            "--seed",
            seed,
            "--out",
            d.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        std::fs::read(d.join("samples.csv")).unwrap()
    };
    let (a, b, c) = (out("a", "7"), out("b", "7"), out("c", "8"));
    assert_eq!(
        a, b,
        "same config and seed must give byte-identical samples"
    );
    assert_ne!(a, c);
}

#[test]
fn run_directory_holds_samples_summary_and_a_config_that_reproduces_the_run() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().join("run");
    let first = summary(&rths(&[
        "simulate",
        "--compensator",
        "iff",
        "--duration",
        "3",
        "--seed",
        "5",
        "--json",
        "--out",
        d.to_str().unwrap(),
    ]));
    let csv = std::fs::read_to_string(d.join("samples.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(header.len(), 22);
    assert_eq!(header[0], "time_s");
    assert_eq!(header[12], "x1_ref_mm");
    assert_eq!(header[14], "force_correction_mm");
    assert_eq!(
        header[15..],
        [
            "x2_mm",
            "x3_mm",
            "x2_ref_mm",
            "x3_ref_mm",
            "late",
            "f_r_kn",
            "z_mm"
        ]
    );
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len() as u64, first["ticks"].as_u64().unwrap());
    assert!(rows.iter().all(|r| r.split(',').count() == 22));
    assert!(
        rows.iter().all(|r| r.split(',').nth(19) == Some("0")),
        "offline, no command is ever late"
    );
    // A linear specimen has no hysteretic displacement, and its summary no energy or ductility.
    assert!(rows.iter().all(|r| r.ends_with(",NaN")));
    assert!(first["specimen_energy_kn_mm"].is_null() && first["peak_ductility"].is_null());
    let on_disk: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("summary.json")).unwrap()).unwrap();
    assert_eq!(on_disk["j2_pct"], first["j2_pct"]);
    assert_eq!(on_disk["seed"], 5);
    // The config written beside the results runs the same test without any override.
    let d2 = dir.path().join("again");
    let config = d.join("config.toml");
    let again = rths(&[
        "simulate",
        "--config",
        config.to_str().unwrap(),
        "--out",
        d2.to_str().unwrap(),
    ]);
    assert!(again.status.success(), "{}", stderr(&again));
    assert_eq!(
        std::fs::read(d2.join("samples.csv")).unwrap(),
        csv.as_bytes()
    );
}

#[test]
fn no_noise_switches_every_sensor_off() {
    let s = summary(&rths(&[
        "simulate",
        "--compensator",
        "none",
        "--duration",
        "8",
        "--no-noise",
        "--json",
    ]));
    assert_eq!(s["noise"], false);
    assert!(
        s["snr_db"].is_null(),
        "no noise: SNR is infinite, printed as null: {}",
        s["snr_db"]
    );
    // The console says what the JSON says: no number, rather than "inf dB".
    let o = rths(&[
        "simulate",
        "--compensator",
        "none",
        "--duration",
        "8",
        "--no-noise",
    ]);
    let printed = String::from_utf8(o.stdout).unwrap();
    assert!(printed.contains("SNR n/a"), "{printed}");
    assert!(!printed.contains("inf"), "{printed}");
}

#[test]
fn an_at2_record_and_a_scale_can_replace_the_configs() {
    let dir = tempfile::tempdir().unwrap();
    // El Centro's first 8 s as a PEER .AT2 (values in g), five per line.
    let csv = std::fs::read_to_string(root().join("data/elcentro_1940_ns.csv")).unwrap();
    let accel_g: Vec<f64> = csv
        .lines()
        .skip(1)
        .take(400)
        .map(|l| l.split(',').nth(1).unwrap().parse::<f64>().unwrap() / 9.80665)
        .collect();
    let mut at2 = format!(
        "PEER NGA STRONG MOTION DATABASE RECORD\nIMPERIAL VALLEY 05/19/40, EL CENTRO, 180\nACCELERATION TIME SERIES IN UNITS OF G\nNPTS=  {}, DT=   .0200 SEC\n",
        accel_g.len()
    );
    for chunk in accel_g.chunks(5) {
        at2 += &chunk
            .iter()
            .map(|a| format!("{a:.7E}"))
            .collect::<Vec<_>>()
            .join("  ");
        at2.push('\n');
    }
    let path = dir.path().join("elcentro.AT2");
    std::fs::write(&path, at2).unwrap();
    let from_at2 = summary(&rths(&[
        "simulate",
        "--record",
        path.to_str().unwrap(),
        "--scale",
        "0.8",
        "--no-noise",
        "--json",
    ]));
    let from_csv = summary(&rths(&[
        "simulate",
        "--duration",
        "7.98",
        "--scale",
        "0.8",
        "--no-noise",
        "--json",
    ]));
    assert_eq!(from_at2["ticks"], from_csv["ticks"]);
    let (a, c) = (metric(&from_at2, "j2_pct"), metric(&from_csv, "j2_pct"));
    assert!((a / c - 1.0).abs() < 1e-3, "AT2 {a} vs CSV {c}");
    let half = summary(&rths(&[
        "simulate",
        "--duration",
        "7.98",
        "--scale",
        "0.4",
        "--no-noise",
        "--json",
    ]));
    let ratio = metric(&half, "peak_f_t_kn") / metric(&from_csv, "peak_f_t_kn");
    assert!(
        (ratio - 0.5).abs() < 0.05,
        "half the PGA, about half the force: {ratio}"
    );
}

#[test]
fn check_model_prints_the_model_md_checks() {
    let o = rths(&["check-model", "--config", "configs/paper.toml"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8(o.stdout).unwrap();
    for needle in ["8.027", "21.28", "54.49", "A_ini", "IFF taps", "Eq 10"] {
        assert!(text.contains(needle), "missing {needle} in\n{text}");
    }
}

/// The paper's config with AMBC gains far above Γ*, and the safety checks on or off.
fn unstable_config(dir: &std::path::Path, safety: bool) -> String {
    let mut c = paper();
    c.compensator.ambc.log10_gamma = [9.0, 9.0, 9.0, 5.0];
    c.rig.envelope.enabled = safety;
    c.health.enabled = safety;
    let name = if safety { "safe.toml" } else { "unstable.toml" };
    write_config(dir, name, &c)
}

#[test]
fn a_diverging_test_stops_with_exit_3_and_keeps_its_samples() {
    let dir = tempfile::tempdir().unwrap();
    let config = unstable_config(dir.path(), false);
    let out = dir.path().join("run");
    let o = rths(&[
        "simulate",
        "--config",
        &config,
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
    assert!(stderr(&o).contains("diverged at tick"), "{}", stderr(&o));
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["status"], "diverged");
    let tick = s["diverged_at_tick"].as_u64().unwrap();
    assert_eq!(rows(&out), tick, "every tick before the divergence is kept");
}

#[test]
fn the_same_test_with_the_safety_checks_on_trips_early_with_exit_7() {
    let dir = tempfile::tempdir().unwrap();
    let config = unstable_config(dir.path(), true);
    let out = dir.path().join("run");
    let o = rths(&[
        "simulate",
        "--config",
        &config,
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(7), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(e.contains("AMBC parameter growth"), "{e}");
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["status"], "health-trip");
    let tick: u64 = s["trip"]
        .as_str()
        .unwrap()
        .rsplit(' ')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert_eq!(rows(&out), tick, "every tick before the trip is kept");
}

/// The paper's config with the spring in the rig 15 % softer than the controller believes.
fn soft_spring_config(dir: &std::path::Path) -> String {
    let mut c = paper();
    c.spring.kc_true_kn_per_mm = 0.85 * c.spring.kc_nominal_kn_per_mm;
    write_config(dir, "soft.toml", &c)
}

#[test]
fn force_tracking_holds_a_spring_15_percent_softer_where_the_papers_compensators_lose_the_force() {
    let dir = tempfile::tempdir().unwrap();
    let config = soft_spring_config(dir.path());
    let run = |c: &str, plus: bool| {
        let mut args = vec![
            "simulate",
            "--config",
            &config,
            "--compensator",
            c,
            "--json",
        ];
        if plus {
            args.push("--force-tracking");
        }
        let o = rths(&args);
        let s: serde_json::Value = serde_json::from_slice(&o.stdout).expect("a JSON summary");
        (o.status.code(), s)
    };
    // The paper's compensators divide by the nominal spring: the force is off by about 15 % (and the
    // AMBC diverges for some spring stiffnesses near this one).
    for c in ["iff", "ambc"] {
        let (_, s) = run(c, false);
        let lost = s["status"] == "diverged" || metric(&s, "a2_pct") > 10.0;
        assert!(lost, "{c}: {s}");
    }
    for c in ["iff", "ambc"] {
        let (code, s) = run(c, true);
        assert_eq!((code, &s["status"]), (Some(0), &"completed".into()), "{s}");
        let (a2, j4) = (metric(&s, "a2_pct"), metric(&s, "j4_pct"));
        assert!(
            a2 < 2.0 && j4 < 8.0,
            "{c} with force tracking: A2 {a2}, J4 {j4}"
        );
    }
}

#[test]
fn the_ideal_rig_leaves_only_the_coupling_error() {
    let s = summary(&rths(&[
        "simulate",
        "--rig",
        "ideal",
        "--no-noise",
        "--json",
    ]));
    assert_eq!(s["rig"], "ideal");
    let j4 = metric(&s, "j4_pct");
    assert!((4.0..4.9).contains(&j4), "MODEL.md §2 gives ≈ 4.4 %: {j4}");
    // The one-tick lead removes most of it, as it does for the perfect rig of the unit tests.
    let lead = summary(&rths(&[
        "simulate",
        "--rig",
        "ideal",
        "--no-noise",
        "--force-tracking",
        "--json",
    ]));
    assert!(metric(&lead, "j4_pct") < 0.7 * j4, "{lead}");
}

#[test]
fn a_record_in_g_read_as_m_s2_is_warned_about_and_the_applied_peak_is_printed() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(root().join("data/elcentro_1940_ns.csv")).unwrap();
    let mut in_g = String::new();
    let mut peak_g = 0.0f64;
    for line in text.lines() {
        let cols: Vec<&str> = line.split(',').collect();
        match cols[1].parse::<f64>() {
            Ok(a) => {
                let g = a * 1000.0 / 9806.65;
                peak_g = peak_g.max(g.abs());
                in_g.push_str(&format!("{},{g}\n", cols[0]));
            }
            Err(_) => in_g.push_str("time_s,accel_g\n"),
        }
    }
    // Read as m/s², a peak of `peak_g` g looks like peak_g m/s², about a tenth of itself in g.
    let as_m_s2 = peak_g * 1000.0 / 9806.65;
    let path = dir.path().join("elcentro_g.csv");
    std::fs::write(&path, in_g).unwrap();
    let out = dir.path().join("run");
    let run = |c: &rths_model::config::Config| {
        let cfg = write_config(dir.path(), "g.toml", c);
        let o = rths(&[
            "simulate",
            "--config",
            &cfg,
            "--out",
            out.to_str().unwrap(),
            "--replace",
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        (stderr(&o), String::from_utf8(o.stdout).unwrap())
    };
    let mut c = paper();
    c.ground_motion.record = path.clone();
    let (warned, printed) = run(&c);
    let said = format!("peaks at {as_m_s2:.4} g");
    assert!(
        warned.contains(&said) && warned.contains("csv_units"),
        "{said}: {warned}"
    );
    // 80 % of it applied: what the test really shook the structure with.
    let applied = format!("peak {:.4} g", 0.8 * as_m_s2);
    assert!(printed.contains(&applied), "{applied}: {printed}");
    // The warning is kept in the summary beside the results' own (the paper's commands are not
    // realizable), and `rths summary`, what run.sh prints, shows both and the verdict.
    let warnings = common::json(&out.join("summary.json"))["warnings"].clone();
    let listed: Vec<&str> = warnings
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|w| w.as_str())
        .collect();
    assert!(listed.iter().any(|w| w.contains(&said)), "{listed:?}");
    assert!(
        listed.iter().any(|w| w.contains("not realizable")),
        "{listed:?}"
    );
    let shown = String::from_utf8(rths(&["summary", out.to_str().unwrap()]).stdout).unwrap();
    assert!(
        shown.contains("WARNING: ") && shown.contains(&said),
        "{shown}"
    );
    assert!(shown.contains("realizable: NO"), "{shown}");
    c.ground_motion.csv_units = rths_model::config::AccelUnit::G;
    let (quiet, printed) = run(&c);
    assert!(!quiet.contains("peaks at"), "{quiet}");
    let applied = format!("peak {:.4} g", 0.8 * peak_g);
    assert!(printed.contains(&applied), "{applied}: {printed}");
    // The summary says it too, and `rths summary` shows it.
    let s = common::json(&out.join("summary.json"));
    let g = s["pga_applied_g"].as_f64().unwrap();
    // The peak over the ticks run: at most the record's, and near it (a 50 Hz record's peak sample
    // falls between two 4096 Hz ticks).
    assert!(g <= 0.8 * peak_g && g > 0.999 * 0.8 * peak_g, "{g}");
    let shown = String::from_utf8(rths(&["summary", out.to_str().unwrap()]).stdout).unwrap();
    assert!(shown.contains(&applied), "{shown}");
    assert!(!shown.contains("peaks at"), "{shown}");
}

/// Columns 15-18 of samples.csv (the numerical floors 2-3 and the reference's) and J4.
fn floors_of(dir: &std::path::Path, extra: &[&str]) -> ([Vec<f64>; 4], f64) {
    let s = summary(&rths(
        &[
            &[
                "simulate",
                "--duration",
                "10",
                "--json",
                "--out",
                dir.to_str().unwrap(),
            ],
            extra,
        ]
        .concat(),
    ));
    let (_, samples) = rths_results::samples::read_samples(&dir.join("samples.csv")).unwrap();
    let col =
        |f: fn(&rths_model::tick::virtual_test::Sample) -> f64| samples.iter().map(f).collect();
    (
        [
            col(|s| s.floors[0]),
            col(|s| s.floors[1]),
            col(|s| s.floors_ref[0]),
            col(|s| s.floors_ref[1]),
        ],
        metric(&s, "j4_pct"),
    )
}

#[test]
fn with_the_ideal_rig_the_numerical_floors_2_and_3_track_the_reference_structures() {
    use rths_model::evaluation::metrics::nrmse_pct;
    let dir = tempfile::tempdir().unwrap();
    let ([x2, x3, x2_ref, x3_ref], j4) =
        floors_of(&dir.path().join("ideal"), &["--rig", "ideal", "--no-noise"]);
    let peak = |x: &[f64]| x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(
        peak(&x2_ref) > 1.0 && peak(&x3_ref) > peak(&x2_ref),
        "the building sways"
    );
    // The ideal rig applies the target force exactly, one tick late (the coupling delay): floor 1
    // then errs by J4 (1.7 % over these 10 s), and floors 2-3, which floor 1 drives, by no more than
    // that order (1.7 % each).
    let (e2, e3) = (nrmse_pct(&x2, &x2_ref), nrmse_pct(&x3, &x3_ref));
    eprintln!("ideal rig: floor 2 {e2:.3} %, floor 3 {e3:.3} %, J4 {j4:.3} %");
    assert!(
        e2 < 2.0 * j4 && e3 < 2.0 * j4,
        "{e2} %, {e3} % against J4 {j4} %"
    );
    // The virtual rig tracks worse without compensation: the floors say so too.
    let ([y2, _, y2_ref, _], j4_none) = floors_of(
        &dir.path().join("none"),
        &["--compensator", "none", "--no-noise"],
    );
    let e2_none = nrmse_pct(&y2, &y2_ref);
    eprintln!("virtual rig, no compensation: floor 2 {e2_none:.3} %, J4 {j4_none:.3} %");
    assert!(e2_none > e2, "{e2_none} % against {e2} %");
}

#[test]
fn a_floor_that_is_the_interface_or_beyond_the_structure_is_nan() {
    let dir = tempfile::tempdir().unwrap();
    // The specimen at DOF 2: x2 is the specimen's (x_e), not the numerical substructure's.
    let mut c = paper();
    c.structure.interface_dof = 2;
    c.rig.envelope.enabled = false; // the paper's envelope suits its specimen at floor 1
    let cfg = write_config(dir.path(), "dof2.toml", &c);
    let ([x2, x3, x2_ref, x3_ref], _) = floors_of(
        &dir.path().join("dof2"),
        &["--config", &cfg, "--rig", "ideal"],
    );
    assert!(x2.iter().chain(&x2_ref).all(|v| v.is_nan()));
    assert!(x3.iter().chain(&x3_ref).all(|v| v.is_finite()));
    assert!(x3.iter().any(|&v| v != 0.0));
}

/// Every column of a samples.csv, each value's bits (the row's text parsed as Rust parses it).
fn csv_columns(path: &std::path::Path) -> Vec<Vec<u64>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let n = lines.next().unwrap().split(',').count();
    let mut cols = vec![Vec::new(); n];
    for line in lines {
        for (c, v) in cols.iter_mut().zip(line.split(',')) {
            c.push(v.parse::<f64>().unwrap().to_bits());
        }
    }
    cols
}

/// Every column of a samples.parquet read with the parquet crate's own row reader (not ours), the
/// column names, and each value's bits (the integer `late` as an f64, as the CSV has it).
fn parquet_columns(path: &std::path::Path) -> (Vec<String>, Vec<Vec<u64>>) {
    use parquet::file::reader::{FileReader, SerializedFileReader};
    use parquet::record::Field;
    let reader = SerializedFileReader::new(std::fs::File::open(path).unwrap()).unwrap();
    let names: Vec<String> = reader
        .metadata()
        .file_metadata()
        .schema_descr()
        .columns()
        .iter()
        .map(|c| c.name().to_string())
        .collect();
    let mut cols = vec![Vec::new(); names.len()];
    for row in reader.get_row_iter(None).unwrap() {
        let row = row.unwrap();
        for (c, (name, field)) in cols.iter_mut().zip(row.get_column_iter()) {
            c.push(match field {
                Field::Double(v) => v.to_bits(),
                Field::Int(v) => f64::from(*v).to_bits(),
                other => panic!("column {name}: {other:?}"),
            });
        }
    }
    (names, cols)
}

#[test]
fn a_parquet_samples_file_holds_the_csv_values_to_the_bit_and_the_same_summary() {
    let dir = tempfile::tempdir().unwrap();
    // 20 s: a whole row group of 65,536 rows and a short last one.
    let run = |name: &str, format: &str| {
        let d = dir.path().join(name);
        let o = rths(&[
            "simulate",
            "--duration",
            "20",
            "--compensator",
            "iff",
            "--format",
            format,
            "--out",
            d.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        d
    };
    let (csv, pq) = (run("csv", "csv"), run("parquet", "parquet"));
    assert!(!pq.join("samples.csv").exists());
    let want = csv_columns(&csv.join("samples.csv"));
    let (names, got) = parquet_columns(&pq.join("samples.parquet"));
    assert_eq!(
        names.join(","),
        rths_results::columns::SAMPLES_HEADER,
        "the CSV's columns, in order"
    );
    assert_eq!(want[0].len(), 81_921);
    for (c, name) in names.iter().enumerate() {
        assert!(got[c] == want[c], "column {name} differs");
    }
    // Smaller than the text, and read back by the tool's own reader into the same samples.
    let size = |p: &std::path::Path| std::fs::metadata(p).unwrap().len();
    assert!(size(&pq.join("samples.parquet")) * 2 < size(&csv.join("samples.csv")));
    let (t1, s1) = rths_results::samples::read_samples(&csv.join("samples.csv")).unwrap();
    let (t2, s2) = rths_results::samples::read_samples(&pq.join("samples.parquet")).unwrap();
    assert_eq!(t1, t2);
    assert!(s1.iter().zip(&s2).all(|(a, b)| a.x_p == b.x_p
        && a.a == b.a
        && a.late == b.late
        && a.floors[0].to_bits() == b.floors[0].to_bits()));
    let (a, b) = (
        common::json(&csv.join("summary.json")),
        common::json(&pq.join("summary.json")),
    );
    for key in ["j2_pct", "a2_pct", "tau_d_ms", "snr_db", "j4_pct", "ticks"] {
        assert_eq!(a[key], b[key], "{key}");
    }
    // The config as run says the format, so that the daemons and a rerun write the same.
    let cfg = std::fs::read_to_string(pq.join("config.toml")).unwrap();
    assert!(
        cfg.contains("[output]") && cfg.contains("format = \"parquet\""),
        "{cfg}"
    );
    assert!(
        !std::fs::read_to_string(csv.join("config.toml"))
            .unwrap()
            .contains("[output]")
    );
}

#[test]
fn a_reader_that_goes_away_ends_the_tool_quietly_and_a_full_stdout_is_an_error() {
    // `rths simulate | head -0`: the pipe's reader has gone before the summary is printed. The run
    // still ends with its own exit code (0 for a completed test, 3 for a diverged one).
    let dir = tempfile::tempdir().unwrap();
    let unstable = unstable_config(dir.path(), false);
    let cases: [(&[&str], i32); 2] = [
        (&["--config", "configs/paper.toml", "--duration", "1"], 0),
        (&["--config", &unstable], 3),
    ];
    for (args, code) in cases {
        let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_rths"))
            .arg("simulate")
            .args(args)
            .current_dir(root())
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        drop(child.stdout.take());
        let o = child.wait_with_output().unwrap();
        assert_eq!(o.status.code(), Some(code), "{args:?}: {}", stderr(&o));
        assert!(!stderr(&o).contains("panicked"), "{}", stderr(&o));
    }
    // A stdout that cannot take the summary (a full disk) is not a success.
    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .unwrap();
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_rths"))
        .args([
            "simulate",
            "--config",
            "configs/paper.toml",
            "--duration",
            "1",
        ])
        .current_dir(root())
        .stdout(full)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("writing to stdout"), "{}", stderr(&o));
}

#[test]
fn the_hysteretic_case_completes_with_each_compensator_and_reports_its_dissipation() {
    for compensator in ["none", "iff", "ambc"] {
        let s = summary(&rths(&[
            "simulate",
            "--config",
            "configs/hysteretic.toml",
            "--compensator",
            compensator,
            // Past the record's quiet start: the wall must move to yield.
            "--duration",
            "8",
            "--json",
        ]));
        assert_eq!(s["status"], "completed", "{compensator}: {s}");
        let energy = metric(&s, "specimen_energy_kn_mm");
        let reference = metric(&s, "specimen_energy_ref_kn_mm");
        // A loop is walked clockwise: the specimen takes energy out, in the test and the reference.
        assert!(energy > 0.0 && reference > 0.0, "{compensator}: {s}");
        assert!(metric(&s, "peak_ductility") > 0.0, "{compensator}: {s}");
    }
}
