//! The T2M evaluator against PyTorch: a checkpoint in the official `finest.tar` layout (zip
//! and legacy torch.save), written with the forward outputs by
//! `fixtures/t2m/make_t2m_fixture.py`, must load and reproduce those outputs within 1e-4.

use std::io::Read;
use std::path::{Path, PathBuf};

use burn::prelude::*;
use model::t2m::{T2mEvaluator, T2mShape, contrastive_loss};

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/t2m")
        .join(name)
}

/// The array `name.npy` of the fixtures as f32 (integers converted) and its shape.
fn npy(name: &str) -> (Vec<f32>, Vec<usize>) {
    let bytes = std::fs::read(fixture(&format!("{name}.npy"))).unwrap();
    let file = npyz::NpyFile::new(&bytes[..]).unwrap();
    let shape: Vec<usize> = file.shape().iter().map(|&d| d as usize).collect();
    let values = match file.dtype() {
        npyz::DType::Plain(t) if t.type_char() == npyz::TypeChar::Int => file
            .into_vec::<i64>()
            .unwrap()
            .into_iter()
            .map(|v| v as f32)
            .collect(),
        _ => file.into_vec::<f32>().unwrap(),
    };
    (values, shape)
}

fn tensor3(name: &str, device: &Device) -> Tensor<3> {
    let (v, s) = npy(name);
    Tensor::from_data(TensorData::new(v, [s[0], s[1], s[2]]), device)
}

fn lengths(name: &str) -> Vec<usize> {
    npy(name).0.into_iter().map(|v| v as usize).collect()
}

/// Unzips `name` (a gzipped checkpoint) into `dir` and returns the path.
fn checkpoint(name: &str, dir: &Path) -> PathBuf {
    let mut gz = flate2::read::GzDecoder::new(std::fs::File::open(fixture(name)).unwrap());
    let mut bytes = Vec::new();
    gz.read_to_end(&mut bytes).unwrap();
    let path = dir.join("finest.tar");
    std::fs::write(&path, bytes).unwrap();
    path
}

fn max_abs_diff<const D: usize>(a: Tensor<D>, b: Tensor<D>) -> f32 {
    (a - b).abs().max().into_scalar::<f32>()
}

fn check(name: &str) {
    let device = Device::flex();
    let dir = tempfile::tempdir().unwrap();
    let evaluator = T2mEvaluator::load_official(&checkpoint(name, dir.path()), &device).unwrap();
    let features = tensor3("features", &device);
    let codes = evaluator.movement.forward(features.clone());
    let d_codes = max_abs_diff(codes, tensor3("codes", &device));
    let motion = evaluator
        .embed_motion(features, &lengths("lengths"))
        .unwrap();
    let (want, s) = npy("motion_embedding");
    let want_motion = Tensor::<2>::from_data(TensorData::new(want, [s[0], s[1]]), &device);
    let d_motion = max_abs_diff(motion, want_motion);
    let words = tensor3("words", &device);
    let pos = tensor3("pos", &device);
    let text = evaluator
        .embed_text(words, pos, &lengths("sent_lengths"))
        .unwrap();
    let (want, s) = npy("text_embedding");
    let want_text = Tensor::<2>::from_data(TensorData::new(want, [s[0], s[1]]), &device);
    let d_text = max_abs_diff(text, want_text);
    println!("{name}: codes {d_codes:e}, motion {d_motion:e}, text {d_text:e}");
    assert!(d_codes < 1e-4 && d_motion < 1e-4 && d_text < 1e-4);
}

#[test]
fn official_zip_checkpoint_reproduces_pytorch() {
    check("finest.tar.gz");
}

#[test]
fn official_legacy_checkpoint_reproduces_pytorch() {
    check("finest_legacy.tar.gz");
}

#[test]
fn a_missing_or_foreign_checkpoint_is_an_error_naming_the_file() {
    let device = Device::flex();
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("nope.tar");
    let e = T2mEvaluator::load_official(&missing, &device)
        .unwrap_err()
        .to_string();
    assert!(e.contains("nope.tar"), "{e}");
    let garbage = dir.path().join("garbage.tar");
    std::fs::write(&garbage, b"not a checkpoint").unwrap();
    let e = T2mEvaluator::load_official(&garbage, &device)
        .unwrap_err()
        .to_string();
    assert!(e.contains("garbage.tar"), "{e}");
}

#[test]
fn lengths_are_checked() {
    let device = Device::flex();
    let small = T2mShape {
        movement: 8,
        motion_hidden: 8,
        d_word: 6,
        text_hidden: 8,
        embedding: 4,
        ..T2mShape::official()
    };
    let evaluator = T2mEvaluator::init(small, &device);
    let x = Tensor::<3>::zeros([2, 16, 259], &device);
    assert!(evaluator.embed_motion(x.clone(), &[16, 0]).is_err());
    assert!(evaluator.embed_motion(x.clone(), &[16]).is_err());
    assert!(
        evaluator
            .embed_motion(x.slice(s![.., 0..14, ..]), &[8, 8])
            .is_err()
    );
}

#[test]
fn the_margin_loss_pulls_pairs_together_and_pushes_shifted_ones_apart() {
    let device = Device::flex();
    let t = Tensor::<2>::from_data([[0.0, 0.0], [3.0, 4.0], [0.0, 1.0]], &device);
    let m = Tensor::<2>::from_data([[0.0, 1.0], [3.0, 4.0], [0.0, 0.0]], &device);
    let (pos, neg) = contrastive_loss(t, m, 10.0, 1);
    // pairs: d² = 1, 0, 1; shifted pairs (t_i, m_{i+1}): d = 5, 5, 0 → (10 − d)² = 25, 25, 100
    assert!((pos.into_scalar::<f32>() - 2.0 / 3.0).abs() < 1e-6);
    assert!((neg.into_scalar::<f32>() - 50.0).abs() < 1e-4);
}
