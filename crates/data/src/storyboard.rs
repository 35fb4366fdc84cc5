//! The storyboard format (`docs/animation.md`, `docs/storyboard.schema.json`): a JSON list of
//! sketched frames, each becoming one clip of the animation.
//!
//! A frame holds its action (an action word or free text), the canvas size, a 2D keypose as
//! named joints in canvas pixels (any subset of the 22 HumanML3D joints), zero or more 2D
//! trajectories (a joint, a polyline in canvas pixels and the clip frames it spans), the clip
//! length (40 frames by default, at least [`MIN_FRAMES`]), and optionally a camera, a seed and
//! 3D overrides (a keypose or trajectories in metres, for the editing loop).
//!
//! [`Storyboard::parse`] checks everything a generator relies on and names the file, the frame
//! and the field of the first problem; malformed JSON is reported with its line and column.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use motion::skeleton::JOINT_NAMES;
use serde::{Deserialize, Serialize};

/// The shortest clip a frame may ask for.
pub const MIN_FRAMES: usize = 16;

/// The longest clip a frame may ask for (100 s at 20 fps; generators allow far fewer).
pub const MAX_FRAMES: usize = 2000;

/// A clip's length when the frame does not say (the paper's `N`).
pub const DEFAULT_FRAMES: usize = 40;

/// Why a storyboard was refused.
#[derive(Debug, thiserror::Error)]
pub enum StoryboardError {
    /// The file could not be read.
    #[error("{path}: cannot read the storyboard: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// Not JSON of the storyboard's shape.
    #[error("{path}:{line}:{column}: {message}")]
    Json {
        /// The file.
        path: PathBuf,
        /// 1-based line of the problem.
        line: usize,
        /// 1-based column.
        column: usize,
        /// serde's description.
        message: String,
    },
    /// Well-formed, but a value is out of its range.
    #[error("{path}: frame {frame}: {field}: {message}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// 0-based frame index.
        frame: usize,
        /// The field, e.g. `keypose.left_wrist` or `trajectories[1].points[3]`.
        field: String,
        /// What was expected.
        message: String,
    },
    /// The storyboard has no frame.
    #[error("{path}: frames: expected at least one frame")]
    Empty {
        /// The file.
        path: PathBuf,
    },
}

/// Result of this module.
pub type Result<T> = std::result::Result<T, StoryboardError>;

/// A storyboard: its frames in order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Storyboard {
    /// One clip per frame.
    pub frames: Vec<StoryFrame>,
}

/// The drawing surface, in pixels; `(0, 0)` is its top-left corner and `y` grows downwards.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Canvas {
    /// Width in pixels.
    pub width: f32,
    /// Height in pixels.
    pub height: f32,
    /// Pixels per picture-plane metre; [`Canvas::pixels_per_metre`] where absent.
    #[serde(default)]
    pub pixels_per_metre: Option<f32>,
}

/// The picture-plane height a canvas spans when it does not say: 2.5 m.
pub const DEFAULT_CANVAS_METRES: f32 = 2.5;

impl Canvas {
    /// Pixels per metre: the given value, else the height over [`DEFAULT_CANVAS_METRES`].
    pub fn pixels_per_metre(&self) -> f32 {
        self.pixels_per_metre
            .unwrap_or(self.height / DEFAULT_CANVAS_METRES)
    }
}

/// Which clip frame the keypose is on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum KeyposeAt {
    /// The first frame: the clip starts from the keypose.
    Start,
    /// The last frame: the clip arrives at it.
    End,
}

/// The camera a frame was sketched through (degrees; the evaluation camera where absent).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    /// Elevation in degrees.
    pub pitch_deg: f32,
    /// Azimuth in degrees.
    pub yaw_deg: f32,
    /// Picture-plane scale (> 0).
    pub scale: f32,
}

/// Which clip frames a trajectory covers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Span {
    /// Every frame of the clip.
    #[default]
    Clip,
    /// The first `frames` frames.
    Start {
        /// How many.
        frames: usize,
    },
    /// The last `frames` frames.
    End {
        /// How many.
        frames: usize,
    },
    /// Frames `first..=last`.
    Frames {
        /// First frame (0-based).
        first: usize,
        /// Last frame, included.
        last: usize,
    },
}

impl Span {
    /// The frames `first..=last` it covers in a clip of `n` frames, or `None` where they do
    /// not fit (or are empty).
    pub fn range(self, n: usize) -> Option<(usize, usize)> {
        let (first, last) = match self {
            Span::Clip => (0, n.checked_sub(1)?),
            Span::Start { frames } => (0, frames.checked_sub(1)?),
            Span::End { frames } => (n.checked_sub(frames)?, n.checked_sub(1)?),
            Span::Frames { first, last } => (first, last),
        };
        (first <= last && last < n).then_some((first, last))
    }
}

/// A sketched joint path in canvas pixels.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Trajectory2d {
    /// A HumanML3D joint name (`pelvis`, `left_foot`, `head`, `right_wrist`, …).
    pub joint: String,
    /// The polyline, at least one point.
    pub points: Vec<[f32; 2]>,
    /// The frames it spans (the whole clip by default).
    #[serde(default)]
    pub span: Span,
}

/// A 3D joint path in metres (an editing-loop override).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Trajectory3d {
    /// A HumanML3D joint name.
    pub joint: String,
    /// One point per frame of its span.
    pub points: Vec<[f32; 3]>,
    /// The frames it spans.
    #[serde(default)]
    pub span: Span,
}

fn default_frames() -> usize {
    DEFAULT_FRAMES
}

/// One sketched storyboard frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StoryFrame {
    /// An action word (`walk`, `jump`, …) or free text.
    pub action: String,
    /// The canvas the keypose and trajectories were drawn on.
    pub canvas: Canvas,
    /// The keypose: joint name → canvas point.
    #[serde(default)]
    pub keypose: BTreeMap<String, [f32; 2]>,
    /// Sketched trajectories.
    #[serde(default)]
    pub trajectories: Vec<Trajectory2d>,
    /// Clip length in frames (20 fps).
    #[serde(default = "default_frames")]
    pub frames: usize,
    /// The camera of the sketch.
    #[serde(default)]
    pub camera: Option<CameraSpec>,
    /// The clip's noise seed.
    #[serde(default)]
    pub seed: Option<u64>,
    /// The keypose's frame; [`StoryFrame::keypose_at`] where absent.
    #[serde(default)]
    pub keypose_at: Option<KeyposeAt>,
    /// The canvas point under which the pelvis stands on the clip's first frame; where
    /// absent, the first point of a pelvis trajectory starting on frame 0, else the
    /// keypose's pelvis, else the canvas centre.
    #[serde(default)]
    pub origin: Option<[f32; 2]>,
    /// A 3D keypose in metres, replacing the sketched one (editing loop).
    #[serde(default)]
    pub keypose_3d: Option<BTreeMap<String, [f32; 3]>>,
    /// 3D trajectories in metres, replacing sketched ones of the same joint.
    #[serde(default)]
    pub trajectories_3d: Vec<Trajectory3d>,
}

impl StoryFrame {
    /// The keypose's frame: as given, else the end when every trajectory ends on the last
    /// frame and one starts later than the first (the strokes lead into the keypose), else
    /// the start.
    pub fn keypose_at(&self) -> KeyposeAt {
        if let Some(at) = self.keypose_at {
            return at;
        }
        let spans: Vec<(usize, usize)> = self
            .trajectories
            .iter()
            .filter_map(|t| t.span.range(self.frames))
            .collect();
        let ends = spans.iter().all(|&(_, last)| last + 1 == self.frames);
        match ends && spans.iter().any(|&(first, _)| first > 0) {
            true => KeyposeAt::End,
            false => KeyposeAt::Start,
        }
    }

    /// The canvas point of the pelvis on the clip's first frame (see [`StoryFrame::origin`]).
    pub fn origin(&self) -> [f32; 2] {
        let pelvis_stroke = self.trajectories.iter().find(|t| {
            t.joint == JOINT_NAMES[0] && t.span.range(self.frames).is_some_and(|(f, _)| f == 0)
        });
        self.origin
            .or_else(|| pelvis_stroke.and_then(|t| t.points.first().copied()))
            .or_else(|| self.keypose.get(JOINT_NAMES[0]).copied())
            .unwrap_or([self.canvas.width / 2.0, self.canvas.height / 2.0])
    }
}

/// The index of a HumanML3D joint name.
pub fn joint_index(name: &str) -> Option<usize> {
    JOINT_NAMES.iter().position(|&n| n == name)
}

/// One problem of a frame: the field and what was expected.
type Problem = (String, String);

fn known_joint(field: String, name: &str) -> std::result::Result<usize, Problem> {
    joint_index(name).ok_or_else(|| {
        let names = JOINT_NAMES.join(", ");
        (
            field,
            format!("unknown joint {name:?}; expected one of {names}"),
        )
    })
}

fn finite<const C: usize>(field: String, p: &[f32; C]) -> std::result::Result<(), Problem> {
    match p.iter().all(|v| v.is_finite()) {
        true => Ok(()),
        false => Err((field, format!("{p:?}: expected finite numbers"))),
    }
}

impl Canvas {
    /// Fails unless `p` is finite and on the canvas.
    fn holds(&self, field: String, p: &[f32; 2]) -> std::result::Result<(), Problem> {
        finite(field.clone(), p)?;
        let inside = (0.0..=self.width).contains(&p[0]) && (0.0..=self.height).contains(&p[1]);
        match inside {
            true => Ok(()),
            false => Err((
                field,
                format!("{p:?} is off the {}×{} canvas", self.width, self.height),
            )),
        }
    }
}

impl StoryFrame {
    /// The first problem of this frame, if any.
    fn check(&self) -> std::result::Result<(), Problem> {
        if self.action.trim().is_empty() {
            return Err(("action".into(), "expected an action word or text".into()));
        }
        let c = self.canvas;
        if !(c.width.is_finite() && c.height.is_finite() && c.width > 0.0 && c.height > 0.0) {
            return Err(("canvas".into(), format!("{c:?}: expected a positive size")));
        }
        let ppm = c.pixels_per_metre();
        if !(ppm.is_finite() && ppm > 0.0) {
            return Err((
                "canvas.pixels_per_metre".into(),
                format!("{ppm}: expected a positive number"),
            ));
        }
        if let Some(o) = &self.origin {
            c.holds("origin".into(), o)?;
        }
        if !self.keypose.is_empty() && !self.keypose.contains_key(JOINT_NAMES[0]) {
            return Err((
                "keypose".into(),
                "a keypose needs its pelvis (the other joints are read relative to it)".into(),
            ));
        }
        if let Some(cam) = &self.camera {
            let finite = [cam.pitch_deg, cam.yaw_deg, cam.scale]
                .iter()
                .all(|v| v.is_finite());
            if !finite || cam.scale <= 0.0 {
                return Err((
                    "camera".into(),
                    format!("{cam:?}: expected finite angles and a scale > 0"),
                ));
            }
        }
        if !(MIN_FRAMES..=MAX_FRAMES).contains(&self.frames) {
            return Err((
                "frames".into(),
                format!(
                    "{}: a clip has at least {MIN_FRAMES} frames and at most {MAX_FRAMES}",
                    self.frames
                ),
            ));
        }
        for (name, p) in &self.keypose {
            known_joint(format!("keypose.{name}"), name)?;
            c.holds(format!("keypose.{name}"), p)?;
        }
        for (i, t) in self.trajectories.iter().enumerate() {
            let at = |f: &str| format!("trajectories[{i}].{f}");
            known_joint(at("joint"), &t.joint)?;
            if t.points.is_empty() {
                return Err((at("points"), "expected at least one point".into()));
            }
            for (k, p) in t.points.iter().enumerate() {
                c.holds(at(&format!("points[{k}]")), p)?;
            }
            self.span_fits(at("span"), t.span)?;
        }
        self.check_3d()
    }

    /// The first problem of the 3D overrides, if any.
    fn check_3d(&self) -> std::result::Result<(), Problem> {
        for (name, p) in self.keypose_3d.iter().flatten() {
            known_joint(format!("keypose_3d.{name}"), name)?;
            finite(format!("keypose_3d.{name}"), p)?;
        }
        for (i, t) in self.trajectories_3d.iter().enumerate() {
            let at = |f: &str| format!("trajectories_3d[{i}].{f}");
            known_joint(at("joint"), &t.joint)?;
            let (first, last) = self.span_fits(at("span"), t.span)?;
            if t.points.len() != last - first + 1 {
                return Err((
                    at("points"),
                    format!(
                        "{} points for the {} frames {first}..={last}: expected one per frame",
                        t.points.len(),
                        last - first + 1
                    ),
                ));
            }
            for (k, p) in t.points.iter().enumerate() {
                finite(at(&format!("points[{k}]")), p)?;
            }
        }
        Ok(())
    }

    fn span_fits(&self, field: String, span: Span) -> std::result::Result<(usize, usize), Problem> {
        span.range(self.frames).ok_or_else(|| {
            (
                field,
                format!(
                    "{span:?} is not a non-empty range inside the clip's {} frames",
                    self.frames
                ),
            )
        })
    }
}

impl Storyboard {
    /// Parses and checks `text`, read from `path` (named in every error).
    pub fn parse(text: &str, path: &Path) -> Result<Self> {
        let board: Storyboard = serde_json::from_str(text).map_err(|e| StoryboardError::Json {
            path: path.to_path_buf(),
            line: e.line(),
            column: e.column(),
            message: e.to_string(),
        })?;
        if board.frames.is_empty() {
            return Err(StoryboardError::Empty {
                path: path.to_path_buf(),
            });
        }
        for (frame, f) in board.frames.iter().enumerate() {
            f.check()
                .map_err(|(field, message)| StoryboardError::Invalid {
                    path: path.to_path_buf(),
                    frame,
                    field,
                    message,
                })?;
        }
        Ok(board)
    }

    /// Reads and checks the storyboard file `path`.
    pub fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|source| StoryboardError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, path)
    }

    /// The frames whose action is not one of `known` words: `(frame, action)`, to be warned
    /// about and encoded as free text.
    pub fn unknown_actions<'a>(&'a self, known: &[String]) -> Vec<(usize, &'a str)> {
        self.frames
            .iter()
            .enumerate()
            .filter(|(_, f)| !known.iter().any(|k| k == f.action.trim()))
            .map(|(i, f)| (i, f.action.as_str()))
            .collect()
    }
}
