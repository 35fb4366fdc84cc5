//! `s2a tables`: the paper's Table 2 shape from `s2a evaluate` reports: one row per control
//! run plus the MLD without control, keypose MPJPE-3D and trajectory Avg.Err-3D in metres.

use std::path::PathBuf;

use anyhow::Result;

use crate::artifacts::{ConditionErrors, EvaluationReport, read_config, write_file};

/// `s2a tables` arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct TablesArgs {
    /// Markdown file to write (also printed).
    #[arg(long)]
    pub out: PathBuf,
    /// Report name inside each run (`eval_<protocol>_<split>.json`).
    #[arg(long, default_value = "eval_average_test.json")]
    pub report: String,
    /// `train-control` runs, each evaluated with `s2a evaluate`.
    #[arg(required = true)]
    pub runs: Vec<PathBuf>,
}

/// Row name of a run: its variant, and "w/o L_key & L_tr" when both weights are 0.
fn row_name(run: &std::path::Path) -> Result<String> {
    let c = read_config(run, "train-control")?;
    let mut name = match c.control.variant {
        model::ControlVariant::Full => "Ours (trajectory ControlNet + keypose adapter)",
        model::ControlVariant::SingleControlNet => "Single ControlNet",
        model::ControlVariant::DoubleControlNet => "Double ControlNet",
        model::ControlVariant::GlobalKeypose => "Global keypose",
    }
    .to_string();
    if c.control_loss.trajectory == 0.0 && c.control_loss.keypose == 0.0 {
        name.push_str(", w/o L_key & L_tr");
    }
    Ok(name)
}

impl TablesArgs {
    /// Runs `s2a tables`.
    pub fn run(&self) -> Result<()> {
        let mut rows = Vec::new();
        let mut baseline = None;
        for run in &self.runs {
            let r = EvaluationReport::read(&run.join(&self.report))?;
            let errors = |e: &ConditionErrors| [e.keypose_mpjpe_3d_m, e.trajectory_error_3d_m];
            baseline.get_or_insert((
                errors(&r.mld_without_control),
                errors(&r.vae_reconstruction),
                r.controlled.samples as u64,
            ));
            rows.push((row_name(run)?, errors(&r.controlled)));
        }
        let (base, floor, n) = baseline.unwrap_or(([f64::NAN; 2], [f64::NAN; 2], 0));
        let md = md_table(&rows, base, floor, n, &self.report);
        write_file(&self.out, md.as_bytes())?;
        print!("{md}");
        Ok(())
    }
}

/// The Markdown table of `rows` (name, `[keypose, trajectory]` errors) against the MLD without
/// control `base` and the VAE floor `floor`, for `n` cases of `report`.
fn md_table(
    rows: &[(String, [f64; 2])],
    base: [f64; 2],
    floor: [f64; 2],
    n: u64,
    report: &str,
) -> String {
    let cell = |v: [f64; 2], i: usize| {
        let closed = 100.0 * (base[i] - v[i]) / (base[i] - floor[i]);
        format!(
            "{:.4} ({:+.0}%, {closed:.0}%)",
            v[i],
            100.0 * (v[i] / base[i] - 1.0)
        )
    };
    let mut md = format!(
        "| method | keypose MPJPE-3D (m) ↓ | trajectory Avg.Err-3D (m) ↓ |\n|---|---|---|\n| MLD without control | {:.4} | {:.4} |\n",
        base[0], base[1]
    );
    for (name, v) in rows {
        md.push_str(&format!("| {name} | {} | {} |\n", cell(*v, 0), cell(*v, 1)));
    }
    md.push_str(&format!(
        "| ground truth through the VAE (floor) | {:.4} | {:.4} |\n",
        floor[0], floor[1]
    ));
    md.push_str(&format!(
        "\n{n} evaluation cases per row ({report}). In brackets: the change against the MLD without control, and the share of the gap between it and the floor that the row closes.\n"
    ));
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_show_the_change_and_the_share_of_the_gap_to_the_floor() {
        let rows = vec![("Ours".to_string(), [0.075, 0.25])];
        let md = md_table(&rows, [0.1, 0.4], [0.05, 0.1], 7, "r.json");
        assert!(
            md.contains("| Ours | 0.0750 (-25%, 50%) | 0.2500 (-38%, 50%) |"),
            "{md}"
        );
        assert!(md.contains("| ground truth through the VAE (floor) | 0.0500 | 0.1000 |"));
        assert!(md.contains("7 evaluation cases per row (r.json)"));
    }
}
