//! The wgpu backend on a CPU adapter (Mesa lavapipe in CI): the differentiable
//! `recover_from_ric` gives the plain result and the same gradients as Flex, and the fused
//! kernels' composed bodies compute what Flex's fused ones do.
#![cfg(all(feature = "wgpu", feature = "flex"))]

use burn::prelude::*;
use model::{Backend, recover_from_ric};
use motion::features::FEATURE_DIM;

mod common;

use common::values;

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

/// `[gelu(x), softmax(x)]` of `x` `[6, 50]` on `device`, and the gradient of
/// `Σ w · (gelu + softmax)` with respect to `x`.
fn kernels_and_grad(device: &Device, x: &[f32]) -> (Vec<Vec<f32>>, Vec<f32>) {
    let ad = device.clone().autodiff();
    let x = Tensor::<2>::from_data(TensorData::new(x.to_vec(), [6, 50]), &ad).require_grad();
    let outs = [
        model::kernels::gelu(x.clone()),
        model::kernels::softmax_last(x.clone()),
    ];
    let w: Vec<f32> = (0..300)
        .map(|i| ((i * 7 % 13) as f32 - 6.0) * 0.1)
        .collect();
    let w = Tensor::<2>::from_data(TensorData::new(w, [6, 50]), &ad);
    let grads = ((outs[0].clone() + outs[1].clone()) * w).sum().backward();
    let grad = values(x.grad(&grads).expect("a gradient"));
    let vals = outs.map(values);
    (vals.to_vec(), grad)
}

fn max_diff(a: &[f32], b: &[f32]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f32::max)
}

#[test]
fn fused_kernels_match_flex_on_wgpu_cpu() {
    let x: Vec<f32> = (0..300).map(|i| ((i as f32) * 0.61).sin() * 4.0).collect();
    let (flex, flex_grad) = kernels_and_grad(&Backend::Flex.device(), &x);
    let wgpu = Backend::WgpuCpu.device();
    let (ours, grad) = kernels_and_grad(&wgpu, &x);
    for (name, (a, b)) in ["gelu", "softmax"].iter().zip(flex.iter().zip(&ours)) {
        let d = max_diff(a, b);
        eprintln!("{name}: wgpu vs flex max |Δ| = {d:.3e}");
        assert!(d <= 1e-5, "{name} differs by {d}");
    }
    // wgpu's gradient goes through Burn's own `gelu_backward` kernel, 4.7e-4 from Flex's fused
    // one here, which is within 1e-6 of the exact derivative (tests/kernels.rs)
    let d = max_diff(&flex_grad, &grad);
    eprintln!("kernel gradients: wgpu vs flex max |Δ| = {d:.3e}");
    assert!(d <= 1e-3);
    // dropout: what survives is scaled by 1 / keep, and the backward replays the same mask
    let ad = wgpu.autodiff();
    let x = Tensor::<1>::from_data(TensorData::new(x, [300]), &ad).require_grad();
    let y = model::kernels::dropout(x.clone(), 0.3);
    let grads = y.clone().sum().backward();
    let mask = values(x.grad(&grads).expect("a gradient"));
    let (x, y) = (values(x), values(y));
    let kept = mask.iter().filter(|&&m| m != 0.0).count();
    assert!((150..=270).contains(&kept), "{kept} of 300 kept at p = 0.3");
    for ((&x, &y), &m) in x.iter().zip(&y).zip(&mask) {
        assert!(m == 0.0 || (m - 1.0 / 0.7).abs() < 1e-6, "mask value {m}");
        assert!(
            (y - x * m).abs() < 1e-5,
            "dropout output {y} is not x · mask = {}",
            x * m
        );
    }
}
