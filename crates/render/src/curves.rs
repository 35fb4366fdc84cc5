//! Line charts of training curves (loss against step, log-scaled y), one colour per series.

use std::path::Path;

use anyhow::Result;
use plotters::prelude::*;

/// One named curve: `(x, y)` points in order.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend text.
    pub name: String,
    /// Points; non-finite or non-positive `y` values are left out (log scale).
    pub points: Vec<(f64, f64)>,
}

const PALETTE: [RGBColor; 6] = [
    RGBColor(40, 90, 200),
    RGBColor(200, 50, 40),
    RGBColor(40, 150, 60),
    RGBColor(150, 80, 180),
    RGBColor(230, 140, 20),
    RGBColor(60, 60, 60),
];

/// Draws `series` on one log-y chart titled `title` into a PNG at `path` (atomic).
pub fn curves(series: &[Series], title: &str, x_label: &str, path: &Path) -> Result<()> {
    let kept: Vec<Vec<(f64, f64)>> = series
        .iter()
        .map(|s| {
            s.points
                .iter()
                .copied()
                .filter(|(x, y)| x.is_finite() && y.is_finite() && *y > 0.0)
                .collect()
        })
        .collect();
    let all = || kept.iter().flatten();
    let x_max = all().map(|p| p.0).fold(1.0f64, f64::max);
    let x_min = all().map(|p| p.0).fold(x_max, f64::min).min(0.0);
    let y_min = all().map(|p| p.1).fold(f64::INFINITY, f64::min);
    let y_max = all().map(|p| p.1).fold(0.0f64, f64::max);
    let (y_min, y_max) = if y_min.is_finite() && y_max > y_min {
        (y_min * 0.8, y_max * 1.25)
    } else {
        (1e-3, 1.0)
    };
    crate::png::draw_png(path, (900, 560), |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(title, ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(x_min..x_max, (y_min..y_max).log_scale())?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc("value (log)")
            .y_labels(8)
            .y_label_formatter(&|v| format!("{v:.3}"))
            .label_style(("sans-serif", 14))
            .draw()?;
        for (i, (s, pts)) in series.iter().zip(&kept).enumerate() {
            let colour = PALETTE[i % PALETTE.len()];
            chart
                .draw_series(LineSeries::new(pts.iter().copied(), colour.stroke_width(2)))?
                .label(s.name.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], colour));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 15))
            .draw()?;
        Ok(())
    })
}
