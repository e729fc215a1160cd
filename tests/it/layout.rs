//! The workspace's layout holds: no import circles between the modules of any library crate, the
//! model's modules used only in the order its `lib.rs` lists them, the model writing no files, and
//! the daemons linking no plotting, parallelism or progress crate.

use crate::common::root;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::Command;

/// Every `.rs` file under `dir`, recursively.
fn sources(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).unwrap() {
        let p = entry.unwrap().path();
        if p.is_dir() {
            out.extend(sources(&p));
        } else if p.extension().is_some_and(|e| e == "rs") {
            out.push(p);
        }
    }
    out.sort();
    out
}

/// A file's text without its unit tests: a test may use any module of its crate.
fn without_tests(text: &str) -> &str {
    let mut from = 0;
    while let Some(i) = text[from..].find("#[cfg(test)]") {
        let at = from + i;
        let rest = text[at + "#[cfg(test)]".len()..].trim_start();
        if rest.starts_with("mod ")
            || rest.starts_with("pub mod ")
            || rest.starts_with("pub(crate) mod ")
        {
            return &text[..at];
        }
        from = at + 1;
    }
    text
}

/// The top-level modules a text names as `crate::<module>`.
fn crate_paths(text: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    let bytes = text.as_bytes();
    let mut from = 0;
    while let Some(i) = text[from..].find("crate::") {
        let at = from + i;
        let word_before =
            at > 0 && (bytes[at - 1].is_ascii_alphanumeric() || bytes[at - 1] == b'_');
        let name: String = text[at + 7..]
            .chars()
            .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
            .collect();
        if !word_before && !name.is_empty() {
            out.insert(name);
        }
        from = at + 7;
    }
    out
}

/// Which top-level module uses which, in a library crate's `src`, with the files that do.
fn module_graph(src: &Path) -> BTreeMap<String, BTreeMap<String, BTreeSet<String>>> {
    let mut graph: BTreeMap<String, BTreeMap<String, BTreeSet<String>>> = BTreeMap::new();
    for file in sources(src) {
        let rel = file
            .strip_prefix(src)
            .unwrap()
            .to_string_lossy()
            .into_owned();
        let first = rel
            .split('/')
            .next()
            .unwrap()
            .trim_end_matches(".rs")
            .to_owned();
        if first == "lib" || first == "main" || first == "bin" {
            continue;
        }
        let text = std::fs::read_to_string(&file).unwrap();
        let node = graph.entry(first.clone()).or_default();
        for used in crate_paths(without_tests(&text)) {
            if used != first {
                node.entry(used).or_default().insert(rel.clone());
            }
        }
    }
    graph
}

/// A circle of modules in the graph, if there is one.
fn circle(graph: &BTreeMap<String, BTreeMap<String, BTreeSet<String>>>) -> Option<Vec<String>> {
    fn visit(
        n: &str,
        graph: &BTreeMap<String, BTreeMap<String, BTreeSet<String>>>,
        state: &mut BTreeMap<String, u8>,
        path: &mut Vec<String>,
    ) -> Option<Vec<String>> {
        state.insert(n.to_owned(), 1);
        path.push(n.to_owned());
        for m in graph.get(n).into_iter().flat_map(|d| d.keys()) {
            match state.get(m.as_str()) {
                Some(1) => {
                    let at = path.iter().position(|p| p == m).unwrap();
                    let mut c = path[at..].to_vec();
                    c.push(m.clone());
                    return Some(c);
                }
                Some(_) => {}
                None => {
                    if let Some(c) = visit(m, graph, state, path) {
                        return Some(c);
                    }
                }
            }
        }
        path.pop();
        state.insert(n.to_owned(), 2);
        None
    }
    let mut state = BTreeMap::new();
    for n in graph.keys() {
        if !state.contains_key(n.as_str())
            && let Some(c) = visit(n, graph, &mut state, &mut Vec::new())
        {
            return Some(c);
        }
    }
    None
}

#[test]
fn no_library_crate_has_an_import_circle_between_its_modules() {
    for krate in [
        "shared/model",
        "shared/results",
        "shared/runtime",
        "shared/studies",
    ] {
        let graph = module_graph(&root().join(krate).join("src"));
        assert!(graph.len() > 2, "{krate}: too few modules found");
        if let Some(c) = circle(&graph) {
            let how: Vec<String> = c
                .windows(2)
                .map(|w| format!("{} -> {} ({:?})", w[0], w[1], graph[&w[0]][&w[1]]))
                .collect();
            panic!("{krate}: import circle {}", how.join(", "));
        }
    }
}

#[test]
fn each_model_module_uses_only_those_its_lib_rs_lists_above_it() {
    let src = root().join("shared/model/src");
    let lib = std::fs::read_to_string(src.join("lib.rs")).unwrap();
    let order: Vec<String> = lib
        .lines()
        .filter_map(|l| l.strip_prefix("//! - [`"))
        .filter_map(|l| l.split('`').next())
        .map(str::to_owned)
        .collect();
    let graph = module_graph(&src);
    let listed: BTreeSet<&String> = order.iter().collect();
    let present: BTreeSet<&String> = graph.keys().collect();
    assert_eq!(
        listed, present,
        "lib.rs's reading order lists other modules than src holds"
    );
    for (i, m) in order.iter().enumerate() {
        for (used, files) in &graph[m] {
            let j = order.iter().position(|o| o == used);
            assert!(
                j.is_some_and(|j| j < i),
                "{m} uses {used} (in {files:?}), which lib.rs lists below it"
            );
        }
    }
}

#[test]
fn the_model_writes_no_files() {
    let src = root().join("shared/model/src");
    for file in sources(&src) {
        let text = std::fs::read_to_string(&file).unwrap();
        for writer in [
            "File::create",
            // Opening is allowed (a non-blocking read-only open needs OpenOptions); writing is not.
            ".write(true)",
            ".append(true)",
            ".create(true)",
            "fs::write",
            "create_dir",
            "remove_file",
            "rename(",
        ] {
            assert!(
                !without_tests(&text).contains(writer),
                "{} uses {writer}: results on disk belong to rths-results",
                file.display()
            );
        }
    }
}

/// The crates `package` links in a normal build, by name.
fn linked(package: &str) -> BTreeSet<String> {
    let out = Command::new(env!("CARGO"))
        .args([
            "tree",
            "--locked",
            "--offline",
            "-e",
            "normal",
            "--prefix",
            "none",
            "-p",
        ])
        .arg(package)
        .current_dir(root())
        .output()
        .expect("cargo tree runs");
    assert!(
        out.status.success(),
        "cargo tree -p {package}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| l.split_whitespace().next())
        .map(str::to_owned)
        .collect()
}

#[test]
fn the_daemons_link_no_plotting_parallelism_or_progress_crate_and_the_model_no_parquet() {
    for daemon in [
        "rths-controller",
        "rths-plant-sim",
        "rths-numerical-substructure",
    ] {
        let crates = linked(daemon);
        assert!(crates.contains("rths-runtime"), "{daemon}: {crates:?}");
        for banned in ["plotters", "rayon", "indicatif", "rths-studies"] {
            assert!(!crates.contains(banned), "{daemon} links {banned}");
        }
    }
    let model = linked("rths-model");
    assert!(model.contains("nalgebra"), "{model:?}");
    for banned in ["parquet", "arrow", "iceoryx2", "plotters"] {
        assert!(!model.contains(banned), "rths-model links {banned}");
    }
}
