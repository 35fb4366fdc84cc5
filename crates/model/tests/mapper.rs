//! The mapper's terms against hand values, its initialisation, and training it through the
//! frozen generator (micro sizes, Flex).

use burn::module::{ModuleMapper, Param};
use burn::optim::{AdamWConfig, GradientsParams};
use burn::prelude::*;
use model::mapper::{contrastive_loss, group_scores, match_loss};
use model::{AlignmentScores, Conditions, ControlVariant, MapperConfig, MapperInit};

mod common;

use common::{conditions, control_config, flat, inputs, randn, seeded};

/// Tokens `[B, 1, d]` from rows.
fn tokens(rows: &[[f32; 2]], device: &Device) -> Tensor<3> {
    let v: Vec<f32> = rows.iter().flatten().copied().collect();
    Tensor::from_data(TensorData::new(v, [rows.len(), 1, 2]), device)
}

fn scalar(t: Tensor<1>) -> f64 {
    t.into_scalar::<f32>() as f64
}

#[test]
fn match_loss_is_the_batch_mean_of_squared_distances() {
    let dev = Device::flex();
    let s3 = tokens(&[[1.0, 2.0], [0.0, 0.0]], &dev);
    let s2 = tokens(&[[0.0, 0.0], [3.0, 4.0]], &dev);
    // (1 + 4 + 9 + 16) / 2
    assert!((scalar(match_loss(s3, s2)) - 15.0).abs() < 1e-5);
}

#[test]
fn infonce_anchors_on_3d_and_optionally_both_ways() {
    let dev = Device::flex();
    let r = std::f64::consts::FRAC_1_SQRT_2;
    let s3 = tokens(&[[2.0, 0.0], [0.0, 1.0]], &dev);
    let s2 = tokens(&[[1.0, 0.0], [1.0, 1.0]], &dev);
    // cosines: rows (3D) [1, r], [0, r]
    let tau = 0.5;
    let nll = |pos: f64, other: f64| -(pos / tau - ((pos / tau).exp() + (other / tau).exp()).ln());
    let rows = (nll(1.0, r) + nll(r, 0.0)) / 2.0;
    let cols = (nll(1.0, 0.0) + nll(r, r)) / 2.0;
    let one_way = scalar(contrastive_loss(s3.clone(), s2.clone(), tau, false));
    let both = scalar(contrastive_loss(s3, s2, tau, true));
    assert!((one_way - rows).abs() < 1e-5, "{one_way} against {rows}");
    assert!((both - (rows + cols) / 2.0).abs() < 1e-5, "{both}");
}

#[test]
fn alignment_scores_count_pairs_and_retrievals() {
    let dev = Device::flex();
    // 2D token 0 is nearest its pair; 2D token 1 is nearer 3D token 0 than its own
    let s3 = tokens(&[[1.0, 0.0], [0.0, 1.0]], &dev);
    let s2 = tokens(&[[1.0, 0.1], [1.0, 0.5]], &dev);
    let s = AlignmentScores::of_group(s3.clone(), s2.clone());
    let c = |a: [f64; 2], b: [f64; 2]| {
        (a[0] * b[0] + a[1] * b[1]) / (a[0].hypot(a[1]) * b[0].hypot(b[1]))
    };
    let paired = (c([1.0, 0.0], [1.0, 0.1]) + c([0.0, 1.0], [1.0, 0.5])) / 2.0;
    let unpaired = (c([1.0, 0.0], [1.0, 0.5]) + c([0.0, 1.0], [1.0, 0.1])) / 2.0;
    assert!((s.paired_cosine - paired).abs() < 1e-5);
    assert!((s.unpaired_cosine - unpaired).abs() < 1e-5);
    assert_eq!(s.top1, 0.5);
    // a 3D token repeated (one motion in two cases): retrieving either copy is a hit
    let twins = tokens(&[[1.0, 0.0], [1.0, 0.0], [0.0, 1.0]], &dev);
    let views = tokens(&[[1.0, 0.2], [1.0, -0.2], [0.1, 1.0]], &dev);
    let t = AlignmentScores::of_group(twins, views);
    assert_eq!(t.top1, 1.0);
    // 33 tokens: one group of 32, the last one alone is left out
    let big3 = randn([33, 1, 2], &dev);
    let groups = group_scores(big3.clone(), big3);
    assert_eq!(groups.len(), 1);
    assert_eq!((groups[0].0.top1, groups[0].1), (1.0, 32));
}

/// 2D conditions of the shared micro batch: its 3D values' first two channels as `(x, y, 1)`.
fn planar(c: &Conditions) -> Conditions {
    let xy = |t: &Tensor<4>| t.clone().slice(s![.., .., .., 0..2]);
    Conditions::planar(
        xy(&c.trajectory),
        c.trajectory_mask.clone(),
        xy(&c.keypose),
        c.keypose_mask.clone(),
    )
}

#[test]
fn planar_conditions_carry_a_one_on_the_mask() {
    let dev = Device::flex();
    let c = planar(&conditions(&dev));
    let third = c
        .trajectory
        .clone()
        .slice(s![.., .., .., 2..3])
        .squeeze_dim::<3>(3);
    assert_eq!(third.into_data(), c.trajectory_mask.clone().into_data());
    assert!(!c.has_non_finite());
    let mut bad = c.clone();
    bad.keypose = bad.keypose.mask_fill(
        bad.keypose_mask
            .clone()
            .unsqueeze_dim::<4>(3)
            .repeat_dim(3, 3)
            .greater_elem(0.5),
        f32::NAN,
    );
    assert!(bad.has_non_finite());
}

#[test]
fn a_copied_mapper_reproduces_the_3d_tokens_and_a_fresh_one_does_not() {
    let (dev, _serial) = seeded(5);
    let base = common::denoiser_config(2).init(common::TEXT_DIM, &dev);
    let control = control_config(ControlVariant::Full);
    let g = control.init(base, &dev).valid();
    let c = conditions(&dev);
    let from = (&g.trajectory_encoder, g.keypose_encoder.as_ref());
    let copy = MapperConfig {
        init: MapperInit::Copy,
        ..MapperConfig::default()
    }
    .init(&control, Some(from), &dev)
    .valid();
    let fresh = MapperConfig::default()
        .init(&control, Some(from), &dev)
        .valid();
    let (t3, tc, tf) = (g.encode(&c), copy.encode(&c), fresh.encode(&c));
    assert_eq!(t3.trajectory.clone().into_data(), tc.trajectory.into_data());
    assert_eq!(
        t3.keypose.clone().unwrap().into_data(),
        tc.keypose.unwrap().into_data()
    );
    let gap = (t3.trajectory - tf.trajectory)
        .abs()
        .max()
        .into_scalar::<f32>();
    assert!(gap > 1e-3, "a fresh mapper has its own weights");
}

/// Adds N(0, 0.2²) to every float parameter (so the zero-initialised heads pass the
/// conditions on).
struct Perturb;

impl ModuleMapper for Perturb {
    fn map_float<const D: usize>(&mut self, p: Param<Tensor<D>>) -> Param<Tensor<D>> {
        p.map(|v| {
            let n = Tensor::random(
                v.shape(),
                burn::tensor::Distribution::Normal(0.0, 0.2),
                &v.device(),
            );
            v + n
        })
    }
}

#[test]
fn the_reconstruction_term_trains_the_2d_encoders_through_the_frozen_generator() {
    let (dev, _serial) = seeded(9);
    let ad = dev.clone().autodiff();
    let base = common::denoiser_config(2).init(common::TEXT_DIM, &dev);
    let control = control_config(ControlVariant::Full);
    let g = control.init(base, &dev).map(&mut Perturb).valid();
    let before = flat(&g);
    let c3 = conditions(&dev);
    let c2 = planar(&c3);
    let (z, t, text) = inputs(&dev);
    // the target: the generator's output under its own 3D tokens
    let target = g.step(z.clone(), t.clone(), text.clone(), &c3, None).0;
    let mut mapper = MapperConfig::default().init(&control, None, &ad);
    let mut optim = AdamWConfig::new()
        .with_epsilon(1e-8)
        .with_weight_decay(0.0)
        .init();
    let loss_of = |m: &model::Mapper| {
        let c = Conditions {
            trajectory: c2.trajectory.clone().to_device(&ad),
            trajectory_mask: c2.trajectory_mask.clone().to_device(&ad),
            keypose: c2.keypose.clone().to_device(&ad),
            keypose_mask: c2.keypose_mask.clone().to_device(&ad),
        };
        let tokens = m.encode(&c);
        let out = g
            .step(
                z.clone().to_device(&ad),
                t.clone().to_device(&ad),
                text.clone().to_device(&ad),
                &c,
                Some(&tokens),
            )
            .0;
        (out - target.clone().to_device(&ad)).powi_scalar(2).mean()
    };
    let first = scalar(loss_of(&mapper).inner());
    for _ in 0..30 {
        let l = loss_of(&mapper);
        let grads = GradientsParams::from_grads(l.backward(), &mapper);
        assert!(!grads.is_empty(), "gradients reach the 2D encoders");
        mapper = optim.step(3e-3, mapper, grads);
    }
    let last = scalar(loss_of(&mapper).inner());
    assert!(last < 0.7 * first, "L_recon {first} → {last}");
    assert_eq!(flat(&g), before, "the generator is unchanged");
}
