//! `s2a tables`: the paper's Table 2 shape from `s2a evaluate` reports: one row per control
//! run plus the MLD without control, keypose MPJPE-3D and trajectory Avg.Err-3D in metres.

use std::path::PathBuf;

use anyhow::{Context, Result};

use crate::config::ExperimentConfig;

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
    let c = ExperimentConfig::read(&run.join("config.toml"))?;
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
            let path = run.join(&self.report);
            let v: serde_json::Value = serde_json::from_slice(
                &std::fs::read(&path)
                    .with_context(|| format!("{}: run s2a evaluate first", path.display()))?,
            )
            .with_context(|| format!("{}: not an evaluation report", path.display()))?;
            let get = |who: &str, what: &str| v[who][what].as_f64().unwrap_or(f64::NAN);
            baseline.get_or_insert((
                get("mld_without_control", "keypose_mpjpe_3d_m"),
                get("mld_without_control", "trajectory_error_3d_m"),
                v["controlled"]["samples"].as_u64().unwrap_or(0),
            ));
            rows.push((
                row_name(run)?,
                get("controlled", "keypose_mpjpe_3d_m"),
                get("controlled", "trajectory_error_3d_m"),
            ));
        }
        let (bk, bt, n) = baseline.unwrap_or((f64::NAN, f64::NAN, 0));
        let mut md = format!(
            "| method | keypose MPJPE-3D (m) ↓ | trajectory Avg.Err-3D (m) ↓ |\n|---|---|---|\n| MLD without control | {bk:.4} | {bt:.4} |\n"
        );
        let change = |v: f64, base: f64| format!("{:+.0}%", 100.0 * (v / base - 1.0));
        for (name, k, t) in rows {
            md.push_str(&format!(
                "| {name} | {k:.4} ({}) | {t:.4} ({}) |\n",
                change(k, bk),
                change(t, bt)
            ));
        }
        md.push_str(&format!(
            "\n{n} evaluation cases per row ({}); in brackets the change against the MLD without control.\n",
            self.report
        ));
        crate::train::write_file(&self.out, md.as_bytes())?;
        print!("{md}");
        Ok(())
    }
}
