//! Inversion-based motion blending (the supplementary's "The details of Motion Blending"):
//! at a junction of two clips, a window around it holds the end of the first and the start
//! of the second; its middle `l` frames (the transition) are initialised by linear blending;
//! the window is encoded by the frozen VAE (posterior mean), deterministically DDIM-inverted
//! with the combined action words, and denoised again with classifier-free guidance plus
//! L-BFGS guidance on `G_m`, the global-joint agreement with both clips outside the
//! transition. The transition frames of the result replace the linear blend, with the
//! decoded motion's offset from the clips at the transition's two edges taken out (linearly
//! across it, in feature space) and a `sin²` fade from the linear blend at both edges, so
//! that it starts and ends where the clips are ([`seam_corrected`]); the clips outside it
//! are kept as generated (the residual of `G_m` there says how far a whole-window
//! paste, the paper's, would move them).

use std::ops::Range;

use anyhow::{Result, bail};
use burn::prelude::*;
use model::diffusion::{Ddim, LatentMap};
use model::sampling::{Direction, Guidance, GuidedEps, NoHook, Sampler, run as run_steps};
use model::{InferenceGuidance, InferenceGuidanceConfig, LatentDecoder, TrajectoryTarget};

use crate::shared::artifacts::ControlRun;
use crate::shared::noise::seeded_normal;

/// A junction's window, `[W]` normalised feature rows, with its transition frames.
#[derive(Debug, Clone)]
pub struct Window {
    /// Normalised features `[1, W, 263]`, the transition linearly blended.
    pub features: Tensor<3>,
    /// The transition's frames in the window.
    pub transition: Range<usize>,
}

/// The window at the junction of `first` `[T₁, 263]` and `second` `[T₂, 263]` (normalised):
/// `half` frames from each side, the transition `l` frames centred on the junction, each a
/// linear blend of the frames just outside it. Fails where a clip is shorter than `half`
/// or the transition leaves no frame outside it.
pub fn junction_window(
    first: &Tensor<2>,
    second: &Tensor<2>,
    half: usize,
    l: usize,
) -> Result<Window> {
    let (t1, t2) = (first.dims()[0], second.dims()[0]);
    if half > t1 || half > t2 || l / 2 >= half || l == 0 {
        bail!(
            "blending: a transition of {l} frames in a window of {half} + {half} needs clips of at least {half} frames (got {t1} and {t2}) and frames outside it"
        );
    }
    let window = Tensor::cat(
        vec![
            first.clone().slice(s![t1 - half..t1, ..]),
            second.clone().slice(s![0..half, ..]),
        ],
        0,
    );
    let (start, end) = (half - l / 2, half - l / 2 + l);
    let before = window.clone().slice(s![start - 1..start, ..]);
    let after = window.clone().slice(s![end..end + 1, ..]);
    let rows: Vec<Tensor<2>> = (0..l)
        .map(|i| {
            let a = (i + 1) as f64 / (l + 1) as f64;
            before.clone().mul_scalar(1.0 - a) + after.clone().mul_scalar(a)
        })
        .collect();
    let features = Tensor::cat(
        vec![
            window.clone().slice(s![0..start, ..]),
            Tensor::cat(rows, 0),
            window.slice(s![end.., ..]),
        ],
        0,
    );
    Ok(Window {
        features: features.unsqueeze::<3>(),
        transition: start..end,
    })
}

/// The transition frames of `decoded` `[W, 263]` with its offset from `original` `[W, 263]`
/// at the frames just outside `transition` removed, linearly across it, and faded in from
/// `original`'s (the linear blend's) with weight `sin²(π t)`, `t = (i + 1)/(l + 1)`: the
/// result starts and ends on the linear blend, which continues the clips, and is the decoded
/// motion in the middle. `[l, 263]`.
pub fn seam_corrected(
    decoded: &Tensor<2>,
    original: &Tensor<2>,
    transition: Range<usize>,
) -> Tensor<2> {
    let (a, b) = (transition.start, transition.end);
    let offset = |f: usize| {
        decoded.clone().slice(s![f..f + 1, ..]) - original.clone().slice(s![f..f + 1, ..])
    };
    let (before, after) = (offset(a - 1), offset(b));
    let l = b - a;
    let rows: Vec<Tensor<2>> = (0..l)
        .map(|i| {
            let t = (i + 1) as f64 / (l + 1) as f64;
            let f = a + i;
            let corrected = decoded.clone().slice(s![f..f + 1, ..])
                - before.clone().mul_scalar(1.0 - t)
                - after.clone().mul_scalar(t);
            let weight = (std::f64::consts::PI * t).sin().powi(2);
            corrected.mul_scalar(weight)
                + original
                    .clone()
                    .slice(s![f..f + 1, ..])
                    .mul_scalar(1.0 - weight)
        })
        .collect();
    Tensor::cat(rows, 0)
}

/// The whole window `[W, 263]` with `decoded`'s transition frames, seam-corrected
/// ([`seam_corrected`]), in place of `original`'s; every frame outside the transition is
/// `original`'s, whatever the decode. How Table A4 scores both the DoubleTake-style blend and
/// ours.
pub fn pasted(decoded: &Tensor<2>, original: &Tensor<2>, transition: Range<usize>) -> Tensor<2> {
    let middle = seam_corrected(decoded, original, transition.clone());
    Tensor::cat(
        vec![
            original.clone().slice(s![0..transition.start, ..]),
            middle,
            original.clone().slice(s![transition.end.., ..]),
        ],
        0,
    )
}

/// A window in the diffusion's latent space, and the deterministic sampler both blends use.
struct Encoded {
    /// Every frame, `[1, W]`.
    mask: Tensor<2>,
    /// The VAE's posterior mean as `z₀`.
    latents: LatentMap,
    /// `z₀` `[1, k, d]`.
    z0: Tensor<3>,
    /// The run's DDIM steps with η = 0.
    ddim: Sampler,
}

impl Encoded {
    /// `window` encoded by `run`'s frozen VAE.
    fn of(run: &ControlRun, window: &Window) -> Self {
        let mld = &run.mld;
        let w = window.features.dims()[1];
        let mask = Tensor::<2>::ones([1, w], &mld.device);
        let latents = mld.latents.clone();
        let z0 = latents.of_mean(mld.vae.encode(window.features.clone(), mask.clone()));
        let c = &mld.diffusion;
        let ddim = Sampler::Ddim(Ddim::new(c.schedule(), c.sample_steps, c.steps_offset, 0.0));
        Self {
            mask,
            latents,
            z0,
            ddim,
        }
    }
}

/// What a blend did.
#[derive(Debug, Clone)]
pub struct Blended {
    /// The decoded window, normalised features `[1, W, 263]`.
    pub features: Tensor<3>,
    /// `G_m` before guidance (the inverted latent decoded) and after, per window.
    pub objective: [f64; 2],
    /// Mean distance of the decoded window's joints from the clips' outside the transition, m.
    pub outside_change_m: f64,
}

/// Blends `window` with the frozen MLD of `run`: inversion with `text` `[1, D]` at `w = 1`,
/// then denoising at the run's text scale under `guidance` (strength `τ₃`) towards the
/// window's own joints outside the transition.
pub fn blend(
    run: &ControlRun,
    window: &Window,
    text: Tensor<2>,
    guidance: &InferenceGuidanceConfig,
) -> Result<Blended> {
    let Encoded {
        mask,
        latents,
        z0,
        ddim,
    } = Encoded::of(run, window);
    let (mld, device, config) = (&run.mld, &run.mld.device, &run.mld.diffusion);
    let empty = run.texts.empty(device);
    let steps = 0..ddim.timesteps().len();
    let denoiser = &run.model.base;
    let exact = Guidance::Text {
        denoiser,
        w: 1.0.into(),
    };
    let mut inverting = GuidedEps::new(exact, ddim.schedule(), text.clone(), empty.clone());
    let z_t = run_steps(
        &ddim,
        &mut inverting,
        z0,
        steps.clone(),
        Direction::Invert,
        &mut NoHook,
    )?;
    let decoder = LatentDecoder {
        vae: mld.vae.clone(),
        latents: latents.clone(),
        norm: mld.norm.clone(),
        frame_mask: mask.clone(),
    };
    let joints = mld.norm.joints(window.features.clone());
    let w = window.features.dims()[1];
    let mut outside = vec![1.0f32; w * motion::JOINTS];
    for f in window.transition.clone() {
        outside[f * motion::JOINTS..(f + 1) * motion::JOINTS].fill(0.0);
    }
    let outside = Tensor::<3>::from_data(TensorData::new(outside, [1, w, motion::JOINTS]), device);
    let target = TrajectoryTarget::global(joints.clone(), outside.clone());
    let objective = guidance.objective;
    let before = target
        .objective(decoder.joints(z_t.clone()), objective)
        .into_scalar::<f64>();
    let schedule = ddim.schedule().clone();
    let mut hook = InferenceGuidance::new(guidance, &schedule, &decoder, &target)?;
    let cfg = Guidance::Text {
        denoiser,
        w: config.text_scale(),
    };
    let mut eps = GuidedEps::new(cfg, ddim.schedule(), text, empty);
    let z0 = run_steps(&ddim, &mut eps, z_t, steps, Direction::Denoise, &mut hook)?;
    let features = mld.vae.decode(latents.to_vae(z0.clone()), mask);
    let decoded = mld.norm.joints(features.clone());
    let after = target
        .objective(decoded.clone(), objective)
        .into_scalar::<f64>();
    let distance = (decoded - joints)
        .powi_scalar(2)
        .sum_dim(3)
        .sqrt()
        .squeeze_dim::<3>(3);
    let count = outside.clone().sum().into_scalar::<f64>().max(1.0);
    let outside_change_m = (distance * outside).sum().into_scalar::<f64>() / count;
    Ok(Blended {
        features,
        objective: [before, after],
        outside_change_m,
    })
}

/// The DoubleTake-style second take (Shafir et al. 2023, as Table A4's baseline): `window`'s
/// VAE latent noised afresh to the DDIM step `from` (of the run's steps) with noise seeded by
/// `seed`, then denoised from there with classifier-free guidance on `text` `[1, D]`; no
/// inversion and no `G_m`. Normalised features `[1, W, 263]`.
pub fn second_take(
    run: &ControlRun,
    window: &Window,
    text: Tensor<2>,
    from: usize,
    seed: u64,
) -> Result<Tensor<3>> {
    let Encoded {
        mask,
        latents,
        z0,
        ddim,
    } = Encoded::of(run, window);
    let (mld, device, config) = (&run.mld, &run.mld.device, &run.mld.diffusion);
    let len = ddim.timesteps().len();
    if from >= len {
        bail!("second take: step {from} of {len} DDIM steps");
    }
    let noise = seeded_normal(z0.dims(), seed, device);
    let z_t = ddim
        .schedule()
        .add_noise(z0, noise, &[ddim.timesteps()[from]]);
    let cfg = Guidance::Text {
        denoiser: &run.model.base,
        w: config.text_scale(),
    };
    let mut eps = GuidedEps::new(cfg, ddim.schedule(), text, run.texts.empty(device));
    let z0 = run_steps(
        &ddim,
        &mut eps,
        z_t,
        from..len,
        Direction::Denoise,
        &mut NoHook,
    )?;
    Ok(mld.vae.decode(latents.to_vae(z0), mask))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_window_holds_both_clips_and_a_linear_transition() {
        let device = Device::flex();
        let ramp = |v: f32, n: usize| Tensor::<2>::full([n, 263], v, &device);
        let w = junction_window(&ramp(1.0, 30), &ramp(5.0, 25), 20, 6).unwrap();
        assert_eq!(w.features.dims(), [1, 40, 263]);
        assert_eq!(w.transition, 17..23);
        let col: Vec<f32> = w
            .features
            .clone()
            .slice(s![0, .., 0..1])
            .into_data()
            .try_to_vec()
            .unwrap();
        assert_eq!(col[16], 1.0);
        assert_eq!(col[23], 5.0);
        for (i, f) in (17..23).enumerate() {
            let want = 1.0 + 4.0 * (i + 1) as f32 / 7.0;
            assert!((col[f] - want).abs() < 1e-5, "{col:?}");
        }
        assert!(junction_window(&ramp(1.0, 10), &ramp(5.0, 25), 20, 6).is_err());
        // a decode 2 above the window before the transition and 4 above after it is brought
        // back onto the clips at both edges, keeping its own shape inside, and faded in from
        // the linear blend at the edges (weight sin²(π t))
        let original = w.features.clone().squeeze_dim::<2>(0);
        let mut shifted: Vec<f32> = original.clone().into_data().try_to_vec().unwrap();
        for (f, row) in shifted.chunks_mut(263).enumerate() {
            let bump = if f < 20 { 2.0 } else { 4.0 };
            row.iter_mut()
                .for_each(|v| *v += bump + 0.5 * (f == 19) as u8 as f32);
        }
        let decoded = Tensor::<2>::from_data(TensorData::new(shifted, [40, 263]), &device);
        let fixed: Vec<f32> = seam_corrected(&decoded, &original, 17..23)
            .slice(s![.., 0..1])
            .into_data()
            .try_to_vec()
            .unwrap();
        let line: Vec<f32> = original
            .slice(s![17..23, 0..1])
            .into_data()
            .try_to_vec()
            .unwrap();
        for (i, (f, l)) in fixed.iter().zip(&line).enumerate() {
            // the decode is the line plus a step of 2 at frame 20 (index 3), minus the ramp of offsets
            let t = (i + 1) as f32 / 7.0;
            let corrected = l + if i < 3 { 2.0 } else { 4.0 } + if i == 2 { 0.5 } else { 0.0 }
                - (2.0 * (1.0 - t) + 4.0 * t);
            let weight = (std::f32::consts::PI * t).sin().powi(2);
            let want = weight * corrected + (1.0 - weight) * l;
            assert!((f - want).abs() < 1e-5, "{fixed:?} vs line {line:?}");
        }
        assert!(junction_window(&ramp(1.0, 30), &ramp(5.0, 25), 20, 40).is_err());
    }

    #[test]
    fn a_paste_keeps_the_clips_and_fills_a_still_pose_with_that_pose() {
        let device = Device::flex();
        // one still pose: every feature channel its own constant
        let pose: Vec<f32> = (0..263).map(|c| (c as f32 * 0.37).sin()).collect();
        let still =
            |n: usize| Tensor::<2>::from_data(TensorData::new(pose.repeat(n), [n, 263]), &device);
        let w = junction_window(&still(30), &still(30), 12, 8).unwrap();
        let original = w.features.clone().squeeze_dim::<2>(0);
        // a decode off by an offset that drifts across the window: seam correction takes it out
        let drift: Vec<f32> = (0..24)
            .flat_map(|f| (0..263).map(move |c| 0.3 + 0.05 * f as f32 + 0.01 * c as f32))
            .collect();
        let decoded =
            original.clone() + Tensor::from_data(TensorData::new(drift, [24, 263]), &device);
        let out: Vec<f32> = pasted(&decoded, &original, w.transition.clone())
            .into_data()
            .try_to_vec()
            .unwrap();
        let worst = out
            .chunks(263)
            .flat_map(|row| row.iter().zip(&pose).map(|(a, b)| (a - b).abs()))
            .fold(0.0f32, f32::max);
        assert!(worst < 1e-5, "the gap is the still pose: max |Δ| {worst}");
        // outside the transition the clips are kept bit for bit, whatever the decode
        let noise = Tensor::<2>::random(
            [24, 263],
            burn::tensor::Distribution::Normal(0.0, 3.0),
            &device,
        );
        let out = pasted(&noise, &original, w.transition.clone());
        for range in [0..w.transition.start, w.transition.end..24] {
            let (a, b) = (
                out.clone().slice(s![range.clone(), ..]).into_data(),
                original.clone().slice(s![range, ..]).into_data(),
            );
            assert_eq!(a, b);
        }
    }
}
