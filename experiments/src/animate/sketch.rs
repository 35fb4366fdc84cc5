//! One storyboard frame as the generator's conditions: canvas pixels to picture-plane metres,
//! polylines resampled onto their frames, the keypose on its frame, all in the clip's
//! canonical frame (its first frame's pelvis above the origin, facing +z), the layout of the
//! evaluation's cases.
//!
//! The canvas maps onto the picture plane of the frame's camera at `pixels_per_metre`, `y`
//! flipped, with the frame's origin pixel on the projection of the standing pelvis
//! `(0, h, 0)`, `h` the training trajectories' mean pelvis height. The keypose is read
//! relative to its pelvis (the paper's root-relative `K_2D`); the joints a sketch has no
//! stroke for (spine2, spine3, the shoulders) are filled in as the training views drew them.

use data::conditions::{
    ConditionItem, ConditionSpec, Conditions3d, TRAJECTORY_JOINTS, View2d, stick_figure,
};
use data::storyboard::{KeyposeAt, StoryFrame, joint_index};
use model::ConditionSource;
use motion::OrthoCamera;
use motion::skeleton::{JOINT_NAMES, JOINTS, Pose};

/// Canvas pixels ↔ picture-plane metres of one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CanvasMap {
    /// Pixels per metre.
    pub pixels_per_metre: f32,
    /// The canvas point of the pelvis on the clip's first frame.
    pub origin_px: [f32; 2],
    /// Its picture-plane position: the camera's view of the standing pelvis.
    pub origin_plane: [f32; 2],
}

impl CanvasMap {
    /// The map of `frame` seen by `camera`, the standing pelvis `pelvis_height` m high.
    pub fn new(frame: &StoryFrame, camera: &OrthoCamera, pelvis_height: f32) -> Self {
        Self {
            pixels_per_metre: frame.canvas.pixels_per_metre(),
            origin_px: frame.origin(),
            origin_plane: camera.project([0.0, pelvis_height, 0.0]),
        }
    }

    /// A canvas point's picture-plane position, metres.
    pub fn to_plane(&self, p: [f32; 2]) -> [f32; 2] {
        let k = self.pixels_per_metre;
        [
            (p[0] - self.origin_px[0]) / k + self.origin_plane[0],
            (self.origin_px[1] - p[1]) / k + self.origin_plane[1],
        ]
    }

    /// A picture-plane position's canvas point, pixels.
    pub fn to_canvas(&self, q: [f32; 2]) -> [f32; 2] {
        let k = self.pixels_per_metre;
        [
            (q[0] - self.origin_plane[0]) * k + self.origin_px[0],
            self.origin_px[1] - (q[1] - self.origin_plane[1]) * k,
        ]
    }
}

/// A frame's conditions, ready for the batcher.
#[derive(Debug, Clone)]
pub struct FrameConditions {
    /// The sample the batcher pads and normalises (zero features: only the length counts).
    pub item: ConditionItem,
    /// 2D (through the mapper) or 3D (the editing loop's overrides).
    pub source: ConditionSource,
    /// The frame's camera.
    pub camera: OrthoCamera,
    /// Its canvas map.
    pub map: CanvasMap,
    /// What to draw over the clip in the GIF, canvas pixels.
    pub sketch: render::Sketch,
    /// Things the user should know (a trajectory on a joint the generator was not trained on).
    pub warnings: Vec<String>,
}

/// `points` resampled by arc length onto `n` evenly spaced positions (the first point where
/// the polyline has no length).
pub fn resample<const C: usize>(points: &[[f32; C]], n: usize) -> Vec<[f32; C]> {
    let dist = |a: &[f32; C], b: &[f32; C]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).powi(2))
            .sum::<f32>()
            .sqrt()
    };
    let mut cumulative = vec![0.0f32];
    for w in points.windows(2) {
        cumulative.push(cumulative.last().copied().unwrap_or(0.0) + dist(&w[0], &w[1]));
    }
    let total = cumulative.last().copied().unwrap_or(0.0);
    (0..n)
        .map(|i| {
            let s = if n > 1 {
                total * i as f32 / (n - 1) as f32
            } else {
                0.0
            };
            let k = cumulative
                .partition_point(|&c| c <= s)
                .clamp(1, points.len().max(1))
                - 1;
            match (points.get(k), points.get(k + 1)) {
                (Some(a), Some(b)) if cumulative[k + 1] > cumulative[k] => {
                    let t =
                        ((s - cumulative[k]) / (cumulative[k + 1] - cumulative[k])).clamp(0.0, 1.0);
                    std::array::from_fn(|c| a[c] + t * (b[c] - a[c]))
                }
                (Some(a), _) => *a,
                _ => [0.0; C],
            }
        })
        .collect()
}

/// The keypose frame of a clip of `n` frames.
fn keypose_frame(at: KeyposeAt, n: usize) -> usize {
    match at {
        KeyposeAt::Start => 0,
        KeyposeAt::End => n - 1,
    }
}

/// Fills the stick-figure joints (spine2, spine3, shoulders) from the joints they are drawn
/// between, where those were given.
fn fill_stick_joints(pose: &mut [[f32; 2]; JOINTS], given: &mut [bool; JOINTS]) {
    let filled = stick_figure(pose);
    for (joint, from) in [(6, [3, 12]), (9, [3, 12]), (16, [13, 18]), (17, [14, 19])] {
        if from.iter().all(|&j| given[j]) {
            pose[joint] = filled[joint];
            given[joint] = true;
        }
    }
}

/// The conditions of `frame` (number `index` of its storyboard, validated by
/// `Storyboard::parse`) seen by `camera`, the standing pelvis `pelvis_height` m high.
pub fn frame_conditions(
    frame: &StoryFrame,
    index: usize,
    camera: OrthoCamera,
    pelvis_height: f32,
) -> FrameConditions {
    let map = CanvasMap::new(frame, &camera, pelvis_height);
    let three_d = frame.keypose_3d.is_some() || !frame.trajectories_3d.is_empty();
    let mut traced = trace(frame, index, &map, &camera, three_d);
    let keyposes = keyposes(frame, &map, three_d, &mut traced.sketch);
    let item = condition_item(frame, index, camera, traced.paths, keyposes);
    FrameConditions {
        item,
        source: if three_d {
            ConditionSource::ThreeD
        } else {
            ConditionSource::TwoD
        },
        camera,
        map,
        sketch: traced.sketch,
        warnings: traced.warnings,
    }
}

/// A frame's trajectories per frame and joint `[n][22]`: in the picture plane, in 3D, and
/// where given.
struct Paths {
    plane: Vec<[[f32; 2]; JOINTS]>,
    space: Vec<[[f32; 3]; JOINTS]>,
    mask: Vec<[bool; JOINTS]>,
}

/// A frame's trajectories traced: [`Paths`], the strokes drawn and the warnings given.
struct Traced {
    paths: Paths,
    sketch: render::Sketch,
    warnings: Vec<String>,
}

/// The trajectories of `frame` (number `index`): the 2D ones resampled onto the picture plane
/// (unless the frame is given in 3D), the 3D ones as they are, and each as a stroke; a warning
/// for each joint the generator was not trained to follow.
fn trace(
    frame: &StoryFrame,
    index: usize,
    map: &CanvasMap,
    camera: &OrthoCamera,
    three_d: bool,
) -> Traced {
    let n = frame.frames;
    let mut paths = Paths {
        plane: vec![[[0.0f32; 2]; JOINTS]; n],
        space: vec![[[0.0f32; 3]; JOINTS]; n],
        mask: vec![[false; JOINTS]; n],
    };
    let (mut sketch, mut warnings) = (render::Sketch::default(), Vec::new());
    let mut check = |j: usize| {
        if !TRAJECTORY_JOINTS.contains(&j) {
            let trained = TRAJECTORY_JOINTS.map(|j| JOINT_NAMES[j]).join(", ");
            warnings.push(format!(
                "frame {index}: a trajectory on {}: the generator was trained on {trained} only",
                JOINT_NAMES[j]
            ));
        }
    };
    for t in &frame.trajectories {
        let (Some(j), Some((first, last))) = (joint_index(&t.joint), t.span.range(n)) else {
            continue;
        };
        check(j);
        sketch.strokes.push(t.points.clone());
        if three_d {
            continue;
        }
        for (k, p) in resample(&t.points, last - first + 1)
            .into_iter()
            .enumerate()
        {
            paths.plane[first + k][j] = map.to_plane(p);
            paths.mask[first + k][j] = true;
        }
    }
    for t in &frame.trajectories_3d {
        let (Some(j), Some((first, _))) = (joint_index(&t.joint), t.span.range(n)) else {
            continue;
        };
        check(j);
        let stroke = t
            .points
            .iter()
            .map(|&p| map.to_canvas(camera.project(p)))
            .collect();
        sketch.strokes.push(stroke);
        for (k, &p) in t.points.iter().enumerate() {
            paths.space[first + k][j] = p;
            paths.mask[first + k][j] = true;
        }
    }
    Traced {
        paths,
        sketch,
        warnings,
    }
}

/// A frame's keyposes: 2D relative to the pelvis (the stick-figure joints filled in), 3D,
/// and which joints are given (the 3D keypose's where the frame is given in 3D).
struct Keyposes {
    plane: [[f32; 2]; JOINTS],
    space: Pose,
    given: [bool; JOINTS],
}

/// The keyposes of `frame`, its 2D keypose drawn into `sketch`.
fn keyposes(
    frame: &StoryFrame,
    map: &CanvasMap,
    three_d: bool,
    sketch: &mut render::Sketch,
) -> Keyposes {
    let mut given = [false; JOINTS];
    let mut keypose_2d = [[0.0f32; 2]; JOINTS];
    let pelvis = frame
        .keypose
        .get(JOINT_NAMES[0])
        .copied()
        .unwrap_or_default();
    for (name, &p) in &frame.keypose {
        if let Some(j) = joint_index(name) {
            sketch.keypose[j] = Some(p);
            let (a, b) = (map.to_plane(p), map.to_plane(pelvis));
            keypose_2d[j] = [a[0] - b[0], a[1] - b[1]];
            given[j] = true;
        }
    }
    let mut keypose_3d: Pose = [[0.0; 3]; JOINTS];
    if three_d {
        given = [false; JOINTS];
        for (name, &p) in frame.keypose_3d.iter().flatten() {
            if let Some(j) = joint_index(name) {
                (keypose_3d[j], given[j]) = (p, true);
            }
        }
    } else {
        fill_stick_joints(&mut keypose_2d, &mut given);
    }
    Keyposes {
        plane: keypose_2d,
        space: keypose_3d,
        given,
    }
}

/// The generator's condition item of `frame` (number `index`) from its traced `paths` and
/// `keyposes`, with the 2D view of `camera`.
fn condition_item(
    frame: &StoryFrame,
    index: usize,
    camera: OrthoCamera,
    paths: Paths,
    keyposes: Keyposes,
) -> ConditionItem {
    let n = frame.frames;
    let kf = keypose_frame(frame.keypose_at(), n);
    let view = View2d {
        camera,
        keypose: keyposes.plane,
        trajectory: paths.plane.clone(),
        keypose_clean: keyposes.plane,
        trajectory_clean: paths.plane,
    };
    let controlled: Vec<(usize, Vec<usize>)> = (0..JOINTS)
        .filter_map(|j| {
            let on: Vec<usize> = (0..n).filter(|&f| paths.mask[f][j]).collect();
            (!on.is_empty()).then_some((j, on))
        })
        .collect();
    ConditionItem {
        name: format!("storyboard frame {index}"),
        caption: data::captions::simplified_text(&frame.action),
        action_word: frame.action.trim().to_string(),
        features: vec![[0.0f32; motion::FEATURE_DIM]; n],
        spec: ConditionSpec {
            start: 0,
            frames: n,
            keypose: kf,
            trajectory: controlled,
            anchor: None,
        },
        conditions: Conditions3d {
            joints: vec![[[0.0; 3]; JOINTS]; n],
            keypose_frame: kf,
            keypose: keyposes.space,
            keypose_joints: keyposes.given,
            trajectory: paths.space,
            trajectory_mask: paths.mask,
        },
        view,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn frame(json: serde_json::Value) -> StoryFrame {
        let board = serde_json::json!({ "frames": [json] }).to_string();
        data::storyboard::Storyboard::parse(&board, Path::new("t.json"))
            .unwrap()
            .frames
            .remove(0)
    }

    #[test]
    fn polylines_are_resampled_by_length_onto_their_frames() {
        let r = resample(&[[0.0, 0.0], [1.0, 0.0], [1.0, 3.0]], 5);
        let want = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [1.0, 2.0], [1.0, 3.0]];
        for (a, b) in r.iter().zip(&want) {
            assert!(
                (a[0] - b[0]).abs() < 1e-6 && (a[1] - b[1]).abs() < 1e-6,
                "{r:?}"
            );
        }
        assert_eq!(resample(&[[2.0, 5.0]], 3), vec![[2.0, 5.0]; 3]);
    }

    #[test]
    fn the_canvas_maps_onto_the_picture_plane_of_the_clip() {
        let f = frame(serde_json::json!({
            "action": "walk",
            "canvas": {"width": 500, "height": 500, "pixels_per_metre": 100},
            "keypose": {"pelvis": [250, 300], "head": [250, 230], "spine1": [250, 280], "neck": [250, 240]},
            "trajectories": [{"joint": "pelvis", "points": [[250, 300], [450, 300]], "span": {"start": {"frames": 21}}}],
            "frames": 40
        }));
        let c = frame_conditions(&f, 0, OrthoCamera::FRONT, 0.9);
        assert_eq!(c.source, ConditionSource::TwoD);
        // the pelvis stroke starts at the origin: above the floor origin at the pelvis height
        let t = &c.item.view.trajectory;
        assert!(
            (t[0][0][0]).abs() < 1e-6 && (t[0][0][1] - 0.9).abs() < 1e-6,
            "{:?}",
            t[0][0]
        );
        assert!(
            (t[20][0][0] - 2.0).abs() < 1e-5,
            "200 px at 100 px/m: {:?}",
            t[20][0]
        );
        assert!((t[10][0][0] - 1.0).abs() < 1e-5);
        assert!(
            c.item.conditions.trajectory_mask[20][0] && !c.item.conditions.trajectory_mask[21][0]
        );
        // the keypose is root-relative, y up; spine2/spine3 are filled between spine1 and neck
        let k = c.item.view.keypose;
        assert!(
            (k[15][1] - 0.7).abs() < 1e-5 && k[15][0].abs() < 1e-6,
            "{:?}",
            k[15]
        );
        assert!(
            c.item.conditions.keypose_joints[6]
                && c.item.conditions.keypose_joints[9]
                && !c.item.conditions.keypose_joints[20]
        );
        assert!(
            (k[9][1] - (0.2 + 2.0 / 3.0 * 0.4)).abs() < 1e-5,
            "{:?}",
            k[9]
        );
        assert_eq!(c.item.conditions.keypose_frame, 0);
        // and back
        let p = c.map.to_canvas(c.map.to_plane([123.0, 456.0]));
        assert!((p[0] - 123.0).abs() < 1e-3 && (p[1] - 456.0).abs() < 1e-3);
    }

    #[test]
    fn strokes_into_the_end_put_the_keypose_last_and_3d_overrides_take_the_3d_path() {
        let f = frame(serde_json::json!({
            "action": "jump",
            "canvas": {"width": 512, "height": 512},
            "keypose": {"pelvis": [256, 300]},
            "trajectories": [{"joint": "head", "points": [[256, 140], [256, 80]], "span": {"end": {"frames": 10}}}],
            "frames": 30
        }));
        let c = frame_conditions(&f, 2, OrthoCamera::FRONT, 0.9);
        assert_eq!(c.item.conditions.keypose_frame, 29);
        assert!(
            c.item.conditions.trajectory_mask[20][15] && !c.item.conditions.trajectory_mask[19][15]
        );
        let edited = frame(serde_json::json!({
            "action": "jump",
            "canvas": {"width": 512, "height": 512},
            "trajectories_3d": [{"joint": "left_knee", "points": [[0.1, 0.5, 0.0], [0.1, 0.6, 0.1]], "span": {"start": {"frames": 2}}}],
            "frames": 30
        }));
        let c = frame_conditions(&edited, 1, OrthoCamera::FRONT, 0.9);
        assert_eq!(c.source, ConditionSource::ThreeD);
        assert_eq!(c.item.conditions.trajectory[1][4], [0.1, 0.6, 0.1]);
        assert!(c.warnings[0].contains("left_knee"), "{:?}", c.warnings);
        assert!(
            c.item.conditions.keypose_joints.iter().all(|g| !g),
            "no 3D keypose given"
        );
    }
}
