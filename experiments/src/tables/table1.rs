//! Table 1 of the paper: generation from 2D input by the competitors and by the full method
//! (the mapper with second-order inference guidance), Average and Cross protocols, in
//! [`EIGHT_COLUMNS`], beside the paper's HumanML3D values. Runs of the same row are training
//! seeds of it: the row is then its mean over them ([`crate::tables::seeds`]).

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{Result, bail};

use crate::shared::artifacts::{
    AlignRun, DIRECT_ROW, EvaluationReport, LIFT_ROW, LiftRun, MLD_ROW, REAL_ROW, RETRIEVAL_ROW,
    RetrievalRun, read_config, stat_table,
};
use crate::shared::columns::Stat;
use crate::tables::paper::{CONTROL_COLUMNS, EIGHT_COLUMNS, OURS_ROW, PAPER_TABLE_1, paper_row};
use crate::tables::seeds::{self, Seeded};

/// A Table 1 row a run gives: its place, its name, the report-name suffix it is read from, and
/// whether the row is optional (left out when its report is missing).
struct RowSource {
    order: usize,
    name: String,
    suffix: &'static str,
    optional: bool,
}

/// The Table 1 rows of `run`: Motion Retrieval (a train-retrieval run), Lift-and-Control (a
/// train-lift run), Direct 2D-to-Motion (a
/// train-control run on 2D conditions), or the full method with guidance and, where it was
/// evaluated, without (a train-align run).
fn row_sources(run: &Path) -> Result<Vec<RowSource>> {
    let row = |order, name: &str, suffix, optional| RowSource {
        order,
        name: name.to_string(),
        suffix,
        optional,
    };
    if RetrievalRun::is_retrieval_run(run) {
        return Ok(vec![row(0, RETRIEVAL_ROW, "", false)]);
    }
    if LiftRun::is_lift_run(run) {
        return Ok(vec![row(1, LIFT_ROW, "", false)]);
    }
    if AlignRun::is_align_run(run) {
        return Ok(vec![
            row(3, OURS_ROW, "_igsecond", false),
            row(4, "Ours without inf. guidance", "", true),
        ]);
    }
    match read_config(run, "train-control")?.control.conditions {
        model::ConditionSource::TwoD => Ok(vec![row(2, DIRECT_ROW, "", false)]),
        model::ConditionSource::ThreeD => bail!(
            "{}: generates from 3D conditions; Table 1 compares generation from 2D input \
             (train-lift, train-control --conditions 2d and train-align runs)",
            run.display()
        ),
    }
}

/// The paper's Table 1 ordering: the full method below each competitor on the control
/// columns.
fn orderings(title: &str, rows: &[Seeded]) -> String {
    let Some(ours) = rows.iter().find(|r| r.name == OURS_ROW) else {
        return String::new();
    };
    let competitors: Vec<&Seeded> = rows
        .iter()
        .filter(|r| [RETRIEVAL_ROW, LIFT_ROW, DIRECT_ROW].contains(&r.name.as_str()))
        .collect();
    format!(
        "Orderings of the paper ({title}; the full method lowest):\n\n{}",
        seeds::verdict_lines(ours, &competitors, &CONTROL_COLUMNS)
    )
}

/// Table 1 as Markdown from the `runs`' reports of `split` in both protocols: our rows, the
/// MLD without control and real motion of the first report, the paper's rows, and the
/// lifting errors of Lift-and-Control.
pub fn table_1(runs: &[std::path::PathBuf], split: &str) -> Result<String> {
    let mut out = String::from(
        "### Table 1: generation from 2D input (ours, then the paper's HumanML3D values)\n",
    );
    let mut lifting = Vec::new();
    for (p, protocol) in ["average", "cross"].into_iter().enumerate() {
        let mut rows: Vec<(usize, String, BTreeMap<String, Stat>)> = Vec::new();
        let mut references = Vec::new();
        for run in runs {
            for src in row_sources(run)? {
                let file = run.join(format!("eval_{protocol}_{split}{}.json", src.suffix));
                if src.optional && !file.exists() {
                    continue;
                }
                let r = EvaluationReport::read(&file)?;
                let col = |name: &str| r.columns.get(name).cloned().unwrap_or_default();
                if references.is_empty() {
                    references = [MLD_ROW, REAL_ROW]
                        .map(|n| (9, n.to_string(), col(n)))
                        .to_vec();
                }
                if let (0, Some(l)) = (p, r.lifting) {
                    lifting.push(l);
                }
                rows.push((src.order, src.name, col(&r.variant)));
            }
        }
        rows.sort_by_key(|r| r.0);
        let ours = seeds::across_seeds(rows.into_iter().map(|(_, n, c)| (n, c)).collect())?;
        let mut others: Vec<(String, BTreeMap<String, Stat>)> =
            references.into_iter().map(|(_, n, c)| (n, c)).collect();
        for (name, paper) in PAPER_TABLE_1 {
            others.push((format!("paper: {name}"), paper_row(paper[p])));
        }
        let table = ours
            .iter()
            .map(|r| (r.name.clone(), &r.columns))
            .chain(others.iter().map(|(n, c)| (n.clone(), c)));
        let title = ["Average", "Cross"][p];
        out.push_str(&format!(
            "\n{title}:\n\n{}{}\n{}{}",
            seeds::basis(&ours),
            stat_table(table, &EIGHT_COLUMNS),
            seeds::sampling_table(title, &ours, &EIGHT_COLUMNS),
            orderings(title, &ours)
        ));
    }
    for l in lifting {
        out.push_str(&format!(
            "\nLift-and-Control's lifter on the {} {split} keyposes (Average protocol): MPJPE \
             {:.4} ± {:.4} m; its lifted trajectories are {:.4} ± {:.4} m from the truth.\n",
            l.cases,
            l.keypose_mpjpe_m.mean,
            l.keypose_mpjpe_m.ci95,
            l.trajectory_error_m.mean,
            l.trajectory_error_m.ci95
        ));
    }
    Ok(out)
}
