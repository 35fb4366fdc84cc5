//! The tensor `recover_from_ric` against the plain one, and its gradients against finite
//! differences.

use std::path::PathBuf;

use burn::prelude::*;
use model::{Backend, recover_from_ric};
use motion::features::{FEATURE_DIM, FeatureRow};

fn reference_clip() -> Option<Vec<FeatureRow>> {
    let shared = std::env::var_os("S2A_SHARED")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared"));
    let path = shared.join("reference/humanml3d/012314_new_joint_vecs.npy");
    if !path.is_file() {
        eprintln!("SKIPPED: {} not found (set S2A_SHARED)", path.display());
        return None;
    }
    Some(motion::io::read_features(&path).unwrap())
}

/// A deterministic clip with non-trivial yaw, root motion and poses, for tests that must not
/// depend on `../shared`.
fn synthetic_clip(frames: usize, phase: f32) -> Vec<FeatureRow> {
    (0..frames)
        .map(|t| {
            std::array::from_fn(|d| {
                let x = (t as f32 * 0.37 + d as f32 * 1.3 + phase).sin();
                match d {
                    0 => 0.05 * x,
                    1 | 2 => 0.03 * x,
                    3 => 0.9 + 0.05 * x,
                    _ => 0.5 * x,
                }
            })
        })
        .collect()
}

fn to_tensor(clips: &[Vec<FeatureRow>], device: &Device) -> Tensor<3> {
    let t = clips[0].len();
    let flat: Vec<f32> = clips
        .iter()
        .flat_map(|c| c.as_flattened().to_vec())
        .collect();
    Tensor::from_data(TensorData::new(flat, [clips.len(), t, FEATURE_DIM]), device)
}

fn max_diff_to_plain(clips: &[Vec<FeatureRow>], device: &Device) -> f32 {
    let out = recover_from_ric(to_tensor(clips, device));
    assert_eq!(out.dims(), [clips.len(), clips[0].len(), 22, 3]);
    let values = out.into_data().try_to_vec::<f32>().unwrap();
    let plain: Vec<f32> = clips
        .iter()
        .flat_map(|c| {
            motion::recover_from_ric(c)
                .as_flattened()
                .as_flattened()
                .to_vec()
        })
        .collect();
    values
        .iter()
        .zip(&plain)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f32::max)
}

#[test]
fn tensor_version_equals_plain_version_on_the_reference_clip() {
    let Some(clip) = reference_clip() else { return };
    let device = Backend::from_env().unwrap().device();
    let mut other = clip.clone();
    other.iter_mut().for_each(|r| r[0] *= -1.5);
    let diff = max_diff_to_plain(&[clip, other], &device);
    eprintln!("tensor vs plain recover_from_ric (reference clip, batch 2): max |Δ| = {diff:.3e}");
    assert!(diff <= 1e-5, "max |Δ| {diff:.3e}");
}

#[test]
fn tensor_version_equals_plain_version_on_synthetic_batches() {
    let device = Backend::from_env().unwrap().device();
    let clips: Vec<_> = (0..3).map(|i| synthetic_clip(40, i as f32)).collect();
    let diff = max_diff_to_plain(&clips, &device);
    assert!(diff <= 1e-5, "max |Δ| {diff:.3e}");
    // a single frame is a valid clip
    assert!(max_diff_to_plain(&[synthetic_clip(1, 0.3)], &device) <= 1e-6);
}

#[test]
fn gradients_match_finite_differences() {
    let frames = 12;
    let clip = synthetic_clip(frames, 0.7);
    let device = Backend::from_env().unwrap().device().autodiff();
    let weights: Vec<f32> = (0..frames * 66)
        .map(|i| ((i * 7919) % 13) as f32 / 13.0 - 0.5)
        .collect();
    let w = Tensor::<4>::from_data(
        TensorData::new(weights.clone(), [1, frames, 22, 3]),
        &device,
    );
    let x = to_tensor(std::slice::from_ref(&clip), &device).require_grad();
    let loss = (recover_from_ric(x.clone()) * w).sum();
    let grads = loss.backward();
    let grad = x
        .grad(&grads)
        .unwrap()
        .into_data()
        .try_to_vec::<f32>()
        .unwrap();

    // Central differences of the same loss through the plain f32 implementation, summed in f64.
    let plain_loss = |c: &[FeatureRow]| -> f64 {
        let p = motion::recover_from_ric(c);
        p.as_flattened()
            .as_flattened()
            .iter()
            .zip(&weights)
            .map(|(a, b)| *a as f64 * *b as f64)
            .sum()
    };
    let eps = 1e-3f32;
    // yaw velocity, root xz velocity, root height, ric entries, a rotation entry (no influence)
    for (t, d) in [
        (2, 0),
        (0, 0),
        (3, 1),
        (4, 2),
        (5, 3),
        (6, 10),
        (1, 66),
        (8, 100),
    ] {
        let (mut plus, mut minus) = (clip.clone(), clip.clone());
        plus[t][d] += eps;
        minus[t][d] -= eps;
        let fd = (plain_loss(&plus) - plain_loss(&minus)) / (2.0 * eps as f64);
        let g = grad[t * FEATURE_DIM + d] as f64;
        eprintln!("d loss / d x[{t}][{d}]: autodiff {g:+.5}, finite difference {fd:+.5}");
        assert!(
            (g - fd).abs() <= 2e-3 + 1e-2 * fd.abs(),
            "entry ({t},{d}): autodiff {g} vs fd {fd}"
        );
    }
    // Rotations do not enter recover_from_ric.
    assert_eq!(grad[8 * FEATURE_DIM + 100], 0.0);
}
