//! The T2M evaluator's text input (humanml3d spec §3): GloVe word vectors and 15-class
//! part-of-speech one-hots of a caption's `word/POS` tokens, as the official loader builds
//! them: `sos`, at most 20 tokens, `eos`, then `unk` padding to 22 rows; a word outside the
//! vocabulary becomes `unk` with class OTHER, and a word of a VIP list takes that list's class.
//!
//! The vocabulary is either the official GloVe files (`our_vab_data.npy`, `our_vab_words.pkl`,
//! `our_vab_idx.pkl`) or a table built from a dataset's own words (seeded random vectors, for
//! the embedded data, where no GloVe ships), which can be written in the same format.

use std::collections::{BTreeSet, HashMap};
use std::path::Path;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::{DataError, Result, io_error};

/// Rows of a caption's input: `sos`, 20 tokens, `eos`.
pub const MAX_TEXT_ROWS: usize = 22;
/// Tokens kept of a caption.
pub const MAX_TOKENS: usize = 20;
/// Part-of-speech classes.
pub const POS_CLASSES: usize = 15;
/// File prefix of the official vocabulary.
pub const GLOVE_PREFIX: &str = "our_vab";

/// The class of a spaCy tag (VERB 0, NOUN 1, DET 2, ADP 3, NUM 4, AUX 5, PRON 6, ADJ 7, ADV 8);
/// OTHER (14) for any other tag.
fn tag_class(tag: &str) -> usize {
    const TAGS: [&str; 9] = [
        "VERB", "NOUN", "DET", "ADP", "NUM", "AUX", "PRON", "ADJ", "ADV",
    ];
    TAGS.iter().position(|t| *t == tag).unwrap_or(OTHER)
}

/// The OTHER class.
const OTHER: usize = 14;

/// The VIP lists of the official vectoriser and their classes (Loc 9, Body 10, Obj 11, Act 12,
/// Desc 13), checked in this order.
const VIP: [(usize, &[&str]); 5] = [
    (
        9,
        &[
            "left",
            "right",
            "clockwise",
            "counterclockwise",
            "anticlockwise",
            "forward",
            "back",
            "backward",
            "up",
            "down",
            "straight",
            "curve",
        ],
    ),
    (
        10,
        &[
            "arm", "chin", "foot", "feet", "face", "hand", "mouth", "leg", "waist", "eye", "knee",
            "shoulder", "thigh",
        ],
    ),
    (
        11,
        &[
            "stair",
            "dumbbell",
            "chair",
            "window",
            "floor",
            "car",
            "ball",
            "handrail",
            "baseball",
            "basketball",
        ],
    ),
    (
        12,
        &[
            "walk", "run", "swing", "pick", "bring", "kick", "put", "squat", "throw", "hop",
            "dance", "jump", "turn", "stumble", "stop", "sit", "lift", "lower", "raise", "wash",
            "stand", "kneel", "stroll", "rub", "bend", "balance", "flap", "jog", "shuffle", "lean",
            "rotate", "spin", "spread", "climb",
        ],
    ),
    (
        13,
        &[
            "slowly",
            "carefully",
            "fast",
            "careful",
            "slow",
            "quickly",
            "happy",
            "angry",
            "sad",
            "happily",
            "angrily",
            "sadly",
        ],
    ),
];

/// The evaluator input of one caption.
#[derive(Debug, Clone, PartialEq)]
pub struct TextInput {
    /// Word vectors, `[22][dim]` flattened row-major.
    pub words: Vec<f32>,
    /// Part-of-speech one-hots, `[22][15]` flattened row-major.
    pub pos: Vec<f32>,
    /// Valid rows (`sos` and `eos` included).
    pub length: usize,
}

/// A word-vector table.
#[derive(Debug, Clone, PartialEq)]
pub struct WordVectors {
    index: HashMap<String, usize>,
    /// Vectors, `[words][dim]` flattened row-major.
    vectors: Vec<f32>,
    dim: usize,
}

impl WordVectors {
    /// Width of the vectors.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Words in the table.
    pub fn len(&self) -> usize {
        self.index.len()
    }

    /// Whether the table is empty.
    pub fn is_empty(&self) -> bool {
        self.index.is_empty()
    }

    fn vector(&self, word: &str) -> Option<&[f32]> {
        self.index
            .get(word)
            .map(|&i| &self.vectors[i * self.dim..(i + 1) * self.dim])
    }

    /// A table of `sos`, `eos`, `unk` and `words` (sorted, each once), each a vector of `dim`
    /// uniform values of variance `1/dim` (unit expected norm) drawn from `seed` in that order.
    pub fn random(words: impl IntoIterator<Item = String>, dim: usize, seed: u64) -> Self {
        let mut ordered = vec!["sos".to_string(), "eos".into(), "unk".into()];
        let rest: BTreeSet<String> = words.into_iter().collect();
        ordered.extend(
            rest.into_iter()
                .filter(|w| !["sos", "eos", "unk"].contains(&w.as_str())),
        );
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let a = (3.0 / dim.max(1) as f32).sqrt();
        let vectors = (0..ordered.len() * dim)
            .map(|_| rng.random_range(-a..a))
            .collect();
        let index = ordered
            .into_iter()
            .enumerate()
            .map(|(i, w)| (w, i))
            .collect();
        Self {
            index,
            vectors,
            dim,
        }
    }

    /// The official GloVe files `our_vab_{data.npy, words.pkl, idx.pkl}` in `dir`.
    pub fn load_glove(dir: &Path) -> Result<Self> {
        let data = dir.join(format!("{GLOVE_PREFIX}_data.npy"));
        let words = dir.join(format!("{GLOVE_PREFIX}_words.pkl"));
        let idx = dir.join(format!("{GLOVE_PREFIX}_idx.pkl"));
        let array = motion::io::read_npy_f32(&data)?;
        let [rows, dim] = array.shape[..] else {
            return Err(invalid(
                &data,
                format!(
                    "a (words, dim) matrix expected, got shape {:?}",
                    array.shape
                ),
            ));
        };
        let vectors = array.data;
        let read_pickle = |path: &Path| -> Result<serde_pickle::Value> {
            let bytes = std::fs::read(path).map_err(io_error(path))?;
            serde_pickle::value_from_slice(&bytes, serde_pickle::DeOptions::new()).map_err(|e| {
                DataError::Invalid {
                    what: path.display().to_string(),
                    message: format!("not a readable pickle: {e}"),
                }
            })
        };
        let listed = pickle_words(&read_pickle(&words)?, &words)?;
        let index = pickle_index(&read_pickle(&idx)?, &idx)?;
        let mut table = HashMap::new();
        for w in listed {
            let Some(&i) = index.get(&w) else {
                return Err(invalid(
                    &idx,
                    format!("word {w:?} of the word list has no index"),
                ));
            };
            if i >= rows {
                return Err(invalid(
                    &idx,
                    format!(
                        "word {w:?} has index {i}, beyond the {rows} rows of {}",
                        data.display()
                    ),
                ));
            }
            table.insert(w, i);
        }
        for needed in ["sos", "eos", "unk"] {
            if !table.contains_key(needed) {
                return Err(invalid(&words, format!("the vocabulary lacks {needed:?}")));
            }
        }
        Ok(Self {
            index: table,
            vectors,
            dim,
        })
    }

    /// Writes the table as `our_vab_{data.npy, words.pkl, idx.pkl}` into `dir` (each file atomically), readable by [`Self::load_glove`] and by the official loader.
    pub fn save_glove(&self, dir: &Path) -> Result<()> {
        std::fs::create_dir_all(dir).map_err(io_error(dir))?;
        let mut by_row: Vec<(&String, &usize)> = self.index.iter().collect();
        by_row.sort_by_key(|(_, i)| **i);
        let words: Vec<&String> = by_row.iter().map(|(w, _)| *w).collect();
        let idx: HashMap<&String, usize> = by_row.iter().map(|(w, i)| (*w, **i)).collect();
        let rows = self.vectors.len() / self.dim.max(1);
        motion::io::write_npy(
            &dir.join(format!("{GLOVE_PREFIX}_data.npy")),
            &[rows, self.dim],
            &self.vectors,
        )?;
        for (name, bytes) in [
            ("words", serde_pickle::to_vec(&words, Default::default())),
            ("idx", serde_pickle::to_vec(&idx, Default::default())),
        ] {
            let path = dir.join(format!("{GLOVE_PREFIX}_{name}.pkl"));
            let bytes = bytes.map_err(|e| invalid(&path, format!("cannot pickle: {e}")))?;
            motion::io::write_atomic(&path, &bytes)?;
        }
        Ok(())
    }

    /// The word vector and class of one `word/POS` token.
    fn token(&self, word: &str, tag: &str) -> (&[f32], usize) {
        match self.vector(word) {
            Some(v) => {
                let vip = VIP.iter().find(|(_, list)| list.contains(&word));
                (v, vip.map_or_else(|| tag_class(tag), |(c, _)| *c))
            }
            None => (self.vector("unk").expect("unk is in every table"), OTHER),
        }
    }

    /// The evaluator input of `tokens` (`(word, POS)` pairs), as the official loader builds it.
    pub fn encode(&self, tokens: &[(String, String)]) -> TextInput {
        let kept = &tokens[..tokens.len().min(MAX_TOKENS)];
        let mut rows: Vec<(&str, &str)> = vec![("sos", "OTHER")];
        rows.extend(kept.iter().map(|(w, p)| (w.as_str(), p.as_str())));
        rows.push(("eos", "OTHER"));
        let length = rows.len();
        rows.resize(MAX_TEXT_ROWS, ("unk", "OTHER"));
        let mut words = Vec::with_capacity(MAX_TEXT_ROWS * self.dim);
        let mut pos = vec![0.0; MAX_TEXT_ROWS * POS_CLASSES];
        for (r, (w, tag)) in rows.into_iter().enumerate() {
            let (v, class) = self.token(w, tag);
            words.extend_from_slice(v);
            pos[r * POS_CLASSES + class] = 1.0;
        }
        TextInput { words, pos, length }
    }
}

fn invalid(path: &Path, message: String) -> DataError {
    DataError::Invalid {
        what: path.display().to_string(),
        message,
    }
}

/// The strings of a pickled list.
fn pickle_words(value: &serde_pickle::Value, path: &Path) -> Result<Vec<String>> {
    use serde_pickle::Value;
    let Value::List(items) = value else {
        return Err(invalid(path, "a pickled list of words expected".into()));
    };
    items
        .iter()
        .map(|v| match v {
            Value::String(s) => Ok(s.clone()),
            other => Err(invalid(
                path,
                format!("a word (string) expected, got {other:?}"),
            )),
        })
        .collect()
}

/// The `word → row` entries of a pickled dict.
fn pickle_index(value: &serde_pickle::Value, path: &Path) -> Result<HashMap<String, usize>> {
    use serde_pickle::{HashableValue, Value};
    let Value::Dict(map) = value else {
        return Err(invalid(
            path,
            "a pickled dict of word → index expected".into(),
        ));
    };
    map.iter()
        .map(|(k, v)| match (k, v) {
            (HashableValue::String(w), Value::I64(i)) if *i >= 0 => Ok((w.clone(), *i as usize)),
            _ => Err(invalid(
                path,
                format!("a word → non-negative index entry expected, got {k:?}: {v:?}"),
            )),
        })
        .collect()
}
