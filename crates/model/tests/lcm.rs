//! The LCM sampler and the guidance-scale embedding against diffusers' `LCMScheduler` and the
//! official embedding (`fixtures/lcm_diffusers.json`, written by `scripts/lcm_reference.sh`),
//! and the sampler's LCM paths: one pass per step, fresh noise, no inversion.

mod common;

use burn::prelude::*;
use common::{max_diff, values};
use model::diffusion::SamplerKind;
use model::lcm::guidance_embedding;
use model::sampling::{Direction, NoHook, NoisePredictor, Sampler, run};
use model::{DiffusionConfig, Lcm, ModelError, NoiseSchedule};
use serde::Deserialize;

#[derive(Deserialize)]
struct Fixture {
    shape: [usize; 3],
    timesteps: std::collections::BTreeMap<String, Spacing>,
    trajectories: std::collections::BTreeMap<String, Trajectory>,
    guidance_embedding: Embedding,
}

#[derive(Deserialize)]
struct Spacing {
    timesteps: Vec<usize>,
    c_skip: Vec<f64>,
    c_out: Vec<f64>,
}

#[derive(Deserialize)]
struct Trajectory {
    #[serde(rename = "z_T")]
    z_t: Vec<f32>,
    steps: Vec<Step>,
}

#[derive(Deserialize)]
struct Step {
    t: usize,
    prev: Vec<f32>,
    denoised: Vec<f32>,
}

#[derive(Deserialize)]
struct Embedding {
    w: Vec<f32>,
    dim: usize,
    values: Vec<Vec<f32>>,
}

fn fixture() -> Fixture {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/lcm_diffusers.json"
    );
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn schedule() -> NoiseSchedule {
    NoiseSchedule::scaled_linear(1000, 0.00085, 0.012)
}

fn tensor(v: &[f32], shape: [usize; 3]) -> Tensor<3> {
    Tensor::from_data(TensorData::new(v.to_vec(), shape), &Device::flex())
}

/// The fixture's ε function, `0.3 z + 0.1 sin(0.01 t + 0.5 j)`.
fn eps_of(z: &Tensor<3>, t: usize) -> Tensor<3> {
    let shape = z.dims();
    let n = shape.iter().product::<usize>();
    let bias: Vec<f32> = (0..n)
        .map(|j| 0.1 * (0.01 * t as f32 + 0.5 * j as f32).sin())
        .collect();
    z.clone().mul_scalar(0.3) + tensor(&bias, shape)
}

/// The fixture's between-step noise of step `s`, `cos(1.3 j + 0.7 s)`.
fn noise(s: usize, shape: [usize; 3]) -> Tensor<3> {
    let n = shape.iter().product::<usize>();
    let v: Vec<f32> = (0..n)
        .map(|j| (1.3 * j as f32 + 0.7 * s as f32).cos())
        .collect();
    tensor(&v, shape)
}

#[test]
fn timesteps_and_boundary_scalings_match_diffusers() {
    for (n, want) in fixture().timesteps {
        let lcm = Lcm::new(schedule(), n.parse().unwrap(), 50).unwrap();
        assert_eq!(lcm.timesteps, want.timesteps, "{n} steps");
        for (i, &t) in lcm.timesteps.iter().enumerate() {
            let (c_skip, c_out) = lcm.boundary(t);
            assert!((c_skip - want.c_skip[i]).abs() < 1e-15, "c_skip at {t}");
            assert!((c_out - want.c_out[i]).abs() < 1e-12, "c_out at {t}");
        }
    }
    // the release's two steps
    assert_eq!(Lcm::new(schedule(), 2, 50).unwrap().timesteps, [999, 499]);
}

#[test]
fn two_and_four_step_trajectories_match_diffusers() {
    let f = fixture();
    for (n, want) in &f.trajectories {
        let lcm = Lcm::new(schedule(), n.parse().unwrap(), 50).unwrap();
        let mut z = tensor(&want.z_t, f.shape);
        for (i, step) in want.steps.iter().enumerate() {
            assert_eq!(lcm.timesteps[i], step.t);
            let eps = eps_of(&z, step.t);
            let out = lcm.step(z, eps, i, lcm.noises(i).then(|| noise(i, f.shape)));
            let d = max_diff(&values(out.pred_original), &step.denoised);
            let p = max_diff(&values(out.prev.clone()), &step.prev);
            eprintln!(
                "{n} steps, step {i} (t = {}): max |Δ| denoised {d:.2e}, prev {p:.2e}",
                step.t
            );
            assert!(
                d < 1e-5 && p < 1e-5,
                "{n} steps, step {i}: denoised {d}, prev {p}"
            );
            z = out.prev;
        }
        // the last step returns the denoised latent itself
        let last = want.steps.last().unwrap();
        assert_eq!(last.prev, last.denoised);
    }
}

#[test]
fn the_guidance_embedding_matches_the_official_function() {
    let e = fixture().guidance_embedding;
    let w = Tensor::<1>::from_floats(e.w.as_slice(), &Device::flex());
    let got: Vec<f32> = guidance_embedding(w, e.dim)
        .into_data()
        .try_to_vec::<f32>()
        .unwrap();
    let want: Vec<f32> = e.values.concat();
    let d = max_diff(&got, &want);
    let mean = got
        .iter()
        .zip(&want)
        .map(|(a, b)| (a - b).abs())
        .sum::<f32>()
        / got.len() as f32;
    eprintln!("guidance embedding: max |Δ| {d:.2e}, mean |Δ| {mean:.2e}");
    // arguments reach 14 000 rad, where one f32 rounding of the official product is 1e-3
    assert!(d < 2e-3, "max |Δ| {d}");
    assert!(mean < 1e-4, "mean |Δ| {mean}");
    // w = 1 embeds w' = 0: sines 0, cosines 1
    assert!(got[..128].iter().all(|&v| v == 0.0) && got[128..256].iter().all(|&v| v == 1.0));
}

/// ε of the fixture, counting its calls.
struct Counting(usize);

impl NoisePredictor for Counting {
    fn eps(&mut self, z: Tensor<3>, t: usize) -> Tensor<3> {
        self.0 += 1;
        eps_of(&z, t)
    }
}

#[test]
fn the_sampler_walks_lcm_once_per_step_with_seeded_noise_and_refuses_inversion() {
    let config = DiffusionConfig {
        sampler: SamplerKind::Lcm,
        sample_steps: 4,
        ..DiffusionConfig::default()
    };
    let sampler = config.sampler().unwrap();
    assert_eq!(sampler.timesteps(), [999, 759, 499, 259]);
    let device = Device::flex();
    let sample = |seed| {
        device.seed(seed);
        let z = Tensor::<3>::random(
            [2, 1, 8],
            burn::tensor::Distribution::Normal(0.0, 1.0),
            &device,
        );
        let mut eps = Counting(0);
        let out = run(&sampler, &mut eps, z, 0..4, Direction::Denoise, &mut NoHook).unwrap();
        assert_eq!(eps.0, 4);
        values(out)
    };
    assert_eq!(sample(3), sample(3));
    assert!(max_diff(&sample(3), &sample(4)) > 1e-2);
    let z = Tensor::<3>::zeros([2, 1, 8], &device);
    let err = run(
        &sampler,
        &mut Counting(0),
        z,
        0..4,
        Direction::Invert,
        &mut NoHook,
    )
    .unwrap_err();
    assert!(matches!(err, ModelError::LcmInversion), "{err}");
    // a DDIM config keeps its sampler
    let ddim = DiffusionConfig::default().sampler().unwrap();
    assert!(matches!(ddim, Sampler::Ddim(_)));
}

#[test]
fn lcm_bounds_are_named() {
    let bad = |steps, original| {
        DiffusionConfig {
            sampler: SamplerKind::Lcm,
            sample_steps: steps,
            original_inference_steps: original,
            ..DiffusionConfig::default()
        }
        .validate()
        .unwrap_err()
        .to_string()
    };
    assert!(
        bad(51, 50).contains("diffusion.sample_steps 51"),
        "{}",
        bad(51, 50)
    );
    assert!(bad(2, 2000).contains("diffusion.original_inference_steps 2000"));
    assert!(bad(0, 50).contains("diffusion.sample_steps 0"));
}

#[test]
fn an_lcm_step_reads_the_samplers_eps_whatever_the_network_predicts() {
    // the sampler hands every rule ε (converted from the network's parameterisation), so a
    // z₀-predicting schedule steps exactly as an ε-predicting one on the same ε
    let mut sample = schedule();
    sample.prediction = model::diffusion::Prediction::Sample;
    let (eps_rule, sample_rule) = (
        Lcm::new(schedule(), 2, 50).unwrap(),
        Lcm::new(sample, 2, 50).unwrap(),
    );
    let z = noise(0, [2, 1, 8]);
    let eps = eps_of(&z, 999);
    for i in 0..2 {
        let n = || Some(noise(i + 1, [2, 1, 8]));
        let a = eps_rule.step(z.clone(), eps.clone(), i, n());
        let b = sample_rule.step(z.clone(), eps.clone(), i, n());
        assert_eq!(values(a.prev), values(b.prev), "step {i}");
        assert_eq!(values(a.pred_original), values(b.pred_original), "step {i}");
    }
}
