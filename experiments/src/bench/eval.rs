//! The evaluation suite's speed: T2M evaluator embeddings of 196-frame motions and of
//! captions (the released sizes, random weights), and FID on 4,096 × 512 embeddings.

use anyhow::Result;
use burn::prelude::*;
use burn::tensor::Distribution;
use model::{T2mEvaluator, T2mShape};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::timer::{Measurement, time_per_call};

/// Motions and captions per evaluator batch.
const BATCH: usize = 32;
/// Frames per motion (HumanML3D's padded length).
const FRAMES: usize = 196;

/// Embeddings per second of the released-size evaluator, and seconds of one FID.
pub fn bench_eval() -> Result<Vec<Measurement>> {
    let device = model::Backend::from_env()?.device();
    device.seed(7);
    let shape = T2mShape::official();
    let net = T2mEvaluator::init(shape, &device);
    let motions = Tensor::<3>::random(
        [BATCH, FRAMES, shape.d_pose],
        Distribution::Normal(0.0, 1.0),
        &device,
    );
    let lengths = vec![FRAMES; BATCH];
    let motion = time_per_call(2, 5.0, || {
        let e = net
            .embed_motion(motions.clone(), &lengths)
            .expect("valid lengths");
        let _ = e.into_data();
    });
    let words = Tensor::<3>::random(
        [BATCH, 22, shape.d_word],
        Distribution::Normal(0.0, 0.3),
        &device,
    );
    let pos = Tensor::<3>::zeros([BATCH, 22, shape.pos_classes], &device);
    let sent = vec![12; BATCH];
    let text = time_per_call(3, 3.0, || {
        let e = net
            .embed_text(words.clone(), pos.clone(), &sent)
            .expect("valid lengths");
        let _ = e.into_data();
    });
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut draw = || -> Vec<Vec<f32>> {
        (0..4096)
            .map(|_| (0..512).map(|_| rng.random_range(-1.0f32..1.0)).collect())
            .collect()
    };
    let (a, b) = (draw(), draw());
    let fid = time_per_call(1, 2.0, || {
        eval::fid(&a, &b).expect("finite embeddings");
    });
    Ok(vec![
        Measurement {
            name: format!("eval_motion_embeddings_{FRAMES}_frames_batch_{BATCH}"),
            value: BATCH as f64 / motion.median,
            unit: "motions/s",
        },
        Measurement {
            name: format!("eval_text_embeddings_batch_{BATCH}"),
            value: BATCH as f64 / text.median,
            unit: "captions/s",
        },
        Measurement {
            name: "eval_fid_4096x512".into(),
            value: fid.median,
            unit: "s",
        },
    ])
}
