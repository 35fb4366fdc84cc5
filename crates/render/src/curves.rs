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

/// Radius in pixels of the dot that stands for a series of one point (no line to draw).
const DOT: i32 = 5;

/// Draws `series` on one log-y chart titled `title` into a PNG at `path` (atomic); a series
/// of one point is drawn as a dot.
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
            let drawn = match pts.as_slice() {
                [p] => chart.draw_series(std::iter::once(Circle::new(*p, DOT, colour.filled())))?,
                _ => chart
                    .draw_series(LineSeries::new(pts.iter().copied(), colour.stroke_width(2)))?,
            };
            drawn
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Pixels of `PALETTE[0]` in a chart of `points` alone.
    fn coloured_pixels(points: Vec<(f64, f64)>) -> usize {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("curves.png");
        let series = Series {
            name: "s".into(),
            points,
        };
        curves(&[series], "t", "x", &path).unwrap();
        let c = PALETTE[0];
        let img = image::open(&path).unwrap().to_rgb8();
        img.pixels().filter(|p| p.0 == [c.0, c.1, c.2]).count()
    }

    #[test]
    fn a_lone_point_is_drawn_like_a_line() {
        // the legend draws a short line of the colour in every chart
        let legend = coloured_pixels(vec![]);
        assert!(coloured_pixels(vec![(0.0, 0.5), (2.0, 0.2)]) > legend + 100);
        assert!(coloured_pixels(vec![(2.0, 0.25)]) > legend + 40);
    }
}
