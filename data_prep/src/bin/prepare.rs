//! `prepare ROOT`: the HumanML3D preparation step as a standalone binary (also `s2a prepare`).

use clap::Parser;
use data_prep::cli::PrepareArgs;

#[derive(Parser)]
#[command(about = "HumanML3D joints → 263-dim features, new_joints, Mean/Std (in place)")]
struct Cli {
    #[command(flatten)]
    args: PrepareArgs,
}

fn main() -> anyhow::Result<()> {
    Cli::parse().args.run()
}
