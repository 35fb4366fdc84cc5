//! Animated GIFs of a storyboard's animation: each frame is the canvas of the storyboard frame
//! its clip came from, with the stick figure seen through that frame's camera and the sketch
//! (keypose and trajectory strokes) drawn over it in pale colours.

use std::path::Path;

use anyhow::{Context, Result};
use motion::skeleton::{JOINTS, PARENTS};
use plotters::prelude::*;
use rayon::prelude::*;

use crate::filmstrip::colour;
use crate::palette::Palette;

/// What was sketched on one storyboard frame, in canvas pixels.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Sketch {
    /// The keypose's joints that were drawn.
    pub keypose: [Option<[f32; 2]>; JOINTS],
    /// Trajectory strokes, each a polyline.
    pub strokes: Vec<Vec<[f32; 2]>>,
}

/// One frame of the GIF.
#[derive(Debug, Clone, Copy)]
pub struct GifFrame<'a> {
    /// The figure's 22 joints in canvas pixels.
    pub pose: [[f32; 2]; JOINTS],
    /// The sketch of the clip this frame belongs to.
    pub sketch: &'a Sketch,
    /// The caption (clip number and action).
    pub label: &'a str,
}

const SKETCH: RGBColor = RGBColor(150, 200, 150);

/// Writes `frames` as an animated GIF of `size` pixels at `fps` to `path` (atomically:
/// drawn into a temporary file beside it, then renamed), looping. The frames are drawn, mapped
/// onto the one palette ([`crate::palette`]) and compressed in parallel, then written in order. Fails on an empty animation.
pub fn animated_gif(frames: &[GifFrame], size: (u32, u32), fps: f32, path: &Path) -> Result<()> {
    anyhow::ensure!(
        !frames.is_empty(),
        "{}: no frames to animate",
        path.display()
    );
    crate::font::ensure_registered()?;
    let tmp = crate::png::temp_beside(path, "gif");
    let delay = (100.0 / fps).round() as u16;
    let palette = Palette::fixed();
    let drawn = (|| -> Result<()> {
        let encoded: Vec<gif::Frame<'static>> = frames
            .par_iter()
            .map(|f| gif_frame(f, size, delay, &palette))
            .collect::<Result<_>>()?;
        let file = std::io::BufWriter::new(std::fs::File::create(&tmp)?);
        let table = palette.table();
        let mut encoder = gif::Encoder::new(file, size.0 as u16, size.1 as u16, &table)?;
        encoder.set_repeat(gif::Repeat::Infinite)?;
        for frame in &encoded {
            encoder.write_lzw_pre_encoded_frame(frame)?;
        }
        Ok(())
    })();
    if let Err(e) = drawn {
        let _ = std::fs::remove_file(&tmp);
        return Err(e.context(format!("{}: cannot write the GIF", path.display())));
    }
    std::fs::rename(&tmp, path).with_context(|| format!("{}: cannot write", path.display()))
}

/// One frame drawn into an RGB buffer of `size`, mapped onto `palette` and compressed, shown
/// `delay` hundredths of a second.
fn gif_frame(
    f: &GifFrame,
    size: (u32, u32),
    delay: u16,
    palette: &Palette,
) -> Result<gif::Frame<'static>> {
    let mut rgb = vec![255u8; (size.0 * size.1 * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area();
        draw_frame(&root, f)?;
        root.present()?;
    }
    let pixels = palette.indices(&rgb);
    let mut frame = gif::Frame::from_indexed_pixels(size.0 as u16, size.1 as u16, &pixels, None);
    frame.delay = delay;
    frame.make_lzw_pre_encoded();
    Ok(frame)
}

fn px(p: [f32; 2]) -> (i32, i32) {
    (p[0].round() as i32, p[1].round() as i32)
}

fn draw_frame<DB: DrawingBackend>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    f: &GifFrame,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    for stroke in &f.sketch.strokes {
        root.draw(&PathElement::new(
            stroke.iter().map(|&p| px(p)).collect::<Vec<_>>(),
            SKETCH.stroke_width(4),
        ))?;
    }
    for (j, &parent) in PARENTS.iter().enumerate().skip(1) {
        let parent = parent as usize;
        if let (Some(a), Some(b)) = (f.sketch.keypose[parent], f.sketch.keypose[j]) {
            root.draw(&PathElement::new(
                vec![px(a), px(b)],
                SKETCH.stroke_width(2),
            ))?;
        }
    }
    for (j, &parent) in PARENTS.iter().enumerate().skip(1) {
        let parent = parent as usize;
        let style = colour(j).stroke_width(3);
        root.draw(&PathElement::new(
            vec![px(f.pose[parent]), px(f.pose[j])],
            style,
        ))?;
    }
    root.draw(&Circle::new(px(f.pose[15]), 6, colour(15).filled()))?;
    let font = ("sans-serif", 18).into_font().color(&BLACK);
    root.draw(&Text::new(f.label.to_string(), (10, 8), font))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_palette_holds_every_colour_drawn() {
        let rgb = |c: RGBColor| [c.0, c.1, c.2];
        let mut drawn = vec![rgb(SKETCH), [0, 0, 0], [255, 255, 255]];
        drawn.extend((0..JOINTS).map(|j| rgb(colour(j))));
        for c in drawn {
            assert!(crate::palette::DRAWN.contains(&c), "{c:?}");
        }
    }

    #[test]
    fn every_frame_is_in_the_file_with_the_figure_and_the_sketch() {
        let sketch = Sketch {
            keypose: std::array::from_fn(|j| Some([40.0 + j as f32, 60.0])),
            strokes: vec![vec![[10.0, 100.0], [110.0, 100.0]]],
        };
        let frames: Vec<GifFrame> = (0..5)
            .map(|t| GifFrame {
                pose: std::array::from_fn(|j| [50.0 + 5.0 * t as f32, 20.0 + 4.0 * j as f32]),
                sketch: &sketch,
                label: "1: walk",
            })
            .collect();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.gif");
        animated_gif(&frames, (120, 120), 20.0, &path).unwrap();
        let file = std::fs::File::open(&path).unwrap();
        let mut options = gif::DecodeOptions::new();
        options.set_color_output(gif::ColorOutput::RGBA);
        let mut decoder = options.read_info(file).unwrap();
        let mut columns = Vec::new();
        while let Some(frame) = decoder.read_next_frame().unwrap() {
            assert_eq!((frame.width, frame.height), (120, 120));
            assert_eq!(frame.delay, 5, "1/20 s in hundredths");
            // the figure's column moves by 5 px a frame: its leftmost inked pixel in row 60 (the
            // pale sketch has no channel below 100)
            let row = 60 * 120 * 4;
            let dark = (0..120).find(|&x| {
                let p = &frame.buffer[row + 4 * x..row + 4 * x + 3];
                p.iter().any(|&c| c < 100)
            });
            columns.push(dark.expect("the figure is drawn"));
        }
        assert_eq!(columns.len(), 5);
        for w in columns.windows(2) {
            assert!((4..=6).contains(&(w[1] - w[0])), "{columns:?}");
        }
        // the sketch is drawn in its own colour
        assert!(columns[0] > 40, "{columns:?}");
        assert_eq!(
            std::fs::read_dir(dir.path()).unwrap().count(),
            1,
            "no temporary file"
        );
        let err = animated_gif(&[], (10, 10), 20.0, &path).unwrap_err();
        assert!(err.to_string().contains("no frames"), "{err}");
    }
}
