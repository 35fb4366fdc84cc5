//! Tables 2 (the generator variants) and A1 (the full method with and without the condition
//! losses) from `s2a evaluate` reports of train-control runs, in the six columns of both.

use std::collections::BTreeMap;

use anyhow::Result;

use crate::shared::artifacts::{read_config, stat_table};
use crate::shared::columns::Stat;
use crate::tables::paper::SIX_COLUMNS;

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
    pub fn of(run: &std::path::Path, columns: BTreeMap<String, Stat>) -> Result<Self> {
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
