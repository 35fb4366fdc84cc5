//! Table A3: generation from 2D input without inference guidance, with first-order and with
//! second-order guidance, beside the paper's values. Several runs are training seeds of the
//! same mapper: each row is then its mean over them ([`crate::tables::seeds`]).

use std::path::PathBuf;

use anyhow::Result;

use crate::shared::artifacts::{EvaluationReport, stat_table};
use crate::tables::paper::{A3_ROWS, CONTROL_COLUMNS, EIGHT_COLUMNS, paper_row};
use crate::tables::seeds::{self, Seeded};

/// Table A3 from each run's three reports per protocol, with the paper's rows and the
/// paper's ordering (second order below first, first below none).
pub fn table_a3(runs: &[PathBuf], split: &str) -> Result<String> {
    let mut out = String::from(
        "### Table A3: inference guidance (from 2D input; ours, then the paper's HumanML3D values)\n",
    );
    for (p, protocol) in ["average", "cross"].into_iter().enumerate() {
        let mut rows = Vec::new();
        for (suffix, name, _) in A3_ROWS {
            for run in runs {
                let file = format!("eval_{protocol}_{}{suffix}.json", split);
                let r = EvaluationReport::read(&run.join(&file))?;
                if r.conditions != model::ConditionSource::TwoD {
                    anyhow::bail!(
                        "{}: generated from {} conditions; Table A3 needs 2D input",
                        run.join(&file).display(),
                        r.conditions.name()
                    );
                }
                let columns = r.columns.get(&r.variant).cloned().unwrap_or_default();
                rows.push((name.to_string(), columns));
            }
        }
        let ours = seeds::across_seeds(rows)?;
        let paper: Vec<_> = A3_ROWS
            .iter()
            .map(|(_, name, values)| (format!("paper: {name}"), paper_row(values[p])))
            .collect();
        let table = ours
            .iter()
            .map(|r| (r.name.clone(), &r.columns))
            .chain(paper.iter().map(|(n, c)| (n.clone(), c)));
        let title = ["Average", "Cross"][p];
        out.push_str(&format!(
            "\n{title}:\n\n{}{}\n{}{}",
            seeds::basis(&ours),
            stat_table(table, &EIGHT_COLUMNS),
            seeds::sampling_table(title, &ours, &EIGHT_COLUMNS),
            orderings(title, &ours)
        ));
    }
    Ok(out)
}

/// The paper's ordering of the guidance rows `[none, first, second]`: second below first and
/// below none, first below none.
fn orderings(title: &str, rows: &[Seeded]) -> String {
    let [none, first, second] = [0, 1, 2].map(|k| rows.get(k));
    let (Some(none), Some(first), Some(second)) = (none, first, second) else {
        return String::new();
    };
    format!(
        "Orderings of the paper ({title}; more guidance lower):\n\n{}{}",
        seeds::verdict_lines(second, &[first, none], &CONTROL_COLUMNS),
        seeds::verdict_lines(first, &[none], &CONTROL_COLUMNS)
    )
}
