//! `s2a bench control`: the train-step time of the full 3D-conditioned generator (trajectory
//! ControlNet, keypose adapter and encoders on the frozen denoiser and VAE, paper
//! configuration, batch 64, `N` = 40 frames, six trajectory joints plus the keypose) and the
//! latency of one 3D-conditioned guided 50-step DDIM sample decoded to 40 frames.

use anyhow::Result;
use burn::optim::{AdamWConfig, GradientsParams};
use burn::prelude::*;
use data::TRAJECTORY_JOINTS;
use model::generator_loss::{ConditionNorm, GeneratorBatch, GeneratorLoss};
use model::sampling::{ConditionGuidance, Guidance, denoise};
use model::{
    Backend, Conditions, ControlConfig, ControlLossConfig, DenoiserConfig, DiffusionConfig,
    FeatureNorm, MotionVaeConfig, PositionNorm,
};
use motion::skeleton::JOINTS;

use super::mld::{TEXT_DIM, randn, seconds};
use super::timer::Measurement;

/// Random normalised conditions for `b` windows of `n` frames: the six evaluation joints on
/// every frame and the keypose on frame 0.
fn conditions(b: usize, n: usize, device: &Device) -> Conditions {
    let mut traj = vec![0f32; b * n * JOINTS];
    let mut key = vec![0f32; b * n * JOINTS];
    for i in 0..b {
        for f in 0..n {
            for &j in &TRAJECTORY_JOINTS {
                traj[(i * n + f) * JOINTS + j] = 1.0;
            }
        }
        for j in 0..JOINTS {
            key[i * n * JOINTS + j] = 1.0;
        }
    }
    let mask = |v: Vec<f32>| Tensor::<3>::from_data(TensorData::new(v, [b, n, JOINTS]), device);
    let (tm, km) = (mask(traj), mask(key));
    let values = |m: &Tensor<3>| randn([b, n, JOINTS, 3], device) * m.clone().unsqueeze_dim(3);
    Conditions {
        trajectory: values(&tm),
        trajectory_mask: tm,
        keypose: values(&km),
        keypose_mask: km,
    }
}

/// The measurements (paper configuration).
pub fn bench_control() -> Result<Vec<Measurement>> {
    let dev = Backend::from_env()?.device();
    dev.seed(0);
    let ad = dev.clone().autodiff();
    let (b, n) = (64, 40);
    let den_cfg = DenoiserConfig::default();
    let unit = |v: f32, k: usize| vec![v; k];
    let loss = GeneratorLoss {
        vae: MotionVaeConfig::default().init(&dev),
        schedule: DiffusionConfig::default().schedule(),
        config: ControlLossConfig::default(),
        norm: FeatureNorm::new(&unit(0.0, 263), &unit(1.0, 263), &dev),
        cond_norm: ConditionNorm {
            trajectory: PositionNorm::new(&unit(0.0, 66), &unit(1.0, 66), &dev),
            keypose: PositionNorm::new(&unit(0.0, 66), &unit(1.0, 66), &dev),
        },
    };
    let mut model = ControlConfig::default().init(den_cfg.init(TEXT_DIM, &ad), &ad);
    let mut optim = AdamWConfig::new()
        .with_epsilon(1e-8)
        .with_weight_decay(0.0)
        .init();
    let motion = randn([b, n, 263], &dev).mul_scalar(0.1);
    let frame_mask = Tensor::<2>::ones([b, n], &dev);
    let text = randn([b, TEXT_DIM], &ad);
    let c = conditions(b, n, &ad);
    let t = model::diffusion::spread_timesteps(0, b, 1000);
    let [k, d] = [den_cfg.latent_tokens, den_cfg.transformer.d_model];
    let step = seconds(3, || {
        let noise = randn([b, k, d], &ad);
        let batch = GeneratorBatch {
            motion: motion.clone(),
            frame_mask: frame_mask.clone(),
            text: text.clone(),
            conditions: c.clone(),
            timesteps: t.clone(),
            noise,
        };
        let total = loss.terms(&model, batch).total;
        let g = GradientsParams::from_grads(total.backward(), &model);
        model = optim.step(1e-4, model.clone(), g);
        let _ = model.trajectory_encoder.embedding.weight.val().into_data();
    });

    let model = model.valid();
    let vae = loss.vae;
    let diffusion = DiffusionConfig::default();
    let ddim = diffusion.ddim();
    let c = conditions(1, n, &dev);
    let text = randn([1, TEXT_DIM], &dev);
    let empty = randn([1, TEXT_DIM], &dev);
    let latency = |wiring: ConditionGuidance| {
        seconds(3, || {
            let guidance = Guidance::Controlled {
                model: &model,
                conditions: &c,
                w: diffusion.guidance,
                wiring,
            };
            let z = randn([1, k, d], &dev);
            let z0 = denoise(&ddim, guidance, z, text.clone(), empty.clone());
            let _ = vae.decode(z0, Tensor::ones([1, n], &dev)).into_data();
        })
    };
    let cond_half = latency(ConditionGuidance::Separate {
        conditions: diffusion.guidance,
    });
    // a condition scale apart from the text's adds the frozen denoiser's pass with the text
    let separate = latency(ConditionGuidance::Separate {
        conditions: diffusion.guidance / 3.0,
    });
    let both = latency(ConditionGuidance::Both);
    Ok(vec![
        Measurement {
            name: "control_train_step_batch64_40frames_paper_s".into(),
            value: step,
            unit: "s",
        },
        Measurement {
            name: "control_ddim50_cfg_sample_decode40_paper_s".into(),
            value: cond_half,
            unit: "s",
        },
        Measurement {
            name: "control_ddim50_cfg_condition_scale_sample_decode40_paper_s".into(),
            value: separate,
            unit: "s",
        },
        Measurement {
            name: "control_ddim50_cfg_both_halves_sample_decode40_paper_s".into(),
            value: both,
            unit: "s",
        },
    ])
}
