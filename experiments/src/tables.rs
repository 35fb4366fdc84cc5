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

/// A run's row: its name and whether it trained without the condition losses (Table A1).
fn row_name(run: &std::path::Path) -> Result<(String, bool)> {
    let c = read_config(run, "train-control")?;
    let name = match c.control.variant {
        model::ControlVariant::Full => "Ours (trajectory ControlNet + keypose adapter)",
        model::ControlVariant::SingleControlNet => "Single ControlNet",
        model::ControlVariant::DoubleControlNet => "Double ControlNet",
        model::ControlVariant::GlobalKeypose => "Global keypose",
    };
    let without = c.control_loss.trajectory == 0.0 && c.control_loss.keypose == 0.0;
    Ok(match without {
        true => (format!("{name}, w/o L_key & L_tr"), true),
        false => (name.to_string(), false),
    })
}

/// One table row: its name and its columns.
type Row = (String, BTreeMap<String, Stat>);

/// Tables 2 and A1 as Markdown from the rows of each run (`(name, without losses, columns)`)
/// and the reference rows of the first report.
pub fn markdown(
    runs: &[(String, bool, BTreeMap<String, Stat>)],
    references: &[Row],
    report: &str,
) -> String {
    let show =
        |rows: Vec<&Row>| stat_table(rows.into_iter().map(|(n, c)| (n.clone(), c)), &SIX_COLUMNS);
    let named: Vec<Row> = runs
        .iter()
        .map(|(n, _, c)| (n.clone(), c.clone()))
        .collect();
    let table2: Vec<&Row> = named
        .iter()
        .zip(runs)
        .filter(|(_, r)| !r.1)
        .map(|(row, _)| row)
        .chain(references)
        .collect();
    let ours = named
        .iter()
        .zip(runs)
        .filter(|(_, r)| r.0.starts_with("Ours"))
        .map(|(row, _)| row);
    let table_a1: Vec<&Row> = ours.collect();
    format!(
        "### Table 2: generator variants ({report})\n\n{}\n### Table A1: the condition losses ({report})\n\n{}",
        show(table2),
        show(table_a1)
    )
}

impl TablesArgs {
    /// Runs `s2a tables`.
    pub fn run(&self) -> Result<()> {
        let mut runs = Vec::new();
        let mut references: Vec<Row> = Vec::new();
        for run in &self.runs {
            let r = EvaluationReport::read(&run.join(&self.report))?;
            let (name, without) = row_name(run)?;
            let columns = r.columns.get(&r.variant).cloned().unwrap_or_default();
            if references.is_empty() {
                for reference in [MLD_ROW, REAL_ROW, VAE_ROW] {
                    let c = r.columns.get(reference).cloned().unwrap_or_default();
                    references.push((reference.to_string(), c));
                }
            }
            runs.push((name, without, columns));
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
        let runs = vec![
            ("Ours (full)".to_string(), false, columns(0.5)),
            ("Single ControlNet".to_string(), false, columns(0.7)),
            (
                "Ours (full), w/o L_key & L_tr".to_string(),
                true,
                columns(0.3),
            ),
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
