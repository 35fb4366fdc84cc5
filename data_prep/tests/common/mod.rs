//! Shared by the integration tests: a procedural dataset, prepared, in a temporary folder.

use data_prep::{PrepareOptions, SynthOptions, prepare, synth};

/// `clips` procedural clips of seed `seed`, synthesised and prepared (no mirrors, no progress).
pub fn prepared(clips: usize, seed: u64) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    synth(&SynthOptions {
        out: dir.path().to_path_buf(),
        clips,
        seed,
        progress: false,
    })
    .unwrap();
    prepare(&PrepareOptions {
        progress: false,
        ..PrepareOptions::new(dir.path())
    })
    .unwrap();
    dir
}
