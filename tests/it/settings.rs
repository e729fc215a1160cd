//! Every numeric setting of a config drawn from the whole range (±inf, NaN, ±1e300, 0, the integer
//! extremes and random values): the config is refused with a message, or it runs; never a panic,
//! never a hang. The settings are found by walking the paper config, so a new key is covered the
//! day it is added.

use crate::common;
use crate::common::{bench, bin_dir, root, stderr};
use proptest::prelude::*;
use rths_model::config::Config;
use rths_model::rig::VirtualRig;
use rths_model::tick::virtual_test::{ground_reader, run_each};
use std::path::Path;
use std::process::Command;
use std::sync::mpsc;
use std::time::Duration;
use toml::Value;

/// How long one case may take, config check and a short test together, before it counts as a hang.
const CASE_LIMIT: Duration = Duration::from_secs(60);

/// One step of the way to a setting: a table's key or an array's index.
#[derive(Debug, Clone)]
enum Step {
    Key(String),
    Index(usize),
}

/// The paper config as a TOML tree, its record path absolute and its test cut to 50 ms.
fn base() -> Value {
    let mut c = common::paper();
    c.test.duration_s = Some(0.05);
    toml::from_str(&c.to_toml()).unwrap()
}

/// Every numeric leaf under `v`, as the steps to it.
fn numeric_leaves(v: &Value, path: &mut Vec<Step>, out: &mut Vec<Vec<Step>>) {
    match v {
        Value::Integer(_) | Value::Float(_) => out.push(path.clone()),
        Value::Table(t) => {
            for (k, child) in t {
                path.push(Step::Key(k.clone()));
                numeric_leaves(child, path, out);
                path.pop();
            }
        }
        Value::Array(a) => {
            for (i, child) in a.iter().enumerate() {
                path.push(Step::Index(i));
                numeric_leaves(child, path, out);
                path.pop();
            }
        }
        _ => {}
    }
}

/// The setting's name as a config would spell it.
fn name(path: &[Step]) -> String {
    path.iter()
        .map(|s| match s {
            Step::Key(k) => format!(".{k}"),
            Step::Index(i) => format!("[{i}]"),
        })
        .collect::<String>()
        .trim_start_matches('.')
        .to_string()
}

/// `v` with the leaf at `path` replaced by `new`.
fn with(v: &Value, path: &[Step], new: Value) -> Value {
    let mut v = v.clone();
    let mut at = &mut v;
    for s in path {
        at = match s {
            Step::Key(k) => at.get_mut(k.as_str()).unwrap(),
            Step::Index(i) => at.get_mut(*i).unwrap(),
        };
    }
    *at = new;
    v
}

/// The values every setting is tried with.
fn extremes() -> Vec<Value> {
    let mut v: Vec<Value> = [
        f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
        1e300,
        -1e300,
        1e-300,
        0.0,
        -1.0,
        1e9,
    ]
    .into_iter()
    .map(Value::Float)
    .collect();
    v.extend(
        [i64::MAX, i64::MIN, 0, -1, 1 << 40]
            .into_iter()
            .map(Value::Integer),
    );
    v
}

/// What became of a config: refused (with the message), or run; `Err` is a panic or a hang.
fn outcome(text: String) -> Result<String, String> {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let result = std::panic::catch_unwind(|| -> String {
            let c = match Config::parse(Path::new("settings.toml"), &text) {
                Ok(c) => c,
                Err(e) => return format!("refused: {e}"),
            };
            // The durations the daemons wait for, as they take them from the config.
            let _ = (c.realtime.input_timeout(), c.realtime.start_timeout());
            let _ = (c.faults.sleep(), c.faults.stall());
            let _ = (c.rig.udp.timeout(), c.rig.udp.arm_timeout());
            let mut ground = match ground_reader(&c) {
                Ok(g) => g,
                Err(e) => return format!("refused: {e}"),
            };
            let ticks = ground.ticks();
            let (end, _) = run_each(
                &c,
                Box::new(VirtualRig::new(&c)),
                ticks,
                |k| ground.at(k),
                |_| true,
            );
            format!("ran {ticks} ticks: {end:?}")
        });
        let _ = tx.send(result.map_err(|p| {
            p.downcast_ref::<String>()
                .cloned()
                .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_default()
        }));
    });
    match rx.recv_timeout(CASE_LIMIT) {
        Ok(Ok(s)) => Ok(s),
        Ok(Err(panic)) => Err(format!("panicked: {panic}")),
        Err(_) => Err(format!("did not end within {CASE_LIMIT:?}")),
    }
}

#[test]
fn every_numeric_setting_at_every_extreme_is_refused_or_runs_and_never_panics_or_hangs() {
    let base = base();
    let mut leaves = Vec::new();
    numeric_leaves(&base, &mut Vec::new(), &mut leaves);
    assert!(leaves.len() > 50, "only {} settings found", leaves.len());
    let mut failures = Vec::new();
    for path in &leaves {
        for x in extremes() {
            let text = toml::to_string(&with(&base, path, x.clone())).unwrap();
            if let Err(e) = outcome(text) {
                failures.push(format!("{} = {x}: {e}", name(path)));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]
    #[test]
    fn any_value_of_any_setting_is_refused_or_runs(
        which in any::<prop::sample::Index>(),
        float in any::<f64>(),
        int in any::<i64>(),
        as_int in any::<bool>(),
    ) {
        let base = base();
        let mut leaves = Vec::new();
        numeric_leaves(&base, &mut Vec::new(), &mut leaves);
        let path = &leaves[which.index(leaves.len())];
        let x = if as_int { Value::Integer(int) } else { Value::Float(float) };
        let text = toml::to_string(&with(&base, path, x.clone())).unwrap();
        let o = outcome(text);
        prop_assert!(o.is_ok(), "{} = {x}: {}", name(path), o.unwrap_err());
    }
}

/// A config file holding `base` with one setting, the key path `steps` from a top-level section,
/// set to `x`; its path.
fn config_setting(dir: &Path, steps: &[&str], x: Value) -> String {
    let path: Vec<Step> = steps.iter().map(|k| Step::Key(k.to_string())).collect();
    let file = dir.join(format!("{}.toml", steps.join("-")));
    std::fs::write(&file, toml::to_string(&with(&base(), &path, x)).unwrap()).unwrap();
    file.to_str().unwrap().to_string()
}

#[test]
fn the_daemons_refuse_waits_a_lab_would_never_set_at_once_with_exit_2_naming_the_key() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    let cases: [(&[&str], Value); 7] = [
        (&["realtime", "input_timeout_s"], Value::Float(1e300)),
        (&["realtime", "start_timeout_s"], Value::Float(1e300)),
        (&["faults", "stall_s"], Value::Float(1e300)),
        (&["faults", "sleep_us"], Value::Integer(i64::MAX)),
        (&["rig", "udp", "timeout_ms"], Value::Float(1e300)),
        (&["rig", "udp", "arm_timeout_ms"], Value::Float(1e300)),
        (&["rig", "envelope", "ramp_s"], Value::Float(1e300)),
    ];
    for (steps, x) in cases {
        let cfg = config_setting(dir.path(), steps, x);
        for role in ["controller", "numerical-substructure", "plant-sim"] {
            let o = Command::new(bin_dir().join(format!("rths-{role}")))
                .args([
                    "--config",
                    &cfg,
                    "--pacing",
                    "free",
                    "--ipc-prefix",
                    "settings_",
                ])
                .args(["--out", dir.path().join("out").to_str().unwrap()])
                .output()
                .unwrap();
            let key = steps.last().unwrap();
            assert_eq!(
                o.status.code(),
                Some(2),
                "{role} with {key}: {}",
                stderr(&o)
            );
            assert!(stderr(&o).contains(key), "{role}: {}", stderr(&o));
        }
    }
}

/// `rths simulate` on the paper config with its record replaced by `record`.
fn simulate_with_record(dir: &Path, record: &Path) -> std::process::Output {
    let mut c = common::paper();
    c.ground_motion.record = record.to_path_buf();
    let cfg = common::write_config(dir, "record.toml", &c);
    let (tx, rx) = mpsc::channel();
    let child = Command::new(bin_dir().join("rths"))
        .args(["simulate", "--config", &cfg])
        .current_dir(root())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let pid = child.id();
    std::thread::spawn(move || {
        if rx.recv_timeout(CASE_LIMIT).is_err() {
            common::send_signal(pid, 9);
        }
    });
    let o = child.wait_with_output().unwrap();
    let _ = tx.send(());
    o
}

#[test]
fn a_record_must_be_a_regular_bounded_file_with_motion_in_it_and_is_quoted_briefly() {
    let dir = tempfile::tempdir().unwrap();
    let long_line = format!("0.0,0.0\n0.02,{}\n", "9".repeat(50_000) + "x");
    let at2_claim = "PEER\nrecord\nunits g\nNPTS= 4000000000000, DT= .0100 SEC\n0.1 0.2\n";
    let cases: Vec<(&str, Option<&str>, &str)> = vec![
        ("zero.csv", Some("0.0,0.0\n0.02,0.0\n0.04,0.0\n"), "zero"),
        ("span.csv", Some("0.0,0.0\n1e9,1.0\n"), "spans"),
        ("long.csv", Some(long_line.as_str()), "not a number"),
        ("claim.AT2", Some(at2_claim), "NPTS"),
        ("fifo.csv", None, "regular file"),
    ];
    for (file, text, expect) in cases {
        let path = dir.path().join(file);
        match text {
            Some(t) => std::fs::write(&path, t).unwrap(),
            None => {
                let ok = Command::new("mkfifo").arg(&path).status().unwrap();
                assert!(ok.success());
            }
        }
        let o = simulate_with_record(dir.path(), &path);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{file}: {err}");
        assert!(err.contains(expect), "{file}: {err}");
        assert!(
            err.len() < 1_000,
            "{file}: a message of {} bytes",
            err.len()
        );
    }
    let o = simulate_with_record(dir.path(), Path::new("/dev/zero"));
    assert_eq!(o.status.code(), Some(2), "/dev/zero: {}", stderr(&o));
    assert!(stderr(&o).contains("regular file"), "{}", stderr(&o));
}
