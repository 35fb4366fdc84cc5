//! TMR's speed: motion windows scored per second by `select-keyposes` (the tiny and the
//! paper-sized motion encoder, 10-frame windows in batches of 64) and one paper-sized TMR
//! training step (batch 32 × 196 frames, 20 caption tokens of 384 features, AdamW).

use anyhow::Result;
use burn::optim::GradientsParams;
use burn::prelude::*;
use burn::tensor::Distribution;
use model::{NormPlacement, TmrBatch, TmrConfig, TmrLossConfig, TransformerShape};

use super::timer::{Measurement, time_per_call};

/// Windows per scoring batch (`select-keyposes`'s).
const WINDOWS: usize = 64;
/// Frames per window (`select-keyposes`'s default).
const WINDOW: usize = 10;
/// Token-state width of the default text encoder.
const TEXT: usize = 384;

fn normal<const D: usize>(shape: [usize; D], device: &Device) -> Tensor<D> {
    Tensor::random(shape, Distribution::Normal(0.0, 1.0), device)
}

/// `configs/tiny.toml`'s TMR.
fn tiny() -> TmrConfig {
    TmrConfig {
        transformer: TransformerShape {
            d_model: 64,
            d_ff: 128,
            heads: 4,
            layers: 2,
            dropout: 0.1,
            norm: NormPlacement::Post,
        },
        max_positions: 200,
        ..TmrConfig::default()
    }
}

/// Windows per second of each encoder, and seconds per paper-sized training step.
pub fn bench_tmr() -> Result<Vec<Measurement>> {
    let device = model::Backend::from_env()?.device();
    device.seed(7);
    let windows = normal([WINDOWS, WINDOW, 263], &device);
    let valid = Tensor::<2>::ones([WINDOWS, WINDOW], &device);
    let mut out = Vec::new();
    for (name, config) in [("tiny", tiny()), ("paper", TmrConfig::default())] {
        let tmr = config.init(TEXT, &device).valid();
        let t = time_per_call(3, 3.0, || {
            let _ = tmr
                .embed_motions(windows.clone(), valid.clone())
                .into_data();
        });
        out.push(Measurement {
            name: format!("tmr_{name}_windows_scored_per_s"),
            value: WINDOWS as f64 / t.median,
            unit: "windows/s",
        });
    }
    let autodiff = device.clone().autodiff();
    let batch = TmrBatch {
        motions: normal([32, 196, 263], &autodiff),
        frames: Tensor::ones([32, 196], &autodiff),
        tokens: normal([32, 20, TEXT], &autodiff),
        token_mask: Tensor::ones([32, 20], &autodiff),
        sentences: Some(Tensor::<2>::eye(32, &autodiff)),
    };
    let loss = TmrLossConfig::default();
    let mut tmr = Some(TmrConfig::default().init(TEXT, &autodiff));
    let mut optim = super::adamw(0.01);
    let step = time_per_call(2, 10.0, || {
        let m = tmr.take().expect("the model is put back after each step");
        let terms = loss.loss(&m, &batch);
        let grads = GradientsParams::from_grads(terms.total.backward(), &m);
        tmr = Some(optim.step(1e-4, m, grads));
    });
    out.push(Measurement {
        name: "tmr_paper_train_step_batch32_196frames".into(),
        value: step.median,
        unit: "s",
    });
    Ok(out)
}
