//! Tables 2 (the generator variants) and A1 (the full method with and without the condition
//! losses) from `s2a evaluate` reports of train-control runs, in the six columns of both.

use std::collections::BTreeMap;

use anyhow::Result;

use crate::shared::artifacts::{read_config, stat_table};
use crate::shared::columns::Stat;
use crate::tables::paper::SIX_COLUMNS;

/// One evaluated run: its row name, the tables it belongs to and its columns.
pub struct RunRow {
    /// Row name (the variant, with "w/o L_key & L_tr" when both weights are 0).
    pub name: String,
    /// Trained without the condition losses (Table A1 only).
    pub without_losses: bool,
    /// The full method's variant (Table A1's rows).
    pub full: bool,
    /// Its columns.
    pub columns: BTreeMap<String, Stat>,
    /// Training seeds behind it: 1 (its columns carry the sampling interval of one run), or
    /// more ([`across_seeds`]: the mean of the seeds' means with a Student-t interval over
    /// them).
    pub seeds: usize,
}

impl RunRow {
    /// The row of `run`, whose report has `columns`.
    pub fn of(run: &std::path::Path, columns: BTreeMap<String, Stat>) -> Result<Self> {
        let c = read_config(run, "train-control")?;
        let variant = c.control.variant;
        let base = match variant {
            model::ControlVariant::Full => "Ours (trajectory ControlNet + keypose adapter)",
            model::ControlVariant::SingleControlNet => "Single ControlNet",
            model::ControlVariant::DoubleControlNet => "Double ControlNet",
            model::ControlVariant::GlobalKeypose => "Global keypose",
        };
        let without_losses = c.control_loss.trajectory == 0.0 && c.control_loss.keypose == 0.0;
        Ok(Self {
            name: match without_losses {
                true => format!("{base}, w/o L_key & L_tr"),
                false => base.to_string(),
            },
            without_losses,
            full: variant == model::ControlVariant::Full,
            columns,
            seeds: 1,
        })
    }
}

/// Runs of the same row (one training seed each) as one row, in first-appearance order: per
/// column, the mean over the seeds of their means, with the 95 % Student-t interval over the
/// seeds. A row trained once is kept as it is.
pub fn across_seeds(runs: Vec<RunRow>) -> Result<Vec<RunRow>> {
    let mut groups: Vec<Vec<RunRow>> = Vec::new();
    for run in runs {
        match groups.iter_mut().find(|g| g[0].name == run.name) {
            Some(g) => g.push(run),
            None => groups.push(vec![run]),
        }
    }
    groups
        .into_iter()
        .map(|mut g| {
            if g.len() == 1 {
                return Ok(g.remove(0));
            }
            let mut columns = BTreeMap::new();
            for name in g[0].columns.keys() {
                let means: Vec<f64> = g
                    .iter()
                    .filter_map(|r| r.columns.get(name))
                    .map(|s| s.mean)
                    .collect();
                if means.len() == g.len() {
                    columns.insert(
                        name.clone(),
                        Stat::of_with(&means, eval::IntervalMethod::StudentT)?,
                    );
                }
            }
            let first = &g[0];
            Ok(RunRow {
                name: first.name.clone(),
                without_losses: first.without_losses,
                full: first.full,
                columns,
                seeds: g.len(),
            })
        })
        .collect()
}

/// The paper's Table 2 ordering on the control columns, the full method against each other
/// variant: holds where its interval lies below the other's, fails where above, else a tie.
pub fn verdicts(runs: &[RunRow]) -> String {
    let Some(full) = runs.iter().find(|r| r.full && !r.without_losses) else {
        return String::new();
    };
    let mut out = String::from("Orderings of the paper (the full method lowest):\n\n");
    for other in runs.iter().filter(|r| !r.full && !r.without_losses) {
        for (column, label) in [("mpjpe_3d", "MPJPE-3D"), ("avg_err_3d", "Avg.Err-3D")] {
            let (Some(a), Some(b)) = (full.columns.get(column), other.columns.get(column)) else {
                continue;
            };
            let verdict = eval::Verdict::of((*a).into(), (*b).into());
            out.push_str(&format!(
                "- {label}: {} < {}: **{}** ({:.4} ± {:.4} against {:.4} ± {:.4})\n",
                full.name,
                other.name,
                verdict.name(),
                a.mean,
                a.ci95,
                b.mean,
                b.ci95
            ));
        }
    }
    out
}

/// What a table's rows rest on: training seeds with a Student-t interval over them, or one run
/// each with its sampling interval.
fn basis(runs: &[RunRow]) -> String {
    match runs.iter().map(|r| r.seeds).max().unwrap_or(1) {
        1 => "One training run per row: mean ± 95 % CI over its sampling replications.\n\n".into(),
        n => format!(
            "Mean over n = {n} training seeds per row (rows trained fewer times say so by their \
             own interval) ± 95 % Student-t interval over the seeds.\n\n"
        ),
    }
}

/// Tables 2 and A1 as Markdown: Table 2 holds the runs trained with the condition losses and
/// then the `references` (name, columns) of the first report; Table A1 the full method's runs.
pub fn markdown(
    runs: &[RunRow],
    references: &[(String, BTreeMap<String, Stat>)],
    report: &str,
) -> String {
    let table2 = runs
        .iter()
        .filter(|r| !r.without_losses)
        .map(|r| (r.name.clone(), &r.columns))
        .chain(references.iter().map(|(n, c)| (n.clone(), c)));
    let table_a1 = runs
        .iter()
        .filter(|r| r.full)
        .map(|r| (r.name.clone(), &r.columns));
    let basis = basis(runs);
    format!(
        "### Table 2: generator variants ({report})\n\n{basis}{}\n{}\n### Table A1: the condition losses ({report})\n\n{basis}{}",
        stat_table(table2, &SIX_COLUMNS),
        verdicts(runs),
        stat_table(table_a1, &SIX_COLUMNS)
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn columns(fid: f64) -> BTreeMap<String, Stat> {
        [
            (
                "fid".to_string(),
                Stat {
                    mean: fid,
                    ci95: 0.01,
                },
            ),
            (
                "diversity".into(),
                Stat {
                    mean: 9.0,
                    ci95: 0.0,
                },
            ),
        ]
        .into_iter()
        .collect()
    }

    #[test]
    fn variants_go_to_table_2_and_the_loss_ablation_to_table_a1() {
        let row = |name: &str, without_losses, full, fid| RunRow {
            name: name.to_string(),
            without_losses,
            full,
            columns: columns(fid),
            seeds: 1,
        };
        let runs = vec![
            row("Ours (full)", false, true, 0.5),
            row("Single ControlNet", false, false, 0.7),
            row("Ours (full), w/o L_key & L_tr", true, true, 0.3),
        ];
        let refs = vec![("Real motion".to_string(), columns(0.002))];
        let md = markdown(&runs, &refs, "r.json");
        let (t2, a1) = md.split_once("Table A1").unwrap();
        assert!(
            t2.contains("| Single ControlNet | 0.7000 ± 0.0100 |")
                && t2.contains("| Real motion |"),
            "{md}"
        );
        assert!(!t2.contains("w/o"), "{md}");
        assert!(
            a1.contains("| Ours (full), w/o L_key & L_tr | 0.3000 ± 0.0100 |")
                && a1.contains("| Ours (full) |"),
            "{md}"
        );
        assert!(!a1.contains("Single"), "{md}");
        // the six columns only: diversity is not one of them, absent ones show "–"
        assert!(
            !md.contains("Diversity") && md.contains("MM-Dist") && md.contains("–"),
            "{md}"
        );
    }

    #[test]
    fn seeds_of_a_row_give_a_t_interval_and_the_orderings_their_verdicts() {
        let stat = |mean| Stat { mean, ci95: 0.001 };
        let row = |name: &str, full, mpjpe: f64, avg: f64| RunRow {
            name: name.to_string(),
            without_losses: false,
            full,
            columns: [
                ("mpjpe_3d".to_string(), stat(mpjpe)),
                ("avg_err_3d".to_string(), stat(avg)),
            ]
            .into_iter()
            .collect(),
            seeds: 1,
        };
        let runs = vec![
            row("Ours", true, 0.040, 0.200),
            row("Double ControlNet", false, 0.045, 0.170),
            row("Ours", true, 0.0405, 0.205),
            row("Double ControlNet", false, 0.0455, 0.175),
            row("Ours", true, 0.041, 0.210),
            row("Double ControlNet", false, 0.046, 0.180),
        ];
        let rows = across_seeds(runs).unwrap();
        assert_eq!(rows.len(), 2);
        let ours = &rows[0];
        assert_eq!((ours.name.as_str(), ours.seeds), ("Ours", 3));
        // the seeds' means 0.040, 0.0405, 0.041: mean 0.0405, s = 0.0005, t(0.975, 2) = 4.303
        let m = ours.columns["mpjpe_3d"];
        assert!((m.mean - 0.0405).abs() < 1e-12);
        assert!(
            (m.ci95 - 4.3027 * 0.0005 / 3f64.sqrt()).abs() < 1e-6,
            "{m:?}"
        );
        let v = verdicts(&rows);
        // MPJPE-3D: 0.0405 ± 0.0012 against 0.0455 ± 0.0012: apart, the full method lower
        assert!(
            v.contains("MPJPE-3D: Ours < Double ControlNet: **holds**"),
            "{v}"
        );
        // Avg.Err-3D: 0.205 ± 0.012 against 0.175 ± 0.012: apart the wrong way
        assert!(
            v.contains("Avg.Err-3D: Ours < Double ControlNet: **fails**"),
            "{v}"
        );
        let md = markdown(&rows, &[], "r.json");
        assert!(md.contains("n = 3 training seeds per row"), "{md}");
        // one run per row says so
        let single = markdown(&[row("Ours", true, 0.04, 0.19)], &[], "r.json");
        assert!(single.contains("One training run per row"), "{single}");
    }
}
