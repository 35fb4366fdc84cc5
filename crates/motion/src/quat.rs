//! Quaternion and 6D-rotation maths in HumanML3D's conventions (`common/quaternion.py`).
//!
//! Quaternions are `[w, x, y, z]` (Hamilton product), vectors are `[x, y, z]`, rotation
//! matrices are row-major `[[f32; 3]; 3]`. Everything is `f32`, as the official wrappers
//! run in torch float32.

/// A 3-vector `[x, y, z]`.
pub type Vec3 = [f32; 3];
/// A quaternion `[w, x, y, z]`.
pub type Quat = [f32; 4];
/// A row-major 3×3 rotation matrix.
pub type Mat3 = [[f32; 3]; 3];
/// A continuous 6D rotation: the first two columns of the rotation matrix, `(R00,R10,R20, R01,R11,R21)`.
pub type Cont6d = [f32; 6];

/// The identity rotation `(1, 0, 0, 0)`.
pub const IDENTITY: Quat = [1.0, 0.0, 0.0, 0.0];

/// `a + b`.
#[inline]
pub fn add(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// `a − b`.
#[inline]
pub fn sub(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// `s · a`.
#[inline]
pub fn scale(a: Vec3, s: f32) -> Vec3 {
    [a[0] * s, a[1] * s, a[2] * s]
}

/// Dot product.
#[inline]
pub fn dot(a: Vec3, b: Vec3) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Cross product `a × b`.
#[inline]
pub fn cross(a: Vec3, b: Vec3) -> Vec3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// Euclidean norm.
#[inline]
pub fn norm(a: Vec3) -> f32 {
    dot(a, a).sqrt()
}

/// `a / |a|` (NaN for the zero vector, as in the reference).
#[inline]
pub fn normalize(a: Vec3) -> Vec3 {
    scale(a, 1.0 / norm(a))
}

/// Hamilton product `q ⊗ r`.
#[inline]
pub fn qmul(q: Quat, r: Quat) -> Quat {
    [
        q[0] * r[0] - q[1] * r[1] - q[2] * r[2] - q[3] * r[3],
        q[0] * r[1] + q[1] * r[0] + q[2] * r[3] - q[3] * r[2],
        q[0] * r[2] - q[1] * r[3] + q[2] * r[0] + q[3] * r[1],
        q[0] * r[3] + q[1] * r[2] - q[2] * r[1] + q[3] * r[0],
    ]
}

/// Rotates `v` by the unit quaternion `q` (`q v q*`): `v + 2 (w (u × v) + u × (u × v))`.
#[inline]
pub fn qrot(q: Quat, v: Vec3) -> Vec3 {
    let u = [q[1], q[2], q[3]];
    let uv = cross(u, v);
    let uuv = cross(u, uv);
    [
        v[0] + 2.0 * (q[0] * uv[0] + uuv[0]),
        v[1] + 2.0 * (q[0] * uv[1] + uuv[1]),
        v[2] + 2.0 * (q[0] * uv[2] + uuv[2]),
    ]
}

/// The conjugate `(w, −x, −y, −z)`; the inverse of a unit quaternion (no normalisation).
#[inline]
pub fn qinv(q: Quat) -> Quat {
    [q[0], -q[1], -q[2], -q[3]]
}

/// `q / |q|`.
#[inline]
pub fn qnormalize(q: Quat) -> Quat {
    let inv = 1.0 / (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    [q[0] * inv, q[1] * inv, q[2] * inv, q[3] * inv]
}

/// Shortest-arc rotation taking the **unit** vector `a` to the unit vector `b`:
/// `normalize([1 + a·b, a × b])`, i.e. HumanML3D's `normalize([|a||b| + a·b, a × b])` with
/// `|a| = |b| = 1` (every caller passes unit vectors; this saves a square root per bone).
/// Its `w` is never negative; NaN for anti-parallel input.
#[inline]
pub fn qbetween(a: Vec3, b: Vec3) -> Quat {
    let v = cross(a, b);
    qnormalize([1.0 + dot(a, b), v[0], v[1], v[2]])
}

/// [`qbetween`] from the unit vector `u` to the direction of any non-zero `v`, without first
/// normalising `v`: `[|v| + u·v, u × v]` has squared norm `2|v|(|v| + u·v)`, so one square
/// root normalises it (the same quaternion as `qbetween(u, v/|v|)` in exact arithmetic).
#[inline]
pub fn qbetween_dir(u: Vec3, v: Vec3) -> Quat {
    let len = norm(v);
    let w = len + dot(u, v);
    let c = cross(u, v);
    let inv = 1.0 / (2.0 * len * w).sqrt();
    [w * inv, c[0] * inv, c[1] * inv, c[2] * inv]
}

/// Rotation about +Y by `angle` radians: `(cos θ/2, 0, sin θ/2, 0)`.
#[inline]
pub fn yaw(angle: f32) -> Quat {
    let h = 0.5 * angle;
    [h.cos(), 0.0, h.sin(), 0.0]
}

/// Rotation matrix of a quaternion, with `s = 2/|q|²` so non-unit input is tolerated.
pub fn quat_to_matrix(q: Quat) -> Mat3 {
    let [r, i, j, k] = q;
    let two_s = 2.0 / (r * r + i * i + j * j + k * k);
    [
        [
            1.0 - two_s * (j * j + k * k),
            two_s * (i * j - k * r),
            two_s * (i * k + j * r),
        ],
        [
            two_s * (i * j + k * r),
            1.0 - two_s * (i * i + k * k),
            two_s * (j * k - i * r),
        ],
        [
            two_s * (i * k - j * r),
            two_s * (j * k + i * r),
            1.0 - two_s * (i * i + j * j),
        ],
    ]
}

/// The 6D representation of a rotation matrix: its first two columns.
#[inline]
pub fn matrix_to_cont6d(m: &Mat3) -> Cont6d {
    [m[0][0], m[1][0], m[2][0], m[0][1], m[1][1], m[2][1]]
}

/// The 6D representation of a quaternion: the first two columns of [`quat_to_matrix`].
#[inline]
pub fn quat_to_cont6d(q: Quat) -> Cont6d {
    let [r, i, j, k] = q;
    let two_s = 2.0 / (r * r + i * i + j * j + k * k);
    [
        1.0 - two_s * (j * j + k * k),
        two_s * (i * j + k * r),
        two_s * (i * k - j * r),
        two_s * (i * j - k * r),
        1.0 - two_s * (i * i + k * k),
        two_s * (j * k + i * r),
    ]
}

/// [`qrot`] for a pure yaw quaternion `(w, 0, y, 0)` (as the root facing always is): the same
/// arithmetic without the terms that multiply exact zeros.
#[inline]
pub fn qrot_yaw(q: Quat, v: Vec3) -> Vec3 {
    let (w, s) = (q[0], q[2]);
    [
        v[0] + 2.0 * (w * (s * v[2]) + -(s * (s * v[0]))),
        v[1],
        v[2] + 2.0 * (w * -(s * v[0]) + -(s * (s * v[2]))),
    ]
}

/// Rotation matrix of a 6D rotation (Gram–Schmidt): `x = a/|a|`, `z = normalize(x × b)`,
/// `y = z × x`; the columns are `[x, y, z]`.
pub fn cont6d_to_matrix(c: &Cont6d) -> Mat3 {
    let x = normalize([c[0], c[1], c[2]]);
    let z = normalize(cross(x, [c[3], c[4], c[5]]));
    let y = cross(z, x);
    [[x[0], y[0], z[0]], [x[1], y[1], z[1]], [x[2], y[2], z[2]]]
}

/// Matrix product `a · b`.
pub fn matmul(a: &Mat3, b: &Mat3) -> Mat3 {
    let mut m = [[0.0; 3]; 3];
    for (i, row) in m.iter_mut().enumerate() {
        for (j, cell) in row.iter_mut().enumerate() {
            *cell = a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j];
        }
    }
    m
}

/// Matrix–vector product `m · v`.
#[inline]
pub fn mat_vec(m: &Mat3, v: Vec3) -> Vec3 {
    [dot(m[0], v), dot(m[1], v), dot(m[2], v)]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: &[f32], b: &[f32], tol: f32) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
    }

    #[test]
    fn qrot_composes_like_qmul() {
        let q = qnormalize([0.3, 0.1, -0.7, 0.2]);
        let r = qnormalize([-0.5, 0.4, 0.2, 0.9]);
        let v = [0.3, -1.2, 2.0];
        assert!(close(&qrot(qmul(q, r), v), &qrot(q, qrot(r, v)), 1e-5));
    }

    #[test]
    fn qbetween_maps_a_onto_b() {
        let a = normalize([0.2, 0.5, -1.0]);
        let b = normalize([-0.7, 0.1, 0.3]);
        let q = qbetween(a, b);
        assert!(q[0] >= 0.0);
        assert!(close(&qrot(q, a), &b, 1e-6));
    }

    #[test]
    fn qbetween_dir_equals_qbetween_of_the_normalised_vector() {
        let u = normalize([0.2, -1.0, 0.3]);
        for v in [[0.5f32, 0.1, -2.0], [0.0, -0.4, 0.01], [3.0, 2.0, 1.0]] {
            assert!(close(&qbetween_dir(u, v), &qbetween(u, normalize(v)), 1e-6));
        }
    }

    #[test]
    fn yaw_rotation_shortcut_equals_the_general_one() {
        for a in [-2.5f32, -0.3, 0.0, 0.7, 3.0] {
            let q = yaw(a);
            let v = [0.3, -1.2, 2.0];
            assert!(close(&qrot_yaw(q, v), &qrot(q, v), 1e-6));
        }
        let q = qnormalize([0.6, 0.1, 0.5, 0.3]);
        assert!(close(
            &quat_to_cont6d(q),
            &matrix_to_cont6d(&quat_to_matrix(q)),
            1e-7
        ));
    }

    #[test]
    fn yaw_rotates_z_towards_x() {
        let v = qrot(yaw(std::f32::consts::FRAC_PI_2), [0.0, 0.0, 1.0]);
        assert!(close(&v, &[1.0, 0.0, 0.0], 1e-6));
    }

    #[test]
    fn matrix_and_cont6d_round_trip() {
        let q = qnormalize([0.6, -0.2, 0.5, 0.1]);
        let m = quat_to_matrix(q);
        let back = cont6d_to_matrix(&quat_to_cont6d(q));
        assert!(close(m.as_flattened(), back.as_flattened(), 1e-6));
        let v = [0.4, 1.0, -0.3];
        assert!(close(&mat_vec(&m, v), &qrot(q, v), 1e-6));
        let r = qnormalize([0.1, 0.9, -0.3, 0.2]);
        let prod = matmul(&m, &quat_to_matrix(r));
        assert!(close(
            prod.as_flattened(),
            quat_to_matrix(qmul(q, r)).as_flattened(),
            1e-6
        ));
    }
}
