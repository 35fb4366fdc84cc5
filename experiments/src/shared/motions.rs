//! Batches of motion crops for the VAE and the denoiser: normalised features `[B, T, 263]`
//! padded to the longest crop, a frame mask, and each crop's action word.
//!
//! Determinism: the `g`-th sample of a run (step `s`, slot `i`: `g = s·B + i`) is segment
//! `perm_e[g mod n]` of epoch `e = g / n`, where `perm_e` is a ChaCha8 shuffle seeded by
//! `(seed, e)`; its crop and caption come from [`data::batcher::item_rng`]`(seed, e, g mod n)`.
//! A batch therefore depends only on the seed and the step, which makes resuming exact.

use std::sync::Arc;

use burn::prelude::*;
use data::MotionDataset;
use data::batcher::item_rng;
use motion::FEATURE_DIM;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::shared::config::DataSection;

/// A padded batch of crops.
#[derive(Debug, Clone)]
pub struct MotionBatch {
    /// Normalised features, zero on padding, `[B, T, 263]`.
    pub motion: Tensor<3>,
    /// 1 on real frames, `[B, T]`.
    pub frame_mask: Tensor<2>,
    /// Real frames per item.
    pub lengths: Vec<usize>,
    /// Action word per item (of a caption of the segment).
    pub action_words: Vec<String>,
    /// Segment index per item.
    pub segments: Vec<usize>,
}

/// One crop: segment, first frame (in the segment), length, caption index.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Crop {
    /// Segment index.
    pub segment: usize,
    /// Offset in the segment.
    pub offset: usize,
    /// Frames.
    pub frames: usize,
    /// Caption index in the segment.
    pub caption: usize,
}

/// One window start per `stride` over `frames` frames (the last start `frames − window`
/// included); none where the segment is shorter than the window.
pub fn window_starts(frames: usize, window: usize, stride: usize) -> Vec<usize> {
    if frames < window {
        return Vec::new();
    }
    let last = frames - window;
    let mut starts: Vec<usize> = (0..=last).step_by(stride.max(1)).collect();
    if starts.last() != Some(&last) {
        starts.push(last);
    }
    starts
}

/// The `window`-frame crops (first caption) of `segment`, `frames` frames long, at every
/// start of [`window_starts`].
pub fn window_crops(segment: usize, frames: usize, window: usize, stride: usize) -> Vec<Crop> {
    window_starts(frames, window, stride)
        .into_iter()
        .map(|offset| Crop {
            segment,
            offset,
            frames: window,
            caption: 0,
        })
        .collect()
}

/// Draws crops from a split (see the module docs).
#[derive(Debug, Clone)]
pub struct MotionSampler {
    /// The split.
    pub data: Arc<MotionDataset>,
    min_frames: usize,
    max_frames: usize,
    unit: usize,
    seed: u64,
}

impl MotionSampler {
    /// A sampler over `data` with the crop settings of `section`.
    pub fn new(data: Arc<MotionDataset>, section: &DataSection, seed: u64) -> Self {
        Self {
            data,
            min_frames: section.crop_min_frames,
            max_frames: section.crop_max_frames,
            unit: section.crop_unit,
            seed,
        }
    }

    /// Segments in the split.
    pub fn len(&self) -> usize {
        self.data.segments.len()
    }

    /// Whether the split has no segment.
    pub fn is_empty(&self) -> bool {
        self.data.segments.is_empty()
    }

    fn permutation(&self, epoch: u64) -> Vec<usize> {
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed ^ 0xC0FF_EE00 ^ epoch);
        let mut p: Vec<usize> = (0..self.len()).collect();
        p.shuffle(&mut rng);
        p
    }

    /// The crop of a segment drawn from `rng`: length uniform in the allowed range (rounded to
    /// the unit, at least `min_frames` when the segment allows), offset uniform.
    pub fn crop(&self, segment: usize, rng: &mut impl Rng) -> Crop {
        let seg = &self.data.segments[segment];
        let available = seg.frames();
        let hi = self.max_frames.min(available);
        let lo = self.min_frames.min(hi);
        let mut frames = rng.random_range(lo..=hi);
        if frames >= self.unit {
            frames -= frames % self.unit;
        }
        let frames = frames.max(lo.min(available));
        let offset = rng.random_range(0..=available - frames);
        let caption = rng.random_range(0..seg.captions.len());
        Crop {
            segment,
            offset,
            frames,
            caption,
        }
    }

    /// The crops of training step `step` with `batch` samples.
    pub fn train_crops(&self, step: usize, batch: usize) -> Vec<Crop> {
        let n = self.len();
        let mut cached: Option<(u64, Vec<usize>)> = None;
        (0..batch)
            .map(|i| {
                let g = step * batch + i;
                let epoch = (g / n) as u64;
                let pos = g % n;
                if cached.as_ref().is_none_or(|(e, _)| *e != epoch) {
                    cached = Some((epoch, self.permutation(epoch)));
                }
                let segment = cached.as_ref().expect("set above").1[pos];
                self.crop(segment, &mut item_rng(self.seed, epoch, pos))
            })
            .collect()
    }

    /// Fixed evaluation crops: the first `count` segments (cycling), each cropped from a
    /// generator seeded by the run seed and its position.
    pub fn fixed_crops(&self, count: usize) -> Vec<Crop> {
        (0..count)
            .map(|i| {
                let segment = i % self.len();
                self.crop(segment, &mut item_rng(self.seed ^ 0xE7A1, 0, i))
            })
            .collect()
    }

    /// [`Self::fixed_crops`] of `count` in batches of at most `size`.
    pub fn fixed_batches(&self, count: usize, size: usize, device: &Device) -> Vec<MotionBatch> {
        self.fixed_crops(count)
            .chunks(size.max(1))
            .map(|c| self.batch(c, device))
            .collect()
    }

    /// Normalised, padded tensors of `crops`.
    pub fn batch(&self, crops: &[Crop], device: &Device) -> MotionBatch {
        let b = crops.len();
        let t = crops.iter().map(|c| c.frames).max().unwrap_or(0);
        let mut motion = vec![0.0f32; b * t * FEATURE_DIM];
        let mut mask = vec![0.0f32; b * t];
        let stats = &self.data.stats;
        for (i, c) in crops.iter().enumerate() {
            let seg = &self.data.segments[c.segment];
            let rows = &self.data.motions[seg.motion].features;
            for f in 0..c.frames {
                let row = stats.normalize(&rows[seg.start + c.offset + f]);
                let o = (i * t + f) * FEATURE_DIM;
                motion[o..o + FEATURE_DIM].copy_from_slice(&row);
                mask[i * t + f] = 1.0;
            }
        }
        MotionBatch {
            motion: Tensor::from_data(TensorData::new(motion, [b, t, FEATURE_DIM]), device),
            frame_mask: Tensor::from_data(TensorData::new(mask, [b, t]), device),
            lengths: crops.iter().map(|c| c.frames).collect(),
            action_words: crops
                .iter()
                .map(|c| {
                    self.data.segments[c.segment].captions[c.caption]
                        .action_word
                        .clone()
                })
                .collect(),
            segments: crops.iter().map(|c| c.segment).collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn windows_cover_the_segment_and_end_at_its_last_frame() {
        assert_eq!(window_starts(50, 40, 5), vec![0, 5, 10]);
        assert_eq!(window_starts(52, 40, 5), vec![0, 5, 10, 12]);
        assert_eq!(window_starts(40, 40, 5), vec![0]);
        assert!(window_starts(39, 40, 5).is_empty());
        let crops = window_crops(3, 52, 40, 5);
        assert_eq!(crops.len(), 4);
        assert_eq!(
            (crops[3].segment, crops[3].offset, crops[3].frames),
            (3, 12, 40)
        );
    }
}
