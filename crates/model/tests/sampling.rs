//! The one guided DDIM sampler (`model::sampling`): classifier-free guidance of the controlled
//! generator, the ε hook and the x̂₀ it sees, step ranges, η, and DDIM inversion.

mod common;

use burn::nn::LinearConfig;
use burn::optim::{AdamWConfig, GradientsParams};
use burn::prelude::*;
use model::diffusion::TextScale;
use model::sampling::{
    ConditionGuidance, Direction, Guidance, GuidedEps, NoHook, NoisePredictor, Sampler, StepHook,
    StepInfo, denoise, run,
};
use model::{
    ControlVariant, ControlledDenoiser, DdimStep, DiffusionConfig, ModelError, NoiseSchedule,
    Prediction,
};

use common::{
    TEXT_DIM, conditions, control_config, denoiser_config, max_diff, randn, seeded, values,
};

/// The full generator on micro sizes with random (not zero) adapter heads, so that the
/// conditions change the prediction.
fn generator(device: &Device) -> ControlledDenoiser {
    let base = denoiser_config(3).init(TEXT_DIM, device);
    let mut g = control_config(ControlVariant::Full)
        .init(base, device)
        .valid();
    let adapter = g.adapter.as_mut().expect("the full method has an adapter");
    adapter.heads = (0..adapter.heads.len())
        .map(|_| LinearConfig::new(16, 16).init(device))
        .collect();
    g
}

/// The default sampler over `steps` DDIM steps.
fn ddim(steps: usize) -> Sampler {
    DiffusionConfig {
        sample_steps: steps,
        ..DiffusionConfig::default()
    }
    .sampler()
    .unwrap()
}

#[test]
fn condition_scale_separates_text_and_conditions() {
    let (device, _serial) = seeded(3);
    let g = generator(&device);
    let c = conditions(&device);
    let (z, text, empty) = (
        randn([2, 1, 16], &device),
        randn([2, TEXT_DIM], &device),
        randn([2, TEXT_DIM], &device),
    );
    let diffusion = DiffusionConfig {
        sample_steps: 5,
        ..DiffusionConfig::default()
    };
    let (ddim, w) = (Sampler::Ddim(diffusion.ddim()), 7.5);
    let sample = |guidance: Guidance| {
        values(denoise(
            &ddim,
            guidance,
            z.clone(),
            text.clone(),
            empty.clone(),
        ))
    };
    let separate = |w_c| Guidance::Controlled {
        model: &g,
        conditions: &c,
        mapper: None,
        w: w.into(),
        wiring: ConditionGuidance::Separate { conditions: w_c },
    };
    let uncontrolled = sample(Guidance::Text {
        denoiser: &g.base,
        w: w.into(),
    });
    let official = sample(separate(w));
    // the conditions matter: the official sampler moves away from the MLD's latent
    assert!(max_diff(&official, &uncontrolled) > 1e-3);
    // w_c = 0 drops the conditions and leaves the MLD's text guidance
    assert!(max_diff(&sample(separate(0.0)), &uncontrolled) < 1e-5);
    // the three-pass form at w_c ≈ w is the official two-pass form
    let three_pass = sample(separate(w * (1.0 + 1e-9)));
    assert!(max_diff(&three_pass, &official) < 1e-3, "{three_pass:?}");
    // and between the two, the condition scale moves the result
    let half = sample(separate(w / 2.0));
    assert!(max_diff(&half, &official) > 1e-4 && max_diff(&half, &uncontrolled) > 1e-4);
    // the control in both halves is a third wiring
    let both = sample(Guidance::Controlled {
        model: &g,
        conditions: &c,
        mapper: None,
        w: w.into(),
        wiring: ConditionGuidance::Both,
    });
    assert!(max_diff(&both, &official) > 1e-4 && max_diff(&both, &uncontrolled) > 1e-4);
}

/// ε that does not depend on the latent: `scale · index-dependent constant`.
struct Constant(Tensor<3>);

impl NoisePredictor for Constant {
    fn eps(&mut self, _z: Tensor<3>, t: usize) -> Tensor<3> {
        self.0.clone().mul_scalar(1.0 + t as f64 / 1000.0)
    }
}

/// Records every step and replaces ε by `override_eps` where given.
#[derive(Default)]
struct Recorder {
    steps: Vec<StepInfo>,
    origins: Vec<Tensor<3>>,
    override_eps: Option<Tensor<3>>,
}

impl StepHook for Recorder {
    fn correct(&mut self, step: StepInfo, _z_t: &Tensor<3>, eps: Tensor<3>) -> Tensor<3> {
        self.steps.push(step);
        self.override_eps.clone().unwrap_or(eps)
    }

    fn observe(&mut self, _step: StepInfo, out: &DdimStep) {
        self.origins.push(out.pred_original.clone());
    }
}

#[test]
fn inversion_undoes_denoising_over_any_range() {
    let (device, _serial) = seeded(8);
    let ddim = ddim(10);
    let z_t = randn([2, 1, 16], &device);
    let mut eps = Constant(randn([2, 1, 16], &device));
    for steps in [0..10, 3..7] {
        let clean = run(
            &ddim,
            &mut eps,
            z_t.clone(),
            steps.clone(),
            Direction::Denoise,
            &mut NoHook,
        )
        .unwrap();
        let mut rec = Recorder::default();
        let back = run(
            &ddim,
            &mut eps,
            clean,
            steps.clone(),
            Direction::Invert,
            &mut rec,
        )
        .unwrap();
        let gap = max_diff(&values(back), &values(z_t.clone()));
        assert!(gap < 1e-4, "{steps:?}: inversion is off by {gap}");
        // the inversion visits the range backwards, at the denoising timesteps
        let visited: Vec<usize> = rec.steps.iter().map(|s| s.index).collect();
        assert_eq!(visited, steps.clone().rev().collect::<Vec<_>>());
        assert!(
            rec.steps
                .iter()
                .all(|s| s.direction == Direction::Invert && s.t == ddim.timesteps()[s.index])
        );
    }
    let err = run(&ddim, &mut eps, z_t, 4..11, Direction::Denoise, &mut NoHook).unwrap_err();
    assert!(
        matches!(
            err,
            ModelError::StepRange {
                end: 11,
                len: 10,
                ..
            }
        ),
        "{err}"
    );
}

#[test]
fn the_hook_corrects_eps_and_sees_every_clean_estimate() {
    let (device, _serial) = seeded(9);
    let ddim = ddim(6);
    let z_t = randn([1, 1, 16], &device);
    let mut eps = Constant(randn([1, 1, 16], &device));
    let mut rec = Recorder::default();
    let plain = run(
        &ddim,
        &mut eps,
        z_t.clone(),
        0..6,
        Direction::Denoise,
        &mut rec,
    )
    .unwrap();
    assert_eq!(rec.origins.len(), 6);
    // the last step lands next to its x̂₀ (ᾱ₀ ≈ 1: z₀ = 0.9996 x̂₀ + 0.03 ε)
    let last = rec.origins.last().unwrap().clone();
    assert!(max_diff(&values(last), &values(plain.clone())) < 0.2);
    // ε = 0 at every step: x̂₀ = z_t / √ᾱ_t, and DDIM scales by √(ᾱ_prev/ᾱ_t) each step
    let mut zero = Recorder {
        override_eps: Some(Tensor::zeros([1, 1, 16], &device)),
        ..Recorder::default()
    };
    let out = run(
        &ddim,
        &mut eps,
        z_t.clone(),
        0..6,
        Direction::Denoise,
        &mut zero,
    )
    .unwrap();
    let a = &ddim.schedule().alphas_cumprod;
    let expect = z_t.mul_scalar((a[0] / a[ddim.timesteps()[0]]).sqrt());
    assert!(max_diff(&values(out.clone()), &values(expect)) < 1e-3);
    assert!(max_diff(&values(out), &values(plain)) > 1e-2);
}

/// Moves the latent before every network call by `shift`.
struct Nudge(f64);

impl StepHook for Nudge {
    fn adjust_latent(&mut self, _step: StepInfo, z_t: Tensor<3>) -> Tensor<3> {
        z_t.add_scalar(self.0)
    }
}

#[test]
fn the_hook_can_move_the_latent_before_the_network_sees_it() {
    let (device, _serial) = seeded(11);
    let ddim = ddim(4);
    let z_t = randn([1, 1, 16], &device);
    let mut eps = Constant(randn([1, 1, 16], &device));
    let plain = run(
        &ddim,
        &mut eps,
        z_t.clone(),
        0..1,
        Direction::Denoise,
        &mut NoHook,
    )
    .unwrap();
    let moved = run(
        &ddim,
        &mut eps,
        z_t,
        0..1,
        Direction::Denoise,
        &mut Nudge(0.5),
    )
    .unwrap();
    // one step of a latent-independent ε: the shift passes through scaled by √(ᾱ_prev/ᾱ_t)
    let a = &ddim.schedule().alphas_cumprod;
    let scale = (a[ddim.timesteps()[1]] / a[ddim.timesteps()[0]]).sqrt() as f32;
    let gap = values(moved - plain);
    assert!(
        gap.iter().all(|g| (g - 0.5 * scale).abs() < 1e-4),
        "{gap:?}"
    );
}

#[test]
fn eta_draws_seeded_step_noise() {
    let (device, _serial) = seeded(10);
    let mut config = DiffusionConfig {
        sample_steps: 8,
        ..DiffusionConfig::default()
    };
    let z_t = randn([2, 1, 16], &device);
    let mut eps = Constant(randn([2, 1, 16], &device));
    let mut sample = |eta: f64, seed: u64| {
        config.eta = eta;
        device.seed(seed);
        values(
            run(
                &config.sampler().unwrap(),
                &mut eps,
                z_t.clone(),
                0..8,
                Direction::Denoise,
                &mut NoHook,
            )
            .unwrap(),
        )
    };
    let deterministic = sample(0.0, 1);
    assert_eq!(sample(0.0, 2), deterministic, "η = 0 draws nothing");
    let noisy = sample(0.5, 1);
    assert!(max_diff(&noisy, &deterministic) > 1e-3, "η = 0.5 ignored");
    assert_eq!(sample(0.5, 1), noisy, "the step noise is seeded");
    assert_ne!(sample(0.5, 2), noisy);
}

/// The guided ε at `(z, t)` of the denoiser `g.base` under `schedule`, text scale `w`.
fn guided(
    g: &ControlledDenoiser,
    schedule: &NoiseSchedule,
    w: TextScale,
    z: &Tensor<3>,
    t: usize,
    text: &Tensor<2>,
    empty: &Tensor<2>,
) -> Tensor<3> {
    let guidance = Guidance::Text {
        denoiser: &g.base,
        w,
    };
    GuidedEps::new(guidance, schedule, text.clone(), empty.clone()).eps(z.clone(), t)
}

#[test]
fn a_clean_latent_denoiser_is_guided_then_read_as_noise() {
    let (device, _serial) = seeded(12);
    let g = generator(&device);
    let (z, text, empty) = (
        randn([2, 1, 16], &device),
        randn([2, TEXT_DIM], &device),
        randn([2, TEXT_DIM], &device),
    );
    let sample = DiffusionConfig {
        prediction: Prediction::Sample,
        ..DiffusionConfig::default()
    }
    .schedule();
    let t = 600;
    let ts = Tensor::<1>::full([2], t as f32, &device);
    let x0_c = g.base.forward(z.clone(), ts.clone(), text.clone(), None);
    let x0_u = g.base.forward(z.clone(), ts, empty.clone(), None);
    // guidance combines the clean estimates, and the step reads the result as ε
    let x0 = x0_u.clone() + (x0_c.clone() - x0_u).mul_scalar(3.0);
    let expect = values(sample.eps_of(x0, z.clone(), &[t, t]));
    let got = values(guided(&g, &sample, 3.0.into(), &z, t, &text, &empty));
    assert!(max_diff(&got, &expect) < 1e-4, "{got:?} {expect:?}");
    // unguided, the ε parameterisation passes the network's output through
    let eps = DiffusionConfig::default().schedule();
    let plain = values(guided(&g, &eps, 1.0.into(), &z, t, &text, &empty));
    assert!(max_diff(&plain, &values(x0_c)) < 1e-6);
    // outside its interval the text scale is 1
    let outside = TextScale {
        w: 3.0,
        interval: Some([0, 500]),
    };
    let got = values(guided(&g, &eps, outside, &z, t, &text, &empty));
    assert!(max_diff(&got, &plain) < 1e-6);
}

#[test]
fn a_clean_latent_denoiser_trained_on_one_latent_samples_it() {
    let (device, _serial) = seeded(13);
    let ad = device.clone().autodiff();
    let config = DiffusionConfig {
        prediction: Prediction::Sample,
        sample_steps: 10,
        ..DiffusionConfig::default()
    };
    let schedule = config.schedule();
    let target = randn([1, 1, 16], &device);
    let text = randn([1, TEXT_DIM], &device);
    let mut den = denoiser_config(2).init(TEXT_DIM, &ad);
    let mut optim = AdamWConfig::new()
        .with_epsilon(1e-8)
        .with_weight_decay(0.0)
        .init();
    let ts: Vec<usize> = (0..16).map(|i| i * 62 + 7).collect();
    let batch = |x: &Tensor<3>| x.clone().expand([16, 1, 16]).to_device(&ad);
    for _ in 0..150 {
        let noise = randn([16, 1, 16], &ad);
        let z0 = batch(&target);
        let z_t = schedule.add_noise(z0.clone(), noise.clone(), &ts);
        let t = Tensor::<1>::from_floats(
            ts.iter().map(|&t| t as f32).collect::<Vec<_>>().as_slice(),
            &ad,
        );
        let text = text.clone().expand([16, TEXT_DIM]).to_device(&ad);
        let out = den.forward(z_t, t, text, None);
        let loss = (out - schedule.target(z0, noise, &ts))
            .powi_scalar(2)
            .mean();
        let grads = GradientsParams::from_grads(loss.backward(), &den);
        den = optim.step(2e-3, den, grads);
    }
    let den = den.valid();
    let guidance = Guidance::Text {
        denoiser: &den,
        w: 1.0.into(),
    };
    let start = randn([1, 1, 16], &device).mul_scalar(1.0);
    let z0 = denoise(
        &config.sampler().unwrap(),
        guidance,
        start,
        text.clone(),
        text,
    );
    let err = (z0 - target.clone()).abs().max().into_scalar::<f32>();
    let spread = target.abs().max().into_scalar::<f32>();
    assert!(
        err < 0.1 * spread,
        "sample misses the latent by {err} (scale {spread})"
    );
}

/// A micro denoiser with a guidance-scale embedding whose `cond_proj` is random (a distilled
/// network's, not the zero of a fresh one).
fn distilled(device: &Device) -> model::Denoiser {
    let config = model::DenoiserConfig {
        guidance_embedding: Some(8),
        ..denoiser_config(3)
    };
    let mut den = config.init(TEXT_DIM, device).valid();
    let fresh = den.cond_proj.as_ref().expect("a cond_proj").weight.val();
    let fresh: Vec<f32> = fresh.into_data().try_to_vec().unwrap();
    assert!(fresh.iter().all(|v| *v == 0.0), "cond_proj starts at zero");
    assert!(den.cond_proj.as_ref().unwrap().bias.is_none());
    let time_features = config.time_features;
    den.cond_proj = Some(
        LinearConfig::new(8, time_features)
            .with_bias(false)
            .init(device),
    );
    den
}

#[test]
fn a_distilled_network_is_sampled_in_one_pass_per_step_reading_w() {
    let (device, _guard) = seeded(11);
    let den = distilled(&device);
    let (z, text) = (randn([2, 1, 16], &device), randn([2, TEXT_DIM], &device));
    let empty = randn([1, TEXT_DIM], &device);
    let schedule = NoiseSchedule::scaled_linear(1000, 0.00085, 0.012);
    let eps_at = |w: f64| {
        let guidance = Guidance::Text {
            denoiser: &den,
            w: w.into(),
        };
        let mut eps = GuidedEps::new(guidance, &schedule, text.clone(), empty.clone());
        values(eps.eps(z.clone(), 499))
    };
    let t = Tensor::<1>::full([2], 499.0, &device);
    let single = den.forward(
        z.clone(),
        model::Time::guided(t.clone(), 7.5),
        text.clone(),
        None,
    );
    // the guided ε is the one conditional pass at w = 7.5: no [∅; a] batch, no ε(∅)
    assert!(max_diff(&eps_at(7.5), &values(single)) < 1e-6);
    // w reaches the network through the embedding
    assert!(max_diff(&eps_at(7.5), &eps_at(2.0)) > 1e-4);
    // w = 1 still passes its embedding (w' = 0: sines 0, cosines 1), unlike a call without scales
    let plain = den.forward(z.clone(), t, text.clone(), None);
    assert!(max_diff(&eps_at(1.0), &values(plain)) > 1e-6);
}
