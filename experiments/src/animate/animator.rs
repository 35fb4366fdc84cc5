//! The loaded generator behind `s2a animate` and `s2a serve`: an align run with its control
//! run, MLD, VAE and text source, loaded once. Each animation embeds only the texts it has not
//! seen, and tells its caller of every clip and junction done, with the animation so far
//! ([`Partial`]); the caller stops it by answering with an error ([`Cancelled`]).

use std::path::{Path, PathBuf};

use anyhow::Result;
use burn::prelude::*;

use super::{AnimateArgs, Step, check_control, export, texts_of, trained_words};
use crate::shared::artifacts::{AlignRun, CONTROL_LINK, linked_run, read_config};
use crate::shared::texts::TextSource;

/// The animation so far, after a clip or a junction: what a player can show before the end.
pub struct Partial<'a> {
    /// What was just done.
    pub step: Step,
    /// Normalised features `[T, 263]`: the junctions blended so far, linear transitions
    /// standing in for the rest.
    pub features: Tensor<2>,
    /// First frame of each clip so far.
    pub starts: Vec<usize>,
    pub(super) run: &'a AlignRun,
}

impl Partial<'_> {
    /// The global joints of [`Self::features`], `T` poses.
    pub fn joints(&self) -> Result<Vec<motion::Pose>> {
        export::joints_of(self.run, &self.features)
    }
}

/// The error a watcher answers with to stop an animation (a newer one replaces it).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Cancelled;

impl std::fmt::Display for Cancelled {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("cancelled")
    }
}

impl std::error::Error for Cancelled {}

/// What is told of each step: `Err` stops the animation there.
pub type Watch<'w> = dyn FnMut(Partial<'_>) -> Result<()> + 'w;

/// A loaded generator (see the module docs).
pub struct Animator {
    /// Where the align run was loaded from.
    align: PathBuf,
    run: AlignRun,
    texts: TextSource,
    /// Where the encoder caches the control run's texts.
    cache: PathBuf,
    /// The words the generator was trained on; `None` where its training split cannot be read.
    known: Option<Vec<String>>,
}

impl Animator {
    /// Loads the `train-align` run `align` (its control run checked against `control` when
    /// given) with the embeddings of `embeddings` where given, else the run's text encoder.
    pub fn load(align: &Path, control: Option<&Path>, embeddings: Option<&Path>) -> Result<Self> {
        check_control(align, control)?;
        let cache = linked_run(align, CONTROL_LINK)?;
        let config = read_config(&cache, "train-control")?;
        let texts = TextSource::open(&config.data.text_model, embeddings)?;
        let run = AlignRun::load_from(align, &[], &texts)?;
        Ok(Self::new(align.to_path_buf(), run, texts, cache))
    }

    /// The generator of `run` (loaded from `align`), embedding new texts with `texts`
    /// (cached under `cache`).
    pub fn new(align: PathBuf, run: AlignRun, texts: TextSource, cache: PathBuf) -> Self {
        let known = trained_words(&run);
        Self {
            align,
            run,
            texts,
            cache,
            known,
        }
    }

    /// The action words the generator was trained on, `None` where unknown.
    pub fn words(&self) -> Option<&[String]> {
        self.known.as_deref()
    }

    /// `s2a animate` with `args` (its storyboard or edit, output and options; the runs are
    /// this generator's, whatever `args` names), `watch` told of every clip and junction: the record written.
    pub fn animate(
        &mut self,
        args: &AnimateArgs,
        watch: &mut Watch<'_>,
    ) -> Result<export::AnimationRecord> {
        let (board, before) = args.storyboard()?;
        let (actions, texts) = texts_of(&board);
        let words: Vec<String> = actions.iter().chain(&texts).cloned().collect();
        self.texts
            .extend(&self.cache, &mut self.run.control.texts, &words)?;
        let run = &self.run;
        let mut warnings = Vec::new();
        match &self.known {
            Some(known) => {
                for (i, action) in board.unknown_actions(known) {
                    warnings.push(format!(
                        "frame {i}: action {action:?} is not a trained word; encoded as free text"
                    ));
                }
            }
            None => warnings.push(
                "the control run's training split cannot be read: actions not checked".into(),
            ),
        }
        let (clips, assembled) = args.generate(run, &board, &texts, watch)?;
        warnings.extend(clips.iter().flat_map(|c| c.conditions.warnings.clone()));
        for w in &warnings {
            eprintln!("warning: {w}");
        }
        export::write(&export::Export {
            args,
            board: &board,
            run,
            align: &self.align,
            clips: &clips,
            assembled: &assembled,
            warnings,
            before,
        })
    }
}
