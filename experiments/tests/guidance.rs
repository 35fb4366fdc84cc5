//! Classifier-free guidance of the controlled generator (`evaluate::denoise`): the separate
//! text and condition scales against the official two-pass form and the uncontrolled MLD.

use burn::nn::LinearConfig;
use burn::prelude::*;
use burn::tensor::Distribution;
use experiments::evaluate::{ControlGuidance, Driver, denoise};
use model::{
    ConditionEncoderConfig, Conditions, ControlConfig, ControlledDenoiser, DenoiserConfig,
    DiffusionConfig, TransformerShape,
};

fn shape(layers: usize) -> TransformerShape {
    TransformerShape {
        d_model: 16,
        d_ff: 32,
        heads: 2,
        layers,
        dropout: 0.0,
    }
}

fn randn<const D: usize>(s: [usize; D], device: &Device) -> Tensor<D> {
    Tensor::random(s, Distribution::Normal(0.0, 1.0), device)
}

/// The full generator on micro sizes with random (not zero) adapter heads, so that the
/// conditions change the prediction.
fn generator(device: &Device) -> ControlledDenoiser {
    let encoder = |skip| ConditionEncoderConfig {
        skip,
        max_positions: 16,
        transformer: shape(if skip { 3 } else { 2 }),
        ..ConditionEncoderConfig::default()
    };
    let config = ControlConfig {
        trajectory_encoder: encoder(true),
        keypose_encoder: encoder(false),
        ..ControlConfig::default()
    };
    let base = DenoiserConfig {
        text_dim: 12,
        time_features: 16,
        max_positions: 4,
        transformer: shape(3),
        ..DenoiserConfig::default()
    }
    .init(device);
    let mut g = config.init(base, device).valid();
    let adapter = g.adapter.as_mut().expect("the full method has an adapter");
    adapter.heads = (0..adapter.heads.len())
        .map(|_| LinearConfig::new(16, 16).init(device))
        .collect();
    g
}

/// Two samples over 10 frames: joint 0's trajectory on every frame, the keypose on frame 0.
fn conditions(device: &Device) -> Conditions {
    let (b, n) = (2, 10);
    let mut tm = vec![0.0f32; b * n * 22];
    let mut km = vec![0.0f32; b * n * 22];
    for i in 0..b {
        for f in 0..n {
            tm[(i * n + f) * 22] = 1.0;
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

#[test]
fn condition_scale_separates_text_and_conditions() {
    let device = Device::flex();
    device.seed(3);
    let g = generator(&device);
    let c = conditions(&device);
    let (z, text, empty) = (
        randn([2, 1, 16], &device),
        randn([2, 12], &device),
        randn([2, 12], &device),
    );
    let diffusion = DiffusionConfig {
        sample_steps: 5,
        ..DiffusionConfig::default()
    };
    let (ddim, w) = (diffusion.ddim(), 7.5);
    let run = |driver: Driver| -> Vec<f32> {
        denoise(
            &driver,
            &ddim,
            w,
            z.clone(),
            text.clone(),
            empty.clone(),
            &c,
        )
        .into_data()
        .to_vec()
        .unwrap()
    };
    let separate = |w_c| Driver::Controlled(&g, ControlGuidance::Separate { conditions: w_c });
    let uncontrolled = run(Driver::Uncontrolled(&g));
    let official = run(separate(w));
    let max_diff = |a: &[f32], b: &[f32]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0f32, f32::max)
    };
    // the conditions matter: the official sampler moves away from the MLD's latent
    assert!(max_diff(&official, &uncontrolled) > 1e-3);
    // w_c = 0 drops the conditions and leaves the MLD's text guidance, exactly
    assert_eq!(run(separate(0.0)), uncontrolled);
    // the three-pass form at w_c ≈ w is the official two-pass form
    let three_pass = run(separate(w * (1.0 + 1e-9)));
    assert!(max_diff(&three_pass, &official) < 1e-3, "{three_pass:?}");
    // and between the two, the condition scale moves the result
    let half = run(separate(w / 2.0));
    assert!(max_diff(&half, &official) > 1e-4 && max_diff(&half, &uncontrolled) > 1e-4);
}
