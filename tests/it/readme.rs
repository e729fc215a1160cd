//! README is the way in: the set-up and the two commands first, then how to run one's own test, then
//! the crates; the measurements are in docs/. Every link of README and docs/ leads somewhere, and the
//! numbers the docs quote from `rths check-model` are what it prints.

use crate::common::{root, rths, stderr};
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The markdown files of the project's documentation: README and docs/*.md.
fn markdown_files() -> Vec<PathBuf> {
    let mut files = vec![root().join("README.md")];
    for entry in std::fs::read_dir(root().join("docs")).unwrap() {
        let p = entry.unwrap().path();
        if p.extension().is_some_and(|e| e == "md") {
            files.push(p);
        }
    }
    files.sort();
    files
}

/// The lines of `text` outside fenced code blocks.
fn prose(text: &str) -> Vec<&str> {
    let mut fenced = false;
    let mut lines = Vec::new();
    for line in text.lines() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
            continue;
        }
        if !fenced {
            lines.push(line);
        }
    }
    lines
}

/// The `## ` (and deeper) headings of a markdown text, outside code blocks.
fn headings(text: &str) -> Vec<String> {
    prose(text)
        .into_iter()
        .filter(|l| l.starts_with('#'))
        .map(|l| l.trim_start_matches('#').trim().to_string())
        .collect()
}

/// The anchors GitHub gives the headings of a markdown text: lower case, punctuation dropped,
/// spaces as hyphens, a repeated one numbered.
fn anchors(text: &str) -> BTreeSet<String> {
    let mut seen = BTreeSet::new();
    for h in headings(text) {
        let base: String = h
            .to_lowercase()
            .chars()
            .filter(|c| c.is_alphanumeric() || *c == ' ' || *c == '-' || *c == '_')
            .map(|c| if c == ' ' { '-' } else { c })
            .collect();
        let mut slug = base.clone();
        let mut n = 1;
        while seen.contains(&slug) {
            slug = format!("{base}-{n}");
            n += 1;
        }
        seen.insert(slug);
    }
    seen
}

/// The targets of the inline links `[text](target)` of a markdown text, outside code blocks.
fn links(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    for line in prose(text) {
        let mut rest = line;
        while let Some(i) = rest.find("](") {
            let after = &rest[i + 2..];
            let Some(end) = after.find(')') else { break };
            out.push(after[..end].to_string());
            rest = &after[end..];
        }
    }
    out
}

#[test]
fn readme_starts_with_the_two_commands_then_ones_own_test_then_the_crates() {
    let text = read(&root().join("README.md"));
    let h = headings(&text);
    let sections: Vec<&str> = h.iter().skip(1).map(String::as_str).collect();
    assert_eq!(
        &sections[..3],
        ["Set-up and the two commands", "Run your own test", "Crates"],
        "{sections:?}"
    );
    // The two commands, exactly as the scripts are.
    let setup = &text[text.find("## Set-up").unwrap()..text.find("## Run your own").unwrap()];
    let commands: Vec<&str> = setup
        .lines()
        .filter(|l| l.starts_with("scripts/"))
        .collect();
    assert_eq!(commands, ["scripts/run.sh", "scripts/test.sh"], "{setup}");
    for script in ["scripts/run.sh", "scripts/test.sh"] {
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(root().join(script))
            .unwrap()
            .permissions()
            .mode();
        assert_ne!(mode & 0o111, 0, "{script} is not executable");
    }
    // The main job's config is the one README names, and the one to copy.
    let run_sh = read(&root().join("scripts/run.sh"));
    assert!(
        run_sh.contains("\nconfig=configs/lab.toml\n"),
        "run.sh's default moved"
    );
    let own = &text[text.find("## Run your own").unwrap()..text.find("## Crates").unwrap()];
    for words in [
        "configs/lab.toml",
        "`[structure]` and `[specimen]` together",
        "rths check-model --config",
        "rths predict --config",
        "scripts/run.sh configs/",
    ] {
        assert!(own.contains(words), "{words:?} missing from: {own}");
    }
    for krate in [
        "shared/model/",
        "shared/results/",
        "shared/runtime/",
        "shared/studies/",
        "plant-sim/",
        "numerical-substructure/",
        "controller/",
    ] {
        assert!(root().join(krate).join("Cargo.toml").exists(), "{krate}");
        assert!(
            text.contains(&format!("\n{krate} ")),
            "{krate} not in the crate list"
        );
    }
    // The measurement notes are in docs/, not in the way.
    let lines = text.lines().count();
    assert!(
        lines < 150,
        "README is {lines} lines: the notes belong in docs/"
    );
    assert!(read(&root().join("docs/measurements.md")).contains("### Faults and what they do"));
}

#[test]
fn every_link_of_readme_and_docs_leads_somewhere() {
    let mut broken = Vec::new();
    let mut checked = 0;
    for file in markdown_files() {
        let text = read(&file);
        let dir = file.parent().unwrap();
        for link in links(&text) {
            if link.starts_with("http://") || link.starts_with("https://") {
                continue;
            }
            let (path, anchor) = match link.split_once('#') {
                Some((p, a)) => (p, Some(a)),
                None => (link.as_str(), None),
            };
            let target = if path.is_empty() {
                file.clone()
            } else {
                dir.join(path)
            };
            checked += 1;
            if !target.exists() {
                broken.push(format!(
                    "{}: {link} (no {})",
                    file.display(),
                    target.display()
                ));
                continue;
            }
            if let Some(a) = anchor
                && target.extension().is_some_and(|e| e == "md")
                && !anchors(&read(&target)).contains(a)
            {
                broken.push(format!("{}: {link} (no heading #{a})", file.display()));
            }
        }
    }
    assert!(checked > 20, "only {checked} links found");
    assert!(broken.is_empty(), "broken links:\n{}", broken.join("\n"));
}

#[test]
fn the_anchors_are_githubs() {
    let a = anchors(
        "# x\n## The offline tool `rths`\n## samples.csv\n## Before arming: the loop's stability, predicted\n```sh\n# not a heading\n```\n## samples.csv\n",
    );
    for slug in [
        "the-offline-tool-rths",
        "samplescsv",
        "samplescsv-1",
        "before-arming-the-loops-stability-predicted",
    ] {
        assert!(a.contains(slug), "{slug}: {a:?}");
    }
    assert!(!a.contains("not-a-heading"), "{a:?}");
}

/// The numbers after `A_ini = [1` in `text`, up to the closing bracket, units dropped.
fn quoted_a_ini(text: &str) -> Vec<Vec<String>> {
    let mut out = Vec::new();
    let mut rest = text;
    while let Some(i) = rest.find("A_ini = [1") {
        let after = &rest[i + "A_ini = [".len()..];
        let end = after.find(']').unwrap();
        let values: Vec<String> = after[..end]
            .split(',')
            .map(|v| v.split_whitespace().next().unwrap_or_default().to_string())
            .collect();
        if values.len() == 4 {
            out.push(values);
        }
        rest = &after[end..];
    }
    out
}

#[test]
fn the_docs_quote_a_ini_as_check_model_prints_it() {
    let o = rths(&["check-model", "--config", "configs/paper.toml"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let printed = String::from_utf8_lossy(&o.stdout);
    let line = printed
        .lines()
        .find(|l| l.starts_with("A_ini = ["))
        .unwrap_or_else(|| panic!("no A_ini line: {printed}"));
    let got: Vec<String> = line["A_ini = [".len()..line.find(']').unwrap()]
        .split(',')
        .map(|v| v.trim().to_string())
        .collect();
    let mut quotes = 0;
    for file in markdown_files() {
        for q in quoted_a_ini(&read(&file)) {
            quotes += 1;
            // The leading 1 as written ("1" against "1.00000"), the rest digit for digit.
            assert_eq!(q[0].parse::<f64>().unwrap(), 1.0, "{}", file.display());
            assert_eq!(q[1..], got[1..], "{} against `{line}`", file.display());
        }
    }
    assert!(quotes >= 2, "A_ini is quoted in the docs ({quotes} found)");
}
