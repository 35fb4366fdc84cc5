//! `s2a`: the sketch2anim-rs front door. One subcommand per workflow; names and flags are a
//! stable interface.

mod heap;
mod serve;

use anyhow::Result;
use clap::{Parser, Subcommand};
use data_prep::cli::{DatasetArgs, EmbedArgs, PrepareArgs, SynthArgs};
use experiments::evaluate::evaluation::EvaluateArgs;
use experiments::evaluate::sample::SampleArgs;
use experiments::tables::command::TablesArgs;
use experiments::train::align::TrainAlignArgs;
use experiments::train::control::TrainControlArgs;
use experiments::train::lift::TrainLiftArgs;
use experiments::train::mld::TrainMldArgs;
use experiments::train::stage::StageArgs;

#[derive(Parser)]
#[command(
    name = "s2a",
    version,
    about = "Sketch2Anim in Rust: data, training, evaluation, animation"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Write a procedural mini-HumanML3D (joints, texts, splits, index.csv).
    Synth(SynthArgs),
    /// HumanML3D joints → 263-dim features, new_joints, Mean/Std, in place.
    Prepare(PrepareArgs),
    /// Load a split as training does: manifest, skips, and a picture of its 2D conditions.
    Dataset(DatasetArgs),
    /// Text embeddings from the frozen encoder (to .npy), or a dataset's embedding cache.
    Embed(EmbedArgs),
    /// Train the motion VAE (writes the run directory given by --run).
    TrainVae(StageArgs),
    /// Train the MLD denoiser on latents of a trained VAE (--vae RUN).
    TrainMld(TrainMldArgs),
    /// Train the trajectory ControlNet, keypose adapter and 3D encoders on a frozen MLD
    /// (--mld RUN).
    TrainControl(TrainControlArgs),
    /// Train the mapper's 2D encoders against a frozen train-control run (--control RUN):
    /// L_match + L_recon + L_contrast.
    TrainAlign(TrainAlignArgs),
    /// Train the Lift-and-Control baseline's lifting network (2D keypose and trajectories →
    /// 3D) for a frozen train-control run (--control RUN).
    TrainLift(TrainLiftArgs),
    /// Train the T2M evaluator (movement autoencoder, then text and motion encoders) on the
    /// dataset.
    TrainEvaluator(StageArgs),
    /// Train TMR (text and motion encoders into one latent, the TEMOS decoder) on the
    /// dataset's captions; reports text↔motion retrieval on the test split.
    TrainTmr(StageArgs),
    /// Train the Motion Retrieval baseline: a train-tmr run's TMR (--tmr RUN) with a text
    /// and 2D-sketch query whose 2D encoders start from a train-align run's (--align RUN).
    TrainRetrieval(experiments::train::retrieval::TrainRetrievalArgs),
    /// TMR-style keypose selection: the best-scoring window of every (segment, caption)
    /// against "a person [word]" with a train-tmr run (--tmr RUN), written as a keypose table.
    SelectKeyposes(experiments::evaluate::select_keyposes::SelectKeyposesArgs),
    /// Animate a storyboard (docs/animation.md): one clip per frame from its sketch through
    /// the align run's mapper, blended at the junctions, exported as npy, BVH, GIF and JSON.
    Animate(experiments::animate::AnimateArgs),
    /// Table A4: blending methods (SQUAD, linear, DoubleTake-style, ours) filling the middle
    /// of held-out synth composites, scored by FID, AUJ and PJ against the ground truth.
    Blending(experiments::tables::a4::BlendingArgs),
    /// The storyboard editor in the browser: a local page and API over `animate`.
    Serve(serve::ServeArgs),
    /// The official release's checkpoint as runs of ours (a train-align run with its control,
    /// MLD and VAE runs inside), strictly mapped key by key, with a report.
    ImportOfficial(experiments::official::import::ImportOfficialArgs),
    /// Run one network of a run on .npy arrays (vae.encode, vae.decode, denoiser, controlled,
    /// the encoders); each output is written as OUT/NAME.npy.
    Forward(experiments::official::forward::ForwardArgs),
    /// Generate motions for action words with a train-mld run: .npy features and joints and
    /// a filmstrip PNG.
    Sample(SampleArgs),
    /// Where a train-mld run's motion goes: joint speed, realism and recognition of the real
    /// windows, the VAE's reconstructions, one-step x0 and DDIM samples over guidance scales
    /// and step counts (JSON, Markdown, two PNGs in the run).
    Diagnose(experiments::evaluate::diagnose::DiagnoseArgs),
    /// Every column of the paper's tables for a train-control run (3D conditions) or a
    /// train-align run (2D conditions through its mapper), against the MLD without control.
    Evaluate(EvaluateArgs),
    /// Any metric of the paper's tables on .npy files (one JSON object), and evaluator
    /// embeddings.
    Metrics(experiments::evaluate::metrics::MetricsArgs),
    /// The Table 2 shape (Markdown) from evaluated train-control runs.
    Tables(TablesArgs),
    /// Run benchmarks; prints one JSON object per line.
    Bench {
        /// The benchmark (default: all).
        #[arg(value_enum)]
        name: Option<experiments::bench::BenchName>,
    },
}

fn main() -> Result<()> {
    heap::keep_freed_memory();
    match Cli::parse().command {
        Command::Synth(args) => args.run(),
        Command::Prepare(args) => args.run(),
        Command::Dataset(args) => args.run(),
        Command::Embed(args) => args.run(),
        Command::TrainVae(args) => experiments::train::vae::run(&args),
        Command::TrainMld(args) => experiments::train::mld::run(&args),
        Command::TrainControl(args) => experiments::train::control::run(&args),
        Command::TrainAlign(args) => experiments::train::align::run(&args),
        Command::TrainLift(args) => experiments::train::lift::run(&args),
        Command::TrainEvaluator(args) => experiments::train::evaluator::run(&args),
        Command::TrainTmr(args) => experiments::train::tmr::run(&args),
        Command::TrainRetrieval(args) => experiments::train::retrieval::run(&args),
        Command::SelectKeyposes(args) => args.run(),
        Command::Animate(args) => args.run(),
        Command::Blending(args) => args.run(),
        Command::Serve(args) => serve::serve(&args),
        Command::ImportOfficial(args) => args.run(),
        Command::Forward(args) => args.run(),
        Command::Sample(args) => args.run(),
        Command::Diagnose(args) => args.run(),
        Command::Evaluate(args) => args.run(),
        Command::Tables(args) => args.run(),
        Command::Metrics(args) => args.run(),
        Command::Bench { name } => {
            for m in experiments::bench::run(name, serve::bench::bench_serve)? {
                println!("{}", serde_json::to_string(&m)?);
            }
            Ok(())
        }
    }
}
