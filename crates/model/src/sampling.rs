//! The one guided sampler behind every generation path (`sample`, `evaluate`, the end of
//! `train-mld`, the benchmarks, inference guidance, inversion and blending).
//!
//! - [`Sampler`] is the step rule: DDIM, or LCM for a distilled network;
//! - [`Guidance`] names the network and how classifier-free guidance combines its passes (a
//!   distilled network reads the scale as an embedding instead: one pass per step);
//! - [`GuidedEps`] turns it into a guided noise prediction `ε(z_t, t)` (a [`NoisePredictor`]),
//!   keeping the state the in-place text update carries from step to step;
//! - [`run`] walks a range of the timesteps forwards (denoising, η or LCM noise honoured) or
//!   backwards (deterministic DDIM inversion), with a [`StepHook`] that may move `z_t` before
//!   the network call, correct ε after it, and sees `x̂₀` at every step.

use std::ops::Range;

use burn::prelude::*;
use burn::tensor::Distribution;
use serde::{Deserialize, Serialize};

use crate::control::{ConditionTokens, Conditions, ControlledDenoiser};
use crate::denoiser::{Denoiser, Time};
use crate::diffusion::{Ddim, DdimStep, DiffusionConfig, NoiseSchedule, SamplerKind, TextScale};
use crate::error::{ModelError, Result};
use crate::lcm::Lcm;
use crate::mapper::Mapper;

/// The step rule of a sampling run (`diffusion.sampler`).
#[derive(Debug, Clone, PartialEq)]
pub enum Sampler {
    /// DDIM (η from the config); the only rule that inverts.
    Ddim(Ddim),
    /// Latent consistency sampling, for a distilled network.
    Lcm(Lcm),
}

impl Sampler {
    /// Timesteps visited, descending.
    pub fn timesteps(&self) -> &[usize] {
        match self {
            Sampler::Ddim(d) => &d.timesteps,
            Sampler::Lcm(l) => &l.timesteps,
        }
    }

    /// The training schedule.
    pub fn schedule(&self) -> &NoiseSchedule {
        match self {
            Sampler::Ddim(d) => &d.schedule,
            Sampler::Lcm(l) => &l.schedule,
        }
    }

    /// Whether denoising step `i` draws fresh noise (DDIM with η > 0; LCM but on its last step).
    fn noises(&self, i: usize) -> bool {
        match self {
            Sampler::Ddim(d) => d.eta > 0.0,
            Sampler::Lcm(l) => l.noises(i),
        }
    }

    /// Denoising step `i` from `z` `[B, k, d]` with `eps` `[B, k, d]` and, where the rule
    /// draws it, standard-normal `noise`.
    fn denoise(
        &self,
        z: Tensor<3>,
        eps: Tensor<3>,
        i: usize,
        noise: Option<Tensor<3>>,
    ) -> DdimStep {
        match self {
            Sampler::Ddim(d) => d.step(z, eps, i, noise),
            Sampler::Lcm(l) => l.step(z, eps, i, noise),
        }
    }
}

impl DiffusionConfig {
    /// The sampler of this config (`diffusion.sampler`); an error names the LCM bound broken.
    pub fn sampler(&self) -> Result<Sampler> {
        Ok(match self.sampler {
            SamplerKind::Ddim => Sampler::Ddim(self.ddim()),
            SamplerKind::Lcm => Sampler::Lcm(Lcm::new(
                self.schedule(),
                self.sample_steps,
                self.original_inference_steps,
            )?),
        })
    }
}

/// Classifier-free guidance: `ε_u + w (ε_c − ε_u)`, all `[B, k, d]`.
pub fn guide(eps_uncond: Tensor<3>, eps_cond: Tensor<3>, w: f64) -> Tensor<3> {
    eps_uncond.clone() + (eps_cond - eps_uncond).mul_scalar(w)
}

/// How guidance treats the controlled generator's conditions `c`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ConditionGuidance {
    /// Text and conditions guided by their own scales:
    /// `ε = ε(∅) + w (ε(a) − ε(∅)) + w_c (ε(a, c) − ε(a))`, with the frozen denoiser for
    /// `ε(∅)` and `ε(a)`. `w_c = w` is the official sampler, `ε(∅) + w (ε(a, c) − ε(∅))` (two
    /// passes instead of three), and the paper's Eq. (cfg) on a text-guided base prediction.
    Separate {
        /// `w_c`.
        conditions: f64,
    },
    /// The control in both halves: `ε = ε(∅, c) + w (ε(a, c) − ε(∅, c))`, so that `w` scales
    /// the text alone and the conditions act at scale 1.
    Both,
}

/// The network a sampling run calls and how its guided ε is formed.
#[derive(Clone, Copy)]
pub enum Guidance<'a> {
    /// Text only, with the MLD denoiser: `ε(∅) + w (ε(a) − ε(∅))` in one pass over the
    /// batch `[∅; a]`, or a single conditional pass when `w = 1`.
    Text {
        /// The denoiser.
        denoiser: &'a Denoiser,
        /// Text scale `w`.
        w: TextScale,
    },
    /// The controlled generator under `conditions`, text scale `w`.
    Controlled {
        /// The generator (its frozen denoiser gives the condition-free passes).
        model: &'a ControlledDenoiser,
        /// The conditions, `[B, N, 22, 3]` and masks: what the generator's own encoders
        /// read, or 2D ones for `mapper`.
        conditions: &'a Conditions,
        /// 2D encoders that replace the generator's own (generation from 2D input).
        mapper: Option<&'a Mapper>,
        /// Text scale `w`.
        w: TextScale,
        /// How the conditions are guided (a distilled base takes no classifier-free batch:
        /// one pass at `w` through its embedding, so the wiring is not read; configs refuse
        /// a separate condition scale under LCM).
        wiring: ConditionGuidance,
    },
}

/// A noise prediction at `(z_t, t)`: what [`run`] calls once per step.
pub trait NoisePredictor {
    /// `ε` `[B, k, d]` for `z_t` `[B, k, d]` at timestep `t` (every sample).
    fn eps(&mut self, z_t: Tensor<3>, t: usize) -> Tensor<3>;
}

/// [`Guidance`] with its texts: the guided ε of every step (guidance combines the network's
/// outputs, then the schedule's parameterisation turns them into ε). Under the in-place text
/// update the embeddings carry the keypose term from one step to the next.
pub struct GuidedEps<'a> {
    guidance: Guidance<'a>,
    schedule: &'a NoiseSchedule,
    tokens: Option<ConditionTokens>,
    text: Tensor<2>,
    empty: Tensor<2>,
}

impl<'a> GuidedEps<'a> {
    /// `schedule`: the one the network was trained under; `text`: `[B, D]` action embeddings;
    /// `empty`: `[B, D]` or `[1, D]` the empty prompt. The controlled generator's conditions
    /// are encoded here, once.
    pub fn new(
        guidance: Guidance<'a>,
        schedule: &'a NoiseSchedule,
        text: Tensor<2>,
        empty: Tensor<2>,
    ) -> Self {
        let tokens = match guidance {
            Guidance::Controlled {
                model,
                conditions,
                mapper,
                ..
            } => Some(match mapper {
                Some(m) => m.encode(conditions),
                None => model.encode(conditions),
            }),
            Guidance::Text { .. } => None,
        };
        let [b, d] = text.dims();
        Self {
            guidance,
            schedule,
            tokens,
            text,
            empty: empty.expand([b, d]),
        }
    }

    /// The text pair's guided output with the denoiser alone.
    fn text_only(&self, denoiser: &Denoiser, z: Tensor<3>, t: usize, w: f64) -> Tensor<3> {
        let b = z.dims()[0];
        let device = z.device();
        let ts = Tensor::<1>::full([b], t as f32, &device);
        if denoiser.embeds_guidance() {
            return denoiser.forward(z, Time::guided(ts, w), self.text.clone(), None);
        }
        if (w - 1.0).abs() < f64::EPSILON {
            return denoiser.forward(z, ts, self.text.clone(), None);
        }
        let texts = Tensor::cat(vec![self.empty.clone(), self.text.clone()], 0);
        let ts = Tensor::<1>::full([2 * b], t as f32, &device);
        let eps = denoiser.forward(Tensor::cat(vec![z.clone(), z], 0), ts, texts, None);
        let eps_u = eps.clone().slice(s![0..b, .., ..]);
        let eps_c = eps.slice(s![b..2 * b, .., ..]);
        guide(eps_u, eps_c, w)
    }

    /// The guided combination of the network's outputs at `(z_t, t)`.
    fn guided_output(&mut self, z: Tensor<3>, t: usize) -> Tensor<3> {
        let (model, conditions, w, wiring) = match self.guidance {
            Guidance::Text { denoiser, w } => return self.text_only(denoiser, z, t, w.at(t)),
            Guidance::Controlled {
                model,
                conditions,
                w,
                wiring,
                ..
            } => (model, conditions, w.at(t), wiring),
        };
        let b = z.dims()[0];
        let ts = Tensor::<1>::full([b], t as f32, &z.device());
        let tokens = self.tokens.as_ref();
        if model.base.embeds_guidance() {
            let (eps, next) = model.step(
                z,
                Time::guided(ts, w),
                self.text.clone(),
                conditions,
                tokens,
            );
            self.text = next;
            return eps;
        }
        match wiring {
            ConditionGuidance::Both => {
                let (eps_u, next) = model.step(
                    z.clone(),
                    ts.clone(),
                    self.empty.clone(),
                    conditions,
                    tokens,
                );
                self.empty = next;
                let (eps_c, next) = model.step(z, ts, self.text.clone(), conditions, tokens);
                self.text = next;
                guide(eps_u, eps_c, w)
            }
            ConditionGuidance::Separate { conditions: w_c } => {
                let base = &model.base;
                let eps_u = base.forward(z.clone(), ts.clone(), self.empty.clone(), None);
                let eps_a = (w_c != w)
                    .then(|| base.forward(z.clone(), ts.clone(), self.text.clone(), None));
                let (eps_c, next) = model.step(z, ts, self.text.clone(), conditions, tokens);
                self.text = next;
                match eps_a {
                    None => guide(eps_u, eps_c, w),
                    Some(eps_a) => guide(eps_u, eps_a.clone(), w) + (eps_c - eps_a).mul_scalar(w_c),
                }
            }
        }
    }
}

impl NoisePredictor for GuidedEps<'_> {
    fn eps(&mut self, z: Tensor<3>, t: usize) -> Tensor<3> {
        let b = z.dims()[0];
        let output = self.guided_output(z.clone(), t);
        self.schedule.eps_of(output, z, &vec![t; b])
    }
}

/// Which way [`run`] walks the timesteps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// Denoising, `z_{τ_i} → z_{τ_{i+1}}`, with step noise where the sampler draws it (DDIM
    /// with η > 0; LCM before every step but the last).
    Denoise,
    /// Deterministic DDIM inversion, `z_{τ_{i+1}} → z_{τ_i}` over the range in reverse (η
    /// is not used).
    Invert,
}

/// Where a step is: its index in the sampler's timesteps and the timestep `t` the network sees.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StepInfo {
    /// Index into [`Sampler::timesteps`].
    pub index: usize,
    /// The timestep.
    pub t: usize,
    /// The direction of the run.
    pub direction: Direction,
}

/// Called around every step of [`run`].
pub trait StepHook {
    /// The latent `[B, k, d]` the network sees at this step, given the running one: inference
    /// guidance that optimises `z_t` itself (the paper's L-BFGS on the 2D trajectory) moves it
    /// here. Identity by default.
    fn adjust_latent(&mut self, _step: StepInfo, z_t: Tensor<3>) -> Tensor<3> {
        z_t
    }

    /// The ε the step uses, given the network's `eps` at `z_t` (both `[B, k, d]`): inference
    /// guidance changes it here. Identity by default.
    fn correct(&mut self, _step: StepInfo, _z_t: &Tensor<3>, eps: Tensor<3>) -> Tensor<3> {
        eps
    }

    /// The standard-normal noise `[B, k, d]` a noising step adds, or `None` (the default) for
    /// a draw from the device generator: a reference run replays recorded noise here.
    fn noise(&mut self, _step: StepInfo, _shape: [usize; 3]) -> Option<Tensor<3>> {
        None
    }

    /// Sees the step's outcome: the next latent and `x̂₀`.
    fn observe(&mut self, _step: StepInfo, _out: &DdimStep) {}
}

/// A hook that changes nothing.
pub struct NoHook;

impl StepHook for NoHook {}

/// Walks `steps` (indices into the sampler's timesteps) from `z` `[B, k, d]` in `direction`,
/// asking `eps` at every step and passing it through `hook`; returns the last latent. A step
/// that noises (DDIM with η > 0, LCM before its last step) draws one standard-normal tensor
/// from the device generator, after the network call. Inversion is DDIM's alone: under LCM it
/// is an error.
pub fn run(
    sampler: &Sampler,
    eps: &mut impl NoisePredictor,
    z: Tensor<3>,
    steps: Range<usize>,
    direction: Direction,
    hook: &mut (impl StepHook + ?Sized),
) -> Result<Tensor<3>> {
    let len = sampler.timesteps().len();
    if steps.start > steps.end || steps.end > len {
        return Err(ModelError::StepRange {
            start: steps.start,
            end: steps.end,
            len,
        });
    }
    let ddim = match (sampler, direction) {
        (Sampler::Ddim(d), _) => Some(d),
        (Sampler::Lcm(_), Direction::Invert) => return Err(ModelError::LcmInversion),
        (Sampler::Lcm(_), Direction::Denoise) => None,
    };
    let order: Vec<usize> = match direction {
        Direction::Denoise => steps.collect(),
        Direction::Invert => steps.rev().collect(),
    };
    let mut z = z;
    for index in order {
        let info = StepInfo {
            index,
            t: sampler.timesteps()[index],
            direction,
        };
        z = hook.adjust_latent(info, z);
        let e = eps.eps(z.clone(), info.t);
        let e = hook.correct(info, &z, e);
        let out = match direction {
            Direction::Denoise => {
                let noise = sampler.noises(index).then(|| {
                    hook.noise(info, z.dims()).unwrap_or_else(|| {
                        Tensor::random(z.dims(), Distribution::Normal(0.0, 1.0), &z.device())
                    })
                });
                sampler.denoise(z, e, index, noise)
            }
            Direction::Invert => ddim
                .expect("inversion under LCM returned above")
                .invert_step(z, e, index),
        };
        hook.observe(info, &out);
        z = out.prev;
    }
    Ok(z)
}

/// Denoises `z_T` `[B, k, d]` over every step of `sampler` under `guidance` with `text`
/// `[B, D]` and `empty` (`[B, D]` or `[1, D]`) → `z₀` `[B, k, d]`.
pub fn denoise(
    sampler: &Sampler,
    guidance: Guidance,
    z: Tensor<3>,
    text: Tensor<2>,
    empty: Tensor<2>,
) -> Tensor<3> {
    denoise_with(sampler, guidance, z, text, empty, &mut NoHook)
}

/// [`denoise`] with `hook` around every step (inference guidance corrects ε there).
pub fn denoise_with(
    sampler: &Sampler,
    guidance: Guidance,
    z: Tensor<3>,
    text: Tensor<2>,
    empty: Tensor<2>,
    hook: &mut (impl StepHook + ?Sized),
) -> Tensor<3> {
    let mut eps = GuidedEps::new(guidance, sampler.schedule(), text, empty);
    let steps = 0..sampler.timesteps().len();
    run(sampler, &mut eps, z, steps, Direction::Denoise, hook)
        .expect("the full range is inside the timesteps")
}
