//! A run's metrics tables (`metrics.csv`, `validation.csv`).

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result};

/// A table of numeric rows with a `step` first column, written as CSV.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    /// Column names.
    pub header: Vec<String>,
    /// Rows (first entry: step).
    pub rows: Vec<Vec<f64>>,
}

impl Table {
    pub(super) fn new(header: Vec<String>) -> Self {
        Self {
            header,
            rows: Vec::new(),
        }
    }

    pub(super) fn to_csv(&self) -> String {
        let mut s = self.header.join(",");
        s.push('\n');
        for r in &self.rows {
            let cells: Vec<String> = r.iter().map(|v| v.to_string()).collect();
            let _ = writeln!(s, "{}", cells.join(","));
        }
        s
    }

    /// Reads `path` keeping rows with step ≤ `max_step`; a missing file gives no rows.
    pub(super) fn read_until(path: &Path, header: Vec<String>, max_step: usize) -> Result<Self> {
        let mut table = Self::new(header);
        if !path.exists() {
            return Ok(table);
        }
        let mut reader = csv::Reader::from_path(path)
            .with_context(|| format!("{}: cannot read", path.display()))?;
        for (i, rec) in reader.records().enumerate() {
            let rec = rec.with_context(|| format!("{}: row {}", path.display(), i + 2))?;
            let row = rec
                .iter()
                .map(|c| c.parse::<f64>())
                .collect::<std::result::Result<Vec<f64>, _>>()
                .with_context(|| format!("{}: row {} is not numeric", path.display(), i + 2))?;
            if row.first().is_some_and(|&s| s <= max_step as f64) {
                table.rows.push(row);
            }
        }
        Ok(table)
    }

    /// Column `name` as `(step, value)` points.
    pub fn series(&self, name: &str) -> Vec<(f64, f64)> {
        let Some(c) = self.header.iter().position(|h| h == name) else {
            return Vec::new();
        };
        self.rows.iter().map(|r| (r[0], r[c])).collect()
    }
}
