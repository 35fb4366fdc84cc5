//! Rows trained with several seeds, one row each. A cell is the mean over the seeds of each
//! run's mean, with the 95 % Student-t interval over the seeds: the interval a reviewer asks
//! of an ordering. Each run's own sampling interval (over its replications) is kept apart,
//! averaged over the seeds, for a second table. An ordering then holds only where the
//! across-seed intervals are apart ([`eval::Verdict`]).

use std::collections::BTreeMap;

use anyhow::Result;

use crate::shared::artifacts::stat_table;
use crate::shared::columns::Stat;

/// One row over its seeds.
#[derive(Debug, Clone)]
pub struct Seeded {
    /// The row's name.
    pub name: String,
    /// Training seeds behind it.
    pub seeds: usize,
    /// Per column: one run's mean and sampling interval (one seed), or the mean over the
    /// seeds with the Student-t interval over them.
    pub columns: BTreeMap<String, Stat>,
    /// Per column: the same mean, with the mean over the seeds of each run's own sampling
    /// interval.
    pub sampling: BTreeMap<String, Stat>,
}

/// `rows` (name, columns; one training seed each) grouped by name in first-appearance order.
pub fn across_seeds(rows: Vec<(String, BTreeMap<String, Stat>)>) -> Result<Vec<Seeded>> {
    let mut groups: Vec<(String, Vec<BTreeMap<String, Stat>>)> = Vec::new();
    for (name, columns) in rows {
        match groups.iter_mut().find(|g| g.0 == name) {
            Some(g) => g.1.push(columns),
            None => groups.push((name, vec![columns])),
        }
    }
    groups
        .into_iter()
        .map(|(name, runs)| {
            let (mut columns, mut sampling) = (BTreeMap::new(), BTreeMap::new());
            for column in runs[0].keys() {
                let stats: Vec<Stat> = runs.iter().filter_map(|r| r.get(column).copied()).collect();
                if stats.len() < runs.len() {
                    continue;
                }
                let means: Vec<f64> = stats.iter().map(|s| s.mean).collect();
                let across = match runs.len() {
                    1 => stats[0],
                    _ => Stat::of_with(&means, eval::IntervalMethod::StudentT)?,
                };
                let within = stats.iter().map(|s| s.ci95).sum::<f64>() / stats.len() as f64;
                columns.insert(column.clone(), across);
                sampling.insert(
                    column.clone(),
                    Stat {
                        mean: across.mean,
                        ci95: within,
                    },
                );
            }
            Ok(Seeded {
                name,
                seeds: runs.len(),
                columns,
                sampling,
            })
        })
        .collect()
}

/// What a table's rows rest on, as the line under its header.
pub fn basis<'r>(rows: impl IntoIterator<Item = &'r Seeded>) -> String {
    match rows.into_iter().map(|r| r.seeds).max().unwrap_or(1) {
        1 => "One training run per row: mean ± 95 % CI over its sampling replications.\n\n".into(),
        n => format!(
            "Mean over n = {n} training seeds per row (rows trained fewer times say so by their \
             own interval) ± 95 % Student-t interval over the seeds. The runs' own sampling \
             intervals are in the table after it.\n\n"
        ),
    }
}

/// The second table of rows trained with several seeds: each cell the mean over the seeds,
/// ± the mean of the runs' own 95 % sampling intervals. Empty where every row has one seed
/// (its table already shows that interval).
pub fn sampling_table<'r>(
    title: &str,
    rows: impl IntoIterator<Item = &'r Seeded> + Clone,
    columns: &[&str],
) -> String {
    if rows.clone().into_iter().all(|r| r.seeds == 1) {
        return String::new();
    }
    let table = rows.into_iter().map(|r| (r.name.clone(), &r.sampling));
    format!(
        "{title}: within-run sampling intervals (mean ± the seeds' mean 95 % CI over their \
         replications)\n\n{}\n",
        stat_table(table, columns)
    )
}

/// The verdict on "`best` is lower than each of `others`" in each of `columns` (key, label):
/// one line each, holds where the intervals are apart, fails where apart the wrong way, else
/// tie.
pub fn verdict_lines(best: &Seeded, others: &[&Seeded], columns: &[(&str, &str)]) -> String {
    let mut out = String::new();
    for other in others {
        for (column, label) in columns {
            let (Some(a), Some(b)) = (best.columns.get(*column), other.columns.get(*column)) else {
                continue;
            };
            let verdict = eval::Verdict::of((*a).into(), (*b).into());
            out.push_str(&format!(
                "- {label}: {} < {}: **{}** ({:.4} ± {:.4} against {:.4} ± {:.4})\n",
                best.name,
                other.name,
                verdict.name(),
                a.mean,
                a.ci95,
                b.mean,
                b.ci95
            ));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(name: &str, mean: f64, ci95: f64) -> (String, BTreeMap<String, Stat>) {
        let columns = [("avg_err_3d".to_string(), Stat { mean, ci95 })];
        (name.to_string(), columns.into_iter().collect())
    }

    #[test]
    fn seeds_give_a_t_interval_the_sampling_apart_and_verdicts() {
        let rows = across_seeds(vec![
            row("Ours", 0.20, 0.002),
            row("w/o L_match", 0.25, 0.004),
            row("Ours", 0.21, 0.004),
            row("w/o L_match", 0.26, 0.002),
        ])
        .unwrap();
        assert_eq!(rows.len(), 2);
        let (ours, other) = (&rows[0], &rows[1]);
        assert_eq!((ours.name.as_str(), ours.seeds), ("Ours", 2));
        // two seeds 0.20, 0.21: mean 0.205, s = 0.00707, t(0.975, 1) = 12.706
        let c = ours.columns["avg_err_3d"];
        assert!((c.mean - 0.205).abs() < 1e-12);
        assert!(
            (c.ci95 - 12.7062 * 0.0070711 / 2f64.sqrt()).abs() < 1e-4,
            "{c:?}"
        );
        assert!((ours.sampling["avg_err_3d"].ci95 - 0.003).abs() < 1e-12);
        // 0.205 ± 0.064 against 0.255 ± 0.064: a tie at n = 2, though each run's own
        // sampling intervals are far apart
        let v = verdict_lines(ours, &[other], &[("avg_err_3d", "Avg.Err-3D")]);
        assert!(v.contains("Avg.Err-3D: Ours < w/o L_match: **tie**"), "{v}");
        let second = sampling_table("Average", &rows, &["avg_err_3d"]);
        assert!(second.contains("| Ours | 0.2050 ± 0.0030 |"), "{second}");
        assert!(basis(&rows).contains("n = 2 training seeds"));
        // one seed: its own interval, no second table
        let one = across_seeds(vec![row("Ours", 0.2, 0.002)]).unwrap();
        assert_eq!(one[0].columns["avg_err_3d"].ci95, 0.002);
        assert!(sampling_table("Average", &one, &["avg_err_3d"]).is_empty());
        assert!(basis(&one).starts_with("One training run per row"));
    }
}
