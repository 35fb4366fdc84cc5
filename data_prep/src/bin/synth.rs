//! `synth --out DIR --clips N --seed S`: the procedural dataset as a standalone binary (also `s2a synth`).

use clap::Parser;
use data_prep::cli::SynthArgs;

#[derive(Parser)]
#[command(about = "Procedural mini-HumanML3D in the HumanML3D layout")]
struct Cli {
    #[command(flatten)]
    args: SynthArgs,
}

fn main() -> anyhow::Result<()> {
    Cli::parse().args.run()
}
