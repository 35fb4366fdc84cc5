//! Generation from loaded runs through the one sampler ([`model::sampling`]): text-to-motion
//! with an MLD run, and 3D-conditioned motion with a control run (its controlled generator or
//! its frozen MLD alone).

use anyhow::Result;
use burn::prelude::*;
use data::ConditionBatch;
use model::sampling::{ConditionGuidance, Guidance, NoHook, StepHook, denoise_with};
use model::{
    ConditionSource, Conditions, GuidanceOrder, InferenceGuidance, InferenceGuidanceConfig,
    LatentDecoder, Mapper, PlanarChannel, TrajectoryTarget,
};
use motion::camera::OrthoCamera;

use crate::shared::artifacts::{ControlRun, MldRun};
use crate::shared::noise::seeded_normal;
use crate::shared::poses::poses;
use crate::shared::recognition::Labelled;

/// Seeds the device generator with `seed`, draws `z_T` `[B, k, d]` (the VAE's latent shape),
/// denoises it with the sampler of `mld` under `guidance` with `text` `[B, D]` and `empty`
/// (`[B, D]` or `[1, D]`), and decodes it over `frame_mask` `[B, T]` → normalised features
/// `[B, T, 263]`.
pub fn generate(
    mld: &MldRun,
    guidance: Guidance,
    text: Tensor<2>,
    empty: Tensor<2>,
    frame_mask: Tensor<2>,
    seed: u64,
) -> Result<Tensor<3>> {
    generate_with(mld, guidance, (text, empty), frame_mask, seed, &mut NoHook)
}

/// [`generate`] with `hook` around every sampler step (inference guidance); `texts` is
/// `(text, empty)`.
fn generate_with(
    mld: &MldRun,
    guidance: Guidance,
    (text, empty): (Tensor<2>, Tensor<2>),
    frame_mask: Tensor<2>,
    seed: u64,
    hook: &mut impl StepHook,
) -> Result<Tensor<3>> {
    let (vae, device) = (&mld.vae, frame_mask.device());
    let b = frame_mask.dims()[0];
    let shape = [b, vae.latent_tokens, vae.distribution_tokens.dims()[1]];
    let z = seeded_normal(shape, seed, &device);
    let z0 = denoise_with(&mld.sampler()?, guidance, z, text, empty, hook);
    Ok(vae.decode(mld.latents.to_vae(z0), frame_mask))
}

/// Motions for `words` (one each) of `frames` frames from noise seeded by `seed`, guided by
/// the run's text scale: normalised features `[B, T, 263]` and joints `[B, T, 22, 3]`.
pub fn text_to_motion(
    run: &MldRun,
    words: &[String],
    frames: usize,
    seed: u64,
) -> Result<(Tensor<3>, Tensor<4>)> {
    let b = words.len();
    let text = run.texts.batch(words, &vec![false; b], &run.device)?;
    let guidance = Guidance::Text {
        denoiser: &run.denoiser,
        w: run.diffusion.text_scale(),
    };
    let mask = Tensor::<2>::ones([b, frames], &run.device);
    let empty = run.texts.empty(&run.device);
    let features = generate(run, guidance, text, empty, mask, seed)?;
    let joints = run.norm.joints(features.clone());
    Ok((features, joints))
}

/// `per_word` motions of every word in `words`, labelled with it (batched by word).
pub fn generate_labelled(
    run: &MldRun,
    words: &[String],
    per_word: usize,
    frames: usize,
    seed: u64,
) -> Result<Vec<Labelled>> {
    let mut out = Vec::new();
    for (i, w) in words.iter().enumerate() {
        let batch = vec![w.clone(); per_word];
        let (_, joints) = text_to_motion(run, &batch, frames, seed.wrapping_add(i as u64))?;
        for b in 0..per_word {
            out.push(Labelled {
                word: w.clone(),
                joints: poses(&joints, b, frames)?,
            });
        }
    }
    Ok(out)
}

/// The conditions of a batch as encoders of `source` read them, on `device`: the 3D ones, or
/// the 2D views (augmented in training, through the case's camera in evaluation) as
/// `(x, y, 1)`. A non-finite 2D value is an error naming the batch's first segment.
pub fn conditions(
    b: &ConditionBatch,
    source: ConditionSource,
    device: &Device,
) -> Result<Conditions> {
    let to = |t: &Tensor<4>| t.clone().to_device(device);
    let to3 = |t: &Tensor<3>| t.clone().to_device(device);
    let (tm, km) = (to3(&b.trajectory_mask), to3(&b.keypose_mask));
    let c = match source {
        ConditionSource::ThreeD => Conditions {
            trajectory: to(&b.trajectory_3d),
            trajectory_mask: tm,
            keypose: to(&b.keypose_3d),
            keypose_mask: km,
        },
        ConditionSource::TwoD => {
            Conditions::planar(to(&b.trajectory_2d), tm, to(&b.keypose_2d), km)
        }
    };
    if c.has_non_finite() {
        anyhow::bail!(
            "{} conditions of the batch starting at segment {:?}: NaN or infinite values",
            source.name(),
            b.names.first().map(String::as_str).unwrap_or("")
        );
    }
    Ok(c)
}

/// The camera of each case of a batch; a non-finite value or a scale ≤ 0 is an error naming
/// the case's segment.
pub fn cameras(b: &ConditionBatch) -> Result<Vec<OrthoCamera>> {
    let values = b
        .camera
        .clone()
        .into_data()
        .try_to_vec::<f32>()
        .map_err(|e| anyhow::anyhow!("cameras: {e:?}"))?;
    let n = b.lengths.len();
    if values.len() != 4 * n {
        anyhow::bail!(
            "cameras: {} values for {n} cases, expected 4 per case",
            values.len()
        );
    }
    values
        .chunks(4)
        .zip(&b.names)
        .map(|(v, name)| {
            if !v.iter().all(|x| x.is_finite()) || v[3] <= 0.0 {
                anyhow::bail!(
                    "segment {name:?}: camera (pitch, yaw, roll, scale) {v:?}, expected finite angles and a scale > 0"
                );
            }
            Ok(OrthoCamera {
                pitch: v[0],
                yaw: v[1],
                roll: v[2],
                scale: v[3],
            })
        })
        .collect()
}

/// What inference guidance pulls a batch's motions towards: its 2D trajectories
/// de-normalised with `stats` (picture-plane metres) on their masks, seen by each case's
/// camera.
pub fn trajectory_target(
    b: &ConditionBatch,
    stats: &data::ConditionStats,
    device: &Device,
) -> Result<TrajectoryTarget> {
    let t = &stats.trajectory;
    let xy = |p: &motion::Pose| -> Vec<f32> { p.iter().flat_map(|v| [v[0], v[1]]).collect() };
    let row = |v: Vec<f32>| Tensor::<4>::from_data(TensorData::new(v, [1, 1, 22, 2]), device);
    let (mean, std) = (row(xy(&t.mean)), row(xy(&t.std)));
    let mask = b.trajectory_mask.clone().to_device(device);
    let points = (b.trajectory_2d.clone().to_device(device) * std + mean)
        * mask.clone().unsqueeze_dim::<4>(3);
    Ok(TrajectoryTarget::new(points, mask, &cameras(b)?)?)
}

/// Which generator of a control run produces a row of the evaluation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Row {
    /// The controlled generator, its conditions guided as named.
    Controlled(ConditionGuidance),
    /// Its frozen MLD alone with text guidance ("MLD without control").
    Mld,
}

/// What `run`'s controlled generator reads: 2D conditions through `mapper`, else the
/// conditions its own encoders were trained on.
pub fn source_of(run: &ControlRun, mapper: Option<&Mapper>) -> ConditionSource {
    match mapper {
        Some(_) => ConditionSource::TwoD,
        None => run.config.control.conditions,
    }
}

/// 2D conditions `c` with the third channel `control.planar_channel` asks for:
/// `(1 − μ_z)/σ_z` of the run's condition statistics per joint under the official demo's
/// reading, 1 otherwise (3D conditions unchanged).
fn planar_channel(run: &ControlRun, c: Conditions, source: ConditionSource) -> Conditions {
    if source != ConditionSource::TwoD
        || run.config.control.planar_channel != PlanarChannel::Normalised
    {
        return c;
    }
    let device = c.trajectory.device();
    let channel = |s: &data::PositionStats| {
        let v: Vec<f32> = (0..motion::JOINTS)
            .map(|j| (1.0 - s.mean[j][2]) / s.std[j][2])
            .collect();
        Tensor::<1>::from_floats(v.as_slice(), &device)
    };
    let (t, k) = (channel(&run.stats.trajectory), channel(&run.stats.keypose));
    c.with_planar_channel(t, k)
}

/// Normalised features `[B, N, 263]` generated by `row` of `run` for `batch` (its words,
/// conditions and lengths) from noise seeded by `seed`, with the MLD run's sampler settings.
/// With `mapper`, the controlled generator reads the batch's 2D conditions through it; without,
/// the conditions its encoders were trained on. `inference` guides the controlled row's
/// sampling towards the 2D trajectories (2D input only: an error otherwise).
pub fn conditioned_motion(
    run: &ControlRun,
    mapper: Option<&Mapper>,
    row: Row,
    batch: &ConditionBatch,
    seed: u64,
    inference: &InferenceGuidanceConfig,
) -> Result<Tensor<3>> {
    let mld = &run.mld;
    let b = batch.lengths.len();
    let text = run
        .texts
        .batch(&batch.action_words, &vec![false; b], &mld.device)?;
    let empty = run.texts.empty(&mld.device).expand([b, run.texts.dim]);
    let c = conditions(batch, source_of(run, mapper), &mld.device)?;
    let c = planar_channel(run, c, source_of(run, mapper));
    let w = mld.diffusion.text_scale();
    let guidance = match row {
        Row::Controlled(wiring) => Guidance::Controlled {
            model: &run.model,
            conditions: &c,
            mapper,
            w,
            wiring,
        },
        Row::Mld => Guidance::Text {
            denoiser: &run.model.base,
            w,
        },
    };
    let mask = batch.frame_mask.clone();
    let guided = matches!(row, Row::Controlled(_)) && inference.order != GuidanceOrder::None;
    if !guided {
        return generate(mld, guidance, text, empty, mask, seed);
    }
    if source_of(run, mapper) != ConditionSource::TwoD {
        anyhow::bail!(
            "inference guidance ({} order) follows 2D trajectories: this run generates from 3D conditions",
            inference.order.name()
        );
    }
    let decoder = LatentDecoder {
        vae: mld.vae.valid(),
        latents: mld.latents.clone(),
        norm: mld.norm.clone(),
        frame_mask: mask.clone(),
    };
    let target = trajectory_target(batch, &run.stats, &mld.device)?;
    let schedule = mld.diffusion.schedule();
    let mut hook = InferenceGuidance::new(inference, &schedule, &decoder, &target)?;
    generate_with(mld, guidance, (text, empty), mask, seed, &mut hook)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A batch of one 4-frame window whose 2D keypose holds `value` on frame 0.
    fn batch(value: f32) -> ConditionBatch {
        let device = Device::flex();
        let (n, j) = (4, motion::skeleton::JOINTS);
        let zeros4 = |c: usize| Tensor::<4>::zeros([1, n, j, c], &device);
        let mut key = vec![0.0f32; n * j * 2];
        key[..j * 2].fill(value);
        let mut mask = vec![0.0f32; n * j];
        mask[..j].fill(1.0);
        let mask = Tensor::<3>::from_data(TensorData::new(mask, [1, n, j]), &device);
        ConditionBatch {
            motion: Tensor::zeros([1, n, motion::FEATURE_DIM], &device),
            frame_mask: Tensor::ones([1, n], &device),
            lengths: vec![n],
            joints: zeros4(3),
            keypose_3d: zeros4(3),
            keypose_mask: mask.clone(),
            trajectory_3d: zeros4(3),
            trajectory_mask: mask,
            keypose_2d: Tensor::from_data(TensorData::new(key, [1, n, j, 2]), &device),
            trajectory_2d: zeros4(2),
            keypose_2d_clean: zeros4(2),
            trajectory_2d_clean: zeros4(2),
            camera: Tensor::zeros([1, 4], &device),
            keypose_frames: vec![0],
            action_words: vec!["kick".into()],
            captions: vec!["a person kicks".into()],
            names: vec!["000001".into()],
        }
    }

    #[test]
    fn two_d_conditions_are_x_y_one_and_a_nan_is_named() {
        let device = Device::flex();
        let c = conditions(&batch(0.5), ConditionSource::TwoD, &device).unwrap();
        let frame0: Vec<f32> = c
            .keypose
            .slice(s![0..1, 0..1, 0..1, ..])
            .into_data()
            .try_to_vec()
            .unwrap();
        assert_eq!(frame0, vec![0.5, 0.5, 1.0]);
        let err = conditions(&batch(f32::NAN), ConditionSource::TwoD, &device)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("2d") && err.contains("000001") && err.contains("NaN"),
            "{err}"
        );
        // the 3D conditions of the same batch are finite
        assert!(conditions(&batch(f32::NAN), ConditionSource::ThreeD, &device).is_ok());
    }
}
