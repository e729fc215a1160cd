//! The report of `rths reproduce paper`: the Monte Carlo table set against the paper's Table 4,
//! and the force-tracking cases against the targets beyond the paper.

use crate::montecarlo::{Stat, TableRow};

/// The report (Markdown) from the Monte Carlo study's `table.md` text and its table.
pub fn report(table_md: &str, table: &[TableRow]) -> String {
    let mut report = String::from("# The paper's Table 4 and Fig 10, reproduced\n\n");
    report += "Command: `rths reproduce paper` (seed 0, 100 Latin hypercube samples per level, El Centro 1940 NS).\n\n";
    report += table_md;
    report += "\n## Against the paper at 30 %\n\n| case | criterion | paper | ours (mean) | ours (median) | off by (mean) |\n|---|---|---|---|---|---|\n";
    let mut far = Vec::new();
    for row in table.iter().filter(|r| r.level_pct == 30.0) {
        let case = row.compensator;
        let Some(paper) = crate::montecarlo::paper_table4(case) else {
            continue;
        };
        let criteria: [(&str, &Stat); 4] = [
            ("a2_pct", &row.a2_pct),
            ("j2_pct", &row.j2_pct),
            ("tau_d_ms", &row.tau_d_ms),
            ("snr_db", &row.snr_db),
        ];
        for (i, (key, stat)) in criteria.into_iter().enumerate() {
            let (mean, median) = (stat.mean, stat.median);
            let off = 100.0 * (mean / paper[i] - 1.0);
            report += &format!(
                "| {case} | {key} | {} | {mean:.3} | {median:.3} | {off:+.1} % |\n",
                paper[i]
            );
            if case != "none" && key != "tau_d_ms" && off.abs() > 15.0 {
                far.push(format!(
                    "{case} {key}: {off:+.1} % (median {median:.3} against {})",
                    paper[i]
                ));
            }
        }
    }
    report += "\n";
    if far.is_empty() {
        report += "Every IFF and AMBC value of A2, J2 and SNR is within 15 % of the paper's.\n";
    } else {
        report += "Further than 15 % from the paper (IFF and AMBC, A2, J2, SNR):\n\n";
        for f in &far {
            report += &format!("- {f}\n");
        }
        report += "\nWhy: with Γ* the AMBC loop sits near its stability margin in this plant (docs/model.md §4); a few \
                   samples per level diverge (listed above, left out) and a few more come close, so the mean J2 is \
                   carried by a handful of runs; compare the medians. The paper reports no diverged run and does \
                   not say whether its cells are means or medians.\n";
    }
    report += &beyond_paper(table);
    report += "\n## Figures\n\n- R2 box plots per case and level (Fig 10): `montecarlo/r2-boxplot.png`\n\
               - A2, J2 and J4 of every case at 30 %: `montecarlo/criteria-boxplot.png`\n\
               - Bode plot of G_ini, G_e, G_p and the IFF model (Fig 6): `bode.png`\n";
    report
}

/// The force-tracking cases against the paper's at 30 %: A2 below 2 %, J4 at least halved, J2 no
/// worse than the paper's AMBC, no diverged run.
pub fn beyond_paper(table: &[TableRow]) -> String {
    let row = |case: &str| {
        table
            .iter()
            .find(|r| r.level_pct == 30.0 && r.compensator == case)
    };
    let mut s = String::from(
        "\n## Beyond the paper at 30 %: force tracking (cases with +)\n\n\
         Targets: A2 < 2 %, J4 at most half the paper case's, J2 no worse than the paper's AMBC (mean and \
         median), no diverged run.\n\n\
         | case | A2 mean [%] | J4 mean [%] (paper case) | J2 mean / median [%] (paper AMBC) | diverged | all met |\n\
         |---|---|---|---|---|---|\n",
    );
    let Some(ambc) = row("ambc") else {
        return s + "(the study has no 30 % AMBC row)\n";
    };
    for (plus, base) in [("iff+", "iff"), ("ambc+", "ambc")] {
        let (Some(p), Some(b)) = (row(plus), row(base)) else {
            continue;
        };
        let (a2, j4, j4_base) = (p.a2_pct.mean, p.j4_pct.mean, b.j4_pct.mean);
        let (j2, j2_med) = (p.j2_pct.mean, p.j2_pct.median);
        let (j2_ambc, j2_ambc_med) = (ambc.j2_pct.mean, ambc.j2_pct.median);
        let diverged = p.diverged;
        // J2 is judged by mean and median both: the paper's AMBC mean carries a few near-divergent runs.
        let met = a2 < 2.0
            && j4 <= 0.5 * j4_base
            && j2 <= j2_ambc
            && j2_med <= j2_ambc_med
            && diverged == 0;
        s += &format!(
            "| {plus} | {a2:.2} | {j4:.2} ({j4_base:.2}) | {j2:.3} / {j2_med:.3} ({j2_ambc:.3} / {j2_ambc_med:.3}) | {diverged} | {} |\n",
            if met { "yes" } else { "no" }
        );
    }
    s
}
