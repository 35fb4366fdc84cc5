//! Shared helpers of the model crate's tests: micro shapes and configs, seeded inputs, and
//! the lock that keeps the process-wide device generator to one test at a time.
#![allow(dead_code)]

use burn::module::Module;
use burn::prelude::*;
use burn::tensor::Distribution;
use model::{
    BranchDepth, ConditionEncoderConfig, Conditions, ControlConfig, ControlVariant, DenoiserConfig,
    NormPlacement, TransformerShape,
};

/// Text width of the micro generators.
pub const TEXT_DIM: usize = 12;

/// The device generator is process-wide: every test that draws holds this lock, so each one
/// sees the same numbers whatever runs beside it.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// A Flex device seeded with `seed`, and the lock held while the test draws.
pub fn seeded(seed: u64) -> (Device, std::sync::MutexGuard<'static, ()>) {
    let guard = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let d = Device::flex();
    d.seed(seed);
    (d, guard)
}

/// A stack of width `d` (feed-forward `2d`, 2 heads), `layers` blocks, dropout 0.1.
pub fn shape(d: usize, layers: usize) -> TransformerShape {
    TransformerShape {
        d_model: d,
        d_ff: 2 * d,
        heads: 2,
        layers,
        dropout: 0.1,
        norm: NormPlacement::Post,
    }
}

/// Standard-normal values from the device generator.
pub fn randn<const D: usize>(s: [usize; D], device: &Device) -> Tensor<D> {
    Tensor::random(s, Distribution::Normal(0.0, 1.0), device)
}

/// A tensor's values in row-major order.
pub fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().try_to_vec::<f32>().expect("f32 values")
}

/// The values of `ts` one after the other.
pub fn values_of<const D: usize>(ts: Vec<Tensor<D>>) -> Vec<f32> {
    ts.into_iter().flat_map(values).collect()
}

/// The largest absolute difference of two equally long slices.
pub fn max_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

/// Every float parameter of `m`, in visiting order.
pub fn flat<M: Module>(m: &M) -> Vec<f32> {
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

/// A micro denoiser: d 16, `layers` blocks, latent `[1, 16]`.
pub fn denoiser_config(layers: usize) -> DenoiserConfig {
    DenoiserConfig {
        time_features: 16,
        max_positions: 4,
        transformer: shape(16, layers),
        ..DenoiserConfig::default()
    }
}

/// The micro generator of `variant` (3-block trajectory encoder, 2-block keypose encoder),
/// each branch a copy of the whole denoiser.
pub fn control_config(variant: ControlVariant) -> ControlConfig {
    ControlConfig {
        variant,
        trajectory_encoder: ConditionEncoderConfig {
            max_positions: 16,
            transformer: shape(16, 3),
            ..ConditionEncoderConfig::default()
        },
        keypose_encoder: ConditionEncoderConfig {
            skip: false,
            max_positions: 16,
            transformer: shape(16, 2),
            ..ConditionEncoderConfig::default()
        },
        branch_blocks: BranchDepth::Full,
        ..ControlConfig::default()
    }
}

/// Batch of 2 with a 10-frame window: trajectories of joints 0 and 10 on frames 0..6, the
/// keypose on frame 0.
pub fn conditions(device: &Device) -> Conditions {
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

/// The conditions without autodiff.
pub fn inner(c: &Conditions) -> Conditions {
    Conditions {
        trajectory: c.trajectory.clone().inner(),
        trajectory_mask: c.trajectory_mask.clone().inner(),
        keypose: c.keypose.clone().inner(),
        keypose_mask: c.keypose_mask.clone().inner(),
    }
}

/// A latent `[2, 1, 16]`, timesteps 10 and 900, and text embeddings `[2, 12]`.
pub fn inputs(device: &Device) -> (Tensor<3>, Tensor<1>, Tensor<2>) {
    (
        randn([2, 1, 16], device),
        Tensor::<1>::from_floats([10.0, 900.0], device),
        randn([2, TEXT_DIM], device),
    )
}
