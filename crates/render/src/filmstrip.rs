//! Skeleton filmstrips: each row shows evenly spaced frames of one clip as stick figures in a
//! three-quarter side view (the clip's initial facing points right and slightly towards the
//! viewer), each figure centred in its cell over a ground line. Left limbs blue, right red.

use std::path::Path;

use anyhow::Result;
use motion::quat::{qrot, yaw};
use motion::skeleton::{LEFT_CHAIN, PARENTS, Pose, RIGHT_CHAIN};
use plotters::prelude::*;

/// One row: a label and the clip's joints `[T][22][3]` (y up, metres).
#[derive(Debug, Clone)]
pub struct FilmstripRow {
    /// Text drawn at the left of the row.
    pub label: String,
    /// The clip.
    pub joints: Vec<Pose>,
}

const LABEL_W: u32 = 170;
const CELL_W: u32 = 110;
const CELL_H: u32 = 150;
const PIXELS_PER_M: f32 = 62.0;

/// Initial facing of a clip (rad about +Y; 0 faces +Z), from the hips and shoulders of frame 0.
fn initial_heading(pose: &Pose) -> f32 {
    let across = [
        pose[1][0] - pose[2][0] + pose[16][0] - pose[17][0],
        0.0,
        pose[1][2] - pose[2][2] + pose[16][2] - pose[17][2],
    ];
    across[2].atan2(-across[0])
}

/// Left limbs blue, right red, the rest dark grey.
pub(crate) fn colour(joint: usize) -> RGBColor {
    if LEFT_CHAIN.contains(&joint) {
        RGBColor(40, 90, 200)
    } else if RIGHT_CHAIN.contains(&joint) {
        RGBColor(200, 50, 40)
    } else {
        RGBColor(50, 50, 50)
    }
}

/// Draws `rows` with `frames` figures each into a PNG at `path` (written atomically).
pub fn filmstrip(rows: &[FilmstripRow], frames: usize, path: &Path) -> Result<()> {
    let frames = frames.max(2);
    let size = (
        LABEL_W + CELL_W * frames as u32,
        CELL_H * rows.len().max(1) as u32,
    );
    crate::png::draw_png(path, size, |root| {
        for (r, row) in rows.iter().enumerate() {
            let Some(first) = row.joints.first() else {
                continue;
            };
            let y0 = (r as u32 * CELL_H) as i32;
            let font = ("sans-serif", 17).into_font().color(&BLACK);
            root.draw(&Text::new(
                row.label.clone(),
                (10, y0 + CELL_H as i32 / 2 - 8),
                font,
            ))?;
            let view = yaw(std::f32::consts::FRAC_PI_2 - 0.5 - initial_heading(first));
            let ground = y0 + CELL_H as i32 - 14;
            for k in 0..frames {
                let pose = &row.joints[k * (row.joints.len() - 1) / (frames - 1)];
                let centre = qrot(view, pose[0])[0];
                let x0 = (LABEL_W + k as u32 * CELL_W) as i32;
                let px = |p: [f32; 3]| {
                    let q = qrot(view, p);
                    let x = x0 + CELL_W as i32 / 2 + ((q[0] - centre) * PIXELS_PER_M) as i32;
                    (x, ground - (q[1] * PIXELS_PER_M) as i32)
                };
                root.draw(&PathElement::new(
                    vec![(x0 + 6, ground), (x0 + CELL_W as i32 - 6, ground)],
                    RGBColor(170, 170, 170),
                ))?;
                for j in 1..pose.len() {
                    let parent = PARENTS[j] as usize;
                    let style = colour(j).stroke_width(3);
                    root.draw(&PathElement::new(
                        vec![px(pose[parent]), px(pose[j])],
                        style,
                    ))?;
                }
                root.draw(&Circle::new(px(pose[15]), 6, colour(15).filled()))?;
            }
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_figures_and_labels() {
        let pose: Pose = std::array::from_fn(|j| [0.05 * (j % 3) as f32, 0.08 * j as f32, 0.0]);
        let rows = vec![
            FilmstripRow {
                label: "walk".into(),
                joints: vec![pose; 10],
            },
            FilmstripRow {
                label: "jump".into(),
                joints: vec![pose; 3],
            },
        ];
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("strip.png");
        filmstrip(&rows, 4, &path).unwrap();
        let img = image::open(&path).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), (LABEL_W + 4 * CELL_W, 2 * CELL_H));
        let inked = |x0: u32, x1: u32, y0: u32, y1: u32| {
            (x0..x1)
                .flat_map(|x| (y0..y1).map(move |y| (x, y)))
                .filter(|&(x, y)| img.get_pixel(x, y).0 != [255, 255, 255])
                .count()
        };
        assert!(inked(0, LABEL_W, 0, CELL_H) > 50, "label drawn");
        assert!(
            inked(LABEL_W, LABEL_W + CELL_W, 0, CELL_H) > 100,
            "figure drawn"
        );
        assert_eq!(
            std::fs::read_dir(dir.path()).unwrap().count(),
            1,
            "no temporary file left"
        );
    }
}
