//! `s2a bench control`: the train-step time of the full 3D-conditioned generator (trajectory
//! ControlNet, keypose adapter and encoders on the frozen denoiser and VAE, paper
//! configuration, batch 64, `N` = 40 frames, six trajectory joints plus the keypose) and the
//! latency of one 3D-conditioned guided 50-step DDIM sample decoded to 40 frames, for the
//! paper's four-block branches and, side by side, the official whole-denoiser branches.

use anyhow::Result;
use burn::optim::GradientsParams;
use burn::prelude::*;
use data::TRAJECTORY_JOINTS;
use model::generator_loss::{ConditionNorm, GeneratorBatch, GeneratorLoss};
use model::sampling::{ConditionGuidance, Guidance, Sampler, denoise};
use model::{
    Backend, BranchDepth, Conditions, ControlConfig, ControlLossConfig, ControlledDenoiser,
    DenoiserConfig, DiffusionConfig, FeatureNorm, MotionVae, MotionVaeConfig, PositionNorm,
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

/// The generator loss on the paper-sized frozen VAE, identity statistics.
fn loss(dev: &Device) -> GeneratorLoss {
    let unit = |v: f32, k: usize| vec![v; k];
    let positions = || PositionNorm::new(&unit(0.0, 66), &unit(1.0, 66), dev);
    GeneratorLoss {
        vae: MotionVaeConfig::default().init(dev),
        schedule: DiffusionConfig::default().schedule(),
        latent: DiffusionConfig::default()
            .latents(None, MotionVaeConfig::default().latent_shape())
            .expect("the default latent map needs no statistics"),
        config: ControlLossConfig::default(),
        norm: FeatureNorm::new(&unit(0.0, 263), &unit(1.0, 263), dev),
        cond_norm: ConditionNorm {
            trajectory: positions(),
            keypose: positions(),
        },
    }
}

/// Median seconds of one AdamW step of the generator `config` builds (batch `b` × `n`
/// frames), and the trained generator in evaluation mode.
fn train_step(
    loss: &GeneratorLoss,
    config: &ControlConfig,
    (b, n): (usize, usize),
    ad: &Device,
) -> (f64, ControlledDenoiser) {
    let den_cfg = DenoiserConfig::default();
    let mut model = config.init(den_cfg.init(TEXT_DIM, ad), ad);
    let mut optim = super::adamw(0.0);
    let dev = loss.vae.positions.device();
    let motion = randn([b, n, 263], &dev).mul_scalar(0.1);
    let frame_mask = Tensor::<2>::ones([b, n], &dev);
    let text = randn([b, TEXT_DIM], ad);
    let c = conditions(b, n, ad);
    let t = model::diffusion::spread_timesteps(0, b, 1000);
    let [k, d] = [den_cfg.latent_tokens, den_cfg.transformer.d_model];
    let step = seconds(3, || {
        let batch = GeneratorBatch {
            motion: motion.clone(),
            frame_mask: frame_mask.clone(),
            text: text.clone(),
            inputs: c.clone(),
            targets: c.clone(),
            timesteps: t.clone(),
            noise: randn([b, k, d], ad),
            posterior_noise: None,
        };
        let total = loss.terms(&model, batch).total;
        let g = GradientsParams::from_grads(total.backward(), &model);
        model = optim.step(1e-4, model.clone(), g);
        let _ = model.trajectory_encoder.embedding.weight.val().into_data();
    });
    (step, model.valid())
}

/// Median seconds of one 3D-conditioned 50-step DDIM sample of `model` under `wiring`,
/// decoded by `vae` to `n` frames.
fn sample(model: &ControlledDenoiser, vae: &MotionVae, wiring: ConditionGuidance, n: usize) -> f64 {
    let dev = vae.positions.device();
    let diffusion = DiffusionConfig::default();
    let ddim = Sampler::Ddim(diffusion.ddim());
    let c = conditions(1, n, &dev);
    let text = randn([1, TEXT_DIM], &dev);
    let empty = randn([1, TEXT_DIM], &dev);
    let latent = [1, model.base.latent_tokens, model.base.positions.dims()[1]];
    seconds(3, || {
        let guidance = Guidance::Controlled {
            model,
            conditions: &c,
            mapper: None,
            w: diffusion.text_scale(),
            wiring,
        };
        let z0 = denoise(
            &ddim,
            guidance,
            randn(latent, &dev),
            text.clone(),
            empty.clone(),
        );
        let _ = vae.decode(z0, Tensor::ones([1, n], &dev)).into_data();
    })
}

/// The measurements: the paper's generator (four-block branches) and, beside it, the official
/// whole-denoiser branches (`_whole_branches`).
pub fn bench_control() -> Result<Vec<Measurement>> {
    let dev = Backend::from_env()?.device();
    dev.seed(0);
    let ad = dev.clone().autodiff();
    let loss = loss(&dev);
    let w = DiffusionConfig::default().guidance;
    let wirings = [
        ("", ConditionGuidance::Separate { conditions: w }),
        // a condition scale apart from the text's adds the frozen denoiser's pass with the text
        (
            "_condition_scale",
            ConditionGuidance::Separate {
                conditions: w / 3.0,
            },
        ),
        ("_both_halves", ConditionGuidance::Both),
    ];
    let mut out = Vec::new();
    for (depth, suffix) in [
        (BranchDepth::Blocks(4), "paper"),
        (BranchDepth::Full, "whole_branches"),
    ] {
        let config = ControlConfig {
            branch_blocks: depth,
            ..ControlConfig::default()
        };
        let (step, model) = train_step(&loss, &config, (64, 40), &ad);
        out.push(Measurement {
            name: format!("control_train_step_batch64_40frames_{suffix}_s"),
            value: step,
            unit: "s",
        });
        for (name, wiring) in wirings {
            out.push(Measurement {
                name: format!("control_ddim50_cfg{name}_sample_decode40_{suffix}_s"),
                value: sample(&model, &loss.vae, wiring, 40),
                unit: "s",
            });
        }
    }
    Ok(out)
}

/// `s2a bench align`: median seconds of one `train-align` step in the paper configuration
/// (batch 64, `N` = 40): the 2D encoders' tokens, `L_match + L_recon + L_contrast` through the
/// frozen paper-sized generator, backward into the 2D encoders, and an AdamW step.
pub fn bench_align() -> Result<Vec<Measurement>> {
    use model::mapper::{AlignBatch, align_terms};
    use model::{AlignLossConfig, MapperConfig};
    let dev = Backend::from_env()?.device();
    dev.seed(0);
    let ad = dev.clone().autodiff();
    let loss = loss(&dev);
    let control = ControlConfig::default();
    let generator = control
        .init(DenoiserConfig::default().init(TEXT_DIM, &dev), &dev)
        .valid();
    let config = MapperConfig::default();
    let mut mapper = config.init(&control, None, &ad);
    let mut optim = super::adamw(0.0);
    let (b, n) = (64, 40);
    let three_d = conditions(b, n, &dev);
    let xy = |t: &Tensor<4>| t.clone().slice(s![.., .., .., 0..2]).to_device(&ad);
    let two_d = Conditions::planar(
        xy(&three_d.trajectory),
        three_d.trajectory_mask.clone().to_device(&ad),
        xy(&three_d.keypose),
        three_d.keypose_mask.clone().to_device(&ad),
    );
    let motion = randn([b, n, 263], &dev).mul_scalar(0.1);
    let mask = Tensor::<2>::ones([b, n], &dev);
    let t = model::diffusion::spread_timesteps(0, b, 1000);
    let latent = generator.base.latent_shape(b);
    let step = seconds(3, || {
        let noised = loss.noised(motion.clone(), mask.clone(), &t, randn(latent, &ad), None);
        let batch = AlignBatch {
            three_d: &three_d,
            two_d: &two_d,
            noised: &noised,
            text: randn([b, TEXT_DIM], &ad),
        };
        let weights = AlignLossConfig::default();
        let terms = align_terms(
            &generator,
            &mapper,
            &loss.schedule,
            batch,
            &weights,
            &config,
        );
        let g = GradientsParams::from_grads(terms.total.backward(), &mapper);
        mapper = optim.step(1e-5, mapper.clone(), g);
        let _ = mapper.trajectory.embedding.weight.val().into_data();
    });
    Ok(vec![Measurement {
        name: "align_train_step_batch64_40frames_paper_s".into(),
        value: step,
        unit: "s",
    }])
}
