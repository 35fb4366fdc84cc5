//! TMR: encoder and decoder shapes and masks, the KL between two Gaussians and the filtered
//! InfoNCE against hand values, a micro TMR that learns to retrieve (after training, each toy
//! text's embedding is nearest to its own motions), and the Motion Retrieval baseline's
//! sketch query, which tells apart motions of the same text by their 2D conditions.

mod common;

use burn::optim::{AdamWConfig, GradientsParams};
use burn::prelude::*;
use common::{control_config, randn, seeded, shape};
use model::{
    Conditions, ControlVariant, LatentDistribution, MapperConfig, SketchTmr, TmrBatch, TmrConfig,
    TmrLossConfig,
};

const TEXT: usize = 6;

fn micro() -> TmrConfig {
    TmrConfig {
        transformer: shape(16, 1),
        motion_features: 10,
        max_positions: 40,
    }
}

fn values(t: Tensor<2>) -> Vec<f32> {
    t.into_data().try_to_vec::<f32>().unwrap()
}

fn scalar(t: Tensor<1>) -> f32 {
    t.into_scalar::<f32>()
}

#[test]
fn encoders_ignore_padding_and_the_decoder_zeroes_it() {
    let (dev, _lock) = seeded(31);
    let tmr = micro().init(TEXT, &dev).valid();
    let x = randn([2, 7, 10], &dev);
    let mut mask = vec![1f32; 14];
    mask[5..7].fill(0.0); // case 0 has 5 frames
    let valid = Tensor::<2>::from_data(TensorData::new(mask, [2, 7]), &dev);
    let d = tmr.motion_encoder.forward(x.clone(), valid.clone());
    assert_eq!(d.mean.dims(), [2, 1, 16]);
    assert_eq!(d.log_var.dims(), [2, 1, 16]);
    // case 0 alone with only its 5 frames: the same latent
    let alone = tmr.embed_motions(x.clone().slice(s![0..1, 0..5]), Tensor::ones([1, 5], &dev));
    let both = tmr.embed_motions(x.clone(), valid.clone());
    let gap = values(alone)
        .iter()
        .zip(&values(both.slice(s![0..1])))
        .map(|(a, b)| (a - b).abs())
        .fold(0f32, f32::max);
    assert!(gap < 1e-5, "padding moved the embedding by {gap}");
    let out = tmr.decoder.forward(d.mean, valid);
    assert_eq!(out.dims(), [2, 7, 10]);
    let padded = values(out.clone().slice(s![0..1, 5..7]).reshape([1, 20]));
    assert!(padded.iter().all(|&v| v == 0.0), "padded frames are zero");
    let real = values(out.slice(s![1..2]).reshape([1, 70]));
    assert!(real.iter().any(|&v| v.abs() > 1e-3));
}

#[test]
fn kl_between_gaussians_matches_the_closed_form() {
    let dev = Device::flex();
    let g = |mu: [f32; 2], lv: [f32; 2]| LatentDistribution {
        mean: Tensor::from_data(TensorData::new(mu.to_vec(), [1, 1, 2]), &dev),
        log_var: Tensor::from_data(TensorData::new(lv.to_vec(), [1, 1, 2]), &dev),
    };
    let (p, q) = (g([0.5, -1.0], [0.0, 0.4]), g([0.0, 0.5], [-0.3, 0.1]));
    // per element: 0.5 (σp²/σq² + (μq − μp)²/σq² − 1 − ln σp²/σq²)
    let want: f32 = [(0.5f32, 0.0f32, 0.0f32, -0.3f32), (-1.0, 0.5, 0.4, 0.1)]
        .iter()
        .map(|&(mp, mq, lp, lq)| {
            0.5 * ((lp - lq).exp() + (mq - mp).powi(2) / lq.exp() - 1.0 - (lp - lq))
        })
        .sum::<f32>()
        / 2.0;
    assert!((scalar(p.kl_to(&q)) - want).abs() < 1e-6);
    assert!(scalar(p.kl_to(&p)).abs() < 1e-7);
}

#[test]
fn info_nce_drops_negatives_with_the_same_text_and_keeps_the_positive() {
    let dev = Device::flex();
    let rows = |v: Vec<f32>, n: usize| Tensor::<2>::from_data(TensorData::new(v, [n, 2]), &dev);
    let text = rows(vec![1.0, 0.0, 0.0, 1.0, 0.6, 0.8], 3);
    let motion = rows(vec![0.8, 0.6, 0.0, 1.0, 1.0, 0.0], 3);
    // texts 0 and 2 say the same thing; text 1 differs
    let sentences = rows(vec![1.0, 0.0, 0.0, 1.0, 1.0, 0.0], 3);
    let loss = TmrLossConfig::default();
    let got = scalar(loss.info_nce(text.clone(), motion.clone(), Some(sentences)));
    let cos = |a: [f32; 2], b: [f32; 2]| a[0] * b[0] + a[1] * b[1];
    let t = [[1.0, 0.0], [0.0, 1.0], [0.6, 0.8]];
    let m = [[0.8, 0.6], [0.0, 1.0], [1.0, 0.0]];
    let keep = |i: usize, j: usize| i == j || !((i == 0 && j == 2) || (i == 2 && j == 0));
    let ce = |row: &dyn Fn(usize, usize) -> f32| {
        (0..3)
            .map(|i| {
                let z: f32 = (0..3)
                    .filter(|&j| keep(i, j))
                    .map(|j| (row(i, j) / 0.1).exp())
                    .sum();
                z.ln() - row(i, i) / 0.1
            })
            .sum::<f32>()
            / 3.0
    };
    let rows_ce = ce(&|i, j| cos(t[i], m[j]));
    let cols_ce = ce(&|i, j| cos(t[j], m[i]));
    let want = (rows_ce + cols_ce) / 2.0;
    assert!((got - want).abs() < 1e-4, "InfoNCE {got} against {want}");
    // without the filter the same-text negative counts, and the loss is larger
    let open = TmrLossConfig {
        threshold: 1.0,
        ..TmrLossConfig::default()
    };
    let same = rows(vec![1.0, 0.0, 0.0, 1.0, 1.0, 0.0], 3);
    let all = scalar(open.info_nce(text.clone(), motion.clone(), Some(same)));
    assert!(all > got + 0.1, "unfiltered {all}, filtered {got}");
    // no sentences: nothing is filtered
    let unfiltered = scalar(loss.info_nce(text, motion, None));
    assert!(
        (unfiltered - all).abs() < 1e-5,
        "{unfiltered} against {all}"
    );
}

/// Four toy "texts" (fixed random token states, 3 tokens each) and eight motions, two per
/// text, each a distinct smooth pattern plus noise.
fn toy(dev: &Device) -> TmrBatch {
    let tokens = randn([4, 3, TEXT], dev);
    let idx =
        Tensor::<1, Int>::from_data(TensorData::new(vec![0i64, 1, 2, 3, 0, 1, 2, 3], [8]), dev);
    let tokens = tokens.select(0, idx.clone());
    let patterns = randn([4, 1, 10], dev).repeat_dim(1, 12);
    let ramp = Tensor::<1, Int>::arange(0..12, dev)
        .float()
        .reshape([1, 12, 1])
        .div_scalar(6.0);
    let motions =
        (patterns.select(0, idx.clone()) * ramp).add(randn([8, 12, 10], dev).mul_scalar(0.1));
    let sentences = Tensor::<2>::eye(4, dev).select(0, idx);
    TmrBatch {
        motions,
        frames: Tensor::ones([8, 12], dev),
        tokens,
        token_mask: Tensor::ones([8, 3], dev),
        sentences: Some(sentences),
    }
}

#[test]
fn a_micro_tmr_learns_to_retrieve_the_motions_of_each_text() {
    let (dev, _lock) = seeded(32);
    let ad = dev.clone().autodiff();
    let batch = toy(&dev);
    let on = |b: &TmrBatch| TmrBatch {
        motions: b.motions.clone().to_device(&ad),
        frames: b.frames.clone().to_device(&ad),
        tokens: b.tokens.clone().to_device(&ad),
        token_mask: b.token_mask.clone().to_device(&ad),
        sentences: b.sentences.clone().map(|s| s.to_device(&ad)),
    };
    let train = on(&batch);
    let mut tmr = micro().init(TEXT, &ad);
    let loss = TmrLossConfig::default();
    loss.validate().unwrap();
    let mut optim = AdamWConfig::new().init();
    let first = loss.loss(&tmr, &train);
    let (recons0, nce0) = (
        scalar(first.recons.inner()),
        scalar(first.contrastive.inner()),
    );
    for _ in 0..300 {
        let terms = loss.loss(&tmr, &train);
        let grads = GradientsParams::from_grads(terms.total.backward(), &tmr);
        tmr = optim.step(3e-3, tmr, grads);
    }
    let last = loss.loss(&tmr, &train);
    let (recons1, nce1) = (
        scalar(last.recons.inner()),
        scalar(last.contrastive.inner()),
    );
    eprintln!("reconstruction {recons0} → {recons1}, InfoNCE {nce0} → {nce1}");
    assert!(
        recons1 < 0.5 * recons0,
        "reconstruction {recons0} → {recons1}"
    );
    assert!(nce1 < 0.5 * nce0, "InfoNCE {nce0} → {nce1}");
    let tmr = tmr.valid();
    let texts = tmr.embed_texts(batch.tokens.slice(s![0..4]), Tensor::ones([4, 3], &dev));
    let motions = tmr.embed_motions(batch.motions, batch.frames);
    let sims = values(model::tmr::cosine_similarities(texts, motions));
    for i in 0..4 {
        let row = &sims[i * 8..(i + 1) * 8];
        let best = (0..8).max_by(|&a, &b| row[a].total_cmp(&row[b])).unwrap();
        assert_eq!(best % 4, i, "text {i}'s nearest motion is {best}: {row:?}");
    }
}

/// Eight motions under two texts (four each); each motion's 2D trajectory (joint 0 over every
/// frame) and keypose (frame 0) are its own pattern's first channels, so only the sketch tells
/// the four motions of a text apart.
fn sketched_toy(dev: &Device) -> (TmrBatch, Conditions) {
    let (b, n) = (8, 12);
    let text_of =
        Tensor::<1, Int>::from_data(TensorData::new(vec![0i64, 0, 0, 0, 1, 1, 1, 1], [b]), dev);
    let tokens = randn([2, 3, TEXT], dev).select(0, text_of);
    let patterns = randn([b, 1, 10], dev);
    let ramp = Tensor::<1, Int>::arange(0..n as i64, dev)
        .float()
        .reshape([1, n, 1])
        .div_scalar(6.0);
    let motions =
        patterns.clone().repeat_dim(1, n) * ramp.clone() + randn([b, n, 10], dev).mul_scalar(0.1);
    let one_hot = |joint: usize, frames: usize| {
        let mut m = vec![0f32; b * n * 22];
        for i in 0..b {
            for f in 0..frames {
                for j in 0..22 {
                    if joint == 22 || j == joint {
                        m[(i * n + f) * 22 + j] = 1.0;
                    }
                }
            }
        }
        Tensor::<3>::from_data(TensorData::new(m, [b, n, 22]), dev)
    };
    let (tm, km) = (one_hot(0, n), one_hot(22, 1));
    let xy = |from: usize| {
        patterns
            .clone()
            .narrow(2, from, 2)
            .reshape([b, 1, 1, 2])
            .repeat_dim(1, n)
            .repeat_dim(2, 22)
    };
    let trajectory = xy(0) * ramp.unsqueeze_dim::<4>(3);
    let c = Conditions::planar(trajectory, tm, xy(2), km);
    let batch = TmrBatch {
        motions,
        frames: Tensor::ones([b, n], dev),
        tokens,
        token_mask: Tensor::ones([b, 3], dev),
        sentences: None,
    };
    (batch, c)
}

#[test]
fn the_sketch_query_starts_as_the_text_and_learns_to_tell_same_text_motions_apart() {
    let (dev, _lock) = seeded(33);
    let ad = dev.clone().autodiff();
    let (batch, c) = sketched_toy(&dev);
    let control = control_config(ControlVariant::Full);
    let sketch = MapperConfig::default().init(&control, None, &ad);
    let mut model = SketchTmr::new(micro().init(TEXT, &ad), sketch, &ad);
    let on = |t: &Tensor<3>| t.clone().to_device(&ad);
    let train = TmrBatch {
        motions: on(&batch.motions),
        frames: batch.frames.clone().to_device(&ad),
        tokens: on(&batch.tokens),
        token_mask: batch.token_mask.clone().to_device(&ad),
        sentences: None,
    };
    let c_ad = Conditions {
        trajectory: c.trajectory.clone().to_device(&ad),
        trajectory_mask: on(&c.trajectory_mask),
        keypose: c.keypose.clone().to_device(&ad),
        keypose_mask: on(&c.keypose_mask),
    };
    // zero fusion: the query is the text encoder's Gaussian
    let valid = model.clone().valid();
    let text = valid
        .tmr
        .embed_texts(batch.tokens.clone(), batch.token_mask.clone());
    let query = valid.embed_queries(batch.tokens.clone(), batch.token_mask.clone(), &c);
    let gap = values(text - query)
        .iter()
        .fold(0f32, |m, v| m.max(v.abs()));
    assert_eq!(gap, 0.0, "a fresh fusion moved the query by {gap}");
    let loss = TmrLossConfig::default();
    let mut optim = AdamWConfig::new().init();
    let nce0 = scalar(model.loss(&loss, &train, &c_ad).contrastive.inner());
    for _ in 0..300 {
        let terms = model.loss(&loss, &train, &c_ad);
        let grads = GradientsParams::from_grads(terms.total.backward(), &model);
        model = optim.step(3e-3, model, grads);
    }
    let nce1 = scalar(model.loss(&loss, &train, &c_ad).contrastive.inner());
    eprintln!("sketch InfoNCE {nce0} → {nce1}");
    let model = model.valid();
    let queries = model.embed_queries(batch.tokens, batch.token_mask, &c);
    let motions = model.tmr.embed_motions(batch.motions, batch.frames);
    let sims = values(model::tmr::cosine_similarities(queries, motions));
    let hits = (0..8)
        .filter(|&i| {
            let row = &sims[i * 8..(i + 1) * 8];
            (0..8).max_by(|&a, &b| row[a].total_cmp(&row[b])) == Some(i)
        })
        .count();
    // the text alone ties four motions: at best 2 of 8 by chance, ln 4 of InfoNCE at best
    assert!(
        hits >= 7,
        "{hits} of 8 queries retrieve their own motion: {sims:?}"
    );
    assert!(nce1 < 0.5 * 4f32.ln(), "InfoNCE {nce0} → {nce1}");
}
