//! `s2a tables`: the paper's Table 2 (the generator variants) and Table A1 (the full method
//! with and without the condition losses) from `s2a evaluate` reports, in the six columns of
//! both tables: FID, foot skating, MPJPE-3D, Avg.Err-3D, MM-Dist and R-precision top-3, each
//! `mean ± 95 % CI`; and (`--table a2`) Table A2, the mapper's loss terms from 2D input in
//! both protocols with the 2D columns too; and (`--table a3`) Table A3, generation from 2D
//! input without inference guidance, with first-order and with second-order guidance, beside
//! the paper's values; and (`--table 1`, [`crate::tables::table1`]) Table 1. The MLD without control, the VAE floor and real motion come from the
//! first report (for Table A2, the first from 2D input).

use std::path::PathBuf;

use anyhow::Result;

use crate::shared::artifacts::{EvaluationReport, MLD_ROW, REAL_ROW, VAE_ROW, write_file};
use crate::tables::a2::table_a2;
use crate::tables::a3::table_a3;
use crate::tables::table1::table_1;
use crate::tables::table2::{RunRow, across_seeds, markdown};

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

impl TablesArgs {
    /// Runs `s2a tables`.
    pub fn run(&self) -> Result<()> {
        let md = match self.table {
            TableSet::Mapper => Some(table_a2(&self.runs, &self.split)?),
            TableSet::Guidance => Some(table_a3(&self.runs, &self.split)?),
            TableSet::Comparison => Some(table_1(&self.runs, &self.split)?),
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
        let runs = across_seeds(runs)?;
        let md = markdown(&runs, &references, &self.report);
        write_file(&self.out, md.as_bytes())?;
        print!("{md}");
        Ok(())
    }
}
