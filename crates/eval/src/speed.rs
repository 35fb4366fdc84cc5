//! How much a motion moves: the root-relative joint speed, the measure behind "the samples
//! move too little" (issue 16), and apart from it how fast the root travels
//! ([`root_speed`]).
//!
//! For a clip `[T][22][3]` at `fps`: the mean over steps `t` in `0..T−1` and joints `j` in
//! `1..22` of `fps · |(p_j − p_0)(t+1) − (p_j − p_0)(t)|`, in m/s. The root's own motion is
//! excluded: a clip that only glides scores 0.

use motion::skeleton::Pose;

/// The mean root-relative joint speed of `joints` at `fps` (0 for fewer than 2 frames).
pub fn root_relative_speed(joints: &[Pose], fps: f64) -> f64 {
    if joints.len() < 2 {
        return 0.0;
    }
    let rel = |p: &Pose, j: usize, c: usize| (p[j][c] - p[0][c]) as f64;
    let mut sum = 0.0;
    for w in joints.windows(2) {
        for j in 1..w[0].len() {
            let d2: f64 = (0..3)
                .map(|c| (rel(&w[1], j, c) - rel(&w[0], j, c)).powi(2))
                .sum();
            sum += d2.sqrt();
        }
    }
    fps * sum / ((joints.len() - 1) * (joints[0].len() - 1)) as f64
}

/// The mean ground-plane speed of the root (joint 0, x and z) of `joints` at `fps`, in m/s
/// (0 for fewer than 2 frames): how fast a motion travels, apart from how much it moves.
pub fn root_speed(joints: &[Pose], fps: f64) -> f64 {
    if joints.len() < 2 {
        return 0.0;
    }
    let sum: f64 = joints
        .windows(2)
        .map(|w| {
            let (dx, dz) = (w[1][0][0] - w[0][0][0], w[1][0][2] - w[0][0][2]);
            f64::from(dx * dx + dz * dz).sqrt()
        })
        .sum();
    fps * sum / (joints.len() - 1) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn root_speed_counts_the_ground_plane_only() {
        // the root moves 3 cm along x and 4 cm along z per frame, and 1 m up (ignored)
        let clip: Vec<Pose> = (0..5)
            .map(|f| {
                let f = f as f32;
                let mut p = [[0.0; 3]; 22];
                p[0] = [0.03 * f, f, 0.04 * f];
                p
            })
            .collect();
        assert!((root_speed(&clip, 20.0) - 1.0).abs() < 1e-6);
        assert_eq!(root_speed(&clip[..1], 20.0), 0.0);
    }
}
