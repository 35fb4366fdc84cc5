//! The controlled generator at initialisation and after a training step (micro sizes, Flex).

use burn::optim::{AdamWConfig, GradientsParams};
use burn::prelude::*;
use model::{
    BranchDepth, Conditions, ControlConfig, ControlVariant, ControlledDenoiser, DoubleKeypose,
};

mod common;

use common::{conditions, control_config as config, flat, inner, inputs, randn, seeded};

/// Every variant, with both keypose wirings of the Double ControlNet.
const VARIANTS: [(ControlVariant, DoubleKeypose); 5] = [
    (ControlVariant::Full, DoubleKeypose::ActionWord),
    (ControlVariant::SingleControlNet, DoubleKeypose::ActionWord),
    (ControlVariant::DoubleControlNet, DoubleKeypose::ActionWord),
    (ControlVariant::DoubleControlNet, DoubleKeypose::Latent),
    (ControlVariant::GlobalKeypose, DoubleKeypose::ActionWord),
];

/// The micro denoiser of these tests (3 blocks).
fn denoiser_config() -> model::DenoiserConfig {
    common::denoiser_config(3)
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
    let (dev, _serial) = seeded(3);
    let base = denoiser_config().init(common::TEXT_DIM, &dev);
    let c = conditions(&dev);
    let (z, t, text) = inputs(&dev);
    let plain = base
        .valid()
        .forward(z.clone(), t.clone(), text.clone(), None);
    for (v, double_keypose) in VARIANTS {
        let cfg = ControlConfig {
            double_keypose,
            ..config(v)
        };
        let g = cfg.init(base.clone(), &dev).valid();
        let out = g.forward(z.clone(), t.clone(), text.clone(), &c);
        assert_eq!(
            out.into_data(),
            plain.clone().into_data(),
            "{v:?} {double_keypose:?}"
        );
    }
}

#[test]
fn a_step_moves_only_the_trainable_parts_and_gradients_reach_the_encoders() {
    let (dev, _serial) = seeded(4);
    let ad = dev.clone().autodiff();
    let base = denoiser_config().init(common::TEXT_DIM, &ad);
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
        &inner(&c),
    );
    let b = g.forward(z.inner(), t.inner(), text.inner(), &c2);
    assert!((a - b).abs().max().into_scalar::<f32>() > 1e-6);
}

#[test]
fn condition_losses_count_joint_frames_and_keypose_frames() {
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
    let (dev, _serial) = seeded(5);
    let base = denoiser_config().init(common::TEXT_DIM, &dev).valid();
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
    let (dev, _serial) = seeded(6);
    let ad = dev.clone().autodiff();
    let mut g =
        config(ControlVariant::Full).init(denoiser_config().init(common::TEXT_DIM, &ad), &ad);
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
    let c = inner(&c);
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

/// The largest change of the output of `g` at `(z, t, text)` when `change` replaces parts
/// of the conditions `c` by fresh random values.
/// Names of `g`'s trainable parameters that `grads` has no gradient for.
fn untouched(g: &ControlledDenoiser, grads: &GradientsParams) -> Vec<String> {
    struct Find<'a>(&'a GradientsParams, Vec<String>, Vec<String>);
    impl burn::module::ModuleVisitor for Find<'_> {
        fn enter_module(&mut self, name: &str, _container: &str) {
            self.1.push(name.to_string());
        }
        fn exit_module(&mut self, _name: &str, _container: &str) {
            self.1.pop();
        }
        fn visit_float<const D: usize>(&mut self, p: &burn::module::Param<Tensor<D>>) {
            if p.val().is_require_grad() && self.0.get::<D>(p.id).is_none() {
                self.2.push(self.1.join("."));
            }
        }
    }
    let mut find = Find(grads, Vec::new(), Vec::new());
    g.visit(&mut find);
    find.2
}

/// A trainable parameter outside the graph is dead weight, and a batch shard's fork of it is
/// a graph leaf no backward pass consumes (steps slow down as a split run goes on).
#[test]
fn every_trainable_parameter_of_every_variant_gets_a_gradient() {
    let (dev, _serial) = seeded(21);
    let ad = dev.clone().autodiff();
    let base = denoiser_config().init(common::TEXT_DIM, &ad);
    for (variant, double_keypose) in VARIANTS {
        let cfg = ControlConfig {
            double_keypose,
            ..config(variant)
        };
        let g = cfg.init(base.clone(), &ad);
        let (z, t, text) = inputs(&ad);
        let loss = g
            .forward(z, t, text, &conditions(&ad))
            .powi_scalar(2)
            .mean();
        let grads = GradientsParams::from_grads(loss.backward(), &g);
        let missing = untouched(&g, &grads);
        assert!(
            missing.is_empty(),
            "{variant:?} {double_keypose:?}: {missing:?}"
        );
    }
}

fn sensitivity(
    g: &ControlledDenoiser,
    (z, t, text): (&Tensor<3>, &Tensor<1>, &Tensor<2>),
    c: &Conditions,
    change: impl Fn(&mut Conditions, &Conditions),
) -> f32 {
    let fresh = conditions(&z.device());
    let mut other = c.clone();
    change(&mut other, &fresh);
    let a = g.forward(z.clone(), t.clone(), text.clone(), c);
    let b = g.forward(z.clone(), t.clone(), text.clone(), &other);
    (a - b).abs().max().into_scalar::<f32>()
}

#[test]
fn every_variant_trains_its_own_branches_and_reads_both_conditions() {
    for (seed, variant, double_keypose) in [
        (
            11,
            ControlVariant::SingleControlNet,
            DoubleKeypose::ActionWord,
        ),
        (
            12,
            ControlVariant::DoubleControlNet,
            DoubleKeypose::ActionWord,
        ),
        (15, ControlVariant::DoubleControlNet, DoubleKeypose::Latent),
        (13, ControlVariant::GlobalKeypose, DoubleKeypose::ActionWord),
    ] {
        let (dev, _serial) = seeded(seed);
        let ad = dev.clone().autodiff();
        let cfg = ControlConfig {
            double_keypose,
            ..config(variant)
        };
        let g = cfg.init(denoiser_config().init(common::TEXT_DIM, &ad), &ad);
        // the paper's Double ControlNet grounds the action word as the full method does
        let on_word = variant == ControlVariant::DoubleControlNet
            && double_keypose == DoubleKeypose::ActionWord;
        assert_eq!(
            g.keypose_proj.is_some(),
            on_word,
            "{variant:?} {double_keypose:?}"
        );
        let c = conditions(&ad);
        let (z, t, text) = inputs(&ad);
        let target = randn([2, 1, 16], &ad);
        let controlnet_before = flat(&g.controlnet);
        let adapter_before = g.adapter.as_ref().map(flat);
        let g = fit(g, 8, (&z, &t, &text), &c, &target).valid();
        assert_ne!(
            flat(&g.controlnet),
            controlnet_before,
            "{variant:?}: ControlNet"
        );
        if let Some(before) = adapter_before {
            let after = flat(g.adapter.as_ref().expect("same variant"));
            assert_ne!(after, before, "{variant:?}: keypose branch did not train");
        }
        let at = (&z.inner(), &t.inner(), &text.inner());
        let c = inner(&c);
        let keypose = sensitivity(&g, at, &c, |o, f| o.keypose = f.keypose.clone());
        let trajectory = sensitivity(&g, at, &c, |o, f| o.trajectory = f.trajectory.clone());
        assert!(
            keypose > 1e-6,
            "{variant:?}: the keypose does not reach the output"
        );
        assert!(
            trajectory > 1e-6,
            "{variant:?}: the trajectory does not reach the output"
        );
    }
}

#[test]
fn branches_of_four_blocks_copy_the_first_blocks_and_start_as_the_denoiser() {
    let (dev, _serial) = seeded(14);
    let ad = dev.clone().autodiff();
    let base = common::denoiser_config(9).init(common::TEXT_DIM, &ad);
    let mut cfg = config(ControlVariant::Full);
    cfg.branch_blocks = BranchDepth::Blocks(4);
    let g = cfg.init(base.clone(), &ad);
    let adapter = g.adapter.as_ref().expect("the full method has an adapter");
    for branch in [&g.controlnet, adapter] {
        assert_eq!(branch.heads.len(), 4);
        assert_eq!(branch.copy.encoder.layers(), 4);
        assert!(branch.copy.encoder.middle.is_none() && branch.copy.encoder.norm.is_none());
    }
    let c = conditions(&ad);
    let (z, t, text) = inputs(&ad);
    let plain = base.valid().forward(
        z.clone().inner(),
        t.clone().inner(),
        text.clone().inner(),
        None,
    );
    let at_init = g.clone().valid().forward(
        z.clone().inner(),
        t.clone().inner(),
        text.clone().inner(),
        &inner(&c),
    );
    assert_eq!(at_init.into_data(), plain.clone().into_data());
    // a third of the whole copy's parameters: 4 of 9 blocks, no merges, no final norm
    let whole = config(ControlVariant::Full).init(base, &ad);
    assert!(flat(&g.controlnet).len() * 2 < flat(&whole.controlnet).len());
    let target = randn([2, 1, 16], &ad);
    let g = fit(g, 6, (&z, &t, &text), &c, &target).valid();
    let moved = g.forward(z.inner(), t.inner(), text.inner(), &inner(&c));
    assert_ne!(moved.into_data(), plain.into_data());
}

#[test]
fn the_planar_channel_is_set_on_each_mask_only() {
    let device = Device::flex();
    let xy = Tensor::<4>::ones([1, 2, 22, 2], &device).mul_scalar(0.5);
    let mut m = vec![0.0f32; 2 * 22];
    m[3] = 1.0; // frame 0, joint 3
    m[22 + 10] = 1.0; // frame 1, joint 10
    let mask = Tensor::<3>::from_data(TensorData::new(m, [1, 2, 22]), &device);
    let c = model::Conditions::planar(xy.clone(), mask.clone(), xy, mask);
    let per_joint: Vec<f32> = (0..22).map(|j| 0.1 * j as f32).collect();
    let channel = Tensor::<1>::from_floats(per_joint.as_slice(), &device);
    let c = c.with_planar_channel(channel.clone(), channel.mul_scalar(2.0));
    let t: Vec<f32> = c.trajectory.into_data().try_to_vec().unwrap();
    let k: Vec<f32> = c.keypose.into_data().try_to_vec().unwrap();
    let at = |v: &[f32], f: usize, j: usize, ch: usize| v[(f * 22 + j) * 3 + ch];
    assert!((at(&t, 0, 3, 2) - 0.3).abs() < 1e-6 && (at(&t, 1, 10, 2) - 1.0).abs() < 1e-6);
    assert!((at(&k, 1, 10, 2) - 2.0).abs() < 1e-6);
    // x, y kept; entries off the mask stay 0
    assert_eq!(at(&t, 0, 3, 0), 0.5);
    assert_eq!(at(&t, 0, 4, 2), 0.0);
    assert_eq!(at(&t, 1, 3, 2), 0.0);
}

#[test]
fn control_scale_multiplies_the_residuals_its_placement_names() {
    use burn::nn::LinearConfig;
    let (dev, _serial) = seeded(9);
    let c = conditions(&dev);
    let (z, t, text) = inputs(&dev);
    let build = |scale_at| {
        let base = denoiser_config().init(common::TEXT_DIM, &dev);
        let cfg = ControlConfig {
            control_scale: 0.5,
            scale_at,
            ..config(ControlVariant::Full)
        };
        let mut g = cfg.init(base, &dev).valid();
        let random = |n: usize| {
            (0..n)
                .map(|_| LinearConfig::new(16, 16).init(&dev))
                .collect()
        };
        g.controlnet.heads = random(g.controlnet.heads.len());
        let adapter = g.adapter.as_mut().unwrap();
        adapter.heads = random(adapter.heads.len());
        g
    };
    let at_denoiser = build(model::ScaleAt::Denoiser);
    assert_eq!(at_denoiser.scale_at, model::ScaleAt::Denoiser);
    assert_eq!(
        build(model::ScaleAt::ControlNet).scale_at,
        model::ScaleAt::ControlNet
    );
    // the same weights with the other placement
    let mut at_controlnet = at_denoiser.clone();
    at_controlnet.scale_at = model::ScaleAt::ControlNet;
    let r_d = common::values_of(at_denoiser.controlnet_residuals(
        z.clone(),
        t.clone(),
        text.clone(),
        &c,
        None,
    ));
    let r_c = common::values_of(at_controlnet.controlnet_residuals(
        z.clone(),
        t.clone(),
        text.clone(),
        &c,
        None,
    ));
    assert!(r_d.iter().any(|v| v.abs() > 1e-3));
    assert!(
        r_d.iter()
            .zip(&r_c)
            .all(|(a, b)| (0.5 * a - b).abs() < 1e-6)
    );
    // at the denoiser: ε reads 0.5 · r'; at the ControlNet: ε reads r' of 0.5 · r
    let (reaching, _) = at_denoiser.residuals(z.clone(), t.clone(), text.clone(), &c, None);
    let half: Vec<Tensor<3>> = reaching.into_iter().map(|r| r.mul_scalar(0.5)).collect();
    let want = at_denoiser
        .base
        .forward(z.clone(), t.clone(), text.clone(), Some(&half));
    let eps_d = at_denoiser.forward(z.clone(), t.clone(), text.clone(), &c);
    let eps_c = at_controlnet.forward(z, t, text, &c);
    let (want, eps_d, eps_c) = (
        common::values(want),
        common::values(eps_d),
        common::values(eps_c),
    );
    assert!(want.iter().zip(&eps_d).all(|(a, b)| (a - b).abs() < 1e-6));
    assert!(eps_d.iter().zip(&eps_c).any(|(a, b)| (a - b).abs() > 1e-4));
}
