//! The Lift-and-Control baseline's lifter on a case with a known answer: trained on the exact
//! 2D views of four poses, each seen through its own camera, it returns each pose from its
//! views (micro sizes, Flex).

use burn::optim::{AdamWConfig, GradientsParams};
use burn::prelude::*;
use model::inference_guidance::{camera_projection, project};
use model::lifter::{LiftTarget, LiftTerms, case_distance};
use model::{Conditions, LiftLossConfig, LifterConfig, NormPlacement, TransformerShape};
use motion::OrthoCamera;
use motion::skeleton::JOINTS;

mod common;

use common::{seeded, values};

/// Cases and frames of the known-answer batch.
const CASES: usize = 4;
const FRAMES: usize = 4;

/// The micro lifter: width 32, two dual-stream layers, no dropout.
fn micro() -> LifterConfig {
    LifterConfig {
        transformer: TransformerShape {
            d_model: 32,
            d_ff: 64,
            heads: 2,
            layers: 2,
            dropout: 0.0,
            norm: NormPlacement::Pre,
        },
        d_rep: 32,
        max_frames: FRAMES,
    }
}

/// Four poses, metres `[4, 4, 22, 3]`: a joint's position is a smooth function of its index
/// and the case, moving a little each frame; every case differs at every joint.
fn poses(device: &Device) -> Tensor<4> {
    let v: Vec<f32> = (0..CASES * FRAMES * JOINTS * 3)
        .map(|i| {
            let (k, rest) = (i / 3, i % 3);
            let (j, f, b) = (k % JOINTS, (k / JOINTS) % FRAMES, k / (JOINTS * FRAMES));
            let phase = 0.7 * j as f32 + 1.9 * b as f32 + 2.3 * rest as f32;
            0.4 * phase.sin() + 0.05 * f as f32 * (b as f32 - 1.5)
        })
        .collect();
    Tensor::from_data(TensorData::new(v, [CASES, FRAMES, JOINTS, 3]), device)
}

#[test]
fn the_lifter_returns_each_pose_from_its_exact_two_d_views() {
    let (dev, _serial) = seeded(21);
    let ad = dev.clone().autodiff();
    let cameras: Vec<OrthoCamera> = (0..CASES)
        .map(|b| OrthoCamera::from_degrees(10.0 * b as f32, -60.0 + 40.0 * b as f32, 1.0))
        .collect();
    let target = |device: &Device| {
        let all = Tensor::<3>::ones([CASES, FRAMES, JOINTS], device);
        LiftTarget {
            keypose: poses(device),
            keypose_mask: all.clone(),
            trajectory: poses(device),
            trajectory_mask: all,
            projection: camera_projection(&cameras, device),
        }
    };
    // the exact 2D views, as the 2D encoders read them
    let views = |t: &LiftTarget| {
        let two_d = project(t.keypose.clone(), &t.projection);
        let c = Conditions::planar(
            two_d.clone(),
            t.trajectory_mask.clone(),
            two_d,
            t.keypose_mask.clone(),
        );
        (c, Tensor::<2>::ones([CASES, FRAMES], &t.keypose.device()))
    };
    let (t, (c, frames)) = {
        let t = target(&ad);
        let v = views(&t);
        (t, v)
    };
    let errors = |lifter: &model::Lifter, t: &LiftTarget, c: &Conditions, frames: &Tensor<2>| {
        let lifted = lifter.forward(c, frames.clone());
        values(case_distance(
            lifted.keypose,
            t.keypose.clone(),
            &t.keypose_mask,
        ))
    };
    let mut lifter = micro().init(&ad);
    let before = errors(&lifter, &t, &c, &frames);
    let mut optim = AdamWConfig::new().with_weight_decay(0.0).init();
    let weights = LiftLossConfig::default();
    for _ in 0..400 {
        let lifted = lifter.forward(&c, frames.clone());
        let loss = LiftTerms::new(lifted.keypose, lifted.trajectory, &t, &weights).total;
        let grads = GradientsParams::from_grads(loss.backward(), &lifter);
        lifter = optim.step(3e-3, lifter, grads);
    }
    let lifter = lifter.valid();
    let (t, (c, frames)) = {
        let t = target(&dev);
        let v = views(&t);
        (t, v)
    };
    let after = errors(&lifter, &t, &c, &frames);
    // every case's pose comes back within 2 cm of mean joint error, from 20 cm or more
    for (b, (&e0, &e)) in before.iter().zip(&after).enumerate() {
        assert!(e0 > 0.2, "case {b}: {e0} m at initialisation");
        assert!(
            e < 0.02,
            "case {b}: {e} m after fitting (from {e0}): {after:?}"
        );
    }
    // and it is each case's own pose: another case's is far from it
    let lifted = lifter.forward(&c, frames).keypose;
    let swapped = Tensor::cat(
        vec![
            t.keypose.clone().slice(s![1..CASES]),
            t.keypose.clone().slice(s![0..1]),
        ],
        0,
    );
    let other = values(case_distance(lifted, swapped, &t.keypose_mask));
    assert!(other.iter().all(|&e| e > 0.2), "{other:?}");
}
