//! Tables 2 (the generator variants) and A1 (the full method with and without the condition
//! losses) from `s2a evaluate` reports of train-control runs, in the six columns of both.

use std::collections::BTreeMap;

use anyhow::Result;

use crate::shared::artifacts::{read_config, stat_table};
use crate::shared::columns::Stat;
use crate::tables::paper::SIX_COLUMNS;
use crate::tables::seeds::{self, Seeded};

/// One row of Tables 2 and A1: which tables it belongs to, and its columns over its seeds.
pub struct RunRow {
    /// Trained without the condition losses (Table A1 only).
    pub without_losses: bool,
    /// The full method's variant (Table A1's rows).
    pub full: bool,
    /// Its name (the variant, with "w/o L_key & L_tr" when both weights are 0) and columns.
    pub row: Seeded,
}

impl RunRow {
    /// The row of `run`, whose report has `columns` (one seed).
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
        let name = match without_losses {
            true => format!("{base}, w/o L_key & L_tr"),
            false => base.to_string(),
        };
        Ok(Self::one(
            name,
            without_losses,
            variant == model::ControlVariant::Full,
            columns,
        ))
    }

    /// A row of one training run.
    fn one(
        name: String,
        without_losses: bool,
        full: bool,
        columns: BTreeMap<String, Stat>,
    ) -> Self {
        Self {
            without_losses,
            full,
            row: Seeded {
                name,
                seeds: 1,
                sampling: columns.clone(),
                columns,
            },
        }
    }
}

/// Runs of the same row (one training seed each) as one row, in first-appearance order
/// ([`seeds::across_seeds`]).
pub fn across_seeds(runs: Vec<RunRow>) -> Result<Vec<RunRow>> {
    let flags: Vec<(String, bool, bool)> = runs
        .iter()
        .map(|r| (r.row.name.clone(), r.without_losses, r.full))
        .collect();
    let rows = seeds::across_seeds(
        runs.into_iter()
            .map(|r| (r.row.name, r.row.columns))
            .collect(),
    )?;
    Ok(rows
        .into_iter()
        .map(|row| {
            let (_, without_losses, full) = flags
                .iter()
                .find(|f| f.0 == row.name)
                .cloned()
                .unwrap_or_default();
            RunRow {
                without_losses,
                full,
                row,
            }
        })
        .collect())
}

/// The paper's Table 2 ordering on the control columns, the full method against each other
/// variant: holds where its interval lies below the other's, fails where above, else a tie.
pub fn verdicts(runs: &[RunRow]) -> String {
    let Some(full) = runs.iter().find(|r| r.full && !r.without_losses) else {
        return String::new();
    };
    let others: Vec<&Seeded> = runs
        .iter()
        .filter(|r| !r.full && !r.without_losses)
        .map(|r| &r.row)
        .collect();
    format!(
        "Orderings of the paper (the full method lowest):\n\n{}",
        seeds::verdict_lines(&full.row, &others, &CONTROL_COLUMNS)
    )
}

/// The control columns of Table 2's ordering.
const CONTROL_COLUMNS: [(&str, &str); 2] = [("mpjpe_3d", "MPJPE-3D"), ("avg_err_3d", "Avg.Err-3D")];

/// Tables 2 and A1 as Markdown: Table 2 holds the runs trained with the condition losses and
/// then the `references` (name, columns) of the first report; Table A1 the full method's runs.
pub fn markdown(
    runs: &[RunRow],
    references: &[(String, BTreeMap<String, Stat>)],
    report: &str,
) -> String {
    let table2: Vec<&Seeded> = runs
        .iter()
        .filter(|r| !r.without_losses)
        .map(|r| &r.row)
        .collect();
    let table_a1: Vec<&Seeded> = runs.iter().filter(|r| r.full).map(|r| &r.row).collect();
    let with_references = |rows: &[&Seeded]| {
        let rows: Vec<(String, &BTreeMap<String, Stat>)> =
            rows.iter().map(|r| (r.name.clone(), &r.columns)).collect();
        let refs = references.iter().map(|(n, c)| (n.clone(), c));
        stat_table(rows.into_iter().chain(refs), &SIX_COLUMNS)
    };
    let basis = seeds::basis(runs.iter().map(|r| &r.row));
    let a1 = table_a1.iter().map(|r| (r.name.clone(), &r.columns));
    format!(
        "### Table 2: generator variants ({report})\n\n{basis}{}\n{}{}\n### Table A1: the condition losses ({report})\n\n{basis}{}{}",
        with_references(&table2),
        seeds::sampling_table("Table 2", table2.iter().copied(), &SIX_COLUMNS),
        verdicts(runs),
        stat_table(a1, &SIX_COLUMNS),
        seeds::sampling_table("Table A1", table_a1.iter().copied(), &SIX_COLUMNS),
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
        let row = |name: &str, without_losses, full, fid| {
            RunRow::one(name.into(), without_losses, full, columns(fid))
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
        let row = |name: &str, full, mpjpe: f64, avg: f64| {
            let columns = [
                ("mpjpe_3d".to_string(), stat(mpjpe)),
                ("avg_err_3d".to_string(), stat(avg)),
            ];
            RunRow::one(name.into(), false, full, columns.into_iter().collect())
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
        let ours = &rows[0].row;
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
        // the runs' own sampling intervals in a table of their own
        assert!(
            md.contains("Table 2: within-run sampling intervals")
                && md.contains("| Ours | – | – | 0.0405 ± 0.0010 |"),
            "{md}"
        );
        // one run per row says so
        let single = markdown(&[row("Ours", true, 0.04, 0.19)], &[], "r.json");
        assert!(single.contains("One training run per row"), "{single}");
    }
}
