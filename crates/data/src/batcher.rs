//! Burn data loading: [`ConditionDataset`] builds [`ConditionItem`]s (random in training, fixed
//! per evaluation case), [`ConditionBatcher`] pads them into a [`ConditionBatch`] of tensors with
//! masks, and [`dataloader`] runs both on a background worker thread.
//!
//! Determinism: item `i` of epoch `e` draws from a ChaCha8 generator seeded by `(seed, e)` on
//! stream `i`, so an item does not depend on which thread builds it or on what was built before;
//! the loader shuffles with Burn's seeded shuffle and uses one worker, which keeps batch order
//! fixed. Call [`EpochCounter::set`] before iterating an epoch.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use burn::data::dataloader::batcher::Batcher;
use burn::data::dataloader::{DataLoader, DataLoaderBuilder};
use burn::data::dataset::{Dataset, DatasetError};
use burn::prelude::*;
use motion::FEATURE_DIM;
use motion::skeleton::JOINTS;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::conditions::{ConditionConfig, ConditionItem, build_item};
use crate::error::Result;
use crate::keypose::KeyposeTable;
use crate::protocol::{EvalCase, Protocol};
use crate::reader::MotionDataset;
use crate::stats::ConditionStats;

/// The epoch whose random draws [`ConditionDataset`] makes; shared with the training loop.
#[derive(Debug, Clone, Default)]
pub struct EpochCounter(Arc<AtomicU64>);

impl EpochCounter {
    /// Sets the epoch the next items are drawn for.
    pub fn set(&self, epoch: u64) {
        self.0.store(epoch, Ordering::SeqCst);
    }

    /// The current epoch.
    pub fn get(&self) -> u64 {
        self.0.load(Ordering::SeqCst)
    }
}

/// The generator of item `index` in `epoch`.
pub fn item_rng(seed: u64, epoch: u64, index: usize) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ epoch.wrapping_mul(0x9E37_79B9_7F4A_7C15));
    rng.set_stream(index as u64);
    rng
}

/// Training samples (one per usable segment, drawn anew each epoch) or evaluation cases
/// (fixed).
#[derive(Debug, Clone)]
pub struct ConditionDataset {
    data: Arc<MotionDataset>,
    keyposes: Arc<KeyposeTable>,
    config: ConditionConfig,
    seed: u64,
    epoch: EpochCounter,
    cases: Vec<EvalCase>,
    eval: bool,
    /// Segments left out because they are shorter than the window.
    pub too_short: usize,
}

impl ConditionDataset {
    fn usable(data: &MotionDataset, config: &ConditionConfig) -> Vec<usize> {
        (0..data.segments.len())
            .filter(|&s| data.segments[s].frames() >= config.min_frames())
            .collect()
    }

    /// Training samples of every segment at least as long as the window.
    pub fn train(
        data: Arc<MotionDataset>,
        keyposes: Arc<KeyposeTable>,
        config: ConditionConfig,
        seed: u64,
    ) -> Result<Self> {
        config.validate()?;
        let usable = Self::usable(&data, &config);
        Ok(Self {
            too_short: data.segments.len() - usable.len(),
            cases: usable
                .into_iter()
                .map(|sample| EvalCase {
                    sample,
                    joints: Vec::new(),
                })
                .collect(),
            data,
            keyposes,
            config,
            seed,
            epoch: EpochCounter::default(),
            eval: false,
        })
    }

    /// The cases of `protocol` over every usable segment; placements and cameras come from
    /// `seed` and never change.
    pub fn eval(
        data: Arc<MotionDataset>,
        keyposes: Arc<KeyposeTable>,
        config: ConditionConfig,
        protocol: Protocol,
        seed: u64,
    ) -> Result<Self> {
        config.validate()?;
        let usable = Self::usable(&data, &config);
        let cases = protocol
            .cases(usable.len(), seed)
            .into_iter()
            .map(|c| EvalCase {
                sample: usable[c.sample],
                joints: c.joints,
            })
            .collect();
        Ok(Self {
            too_short: data.segments.len() - usable.len(),
            cases,
            data,
            keyposes,
            config,
            seed,
            epoch: EpochCounter::default(),
            eval: true,
        })
    }

    /// The split the cases come from.
    pub fn data(&self) -> &MotionDataset {
        &self.data
    }

    /// The handle that selects the epoch of training draws.
    pub fn epoch(&self) -> EpochCounter {
        self.epoch.clone()
    }

    /// The segment and joints of each item.
    pub fn cases(&self) -> &[EvalCase] {
        &self.cases
    }

    /// Builds item `index` for the epoch [`Self::epoch`] selects (an error names the segment).
    pub fn item(&self, index: usize) -> Result<ConditionItem> {
        self.item_in(index, self.epoch.get())
    }

    /// Builds item `index` as drawn in training epoch `epoch` (evaluation cases: always epoch 0).
    fn item_in(&self, index: usize, epoch: u64) -> Result<ConditionItem> {
        let case = &self.cases[index];
        let epoch = if self.eval { 0 } else { epoch };
        let mut rng = item_rng(self.seed, epoch, index);
        let joints = (!case.joints.is_empty()).then_some(case.joints.as_slice());
        build_item(
            &self.config,
            &self.data,
            &self.keyposes,
            case.sample,
            joints,
            self.eval,
            &mut rng,
        )
    }
}

impl ConditionDataset {
    /// The items of training step `step` (`batch_size` each): the cases in an order reshuffled
    /// every epoch from `seed`, each item drawn for its epoch, so a step's batch depends only
    /// on the seed and the step (not on [`Self::epoch`], which it leaves as it is: batch
    /// shards build their items at once).
    pub fn step_items(
        &self,
        step: usize,
        batch_size: usize,
        seed: u64,
    ) -> Result<Vec<ConditionItem>> {
        self.step_rows(step, batch_size, 0..batch_size, seed)
    }

    /// Items `rows` of [`Self::step_items`]`(step, batch_size, seed)`, built alone (a batch
    /// shard's rows).
    pub fn step_rows(
        &self,
        step: usize,
        batch_size: usize,
        rows: std::ops::Range<usize>,
        seed: u64,
    ) -> Result<Vec<ConditionItem>> {
        use rand::seq::SliceRandom;
        let n = self.cases.len();
        let mut cached: Option<(u64, Vec<usize>)> = None;
        let mut items = Vec::with_capacity(rows.len());
        for i in rows {
            let g = step * batch_size + i;
            let epoch = (g / n) as u64;
            if cached.as_ref().is_none_or(|(e, _)| *e != epoch) {
                let mut p: Vec<usize> = (0..n).collect();
                p.shuffle(&mut ChaCha8Rng::seed_from_u64(seed ^ 0xC0DE ^ epoch));
                cached = Some((epoch, p));
            }
            let index = cached.as_ref().expect("set above").1[g % n];
            items.push(self.item_in(index, epoch)?);
        }
        Ok(items)
    }

    /// The first `cases` items (at most all) padded by `batcher` into batches of `size`.
    pub fn case_batches(
        &self,
        batcher: &ConditionBatcher,
        cases: usize,
        size: usize,
        device: &Device,
    ) -> Result<Vec<ConditionBatch>> {
        let idx: Vec<usize> = (0..cases.min(self.cases.len())).collect();
        idx.chunks(size.max(1))
            .map(|chunk| {
                let items = chunk
                    .iter()
                    .map(|&i| self.item(i))
                    .collect::<Result<Vec<_>>>()?;
                Ok(batcher.batch(items, device))
            })
            .collect()
    }
}

impl Dataset<ConditionItem> for ConditionDataset {
    fn get(&self, index: usize) -> std::result::Result<ConditionItem, DatasetError> {
        self.item(index)
            .map_err(|e| DatasetError::new(std::io::Error::other(e.to_string())))
    }

    fn len(&self) -> usize {
        self.cases.len()
    }
}

/// A padded batch. `B` items, `N` = the longest window; padding frames are zero with mask 0.
/// Conditions are normalised with [`ConditionStats`]; entries outside their masks are 0.
#[derive(Debug, Clone)]
pub struct ConditionBatch {
    /// Normalised features, `[B, N, 263]`.
    pub motion: Tensor<3>,
    /// 1 on real frames, 0 on padding, `[B, N]`.
    pub frame_mask: Tensor<2>,
    /// Real frames per item.
    pub lengths: Vec<usize>,
    /// Ground-truth joints in each window's canonical frame, metres, `[B, N, 22, 3]`.
    pub joints: Tensor<4>,
    /// `K_3D`: the keypose on its frame, normalised, `[B, N, 22, 3]`.
    pub keypose_3d: Tensor<4>,
    /// 1 on the keypose frame's joints, `[B, N, 22]`.
    pub keypose_mask: Tensor<3>,
    /// `T_3D`: trajectory positions, normalised, `[B, N, 22, 3]`.
    pub trajectory_3d: Tensor<4>,
    /// 1 on controlled (frame, joint) entries, `[B, N, 22]`.
    pub trajectory_mask: Tensor<3>,
    /// `K_2D` as the 2D encoders see it (augmented in training), normalised, `[B, N, 22, 2]`.
    pub keypose_2d: Tensor<4>,
    /// `T_2D`, likewise, `[B, N, 22, 2]`.
    pub trajectory_2d: Tensor<4>,
    /// `K_2D` through the same camera at scale 1, unperturbed, `[B, N, 22, 2]`.
    pub keypose_2d_clean: Tensor<4>,
    /// `T_2D` likewise, `[B, N, 22, 2]`.
    pub trajectory_2d_clean: Tensor<4>,
    /// Camera per item: pitch, yaw, roll (radians), scale, `[B, 4]`.
    pub camera: Tensor<2>,
    /// Keypose frame per item.
    pub keypose_frames: Vec<usize>,
    /// Action word per item.
    pub action_words: Vec<String>,
    /// Caption per item.
    pub captions: Vec<String>,
    /// Segment name per item.
    pub names: Vec<String>,
}

/// Pads items into a [`ConditionBatch`] and normalises their conditions.
#[derive(Debug, Clone)]
pub struct ConditionBatcher {
    stats: Arc<ConditionStats>,
}

impl ConditionBatcher {
    /// A batcher normalising with `stats` (those of the training split).
    pub fn new(stats: ConditionStats) -> Self {
        Self {
            stats: Arc::new(stats),
        }
    }
}

/// Row-major `[B, N, 22, C]` buffer filler.
struct Grid<const C: usize> {
    n: usize,
    data: Vec<f32>,
}

impl<const C: usize> Grid<C> {
    fn new(b: usize, n: usize) -> Self {
        Self {
            n,
            data: vec![0.0; b * n * JOINTS * C],
        }
    }

    fn set(&mut self, b: usize, f: usize, j: usize, v: [f32; C]) {
        let o = ((b * self.n + f) * JOINTS + j) * C;
        self.data[o..o + C].copy_from_slice(&v);
    }

    fn tensor<const D: usize>(self, shape: [usize; D], device: &Device) -> Tensor<D> {
        Tensor::from_data(TensorData::new(self.data, shape), device)
    }
}

impl Batcher<ConditionItem, ConditionBatch> for ConditionBatcher {
    fn batch(&self, items: Vec<ConditionItem>, device: &Device) -> ConditionBatch {
        let b = items.len();
        let n = items.iter().map(|i| i.features.len()).max().unwrap_or(0);
        let (ts, ks) = (&self.stats.trajectory, &self.stats.keypose);
        let mut motion = vec![0.0f32; b * n * FEATURE_DIM];
        let mut frame_mask = vec![0.0f32; b * n];
        let mut joints = Grid::<3>::new(b, n);
        let (mut k3, mut t3) = (Grid::<3>::new(b, n), Grid::<3>::new(b, n));
        let (mut kmask, mut tmask) = (Grid::<1>::new(b, n), Grid::<1>::new(b, n));
        let (mut k2, mut t2) = (Grid::<2>::new(b, n), Grid::<2>::new(b, n));
        let (mut k2c, mut t2c) = (Grid::<2>::new(b, n), Grid::<2>::new(b, n));
        let mut camera = Vec::with_capacity(4 * b);
        for (i, item) in items.iter().enumerate() {
            for (f, row) in item.features.iter().enumerate() {
                let o = (i * n + f) * FEATURE_DIM;
                motion[o..o + FEATURE_DIM].copy_from_slice(row);
                frame_mask[i * n + f] = 1.0;
            }
            let c = &item.conditions;
            for (f, pose) in c.joints.iter().enumerate() {
                for (j, &p) in pose.iter().enumerate() {
                    joints.set(i, f, j, p);
                }
            }
            let kf = c.keypose_frame;
            for j in (0..JOINTS).filter(|&j| c.keypose_joints[j]) {
                k3.set(i, kf, j, ks.normalize_3d(j, c.keypose[j]));
                kmask.set(i, kf, j, [1.0]);
                k2.set(i, kf, j, ks.normalize_2d(j, item.view.keypose[j]));
                k2c.set(i, kf, j, ks.normalize_2d(j, item.view.keypose_clean[j]));
            }
            for (f, m) in c.trajectory_mask.iter().enumerate() {
                for j in (0..JOINTS).filter(|&j| m[j]) {
                    t3.set(i, f, j, ts.normalize_3d(j, c.trajectory[f][j]));
                    tmask.set(i, f, j, [1.0]);
                    t2.set(i, f, j, ts.normalize_2d(j, item.view.trajectory[f][j]));
                    t2c.set(
                        i,
                        f,
                        j,
                        ts.normalize_2d(j, item.view.trajectory_clean[f][j]),
                    );
                }
            }
            let cam = item.view.camera;
            camera.extend([cam.pitch, cam.yaw, cam.roll, cam.scale]);
        }
        let t4 = |g: Grid<3>| g.tensor([b, n, JOINTS, 3], device);
        let t4_2d = |g: Grid<2>| g.tensor([b, n, JOINTS, 2], device);
        let mask = |g: Grid<1>| g.tensor([b, n, JOINTS], device);
        ConditionBatch {
            motion: Tensor::from_data(TensorData::new(motion, [b, n, FEATURE_DIM]), device),
            frame_mask: Tensor::from_data(TensorData::new(frame_mask, [b, n]), device),
            lengths: items.iter().map(|i| i.features.len()).collect(),
            joints: t4(joints),
            keypose_3d: t4(k3),
            keypose_mask: mask(kmask),
            trajectory_3d: t4(t3),
            trajectory_mask: mask(tmask),
            keypose_2d: t4_2d(k2),
            trajectory_2d: t4_2d(t2),
            keypose_2d_clean: t4_2d(k2c),
            trajectory_2d_clean: t4_2d(t2c),
            camera: Tensor::from_data(TensorData::new(camera, [b, 4]), device),
            keypose_frames: items.iter().map(|i| i.conditions.keypose_frame).collect(),
            action_words: items.iter().map(|i| i.action_word.clone()).collect(),
            captions: items.iter().map(|i| i.caption.clone()).collect(),
            names: items.iter().map(|i| i.name.clone()).collect(),
        }
    }
}

/// A data loader over `dataset`: batches of `batch_size`, shuffled with `shuffle` when given,
/// built on one background worker thread.
pub fn dataloader(
    dataset: ConditionDataset,
    batcher: ConditionBatcher,
    batch_size: usize,
    shuffle: Option<u64>,
    device: &Device,
) -> Arc<dyn DataLoader<ConditionBatch>> {
    let builder = DataLoaderBuilder::new(batcher)
        .batch_size(batch_size)
        .num_workers(1)
        .set_device(device.clone());
    match shuffle {
        Some(seed) => builder.shuffle(seed).build(dataset),
        None => builder.build(dataset),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::conditions::{ConditionSpec, Conditions3d, View2d};
    use crate::stats::PositionStats;

    #[test]
    fn keypose_joints_not_given_are_masked_out_with_zero_values() {
        let stats = PositionStats {
            mean: [[0.5; 3]; JOINTS],
            std: [[1.0; 3]; JOINTS],
        };
        let batcher = ConditionBatcher::new(ConditionStats {
            trajectory: stats.clone(),
            keypose: stats,
        });
        let mut given = [false; JOINTS];
        given[0] = true;
        given[15] = true;
        let n = 4;
        let item = ConditionItem {
            name: "sketch".into(),
            caption: "a person waves".into(),
            action_word: "wave".into(),
            features: vec![[0.0; FEATURE_DIM]; n],
            spec: ConditionSpec {
                start: 0,
                frames: n,
                keypose: 3,
                trajectory: vec![],
                anchor: None,
            },
            conditions: Conditions3d {
                joints: vec![[[0.0; 3]; JOINTS]; n],
                keypose_frame: 3,
                keypose: [[2.0; 3]; JOINTS],
                keypose_joints: given,
                trajectory: vec![[[0.0; 3]; JOINTS]; n],
                trajectory_mask: vec![[false; JOINTS]; n],
            },
            view: View2d {
                camera: motion::OrthoCamera::FRONT,
                keypose: [[2.0; 2]; JOINTS],
                trajectory: vec![[[0.0; 2]; JOINTS]; n],
                keypose_clean: [[2.0; 2]; JOINTS],
                trajectory_clean: vec![[[0.0; 2]; JOINTS]; n],
            },
        };
        let b = batcher.batch(vec![item], &Device::flex());
        let mask: Vec<f32> = b
            .keypose_mask
            .slice(s![0, 3, ..])
            .into_data()
            .try_to_vec()
            .unwrap();
        let want: Vec<f32> = given.iter().map(|&g| if g { 1.0 } else { 0.0 }).collect();
        assert_eq!(mask, want);
        let k2: Vec<f32> = b
            .keypose_2d
            .slice(s![0, 3, .., ..])
            .into_data()
            .try_to_vec()
            .unwrap();
        for (j, xy) in k2.chunks(2).enumerate() {
            let want = if given[j] { 1.5 } else { 0.0 };
            assert_eq!(xy, [want, want], "joint {j}");
        }
    }
}
