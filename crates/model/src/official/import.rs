//! Filling our modules from an official checkpoint by the key table ([`super::keys`]), strictly:
//! each of our tensors is filled or on the keep list, each official tensor is read or on the drop
//! list, and every shape must match; anything else is an error naming the key.

use std::collections::BTreeSet;

use burn::module::Module;
use burn::store::ModuleSnapshot;
use burn::store::burn_pack::{Bytes, DType, Tensor as PackTensor};

use super::checkpoint::{Checkpoint, OfficialTensor};
use super::keys::{self, Source, Transform};
use crate::error::{ModelError, Result};

/// What filling one module did.
#[derive(Debug, Clone, PartialEq)]
pub struct ModuleReport {
    /// The module's name in the report.
    pub name: String,
    /// Tensors filled from the checkpoint: our path and the official key, in module order.
    pub mapped: Vec<(String, String)>,
    /// Our tensors that kept their values, with the reason.
    pub kept: Vec<(String, &'static str)>,
    /// Parameters in the module.
    pub parameters: usize,
}

/// An official tensor that nothing reads.
#[derive(Debug, Clone, PartialEq)]
pub struct Dropped {
    /// Its key.
    pub key: String,
    /// Its shape.
    pub shape: Vec<usize>,
    /// Why it is dropped.
    pub reason: &'static str,
}

/// How an official tensor's values become ours: `(shape, values)`, or an error naming what
/// the tensor's shape should have been.
fn transformed(
    t: &OfficialTensor,
    transform: Transform,
) -> std::result::Result<(Vec<usize>, Vec<f32>), String> {
    let s = &t.shape;
    match (transform, s.as_slice()) {
        (Transform::Copy, _) => Ok((s.clone(), t.values.clone())),
        (Transform::Transpose, &[o, i]) => Ok((vec![i, o], transpose(&t.values, o, i))),
        (Transform::Positions, &[m, 1, d]) => Ok((vec![m, d], t.values.clone())),
        (Transform::Packed(p), &[n3, i]) if n3 % 3 == 0 => {
            let n = n3 / 3;
            let rows = &t.values[p * n * i..(p + 1) * n * i];
            Ok((vec![i, n], transpose(rows, n, i)))
        }
        (Transform::Packed(p), &[n3]) if n3 % 3 == 0 => {
            let n = n3 / 3;
            Ok((vec![n], t.values[p * n..(p + 1) * n].to_vec()))
        }
        (Transform::Transpose, _) => Err("a matrix [out, in]".into()),
        (Transform::Positions, _) => Err("positions [max, 1, d]".into()),
        (Transform::Packed(_), _) => Err("a packed in_proj [3·d, d] or [3·d]".into()),
    }
}

/// `[rows, cols]` row-major as `[cols, rows]`.
fn transpose(v: &[f32], rows: usize, cols: usize) -> Vec<f32> {
    let mut out = vec![0.0; v.len()];
    for r in 0..rows {
        for c in 0..cols {
            out[c * rows + r] = v[r * cols + c];
        }
    }
    out
}

/// Fills modules from one checkpoint and remembers which of its tensors were read.
pub struct Importer<'a> {
    checkpoint: &'a Checkpoint,
    used: BTreeSet<String>,
}

impl<'a> Importer<'a> {
    /// An importer reading `checkpoint`.
    pub fn new(checkpoint: &'a Checkpoint) -> Self {
        Self {
            checkpoint,
            used: BTreeSet::new(),
        }
    }

    /// `module` (called `name` in messages) with every tensor filled from the checkpoint by
    /// `source` (our tensor path → official key), except those `keep` names with a reason
    /// (the keep list is asked first). A tensor with neither, an official key that is absent,
    /// and a shape that differs are errors naming our path, the key, its shape and the
    /// expected one.
    pub fn fill<M: Module + ModuleSnapshot>(
        &mut self,
        mut module: M,
        name: &str,
        source: impl Fn(&str) -> Option<Source>,
        keep: impl Fn(&str) -> Option<&'static str>,
    ) -> Result<(M, ModuleReport)> {
        let err = |m: String| {
            ModelError::Weights(format!("{}: {name}: {m}", self.checkpoint.path.display()))
        };
        let mut report = ModuleReport {
            name: name.to_string(),
            mapped: Vec::new(),
            kept: Vec::new(),
            parameters: 0,
        };
        let mut tensors = Vec::new();
        for ours in module.collect(None, None, true) {
            let expected: Vec<usize> = ours.shape.iter().copied().collect();
            report.parameters += expected.iter().product::<usize>();
            if let Some(why) = keep(&ours.name) {
                report.kept.push((ours.name.clone(), why));
                continue;
            }
            let src = source(&ours.name).ok_or_else(|| {
                err(format!(
                    "our tensor `{}` {expected:?} has no official key and is not on the keep list",
                    ours.name
                ))
            })?;
            let (shape, values) = self.read(&src, &ours.name, &expected).map_err(err)?;
            report.mapped.push((ours.name.clone(), src.key.clone()));
            self.used.insert(src.key);
            let bytes = Bytes::from_elems(values);
            tensors.push(PackTensor::new(ours.name, DType::F32, shape, None, bytes));
        }
        let applied = module.apply(tensors, None, None, true);
        if !applied.errors.is_empty() || applied.applied.len() != report.mapped.len() {
            return Err(err(format!(
                "applying the tensors failed: {:?} (unused {:?})",
                applied.errors, applied.unused
            )));
        }
        Ok((module, report))
    }

    /// The values of `src` laid out as our tensor `ours` of shape `expected`; the message
    /// names the key, its shape and what was expected.
    fn read(
        &self,
        src: &Source,
        ours: &str,
        expected: &[usize],
    ) -> std::result::Result<(Vec<usize>, Vec<f32>), String> {
        let t = self.checkpoint.tensors.get(&src.key).ok_or_else(|| {
            format!(
                "missing `{}` (expected for our `{ours}`, shape {expected:?})",
                src.key
            )
        })?;
        let (shape, values) = transformed(t, src.transform)
            .map_err(|want| format!("`{}` has shape {:?}; expected {want}", src.key, t.shape))?;
        if shape != expected {
            return Err(format!(
                "`{}` has shape {:?}, which gives {shape:?}; our `{ours}` needs {expected:?}",
                src.key, t.shape
            ));
        }
        Ok((shape, values))
    }

    /// The official tensors nothing read, each on the drop list; one that is not is an error
    /// naming it and its shape.
    pub fn finish(self) -> Result<Vec<Dropped>> {
        let mut dropped = Vec::new();
        for (key, t) in &self.checkpoint.tensors {
            if self.used.contains(key) {
                continue;
            }
            match keys::dropped(key) {
                Some(reason) => dropped.push(Dropped {
                    key: key.clone(),
                    shape: t.shape.clone(),
                    reason,
                }),
                None => {
                    return Err(ModelError::Weights(format!(
                        "{}: official tensor `{key}` {:?} is read by none of our modules and is not on the drop list",
                        self.checkpoint.path.display(),
                        t.shape
                    )));
                }
            }
        }
        Ok(dropped)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn packed_rows_and_transposes_land_where_burn_reads_them() {
        // in_proj [3·2, 3]: rows q0 q1 k0 k1 v0 v1
        let packed = OfficialTensor {
            shape: vec![6, 3],
            values: (0..18).map(|v| v as f32).collect(),
        };
        let (shape, key) = transformed(&packed, Transform::Packed(1)).unwrap();
        assert_eq!(shape, [3, 2]);
        // rows 2, 3 ([6 7 8], [9 10 11]) transposed
        assert_eq!(key, [6.0, 9.0, 7.0, 10.0, 8.0, 11.0]);
        let bias = OfficialTensor {
            shape: vec![6],
            values: (0..6).map(|v| v as f32).collect(),
        };
        assert_eq!(
            transformed(&bias, Transform::Packed(2)).unwrap().1,
            [4.0, 5.0]
        );
        let pe = OfficialTensor {
            shape: vec![4, 1, 2],
            values: vec![0.0; 8],
        };
        assert_eq!(transformed(&pe, Transform::Positions).unwrap().0, [4, 2]);
        assert!(transformed(&bias, Transform::Transpose).is_err());
    }
}
