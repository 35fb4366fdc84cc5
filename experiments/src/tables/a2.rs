//! Table A2: the mapper's loss terms from 2D input in both protocols, with the 2D columns.

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::Result;

use crate::shared::artifacts::{
    AlignRun, DIRECT_ROW, EvaluationReport, MLD_ROW, REAL_ROW, VAE_ROW, read_config, stat_table,
};
use crate::shared::columns::Stat;
use crate::tables::paper::EIGHT_COLUMNS;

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

/// Table A2 from the runs' Average and Cross reports.
pub fn table_a2(runs: &[PathBuf], split: &str) -> Result<String> {
    let protocols = ["Average", "Cross"];
    let mut rows = Vec::new();
    let mut alignments = Vec::new();
    let mut references = vec![Vec::new(); protocols.len()];
    for run in runs {
        let (order, name) = a2_row(run)?;
        let mut cols = Vec::new();
        for (p, protocol) in protocols.iter().enumerate() {
            let file = format!("eval_{}_{}.json", protocol.to_lowercase(), split);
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
