//! Seeded corruption of every kind of file the workspace parses: `.npy` arrays, HumanML3D
//! caption files, `keyposes.csv`, TOML configs, Burn weight files, the text encoders'
//! safetensors, checkpoints' `state.json` and storyboards. Each parser must return an error or a value, never
//! panic. `S2A_FUZZ_CASES=N` sets the mutants per parser (default 1,000; `scripts/reliability.sh`
//! runs the longer variant).

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::Path;

use burn::module::Module;
use burn::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Mutants per parser: `S2A_FUZZ_CASES`, else 1,000 (the CI-sized run).
fn cases() -> u64 {
    std::env::var("S2A_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1000)
}

/// Mutated copies of `valid` per seed: a flipped byte, a truncation, inserted noise, a deleted
/// or a repeated slice.
fn mutants(valid: &[u8], count: u64) -> Vec<(u64, Vec<u8>)> {
    (0..count)
        .map(|seed| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let mut b = valid.to_vec();
            for _ in 0..rng.random_range(1..4) {
                let at = rng.random_range(0..=b.len());
                match rng.random_range(0..5) {
                    0 if !b.is_empty() => {
                        let i = at.min(b.len() - 1);
                        b[i] ^= 1 << rng.random_range(0..8);
                    }
                    1 => b.truncate(at),
                    2 => {
                        let noise: Vec<u8> =
                            (0..rng.random_range(1..16)).map(|_| rng.random()).collect();
                        b.splice(at..at, noise);
                    }
                    3 => {
                        let end = (at + rng.random_range(1..64)).min(b.len());
                        b.drain(at..end);
                    }
                    _ => {
                        let end = (at + rng.random_range(1..64)).min(b.len());
                        let copy = b[at..end].to_vec();
                        b.splice(at..at, copy);
                    }
                }
            }
            (seed, b)
        })
        .collect()
}

/// Writes each mutant of `valid` to `file` and parses it with `parse`; fails listing the seeds
/// that panicked.
fn never_panics(file: &Path, valid: &[u8], count: u64, parse: impl Fn(&Path)) {
    std::fs::write(file, valid).unwrap();
    parse(file);
    // the panics are counted, not printed; the default hook is back for the verdict
    std::panic::set_hook(Box::new(|_| {}));
    let mut panicked = Vec::new();
    for (seed, bytes) in mutants(valid, count) {
        std::fs::write(file, &bytes).unwrap();
        if catch_unwind(AssertUnwindSafe(|| parse(file))).is_err() {
            panicked.push(seed);
        }
    }
    let _ = std::panic::take_hook();
    assert!(
        panicked.is_empty(),
        "{}: seeds {panicked:?} panic",
        file.display()
    );
}

#[test]
fn corrupt_files_give_errors_not_panics() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let values: Vec<f32> = (0..12).map(|i| i as f32 * 0.5).collect();
    let npy = motion::io::npy_bytes(&[3, 4], &values).unwrap();
    never_panics(&d.join("a.npy"), &npy, cases(), |f| {
        let _ = motion::io::read_npy_f32(f);
    });
    let caption = b"a person walks forward.#a/DET person/NOUN walk/VERB forward/ADV#0.0#0.0\n\
a man kicks with his left leg.#a/DET man/NOUN kick/VERB#1.5#3.0\n";
    never_panics(&d.join("000001.txt"), caption, cases(), |f| {
        let _ = data::captions::read_caption_file(f);
    });
    let keyposes = b"id,caption_index,action_word,frames,window_start,window_end\n\
000000,0,walk,29,0,59\n000000,1,walk,29 31,0,59\n";
    never_panics(&d.join("keyposes.csv"), keyposes, cases(), |f| {
        let _ = data::keypose::KeyposeTable::read(f);
    });
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let toml = std::fs::read(repo.join("configs/micro.toml")).unwrap();
    never_panics(&d.join("config.toml"), &toml, cases(), |f| {
        let _ = experiments::shared::config::ExperimentConfig::read(f);
    });
    let board = std::fs::read(repo.join("examples/storyboards/kick_punch.json")).unwrap();
    // what parses must also become conditions without a panic
    never_panics(&d.join("board.json"), &board, cases(), |f| {
        if let Ok(b) = data::storyboard::Storyboard::read(f) {
            for (i, frame) in b.frames.iter().enumerate() {
                let camera = motion::OrthoCamera::from_degrees(22.5, 37.5, 1.0);
                let _ = experiments::animate::sketch::frame_conditions(frame, i, camera, 0.9);
            }
        }
    });
    let state = br#"{
  "step": 100,
  "seed": 1
}"#;
    never_panics(&d.join("state.json"), state, cases(), |f| {
        let _ = experiments::train::checkpoint::CheckpointState::read(f);
    });
    std::fs::write(d.join("state.json"), state).unwrap();
    let read =
        experiments::train::checkpoint::CheckpointState::read(&d.join("state.json")).unwrap();
    assert_eq!(
        (read.step, read.seed),
        (100, 1),
        "the unmutated state reads"
    );
    let device = Device::flex();
    let linear = burn::nn::LinearConfig::new(4, 3).init(&device);
    let weights = d.join("valid.bpk");
    linear.clone().save_file(&weights).unwrap();
    let bpk = std::fs::read(&weights).unwrap();
    never_panics(&d.join("model.bpk"), &bpk, cases(), |f| {
        let _ = linear.clone().try_load_file(f);
    });
    // a text encoder's weights: an 8-byte header length, the JSON header, the data
    let header = br#"{"w":{"dtype":"F32","shape":[2,3],"data_offsets":[0,24]},"b":{"dtype":"F32","shape":[3],"data_offsets":[24,36]}}"#;
    let mut safetensors = (header.len() as u64).to_le_bytes().to_vec();
    safetensors.extend_from_slice(header);
    safetensors.extend((0..9).flat_map(|i| (i as f32 * 0.25).to_le_bytes()));
    let folder = d.join("encoder");
    std::fs::create_dir_all(&folder).unwrap();
    let model = text::files::ModelDir::open(&folder).unwrap();
    let file = folder.join("model.safetensors");
    never_panics(&file, &safetensors, cases(), |_| {
        let _ = model.weights("model.safetensors");
    });
    std::fs::write(&file, &safetensors).unwrap();
    assert!(
        model.weights("model.safetensors").is_ok(),
        "the unmutated file reads"
    );
    // the official checkpoint reader (a torch.save zip): the fixture's smallest checkpoint
    let mut ckpt = Vec::new();
    let gz = std::fs::File::open(repo.join("tests/fixtures/official/bad_non_lcm.ckpt.gz")).unwrap();
    std::io::Read::read_to_end(&mut flate2::read::GzDecoder::new(gz), &mut ckpt).unwrap();
    let file = d.join("official.ckpt");
    never_panics(&file, &ckpt, cases(), |f| {
        let _ = model::official::Checkpoint::read(f);
    });
    std::fs::write(&file, &ckpt).unwrap();
    assert!(
        model::official::Checkpoint::read(&file).is_ok(),
        "the unmutated checkpoint reads"
    );
}
