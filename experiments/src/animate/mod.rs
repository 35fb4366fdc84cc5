//! `s2a animate`: a storyboard (`docs/animation.md`) to one animation. Each frame's sketch
//! goes through the align run's mapper and the controlled generator (guided DDIM, with
//! inference guidance on the 2D trajectories) to a clip; a frame with 3D overrides (the
//! editing loop) goes through the 3D path instead. Adjacent clips are then blended
//! ([`crate::shared::blend`]) and the whole is exported ([`export`]): features and joints `.npy`, BVH, an
//! animated GIF of the sketches, a contact sheet and `animation.json`.

pub mod animator;
pub mod edit;
pub mod export;
pub mod pipeline;
pub mod sketch;

use std::path::{Path, PathBuf};

use anyhow::{Result, bail};
use burn::prelude::*;
use data::storyboard::Storyboard;
use indicatif::{ProgressBar, ProgressStyle};
use serde::Serialize;

use crate::shared::artifacts::{AlignRun, CONTROL_LINK, linked_run};
use crate::shared::blend::Blended;
use animator::{Animator, Watch};
use sketch::FrameConditions;

/// `s2a animate` arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct AnimateArgs {
    /// The storyboard JSON (`docs/animation.md`); with `--edit`, the edited output's own.
    #[arg(required_unless_present = "edit")]
    pub storyboard: Option<PathBuf>,
    /// A `train-align` run: its mapper reads the sketches, its control run generates.
    #[arg(long)]
    pub align: PathBuf,
    /// The align run's control run (checked against the align run's own link).
    #[arg(long)]
    pub control: Option<PathBuf>,
    /// Output folder, written whole or not at all.
    #[arg(long)]
    pub out: PathBuf,
    /// Transition frames `l` at each junction.
    #[arg(long, default_value_t = 20)]
    pub transition: usize,
    /// Frames from each side of a junction in the window that is inverted (0: half the
    /// VAE's training crop, `data.crop_max_frames`); shorter clips give all their frames.
    #[arg(long, default_value_t = 0)]
    pub half_window: usize,
    /// `τ₃`, the strength of blending's L-BFGS guidance on `G_m` (the run's `[guidance]`
    /// otherwise: iterations, history, line search).
    #[arg(long, default_value_t = 1.0)]
    pub blend_strength: f64,
    /// Generate without inference guidance on the 2D trajectories.
    #[arg(long)]
    pub no_inference_guidance: bool,
    /// Noise seed of frame `i` where the frame has none: `seed + i`.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// The editing loop: a previous `s2a animate` output whose clip `--clip` is regenerated
    /// from its own 3D trajectory, moved by `--move`, through the 3D path.
    #[arg(long, conflicts_with = "storyboard", requires_all = ["clip", "moves"])]
    pub edit: Option<PathBuf>,
    /// The clip to edit (0-based).
    #[arg(long)]
    pub clip: Option<usize>,
    /// A move `JOINT:FRAME:DX,DY,DZ` (metres, clip frame), e.g. `pelvis:20:0.3,0,0.5`;
    /// repeatable.
    #[arg(long = "move", value_name = "JOINT:FRAME:DX,DY,DZ")]
    pub moves: Vec<edit::Move>,
    /// Precomputed text embeddings `(N, D)` (.npy) with `FILE.txt` beside it naming their texts,
    /// one per line ("a person [word]" of each action word, and an empty line for the empty
    /// prompt): read instead of running the run's text encoder.
    #[arg(long, value_name = "FILE.npy")]
    pub text_embeddings: Option<PathBuf>,
    /// Clips and junctions generated at once (the result is the same for any number). On
    /// small shapes one generation keeps about one core busy.
    #[arg(long, default_value_t = 2, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..))]
    pub workers: usize,
}

/// The editing loop's clip and its joints before the edit, in its canonical frame.
pub type EditedClip = (usize, Vec<motion::Pose>);

/// Progress of an animation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Step {
    /// `done` of `of` clips generated.
    Clip {
        /// Clips done.
        done: usize,
        /// Clips in all.
        of: usize,
    },
    /// `done` of `of` junctions blended.
    Junction {
        /// Junctions done.
        done: usize,
        /// Junctions in all.
        of: usize,
    },
}

/// One generated clip.
pub struct Clip {
    /// Its frame's conditions.
    pub conditions: FrameConditions,
    /// Normalised features `[N, 263]`.
    pub features: Tensor<2>,
    /// The noise seed.
    pub seed: u64,
    /// Generation time, seconds.
    pub seconds: f64,
}

/// One blended junction.
pub struct Junction {
    /// The transition's frames in the animation.
    pub frames: std::ops::Range<usize>,
    /// The combined action text it was inverted and denoised with.
    pub text: String,
    /// What the blend did.
    pub blended: Blended,
    /// Blending time, seconds.
    pub seconds: f64,
}

/// The animation three ways: hard cuts, linear transitions, and ours, normalised `[T, 263]`.
pub struct Assembled {
    /// The clips concatenated.
    pub cut: Tensor<2>,
    /// Transitions by linear blending.
    pub linear: Tensor<2>,
    /// Transitions by inversion-based blending.
    pub blended: Tensor<2>,
    /// First frame of each clip.
    pub starts: Vec<usize>,
    /// The junctions.
    pub junctions: Vec<Junction>,
}

/// The text of the junction from `a` to `b`: `"walks and then jumps"` (free text as written).
fn junction_text(a: &str, b: &str) -> String {
    let verb = |s: &str| match s.trim().contains(char::is_whitespace) {
        true => s.trim().to_string(),
        false => data::captions::third_person(s.trim()),
    };
    format!("{} and then {}", verb(a), verb(b))
}

/// A progress bar of `len` items named `what`.
fn bar(len: usize, what: &str) -> ProgressBar {
    let template = format!("animate {{bar:30}} {{pos}}/{{len}} {what} {{per_sec}} eta {{eta}}");
    ProgressBar::new(len as u64)
        .with_style(ProgressStyle::with_template(&template).expect("valid template"))
}

/// The words the generator was trained on (for the free-text warning); `None` where its
/// training split cannot be read.
fn trained_words(run: &AlignRun) -> Option<Vec<String>> {
    words_of(&run.control.config).ok()
}

/// The action words of the training split `config` names.
fn words_of(config: &crate::shared::config::ExperimentConfig) -> Result<Vec<String>> {
    let c = config;
    let train = data::MotionDataset::load(&c.data.root, &c.data.train_split, &c.reader)?;
    Ok(crate::shared::texts::action_words(&[&train]))
}

fn check_control(align: &Path, control: Option<&Path>) -> Result<()> {
    if !AlignRun::is_align_run(align) {
        bail!(
            "{}: --align expects a train-align run (no {CONTROL_LINK})",
            align.display()
        );
    }
    let Some(control) = control else {
        return Ok(());
    };
    let linked = linked_run(align, CONTROL_LINK)?;
    let same = |p: &Path| p.canonicalize().unwrap_or_else(|_| p.to_path_buf());
    if same(&linked) != same(control) {
        bail!(
            "--control {} is not the control run of --align {} (it links {})",
            control.display(),
            align.display(),
            linked.display()
        );
    }
    Ok(())
}

impl AnimateArgs {
    /// The command's defaults with `transition` frames, reading and writing nothing
    /// (benchmarks and tests call [`AnimateArgs::generate`]).
    pub fn defaults(transition: usize) -> Self {
        Self {
            storyboard: None,
            align: PathBuf::new(),
            control: None,
            out: PathBuf::new(),
            transition,
            half_window: 0,
            blend_strength: 1.0,
            no_inference_guidance: false,
            seed: 0,
            edit: None,
            clip: None,
            moves: Vec::new(),
            text_embeddings: None,
            workers: 2,
        }
    }
}

/// The actions of `board`'s frames and the texts of its junctions.
pub fn texts_of(board: &Storyboard) -> (Vec<String>, Vec<String>) {
    let actions: Vec<String> = board
        .frames
        .iter()
        .map(|f| f.action.trim().to_string())
        .collect();
    let texts = actions
        .windows(2)
        .map(|w| junction_text(&w[0], &w[1]))
        .collect();
    (actions, texts)
}

impl AnimateArgs {
    /// The storyboard file read (or edited).
    fn source(&self) -> PathBuf {
        match (&self.edit, &self.storyboard) {
            (Some(dir), _) => dir.join("storyboard.json"),
            (None, Some(file)) => file.clone(),
            (None, None) => PathBuf::from("storyboard.json"),
        }
    }

    /// The storyboard, edited for `--edit`, and the edited clip's joints before the edit (in
    /// its canonical frame).
    fn storyboard(&self) -> Result<(Storyboard, Option<EditedClip>)> {
        let (Some(dir), Some(clip)) = (&self.edit, self.clip) else {
            return Ok((Storyboard::read(&self.source())?, None));
        };
        let (board, before) = edit::edited_storyboard(dir, clip, &self.moves)?;
        Ok((board, Some((clip, before))))
    }

    /// Runs `s2a animate`: loads the runs ([`Animator::load`]) and animates.
    pub fn run(&self) -> Result<()> {
        let mut animator = Animator::load(
            &self.align,
            self.control.as_deref(),
            self.text_embeddings.as_deref(),
        )?;
        let record = animator.animate(self, &mut |_| Ok(()))?;
        println!("{}", record.summary());
        Ok(())
    }

    /// Frames from each side of a junction in the inverted window.
    fn half(&self, run: &AlignRun) -> usize {
        match self.half_window {
            0 => (run.control.config.data.crop_max_frames / 2).max(1),
            h => h,
        }
    }

    /// The clips of `board`'s frames and their junctions blended ([`pipeline`]), `watch`
    /// told of each clip in storyboard order and of each junction.
    pub fn generate(
        &self,
        run: &AlignRun,
        board: &Storyboard,
        texts: &[String],
        watch: &mut Watch<'_>,
    ) -> Result<(Vec<Clip>, Assembled)> {
        pipeline::generate(self, run, board, texts, self.workers, watch)
    }
}

/// Seconds as a record field: rounded to the millisecond.
fn seconds(s: f64) -> f64 {
    (s * 1000.0).round() / 1000.0
}

/// Timing of one stage of the animation.
#[derive(Debug, Clone, Serialize)]
pub struct Timing {
    /// Per clip, seconds.
    pub clips_s: Vec<f64>,
    /// Per junction, seconds.
    pub junctions_s: Vec<f64>,
}

impl Timing {
    fn of(clips: &[Clip], junctions: &[Junction]) -> Self {
        Self {
            clips_s: clips.iter().map(|c| seconds(c.seconds)).collect(),
            junctions_s: junctions.iter().map(|j| seconds(j.seconds)).collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::animator::Partial;
    use super::*;

    #[test]
    fn clips_keep_their_frames_outside_the_transitions_and_the_blend_replaces_the_line() {
        let device = Device::flex();
        device.seed(3);
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let config =
            crate::shared::config::ExperimentConfig::read(&root.join("configs/micro.toml"))
                .unwrap();
        let frame = |action: &str, joint: &str| {
            serde_json::json!({
                "action": action, "canvas": {"width": 256, "height": 256},
                "keypose": {"pelvis": [128, 150], "head": [128, 80]},
                "trajectories": [{"joint": joint, "points": [[100, 150], [160, 140]], "span": {"start": {"frames": 10}}}],
                "frames": 20
            })
        };
        let text = serde_json::json!({"frames": [frame("walk", "pelvis"), frame("jump", "head"), frame("sit", "pelvis")]});
        let board = Storyboard::parse(&text.to_string(), Path::new("t.json")).unwrap();
        let (actions, texts) = texts_of(&board);
        let words: Vec<String> = actions.iter().chain(&texts).cloned().collect();
        let run = crate::bench::animate::random_run(config, &words, &device);
        let mut args = AnimateArgs::defaults(8);
        let mut animate = |workers: usize| {
            args.workers = workers;
            let mut seen = Vec::new();
            let mut watch = |p: Partial| -> Result<()> {
                seen.push((p.step, p.features, p.starts));
                Ok(())
            };
            let (_, a) = args.generate(&run, &board, &texts, &mut watch).unwrap();
            (seen, a)
        };
        let (seen, a) = animate(1);
        let all = |t: &Tensor<2>| t.clone().into_data().try_to_vec::<f32>().unwrap();
        // two workers give the same animation, and show the clips in storyboard order
        let (seen_2, a_2) = animate(2);
        assert_eq!(all(&a_2.blended), all(&a.blended));
        assert_eq!(all(&a_2.linear), all(&a.linear));
        let clips_shown = |s: &[(Step, Tensor<2>, Vec<usize>)]| -> Vec<Step> {
            s.iter()
                .map(|p| p.0)
                .filter(|s| matches!(s, Step::Clip { .. }))
                .collect()
        };
        assert_eq!(clips_shown(&seen_2), clips_shown(&seen));
        assert_eq!(seen_2.len(), 5);
        assert_eq!(a.starts, vec![0, 20, 40]);
        // every clip and junction was shown as it was done, with one worker in this order:
        // the blends so far, then the clips after them through linear transitions
        let steps: Vec<_> = seen.iter().map(|(s, f, _)| (*s, f.dims()[0])).collect();
        let (clip, junction) = (
            |done| Step::Clip { done, of: 3 },
            |done| Step::Junction { done, of: 2 },
        );
        assert_eq!(
            steps,
            vec![
                (clip(1), 20),
                (clip(2), 40),
                (junction(1), 40),
                (clip(3), 60),
                (junction(2), 60)
            ]
        );
        assert_eq!(seen[1].2, vec![0, 20]);
        assert_eq!(all(&seen[4].1), all(&a.blended));
        let first = all(&seen[3].1);
        assert_eq!(
            first[..36 * motion::FEATURE_DIM],
            all(&a.blended)[..36 * motion::FEATURE_DIM]
        );
        assert_eq!(
            first[36 * motion::FEATURE_DIM..],
            all(&a.linear)[36 * motion::FEATURE_DIM..]
        );
        assert_eq!(a.blended.dims(), [60, motion::FEATURE_DIM]);
        let rows = |t: &Tensor<2>, r: std::ops::Range<usize>| -> Vec<f32> {
            t.clone()
                .slice(s![r, ..])
                .into_data()
                .try_to_vec::<f32>()
                .unwrap()
        };
        let transitions: Vec<_> = a.junctions.iter().map(|j| j.frames.clone()).collect();
        assert_eq!(transitions, vec![16..24, 36..44]);
        // outside the transitions every frame is its clip's, exactly (cut = the clips joined)
        for r in [0..16, 24..36, 44..60] {
            assert_eq!(
                rows(&a.blended, r.clone()),
                rows(&a.cut, r.clone()),
                "{r:?}"
            );
            assert_eq!(rows(&a.linear, r.clone()), rows(&a.cut, r.clone()), "{r:?}");
        }
        // inside, the blend is not the linear one, and it starts and ends near it
        for t in &transitions {
            let (ours, line) = (rows(&a.blended, t.clone()), rows(&a.linear, t.clone()));
            let diff: f32 = ours
                .iter()
                .zip(&line)
                .map(|(x, y)| (x - y).abs())
                .sum::<f32>()
                / ours.len() as f32;
            assert!(
                diff > 1e-4,
                "the decoded transition differs from the line: {diff}"
            );
            let edge = |v: &[f32]| v[..motion::FEATURE_DIM].to_vec();
            let gap: f32 = edge(&ours)
                .iter()
                .zip(edge(&line))
                .map(|(x, y)| (x - y).abs())
                .sum::<f32>()
                / motion::FEATURE_DIM as f32;
            assert!(
                gap < diff,
                "faded in from the line at the edge: {gap} vs {diff}"
            );
        }
    }

    #[test]
    fn junction_texts_join_the_actions_in_the_third_person() {
        assert_eq!(junction_text("walk", "jump"), "walks and then jumps");
        assert_eq!(
            junction_text("kicks twice", "punch"),
            "kicks twice and then punches"
        );
        assert_eq!(
            data::captions::simplified_text(&junction_text("walk", "sit")),
            "a person walks and then sits"
        );
    }
}
