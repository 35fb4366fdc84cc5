//! `.npy` reading and writing (NumPy format, via `npyz`) and atomic file replacement.
//!
//! Readers accept little- or big-endian `f32` and `f64` arrays in C or Fortran order and return
//! C-order `f32` data; writers emit C-order little-endian `<f4` (or `<f8`) that NumPy reads as is.

use std::io::Write;
use std::path::{Path, PathBuf};

use npyz::{DType, NpyFile, Order, TypeChar, WriterBuilder};

use crate::error::{MotionError, Result};
use crate::features::{FEATURE_DIM, FeatureRow};
use crate::skeleton::{JOINTS, Pose};

/// An n-dimensional array in C (row-major) order.
#[derive(Debug, Clone, PartialEq)]
pub struct NpyArray<T> {
    /// Extent of each axis.
    pub shape: Vec<usize>,
    /// The elements, last axis fastest.
    pub data: Vec<T>,
}

/// Writes `bytes` to `path` atomically: a temporary file in the same folder, flushed and synced,
/// then renamed over the target. Readers never see a partial file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let io_err = |source| MotionError::Io {
        path: path.to_path_buf(),
        source,
    };
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let mut tmp = tempfile_in(dir, path).map_err(io_err)?;
    let result = (|| {
        tmp.1.write_all(bytes)?;
        tmp.1.sync_all()?;
        std::fs::rename(&tmp.0, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp.0);
    }
    result.map_err(io_err)
}

/// Creates a uniquely named temporary file beside `target`.
fn tempfile_in(dir: &Path, target: &Path) -> std::io::Result<(PathBuf, std::fs::File)> {
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let name = target
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    loop {
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let tmp = dir.join(format!(".{name}.{}.{n}.tmp", std::process::id()));
        match std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp)
        {
            Ok(f) => return Ok((tmp, f)),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(e),
        }
    }
}

/// Reads a float `.npy` file (`f32` or `f64`, any byte order, C or Fortran order) as C-order `f32`.
pub fn read_npy_f32(path: &Path) -> Result<NpyArray<f32>> {
    let bytes = std::fs::read(path).map_err(|source| MotionError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_npy_f32(&bytes, path)
}

/// Parses the bytes of a float `.npy` file; `path` only names the source in errors.
pub fn parse_npy_f32(bytes: &[u8], path: &Path) -> Result<NpyArray<f32>> {
    let npy_err = |message: String| MotionError::Npy {
        path: path.to_path_buf(),
        message,
    };
    let file = NpyFile::new(bytes).map_err(|e| npy_err(e.to_string()))?;
    let shape: Vec<usize> = file.shape().iter().map(|&d| d as usize).collect();
    let order = file.order();
    let dtype = file.dtype();
    let size = match &dtype {
        DType::Plain(ts) if ts.type_char() == TypeChar::Float => ts.size_field(),
        _ => 0,
    };
    let expected_len: usize = shape.iter().product();
    let data: Vec<f32> = match size {
        4 => file.into_vec::<f32>(),
        8 => file
            .into_vec::<f64>()
            .map(|v| v.into_iter().map(|x| x as f32).collect()),
        _ => {
            return Err(MotionError::Dtype {
                path: path.to_path_buf(),
                found: dtype.descr(),
                expected: "float32 or float64",
            });
        }
    }
    .map_err(|e| match e.kind() {
        std::io::ErrorKind::UnexpectedEof => {
            npy_err(format!("truncated: header promises {expected_len} values"))
        }
        _ => npy_err(e.to_string()),
    })?;
    if data.len() != expected_len {
        return Err(npy_err(format!(
            "truncated: header promises {expected_len} values, found {}",
            data.len()
        )));
    }
    let data = if order == Order::Fortran && shape.len() > 1 {
        fortran_to_c(&data, &shape)
    } else {
        data
    };
    Ok(NpyArray { shape, data })
}

/// Reorders a column-major array into row-major order.
fn fortran_to_c<T: Copy>(data: &[T], shape: &[usize]) -> Vec<T> {
    let mut f_strides = vec![1usize; shape.len()];
    for k in 1..shape.len() {
        f_strides[k] = f_strides[k - 1] * shape[k - 1];
    }
    let mut index = vec![0usize; shape.len()];
    let mut out = Vec::with_capacity(data.len());
    for _ in 0..data.len() {
        out.push(
            data[index
                .iter()
                .zip(&f_strides)
                .map(|(i, s)| i * s)
                .sum::<usize>()],
        );
        for k in (0..shape.len()).rev() {
            index[k] += 1;
            if index[k] < shape[k] {
                break;
            }
            index[k] = 0;
        }
    }
    out
}

/// Serialises a C-order array as `.npy` bytes with the element type's default dtype
/// (`<f4` for `f32`, `<f8` for `f64`).
pub fn npy_bytes<T: npyz::AutoSerialize + Copy>(
    shape: &[usize],
    data: &[T],
) -> std::io::Result<Vec<u8>> {
    let expected: usize = shape.iter().product();
    if expected != data.len() {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            format!(
                "shape {shape:?} holds {expected} values, got {}",
                data.len()
            ),
        ));
    }
    let mut buf = Vec::with_capacity(std::mem::size_of_val(data) + 128);
    let shape: Vec<u64> = shape.iter().map(|&d| d as u64).collect();
    let mut writer = npyz::WriteOptions::new()
        .default_dtype()
        .shape(&shape)
        .writer(&mut buf)
        .begin_nd()?;
    writer.extend(data.iter().copied())?;
    writer.finish()?;
    Ok(buf)
}

/// Writes a C-order array to `path` as `.npy`, atomically.
pub fn write_npy<T: npyz::AutoSerialize + Copy>(
    path: &Path,
    shape: &[usize],
    data: &[T],
) -> Result<()> {
    let bytes = npy_bytes(shape, data).map_err(|source| MotionError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    write_atomic(path, &bytes)
}

/// Reads joint positions `(T, 22, 3)` (a `(T, J≥22, 3)` array keeps its first 22 joints, as
/// `process_file`'s callers do).
pub fn read_joints(path: &Path) -> Result<Vec<Pose>> {
    let array = read_npy_f32(path)?;
    let shape_err = || MotionError::Shape {
        path: path.to_path_buf(),
        found: array.shape.clone(),
        expected: "(T, 22, 3)",
    };
    let &[frames, joints, 3] = array.shape.as_slice() else {
        return Err(shape_err());
    };
    if joints < JOINTS {
        return Err(shape_err());
    }
    Ok((0..frames)
        .map(|t| {
            std::array::from_fn(|j| {
                let o = (t * joints + j) * 3;
                [array.data[o], array.data[o + 1], array.data[o + 2]]
            })
        })
        .collect())
}

/// Writes joint positions as a `(T, 22, 3)` float32 `.npy`, atomically.
pub fn write_joints(path: &Path, joints: &[Pose]) -> Result<()> {
    write_npy(
        path,
        &[joints.len(), JOINTS, 3],
        joints.as_flattened().as_flattened(),
    )
}

/// Reads HumanML3D features `(T, 263)`.
pub fn read_features(path: &Path) -> Result<Vec<FeatureRow>> {
    let array = read_npy_f32(path)?;
    let &[_, FEATURE_DIM] = array.shape.as_slice() else {
        return Err(MotionError::Shape {
            path: path.to_path_buf(),
            found: array.shape,
            expected: "(T, 263)",
        });
    };
    Ok(array
        .data
        .chunks_exact(FEATURE_DIM)
        .map(|row| row.try_into().expect("chunk of 263"))
        .collect())
}

/// Writes HumanML3D features as a `(T, 263)` float32 `.npy`, atomically.
pub fn write_features(path: &Path, rows: &[FeatureRow]) -> Result<()> {
    write_npy(path, &[rows.len(), FEATURE_DIM], rows.as_flattened())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_f32_and_f64() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.npy");
        let data: Vec<f32> = (0..24).map(|i| i as f32 * 0.5 - 3.0).collect();
        write_npy(&p, &[2, 3, 4], &data).unwrap();
        let back = read_npy_f32(&p).unwrap();
        assert_eq!(back.shape, vec![2, 3, 4]);
        assert_eq!(back.data, data);
        let d64: Vec<f64> = data.iter().map(|&x| x as f64).collect();
        write_npy(&p, &[6, 4], &d64).unwrap();
        assert_eq!(read_npy_f32(&p).unwrap().data, data);
        // no temporary files left behind
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn header_is_numpy_format() {
        let bytes = npy_bytes(&[2, 3], &[0f32; 6]).unwrap();
        assert_eq!(&bytes[..6], b"\x93NUMPY");
        let header = String::from_utf8_lossy(&bytes[10..]);
        assert!(header.contains("'descr': '<f4'") && header.contains("'fortran_order': False"));
        let compact: String = header.chars().filter(|c| !c.is_whitespace()).collect();
        assert!(
            compact.contains("'shape':(2,3)") || compact.contains("'shape':(2,3,)"),
            "{header}"
        );
        assert_eq!((bytes.len() - 6 * 4) % 64, 0, "header padded to 64 bytes");
    }

    #[test]
    fn fortran_order_is_reordered() {
        // A (2,3) array [[0,1,2],[3,4,5]] stored column-major is 0,3,1,4,2,5.
        assert_eq!(
            fortran_to_c(&[0, 3, 1, 4, 2, 5], &[2, 3]),
            vec![0, 1, 2, 3, 4, 5]
        );
        let header = "{'descr': '<f4', 'fortran_order': True, 'shape': (2, 3), }";
        let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
        let pad = 64 - (10 + header.len() + 1) % 64;
        let full = format!("{header}{}\n", " ".repeat(pad));
        bytes.extend((full.len() as u16).to_le_bytes());
        bytes.extend(full.as_bytes());
        for v in [0f32, 3., 1., 4., 2., 5.] {
            bytes.extend(v.to_le_bytes());
        }
        let a = parse_npy_f32(&bytes, Path::new("f.npy")).unwrap();
        assert_eq!(a.data, vec![0., 1., 2., 3., 4., 5.]);
    }

    #[test]
    fn bad_files_give_errors_naming_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("clip.npy");
        let full = npy_bytes(&[4, 22, 3], &vec![0.5f32; 4 * 66]).unwrap();
        std::fs::write(&p, &full[..full.len() - 10]).unwrap();
        let e = read_joints(&p).unwrap_err().to_string();
        assert!(e.contains("clip.npy") && e.contains("truncated"), "{e}");

        std::fs::write(&p, npy_bytes(&[4, 22, 3], &vec![1i64; 4 * 66]).unwrap()).unwrap();
        let e = read_joints(&p).unwrap_err().to_string();
        assert!(
            e.contains("clip.npy") && e.contains("<i8") && e.contains("float32"),
            "{e}"
        );

        std::fs::write(&p, npy_bytes(&[4, 21, 3], &vec![0f32; 4 * 63]).unwrap()).unwrap();
        let e = read_joints(&p).unwrap_err().to_string();
        assert!(
            e.contains("clip.npy") && e.contains("[4, 21, 3]") && e.contains("(T, 22, 3)"),
            "{e}"
        );

        std::fs::write(&p, b"not a numpy file at all").unwrap();
        let e = read_joints(&p).unwrap_err().to_string();
        assert!(
            e.contains("clip.npy") && e.contains("not a valid .npy"),
            "{e}"
        );

        let e = read_features(&dir.path().join("missing.npy"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("missing.npy"), "{e}");
    }
}
