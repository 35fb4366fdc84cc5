//! `s2a tables`: the paper's Table 2 (the generator variants) and Table A1 (the full method
//! with and without the condition losses) from `s2a evaluate` reports, in the six columns of
//! both tables: FID, foot skating, MPJPE-3D, Avg.Err-3D, MM-Dist and R-precision top-3, each
//! `mean ± 95 % CI`; and (`--table a2`) Table A2, the mapper's loss terms from 2D input in
//! both protocols with the 2D columns too; and (`--table a3`) Table A3, generation from 2D
//! input without inference guidance, with first-order and with second-order guidance, beside
//! the paper's values; and (`--table 1`, [`crate::comparison`]) Table 1. The MLD without control, the VAE floor and real motion come from the
//! first report (for Table A2, the first from 2D input).

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::Result;

use crate::artifacts::{
    AlignRun, DIRECT_ROW, EvaluationReport, MLD_ROW, REAL_ROW, VAE_ROW, read_config, stat_table,
    write_file,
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

/// The columns of Table A2 (and Table 1): the 2D control columns join the 3D ones.
pub const EIGHT_COLUMNS: [&str; 8] = [
    "fid",
    "foot_skating",
    "mpjpe_2d",
    "mpjpe_3d",
    "avg_err_2d",
    "avg_err_3d",
    "matching_score",
    "r_precision_top3",
];

/// A paper row of published values in [`EIGHT_COLUMNS`] order, each with a CI of 0.
pub fn paper_row(values: [f64; 8]) -> BTreeMap<String, Stat> {
    EIGHT_COLUMNS
        .iter()
        .zip(values)
        .map(|(c, v)| (c.to_string(), Stat { mean: v, ci95: 0.0 }))
        .collect()
}

/// Which tables `s2a tables` builds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum TableSet {
    /// Table 2 (generator variants) and Table A1 (condition losses) from train-control runs.
    #[default]
    #[value(name = "2")]
    Variants,
    /// Table A2 (the mapper's loss terms, Average and Cross) from train-align runs, with
    /// train-control runs as reference rows (3D conditions, or Direct 2D-to-Motion).
    #[value(name = "a2")]
    Mapper,
    /// Table A3 (inference guidance none / first / second order, Average and Cross) from
    /// runs generating from 2D input, each evaluated three times.
    #[value(name = "a3")]
    Guidance,
    /// Table 1 (generation from 2D input, Average and Cross) from a train-lift run
    /// (Lift-and-Control), a train-control run on 2D conditions (Direct 2D-to-Motion) and a
    /// train-align run evaluated with second-order inference guidance (the full method).
    #[value(name = "1")]
    Comparison,
}

/// Table A3's rows: the report-name suffix `s2a evaluate` gives each, the row name and the
/// paper's HumanML3D values (Average, then Cross) in [`EIGHT_COLUMNS`] order.
pub const A3_ROWS: [(&str, &str, [[f64; 8]; 2]); 3] = [
    (
        "",
        "w/o inf. guidance",
        [
            [0.516, 0.108, 0.0361, 0.0498, 0.158, 0.227, 3.128, 0.769],
            [0.502, 0.107, 0.0357, 0.0493, 0.159, 0.225, 2.888, 0.815],
        ],
    ),
    (
        "_igfirst",
        "w/ 1st order grad.",
        [
            [0.520, 0.105, 0.0361, 0.0490, 0.102, 0.183, 3.093, 0.797],
            [0.596, 0.104, 0.0350, 0.0471, 0.0981, 0.184, 2.906, 0.801],
        ],
    ),
    (
        "_igsecond",
        "w/ 2nd order grad.",
        [
            [0.525, 0.103, 0.0360, 0.0478, 0.0867, 0.134, 3.077, 0.802],
            [0.577, 0.102, 0.0329, 0.0462, 0.0792, 0.132, 3.042, 0.796],
        ],
    ),
];

/// `s2a tables` arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct TablesArgs {
    /// Markdown file to write (also printed).
    #[arg(long)]
    pub out: PathBuf,
    /// `2` (Tables 2 and A1), `a2` (Table A2), `a3` (Table A3) or `1` (Table 1).
    #[arg(long, value_enum, default_value_t = TableSet::Variants)]
    pub table: TableSet,
    /// Split of the reports Tables A2 and A3 read (`eval_average_<split>.json`,
    /// `eval_cross_<split>.json`; Table A3 also their `_igfirst` and `_igsecond` twins).
    #[arg(long, default_value = "test")]
    pub split: String,
    /// Report name inside each run for Tables 2 and A1 (`eval_<protocol>_<split>.json`).
    #[arg(long, default_value = "eval_average_test.json")]
    pub report: String,
    /// Runs, each evaluated with `s2a evaluate`: train-control runs (Tables 2 and A1), or
    /// train-align and train-control runs (Table A2).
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

/// The Table A2 row of `run`: its loss ablation (a train-align run), or the reference a
/// train-control run gives (3D conditions, or Direct 2D-to-Motion); rows sort in the paper's
/// order, the references last.
fn a2_row(run: &std::path::Path) -> Result<(usize, String)> {
    if AlignRun::is_align_run(run) {
        let c = read_config(run, "train-align")?;
        let w = &c.align_loss;
        let dropped: Vec<&str> = [
            (w.recon, "L_recon"),
            (w.contrast, "L_contrast"),
            (w.matching, "L_match"),
        ]
        .into_iter()
        .filter(|(v, _)| *v == 0.0)
        .map(|(_, n)| n)
        .collect();
        return Ok(match dropped.as_slice() {
            [] => (3, "Ours (mapper, full L_align)".to_string()),
            ["L_recon"] => (0, "w/o L_recon".to_string()),
            ["L_contrast"] => (1, "w/o L_contrast".to_string()),
            ["L_match"] => (2, "w/o L_match".to_string()),
            more => (4, format!("w/o {}", more.join(", "))),
        });
    }
    let c = read_config(run, "train-control")?;
    Ok(match c.control.conditions {
        model::ConditionSource::TwoD => (5, DIRECT_ROW.to_string()),
        model::ConditionSource::ThreeD => (6, "Generator on 3D conditions (reference)".to_string()),
    })
}

/// Table A2 as Markdown: per protocol, the `rows` (name, columns per protocol) and then the
/// references of the first report of each protocol (`references[p]`).
pub fn a2_markdown(
    protocols: &[&str],
    rows: &[(String, Vec<BTreeMap<String, Stat>>)],
    references: &[Vec<(String, BTreeMap<String, Stat>)>],
) -> String {
    let mut out = String::from("### Table A2: the mapper's loss terms (from 2D input)\n");
    for (p, name) in protocols.iter().enumerate() {
        let table = rows
            .iter()
            .map(|(n, cols)| (n.clone(), &cols[p]))
            .chain(references[p].iter().map(|(n, c)| (n.clone(), c)));
        out.push_str(&format!(
            "\n{name}:\n\n{}",
            stat_table(table, &EIGHT_COLUMNS)
        ));
    }
    out
}

impl TablesArgs {
    /// Table A2 from the runs' Average and Cross reports.
    fn table_a2(&self) -> Result<String> {
        let protocols = ["Average", "Cross"];
        let mut rows = Vec::new();
        let mut alignments = Vec::new();
        let mut references = vec![Vec::new(); protocols.len()];
        for run in &self.runs {
            let (order, name) = a2_row(run)?;
            let mut cols = Vec::new();
            for (p, protocol) in protocols.iter().enumerate() {
                let file = format!("eval_{}_{}.json", protocol.to_lowercase(), self.split);
                let r = EvaluationReport::read(&run.join(file))?;
                let row = |name: &str| r.columns.get(name).cloned().unwrap_or_default();
                if references[p].is_empty() && r.conditions == model::ConditionSource::TwoD {
                    references[p] = [MLD_ROW, REAL_ROW, VAE_ROW]
                        .map(|name| (name.to_string(), row(name)))
                        .to_vec();
                }
                cols.push(row(&r.variant));
                if let (0, Some(a)) = (p, &r.alignment) {
                    alignments.push((order, format!("{name}, {protocol} protocol"), *a));
                }
            }
            rows.push((order, name, cols));
        }
        rows.sort_by_key(|r| r.0);
        let rows: Vec<_> = rows.into_iter().map(|(_, n, c)| (n, c)).collect();
        let mut md = a2_markdown(&protocols, &rows, &references);
        alignments.sort_by_key(|a| a.0);
        for (_, name, a) in alignments {
            md.push_str(&format!(
                "\n### Alignment of the 2D tokens with the 3D ones: {name}\n\n{}",
                a.markdown()
            ));
        }
        Ok(md)
    }

    /// Table A3 from each run's three reports per protocol, with the paper's rows.
    fn table_a3(&self) -> Result<String> {
        let mut out = String::from(
            "### Table A3: inference guidance (from 2D input; ours, then the paper's HumanML3D values)\n",
        );
        for (p, protocol) in ["average", "cross"].into_iter().enumerate() {
            let mut rows: Vec<(String, BTreeMap<String, Stat>)> = Vec::new();
            for run in &self.runs {
                for (suffix, name, _) in A3_ROWS {
                    let file = format!("eval_{protocol}_{}{suffix}.json", self.split);
                    let r = EvaluationReport::read(&run.join(&file))?;
                    if r.conditions != model::ConditionSource::TwoD {
                        anyhow::bail!(
                            "{}: generated from {} conditions; Table A3 needs 2D input",
                            run.join(&file).display(),
                            r.conditions.name()
                        );
                    }
                    let label = match self.runs.len() {
                        1 => name.to_string(),
                        _ => format!("{name} ({})", run.display()),
                    };
                    rows.push((
                        label,
                        r.columns.get(&r.variant).cloned().unwrap_or_default(),
                    ));
                }
            }
            for (_, name, paper) in A3_ROWS {
                rows.push((format!("paper: {name}"), paper_row(paper[p])));
            }
            out.push_str(&format!(
                "\n{}:\n\n{}",
                ["Average", "Cross"][p],
                stat_table(rows.iter().map(|(n, c)| (n.clone(), c)), &EIGHT_COLUMNS)
            ));
        }
        Ok(out)
    }

    /// Runs `s2a tables`.
    pub fn run(&self) -> Result<()> {
        let md = match self.table {
            TableSet::Mapper => Some(self.table_a2()?),
            TableSet::Guidance => Some(self.table_a3()?),
            TableSet::Comparison => Some(crate::comparison::table_1(&self.runs, &self.split)?),
            TableSet::Variants => None,
        };
        if let Some(md) = md {
            write_file(&self.out, md.as_bytes())?;
            print!("{md}");
            return Ok(());
        }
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
