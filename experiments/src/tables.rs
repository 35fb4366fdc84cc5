//! `s2a tables`: the paper's Table 2 (the generator variants) and Table A1 (the full method
//! with and without the condition losses) from `s2a evaluate` reports, in the six columns of
//! both tables: FID, foot skating, MPJPE-3D, Avg.Err-3D, MM-Dist and R-precision top-3, each
//! `mean ± 95 % CI`. The MLD without control, the VAE floor and real motion come from the
//! first report.

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::Result;

use crate::artifacts::{
    EvaluationReport, MLD_ROW, REAL_ROW, VAE_ROW, read_config, stat_table, write_file,
};
use crate::columns::Stat;

/// The columns of Tables 2 and A1.
pub const SIX_COLUMNS: [&str; 6] = [
    "fid",
    "foot_skating",
    "mpjpe_3d",
    "avg_err_3d",
    "matching_score",
    "r_precision_top3",
];

/// `s2a tables` arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct TablesArgs {
    /// Markdown file to write (also printed).
    #[arg(long)]
    pub out: PathBuf,
    /// Report name inside each run (`eval_<protocol>_<split>.json`).
    #[arg(long, default_value = "eval_average_test.json")]
    pub report: String,
    /// `train-control` runs, each evaluated with `s2a evaluate`.
    #[arg(required = true)]
    pub runs: Vec<PathBuf>,
}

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
}

impl RunRow {
    /// The row of `run`, whose report has `columns`.
    fn of(run: &std::path::Path, columns: BTreeMap<String, Stat>) -> Result<Self> {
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
        })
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
    format!(
        "### Table 2: generator variants ({report})\n\n{}\n### Table A1: the condition losses ({report})\n\n{}",
        stat_table(table2, &SIX_COLUMNS),
        stat_table(table_a1, &SIX_COLUMNS)
    )
}

impl TablesArgs {
    /// Runs `s2a tables`.
    pub fn run(&self) -> Result<()> {
        let mut runs = Vec::new();
        let mut references = Vec::new();
        for run in &self.runs {
            let r = EvaluationReport::read(&run.join(&self.report))?;
            let row = |name: &str| r.columns.get(name).cloned().unwrap_or_default();
            if references.is_empty() {
                references = [MLD_ROW, REAL_ROW, VAE_ROW]
                    .map(|name| (name.to_string(), row(name)))
                    .to_vec();
            }
            runs.push(RunRow::of(run, row(&r.variant))?);
        }
        let md = markdown(&runs, &references, &self.report);
        write_file(&self.out, md.as_bytes())?;
        print!("{md}");
        Ok(())
    }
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
}
