//! The animated GIF's one palette. Its frames are drawn in a few flat colours (the background,
//! the sketch, the figure's three chains, the caption), and only the caption is anti-aliased,
//! so a fixed palette holds every drawn colour exactly, and a colour cube and a grey ramp catch
//! the rest. Mapping a frame onto it is a lookup per new colour, where quantising each frame
//! (NeuQuant) cost most of the GIF's time.

use std::collections::HashMap;

/// The colours drawn exactly, as `[r, g, b]`.
pub(crate) const DRAWN: [[u8; 3]; 6] = [
    [255, 255, 255],
    [0, 0, 0],
    [150, 200, 150],
    [40, 90, 200],
    [200, 50, 40],
    [50, 50, 50],
];

/// A palette of at most 256 colours and the nearest entry of each colour met so far.
pub(crate) struct Palette {
    colours: Vec<[u8; 3]>,
}

impl Palette {
    /// [`DRAWN`], a 14-step grey ramp (the caption's edges), 5 steps from white to each of
    /// the other drawn colours, and a 6×6×6 cube: 256 entries.
    pub(crate) fn fixed() -> Self {
        let mut colours: Vec<[u8; 3]> = DRAWN.to_vec();
        let towards = |c: [u8; 3], steps: usize, i: usize| {
            let f = i as f32 / (steps + 1) as f32;
            c.map(|v| (255.0 + (v as f32 - 255.0) * f).round() as u8)
        };
        colours.extend((1..=14).map(|i| towards([0, 0, 0], 14, i)));
        for c in &DRAWN[2..] {
            colours.extend((1..=5).map(|i| towards(*c, 5, i)));
        }
        let level = |i: usize| (i * 51) as u8;
        for r in 0..6 {
            for g in 0..6 {
                colours.extend((0..6).map(|b| [level(r), level(g), level(b)]));
            }
        }
        debug_assert_eq!(colours.len(), 256);
        Self { colours }
    }

    /// The palette as the GIF's global colour table, `3 × 256` bytes.
    pub(crate) fn table(&self) -> Vec<u8> {
        self.colours.iter().flatten().copied().collect()
    }

    /// The nearest entry to `c` (squared distance; the first on ties).
    fn nearest(&self, c: [u8; 3]) -> u8 {
        let d = |p: &[u8; 3]| -> i32 { (0..3).map(|k| (p[k] as i32 - c[k] as i32).pow(2)).sum() };
        (0..self.colours.len())
            .min_by_key(|&i| d(&self.colours[i]))
            .unwrap_or(0) as u8
    }

    /// `rgb` (3 bytes a pixel) as palette indices, one a pixel.
    pub(crate) fn indices(&self, rgb: &[u8]) -> Vec<u8> {
        let mut seen: HashMap<[u8; 3], u8> = HashMap::new();
        let mut last: Option<([u8; 3], u8)> = None;
        rgb.chunks_exact(3)
            .map(|p| {
                let c = [p[0], p[1], p[2]];
                match last {
                    Some((l, i)) if l == c => i,
                    _ => {
                        let i = *seen.entry(c).or_insert_with(|| self.nearest(c));
                        last = Some((c, i));
                        i
                    }
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn drawn_colours_are_kept_exactly_and_others_go_to_the_nearest() {
        let p = Palette::fixed();
        assert_eq!(p.table().len(), 3 * 256);
        let rgb: Vec<u8> = DRAWN.iter().flatten().copied().collect();
        let back: Vec<[u8; 3]> = p
            .indices(&rgb)
            .iter()
            .map(|&i| p.colours[i as usize])
            .collect();
        assert_eq!(back, DRAWN.to_vec());
        // a grey of the caption's edge is within half a ramp step (255 / 15 / 2)
        for g in (0..=255u8).step_by(5) {
            let i = p.indices(&[g, g, g])[0] as usize;
            let got = p.colours[i];
            assert!(
                got.iter().all(|&v| (v as i32 - g as i32).abs() <= 9),
                "{g}: {got:?}"
            );
        }
        // any colour is within half a cube step of its entry on each channel
        let odd = [13u8, 177, 230];
        let got = p.colours[p.indices(&odd)[0] as usize];
        assert!(
            got.iter()
                .zip(odd)
                .all(|(&a, b)| (a as i32 - b as i32).abs() <= 26),
            "{got:?}"
        );
    }
}
