//! The lab's own structure: story arrays of any length, matrix files, an interface DOF, and bad
//! models refused before anything runs (exit 2, one line naming the file or key, the entry and value).

use crate::common::{config, root, rths, stderr, summary};
use std::path::Path;

/// The paper config with its `[structure]` section replaced by `structure`.
fn with_structure(dir: &Path, structure: &str) -> String {
    let path = config(dir, true, |_| {});
    let text = std::fs::read_to_string(&path).unwrap();
    let (a, b) = (
        text.find("[structure]").unwrap(),
        text.find("[substructure]").unwrap(),
    );
    let text = format!("{}{structure}\n\n{}", &text[..a], &text[b..]);
    std::fs::write(&path, text).unwrap();
    path
}

/// The paper config's text with `edits` applied, written as `dir/test.toml`: for inputs a `Config`
/// cannot hold (an array of the wrong length).
fn config_text(dir: &Path, edits: &[(&str, &str)]) -> String {
    let mut text = std::fs::read_to_string(root().join("configs/paper.toml")).unwrap();
    text = text.replace("../data/", &format!("{}/data/", root().display()));
    for (from, to) in edits {
        assert!(text.contains(from), "{from:?} not in configs/paper.toml");
        text = text.replace(from, to);
    }
    let path = dir.join("test.toml");
    std::fs::write(&path, text).unwrap();
    path.to_str().unwrap().to_string()
}

fn write(dir: &Path, name: &str, text: &str) {
    std::fs::write(dir.join(name), text).unwrap();
}

/// `rths check-model` on a config: the exit code and stderr.
fn check(path: &str) -> (Option<i32>, String) {
    let o = rths(&["check-model", "--config", path]);
    (o.status.code(), stderr(&o))
}

fn refused(path: &str, needles: &[&str]) {
    let (code, err) = check(path);
    assert_eq!(code, Some(2), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
    for n in needles {
        assert!(err.contains(n), "{n:?} not in {err}");
    }
}

#[test]
fn every_array_is_checked_for_its_length_both_ways() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        (
            "log10_gamma = [4.311, 5.852, 2.373, -1.726]",
            "log10_gamma = [4.311, 5.852, 2.373, -1.726, 1.0]",
            "exactly 4",
        ),
        (
            "log10_gamma = [4.311, 5.852, 2.373, -1.726]",
            "log10_gamma = [4.311, 5.852, 2.373]",
            "exactly 4",
        ),
        (
            "model_denominator = [1.0, 436.7, 1.083e5, 4.875e6]",
            "model_denominator = [1.0, 436.7, 1.083e5, 4.875e6, 0.0]",
            "exactly 4",
        ),
        (
            "bounds = [0.5, 2.0]",
            "bounds = [0.5, 2.0, 3.0]",
            "exactly 2",
        ),
        ("projection = [0.7, 1.3]", "projection = [0.7]", "exactly 2"),
        (
            "damping_ratio = [0.0031, 0.0062, 0.0063]",
            "damping_ratio = [0.0031, 0.0062, 0.0063, 0.01]",
            "more ratios than the structure's 3 modes",
        ),
        (
            "stiffness_kn_per_mm = [10.79, 0.686, 0.684]",
            "stiffness_kn_per_mm = [10.79, 0.686, 0.684, 0.5]",
            "one per story",
        ),
        (
            "mass_kn_s2_per_mm = [98.3e-6, 98.3e-6, 98.3e-6]",
            "mass_kn_s2_per_mm = [98.3e-6]",
            "at least 2 stories",
        ),
    ];
    for (from, to, needle) in cases {
        let path = config_text(dir.path(), &[(from, to)]);
        refused(&path, &[needle]);
    }
    // Twenty masses with three stiffnesses: refused, not the 3-story building run silently.
    let masses = vec!["98.3e-6"; 20].join(", ");
    let path = config_text(
        dir.path(),
        &[(
            "mass_kn_s2_per_mm = [98.3e-6, 98.3e-6, 98.3e-6]",
            &format!("mass_kn_s2_per_mm = [{masses}]"),
        )],
    );
    refused(&path, &["structure.stiffness_kn_per_mm", "20"]);
}

#[test]
fn bad_models_are_refused_naming_file_entry_and_value() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write(d, "m.csv", "98.3e-6,0,0\n0,98.3e-6,0\n0,0,98.3e-6\n");
    write(
        d,
        "k.csv",
        "11.476,-0.686,0\n-0.686,1.37,-0.684\n0,-0.684,0.684\n",
    );
    let structure = |m: &str, k: &str, extra: &str| {
        format!(
            "[structure]\nmass_matrix_kn_s2_per_mm = \"{m}\"\nstiffness_matrix_kn_per_mm = \"{k}\"\ndamping_ratio = [0.0031, 0.0062, 0.0063]\n{extra}"
        )
    };
    let cfg = |name: &str, m: &str, k: &str, extra: &str| {
        let p = with_structure(d, &structure(m, k, extra));
        let named = d.join(name);
        std::fs::rename(&p, &named).unwrap();
        named.to_str().unwrap().to_string()
    };
    // The good one first: it runs.
    let (code, err) = check(&cfg("good.toml", "m.csv", "k.csv", ""));
    assert_eq!(code, Some(0), "{err}");
    write(d, "rect.csv", "1,0\n0,1\n0,0\n");
    refused(
        &cfg("a.toml", "rect.csv", "k.csv", ""),
        &["rect.csv", "3 x 2, not square"],
    );
    write(d, "k2.csv", "1,0\n0,1\n");
    refused(
        &cfg("b.toml", "m.csv", "k2.csv", ""),
        &["k2.csv", "2 x 2, the mass matrix is 3 x 3"],
    );
    write(
        d,
        "kasym.csv",
        "11.476,-0.686,0\n-0.7,1.37,-0.684\n0,-0.684,0.684\n",
    );
    refused(
        &cfg("c.toml", "m.csv", "kasym.csv", ""),
        &[
            "kasym.csv",
            "not symmetric",
            "(1, 2) = -0.686",
            "(2, 1) = -0.7",
        ],
    );
    write(d, "mneg.csv", "98.3e-6,0,0\n0,-98.3e-6,0\n0,0,98.3e-6\n");
    refused(
        &cfg("e.toml", "mneg.csv", "k.csv", ""),
        &["mneg.csv", "not positive definite", "DOF 2"],
    );
    // Free-free: every row sums to zero, a rigid-body (zero-frequency) mode.
    write(
        d,
        "kfree.csv",
        "0.686,-0.686,0\n-0.686,1.37,-0.684\n0,-0.684,0.684\n",
    );
    refused(
        &cfg("f.toml", "m.csv", "kfree.csv", ""),
        &["kfree.csv", "unrestrained"],
    );
    write(
        d,
        "knan.csv",
        "11.476,-0.686,0\n-0.686,nan,-0.684\n0,-0.684,0.684\n",
    );
    refused(
        &cfg("g.toml", "m.csv", "knan.csv", ""),
        &["knan.csv", "line 2", "not a finite number"],
    );
    refused(
        &cfg("h.toml", "m.csv", "k.csv", "interface_dof = 4"),
        &["structure.interface_dof", "4", "1 to 3"],
    );
    refused(
        &cfg("i.toml", "m.csv", "k.csv", "interface_dof = 0"),
        &["structure.interface_dof", "0"],
    );
    refused(&cfg("j.toml", "m.csv", "missing.csv", ""), &["missing.csv"]);
    write(
        d,
        "mcons.csv",
        "98.3e-6,1e-6,0\n1e-6,98.3e-6,0\n0,0,98.3e-6\n",
    );
    refused(
        &cfg("k.toml", "mcons.csv", "k.csv", ""),
        &["mcons.csv", "(1, 2)", "lumped"],
    );
    let text = structure("m.csv", "k.csv", "").replace(
        "damping_ratio = [0.0031, 0.0062, 0.0063]",
        "damping_ratio = [0.0031, 0.0062, 0.0063, 0.01]",
    );
    let p = with_structure(d, &text);
    refused(&p, &["structure.damping_ratio", "4 values", "3 modes"]);
}

/// The same 3-story building as story arrays and as matrix files (CSV and `.mtx`) gives the same run.
#[test]
fn story_arrays_and_matrix_files_give_the_same_run() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let k = format!("{}", 10.79 + 0.686);
    write(
        d,
        "m.mtx",
        "%%MatrixMarket matrix coordinate real symmetric\n3 3 3\n1 1 98.3e-6\n2 2 98.3e-6\n3 3 98.3e-6\n",
    );
    write(
        d,
        "k.csv",
        &format!(
            "{k}, -0.686, 0\n-0.686, {}, -0.684\n0, -0.684, 0.684\n",
            0.686 + 0.684
        ),
    );
    let arrays_path = d.join("arrays.toml");
    std::fs::rename(config(d, true, |_| {}), &arrays_path).unwrap();
    let arrays = arrays_path.to_str().unwrap().to_string();
    let files = with_structure(
        d,
        "[structure]\nmass_matrix_kn_s2_per_mm = \"m.mtx\"\nstiffness_matrix_kn_per_mm = \"k.csv\"\ndamping_ratio = [0.0031, 0.0062, 0.0063]\ninterface_dof = 1\n",
    );
    let files_path = d.join("files.toml");
    std::fs::rename(&files, &files_path).unwrap();
    for comp in ["iff", "ambc"] {
        let run = |p: &str| {
            summary(&rths(&[
                "simulate",
                "--config",
                p,
                "--compensator",
                comp,
                "--duration",
                "12",
                "--json",
            ]))
        };
        let (a, b) = (run(&arrays), run(files_path.to_str().unwrap()));
        for key in ["j2_pct", "a2_pct", "tau_d_ms", "j4_pct"] {
            let (x, y) = (a[key].as_f64().unwrap(), b[key].as_f64().unwrap());
            assert!((x - y).abs() <= 1e-9 * x.abs(), "{comp} {key}: {x} vs {y}");
        }
    }
}

/// `rths <args>` with a deadline: the exit code and stderr, or a failure if it is still running
/// (a FIFO read as a matrix once hung every reader).
fn within(args: &[&str], secs: u64) -> (Option<i32>, String, String) {
    use std::process::{Command, Stdio};
    let mut child = Command::new(env!("CARGO_BIN_EXE_rths"))
        .args(args)
        .current_dir(root())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(secs);
    while child.try_wait().unwrap().is_none() {
        if std::time::Instant::now() > deadline {
            child.kill().unwrap();
            let _ = child.wait();
            panic!("rths {args:?} still running after {secs} s");
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let o = child.wait_with_output().unwrap();
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        stderr(&o),
    )
}

/// Five stories edited into `[structure]`, story 1 heavier than the paper's specimen: the check
/// compares the rig's specimen with the interface story and refuses the difference unless intended.
#[test]
fn a_specimen_unlike_the_structure_is_refused_unless_the_config_says_it_is_intended() {
    let dir = tempfile::tempdir().unwrap();
    let five = (
        "mass_kn_s2_per_mm = [98.3e-6, 98.3e-6, 98.3e-6]\nstiffness_kn_per_mm = [10.79, 0.686, 0.684]",
        "mass_kn_s2_per_mm = [1.2e-4, 98.3e-6, 98.3e-6, 98.3e-6, 98.3e-6]\nstiffness_kn_per_mm = [10.79, 0.686, 0.684, 0.684, 0.684]",
    );
    let path = config_text(dir.path(), &[five]);
    let check_model = ["check-model", "--config", &path];
    let simulate = ["simulate", "--config", &path, "--duration", "1"];
    for args in [&check_model[..], &simulate[..]] {
        let cmd = args[0];
        let (code, _, err) = within(args, 120);
        assert_eq!(code, Some(2), "{cmd}: {err}");
        assert!(!err.contains("panicked"), "{err}");
        for needle in [
            "specimen.mass_kn_s2_per_mm",
            "9.83e-5 against 1.2e-4",
            "interface DOF 1",
            "18.1 %",
            "unlike_structure",
        ] {
            assert!(err.contains(needle), "{cmd}: {needle:?} not in {err}");
        }
    }
    // Intended: a warning on the console, and check-model says so.
    let intended = config_text(
        dir.path(),
        &[five, ("[specimen]", "[specimen]\nunlike_structure = true")],
    );
    let (code, out, err) = within(&["check-model", "--config", &intended], 120);
    assert_eq!(code, Some(0), "{err}");
    assert!(
        err.contains("the specimen differs") && err.contains("18.1 %"),
        "{err}"
    );
    assert!(out.contains("UNLIKE THE STRUCTURE, intended"), "{out}");
    // Matched: ok, and so is the paper's own.
    let matched = config_text(
        dir.path(),
        &[
            five,
            (
                "mass_kn_s2_per_mm = 98.3e-6\n",
                "mass_kn_s2_per_mm = 1.2e-4\n",
            ),
        ],
    );
    let (code, out, err) = within(&["check-model", "--config", &matched], 120);
    assert_eq!(code, Some(0), "{err}");
    assert!(out.contains("ok, within 5 %"), "{out}");
    assert!(!err.contains("the specimen differs"), "{err}");
    // The stiffness and damping against what the partition leaves to the physical part.
    let stiff = config_text(
        dir.path(),
        &[(
            "damping_kn_s_per_mm = 365.3e-6\nstiffness_kn_per_mm = 10.79",
            "damping_kn_s_per_mm = 365.3e-6\nstiffness_kn_per_mm = 12.0",
        )],
    );
    refused(
        &stiff,
        &[
            "specimen.stiffness_kn_per_mm",
            "substructure.specimen_stiffness_kn_per_mm",
            "11.2 %",
        ],
    );
    let damp = config_text(
        dir.path(),
        &[(
            "damping_kn_s_per_mm = 365.3e-6\nstiffness_kn_per_mm = 10.79",
            "damping_kn_s_per_mm = 500e-6\nstiffness_kn_per_mm = 10.79",
        )],
    );
    refused(&damp, &["specimen.damping_kn_s_per_mm", "36.9 %"]);
    // Within the tolerance: accepted as the same specimen.
    let near = config_text(
        dir.path(),
        &[(
            "damping_kn_s_per_mm = 365.3e-6\nstiffness_kn_per_mm = 10.79",
            "damping_kn_s_per_mm = 365.3e-6\nstiffness_kn_per_mm = 11.2",
        )],
    );
    assert_eq!(check(&near).0, Some(0));
}

/// Every shipped config loads: its specimen is its structure's (or says it is not).
#[test]
fn every_shipped_config_loads() {
    for entry in std::fs::read_dir(root().join("configs")).unwrap() {
        let p = entry.unwrap().path();
        if p.extension().is_some_and(|e| e == "toml")
            && let Err(e) = rths_model::config::Config::load(&p)
        {
            panic!("{}: {e}", p.display());
        }
    }
}

/// A matrix path that is a FIFO or a device, a header of 10,000 x 10,000 with no values, a model
/// beyond the DOF bound: refused at once, naming the file, with bounded memory.
#[test]
fn matrix_files_that_could_hang_or_exhaust_memory_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write(d, "m.csv", "98.3e-6,0,0\n0,98.3e-6,0\n0,0,98.3e-6\n");
    let fifo = d.join("k.mtx");
    let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
    // SAFETY: a valid NUL-terminated path; mkfifo touches no memory of ours.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
    write(
        d,
        "big.mtx",
        "%%MatrixMarket matrix array real general\n10000 10000\n",
    );
    write(
        d,
        "short.mtx",
        "%%MatrixMarket matrix array real general\n2000 2000\n1.0\n",
    );
    let cfg = |k: &str| {
        with_structure(
            d,
            &format!(
                "[structure]\nmass_matrix_kn_s2_per_mm = \"m.csv\"\nstiffness_matrix_kn_per_mm = \"{k}\"\ndamping_ratio = [0.0031]\n"
            ),
        )
    };
    // Each config is written as its case runs: they share one file name.
    let cases = [
        ("k.mtx", vec!["k.mtx", "not a regular file"]),
        ("/dev/zero", vec!["/dev/zero", "not a regular file"]),
        (
            "big.mtx",
            vec!["big.mtx", "size 10000 x 10000", "at most 2500 DOFs"],
        ),
        (
            "short.mtx",
            vec!["short.mtx", "announces 4000000 values, the file holds 1"],
        ),
    ];
    for (matrix, needles) in cases {
        let path = cfg(matrix);
        let (code, _, err) = within(&["check-model", "--config", &path], 30);
        assert_eq!(code, Some(2), "{err}");
        assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
        for n in needles {
            assert!(err.contains(n), "{n:?} not in {err}");
        }
    }
    // Story arrays beyond the bound too, before any matrix is made.
    let many = |v: &str| vec![v; 3000].join(", ");
    let path = config_text(
        d,
        &[(
            "mass_kn_s2_per_mm = [98.3e-6, 98.3e-6, 98.3e-6]\nstiffness_kn_per_mm = [10.79, 0.686, 0.684]",
            &format!(
                "mass_kn_s2_per_mm = [{}]\nstiffness_kn_per_mm = [{}]",
                many("98.3e-6"),
                many("0.686")
            ),
        )],
    );
    let (code, _, err) = within(&["check-model", "--config", &path], 30);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("structure.mass_kn_s2_per_mm")
            && err.contains("3000 values")
            && err.contains("at most 2500 DOFs"),
        "{err}"
    );
}

/// C is checked as M and K are (symmetric, positive semi-definite, named by entry), and an M in the
/// wrong units by 1e-300 is an input error, not a panic.
#[test]
fn a_damping_matrix_that_adds_energy_or_is_not_symmetric_and_a_vanishing_mass_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write(d, "m.csv", "98.3e-6,0,0\n0,98.3e-6,0\n0,0,98.3e-6\n");
    write(
        d,
        "k.csv",
        "11.476,-0.686,0\n-0.686,1.37,-0.684\n0,-0.684,0.684\n",
    );
    let with = |name: &str, m: &str, damping: &str| {
        let p = with_structure(
            d,
            &format!(
                "[structure]\nmass_matrix_kn_s2_per_mm = \"{m}\"\nstiffness_matrix_kn_per_mm = \"k.csv\"\n{damping}\n"
            ),
        );
        let named = d.join(name);
        std::fs::rename(&p, &named).unwrap();
        named.to_str().unwrap().to_string()
    };
    let c_file = |name: &str| format!("damping_matrix_kn_s_per_mm = \"{name}\"");
    // A damping matrix that damps, with an undamped DOF (a zero row): accepted.
    write(d, "c.csv", "4e-4,-1e-5,0\n-1e-5,2e-5,0\n0,0,0\n");
    let (code, err) = check(&with("good.toml", "m.csv", &c_file("c.csv")));
    assert_eq!(code, Some(0), "{err}");
    write(d, "cneg.csv", "-4e-4,0,0\n0,-2e-5,0\n0,0,-2e-5\n");
    refused(
        &with("neg.toml", "m.csv", &c_file("cneg.csv")),
        &[
            "cneg.csv",
            "not positive semi-definite",
            "DOF 1",
            "(1, 1) = -0.0004",
        ],
    );
    // Indefinite: each diagonal positive, the pair not.
    write(d, "cind.csv", "1e-5,1e-4,0\n1e-4,1e-5,0\n0,0,1e-5\n");
    refused(
        &with("ind.toml", "m.csv", &c_file("cind.csv")),
        &["cind.csv", "not positive semi-definite", "DOF 2"],
    );
    write(d, "casym.csv", "4e-4,-1e-5,0\n-2e-5,2e-5,0\n0,0,1e-5\n");
    refused(
        &with("asym.toml", "m.csv", &c_file("casym.csv")),
        &[
            "casym.csv",
            "C is not symmetric",
            "(1, 2) = -0.00001",
            "(2, 1) = -0.00002",
        ],
    );
    let ratio = "damping_ratio = [0.0031, 0.0062, 0.0063]";
    write(
        d,
        "mtiny.csv",
        "98.3e-306,0,0\n0,98.3e-306,0\n0,0,98.3e-306\n",
    );
    refused(
        &with("tiny.toml", "mtiny.csv", ratio),
        &["mtiny.csv", "M's largest entry is 9.83e-305", "units"],
    );
    write(d, "mlight.csv", "98.3e-6,0,0\n0,98.3e-6,0\n0,0,1e-300\n");
    refused(
        &with("light.toml", "mlight.csv", ratio),
        &["mlight.csv", "entry (3, 3) = 1e-300", "massless"],
    );
    let arrays = config_text(
        d,
        &[(
            "mass_kn_s2_per_mm = [98.3e-6, 98.3e-6, 98.3e-6]",
            "mass_kn_s2_per_mm = [98.3e-6, 98.3e-306, 98.3e-306]",
        )],
    );
    refused(&arrays, &["structure.mass_kn_s2_per_mm[1]", "9.83e-305"]);
}
