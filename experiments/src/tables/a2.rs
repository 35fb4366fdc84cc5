//! Table A2: the mapper's loss terms from 2D input in both protocols, with the 2D columns.

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::Result;

use crate::shared::artifacts::{
    AlignRun, DIRECT_ROW, EvaluationReport, MLD_ROW, REAL_ROW, VAE_ROW, read_config, stat_table,
};
use crate::shared::columns::Stat;
use crate::tables::paper::{CONTROL_COLUMNS, EIGHT_COLUMNS};
use crate::tables::seeds::{self, Seeded};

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
            [] => (3, FULL_ALIGN.to_string()),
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

/// The row name of the mapper with the whole `L_align`.
const FULL_ALIGN: &str = "Ours (mapper, full L_align)";

/// Table A2 as Markdown: per protocol, the `rows` over their seeds (`rows[p]`), the
/// references of the first report of each protocol (`references[p]`), the runs' own sampling
/// intervals where a row has several seeds, and the paper's ordering (the whole `L_align`
/// lowest) with its verdicts.
pub fn a2_markdown(
    protocols: &[&str],
    rows: &[Vec<Seeded>],
    references: &[Vec<(String, BTreeMap<String, Stat>)>],
) -> String {
    let mut out = String::from("### Table A2: the mapper's loss terms (from 2D input)\n");
    for (p, name) in protocols.iter().enumerate() {
        let table = rows[p]
            .iter()
            .map(|r| (r.name.clone(), &r.columns))
            .chain(references[p].iter().map(|(n, c)| (n.clone(), c)));
        out.push_str(&format!(
            "\n{name}:\n\n{}{}\n",
            seeds::basis(&rows[p]),
            stat_table(table, &EIGHT_COLUMNS)
        ));
        out.push_str(&seeds::sampling_table(name, &rows[p], &EIGHT_COLUMNS));
        if let Some(full) = rows[p].iter().find(|r| r.name == FULL_ALIGN) {
            let ablations: Vec<&Seeded> = rows[p]
                .iter()
                .filter(|r| r.name.starts_with("w/o"))
                .collect();
            out.push_str(&format!(
                "Orderings of the paper ({name}; the whole L_align lowest):\n\n{}",
                seeds::verdict_lines(full, &ablations, &CONTROL_COLUMNS)
            ));
        }
    }
    out
}

/// Table A2 from the runs' Average and Cross reports; runs of the same row (training seeds)
/// are one row over their seeds.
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
            let seen = alignments.iter().any(|(o, _, _)| *o == order);
            if let (0, Some(a), false) = (p, &r.alignment, seen) {
                alignments.push((order, format!("{name}, {protocol} protocol"), *a));
            }
        }
        rows.push((order, name, cols));
    }
    rows.sort_by_key(|r| r.0);
    let per_protocol = (0..protocols.len())
        .map(|p| {
            seeds::across_seeds(
                rows.iter()
                    .map(|(_, n, c)| (n.clone(), c[p].clone()))
                    .collect(),
            )
        })
        .collect::<Result<Vec<_>>>()?;
    let mut md = a2_markdown(&protocols, &per_protocol, &references);
    alignments.sort_by_key(|a| a.0);
    for (_, name, a) in alignments {
        md.push_str(&format!(
            "\n### Alignment of the 2D tokens with the 3D ones: {name}\n\n{}",
            a.markdown()
        ));
    }
    Ok(md)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_over_seeds_get_their_interval_their_sampling_table_and_verdicts() {
        let cell = |mean: f64| {
            let stat = Stat { mean, ci95: 0.001 };
            [("avg_err_3d".to_string(), stat)]
                .into_iter()
                .collect::<BTreeMap<_, _>>()
        };
        let rows = seeds::across_seeds(vec![
            (FULL_ALIGN.to_string(), cell(0.160)),
            ("w/o L_match".to_string(), cell(0.190)),
            ("w/o L_recon".to_string(), cell(0.161)),
            (FULL_ALIGN.to_string(), cell(0.162)),
            ("w/o L_match".to_string(), cell(0.192)),
            ("w/o L_recon".to_string(), cell(0.163)),
            (FULL_ALIGN.to_string(), cell(0.161)),
            ("w/o L_match".to_string(), cell(0.191)),
            ("w/o L_recon".to_string(), cell(0.159)),
        ])
        .unwrap();
        let md = a2_markdown(&["Average"], &[rows], &[Vec::new()]);
        assert!(md.contains("n = 3 training seeds per row"), "{md}");
        assert!(
            md.contains("Average: within-run sampling intervals"),
            "{md}"
        );
        assert!(
            md.contains("Avg.Err-3D: Ours (mapper, full L_align) < w/o L_match: **holds**"),
            "{md}"
        );
        assert!(
            md.contains("Avg.Err-3D: Ours (mapper, full L_align) < w/o L_recon: **tie**"),
            "{md}"
        );
    }
}
