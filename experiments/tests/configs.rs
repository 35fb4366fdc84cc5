//! Every file in `configs/` parses and validates, the stacks inherit the shared shapes, and a
//! resolved configuration reads back as itself.

use std::path::{Path, PathBuf};

use experiments::shared::config::ExperimentConfig;
use model::{BranchDepth, NormPlacement, TransformerShape};

fn configs() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs")
}

#[test]
fn every_config_parses_validates_and_round_trips() {
    let mut seen = Vec::new();
    for entry in std::fs::read_dir(configs()).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "toml") {
            continue;
        }
        let c = ExperimentConfig::read(&path).unwrap_or_else(|e| panic!("{e:#}"));
        c.validate_control()
            .unwrap_or_else(|e| panic!("{}: {e:#}", path.display()));
        let again = ExperimentConfig::parse(&c.to_toml()).unwrap();
        assert_eq!(
            again,
            c,
            "{}: the resolved file reads back differently",
            path.display()
        );
        seen.push(path.file_name().unwrap().to_string_lossy().to_string());
    }
    seen.sort();
    assert_eq!(
        seen,
        [
            "conditions-official.toml",
            "micro.toml",
            "official.toml",
            "paper.toml",
            "tiny.toml"
        ]
    );
}

#[test]
fn the_official_config_samples_as_the_release_and_tiny_keeps_ddim() {
    use model::{GuidanceTiming, LbfgsScope, SamplerKind, ScaleAt, TextUpdate};
    let official = ExperimentConfig::read(&configs().join("official.toml")).unwrap();
    let sampler = official.diffusion.sampler().unwrap();
    assert_eq!(sampler.timesteps(), [999, 499]);
    assert_eq!(official.denoiser.guidance_embedding, Some(256));
    assert_eq!(official.denoiser.time_features, 768);
    assert_eq!(official.control.branch_blocks, BranchDepth::Full);
    assert_eq!(official.control.text_update, TextUpdate::InPlace);
    assert_eq!(official.control.scale_at, ScaleAt::ControlNet);
    assert_eq!(official.guidance.timing, GuidanceTiming::Official);
    assert_eq!(official.guidance.scope, LbfgsScope::Batch);
    assert_eq!(official.guidance.iterations, 8);
    for name in ["tiny.toml", "paper.toml", "micro.toml"] {
        let c = ExperimentConfig::read(&configs().join(name)).unwrap();
        assert_eq!(c.diffusion.sampler, SamplerKind::Ddim, "{name}");
        assert_eq!(c.denoiser.guidance_embedding, None, "{name}");
    }
}

#[test]
fn stacks_inherit_the_shared_shape_and_latent_and_override_single_fields() {
    let tiny = ExperimentConfig::read(&configs().join("tiny.toml")).unwrap();
    let shape = TransformerShape {
        d_model: 64,
        d_ff: 128,
        heads: 4,
        layers: 3,
        dropout: 0.1,
        norm: NormPlacement::Post,
    };
    let pre = NormPlacement::Pre;
    assert_eq!(
        tiny.denoiser.transformer,
        TransformerShape {
            norm: pre,
            layers: 7,
            d_ff: 512,
            ..shape
        }
    );
    assert_eq!(tiny.control.trajectory_encoder.transformer, shape);
    assert_eq!(
        tiny.vae.transformer,
        TransformerShape {
            dropout: 0.0,
            norm: pre,
            ..shape
        }
    );
    assert_eq!(
        tiny.control.keypose_encoder.transformer,
        TransformerShape { layers: 2, ..shape }
    );
    assert_eq!(
        [tiny.vae.latent_tokens, tiny.denoiser.latent_tokens],
        [4, 4]
    );
    assert_eq!(tiny.control.branch_blocks, BranchDepth::Blocks(4));
    // the paper's published values
    let paper = ExperimentConfig::read(&configs().join("paper.toml")).unwrap();
    assert_eq!(paper.denoiser.transformer, TransformerShape::paper());
    assert_eq!(paper.control.keypose_encoder.transformer.layers, 6);
    assert_eq!(paper.control.branch_blocks, BranchDepth::Blocks(4));
    assert_eq!(paper.train_control.lr, 1e-5);
    assert_eq!(
        [paper.control_loss.trajectory, paper.control_loss.keypose],
        [1.0, 1.0]
    );
    // without [model], every stack keeps its own default
    let bare = ExperimentConfig::parse(
        "[vae.transformer]\nd_model = 16\nd_ff = 32\nheads = 2\nlayers = 3\ndropout = 0.0\n",
    )
    .unwrap();
    assert_eq!(bare.denoiser.transformer, TransformerShape::paper());
    assert_eq!(bare.control.keypose_encoder.transformer.layers, 6);
    // a partial stack without a shared shape to complete it names the missing field
    let err = ExperimentConfig::parse("[vae.transformer]\ndropout = 0.0\n").unwrap_err();
    assert!(err.to_string().contains("d_model"), "{err}");
    // a branch deeper than the denoiser is refused with the field's name
    let deep = ExperimentConfig::parse(
        "[model.transformer]\nd_model = 16\nd_ff = 32\nheads = 2\nlayers = 3\ndropout = 0.1\n[control]\nbranch_blocks = 4\n",
    )
    .unwrap();
    let err = deep.validate_control().unwrap_err().to_string();
    assert!(
        err.contains("control.branch_blocks 4") && err.contains("1..=3"),
        "{err}"
    );
    // a depth that is neither a count nor "full" says what is expected
    let err = ExperimentConfig::parse("[control]\nbranch_blocks = \"half\"\n").unwrap_err();
    let err = err.to_string();
    assert!(
        err.contains("branch_blocks") && err.contains("\"full\"") && err.contains("half"),
        "{err}"
    );
    let c = ExperimentConfig::parse("[control]\nbranch_blocks = \"full\"\n").unwrap();
    assert_eq!(c.control.branch_blocks, BranchDepth::Full);
}

#[test]
fn the_lcm_sampler_needs_a_distilled_denoiser() {
    let plain = ExperimentConfig::parse("[diffusion]\nsampler = \"lcm\"\nsample_steps = 2\n");
    let err = plain.unwrap().validate().unwrap_err();
    let text = format!("{err:#}");
    assert!(text.contains("needs a distilled (LCM) denoiser"), "{text}");
    assert!(
        text.contains("denoiser.guidance_embedding is absent"),
        "{text}"
    );
    let distilled = ExperimentConfig::parse(
        "[denoiser]\nguidance_embedding = 4\n[diffusion]\nsampler = \"lcm\"\nsample_steps = 2\n",
    )
    .unwrap();
    distilled.validate().unwrap();
    // a separate condition scale has no classifier-free batch to act on under LCM
    let mut apart = distilled.clone();
    apart.control.condition_guidance = Some(1.0);
    let err = format!("{:#}", apart.validate().unwrap_err());
    assert!(err.contains("control.condition_guidance"), "{err}");
    assert_eq!(
        distilled.diffusion.sampler().unwrap().timesteps(),
        [999, 499]
    );
}
