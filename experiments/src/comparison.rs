//! Table 1 of the paper: generation from 2D input by the competitors and by the full method
//! (the mapper with second-order inference guidance), Average and Cross protocols, in
//! [`EIGHT_COLUMNS`], beside the paper's HumanML3D values.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{Result, bail};

use crate::artifacts::{
    AlignRun, DIRECT_ROW, EvaluationReport, LIFT_ROW, LiftRun, MLD_ROW, REAL_ROW, RETRIEVAL_ROW,
    RetrievalRun, read_config, stat_table,
};
use crate::columns::Stat;
use crate::tables::{EIGHT_COLUMNS, paper_row};

/// The row of the full method: the mapper with second-order inference guidance.
pub const OURS_ROW: &str = "Ours (mapper + 2nd-order inf. guidance)";

/// The paper's Table 1 (HumanML3D): each method's Average, then Cross values in
/// [`EIGHT_COLUMNS`] order.
pub const PAPER_TABLE_1: [(&str, [[f64; 8]; 2]); 4] = [
    (
        "Motion Retrieval",
        [
            [0.690, 0.0640, 0.0570, 0.0760, 0.290, 0.410, 4.060, 0.640],
            [0.103, 0.0668, 0.0549, 0.0730, 0.3071, 0.423, 3.405, 0.724],
        ],
    ),
    (
        "Lift-and-Control",
        [
            [0.979, 0.0885, 0.0537, 0.0712, 0.261, 0.340, 3.297, 0.752],
            [0.738, 0.101, 0.0505, 0.0671, 0.209, 0.283, 3.135, 0.778],
        ],
    ),
    (
        "Direct 2D-to-Motion",
        [
            [2.553, 0.112, 0.0403, 0.0552, 0.193, 0.275, 3.723, 0.687],
            [2.310, 0.123, 0.0403, 0.0555, 0.189, 0.266, 3.606, 0.709],
        ],
    ),
    (
        "Ours",
        [
            [0.525, 0.103, 0.0360, 0.0478, 0.0867, 0.134, 3.077, 0.802],
            [0.577, 0.102, 0.0329, 0.0462, 0.0792, 0.132, 3.042, 0.796],
        ],
    ),
];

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
        rows.extend(references);
        for (name, paper) in PAPER_TABLE_1 {
            rows.push((10, format!("paper: {name}"), paper_row(paper[p])));
        }
        out.push_str(&format!(
            "\n{}:\n\n{}",
            ["Average", "Cross"][p],
            stat_table(rows.iter().map(|(_, n, c)| (n.clone(), c)), &EIGHT_COLUMNS)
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
