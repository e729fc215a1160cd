//! `rths stability-study`: the stability prediction against the simulation over the study's variants.

use crate::error::ToolError;
use rayon::prelude::*;
use rths_studies::stability_study::{Row, evaluate, table_md, variants};
use std::path::PathBuf;

/// The shipped configs the study runs beside its variants.
const SHIPPED: [&str; 9] = [
    "configs/paper.toml",
    "configs/lab.toml",
    "configs/shear20.toml",
    "configs/shear200.toml",
    "configs/shear2000.toml",
    "configs/benchmark-case1.toml",
    "configs/benchmark-case2.toml",
    "configs/benchmark-case3.toml",
    "configs/benchmark-case4.toml",
];

/// The options of `rths stability-study`.
#[derive(clap::Args)]
pub struct Args {
    /// The repository's root (where configs/ is).
    #[arg(long, default_value = ".")]
    root: PathBuf,
    /// Write table.md into this directory.
    #[arg(long, default_value = "runs/stability-study")]
    out: PathBuf,
    /// Leave the 2,000-DOF config out (its runs take minutes).
    #[arg(long)]
    quick: bool,
}

/// Runs every variant (in parallel), prints and writes the table.
pub fn run(a: &Args) -> Result<(), ToolError> {
    let shipped: Vec<&str> = SHIPPED
        .iter()
        .copied()
        .filter(|s| !(a.quick && s.contains("shear2000")))
        .collect();
    let all = variants(&a.root, &shipped)?;
    let total = all.len();
    let done = std::sync::atomic::AtomicUsize::new(0);
    let rows: Vec<Row> = all
        .par_iter()
        .map(|v| {
            let r = evaluate(v);
            let n = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            eprintln!("[{n}/{total}] {}", v.name);
            r
        })
        .collect::<Result<_, _>>()?;
    let md = table_md(&rows);
    std::fs::create_dir_all(&a.out)
        .map_err(ToolError::io(format!("create {}", a.out.display())))?;
    let path = a.out.join("table.md");
    std::fs::write(&path, &md).map_err(ToolError::io(format!("write {}", path.display())))?;
    out!("{md}");
    outln!("table: {}", path.display());
    Ok(())
}
