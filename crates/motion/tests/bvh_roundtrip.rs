//! BVH round trip: `BvhMotion::text` read back by an independent parser (`bvh_anim`), whose
//! channels, offsets and hierarchy, through forward kinematics written here, give the
//! fitted joints back within 1 mm on every joint and frame. On the real HumanML3D clip of
//! `../shared/reference/humanml3d` (skipped with a message where absent) and on a stretched,
//! noisy copy of it.

use std::path::PathBuf;

use bvh_anim::ChannelType;
use motion::bvh::BvhMotion;
use motion::io::read_joints;
use motion::skeleton::{JOINT_NAMES, JOINTS, Pose};

fn reference_clip() -> Option<Vec<Pose>> {
    let shared = std::env::var_os("S2A_SHARED")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared"));
    let file = shared.join("reference/humanml3d/012314_new_joints.npy");
    if !file.is_file() {
        eprintln!("SKIPPED: {} not found (set S2A_SHARED)", file.display());
        return None;
    }
    Some(read_joints(&file).unwrap())
}

type M3 = [[f64; 3]; 3];

fn axis_rotation(axis: usize, degrees: f64) -> M3 {
    let (s, c) = degrees.to_radians().sin_cos();
    let (i, j) = ((axis + 1) % 3, (axis + 2) % 3);
    let mut m = [[0.0; 3]; 3];
    m[axis][axis] = 1.0;
    m[i][i] = c;
    m[j][j] = c;
    m[i][j] = -s;
    m[j][i] = s;
    m
}

fn mul(a: &M3, b: &M3) -> M3 {
    std::array::from_fn(|i| std::array::from_fn(|j| (0..3).map(|k| a[i][k] * b[k][j]).sum()))
}

/// Joint positions of every frame of `text`, by the parser's hierarchy and channels:
/// `G = G_parent · Π R(channel)` in the listed order, `p = p_parent + G_parent · offset`.
fn parsed_joints(text: &str) -> Vec<Pose> {
    let bvh = bvh_anim::from_str(text).expect("bvh_anim parses our file");
    let joints: Vec<_> = bvh.joints().collect();
    assert_eq!(joints.len(), JOINTS);
    let ours: Vec<usize> = joints
        .iter()
        .map(|j| {
            let name = j.data().name().to_string();
            JOINT_NAMES
                .iter()
                .position(|n| *n == name)
                .expect("a HumanML3D joint name")
        })
        .collect();
    bvh.frames()
        .map(|frame| {
            let mut g = vec![[[0.0f64; 3]; 3]; joints.len()];
            let mut p = vec![[0.0f64; 3]; joints.len()];
            let mut pose = [[0.0f32; 3]; JOINTS];
            for (k, joint) in joints.iter().enumerate() {
                let data = joint.data();
                let off = data.offset();
                let offset = [off.x as f64, off.y as f64, off.z as f64];
                let (mut rot, mut pos) = match data.parent_index() {
                    None => ([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], offset),
                    Some(q) => {
                        let step: Vec<f64> = (0..3)
                            .map(|i| (0..3).map(|c| g[q][i][c] * offset[c]).sum())
                            .collect();
                        (g[q], std::array::from_fn(|i| p[q][i] + step[i]))
                    }
                };
                for ch in data.channels() {
                    let v = *frame.get(ch).unwrap() as f64;
                    match ch.channel_type() {
                        ChannelType::PositionX => pos[0] += v,
                        ChannelType::PositionY => pos[1] += v,
                        ChannelType::PositionZ => pos[2] += v,
                        ChannelType::RotationX => rot = mul(&rot, &axis_rotation(0, v)),
                        ChannelType::RotationY => rot = mul(&rot, &axis_rotation(1, v)),
                        ChannelType::RotationZ => rot = mul(&rot, &axis_rotation(2, v)),
                    }
                }
                (g[k], p[k]) = (rot, pos);
                pose[ours[k]] = pos.map(|x| x as f32);
            }
            pose
        })
        .collect()
}

fn max_error(a: &[Pose], b: &[Pose]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .flat_map(|(p, q)| {
            p.iter()
                .zip(q)
                .map(|(x, y)| motion::quat::norm(motion::quat::sub(*x, *y)))
        })
        .fold(0.0, f32::max)
}

fn round_trip(joints: &[Pose]) -> (f32, f32) {
    let fit = BvhMotion::fit(joints).unwrap();
    let text = fit.text(motion::FPS);
    assert!(text.contains("Frame Time: 0.050000"), "20 fps");
    let fk = fit.joints();
    (
        max_error(&parsed_joints(&text), &fk),
        max_error(&fk, joints),
    )
}

#[test]
fn an_independent_parser_reads_the_fitted_joints_back_within_3_micrometres() {
    let Some(clip) = reference_clip() else { return };
    let (file_error, fit_error) = round_trip(&clip);
    eprintln!("real clip: file vs fit {file_error:.2e} m, fit vs clip {fit_error:.2e} m");
    // the file's six decimals of offsets and angles cost about 2 µm over the chains
    assert!(file_error < 3e-6, "file vs fit: {file_error} m");
    // the clip's hubs are rigid (SMPL's) and its bones the target's: the fit is exact to rounding
    assert!(fit_error < 3e-6, "fit vs clip: {fit_error} m");
    // a stretched, shaken copy still round-trips exactly (the fit absorbs the stretch)
    let shaken: Vec<Pose> = clip
        .iter()
        .enumerate()
        .map(|(t, pose)| {
            std::array::from_fn(|j| {
                let wobble = ((t * 7 + j * 13) as f32).sin() * 0.03;
                [
                    pose[j][0] * 1.1 + wobble,
                    pose[j][1] * 0.95,
                    pose[j][2] - wobble,
                ]
            })
        })
        .collect();
    let (file_error, fit_error) = round_trip(&shaken);
    eprintln!("shaken clip: file vs fit {file_error:.2e} m, fit vs clip {fit_error:.2e} m");
    assert!(file_error < 3e-6, "shaken: file vs fit: {file_error} m");
}
