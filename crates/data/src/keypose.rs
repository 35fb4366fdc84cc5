//! The keypose table: for each (clip, caption) the frame(s) holding the pose that best shows
//! the action word. `synth` writes the ground-truth key frame of each generated action; a
//! TMR-style window search writes the same table for real data.
//!
//! CSV columns: `id, caption_index, action_word, frames, window_start, window_end`. `frames`
//! lists candidate frames separated by spaces; the window `[window_start, window_end)` is the
//! stretch the candidates were chosen from. Frames count from the start of the captioned
//! segment (the crop of a `#start#end` caption, the whole motion otherwise).

use std::collections::HashMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{DataError, Result};

/// Name of the table in a dataset root.
pub const KEYPOSE_FILE: &str = "keyposes.csv";

/// One row of the table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KeyposeRow {
    /// Clip id.
    pub id: String,
    /// Caption line index in the clip's text file, from 0.
    pub caption_index: usize,
    /// The action word (verb lemma).
    pub action_word: String,
    /// Candidate key frames, space separated, at least one.
    pub frames: String,
    /// First frame of the window the candidates come from.
    pub window_start: usize,
    /// One past its last frame.
    pub window_end: usize,
}

/// Candidate key frames of one (clip, caption).
#[derive(Debug, Clone, PartialEq)]
pub struct KeyposeEntry {
    /// Candidate frames, in table order (the first is the evaluation keypose).
    pub frames: Vec<usize>,
    /// `[start, end)` they were chosen from.
    pub window: (usize, usize),
}

/// The table, keyed by `(id, caption_index)`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct KeyposeTable {
    entries: HashMap<(String, usize), KeyposeEntry>,
}

impl KeyposeTable {
    /// Reads the rows of a table file as they are.
    pub fn read_rows(path: &Path) -> Result<Vec<KeyposeRow>> {
        let err = |message: String| DataError::Table {
            file: path.to_path_buf(),
            message,
        };
        let mut reader = csv::Reader::from_path(path).map_err(|e| err(e.to_string()))?;
        reader
            .deserialize::<KeyposeRow>()
            .enumerate()
            .map(|(i, row)| row.map_err(|e| err(format!("row {}: {e}", i + 1))))
            .collect()
    }

    /// The table of dataset `root` (`root/keyposes.csv`), or an empty one where the root has
    /// none (real HumanML3D before keyposes are selected).
    pub fn of_root(root: &Path) -> Result<Self> {
        let path = root.join(KEYPOSE_FILE);
        if path.is_file() {
            Self::read(&path)
        } else {
            Ok(Self::default())
        }
    }

    /// Reads a table; a malformed row is an error naming the file, the row and the field.
    pub fn read(path: &Path) -> Result<Self> {
        let err = |message: String| DataError::Table {
            file: path.to_path_buf(),
            message,
        };
        let mut entries = HashMap::new();
        for (i, row) in Self::read_rows(path)?.into_iter().enumerate() {
            let frames = row
                .frames
                .split_whitespace()
                .map(|f| {
                    f.parse::<usize>().map_err(|_| {
                        err(format!("row {}: frames: {f:?} is not a frame index", i + 1))
                    })
                })
                .collect::<Result<Vec<_>>>()?;
            if frames.is_empty() {
                return Err(err(format!(
                    "row {}: frames: expected at least one frame",
                    i + 1
                )));
            }
            if row.window_start >= row.window_end {
                return Err(err(format!(
                    "row {}: window [{}, {}) is empty",
                    i + 1,
                    row.window_start,
                    row.window_end
                )));
            }
            entries.insert(
                (row.id, row.caption_index),
                KeyposeEntry {
                    frames,
                    window: (row.window_start, row.window_end),
                },
            );
        }
        Ok(Self { entries })
    }

    /// Writes rows as CSV, atomically.
    pub fn write(path: &Path, rows: &[KeyposeRow]) -> Result<()> {
        let mut w = csv::Writer::from_writer(Vec::new());
        let err = |message: String| DataError::Table {
            file: path.to_path_buf(),
            message,
        };
        for r in rows {
            w.serialize(r).map_err(|e| err(e.to_string()))?;
        }
        let bytes = w.into_inner().map_err(|e| err(e.to_string()))?;
        motion::io::write_atomic(path, &bytes)?;
        Ok(())
    }

    /// The entry of caption `caption_index` of clip `id`.
    pub fn get(&self, id: &str, caption_index: usize) -> Option<&KeyposeEntry> {
        self.entries.get(&(id.to_string(), caption_index))
    }

    /// Number of entries.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether the table is empty.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_errors() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(KEYPOSE_FILE);
        let rows = vec![KeyposeRow {
            id: "000001".into(),
            caption_index: 2,
            action_word: "kick".into(),
            frames: "31 32".into(),
            window_start: 20,
            window_end: 45,
        }];
        KeyposeTable::write(&path, &rows).unwrap();
        let t = KeyposeTable::read(&path).unwrap();
        assert_eq!(t.len(), 1);
        assert_eq!(
            t.get("000001", 2),
            Some(&KeyposeEntry {
                frames: vec![31, 32],
                window: (20, 45)
            })
        );
        assert!(t.get("000001", 0).is_none());
        std::fs::write(
            &path,
            "id,caption_index,action_word,frames,window_start,window_end\n1,0,kick,x,0,4\n",
        )
        .unwrap();
        let e = KeyposeTable::read(&path).unwrap_err().to_string();
        assert!(
            e.contains("keyposes.csv") && e.contains("row 1") && e.contains("frames"),
            "{e}"
        );
    }
}
