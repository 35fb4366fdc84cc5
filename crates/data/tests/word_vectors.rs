//! The evaluator's text input: the official GloVe files, the loader's sos/eos/unk layout, VIP
//! classes, unknown words, and our vocabulary table written and read back in that format.

use std::path::PathBuf;

use data::WordVectors;
use data::word_vectors::{MAX_TEXT_ROWS, POS_CLASSES};

fn glove_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/glove")
}

fn tokens(s: &str) -> Vec<(String, String)> {
    s.split(' ')
        .map(|t| {
            let (w, p) = t.split_once('/').unwrap();
            (w.to_string(), p.to_string())
        })
        .collect()
}

fn class_of(pos: &[f32], row: usize) -> usize {
    let r = &pos[row * POS_CLASSES..(row + 1) * POS_CLASSES];
    assert_eq!(r.iter().sum::<f32>(), 1.0);
    r.iter().position(|&x| x == 1.0).unwrap()
}

#[test]
fn the_official_files_give_the_loaders_rows() {
    let glove = WordVectors::load_glove(&glove_dir()).unwrap();
    assert_eq!((glove.len(), glove.dim()), (5, 4));
    let input = glove.encode(&tokens("a/DET person/NOUN kick/VERB"));
    assert_eq!(input.length, 5);
    assert_eq!(input.words.len(), MAX_TEXT_ROWS * 4);
    let row = |r: usize| &input.words[r * 4..(r + 1) * 4];
    // sos (row 0), "a" unknown → unk, person (row 3 of the table), kick, eos, then unk padding
    assert_eq!(row(0), &[0.0, 0.1, 0.2, 0.3]);
    assert_eq!(row(1), &[0.8, 0.9, 1.0, 1.1]);
    assert_eq!(row(2), &[1.2, 1.3, 1.4, 1.5]);
    assert_eq!(row(3), &[1.6, 1.7, 1.8, 1.9]);
    assert_eq!(row(4), &[0.4, 0.5, 0.6, 0.7]);
    assert_eq!(row(21), &[0.8, 0.9, 1.0, 1.1]);
    // classes: sos OTHER, unknown word OTHER (not DET), person NOUN, kick Act_VIP, eos OTHER
    let classes: Vec<usize> = (0..6).map(|r| class_of(&input.pos, r)).collect();
    assert_eq!(classes, vec![14, 14, 1, 12, 14, 14]);
}

#[test]
fn long_captions_keep_twenty_tokens_between_sos_and_eos() {
    let table = WordVectors::random(["walk".to_string()], 3, 1);
    let long = vec!["walk/VERB"; 25].join(" ");
    let input = table.encode(&tokens(&long));
    assert_eq!(input.length, 22);
    assert_eq!(class_of(&input.pos, 20), 12);
    assert_eq!(class_of(&input.pos, 21), 14);
}

#[test]
fn our_table_round_trips_through_the_glove_format() {
    let words = ["kick", "person", "walk", "kick"].map(String::from);
    let table = WordVectors::random(words, 6, 9);
    assert_eq!(table.len(), 6);
    assert_eq!(
        table,
        WordVectors::random(["walk", "person", "kick"].map(String::from), 6, 9)
    );
    let dir = tempfile::tempdir().unwrap();
    table.save_glove(dir.path()).unwrap();
    let back = WordVectors::load_glove(dir.path()).unwrap();
    let caption = tokens("a/DET person/NOUN kick/VERB forward/ADV");
    assert_eq!(back.encode(&caption), table.encode(&caption));
}

#[test]
fn broken_files_are_errors_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let e = WordVectors::load_glove(dir.path()).unwrap_err().to_string();
    assert!(e.contains("our_vab_data.npy"), "{e}");
    for f in ["our_vab_data.npy", "our_vab_words.pkl"] {
        std::fs::copy(glove_dir().join(f), dir.path().join(f)).unwrap();
    }
    std::fs::write(dir.path().join("our_vab_idx.pkl"), b"garbage").unwrap();
    let e = WordVectors::load_glove(dir.path()).unwrap_err().to_string();
    assert!(e.contains("our_vab_idx.pkl"), "{e}");
}
