//! Fitting picture-plane points into a square cell: the bounding box's longer side spans the
//! cell less its margins, centred.

/// The map from picture-plane coordinates (y up) to pixels of one cell.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Fit {
    centre: [f32; 2],
    scale: f32,
    pixel_centre: (i32, i32),
}

impl Fit {
    /// Fits `points` into the `size`-pixel square whose top-left corner is `(x0, y0)`,
    /// leaving `margin` pixels on each side.
    pub(crate) fn new<'a>(
        points: impl IntoIterator<Item = &'a [f32; 2]>,
        (x0, y0): (i32, i32),
        size: u32,
        margin: f32,
    ) -> Self {
        let (mut lo, mut hi) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
        for p in points {
            for k in 0..2 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        if lo[0] > hi[0] {
            (lo, hi) = ([0.0; 2], [0.0; 2]);
        }
        let span = (hi[0] - lo[0]).max(hi[1] - lo[1]).max(1e-3);
        Self {
            centre: [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0],
            scale: (size as f32 - 2.0 * margin) / span,
            pixel_centre: (x0 + size as i32 / 2, y0 + size as i32 / 2),
        }
    }

    /// The pixel of `p`.
    pub(crate) fn px(&self, p: [f32; 2]) -> (i32, i32) {
        (
            self.pixel_centre.0 + ((p[0] - self.centre[0]) * self.scale) as i32,
            self.pixel_centre.1 - ((p[1] - self.centre[1]) * self.scale) as i32,
        )
    }
}
