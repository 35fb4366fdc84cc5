//! `s2a bench mld`: train-step times of the paper-sized VAE and denoiser and the latency of one
//! guided 50-step DDIM sample plus decoding 40 frames, on the default device.

use anyhow::Result;
use burn::optim::GradientsParams;
use burn::prelude::*;
use burn::tensor::Distribution;
use model::sampling::{Guidance, Sampler, denoise};
use model::{
    Backend, DenoiserConfig, DiffusionConfig, FeatureNorm, MotionVaeConfig, VaeLossConfig,
};

use super::timer::{Measurement, time_per_call};

/// Width of the text embeddings the benchmarks feed (the default encoder's).
pub const TEXT_DIM: usize = 384;

/// Median seconds per call of `f` over `runs` timed calls after a warm-up call.
pub(super) fn seconds(runs: usize, f: impl FnMut()) -> f64 {
    time_per_call(runs, 0.0, f).median
}

/// Standard-normal inputs.
pub(super) fn randn<const D: usize>(shape: [usize; D], device: &Device) -> Tensor<D> {
    Tensor::random(shape, Distribution::Normal(0.0, 1.0), device)
}

/// Where the VAE step's time goes: the per-call cost of the operations one paper-sized block
/// runs on `[64 · 198, 256]` tokens (the VAE's 18 blocks each run them once forward).
fn op_breakdown(dev: &Device) -> Vec<Measurement> {
    let tokens = 64 * 198;
    let x = randn([tokens, 256], dev);
    let w = randn([256, 1024], dev);
    let h = randn([tokens, 1024], dev);
    let scores = randn([64, 4, 198, 198], dev);
    let q = randn([64, 4, 198, 64], dev);
    let k = randn([64, 4, 64, 198], dev);
    let ms = |f: &mut dyn FnMut()| seconds(3, f) * 1e3;
    let flops = 2.0 * tokens as f64 * 256.0 * 1024.0;
    let mm = ms(&mut || {
        let _ = x.clone().matmul(w.clone()).into_data();
    });
    let gelu = ms(&mut || {
        let _ = model::kernels::gelu(h.clone()).into_data();
    });
    let softmax = ms(&mut || {
        let _ = model::kernels::softmax_last(scores.clone()).into_data();
    });
    let ad = dev.clone().autodiff();
    let h_ad = Tensor::<2>::from_data(h.clone().into_data(), &ad);
    let dropout = ms(&mut || {
        let _ = model::kernels::dropout(h_ad.clone(), 0.1).into_data();
    });
    let attn = ms(&mut || {
        let _ = q.clone().matmul(k.clone()).into_data();
    });
    vec![
        Measurement {
            name: "op_matmul_12672x256x1024_ms".into(),
            value: mm,
            unit: "ms",
        },
        Measurement {
            name: "op_matmul_12672x256x1024_gflops".into(),
            value: flops / mm / 1e6,
            unit: "GFLOP/s",
        },
        Measurement {
            name: "op_gelu_erf_12672x1024_ms".into(),
            value: gelu,
            unit: "ms",
        },
        Measurement {
            name: "op_dropout_12672x1024_ms".into(),
            value: dropout,
            unit: "ms",
        },
        Measurement {
            name: "op_softmax_64x4x198x198_ms".into(),
            value: softmax,
            unit: "ms",
        },
        Measurement {
            name: "op_attention_scores_64x4x198x64x198_ms".into(),
            value: attn,
            unit: "ms",
        },
    ]
}

/// The three measurements (paper configuration, batch 64).
pub fn bench_mld() -> Result<Vec<Measurement>> {
    let dev = Backend::from_env()?.device();
    dev.seed(0);
    let ad = dev.clone().autodiff();
    let mean = vec![0.0f32; 263];
    let std = vec![1.0f32; 263];
    let norm = FeatureNorm::new(&mean, &std, &dev);

    let vae_cfg = MotionVaeConfig::default();
    let mut vae = vae_cfg.init(&ad);
    let mut optim = super::adamw(0.0);
    let x = randn([64, 196, 263], &dev).mul_scalar(0.1);
    let mask = Tensor::<2>::ones([64, 196], &dev);
    let loss_cfg = VaeLossConfig::default();
    let vae_step = seconds(2, || {
        let dist = vae.encode(x.clone().autodiff(), mask.clone().autodiff());
        let rec = vae.decode(dist.rsample(), mask.clone().autodiff());
        let l = loss_cfg
            .loss(rec, x.clone().autodiff(), &mask, &dist, &norm)
            .total;
        let g = GradientsParams::from_grads(l.backward(), &vae);
        vae = optim.step(1e-4, vae.clone(), g);
        let _ = vae.embedding.weight.val().into_data();
    });

    let den_cfg = DenoiserConfig::default();
    let mut den = den_cfg.init(TEXT_DIM, &ad);
    let mut optim = super::adamw(0.0);
    let z = randn([64, 1, 256], &ad);
    let eps = randn([64, 1, 256], &ad);
    let t = Tensor::<1>::random([64], Distribution::Uniform(0.0, 999.0), &ad);
    let text = randn([64, TEXT_DIM], &ad);
    let den_step = seconds(10, || {
        let l = (den.forward(z.clone(), t.clone(), text.clone(), None) - eps.clone())
            .powi_scalar(2)
            .mean();
        let g = GradientsParams::from_grads(l.backward(), &den);
        den = optim.step(1e-4, den.clone(), g);
        let _ = den.time_in.weight.val().into_data();
    });

    let den = den.valid();
    let vae = vae.valid();
    let diffusion = DiffusionConfig::default();
    let ddim = Sampler::Ddim(diffusion.ddim());
    let text = randn([1, TEXT_DIM], &dev);
    let empty = randn([1, TEXT_DIM], &dev);
    let sample = seconds(5, || {
        let guidance = Guidance::Text {
            denoiser: &den,
            w: diffusion.text_scale(),
        };
        let z = randn([1, 1, 256], &dev);
        let z0 = denoise(&ddim, guidance, z, text.clone(), empty.clone());
        let m = vae.decode(z0, Tensor::ones([1, 40], &dev));
        let _ = m.into_data();
    });
    // PyTorch's side is measured by scripts/bench_vs_pytorch.sh, under the same names
    let mut out = op_breakdown(&dev);
    let names = [
        "vae_train_step_batch64_196frames_paper_s",
        "denoiser_train_step_batch64_paper_s",
        "ddim50_cfg_sample_decode40_paper_s",
    ];
    for (name, value) in names.iter().zip([vae_step, den_step, sample]) {
        out.push(Measurement {
            name: name.to_string(),
            value,
            unit: "s",
        });
    }
    Ok(out)
}
