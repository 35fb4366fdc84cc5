//! Table A3: generation from 2D input without inference guidance, with first-order and with
//! second-order guidance, beside the paper's values.

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::Result;

use crate::shared::artifacts::{EvaluationReport, stat_table};
use crate::shared::columns::Stat;
use crate::tables::paper::{A3_ROWS, EIGHT_COLUMNS, paper_row};

/// Table A3 from each run's three reports per protocol, with the paper's rows.
pub fn table_a3(runs: &[PathBuf], split: &str) -> Result<String> {
    let mut out = String::from(
        "### Table A3: inference guidance (from 2D input; ours, then the paper's HumanML3D values)\n",
    );
    for (p, protocol) in ["average", "cross"].into_iter().enumerate() {
        let mut rows: Vec<(String, BTreeMap<String, Stat>)> = Vec::new();
        for run in runs {
            for (suffix, name, _) in A3_ROWS {
                let file = format!("eval_{protocol}_{}{suffix}.json", split);
                let r = EvaluationReport::read(&run.join(&file))?;
                if r.conditions != model::ConditionSource::TwoD {
                    anyhow::bail!(
                        "{}: generated from {} conditions; Table A3 needs 2D input",
                        run.join(&file).display(),
                        r.conditions.name()
                    );
                }
                let label = match runs.len() {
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
