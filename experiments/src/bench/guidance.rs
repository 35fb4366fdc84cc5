//! `s2a bench guidance`: what inference guidance adds to one 40-frame clip (batch 1, the
//! controlled generator's 50-step DDIM with classifier-free guidance, then decoding) at
//! `K = 4`, first and second order, in the shapes of `configs/tiny.toml` and of the paper
//! (random weights; the six trajectory joints on every frame through the evaluation camera),
//! with the objective evaluations per denoising step behind each figure.

use std::path::Path;

use anyhow::{Context, Result};
use burn::prelude::*;
use data::TRAJECTORY_JOINTS;
use model::sampling::{ConditionGuidance, Guidance, NoHook, Sampler, StepHook, denoise_with};
use model::{
    Backend, Conditions, ControlledDenoiser, GuidanceOrder, InferenceGuidance,
    InferenceGuidanceConfig, LatentDecoder, LatentStats, TrajectoryTarget,
};
use motion::camera::OrthoCamera;
use motion::skeleton::JOINTS;

use super::mld::{TEXT_DIM, randn, seconds};
use super::timer::Measurement;
use crate::shared::config::ExperimentConfig;

/// Frames of the benchmarked clip.
const FRAMES: usize = 40;

/// The generator, decoder and 2D target of one configuration, random weights.
struct Setup {
    config: ExperimentConfig,
    model: ControlledDenoiser,
    decoder: LatentDecoder,
    conditions: Conditions,
    target: TrajectoryTarget,
}

impl Setup {
    fn new(config: ExperimentConfig, dev: &Device) -> Self {
        let model = config
            .control
            .init(config.denoiser.init(TEXT_DIM, dev), dev)
            .valid();
        let feature = |v: f32| vec![v; motion::FEATURE_DIM];
        let shape = config.vae.latent_shape();
        let decoder = LatentDecoder {
            vae: config.vae.init(dev).valid(),
            latents: config
                .diffusion
                .latents(Some(LatentStats::identity(shape)), shape)
                .expect("identity statistics fit the latent"),
            norm: model::FeatureNorm::new(&feature(0.0), &feature(1.0), dev),
            frame_mask: Tensor::ones([1, FRAMES], dev),
        };
        let mut mask = vec![0f32; FRAMES * JOINTS];
        for f in 0..FRAMES {
            for &j in &TRAJECTORY_JOINTS {
                mask[f * JOINTS + j] = 1.0;
            }
        }
        let mask = Tensor::<3>::from_data(TensorData::new(mask, [1, FRAMES, JOINTS]), dev);
        let points = randn([1, FRAMES, JOINTS, 2], dev) * mask.clone().unsqueeze_dim(3);
        let conditions =
            Conditions::planar(points.clone(), mask.clone(), points.clone(), mask.clone());
        let camera = OrthoCamera::from_degrees(22.5, 37.5, 1.0);
        let target = TrajectoryTarget::new(points, mask, &[camera]).expect("one camera per case");
        Self {
            config,
            model,
            decoder,
            conditions,
            target,
        }
    }

    /// One clip: the 50-step guided DDIM under `hook`, decoded.
    fn clip(&self, hook: &mut impl StepHook) {
        let dev = self.decoder.frame_mask.device();
        let d = &self.config.diffusion;
        let guidance = Guidance::Controlled {
            model: &self.model,
            conditions: &self.conditions,
            mapper: None,
            w: d.text_scale(),
            wiring: ConditionGuidance::Separate {
                conditions: d.guidance,
            },
        };
        let latent = [
            1,
            self.model.base.latent_tokens,
            self.model.base.positions.dims()[1],
        ];
        let text = randn([1, TEXT_DIM], &dev);
        let z0 = denoise_with(
            &Sampler::Ddim(d.ddim()),
            guidance,
            randn(latent, &dev),
            text.clone(),
            text,
            hook,
        );
        let _ = self.decoder.joints(z0).into_data();
    }

    /// Median seconds of a clip under `order` at K = 4 (`None`: unguided), and the mean
    /// objective evaluations per guided step.
    fn time(&self, order: Option<GuidanceOrder>) -> Result<(f64, f64)> {
        let Some(order) = order else {
            return Ok((seconds(2, || self.clip(&mut NoHook)), 0.0));
        };
        let config = InferenceGuidanceConfig {
            order,
            iterations: 4,
            ..self.config.guidance.clone()
        };
        let schedule = self.config.diffusion.schedule();
        let (mut evaluations, mut steps) = (0usize, 0usize);
        let s = seconds(2, || {
            let mut hook = InferenceGuidance::new(&config, &schedule, &self.decoder, &self.target)
                .expect("valid guidance");
            self.clip(&mut hook);
            evaluations += hook.trace.iter().map(|s| s.losses.len()).sum::<usize>();
            steps += hook.trace.len();
        });
        Ok((s, evaluations as f64 / steps.max(1) as f64))
    }
}

/// The measurements, tiny and paper configurations.
pub fn bench_guidance() -> Result<Vec<Measurement>> {
    let dev = Backend::from_env()?.device();
    dev.seed(0);
    let mut out = Vec::new();
    for name in ["tiny", "paper"] {
        let path = format!("configs/{name}.toml");
        let config = ExperimentConfig::read(Path::new(&path)).with_context(|| {
            format!("bench guidance reads {path} (run it from the repository root)")
        })?;
        let setup = Setup::new(config, &dev);
        let (plain, _) = setup.time(None)?;
        out.push(Measurement {
            name: format!("guidance_none_clip40_{name}_s"),
            value: plain,
            unit: "s",
        });
        for order in [GuidanceOrder::First, GuidanceOrder::Second] {
            let (s, evals) = setup.time(Some(order))?;
            let tag = format!("guidance_{}_k4", order.name());
            out.push(Measurement {
                name: format!("{tag}_added_per_clip40_{name}_s"),
                value: s - plain,
                unit: "s",
            });
            out.push(Measurement {
                name: format!("{tag}_evaluations_per_step_{name}"),
                value: evals,
                unit: "evaluations",
            });
        }
    }
    Ok(out)
}
