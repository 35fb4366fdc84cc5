//! The noise schedule, DDIM and classifier-free guidance against closed forms.

use burn::prelude::*;
use burn::tensor::Tolerance;
use model::diffusion::{Ddim, NoiseSchedule, spread_timesteps};
use model::sampling::guide;
use model::{DiffusionConfig, Prediction, TextScale};

#[test]
fn scaled_linear_schedule_matches_its_definition() {
    let s = NoiseSchedule::scaled_linear(1000, 0.00085, 0.012);
    assert!((s.betas[0] - 0.00085).abs() < 1e-12);
    assert!((s.betas[999] - 0.012).abs() < 1e-12);
    let mid = (0.00085f64.sqrt() + (0.012f64.sqrt() - 0.00085f64.sqrt()) * 500.0 / 999.0).powi(2);
    assert!((s.betas[500] - mid).abs() < 1e-12);
    let prod: f64 = s.betas.iter().map(|b| 1.0 - b).product();
    assert!((s.alphas_cumprod[999] - prod).abs() < 1e-12);
    // Stable Diffusion's schedule ends near ᾱ = 0.0047
    assert!(
        (s.alphas_cumprod[999] - 0.004682).abs() < 2e-4,
        "{}",
        s.alphas_cumprod[999]
    );
    assert!(s.alphas_cumprod.windows(2).all(|w| w[1] < w[0]));
}

#[test]
fn ddim_timesteps_follow_diffusers_leading_spacing() {
    let d = DiffusionConfig::default().ddim();
    assert_eq!(d.timesteps.len(), 50);
    assert_eq!(d.timesteps[0], 981);
    assert_eq!(d.timesteps[1], 961);
    assert_eq!(*d.timesteps.last().unwrap(), 1);
}

#[test]
fn add_noise_and_predicted_origin_invert_each_other() {
    let dev = Device::flex();
    let s = NoiseSchedule::scaled_linear(1000, 0.00085, 0.012);
    let z0 = Tensor::<3>::from_floats([[[0.3, -1.0]], [[2.0, 0.5]]], &dev);
    let eps = Tensor::<3>::from_floats([[[1.0, 0.2]], [[-0.7, 0.1]]], &dev);
    let t = [10, 900];
    let zt = s.add_noise(z0.clone(), eps.clone(), &t);
    let back = s.predicted_origin(zt.clone(), eps, &t);
    back.into_data()
        .assert_approx_eq::<f32>(&z0.into_data(), Tolerance::absolute(1e-4));
    let a = s.alphas_cumprod[900];
    let expect = 2.0 * a.sqrt() - 0.7 * (1.0 - a).sqrt();
    let got = zt.slice(s![1..2, 0..1, 0..1]).into_scalar::<f32>() as f64;
    assert!((got - expect).abs() < 1e-5);
}

/// Data distribution N(μ, s²) per coordinate: the exact noise predictor is
/// ε*(x, t) = √(1−ᾱ)(x − √ᾱ μ) / (ᾱ s² + 1 − ᾱ).
fn exact_eps(s: &NoiseSchedule, x: &Tensor<3>, t: usize, mu: f32, var: f32) -> Tensor<3> {
    let a = s.alphas_cumprod[t] as f32;
    (x.clone().sub_scalar(a.sqrt() * mu)).mul_scalar((1.0 - a).sqrt() / (a * var + 1.0 - a))
}

/// Runs `ddim` without noise from `start` with the exact predictor of N(μ, var), beside the
/// noise-free DDPM ancestral path (each step the posterior mean at the predicted x̂₀); returns
/// the largest gap over the steps t ≥ 1 and both end points.
fn paths(eta: f64, mu: f32, var: f32) -> (f32, Tensor<3>, Tensor<3>) {
    let dev = Device::flex();
    let s = NoiseSchedule::scaled_linear(1000, 0.00085, 0.012);
    let ddim = Ddim::new(s.clone(), 1000, 0, eta);
    assert_eq!(ddim.timesteps[0], 999);
    assert_eq!(*ddim.timesteps.last().unwrap(), 0);
    let start = Tensor::<3>::from_floats([[[1.2, -0.8, 0.1, 2.0]]], &dev);
    let (mut a, mut b) = (start.clone(), start);
    let mut worst = 0.0f32;
    for (i, &t) in ddim.timesteps.iter().enumerate() {
        let ea = exact_eps(&s, &a, t, mu, var);
        a = ddim.step(a, ea, i, None).prev;
        let eb = exact_eps(&s, &b, t, mu, var);
        let x0 = s.predicted_origin(b.clone(), eb, &[t]);
        b = s.posterior_mean(x0, b, t);
        if t >= 1 {
            worst = worst.max((a.clone() - b.clone()).abs().max().into_scalar::<f32>());
        }
    }
    (worst, a, b)
}

#[test]
fn ddim_over_every_step_reproduces_the_ddpm_posterior_mean_path() {
    let (mu, var) = (0.5f32, 0.04f32);
    // η = 1 over all 1000 steps: the deterministic part of each DDIM step is exactly the DDPM
    // posterior mean at x̂₀ (σ_t² = β̃_t), so the noise-free paths coincide
    let (gap, _, _) = paths(1.0, mu, var);
    assert!(gap < 1e-4, "η = 1 paths differ by {gap}");
    // η = 0 is the probability-flow path instead. For Gaussian data it has a closed form,
    // x_t = √ᾱ_t μ + √(ᾱ_t s² + 1 − ᾱ_t)·u with u fixed by x_T, which DDIM follows; the
    // noise-free DDPM path leaves it (it contracts towards μ)
    let (gap0, a, b) = paths(0.0, mu, var);
    assert!(
        gap0 > 1e-2,
        "η = 0 should differ from the DDPM mean path ({gap0})"
    );
    let s = NoiseSchedule::scaled_linear(1000, 0.00085, 0.012);
    let scale = |t: usize| {
        let al = s.alphas_cumprod[t] as f32;
        (al.sqrt(), (al * var + 1.0 - al).sqrt())
    };
    let (r_t, w_t) = scale(999);
    let (r_0, w_0) = scale(0);
    let dev = Device::flex();
    let start = Tensor::<3>::from_floats([[[1.2, -0.8, 0.1, 2.0]]], &dev);
    let expect = start
        .sub_scalar(r_t * mu)
        .div_scalar(w_t)
        .mul_scalar(w_0)
        .add_scalar(r_0 * mu);
    let err = (a - expect.clone()).abs().max().into_scalar::<f32>();
    assert!(
        err < 1e-2,
        "DDIM η = 0 misses the probability-flow solution by {err}"
    );
    let off = (b - expect).abs().max().into_scalar::<f32>();
    assert!(off > 5e-2, "{off}");
}

#[test]
fn ddim_lands_on_the_data_point_of_a_point_mass() {
    let dev = Device::flex();
    let s = NoiseSchedule::scaled_linear(1000, 0.00085, 0.012);
    let ddim = Ddim::new(s.clone(), 50, 1, 0.0);
    let target = Tensor::<3>::from_floats([[[0.7, -0.3]]], &dev);
    let mut z = Tensor::<3>::from_floats([[[-1.5, 0.4]]], &dev);
    for (i, &t) in ddim.timesteps.iter().enumerate() {
        let a = s.alphas_cumprod[t] as f32;
        let eps = (z.clone() - target.clone().mul_scalar(a.sqrt())).div_scalar((1.0 - a).sqrt());
        let step = ddim.step(z, eps, i, None);
        step.pred_original
            .clone()
            .into_data()
            .assert_approx_eq::<f32>(&target.clone().into_data(), Tolerance::absolute(1e-3));
        z = step.prev;
    }
    let a0 = s.alphas_cumprod[0] as f32;
    // the last step goes to ᾱ₀ (set_alpha_to_one = false): √ᾱ₀·x₀ + √(1−ᾱ₀)·ε
    let d = (z.div_scalar(a0.sqrt()) - target)
        .abs()
        .max()
        .into_scalar::<f32>();
    assert!(d < 0.1, "{d}");
}

#[test]
fn guidance_blends_conditional_and_unconditional() {
    let dev = Device::flex();
    let u = Tensor::<3>::from_floats([[[1.0, 2.0]]], &dev);
    let c = Tensor::<3>::from_floats([[[2.0, 0.0]]], &dev);
    let g = guide(u.clone(), c.clone(), 7.5);
    g.into_data().assert_approx_eq::<f32>(
        &Tensor::<3>::from_floats([[[8.5, -13.0]]], &dev).into_data(),
        Tolerance::absolute(1e-5),
    );
    guide(u, c.clone(), 1.0)
        .into_data()
        .assert_approx_eq::<f32>(&c.into_data(), Tolerance::absolute(1e-6));
}

#[test]
fn validation_timesteps_cover_the_whole_range() {
    let t = spread_timesteps(0, 64, 1000);
    assert!(t.iter().all(|&v| v < 1000));
    // every tenth of the schedule gets 5 to 8 of the 64 cases
    for decile in 0..10 {
        let hits = t.iter().filter(|&&v| v / 100 == decile).count();
        assert!((5..=8).contains(&hits), "decile {decile}: {hits} of {t:?}");
    }
    // a batch continues the sequence where the previous one ended
    assert_eq!(spread_timesteps(32, 32, 1000), t[32..].to_vec());
}

/// The schedule of a denoiser predicting `prediction`, two latents `[2, 1, 2]`, their noise,
/// timesteps 10 and 900, and the noised latents.
fn two_latents(
    prediction: Prediction,
) -> (
    model::diffusion::NoiseSchedule,
    Tensor<3>,
    Tensor<3>,
    [usize; 2],
    Tensor<3>,
) {
    let dev = Device::flex();
    let config = DiffusionConfig {
        prediction,
        ..DiffusionConfig::default()
    };
    let s = config.schedule();
    let z0 = Tensor::<3>::from_floats([[[0.3, -1.0]], [[2.0, 0.5]]], &dev);
    let eps = Tensor::<3>::from_floats([[[1.0, 0.2]], [[-0.7, 0.1]]], &dev);
    let t = [10, 900];
    let zt = s.add_noise(z0.clone(), eps.clone(), &t);
    (s, z0, eps, t, zt)
}

#[test]
fn a_clean_latent_prediction_gives_the_noise_and_origin_of_its_step() {
    let (s, z0, eps, t, zt) = two_latents(Prediction::Sample);
    // the target is z₀; its exact prediction implies the noise drawn and the same z₀
    s.target(z0.clone(), eps.clone(), &t)
        .into_data()
        .assert_approx_eq::<f32>(&z0.clone().into_data(), Tolerance::absolute(0.0));
    s.eps_of(z0.clone(), zt.clone(), &t)
        .into_data()
        .assert_approx_eq::<f32>(&eps.clone().into_data(), Tolerance::absolute(1e-4));
    s.origin_of(z0.clone(), zt.clone(), &t)
        .into_data()
        .assert_approx_eq::<f32>(&z0.clone().into_data(), Tolerance::absolute(0.0));
    // the ε parameterisation is the identity on ε and recovers z₀ from it
    let e = DiffusionConfig::default().schedule();
    e.eps_of(eps.clone(), zt.clone(), &t)
        .into_data()
        .assert_approx_eq::<f32>(&eps.clone().into_data(), Tolerance::absolute(0.0));
    e.origin_of(eps, zt, &t)
        .into_data()
        .assert_approx_eq::<f32>(&z0.into_data(), Tolerance::absolute(1e-4));
}

#[test]
fn a_velocity_prediction_gives_the_noise_and_origin_of_its_step() {
    let (s, z0, eps, t, zt) = two_latents(Prediction::Velocity);
    // v = √ᾱ ε − √(1 − ᾱ) z₀, by hand from the schedule's ᾱ
    let a = [s.alphas_cumprod[10], s.alphas_cumprod[900]];
    let (z, e) = ([[0.3f64, -1.0], [2.0, 0.5]], [[1.0f64, 0.2], [-0.7, 0.1]]);
    let v: Vec<f32> = (0..2)
        .flat_map(|i| {
            (0..2).map(move |j| (a[i].sqrt() * e[i][j] - (1.0 - a[i]).sqrt() * z[i][j]) as f32)
        })
        .collect();
    let v = Tensor::<3>::from_data(TensorData::new(v, [2, 1, 2]), &z0.device());
    let target = s.target(z0.clone(), eps.clone(), &t);
    target
        .clone()
        .into_data()
        .assert_approx_eq::<f32>(&v.into_data(), Tolerance::absolute(1e-6));
    // its exact prediction implies the noise drawn and the clean latent
    s.eps_of(target.clone(), zt.clone(), &t)
        .into_data()
        .assert_approx_eq::<f32>(&eps.into_data(), Tolerance::absolute(1e-5));
    s.origin_of(target, zt, &t)
        .into_data()
        .assert_approx_eq::<f32>(&z0.into_data(), Tolerance::absolute(1e-5));
}

#[test]
fn guidance_in_an_interval_is_one_outside_it() {
    let everywhere = TextScale::from(7.5);
    assert_eq!((everywhere.at(0), everywhere.at(999)), (7.5, 7.5));
    let config = DiffusionConfig {
        guidance_interval: Some([200, 800]),
        ..DiffusionConfig::default()
    };
    config.validate().unwrap();
    let scale = config.text_scale();
    let at: Vec<f64> = [0, 199, 200, 500, 800, 801, 999]
        .map(|t| scale.at(t))
        .to_vec();
    assert_eq!(at, [1.0, 1.0, 7.5, 7.5, 7.5, 1.0, 1.0]);
    for bad in [[800, 200], [0, 1000]] {
        let c = DiffusionConfig {
            guidance_interval: Some(bad),
            ..DiffusionConfig::default()
        };
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("diffusion.guidance_interval"), "{e}");
    }
}

/// Under `snr_clamp = [1, 1]` every prediction's training loss is the MSE of the clean latent
/// it implies: the weights undo the change of space from z₀ to ε or v.
#[test]
fn a_unit_snr_clamp_is_the_clean_latent_error_under_every_prediction() {
    let dev = Device::flex();
    let z0 = Tensor::<3>::from_floats([[[0.3, -1.0]], [[2.0, 0.5]]], &dev);
    let eps = Tensor::<3>::from_floats([[[1.0, 0.2]], [[-0.7, 0.1]]], &dev);
    let out = Tensor::<3>::from_floats([[[0.1, 0.4]], [[-0.2, 0.9]]], &dev);
    let t = [40, 700];
    for prediction in [
        Prediction::Epsilon,
        Prediction::Sample,
        Prediction::Velocity,
    ] {
        let s = NoiseSchedule {
            prediction,
            snr_clamp: Some([1.0, 1.0]),
            ..NoiseSchedule::scaled_linear(1000, 0.00085, 0.012)
        };
        let z_t = s.add_noise(z0.clone(), eps.clone(), &t);
        let x0 = s.origin_of(out.clone(), z_t, &t);
        let expect = (x0 - z0.clone()).powi_scalar(2).mean().into_scalar::<f32>();
        let got = s
            .training_loss(out.clone(), z0.clone(), eps.clone(), &t)
            .into_scalar::<f32>();
        assert!(
            (got - expect).abs() < 1e-4 * expect.max(1.0),
            "{prediction:?}: {got} against {expect}"
        );
    }
}

/// Min-SNR-γ (`[0, γ]`) caps the low-noise weights at γ and keeps SNR itself at high noise;
/// without a clamp every weight is 1.
#[test]
fn min_snr_weights_follow_their_definition() {
    let plain = NoiseSchedule {
        prediction: Prediction::Sample,
        ..NoiseSchedule::scaled_linear(1000, 0.00085, 0.012)
    };
    assert_eq!(plain.loss_weight(0), 1.0);
    assert_eq!(plain.loss_weight(999), 1.0);
    let s = NoiseSchedule {
        snr_clamp: Some([0.0, 5.0]),
        ..plain
    };
    let snr = |t: usize| s.alphas_cumprod[t] / (1.0 - s.alphas_cumprod[t]);
    assert_eq!(s.loss_weight(10), 5.0);
    assert!((s.loss_weight(900) - snr(900)).abs() < 1e-12);
    let eps = NoiseSchedule {
        prediction: Prediction::Epsilon,
        ..s.clone()
    };
    assert!((eps.loss_weight(10) - 5.0 / snr(10)).abs() < 1e-12);
    assert!((eps.loss_weight(900) - 1.0).abs() < 1e-12);
}
