//! Inference guidance on a micro VAE: both orders lower the 2D trajectory error of the step's
//! clean estimate, L-BFGS more than gradient steps at the same K, the guided sampler ends
//! nearer the sketch than the unguided one on the same noise, and guidance stays out of the
//! steps it is not asked for; one L-BFGS per case guides each case as it would alone.

mod common;

use burn::prelude::*;
use common::{randn, seeded, shape};
use model::diffusion::{DiffusionConfig, SamplerKind};
use model::sampling::{Direction, NoHook, StepHook, StepInfo, run};
use model::{
    FeatureNorm, GuidanceOrder, InferenceGuidance, InferenceGuidanceConfig, LatentDecoder,
    LbfgsScope, MotionVaeConfig, NoiseSchedule, TrajectoryTarget,
};
use motion::camera::OrthoCamera;

const FRAMES: usize = 12;
const LATENT: [usize; 3] = [2, 1, 16];

/// A micro decoder (random VAE, small feature scale) and a target it can reach: the
/// projected joints of two random latents, on the pelvis and the left foot of every frame.
fn setup(dev: &Device) -> (LatentDecoder, TrajectoryTarget) {
    let vae = MotionVaeConfig {
        max_positions: 40,
        transformer: shape(16, 3),
        ..MotionVaeConfig::default()
    }
    .init(dev)
    .valid();
    let decoder = LatentDecoder {
        vae,
        latents: DiffusionConfig::default().latents(None, [1, 16]).unwrap(),
        norm: FeatureNorm::new(&[0.0; 263], &[0.1; 263], dev),
        frame_mask: Tensor::ones([2, FRAMES], dev),
    };
    let cameras = [
        OrthoCamera::from_degrees(20.0, 35.0, 1.0),
        OrthoCamera::from_degrees(28.0, -40.0, 1.3),
    ];
    let projection = model::inference_guidance::camera_projection(&cameras, dev);
    let truth = model::inference_guidance::project(decoder.joints(randn(LATENT, dev)), &projection);
    let mut mask = vec![0f32; 2 * FRAMES * 22];
    for i in 0..2 * FRAMES {
        mask[i * 22] = 1.0;
        mask[i * 22 + 10] = 1.0;
    }
    let mask = Tensor::<3>::from_data(TensorData::new(mask, [2, FRAMES, 22]), dev);
    let target = TrajectoryTarget::new(truth, mask, &cameras).unwrap();
    (decoder, target)
}

fn config(order: GuidanceOrder, tau: f64) -> InferenceGuidanceConfig {
    InferenceGuidanceConfig {
        order,
        ..InferenceGuidanceConfig::default()
    }
    .with_tau(tau)
}

/// The objective at the clean estimate of `eps` at `(z_t, t)`.
fn error(
    decoder: &LatentDecoder,
    target: &TrajectoryTarget,
    schedule: &NoiseSchedule,
    z_t: &Tensor<3>,
    eps: Tensor<3>,
    t: usize,
) -> f32 {
    let x0 = schedule.predicted_origin(z_t.clone(), eps, &[t, t]);
    let g = target.objective(decoder.joints(x0), Default::default());
    g.into_scalar::<f32>()
}

fn step(t: usize, direction: Direction) -> StepInfo {
    StepInfo {
        index: 0,
        t,
        direction,
    }
}

#[test]
fn both_orders_lower_g_and_second_order_lowers_it_most() {
    let (dev, _lock) = seeded(11);
    let (decoder, target) = setup(&dev);
    let schedule = DiffusionConfig::default().schedule();
    let (z_t, eps) = (randn(LATENT, &dev), randn(LATENT, &dev));
    let t = 501;
    let before = error(&decoder, &target, &schedule, &z_t, eps.clone(), t);
    let mut after = Vec::new();
    for (order, tau) in [(GuidanceOrder::First, 1.0), (GuidanceOrder::Second, 1.0)] {
        let c = config(order, tau);
        let mut hook = InferenceGuidance::new(&c, &schedule, &decoder, &target).unwrap();
        let e = hook.correct(step(t, Direction::Denoise), &z_t, eps.clone());
        let g = error(&decoder, &target, &schedule, &z_t, e, t);
        let trace = &hook.trace[0];
        assert_eq!(trace.t, t);
        assert!(
            (trace.losses[0] as f32 - before).abs() < 1e-4 * before,
            "the trace starts at the unguided error: {} against {before}",
            trace.losses[0]
        );
        match order {
            GuidanceOrder::First => assert_eq!(trace.losses.len(), 4, "K gradient steps"),
            _ => assert!(trace.losses.len() <= 5, "⌊5K/4⌋ evaluations at most"),
        }
        after.push(g);
    }
    assert!(
        after[0] < 0.9 * before,
        "first order: {before} → {}",
        after[0]
    );
    assert!(
        after[1] < after[0],
        "second order {} against first {}",
        after[1],
        after[0]
    );
    assert!(
        after[1] < 0.5 * before,
        "second order: {before} → {}",
        after[1]
    );
}

#[test]
fn guidance_keeps_out_of_inversion_unasked_steps_and_order_none() {
    let (dev, _lock) = seeded(12);
    let (decoder, target) = setup(&dev);
    let schedule = DiffusionConfig::default().schedule();
    let (z_t, eps) = (randn(LATENT, &dev), randn(LATENT, &dev));
    let same = |a: Tensor<3>| a.equal(eps.clone()).all().into_scalar::<bool>();
    let window = InferenceGuidanceConfig {
        timesteps: Some([100, 400]),
        ..config(GuidanceOrder::Second, 1.0)
    };
    let none = config(GuidanceOrder::None, 1.0);
    for (c, info) in [
        (&window, step(501, Direction::Denoise)),
        (&window, step(201, Direction::Invert)),
        (&none, step(201, Direction::Denoise)),
    ] {
        let mut hook = InferenceGuidance::new(c, &schedule, &decoder, &target).unwrap();
        assert!(same(hook.correct(info, &z_t, eps.clone())), "{info:?}");
        assert!(hook.trace.is_empty());
    }
    let mut hook = InferenceGuidance::new(&window, &schedule, &decoder, &target).unwrap();
    assert!(!same(hook.correct(
        step(201, Direction::Denoise),
        &z_t,
        eps.clone()
    )));
}

/// A noise predictor that always says the same ε: the sampler's path is then fixed by the
/// schedule, and only guidance moves it.
struct Constant(Tensor<3>);

impl model::sampling::NoisePredictor for Constant {
    fn eps(&mut self, _z: Tensor<3>, _t: usize) -> Tensor<3> {
        self.0.clone()
    }
}

#[test]
fn the_guided_sampler_ends_nearer_the_sketch_under_ddim_and_lcm() {
    let (dev, _lock) = seeded(13);
    let (decoder, target) = setup(&dev);
    let (z_t, eps) = (randn(LATENT, &dev), randn(LATENT, &dev));
    for (sampler, steps) in [(SamplerKind::Ddim, 10), (SamplerKind::Lcm, 2)] {
        let d = DiffusionConfig {
            sampler,
            sample_steps: steps,
            ..DiffusionConfig::default()
        };
        let sampler = d.sampler().unwrap();
        let end = |hook: &mut dyn StepHook| {
            let z = run(
                &sampler,
                &mut Constant(eps.clone()),
                z_t.clone(),
                0..steps,
                Direction::Denoise,
                hook,
            )
            .unwrap();
            let g = target.objective(decoder.joints(z), Default::default());
            g.into_scalar::<f32>()
        };
        dev.seed(5);
        let plain = end(&mut NoHook);
        let c = config(GuidanceOrder::Second, 1.0);
        let schedule = d.schedule();
        let mut hook = InferenceGuidance::new(&c, &schedule, &decoder, &target).unwrap();
        dev.seed(5);
        let guided = end(&mut hook);
        assert_eq!(hook.trace.len(), steps, "every denoising step is guided");
        assert!(
            guided < 0.5 * plain,
            "{sampler:?}: unguided {plain}, guided {guided}"
        );
    }
}

/// ε after one guided step under `scope`, for the cases of `decoder` and `target`.
fn guided(
    scope: LbfgsScope,
    (decoder, target): (&LatentDecoder, &TrajectoryTarget),
    z_t: Tensor<3>,
    eps: Tensor<3>,
) -> Vec<f32> {
    let c = InferenceGuidanceConfig {
        scope,
        ..config(GuidanceOrder::Second, 1.0)
    };
    let schedule = DiffusionConfig::default().schedule();
    let mut hook = InferenceGuidance::new(&c, &schedule, decoder, target).unwrap();
    let e = hook.correct(step(501, Direction::Denoise), &z_t, eps);
    e.into_data().try_to_vec::<f32>().unwrap()
}

#[test]
fn one_lbfgs_per_case_guides_each_case_as_if_alone_and_the_batch_form_couples_them() {
    let (dev, _lock) = seeded(14);
    let (decoder, target) = setup(&dev);
    let (z_t, eps) = (randn(LATENT, &dev), randn(LATENT, &dev));
    let per_case = guided(
        LbfgsScope::Case,
        (&decoder, &target),
        z_t.clone(),
        eps.clone(),
    );
    let batch = guided(
        LbfgsScope::Batch,
        (&decoder, &target),
        z_t.clone(),
        eps.clone(),
    );
    let row = LATENT[1] * LATENT[2];
    let mut coupled = 0f32;
    for i in 0..2 {
        let alone = guided(
            LbfgsScope::Batch,
            (&decoder.case(i), &target.case(i)),
            z_t.clone().slice(s![i..i + 1]),
            eps.clone().slice(s![i..i + 1]),
        );
        let ours = &per_case[i * row..(i + 1) * row];
        let shared = &batch[i * row..(i + 1) * row];
        for (k, (a, b)) in ours.iter().zip(&alone).enumerate() {
            assert!(
                (a - b).abs() < 1e-5,
                "case {i} entry {k}: {a} in the batch, {b} alone"
            );
        }
        let moved = alone
            .iter()
            .zip(
                eps.clone()
                    .slice(s![i..i + 1])
                    .into_data()
                    .try_to_vec::<f32>()
                    .unwrap(),
            )
            .map(|(a, e)| (a - e).abs())
            .fold(0f32, f32::max);
        assert!(moved > 1e-3, "case {i}: guidance moved ε by {moved}");
        let gap = shared
            .iter()
            .zip(&alone)
            .map(|(a, b)| (a - b).abs())
            .fold(0f32, f32::max);
        coupled = coupled.max(gap);
    }
    assert!(
        coupled > 1e-4,
        "the shared L-BFGS gave each case its solo ε (gap {coupled})"
    );
}
