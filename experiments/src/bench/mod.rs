//! Benchmarks printed as one JSON object per line: `{"name": ..., "value": ..., "unit": ...}`.
//! Speed targets live here, never in timed unit tests. One timer ([`timer`]) and a
//! name → function registry ([`run`]).

pub mod animate;
pub mod candle;
pub mod control;
pub mod eval;
pub mod guidance;
pub mod mld;
pub mod pipeline;
pub mod shards;
pub mod timer;
pub mod tmr;

use anyhow::Result;

pub use timer::Measurement;

/// The training loops' optimiser (fused AdamW, β 0.9 / 0.999, ε 1e-8 as in PyTorch) with
/// `weight_decay`.
pub(crate) fn adamw(weight_decay: f32) -> burn::optim::ModuleOptimizer {
    model::optim::FusedAdamW {
        beta_1: 0.9,
        beta_2: 0.999,
        epsilon: 1e-8,
        weight_decay,
    }
    .init()
}

/// The benchmarks `s2a bench NAME` runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
#[value(rename_all = "snake_case")]
pub enum BenchName {
    /// `process_file` on a 170-frame clip, one thread.
    ProcessFile,
    /// Plain `recover_from_ric` on 169 rows.
    RecoverFromRic,
    /// `prepare` of 400 clips, with and without mirroring.
    Prepare,
    /// `synth` of 2,000 clips.
    Synth,
    /// Loading, condition items and batching on 400 clips.
    Conditions,
    /// The default text encoder and its cache.
    Text,
    /// Paper-sized VAE and denoiser steps and one guided sample.
    Mld,
    /// Paper-sized control step and 3D-conditioned samples.
    Control,
    /// One paper-sized `train-align` step (batch 64).
    Align,
    /// T2M evaluator embeddings (196-frame motions, captions) and FID on 4,096 × 512.
    Eval,
    /// What inference guidance adds to a 40-frame clip at K = 4 (tiny and paper shapes).
    Guidance,
    /// TMR: windows scored per second (tiny, paper) and a paper-sized training step.
    Tmr,
    /// `s2a animate` per clip and per junction on a three-frame storyboard (tiny shapes).
    Animate,
    /// The MLD breakdown's operations and a feed-forward step on candle's CPU backend, beside ours.
    Candle,
    /// A tiny VAE step (batch 32) whole and in two shards computed at once (`shards = 2`).
    Shards,
    /// The editor's first clip and whole animation of a three-frame storyboard through its
    /// HTTP API on loopback (tiny shapes, warm server).
    Serve,
}

impl BenchName {
    /// The function that measures it; `serve` measures the editor, which lives in the binary.
    fn measure(self, serve: Bench) -> Bench {
        match self {
            BenchName::ProcessFile => || Ok(pipeline::bench_process_file()),
            BenchName::RecoverFromRic => || Ok(pipeline::bench_recover()),
            BenchName::Prepare => pipeline::bench_prepare,
            BenchName::Synth => pipeline::bench_synth,
            BenchName::Conditions => pipeline::bench_conditions,
            BenchName::Text => pipeline::bench_text,
            BenchName::Mld => mld::bench_mld,
            BenchName::Control => control::bench_control,
            BenchName::Align => control::bench_align,
            BenchName::Eval => eval::bench_eval,
            BenchName::Guidance => guidance::bench_guidance,
            BenchName::Tmr => tmr::bench_tmr,
            BenchName::Animate => animate::bench_animate,
            BenchName::Candle => candle::bench_candle,
            BenchName::Shards => shards::bench_shards,
            BenchName::Serve => serve,
        }
    }
}

/// A benchmark: its measurements.
pub type Bench = fn() -> Result<Vec<Measurement>>;

/// Runs the benchmark `name`, or all of them in declaration order for `None`; `serve` is the
/// editor's (`s2a bench serve`, in the binary, where the server lives).
pub fn run(name: Option<BenchName>, serve: Bench) -> Result<Vec<Measurement>> {
    use clap::ValueEnum;
    let names = match name {
        Some(n) => vec![n],
        None => BenchName::value_variants().to_vec(),
    };
    let mut out = Vec::new();
    for n in names {
        out.extend(n.measure(serve)()?);
    }
    Ok(out)
}
