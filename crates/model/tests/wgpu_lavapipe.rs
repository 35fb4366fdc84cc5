//! The wgpu backend on a CPU adapter (Mesa lavapipe in CI): the differentiable
//! `recover_from_ric` gives the plain result and the same gradients as Flex.
#![cfg(all(feature = "wgpu", feature = "flex"))]

use burn::prelude::*;
use model::{Backend, recover_from_ric};
use motion::features::FEATURE_DIM;

fn clip(frames: usize) -> Vec<f32> {
    (0..frames * FEATURE_DIM)
        .map(|i| {
            let (t, d) = (i / FEATURE_DIM, i % FEATURE_DIM);
            let x = (t as f32 * 0.29 + d as f32 * 0.77).sin();
            match d {
                0 => 0.04 * x,
                1 | 2 => 0.03 * x,
                3 => 0.9,
                _ => 0.4 * x,
            }
        })
        .collect()
}

fn loss_and_grad(device: &Device, data: &[f32], frames: usize) -> (Vec<f32>, Vec<f32>) {
    let device = device.clone().autodiff();
    let x = Tensor::<3>::from_data(
        TensorData::new(data.to_vec(), [1, frames, FEATURE_DIM]),
        &device,
    )
    .require_grad();
    let joints = recover_from_ric(x.clone());
    let values = joints.clone().into_data().try_to_vec::<f32>().unwrap();
    let grads = joints.powi_scalar(2).sum().backward();
    (
        values,
        x.grad(&grads)
            .unwrap()
            .into_data()
            .try_to_vec::<f32>()
            .unwrap(),
    )
}

#[test]
fn recover_from_ric_runs_on_wgpu_cpu_and_matches_flex() {
    let frames = 24;
    let data = clip(frames);
    let wgpu = Backend::WgpuCpu.device();
    let (values, grad) = loss_and_grad(&wgpu, &data, frames);
    let rows: Vec<[f32; FEATURE_DIM]> = data
        .chunks_exact(FEATURE_DIM)
        .map(|r| r.try_into().unwrap())
        .collect();
    let plain = motion::recover_from_ric(&rows);
    let diff = values
        .iter()
        .zip(plain.as_flattened().as_flattened())
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f32::max);
    eprintln!("wgpu (CPU adapter) vs plain recover_from_ric: max |Δ| = {diff:.3e}");
    assert!(diff <= 1e-5);
    let (_, flex_grad) = loss_and_grad(&Backend::Flex.device(), &data, frames);
    let gdiff = grad
        .iter()
        .zip(&flex_grad)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f32::max);
    eprintln!("wgpu vs flex gradient: max |Δ| = {gdiff:.3e}");
    assert!(gdiff <= 1e-4 * (1.0 + flex_grad.iter().fold(0.0f32, |m, g| m.max(g.abs()))));
}
