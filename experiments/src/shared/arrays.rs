//! `.npy` inputs of `s2a metrics`: float arrays (float32 or float64) that must be finite and
//! of a given shape, index arrays (int32 or int64) and masks (bool or numeric). Every error
//! names the file and what was expected.

use std::path::Path;

use anyhow::{Context, Result, bail};
use npyz::{DType, NpyFile, TypeChar};

/// A C-order array read from a file.
#[derive(Debug, Clone, PartialEq)]
pub struct Array<T> {
    /// Its shape.
    pub shape: Vec<usize>,
    /// Its elements, last axis fastest.
    pub data: Vec<T>,
}

/// One axis of an expected shape: a fixed size or any size.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Axis {
    /// Any size (named for the message, e.g. "N").
    Any(&'static str),
    /// This size.
    Is(usize),
}

/// An expected shape as text, e.g. `(B, T, 263)`.
pub fn describe(axes: &[Axis]) -> String {
    let names: Vec<String> = axes
        .iter()
        .map(|a| match a {
            Axis::Any(n) => n.to_string(),
            Axis::Is(k) => k.to_string(),
        })
        .collect();
    format!("({})", names.join(", "))
}

impl<T> Array<T> {
    /// Checks the shape against `axes` (one alternative of several: see [`Self::expect_any`]).
    pub fn expect(&self, path: &Path, axes: &[Axis]) -> Result<()> {
        self.expect_any(path, &[axes])
    }

    /// Checks that the shape matches one of `shapes`, each axis non-empty.
    pub fn expect_any(&self, path: &Path, shapes: &[&[Axis]]) -> Result<()> {
        let fits = |axes: &[Axis]| {
            axes.len() == self.shape.len()
                && axes.iter().zip(&self.shape).all(|(a, &d)| match a {
                    Axis::Any(_) => d > 0,
                    Axis::Is(k) => d == *k,
                })
        };
        if !shapes.iter().any(|s| fits(s)) {
            let wanted: Vec<String> = shapes.iter().map(|s| describe(s)).collect();
            bail!(
                "{}: shape {:?}, expected {}",
                path.display(),
                self.shape,
                wanted.join(" or ")
            );
        }
        Ok(())
    }
}

/// A float array (float32 or float64), every element finite.
pub fn read_floats(path: &Path) -> Result<Array<f32>> {
    let a = motion::io::read_npy_f32(path)?;
    if let Some(i) = a.data.iter().position(|v| !v.is_finite()) {
        bail!(
            "{}: element {i} is {}; finite values expected",
            path.display(),
            a.data[i]
        );
    }
    Ok(Array {
        shape: a.shape,
        data: a.data,
    })
}

fn open(path: &Path) -> Result<(Vec<u8>, Vec<usize>, DType)> {
    let bytes = std::fs::read(path).with_context(|| format!("{}: cannot read", path.display()))?;
    let file =
        NpyFile::new(&bytes[..]).with_context(|| format!("{}: not a .npy file", path.display()))?;
    let shape = file.shape().iter().map(|&d| d as usize).collect();
    let dtype = file.dtype();
    Ok((bytes, shape, dtype))
}

/// The elements of `path` (its bytes and dtype already read) as i64, from int32 or int64.
fn read_ints(path: &Path, bytes: &[u8], dtype: &DType) -> Result<Vec<i64>> {
    let file = NpyFile::new(bytes)?;
    let err = |e: std::io::Error| anyhow::anyhow!("{}: {e}", path.display());
    match dtype {
        DType::Plain(t) if t.type_char() == TypeChar::Int && t.size_field() == 8 => {
            file.into_vec::<i64>().map_err(err)
        }
        DType::Plain(t) if t.type_char() == TypeChar::Int && t.size_field() == 4 => file
            .into_vec::<i32>()
            .map(|v| v.into_iter().map(i64::from).collect())
            .map_err(err),
        other => bail!(
            "{}: dtype {}, expected int32 or int64",
            path.display(),
            other.descr()
        ),
    }
}

/// Index pairs `(n, 2)` (int32 or int64), each index below `bound`.
pub fn read_pairs(path: &Path, bound: usize) -> Result<Vec<(usize, usize)>> {
    let (bytes, shape, dtype) = open(path)?;
    let data = read_ints(path, &bytes, &dtype)?;
    let a = Array { shape, data };
    a.expect(path, &[Axis::Any("n"), Axis::Is(2)])?;
    if let Some(&bad) = a.data.iter().find(|&&i| i < 0 || i as usize >= bound) {
        bail!("{}: index {bad} outside 0..{bound}", path.display());
    }
    Ok(a.data
        .chunks(2)
        .map(|p| (p[0] as usize, p[1] as usize))
        .collect())
}

/// Lengths `(N,)` (int32 or int64), each ≥ 1.
pub fn read_lengths(path: &Path) -> Result<Vec<usize>> {
    let (bytes, shape, dtype) = open(path)?;
    let data = read_ints(path, &bytes, &dtype)?;
    let a = Array { shape, data };
    a.expect(path, &[Axis::Any("N")])?;
    if let Some(&bad) = a.data.iter().find(|&&n| n < 1) {
        bail!("{}: length {bad}; lengths ≥ 1 expected", path.display());
    }
    Ok(a.data.into_iter().map(|n| n as usize).collect())
}

/// A mask (bool, or any int or float type: nonzero is true).
pub fn read_mask(path: &Path) -> Result<Array<bool>> {
    let (bytes, shape, dtype) = open(path)?;
    let data = match &dtype {
        DType::Plain(t) if t.type_char() == TypeChar::Bool => NpyFile::new(&bytes[..])?
            .into_vec::<bool>()
            .with_context(|| format!("{}: unreadable bool data", path.display()))?,
        DType::Plain(t) if t.type_char() == TypeChar::Float => read_floats(path)?
            .data
            .into_iter()
            .map(|v| v != 0.0)
            .collect(),
        _ => read_ints(path, &bytes, &dtype)
            .with_context(|| format!("{}: a bool, int or float mask expected", path.display()))?
            .into_iter()
            .map(|v| v != 0)
            .collect(),
    };
    Ok(Array { shape, data })
}
