//! The skip stack, the VAE and the denoiser on micro configurations (Flex CPU).

use burn::module::Module;
use burn::optim::{AdamWConfig, GradientsParams};
use burn::prelude::*;
use burn::tensor::Tolerance;
use model::losses::FeatureNorm;
use model::skip::Block;
use model::{
    DenoiserConfig, DiffusionConfig, LogVarHead, MotionVaeConfig, NormPlacement,
    SkipTransformerConfig, TextToken, TrainLatent, VaeLossConfig,
};

mod common;

use common::{TEXT_DIM, randn, shape};

fn vae_config() -> MotionVaeConfig {
    MotionVaeConfig {
        max_positions: 40,
        transformer: shape(16, 3),
        ..MotionVaeConfig::default()
    }
}

fn denoiser_config() -> DenoiserConfig {
    common::denoiser_config(5)
}

fn device() -> (Device, std::sync::MutexGuard<'static, ()>) {
    common::seeded(7)
}

fn norm(device: &Device) -> FeatureNorm {
    let mean: Vec<f32> = (0..263).map(|c| (c as f32 * 0.37).sin() * 0.1).collect();
    let std: Vec<f32> = (0..263).map(|c| 0.05 + (c % 7) as f32 * 0.01).collect();
    FeatureNorm::new(&mean, &std, device)
}

#[test]
fn skip_stack_exposes_blocks_and_adds_residuals_after_each() {
    let (dev, _serial) = device();
    let stack = SkipTransformerConfig::encoder(shape(16, 5))
        .init(&dev)
        .valid();
    assert_eq!(stack.layers(), 5);
    let x = randn([2, 3, 16], &dev);
    let plain = stack.forward(x.clone(), None, None, None);
    assert_eq!(plain.blocks.len(), 5);
    assert_eq!(plain.hidden.dims(), [2, 3, 16]);
    // zero residuals change nothing
    let zeros: Vec<Tensor<3>> = (0..5).map(|_| Tensor::zeros([2, 3, 16], &dev)).collect();
    let z = stack.forward(x.clone(), None, None, Some(&zeros));
    z.hidden
        .into_data()
        .assert_approx_eq::<f32>(&plain.hidden.clone().into_data(), Tolerance::absolute(1e-6));
    // a residual on the last block shifts exactly that block's output by itself
    let mut last = zeros.clone();
    last[4] = Tensor::ones([2, 3, 16], &dev);
    let r = stack.forward(x.clone(), None, None, Some(&last));
    (r.blocks[4].clone() - plain.blocks[4].clone())
        .into_data()
        .assert_approx_eq::<f32>(
            &Tensor::<3>::ones([2, 3, 16], &dev).into_data(),
            Tolerance::absolute(1e-5),
        );
    for i in 0..4 {
        r.blocks[i].clone().into_data().assert_approx_eq::<f32>(
            &plain.blocks[i].clone().into_data(),
            Tolerance::absolute(1e-6),
        );
    }
    // a residual on block 0 reaches the output through the stack and its long skip
    let mut first = zeros;
    first[0] = Tensor::ones([2, 3, 16], &dev);
    let f = stack.forward(x, None, None, Some(&first));
    let diff = (f.hidden - plain.hidden).abs().max().into_scalar::<f32>();
    assert!(diff > 1e-3, "block-0 residual did not propagate ({diff})");
}

/// A decoder block's output computed by hand from its own sub-layers, `x` `[B, S, d]`,
/// `memory` `[B, M, d]`: post-norm `LN(x + f(x))` or pre-norm `x + f(LN(x))` per sub-layer.
fn block_by_hand(block: &Block, x: Tensor<3>, memory: Tensor<3>) -> Tensor<3> {
    let cross = block.cross.as_ref().expect("a decoder block");
    let attend = |h: Tensor<3>| block.self_attention.forward(h, None, None);
    let consult = |h: Tensor<3>| cross.attention.forward(h, Some(&memory), None);
    let feed = |h: Tensor<3>| block.feed_forward.forward(h);
    match block.placement {
        NormPlacement::Post => {
            let x = block.norm_self.forward(x.clone() + attend(x));
            let x = cross.norm.forward(x.clone() + consult(x));
            block.norm_ff.forward(x.clone() + feed(x))
        }
        NormPlacement::Pre => {
            let x = x.clone() + attend(block.norm_self.forward(x));
            let x = x.clone() + consult(cross.norm.forward(x));
            x.clone() + feed(block.norm_ff.forward(x))
        }
    }
}

#[test]
fn block_norms_sit_after_or_before_each_sub_layer() {
    let (dev, _serial) = device();
    let x = randn([2, 5, 16], &dev).mul_scalar(3.0);
    let memory = randn([2, 3, 16], &dev);
    let mut outputs = Vec::new();
    for norm in [NormPlacement::Post, NormPlacement::Pre] {
        let block = Block::new(
            &model::TransformerShape {
                norm,
                ..shape(16, 1)
            },
            true,
            &dev,
        )
        .valid();
        let out = block.forward(x.clone(), None, Some(&memory));
        out.clone().into_data().assert_approx_eq::<f32>(
            &block_by_hand(&block, x.clone(), memory.clone()).into_data(),
            Tolerance::absolute(1e-5),
        );
        outputs.push(out);
    }
    // post-norm rows are normalised (the last LayerNorm's unit weights); pre-norm rows keep
    // the residual stream's scale
    let row_sd = |t: &Tensor<3>| t.clone().var(2).sqrt().mean().into_scalar::<f32>();
    assert!(
        (row_sd(&outputs[0]) - 1.0).abs() < 0.05,
        "post {}",
        row_sd(&outputs[0])
    );
    assert!(row_sd(&outputs[1]) > 2.0, "pre {}", row_sd(&outputs[1]));
}

#[test]
fn shapes_are_validated_with_the_field_named() {
    let mut s = shape(16, 4);
    assert!(
        s.validate("vae.transformer", true)
            .unwrap_err()
            .to_string()
            .contains("odd")
    );
    s.layers = 3;
    s.heads = 3;
    assert!(
        s.validate("vae.transformer", true)
            .unwrap_err()
            .to_string()
            .contains("vae.transformer")
    );
}

#[test]
fn vae_shapes_and_zero_padding() {
    let (dev, _serial) = device();
    let vae = vae_config().init(&dev).valid();
    let x = randn([3, 20, 263], &dev);
    let mask = Tensor::<2>::from_data(
        TensorData::new(
            (0..3 * 20)
                .map(|i| {
                    if i % 20 < [20, 12, 5][i / 20] {
                        1.0f32
                    } else {
                        0.0
                    }
                })
                .collect::<Vec<_>>(),
            [3, 20],
        ),
        &dev,
    );
    let dist = vae.encode(x, mask.clone());
    assert_eq!(dist.mean.dims(), [3, 1, 16]);
    let rec = vae.decode(dist.mean, mask.clone());
    assert_eq!(rec.dims(), [3, 20, 263]);
    let padded = rec
        .slice(s![1..2, 12..20, ..])
        .abs()
        .max()
        .into_scalar::<f32>();
    assert_eq!(padded, 0.0);
}

#[test]
fn a_linear_log_variance_head_sets_the_posterior_width_apart_from_the_means() {
    let (dev, _serial) = device();
    let config = MotionVaeConfig {
        log_var: LogVarHead::Linear,
        ..vae_config()
    };
    let mut vae = config.init(&dev).valid();
    let x = randn([2, 10, 263], &dev);
    let mask = Tensor::<2>::ones([2, 10], &dev);
    let before = vae.encode(x.clone(), mask.clone());
    // a zero weight and a bias of −4: every log-variance is −4, and the means do not move
    let head = vae.log_var_head.take().expect("a linear head");
    vae.log_var_head = Some(burn::nn::Linear {
        weight: burn::module::Param::from_tensor(head.weight.val().zeros_like()),
        bias: Some(burn::module::Param::from_tensor(Tensor::<1>::full(
            [16],
            -4.0,
            &dev,
        ))),
    });
    let after = vae.encode(x, mask);
    after
        .mean
        .into_data()
        .assert_approx_eq::<f32>(&before.mean.into_data(), Tolerance::absolute(1e-6));
    let lv = after.log_var.into_data().try_to_vec::<f32>().unwrap();
    assert!(lv.iter().all(|&v| v == -4.0), "{lv:?}");
    // the official wiring has no head: the log-variances are LayerNorm outputs
    assert!(vae_config().init(&dev).log_var_head.is_none());
}

#[test]
fn the_denoiser_learns_the_posterior_mean_or_a_draw_of_the_posterior() {
    let (dev, _serial) = device();
    let dist = model::LatentDistribution {
        mean: randn([2, 1, 16], &dev),
        log_var: Tensor::<3>::full([2, 1, 16], -2.0, &dev),
    };
    let mean = TrainLatent::Mean.of(dist.clone());
    mean.into_data()
        .assert_eq(&dist.mean.clone().into_data(), true);
    // a draw scatters around the mean with sd e^(−1)
    let spread = (TrainLatent::Sample.of(dist.clone()) - dist.mean.clone())
        .powi_scalar(2)
        .mean()
        .sqrt()
        .into_scalar::<f32>();
    assert!((0.15..0.6).contains(&spread), "{spread}");
    // the scale maps the mean onto z₀ and back
    let map = model::LatentMap {
        draw: TrainLatent::Mean,
        scale: 0.5,
        stats: None,
    };
    let z0 = map.to_diffusion(dist.clone());
    z0.clone().into_data().assert_approx_eq::<f32>(
        &(dist.mean.clone() * 0.5).into_data(),
        Tolerance::absolute(1e-6),
    );
    map.to_vae(z0)
        .into_data()
        .assert_approx_eq::<f32>(&dist.mean.into_data(), Tolerance::absolute(1e-6));
}
#[test]
fn per_element_statistics_give_every_latent_element_unit_scale_and_map_back() {
    let (dev, _serial) = device();
    // element e of 64 latents [4, 2] spreads with sd 0.1 · (e + 1) around e
    let n = 64;
    let spread: Vec<f32> = (0..8).map(|e| 0.1 * (e + 1) as f32).collect();
    let centre: Vec<f32> = (0..8).map(|e| e as f32).collect();
    let sd = Tensor::<1>::from_floats(spread.as_slice(), &dev).reshape([1, 4, 2]);
    let mu = Tensor::<1>::from_floats(centre.as_slice(), &dev).reshape([1, 4, 2]);
    let latents = randn([n, 4, 2], &dev) * sd + mu;
    let stats = model::LatentStats::of(latents.clone()).unwrap();
    let config = DiffusionConfig {
        latent_norm: model::LatentNorm::PerElement,
        latent_scale: 2.0,
        ..DiffusionConfig::default()
    };
    // the statistics are required and must fit the latent
    assert!(config.latents(None, [4, 2]).is_err());
    assert!(config.latents(Some(stats.clone()), [2, 4]).is_err());
    let map = config.latents(Some(stats), [4, 2]).unwrap();
    let dist = model::LatentDistribution {
        mean: latents.clone(),
        log_var: Tensor::<3>::zeros([n, 4, 2], &dev),
    };
    let z0 = map.of_mean(dist);
    // every element: mean 0 and sd = the scale, whatever its own spread
    let mean = z0.clone().mean_dim(0);
    let var = (z0.clone() - mean.clone()).powi_scalar(2).mean_dim(0);
    mean.into_data().assert_approx_eq::<f32>(
        &Tensor::<3>::zeros([1, 4, 2], &dev).into_data(),
        Tolerance::absolute(1e-4),
    );
    var.sqrt().into_data().assert_approx_eq::<f32>(
        &Tensor::<3>::full([1, 4, 2], 2.0, &dev).into_data(),
        Tolerance::absolute(1e-4),
    );
    map.to_vae(z0)
        .into_data()
        .assert_approx_eq::<f32>(&latents.into_data(), Tolerance::absolute(1e-4));
    // without per-element statistics the latents keep their spread
    let plain = DiffusionConfig::default().latents(None, [4, 2]).unwrap();
    assert!(plain.stats.is_none());
}

#[test]
fn padding_frames_do_not_change_the_vae_loss() {
    let (dev, _serial) = device();
    let vae = vae_config().init(&dev).valid();
    let lengths = [16usize, 9];
    let t = 16;
    let mask_data: Vec<f32> = (0..2 * t)
        .map(|i| if i % t < lengths[i / t] { 1.0 } else { 0.0 })
        .collect();
    let mask = Tensor::<2>::from_data(TensorData::new(mask_data, [2, t]), &dev);
    let x = randn([2, t, 263], &dev) * mask.clone().unsqueeze_dim::<3>(2);
    // the same batch with garbage in the padding frames, and with a longer padded tail
    let garbage = randn([2, t, 263], &dev).mul_scalar(50.0)
        * (mask.clone().neg().add_scalar(1.0)).unsqueeze_dim::<3>(2);
    let x_garbage = x.clone() + garbage;
    let x_longer = Tensor::cat(vec![x.clone(), randn([2, 6, 263], &dev)], 1);
    let mask_longer = Tensor::cat(vec![mask.clone(), Tensor::zeros([2, 6], &dev)], 1);
    let noise = randn([2, 1, 16], &dev);
    let cfg = VaeLossConfig::default();
    let n = norm(&dev);
    let loss = |x: Tensor<3>, m: Tensor<2>| {
        let (rec, dist) = vae.reconstruct(x.clone(), m.clone(), noise.clone());
        let l = cfg.loss(rec, x, &m, &dist, &n);
        [l.total, l.features, l.joints, l.kl].map(|t| t.into_scalar::<f32>())
    };
    let base = loss(x.clone(), mask.clone());
    let with_garbage = loss(x_garbage, mask.clone());
    let longer = loss(x_longer, mask_longer);
    for k in 0..4 {
        assert!(
            (base[k] - with_garbage[k]).abs() <= 1e-5 * base[k].abs().max(1.0),
            "{k}: {base:?} vs {with_garbage:?}"
        );
        assert!(
            (base[k] - longer[k]).abs() <= 1e-5 * base[k].abs().max(1.0),
            "{k}: {base:?} vs {longer:?}"
        );
    }
    assert!(base[2] > 0.0 && base[1] > 0.0);
}

#[test]
fn a_few_adamw_steps_reduce_the_vae_loss_on_a_fixed_batch() {
    let (dev, _serial) = device();
    let ad = dev.clone().autodiff();
    let mut vae = vae_config().init(&ad);
    let x = randn([4, 12, 263], &dev).mul_scalar(0.5);
    let mask = Tensor::<2>::ones([4, 12], &dev);
    let n = norm(&dev);
    let cfg = VaeLossConfig::default();
    let mut optim = AdamWConfig::new()
        .with_epsilon(1e-8)
        .with_weight_decay(0.0)
        .init();
    let mut losses = Vec::new();
    for _ in 0..60 {
        let dist = vae.encode(x.clone().autodiff(), mask.clone().autodiff());
        let rec = vae.decode(dist.mean.clone(), mask.clone().autodiff());
        let l = cfg
            .loss(
                rec,
                x.clone().autodiff(),
                &mask.clone().autodiff(),
                &dist,
                &n,
            )
            .total;
        losses.push(l.clone().into_scalar::<f32>());
        let g = GradientsParams::from_grads(l.backward(), &vae);
        vae = optim.step(2e-3, vae, g);
    }
    assert!(losses[59] < 0.7 * losses[0], "{losses:?}");
}

#[test]
fn a_few_adamw_steps_reduce_the_denoiser_loss_on_a_fixed_batch() {
    let (dev, _serial) = device();
    let ad = dev.clone().autodiff();
    let mut den = denoiser_config().init(TEXT_DIM, &ad);
    let z = randn([8, 1, 16], &ad);
    let eps = randn([8, 1, 16], &ad);
    let t = Tensor::<1>::from_floats([5., 100., 250., 400., 600., 750., 900., 999.], &ad);
    let text = randn([8, 12], &ad);
    let mut optim = AdamWConfig::new()
        .with_epsilon(1e-8)
        .with_weight_decay(0.0)
        .init();
    let mut losses = Vec::new();
    for _ in 0..40 {
        let pred = den.forward(z.clone(), t.clone(), text.clone(), None);
        let l = (pred - eps.clone()).powi_scalar(2).mean();
        losses.push(l.clone().into_scalar::<f32>());
        let g = GradientsParams::from_grads(l.backward(), &den);
        den = optim.step(2e-3, den, g);
    }
    assert!(losses[39] < 0.5 * losses[0], "{losses:?}");
}

#[test]
fn save_then_load_gives_identical_outputs() {
    let (dev, _serial) = device();
    let dir = tempfile::tempdir().unwrap();
    let vae = vae_config().init(&dev);
    let den = denoiser_config().init(TEXT_DIM, &dev);
    vae.clone().save_file(dir.path().join("vae.bpk")).unwrap();
    den.clone().save_file(dir.path().join("den.bpk")).unwrap();
    dev.seed(99); // fresh weights differ from the saved ones
    let vae2 = vae_config()
        .init(&dev)
        .try_load_file(dir.path().join("vae.bpk"))
        .unwrap();
    let den2 = denoiser_config()
        .init(TEXT_DIM, &dev)
        .try_load_file(dir.path().join("den.bpk"))
        .unwrap();
    let x = randn([2, 10, 263], &dev);
    let m = Tensor::<2>::ones([2, 10], &dev);
    let a = vae.valid().encode(x.clone(), m.clone()).mean;
    let b = vae2.valid().encode(x, m).mean;
    assert_eq!(a.into_data(), b.into_data());
    let (z, t, txt) = (
        randn([2, 1, 16], &dev),
        Tensor::<1>::from_floats([3.0, 700.0], &dev),
        randn([2, 12], &dev),
    );
    let a = den.valid().forward(z.clone(), t.clone(), txt.clone(), None);
    let b = den2.valid().forward(z, t, txt, None);
    assert_eq!(a.into_data(), b.into_data());
}

#[test]
fn the_text_token_variants_have_their_token_counts() {
    let (dev, _serial) = device();
    let mut cfg = denoiser_config();
    assert_eq!(cfg.tokens(), 3);
    cfg.text_token = TextToken::AddToTime;
    assert_eq!(cfg.tokens(), 2);
    let den = cfg.init(TEXT_DIM, &dev).valid();
    let out = den.forward_blocks(
        randn([2, 1, 16], &dev),
        Tensor::from_floats([1.0, 2.0], &dev),
        randn([2, 12], &dev),
        None,
    );
    assert_eq!(out.hidden.dims(), [2, 2, 16]);
    // the text matters
    let z = randn([2, 1, 16], &dev);
    let t = Tensor::<1>::from_floats([500.0, 500.0], &dev);
    let a = den.forward(z.clone(), t.clone(), randn([2, 12], &dev), None);
    let b = den.forward(z, t, randn([2, 12], &dev), None);
    assert!((a - b).abs().max().into_scalar::<f32>() > 1e-4);
}

#[test]
fn relative_velocities_are_root_relative_and_in_metres_per_second() {
    let (dev, _serial) = device();
    // joint 1 moves 1 cm per frame along x; every joint, the root included, glides 5 cm along z
    let data: Vec<f32> = (0..4)
        .flat_map(|f| {
            (0..22).flat_map(move |j| {
                let x = if j == 1 { 0.01 * f as f32 } else { 0.0 };
                [x, 1.0, 0.05 * f as f32]
            })
        })
        .collect();
    let joints = Tensor::<4>::from_data(TensorData::new(data, [1, 4, 22, 3]), &dev);
    let v = model::losses::relative_velocity(joints)
        .into_data()
        .try_to_vec::<f32>()
        .unwrap();
    assert_eq!(v.len(), 3 * 21 * 3);
    for (k, &value) in v.iter().enumerate() {
        let (joint, axis) = (k / 3 % 21 + 1, k % 3);
        let want = if joint == 1 && axis == 0 { 0.2 } else { 0.0 };
        assert!((value - want).abs() < 1e-5, "{k}: {value}");
    }
}

#[test]
fn the_foot_contact_loss_penalises_grounded_feet_that_move() {
    let (dev, _serial) = device();
    // the left foot (joint 10) slides 5 cm per frame (1 m/s) along x; the rest stands still
    let data: Vec<f32> = (0..4)
        .flat_map(|f| {
            (0..22).flat_map(move |j| {
                let x = if j == 10 { 0.05 * f as f32 } else { 0.0 };
                [x, 0.0, 0.0]
            })
        })
        .collect();
    let joints = Tensor::<4>::from_data(TensorData::new(data, [1, 4, 22, 3]), &dev);
    // labels (left ankle, left foot, right ankle, right foot) per frame
    let labels = |rows: [[f32; 4]; 4]| {
        Tensor::<3>::from_data(TensorData::new(rows.concat(), [1, 4, 4]), &dev)
    };
    let loss = |contact: Tensor<3>, mask: &Tensor<2>| {
        model::losses::foot_contact_loss(joints.clone(), contact, mask).into_scalar::<f32>()
    };
    let all = Tensor::<2>::ones([1, 4], &dev);
    let foot_at_0 = labels([[0.0, 1.0, 0.0, 0.0], [0.0; 4], [0.0; 4], [0.0; 4]]);
    // one grounded step at 1 m/s along x: SmoothL1 0.5 over its three axes
    assert!((loss(foot_at_0.clone(), &all) - 0.5 / 3.0).abs() < 1e-6);
    // grounded joints that stand still cost nothing
    let still = labels([[1.0, 0.0, 1.0, 1.0]; 4]);
    assert!(loss(still, &all).abs() < 1e-7);
    // a step into a padded frame does not count
    let first = Tensor::<2>::from_floats([[1.0, 0.0, 0.0, 0.0]], &dev);
    assert!(loss(foot_at_0, &first).abs() < 1e-7);
    // and a foot grounded in every step slides in all three
    let always = labels([[0.0, 1.0, 0.0, 0.0]; 4]);
    assert!((loss(always, &all) - 0.5 / 3.0).abs() < 1e-6);
}

#[test]
fn each_sample_of_a_batch_is_denoised_on_its_own() {
    // data-parallel training splits batches by rows: no sample may see another
    let (dev, _serial) = device();
    let dev = dev.autodiff();
    let mut cfg = denoiser_config();
    cfg.transformer.dropout = 0.0;
    let den = cfg.init(TEXT_DIM, &dev);
    let z = randn([4, 1, 16], &dev);
    let t = Tensor::<1>::from_floats([5., 300., 700., 999.], &dev);
    let text = randn([4, 12], &dev);
    let whole = den.forward(z.clone(), t.clone(), text.clone(), None);
    for rows in [0..2, 2..4, 1..2] {
        let part = den.forward(
            z.clone().slice(s![rows.clone(), .., ..]),
            t.clone().slice(s![rows.clone()]),
            text.clone().slice(s![rows.clone(), ..]),
            None,
        );
        part.into_data().assert_approx_eq::<f32>(
            &whole.clone().slice(s![rows, .., ..]).into_data(),
            Tolerance::absolute(1e-5),
        );
    }
}
