//! `.npy` compatibility with NumPy in both directions: files written by NumPy 2.4
//! (`fixtures/make_fixtures.py`) are read back exactly, and files we write are read by NumPy
//! (when a Python with NumPy is on the PATH; skipped, saying so, otherwise).

use std::path::{Path, PathBuf};
use std::process::Command;

use motion::io::{read_joints, read_npy_f32, write_npy};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

fn expected(n: usize) -> Vec<f32> {
    (0..n).map(|i| 0.25 * i as f32 - 3.0).collect()
}

#[test]
fn reads_numpy_files_in_every_supported_layout() {
    for (name, shape) in [
        ("c_f64_2x3x4.npy", vec![2, 3, 4]),
        ("fortran_f32_3x4.npy", vec![3, 4]),
        ("bigendian_f32_5.npy", vec![5]),
        ("c_f32_4x22x3.npy", vec![4, 22, 3]),
    ] {
        let a = read_npy_f32(&fixture(name)).unwrap();
        assert_eq!(a.shape, shape, "{name}");
        assert_eq!(a.data, expected(shape.iter().product()), "{name}");
    }
    let joints = read_joints(&fixture("c_f32_4x22x3.npy")).unwrap();
    assert_eq!(
        joints[1][2],
        [0.25 * 72.0 - 3.0, 0.25 * 73.0 - 3.0, 0.25 * 74.0 - 3.0]
    );
}

#[test]
fn numpy_reads_what_we_write() {
    let python = std::env::var("PYTHON").unwrap_or_else(|_| "python3".into());
    let has_numpy = Command::new(&python)
        .args(["-c", "import numpy"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !has_numpy {
        eprintln!("SKIPPED: {python} with NumPy not found (set PYTHON to one that has it)");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let p32 = dir.path().join("a.npy");
    let p64 = dir.path().join("b.npy");
    write_npy(&p32, &[3, 22, 3], &expected(198)).unwrap();
    let d64: Vec<f64> = expected(24).iter().map(|&v| v as f64).collect();
    write_npy(&p64, &[2, 12], &d64).unwrap();
    let script = format!(
        "import numpy as np\n\
         a = np.load({:?}); b = np.load({:?})\n\
         assert a.dtype == np.float32 and a.shape == (3, 22, 3) and a.flags.c_contiguous\n\
         assert b.dtype == np.float64 and b.shape == (2, 12)\n\
         assert (a.ravel() == 0.25 * np.arange(198) - 3).all() and (b.ravel() == 0.25 * np.arange(24) - 3).all()\n\
         print('ok')",
        p32.to_str().unwrap(),
        p64.to_str().unwrap()
    );
    let out = Command::new(&python)
        .args(["-c", &script])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
