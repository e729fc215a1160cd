//! The studies through the real `rths` binary.

use crate::common;
use crate::common::{bench, rths, stderr};

#[test]
fn montecarlo_is_the_same_whatever_the_number_of_jobs() {
    let dir = tempfile::tempdir().unwrap();
    let run = |jobs: &str| {
        let out = dir.path().join(format!("jobs{jobs}"));
        let o = rths(&[
            "montecarlo",
            "--n",
            "4",
            "--levels",
            "10,30",
            "--duration",
            "6",
            "--seed",
            "5",
            "--jobs",
            jobs,
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        // stderr is a pipe here, as in a log: the progress comes as plain lines, the last one whole.
        let log = stderr(&o);
        assert!(log.contains("progress: 0/24 runs"), "{log}");
        assert!(
            log.contains("progress: 24/24 runs") && log.contains("done"),
            "{log}"
        );
        assert!(!log.contains('\u{1b}'), "escape codes in a log: {log}");
        (
            std::fs::read_to_string(out.join("runs.csv")).unwrap(),
            String::from_utf8(o.stdout).unwrap(),
        )
    };
    let (one, table) = run("1");
    let (two, _) = run("2");
    assert_eq!(one, two, "runs.csv must not depend on --jobs");
    assert_eq!(
        one.lines().count(),
        1 + 4 * 2 * 3,
        "4 samples × 2 levels × 3 compensators"
    );
    for needle in [
        "| 10 % | none",
        "| 30 % | ambc",
        "ambc (paper)",
        "total-width reading",
    ] {
        assert!(table.contains(needle), "{needle:?} missing in\n{table}");
    }
    // Every compensator saw the same sample: the factor columns agree within a (level, sample).
    let rows: Vec<Vec<&str>> = one
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    for chunk in rows.chunks(3) {
        assert!(
            chunk
                .iter()
                .all(|r| r[3..13] == chunk[0][3..13] && r[1] == chunk[0][1]),
            "{chunk:?}"
        );
    }
}

#[test]
fn montecarlo_rejects_bad_arguments() {
    for args in [
        vec!["montecarlo", "--n", "0"],
        vec!["montecarlo", "--levels", "250"],
        vec!["montecarlo", "--half-width=-1"],
    ] {
        let o = rths(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
    }
}

#[test]
fn tune_resumed_from_a_checkpoint_ends_where_an_uninterrupted_run_ends() {
    let dir = tempfile::tempdir().unwrap();
    let tune = |out: &std::path::Path, generations: &str, resume: bool| {
        let mut args = vec![
            "tune",
            "--particles",
            "4",
            "--samples",
            "6",
            "--window",
            "5,6.5",
            "--seed",
            "3",
            "--generations",
            generations,
            "--out",
            out.to_str().unwrap(),
        ];
        if resume {
            args.push("--resume");
        }
        let o = rths(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        String::from_utf8(o.stdout).unwrap()
    };
    let straight = dir.path().join("straight");
    let printed = tune(&straight, "3", false);
    assert!(printed.contains("log10_gamma = ["), "{printed}");
    let split = dir.path().join("split");
    tune(&split, "2", false);
    tune(&split, "3", true);
    let read = |d: &std::path::Path, f: &str| std::fs::read_to_string(d.join(f)).unwrap();
    assert_eq!(read(&straight, "best.toml"), read(&split, "best.toml"));
    assert_eq!(read(&straight, "history.csv"), read(&split, "history.csv"));
    assert_eq!(read(&straight, "history.csv").lines().count(), 1 + 3);
    // A best.toml is a valid config fragment with the four gains.
    let best: toml::Value = toml::from_str(&read(&straight, "best.toml")).unwrap();
    assert_eq!(
        best["compensator"]["ambc"]["log10_gamma"]
            .as_array()
            .unwrap()
            .len(),
        4
    );
}

#[test]
fn plot_draws_every_figure_of_a_run_directory_and_rejects_a_missing_one() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let o = rths(&[
        "simulate",
        "--duration",
        "8",
        "--out",
        run.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = rths(&["plot", run.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let files: Vec<String> = String::from_utf8(o.stdout)
        .unwrap()
        .lines()
        .map(String::from)
        .collect();
    // Time histories, parameters, the command against its target, subspace: PNG and SVG each.
    assert_eq!(files.len(), 8, "{files:?}");
    assert!(
        files.iter().any(|f| f.ends_with("command.png")),
        "{files:?}"
    );
    for f in &files {
        let bytes = std::fs::read(f).unwrap();
        assert!(bytes.len() > 5_000, "{f} is nearly empty");
        if f.ends_with(".png") {
            assert_eq!(&bytes[1..4], b"PNG", "{f}");
        } else {
            assert!(String::from_utf8_lossy(&bytes).contains("<svg"), "{f}");
        }
    }
    // The paper's specimen is linear: no hysteresis loop.
    assert!(!run.join("figures/hysteresis.png").exists());
    // The subspace panel of the command says it is the command, not a measurement.
    let ssp = std::fs::read_to_string(run.join("figures/subspace.svg")).unwrap();
    assert!(
        ssp.contains("command x_c [mm]: command vs target"),
        "{ssp:.300}"
    );
    assert!(ssp.contains("force [kN]: measured vs target"));
    assert!(!ssp.contains("x_c [mm]: measured"));
    // In the time histories each target is drawn over its measurement: the force panel's red f_m
    // line comes before the black f_t line, the specimen's red x_e before the blue reference x1.
    let history = std::fs::read_to_string(run.join("figures/time-histories.svg")).unwrap();
    let lines = polylines(&history);
    let i = lines.iter().position(|c| c == "#D62728/1").unwrap();
    assert_eq!(lines[i + 1], "#000000/1", "f_m then f_t: {lines:?}");
    let i = lines.iter().position(|c| c == "#1F77B4/1").unwrap();
    assert_eq!(lines[i - 1], "#D62728/1", "x_e then x1: {lines:?}");
    let o = rths(&["plot", dir.path().join("nothing").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
}

#[test]
fn plot_draws_the_hysteresis_loop_of_a_hysteretic_specimen_with_the_reference_beside_it() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let config = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs/hysteretic.toml");
    // Past the record's quiet first 5 s, where the wall yields.
    let o = rths(&[
        "simulate",
        "--config",
        config,
        "--duration",
        "7",
        "--out",
        run.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = rths(&["plot", run.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let files = String::from_utf8(o.stdout).unwrap();
    assert_eq!(files.lines().count(), 10, "{files}");
    assert!(files.contains("hysteresis.png") && files.contains("hysteresis.svg"));
    let png = std::fs::read(run.join("figures/hysteresis.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    let svg = std::fs::read_to_string(run.join("figures/hysteresis.svg")).unwrap();
    assert!(svg.contains("hybrid: f_r against x_e"), "{svg:.300}");
    // The reference's f_r is not in the samples: the legend says what is drawn instead.
    assert!(svg.contains("reference: the law along its x1 (its f_r is not recorded)"));
    let lines = polylines(&svg);
    assert!(lines.contains(&"#D62728/1".to_string()) && lines.contains(&"#1F77B4/1".to_string()));
}

/// The colour and width of each polyline of an SVG, in drawing order ("#D62728/1": the data lines
/// and axes are 1 pixel wide, the legends' lines 2).
fn polylines(svg: &str) -> Vec<String> {
    svg.split("<polyline ")
        .skip(1)
        .filter_map(|p| {
            let colour = p.split("stroke=\"").nth(1)?.get(..7)?;
            let width = p.split("stroke-width=\"").nth(1)?.split('"').next()?;
            Some(format!("{colour}/{width}"))
        })
        .collect()
}

#[test]
fn a_whole_runs_svgs_stay_small_and_its_time_histories_name_the_case_and_its_j2() {
    let dir = tempfile::tempdir().unwrap();
    // The whole record (168 674 ticks): drawn point by point its time histories were 13 MB of SVG.
    // AMBC for the command's spikes, none for the widest subspace loops.
    for case in ["ambc", "none"] {
        let run = dir.path().join(case);
        let o = rths(&[
            "simulate",
            "--compensator",
            case,
            "--out",
            run.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let o = rths(&["plot", run.to_str().unwrap()]);
        assert!(o.status.success(), "{}", stderr(&o));
        let files = String::from_utf8(o.stdout).unwrap();
        let svgs: Vec<&str> = files.lines().filter(|f| f.ends_with(".svg")).collect();
        assert_eq!(svgs.len(), 4, "{files}");
        for f in &svgs {
            let bytes = std::fs::metadata(f).unwrap().len();
            assert!(bytes < 1_500_000, "{f} is {bytes} bytes");
        }
        let j2 = common::json(&run.join("summary.json"))["j2_pct"]
            .as_f64()
            .unwrap();
        let history = std::fs::read_to_string(run.join("figures/time-histories.svg")).unwrap();
        assert!(
            history.contains(&format!("{case} (paper): J2 {j2:.3} %")),
            "{case}: no title with the case and J2 {j2}"
        );
        assert!(history.contains("Command x_c and target x_t"), "{case}");
    }
    // The AMBC's command spikes past the target: its zoom says where its axis is cut.
    let history =
        std::fs::read_to_string(dir.path().join("ambc/figures/time-histories.svg")).unwrap();
    assert!(history.contains("axis cut at"));
}

#[test]
fn identify_fits_a_three_pole_model_that_the_iff_can_use() {
    let dir = tempfile::tempdir().unwrap();
    let o = rths(&[
        "identify",
        "--duration",
        "30",
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(dir.path().join("identified.toml")).unwrap();
    let fit: f64 = text
        .split("fit ")
        .nth(1)
        .unwrap()
        .split(' ')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!(fit > 98.0, "fit {fit} %");
    // The written section is a valid [compensator.iff] of a config.
    let v: toml::Value = toml::from_str(&text).unwrap();
    let den = v["compensator"]["iff"]["model_denominator"]
        .as_array()
        .unwrap();
    assert_eq!(den.len(), 4);
    assert!(
        den.iter().all(|d| d.as_float().unwrap() > 0.0),
        "a stable model: {den:?}"
    );
}

#[test]
fn neighbourhood_maps_every_pair_of_gains() {
    let dir = tempfile::tempdir().unwrap();
    let o = rths(&[
        "neighbourhood",
        "--samples",
        "2",
        "--grid",
        "3",
        "--window",
        "5,6",
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = std::fs::read_to_string(dir.path().join("maps.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 6 * 9, "6 pairs × 3 × 3 points");
    assert!(
        csv.lines()
            .skip(1)
            .all(|l| l.split(',').nth(4).unwrap().parse::<f64>().unwrap() >= 0.0)
    );
    assert!(
        dir.path().join("neighbourhood.png").is_file()
            && dir.path().join("neighbourhood.svg").is_file()
    );
}

#[test]
fn reproduce_paper_writes_a_report_beside_the_papers_numbers() {
    let dir = tempfile::tempdir().unwrap();
    let o = rths(&[
        "reproduce",
        "paper",
        "--n",
        "2",
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let report = std::fs::read_to_string(dir.path().join("report.md")).unwrap();
    for needle in [
        "Against the paper at 30 %",
        "| ambc | j2_pct | 0.75 |",
        "| iff | a2_pct | 6.99 |",
        "r2-boxplot.png",
        "Beyond the paper at 30 %",
        "| ambc+ |",
        "| iff+ |",
    ] {
        assert!(report.contains(needle), "{needle:?} missing in\n{report}");
    }
    assert!(
        dir.path().join("bode.png").is_file()
            && dir.path().join("montecarlo/r2-boxplot.svg").is_file()
            && dir.path().join("montecarlo/criteria-boxplot.png").is_file()
    );
}

#[test]
fn montecarlo_names_an_unknown_case() {
    let o = rths(&["montecarlo", "--n", "1", "--compensators", "iff,ambc++"]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(e.contains("ambc++") && e.contains("ambc+"), "{e}");
}

#[test]
fn identify_output_error_writes_the_better_fit_and_says_which() {
    let dir = tempfile::tempdir().unwrap();
    let o = rths(&[
        "identify",
        "--duration",
        "10",
        "--output-error",
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let console = String::from_utf8(o.stdout).unwrap();
    let text = std::fs::read_to_string(dir.path().join("identified.toml")).unwrap();
    let number = |t: &str, after: &str| -> f64 {
        let tail = t.split(after).nth(1).unwrap();
        tail.split(' ').next().unwrap().parse().unwrap()
    };
    let written = number(&text, "; fit ");
    let other = number(&text, "the frequency-domain fit: ");
    // On the paper's rig the refinement fits better (99.977 % against 99.206 % over 60 s).
    assert!(written > other, "{text}");
    assert!(
        text.contains("# The model: the output-error refinement"),
        "{text}"
    );
    assert!(console.starts_with(&text), "{console}");
    assert!(
        console.contains("# identified.toml: the output-error refinement"),
        "{console}"
    );
    assert!(
        console.contains("# Not written, the frequency-domain fit"),
        "{console}"
    );
    // Each option's help line is its own.
    let o = rths(&["identify", "--help"]);
    let help = String::from_utf8(o.stdout).unwrap();
    let line = |flag: &str| help.lines().find(|l| l.contains(flag)).unwrap().to_string();
    assert!(line("--output-error").contains("Also refine"), "{help}");
    assert!(
        !line("--output-error").contains("Output directory"),
        "{help}"
    );
    assert!(
        line("--out <OUT>").contains("Output directory for identified.toml"),
        "{help}"
    );
}

#[test]
fn identify_reports_the_specimens_tangent_stiffness_soft_at_large_amplitude_only_when_it_yields() {
    let dir = tempfile::tempdir().unwrap();
    let tangent = |config: &str| -> (f64, f64) {
        let path = format!("{}/../../configs/{config}", env!("CARGO_MANIFEST_DIR"));
        // 3 mm of command: the hysteretic wall well past its 0.08 mm yield behind the spring.
        let o = rths(&[
            "identify",
            "--config",
            &path,
            "--duration",
            "20",
            "--amplitude",
            "3",
            "--out",
            dir.path().join(config).to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let console = String::from_utf8(o.stdout).unwrap();
        let line = console
            .lines()
            .find(|l| l.starts_with("# Specimen tangent stiffness"))
            .unwrap()
            .to_string();
        let before = |tail: &str| -> f64 {
            let head = line.split(tail).next().unwrap();
            head.rsplit(' ').next().unwrap().parse().unwrap()
        };
        (
            before(" kN/mm at small amplitude"),
            before(" kN/mm at large"),
        )
    };
    let k_e = 10.79;
    // The paper's linear wall: k_e at every amplitude.
    let (small, large) = tangent("paper.toml");
    assert!((small - k_e).abs() < 0.02 * k_e, "{small}");
    assert!((large - k_e).abs() < 0.02 * k_e, "{large}");
    // The yielding wall (α = 0.1): far below k_e at large amplitude, softer there than at small.
    let (small, large) = tangent("hysteretic.toml");
    assert!(large < 0.25 * k_e, "{large}");
    assert!(large > 0.05 * k_e, "{large}");
    assert!(small > 1.5 * large, "{small} {large}");
}

#[test]
fn identify_drives_the_rig_the_config_names_and_finds_the_same_model_through_udp() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    let port = common::free_udp_port();
    let mut c = common::paper();
    c.rig.udp.target = format!("127.0.0.1:{port}");
    let cfg = common::write_config(dir.path(), "udp.toml", &c);
    // The stand-in for a lab's actuator: the same config's virtual rig, served over loopback.
    let mut server = std::process::Command::new(env!("CARGO_BIN_EXE_rths"))
        .args(["rig-server", "--config", &cfg, "--once"])
        .args(["--listen", &format!("127.0.0.1:{port}")])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let identified = |rig: &str| {
        let out = dir.path().join(rig);
        let o = rths(&[
            "identify",
            "--config",
            &cfg,
            "--rig",
            rig,
            "--duration",
            "10",
            "--out",
            out.to_str().unwrap(),
        ]);
        (o, out.join("identified.toml"))
    };
    let (o, over_udp) = identified("udp");
    if !o.status.success() {
        let _ = server.kill(); // it would wait for a disarm that never comes
    }
    assert!(o.status.success(), "--rig udp: {}", stderr(&o));
    let over_udp = std::fs::read_to_string(over_udp).unwrap();
    let served = server.wait_with_output().unwrap();
    assert!(served.status.success(), "{}", stderr(&served));
    // The same rig in process and behind the socket: the same chirp response, the same model.
    let (o, in_process) = identified("virtual");
    assert!(o.status.success(), "--rig virtual: {}", stderr(&o));
    assert_eq!(over_udp, std::fs::read_to_string(in_process).unwrap());
}

#[test]
fn benchmark_writes_the_j1_to_j9_table_of_every_case_compensator_and_plant() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("bench");
    let o = rths(&[
        "benchmark",
        "--cases",
        "1,4",
        "--n",
        "2",
        "--compensators",
        "iff,ambc",
        "--duration",
        "7",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    // Uncompensated, case 1's loop grows (its 3.5 Hz mode at 0.5 1/s; the test trips at 12.8 s):
    // refused before it runs.
    let refused = rths(&[
        "benchmark",
        "--cases",
        "1",
        "--compensators",
        "none",
        "--n",
        "0",
    ]);
    assert_eq!(refused.status.code(), Some(2), "{}", stderr(&refused));
    assert!(
        stderr(&refused).contains("predicted unstable"),
        "{}",
        stderr(&refused)
    );
    let md = std::fs::read_to_string(out.join("table.md")).unwrap();
    assert!(md.contains("### Case 1, elcentro_1940_ns") && md.contains("### Case 4"));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("table.json")).unwrap()).unwrap();
    let table = json["table"].as_array().unwrap();
    assert_eq!(table.len(), 4); // 2 cases x 2 compensators
    for row in table {
        assert_eq!(row["runs"], 2);
        assert_eq!(row["nominal"].as_array().unwrap().len(), 9);
    }
    // One line per run (2 cases x 2 compensators x 3 plants) and a header.
    let csv = std::fs::read_to_string(out.join("runs.csv")).unwrap();
    assert_eq!(csv.lines().count(), 13);
    assert!(json["runs"][0]["reason"].as_str().unwrap().contains("kN"));
}

#[test]
fn benchmark_refuses_a_case_it_does_not_have_and_a_force_based_config_dir() {
    let o = rths(&["benchmark", "--cases", "5"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains('5'));
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("benchmark-case1.toml"),
        std::fs::read_to_string(common::root().join("configs/paper.toml"))
            .unwrap()
            .replace("../data/", &format!("{}/data/", common::root().display())),
    )
    .unwrap();
    let o = rths(&[
        "benchmark",
        "--cases",
        "1",
        "--configs",
        dir.path().to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("displacement"), "{}", stderr(&o));
}
