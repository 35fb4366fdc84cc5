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
                .map(|(x, y)| (x, y.log10()))
                .collect()
        })
        .collect();
    let all = || kept.iter().flatten();
    let x_max = all().map(|p| p.0).fold(1.0f64, f64::max);
    let x_min = all().map(|p| p.0).fold(x_max, f64::min).min(0.0);
    let y_min = all().map(|p| p.1).fold(f64::INFINITY, f64::min);
    let y_max = all().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max);
    let (y_min, y_max) = log_y_range(y_min, y_max);
    crate::png::draw_png(path, (900, 560), |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(title, ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(x_min..x_max, y_min..y_max)?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc("value (log)")
            .y_labels(8)
            .y_label_formatter(&log_label)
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

/// The y range of a log chart whose `log10` values lie in `[lo, hi]`, with a factor of 1.25 of
/// margin either side; `(-3, 0)` without values. The chart draws `log10(y)` on a linear axis
/// labelled with `10^v`, so that a range inside one decade still gets its labels (plotters
/// labels its own log axis at powers of ten only).
fn log_y_range(lo: f64, hi: f64) -> (f64, f64) {
    if !(lo.is_finite() && hi.is_finite() && hi >= lo) {
        return (-3.0, 0.0);
    }
    let margin = 1.25f64.log10();
    (lo - margin, hi + margin)
}

/// A label for the log axis position `v` (`10^v`, three significant digits).
fn log_label(v: &f64) -> String {
    let y = 10f64.powf(*v);
    let digits = (2 - y.log10().floor() as i32).max(0) as usize;
    format!("{y:.digits$}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_log_axis_spans_its_values_and_labels_them_in_their_units() {
        let (a, b) = log_y_range(0.17f64.log10(), 0.35f64.log10());
        assert!(10f64.powf(a) < 0.17 && 10f64.powf(b) > 0.35, "{a}..{b}");
        assert_eq!(log_y_range(f64::INFINITY, f64::NEG_INFINITY), (-3.0, 0.0));
        assert_eq!(log_label(&0.25f64.log10()), "0.250");
        assert_eq!(log_label(&3f64.log10()), "3.00");
        assert_eq!(log_label(&1234f64.log10()), "1234");
        assert_eq!(log_label(&-3.0), "0.00100");
    }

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
