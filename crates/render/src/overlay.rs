//! Trajectory overlays: each panel shows a generated 3D motion as a chronophotograph (stick
//! figures at evenly spaced frames, earlier ones paler) from a fixed elevated three-quarter
//! camera, with the 3D trajectory condition drawn over it in green and the generated path of
//! each conditioned joint in orange. Panels of one row share the camera and scale, so that
//! several generators of the same sample compare at a glance.

use std::path::Path;

use anyhow::Result;
use motion::skeleton::{JOINTS, PARENTS, Pose};
use plotters::prelude::*;

use crate::filmstrip::colour;
use crate::fit::Fit;

/// One panel: a title, a motion `[T][22][3]` (metres, y up, global placement) and the
/// trajectory condition as (joint, frame, position) triples.
#[derive(Debug, Clone)]
pub struct OverlayPanel {
    /// Text over the panel.
    pub title: String,
    /// The motion.
    pub motion: Vec<Pose>,
    /// The conditioned entries.
    pub condition: Vec<(usize, usize, [f32; 3])>,
}

const PANEL: u32 = 300;
const TITLE_H: u32 = 22;
const MARGIN: f32 = 16.0;
const GREEN: RGBColor = RGBColor(20, 160, 60);
const ORANGE: RGBColor = RGBColor(240, 140, 0);

/// The camera: yaw 35° about +Y, then a 25° downward pitch; orthographic.
fn project(p: [f32; 3]) -> [f32; 2] {
    let (sy, cy) = 35f32.to_radians().sin_cos();
    let (sp, cp) = 25f32.to_radians().sin_cos();
    let x = cy * p[0] + sy * p[2];
    let z = -sy * p[0] + cy * p[2];
    [x, cp * p[1] - sp * z]
}

/// `c` blended towards white by `1 − strength`.
fn pale(c: RGBColor, strength: f64) -> RGBColor {
    let mix = |v: u8| (255.0 - (255.0 - v as f64) * strength) as u8;
    RGBColor(mix(c.0), mix(c.1), mix(c.2))
}

/// Draws `rows` of panels, `figures` stick figures per motion, into a PNG at `path`
/// (written atomically).
pub fn trajectory_overlay(rows: &[Vec<OverlayPanel>], figures: usize, path: &Path) -> Result<()> {
    let cols = rows.iter().map(Vec::len).max().unwrap_or(1).max(1) as u32;
    let size = (PANEL * cols, (PANEL + TITLE_H) * rows.len().max(1) as u32);
    let figures = figures.max(1);
    crate::png::draw_png(path, size, |root| {
        for (r, row) in rows.iter().enumerate() {
            let y0 = (r as u32 * (PANEL + TITLE_H)) as i32;
            let points: Vec<[f32; 2]> = row
                .iter()
                .flat_map(|p| {
                    let motion = p.motion.iter().flatten().copied();
                    motion.chain(p.condition.iter().map(|c| c.2))
                })
                .map(project)
                .collect();
            for (c, panel) in row.iter().enumerate() {
                let x0 = (c as u32 * PANEL) as i32;
                let fit = Fit::new(&points, (x0, y0 + TITLE_H as i32), PANEL, MARGIN);
                draw_panel(root, panel, figures, &fit, (x0, y0))?;
            }
        }
        Ok(())
    })
}

fn draw_panel(
    root: &DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>,
    panel: &OverlayPanel,
    figures: usize,
    fit: &Fit,
    (x0, y0): (i32, i32),
) -> Result<()> {
    let font = ("sans-serif", 14).into_font().color(&BLACK);
    root.draw(&Text::new(panel.title.clone(), (x0 + 6, y0 + 4), font))?;
    root.draw(&Rectangle::new(
        [
            (x0 + 2, y0 + TITLE_H as i32),
            (x0 + PANEL as i32 - 2, y0 + (PANEL + TITLE_H) as i32 - 2),
        ],
        RGBColor(220, 220, 220),
    ))?;
    let px = |p: [f32; 3]| fit.px(project(p));
    let n = panel.motion.len();
    if n > 0 {
        for k in 0..figures {
            let f = if figures == 1 {
                n - 1
            } else {
                k * (n - 1) / (figures - 1)
            };
            let strength = 0.3 + 0.7 * (k + 1) as f64 / figures as f64;
            let pose = &panel.motion[f];
            for j in 1..JOINTS {
                let parent = PARENTS[j] as usize;
                root.draw(&PathElement::new(
                    vec![px(pose[parent]), px(pose[j])],
                    pale(colour(j), strength).stroke_width(2),
                ))?;
            }
        }
    }
    let mut joints: Vec<usize> = panel.condition.iter().map(|c| c.0).collect();
    joints.sort_unstable();
    joints.dedup();
    for &j in &joints {
        let mut entries: Vec<(usize, [f32; 3])> = panel
            .condition
            .iter()
            .filter(|c| c.0 == j)
            .map(|c| (c.1, c.2))
            .collect();
        entries.sort_by_key(|e| e.0);
        root.draw(&PathElement::new(
            entries.iter().map(|e| px(e.1)).collect::<Vec<_>>(),
            GREEN.stroke_width(4),
        ))?;
        let generated: Vec<(i32, i32)> = entries
            .iter()
            .filter(|e| e.0 < n)
            .map(|e| px(panel.motion[e.0][j]))
            .collect();
        root.draw(&PathElement::new(generated, ORANGE.stroke_width(2)))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_condition_and_generated_path() {
        let motion: Vec<Pose> = (0..20)
            .map(|f| {
                std::array::from_fn(|j| {
                    [
                        0.05 * f as f32 + 0.02 * (j % 3) as f32,
                        0.08 * j as f32,
                        0.0,
                    ]
                })
            })
            .collect();
        let condition: Vec<(usize, usize, [f32; 3])> = (0..20)
            .map(|f| (0, f, [0.05 * f as f32, 0.3, 0.4]))
            .collect();
        let panel = OverlayPanel {
            title: "walk".into(),
            motion,
            condition,
        };
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("overlay.png");
        trajectory_overlay(&[vec![panel.clone(), panel]], 4, &path).unwrap();
        let img = image::open(&path).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), (2 * PANEL, PANEL + TITLE_H));
        let count = |c: RGBColor| img.pixels().filter(|p| p.0 == [c.0, c.1, c.2]).count();
        assert!(count(GREEN) > 200, "condition drawn ({} px)", count(GREEN));
        assert!(
            count(ORANGE) > 100,
            "generated path drawn ({} px)",
            count(ORANGE)
        );
    }
}
