//! `s2a bench animate`: `s2a animate`'s two stages on `examples/storyboards/walk_jump_sit.json`
//! (three clips, two junctions) in the shapes of `configs/tiny.toml`, random weights: seconds
//! per clip (sketch → mapper → guided DDIM with inference guidance → decode) and per
//! junction (VAE encode, DDIM inversion, denoising with L-BFGS on `G_m`, decode).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use burn::prelude::*;
use data::storyboard::Storyboard;
use data::{ConditionStats, PositionStats};
use model::{Backend, LatentStats};

use super::mld::TEXT_DIM;
use super::timer::Measurement;
use crate::animate::AnimateArgs;
use crate::shared::artifacts::{AlignRun, ControlRun, MldRun};
use crate::shared::config::ExperimentConfig;
use crate::shared::texts::TextTable;

/// Random embeddings for `words` (and the empty prompt).
fn random_texts(words: &[String]) -> TextTable {
    let row = |i: usize| {
        (0..TEXT_DIM)
            .map(|k| ((i * 31 + k * 7) % 17) as f32 / 17.0 - 0.5)
            .collect()
    };
    TextTable {
        dim: TEXT_DIM,
        encoder: "random".into(),
        words: words
            .iter()
            .enumerate()
            .map(|(i, w)| (w.clone(), row(i + 1)))
            .collect::<BTreeMap<_, _>>(),
        empty: row(0),
    }
}

/// The generator and mapper of `config` with random weights, `words` embedded at random.
pub fn random_run(config: ExperimentConfig, words: &[String], device: &Device) -> AlignRun {
    let feature = |v: f32| vec![v; motion::FEATURE_DIM];
    let texts = random_texts(words);
    let denoiser = config.denoiser.init(TEXT_DIM, device).valid();
    let shape = config.vae.latent_shape();
    let mld = MldRun {
        denoiser: denoiser.clone(),
        vae: config.vae.init(device).valid(),
        diffusion: config.diffusion.clone(),
        latents: config
            .diffusion
            .latents(Some(LatentStats::identity(shape)), shape)
            .expect("identity statistics fit the latent"),
        texts: texts.clone(),
        norm: model::FeatureNorm::new(&feature(0.0), &feature(1.0), device),
        device: device.clone(),
    };
    let mut mean = [[0.0f32; 3]; motion::JOINTS];
    mean[0][1] = 0.9;
    let stats = PositionStats {
        mean,
        std: [[1.0; 3]; motion::JOINTS],
    };
    let control = ControlRun {
        model: config.control.init(denoiser, device).valid(),
        mld,
        stats: ConditionStats {
            trajectory: stats.clone(),
            keypose: stats,
        },
        texts,
        config: config.clone(),
    };
    let mapper = config.mapper.init(&config.control, None, device).valid();
    AlignRun {
        config,
        control,
        mapper,
    }
}

/// The measurements.
pub fn bench_animate() -> Result<Vec<Measurement>> {
    let device = Backend::from_env()?.device();
    device.seed(0);
    let path = Path::new("configs/tiny.toml");
    let config = ExperimentConfig::read(path).with_context(|| {
        format!(
            "bench animate reads {} (run it from the repository root)",
            path.display()
        )
    })?;
    let storyboard = PathBuf::from("examples/storyboards/walk_jump_sit.json");
    let board = Storyboard::read(&storyboard)?;
    // one worker: each clip and junction timed alone
    let args = AnimateArgs {
        storyboard: Some(storyboard),
        workers: 1,
        ..AnimateArgs::defaults(20)
    };
    let (actions, texts) = crate::animate::texts_of(&board);
    let words: Vec<String> = actions.iter().chain(&texts).cloned().collect();
    let run = random_run(config, &words, &device);
    let (clips, assembled) = args.generate(&run, &board, &texts, &mut |_| Ok(()))?;
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    Ok(vec![
        Measurement {
            name: "animate_per_clip_tiny_s".into(),
            value: median(clips.iter().map(|c| c.seconds).collect()),
            unit: "s",
        },
        Measurement {
            name: "animate_per_junction_tiny_s".into(),
            value: median(assembled.junctions.iter().map(|j| j.seconds).collect()),
            unit: "s",
        },
    ])
}
