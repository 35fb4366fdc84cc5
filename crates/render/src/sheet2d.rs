//! Storyboard-style 2D sheets: each panel shows one projected keypose as a stick figure and
//! the projected joint trajectories as green polylines ending in a dot, fitted to the panel
//! (picture y up), optionally over a projected motion (grey poses, orange joint paths). Rows are
//! samples; columns are variants of the same sample (for example clean and augmented views, or
//! the motions of several generators from the same sketch).

use std::path::Path;

use anyhow::Result;
use motion::skeleton::{JOINTS, PARENTS};
use plotters::prelude::*;

use crate::filmstrip::colour;
use crate::fit::Fit;

/// One panel: a title, a 2D keypose and trajectories (joint, points in order).
#[derive(Debug, Clone)]
pub struct Panel2d {
    /// Text over the panel.
    pub title: String,
    /// Keypose, picture-plane coordinates (y up).
    pub keypose: [[f32; 2]; JOINTS],
    /// Where the keypose sits relative to the trajectories: it is drawn with its root at
    /// this point (the root's trajectory position on the keypose frame, say).
    pub keypose_at: [f32; 2],
    /// Trajectories: joint index and its points.
    pub trajectories: Vec<(usize, Vec<[f32; 2]>)>,
    /// A projected motion drawn beneath the sketch, picture-plane coordinates (empty: none):
    /// five of its poses in grey and the path of each trajectory joint in orange.
    pub motion: Vec<[[f32; 2]; JOINTS]>,
}

const PANEL: u32 = 230;
const TITLE_H: u32 = 22;
const MARGIN: f32 = 14.0;

/// Draws `rows` of panels (all rows as long as the longest) into a PNG at `path`, atomically.
pub fn sheet_2d(rows: &[Vec<Panel2d>], path: &Path) -> Result<()> {
    let cols = rows.iter().map(Vec::len).max().unwrap_or(1).max(1) as u32;
    let size = (PANEL * cols, (PANEL + TITLE_H) * rows.len().max(1) as u32);
    crate::png::draw_png(path, size, |root| {
        for (r, row) in rows.iter().enumerate() {
            for (c, panel) in row.iter().enumerate() {
                let (x0, y0) = (
                    (c as u32 * PANEL) as i32,
                    (r as u32 * (PANEL + TITLE_H)) as i32,
                );
                draw_panel(root, panel, x0, y0)?;
            }
        }
        Ok(())
    })
}

fn draw_panel(
    root: &DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>,
    panel: &Panel2d,
    x0: i32,
    y0: i32,
) -> Result<()> {
    let font = ("sans-serif", 14).into_font().color(&BLACK);
    root.draw(&Text::new(panel.title.clone(), (x0 + 6, y0 + 4), font))?;
    let placed: Vec<[f32; 2]> = panel
        .keypose
        .iter()
        .map(|p| {
            [
                p[0] - panel.keypose[0][0] + panel.keypose_at[0],
                p[1] - panel.keypose[0][1] + panel.keypose_at[1],
            ]
        })
        .collect();
    let all = placed
        .iter()
        .chain(panel.trajectories.iter().flat_map(|(_, t)| t.iter()))
        .chain(panel.motion.iter().flatten());
    let fit = Fit::new(all, (x0, y0 + TITLE_H as i32), PANEL, MARGIN);
    let px = |p: [f32; 2]| fit.px(p);
    root.draw(&Rectangle::new(
        [
            (x0 + 2, y0 + TITLE_H as i32),
            (x0 + PANEL as i32 - 2, y0 + (PANEL + TITLE_H) as i32 - 2),
        ],
        RGBColor(220, 220, 220),
    ))?;
    draw_motion(root, &panel.motion, &panel.trajectories, &px)?;
    let green = RGBColor(20, 160, 60);
    for (_, t) in &panel.trajectories {
        root.draw(&PathElement::new(
            t.iter().map(|&p| px(p)).collect::<Vec<_>>(),
            green.stroke_width(2),
        ))?;
        if let Some(&last) = t.last() {
            root.draw(&Circle::new(px(last), 4, green.filled()))?;
        }
    }
    for j in 1..JOINTS {
        let parent = PARENTS[j] as usize;
        root.draw(&PathElement::new(
            vec![px(placed[parent]), px(placed[j])],
            colour(j).stroke_width(2),
        ))?;
    }
    for &p in &placed {
        root.draw(&Circle::new(px(p), 2, RGBColor(200, 30, 30).filled()))?;
    }
    Ok(())
}

/// Orange of the projected motion's joint paths.
const MOTION_ORANGE: RGBColor = RGBColor(230, 120, 20);

/// Five evenly spaced poses of `motion` in grey, then the path of every joint of
/// `trajectories` through all of its frames in orange.
fn draw_motion(
    root: &DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>,
    motion: &[[[f32; 2]; JOINTS]],
    trajectories: &[(usize, Vec<[f32; 2]>)],
    px: &dyn Fn([f32; 2]) -> (i32, i32),
) -> Result<()> {
    if motion.is_empty() {
        return Ok(());
    }
    let grey = RGBColor(175, 175, 175);
    for k in 0..5 {
        let pose = &motion[k * (motion.len() - 1) / 4];
        for j in 1..JOINTS {
            let parent = PARENTS[j] as usize;
            root.draw(&PathElement::new(
                vec![px(pose[parent]), px(pose[j])],
                grey.stroke_width(1),
            ))?;
        }
    }
    for (j, _) in trajectories {
        let path: Vec<_> = motion.iter().map(|p| px(p[*j])).collect();
        root.draw(&PathElement::new(path, MOTION_ORANGE.stroke_width(2)))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_panels() {
        let keypose: [[f32; 2]; JOINTS] =
            std::array::from_fn(|j| [0.03 * (j % 4) as f32, 0.07 * j as f32]);
        let panel = Panel2d {
            title: "kick".into(),
            keypose,
            keypose_at: [0.0, 1.0],
            trajectories: vec![(
                10,
                (0..10).map(|i| [0.1 * i as f32, 0.05 * i as f32]).collect(),
            )],
            motion: Vec::new(),
        };
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sheet.png");
        sheet_2d(&[vec![panel.clone(), panel.clone()]], &path).unwrap();
        let img = image::open(&path).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), (2 * PANEL, PANEL + TITLE_H));
        let green = img.pixels().filter(|p| p.0 == [20, 160, 60]).count();
        assert!(green > 50, "trajectory drawn ({green} px)");
        // with a motion beneath, its joint path shows in orange
        let moving = Panel2d {
            motion: (0..12)
                .map(|f| std::array::from_fn(|j| [0.5 - 0.04 * f as f32, 0.07 * j as f32]))
                .collect(),
            ..panel
        };
        sheet_2d(&[vec![moving]], &path).unwrap();
        let img = image::open(&path).unwrap().to_rgb8();
        let orange = img.pixels().filter(|p| p.0 == [230, 120, 20]).count();
        assert!(orange > 50, "motion path drawn ({orange} px)");
    }
}
