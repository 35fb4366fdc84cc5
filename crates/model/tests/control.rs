//! The controlled generator at initialisation and after a training step (micro sizes, Flex).

use burn::module::Module;
use burn::optim::{AdamWConfig, GradientsParams};
use burn::prelude::*;
use burn::tensor::Distribution;
use model::{
    ConditionEncoderConfig, Conditions, ControlConfig, ControlVariant, ControlledDenoiser,
    DenoiserConfig, TransformerShape,
};

/// The device generator is process-wide: the tests here draw one at a time.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn shape(layers: usize) -> TransformerShape {
    TransformerShape {
        d_model: 16,
        d_ff: 32,
        heads: 2,
        layers,
        dropout: 0.1,
    }
}

fn config(variant: ControlVariant) -> ControlConfig {
    ControlConfig {
        variant,
        trajectory_encoder: ConditionEncoderConfig {
            max_positions: 16,
            transformer: shape(3),
            ..ConditionEncoderConfig::default()
        },
        keypose_encoder: ConditionEncoderConfig {
            skip: false,
            max_positions: 16,
            transformer: shape(2),
            ..ConditionEncoderConfig::default()
        },
        control_scale: 1.0,
        text_update: model::TextUpdate::Clean,
        controlnet_first_steps: 0,
        condition_guidance: None,
    }
}

fn denoiser_config() -> DenoiserConfig {
    DenoiserConfig {
        text_dim: 12,
        time_features: 16,
        max_positions: 4,
        transformer: shape(3),
        ..DenoiserConfig::default()
    }
}

/// Every float parameter of `m`, in visiting order.
fn flat<M: Module>(m: &M) -> Vec<f32> {
    struct Collect(Vec<f32>);
    impl burn::module::ModuleVisitor for Collect {
        fn visit_float<const D: usize>(&mut self, p: &burn::module::Param<Tensor<D>>) {
            self.0
                .extend(p.val().into_data().try_to_vec::<f32>().unwrap());
        }
    }
    let mut c = Collect(Vec::new());
    m.visit(&mut c);
    c.0
}

fn randn<const D: usize>(s: [usize; D], device: &Device) -> Tensor<D> {
    Tensor::random(s, Distribution::Normal(0.0, 1.0), device)
}

/// Batch of 2 with a 10-frame window: trajectories of joints 0 and 10 on frames 0..6, the
/// keypose on frame 0.
fn conditions(device: &Device) -> Conditions {
    let (b, n) = (2, 10);
    let mut tm = vec![0.0f32; b * n * 22];
    let mut km = vec![0.0f32; b * n * 22];
    for i in 0..b {
        for f in 0..6 {
            tm[(i * n + f) * 22] = 1.0;
            tm[(i * n + f) * 22 + 10] = 1.0;
        }
        for j in 0..22 {
            km[i * n * 22 + j] = 1.0;
        }
    }
    let tm = Tensor::<3>::from_data(TensorData::new(tm, [b, n, 22]), device);
    let km = Tensor::<3>::from_data(TensorData::new(km, [b, n, 22]), device);
    Conditions {
        trajectory: randn([b, n, 22, 3], device) * tm.clone().unsqueeze_dim::<4>(3),
        trajectory_mask: tm,
        keypose: randn([b, n, 22, 3], device) * km.clone().unsqueeze_dim::<4>(3),
        keypose_mask: km,
    }
}

/// A latent `[2, 1, 16]`, timesteps 10 and 900, and text embeddings `[2, 12]`.
fn inputs(device: &Device) -> (Tensor<3>, Tensor<1>, Tensor<2>) {
    (
        randn([2, 1, 16], device),
        Tensor::<1>::from_floats([10.0, 900.0], device),
        randn([2, 12], device),
    )
}

/// `steps` AdamW steps (lr 1e-3) of `g` towards `target` at `(z_t, t, text)` under `c`.
fn fit(
    mut g: ControlledDenoiser,
    steps: usize,
    (z, t, text): (&Tensor<3>, &Tensor<1>, &Tensor<2>),
    c: &Conditions,
    target: &Tensor<3>,
) -> ControlledDenoiser {
    let mut optim = AdamWConfig::new()
        .with_epsilon(1e-8)
        .with_weight_decay(0.0)
        .init();
    for _ in 0..steps {
        let l = (g.forward(z.clone(), t.clone(), text.clone(), c) - target.clone())
            .powi_scalar(2)
            .mean();
        let grads = GradientsParams::from_grads(l.backward(), &g);
        g = optim.step(1e-3, g, grads);
    }
    g
}

#[test]
fn at_initialisation_every_variant_equals_the_frozen_denoiser() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dev = Device::flex();
    dev.seed(3);
    let base = denoiser_config().init(&dev);
    let c = conditions(&dev);
    let (z, t, text) = inputs(&dev);
    let plain = base
        .valid()
        .forward(z.clone(), t.clone(), text.clone(), None);
    for v in [
        ControlVariant::Full,
        ControlVariant::SingleControlNet,
        ControlVariant::DoubleControlNet,
        ControlVariant::GlobalKeypose,
    ] {
        let g = config(v).init(base.clone(), &dev).valid();
        let out = g.forward(z.clone(), t.clone(), text.clone(), &c);
        assert_eq!(out.into_data(), plain.clone().into_data(), "{v:?}");
    }
}

#[test]
fn a_step_moves_only_the_trainable_parts_and_gradients_reach_the_encoders() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dev = Device::flex();
    dev.seed(4);
    let ad = dev.clone().autodiff();
    let base = denoiser_config().init(&ad);
    let mut g = config(ControlVariant::Full).init(base, &ad);
    let c = conditions(&ad);
    let (z, t, text) = inputs(&ad);
    let target = randn([2, 1, 16], &ad);
    let base_before = flat(&g.base);
    let enc_before = g.trajectory_encoder.embedding.weight.val().into_data();
    let kenc_before = g
        .keypose_encoder
        .as_ref()
        .unwrap()
        .embedding
        .weight
        .val()
        .into_data();
    let head_before = g.adapter.as_ref().unwrap().heads[0]
        .weight
        .val()
        .into_data();
    g = fit(g, 6, (&z, &t, &text), &c, &target);
    assert_eq!(flat(&g.base), base_before, "frozen weights moved");
    assert_ne!(
        g.adapter.as_ref().unwrap().heads[0]
            .weight
            .val()
            .into_data(),
        head_before
    );
    // gradients reach the encoders once the zero-initialised layers between them and the
    // output have moved: adapter heads (step 1), ControlNet heads (2), the latent embedding (3)
    assert_ne!(
        g.trajectory_encoder.embedding.weight.val().into_data(),
        enc_before,
        "E_tr did not train"
    );
    assert_ne!(
        g.keypose_encoder
            .as_ref()
            .unwrap()
            .embedding
            .weight
            .val()
            .into_data(),
        kenc_before,
        "E_k did not train"
    );
    // and the conditions now change the output
    let g = g.valid();
    let c2 = conditions(&dev);
    let a = g.forward(
        z.clone().inner(),
        t.clone().inner(),
        text.clone().inner(),
        &Conditions {
            trajectory: c.trajectory.clone().inner(),
            trajectory_mask: c.trajectory_mask.clone().inner(),
            keypose: c.keypose.clone().inner(),
            keypose_mask: c.keypose_mask.clone().inner(),
        },
    );
    let b = g.forward(z.inner(), t.inner(), text.inner(), &c2);
    assert!((a - b).abs().max().into_scalar::<f32>() > 1e-6);
}

#[test]
fn condition_losses_count_joint_frames_and_keypose_frames() {
    let _guard = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dev = Device::default();
    // two samples of 3 frames: a keypose on frame 1 of sample 0 (all 22 joints), none in
    // sample 1; every coordinate off by 0.1 m
    let mut m = vec![0f32; 2 * 3 * 22];
    for j in 0..22 {
        m[22 + j] = 1.0;
    }
    let mask = Tensor::<3>::from_data(TensorData::new(m, [2, 3, 22]), &dev);
    let pred = Tensor::<4>::full([2, 3, 22, 3], 0.1, &dev);
    let target = Tensor::<4>::zeros([2, 3, 22, 3], &dev);
    let per_frame =
        model::masked_pose_loss(pred.clone(), target.clone(), &mask).into_scalar::<f32>();
    let per_joint = model::masked_position_loss(pred, target, &mask).into_scalar::<f32>();
    assert!((per_frame - 22.0 * 3.0 * 0.01).abs() < 1e-5, "{per_frame}");
    assert!((per_joint - 3.0 * 0.01).abs() < 1e-6, "{per_joint}");
}

#[test]
fn the_in_place_text_update_accumulates_the_keypose_term_across_steps() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dev = Device::flex();
    dev.seed(5);
    let base = denoiser_config().init(&dev).valid();
    let c = conditions(&dev);
    let (z, t, text) = inputs(&dev);
    let clean = config(ControlVariant::Full)
        .init(base.clone(), &dev)
        .valid();
    let mut cfg = config(ControlVariant::Full);
    cfg.text_update = model::TextUpdate::InPlace;
    assert!(cfg.init(base.clone(), &dev).text_in_place);
    let mut in_place = clean.clone();
    in_place.text_in_place = true;
    // clean: the frozen denoiser reads `a` and the next step starts from `a` again
    let (eps, next) = clean.step(z.clone(), t.clone(), text.clone(), &c, None);
    let plain = base.forward(z.clone(), t.clone(), text.clone(), None);
    assert_eq!(eps.into_data(), plain.into_data());
    assert_eq!(next.into_data(), text.clone().into_data());
    // in place: it reads a + k, and the term builds up (a + k, then a + 2k)
    let tokens = in_place.encode(&c);
    let (eps1, a1) = in_place.step(z.clone(), t.clone(), text.clone(), &c, Some(&tokens));
    let (_, a2) = in_place.step(z.clone(), t.clone(), a1.clone(), &c, Some(&tokens));
    // encoding once gives what encoding at every step gives
    let (eps_lazy, a1_lazy) = in_place.step(z.clone(), t.clone(), text.clone(), &c, None);
    assert_eq!(eps_lazy.into_data(), eps1.clone().into_data());
    assert_eq!(a1_lazy.into_data(), a1.clone().into_data());
    let k = a1.clone() - text.clone();
    let k_size = k.clone().abs().max().into_scalar::<f32>();
    assert!(k_size > 1e-3, "keypose term {k_size}");
    let twice = (a2 - text.clone() - k.clone().mul_scalar(2.0))
        .abs()
        .max()
        .into_scalar::<f32>();
    assert!(
        twice < 1e-4 * k_size.max(1.0),
        "a + 2k expected, off by {twice}"
    );
    let grounded = base.forward(z, t, a1, None);
    assert_eq!(eps1.into_data(), grounded.into_data());
}

#[test]
fn in_the_controlnet_first_phase_only_the_trajectory_branch_trains() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dev = Device::flex();
    dev.seed(6);
    let ad = dev.clone().autodiff();
    let mut g = config(ControlVariant::Full).init(denoiser_config().init(&ad), &ad);
    assert!(g.chains_controlnet());
    g.controlnet_only = true;
    let c = conditions(&ad);
    let (z, t, text) = inputs(&ad);
    let target = randn([2, 1, 16], &ad);
    let adapter_before = flat(g.adapter.as_ref().unwrap());
    let heads_before = g.controlnet.heads[0].weight.val().into_data();
    g = fit(g, 4, (&z, &t, &text), &c, &target);
    assert_eq!(
        flat(g.adapter.as_ref().unwrap()),
        adapter_before,
        "adapter moved"
    );
    assert_ne!(g.controlnet.heads[0].weight.val().into_data(), heads_before);
    // the residuals now reach the denoiser directly; the full path starts from zero heads
    let g = g.valid();
    let plain = g.base.forward(
        z.clone().inner(),
        t.clone().inner(),
        text.clone().inner(),
        None,
    );
    let c = Conditions {
        trajectory: c.trajectory.inner(),
        trajectory_mask: c.trajectory_mask.inner(),
        keypose: c.keypose.inner(),
        keypose_mask: c.keypose_mask.inner(),
    };
    let (zi, ti, texti) = (z.inner(), t.inner(), text.inner());
    let first = g.forward(zi.clone(), ti.clone(), texti.clone(), &c);
    assert_ne!(first.into_data(), plain.clone().into_data());
    let mut full = g.clone();
    full.controlnet_only = false;
    assert_eq!(
        full.forward(zi, ti, texti, &c).into_data(),
        plain.into_data()
    );
}
