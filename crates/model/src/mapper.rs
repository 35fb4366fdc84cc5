//! The 2D–3D neural mapper of the paper's Sec. 5: 2D twins `E_tr^2D`, `E_k^2D` of the
//! controlled generator's condition encoders, trained so that their tokens stand in for the 3D
//! ones; and the terms of `L_align = L_match + λ_r L_recon + λ_c L_contrast`.
//!
//! 2D conditions reach an encoder as `(x, y, 1)` per joint on its mask (zero elsewhere), so a
//! 2D encoder has its 3D twin's shapes and can start from its weights.

use burn::prelude::*;
use burn::tensor::activation::log_softmax;
use serde::{Deserialize, Serialize};

use crate::control::{
    ConditionTokens, Conditions, ControlConfig, ControlVariant, ControlledDenoiser, FreshIds,
};
use crate::diffusion::{NoiseSchedule, Noised};
use crate::encoders::ConditionEncoder;

/// Where the 2D encoders start (`mapper.init`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum MapperInit {
    /// Fresh weights (the paper trains "a separate 2D encoder"; the default).
    #[default]
    Random,
    /// A copy of the trained 3D encoder's weights (the shapes agree).
    Copy,
}

/// The `[mapper]` config section: initialisation and the contrastive term's form.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MapperConfig {
    /// Where the 2D encoders start.
    pub init: MapperInit,
    /// InfoNCE temperature τ₁ (the official code: 0.07).
    pub temperature: f64,
    /// Also the 2D-anchor direction of InfoNCE (CLIP's symmetric form); the paper and the
    /// official code use the 3D anchor only.
    pub symmetric: bool,
}

impl Default for MapperConfig {
    fn default() -> Self {
        Self {
            init: MapperInit::Random,
            temperature: 0.07,
            symmetric: false,
        }
    }
}

/// The weights of `L_align` (`[align_loss]`): each term can be switched off for Table A2.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AlignLossConfig {
    /// Weight of `L_match` (1; 0 for "w/o L_match").
    pub matching: f64,
    /// `λ_r` (1).
    pub recon: f64,
    /// `λ_c` (1).
    pub contrast: f64,
}

impl Default for AlignLossConfig {
    fn default() -> Self {
        Self {
            matching: 1.0,
            recon: 1.0,
            contrast: 1.0,
        }
    }
}

/// The 2D encoders (see the module docs).
#[derive(Module, Debug)]
pub struct Mapper {
    /// `E_tr^2D` (in the single-ControlNet variant it reads trajectory and keypose channels).
    pub trajectory: ConditionEncoder,
    /// `E_k^2D` (absent where the generator has no keypose encoder).
    pub keypose: Option<ConditionEncoder>,
    /// The generator variant whose encoders these mirror.
    #[module(skip)]
    pub variant: ControlVariant,
}

impl MapperConfig {
    /// 2D encoders for the generator built by `control`: fresh, or (`init = "copy"`) copies of
    /// `from`'s encoders, the trained 3D ones. Without `from` they are fresh whatever `init`
    /// says (the shapes of a checkpoint about to be loaded).
    pub fn init(
        &self,
        control: &ControlConfig,
        from: Option<(&ConditionEncoder, Option<&ConditionEncoder>)>,
        device: &Device,
    ) -> Mapper {
        let fresh = control.init_encoders(device);
        let (trajectory, keypose) = match (self.init, from) {
            (MapperInit::Copy, Some((tr, k))) => {
                let copy =
                    |e: &ConditionEncoder| e.clone().to_device(device).map(&mut FreshIds).train();
                (copy(tr), k.map(copy))
            }
            _ => fresh,
        };
        Mapper {
            trajectory,
            keypose,
            variant: control.variant,
        }
    }
}

impl Mapper {
    /// The condition tokens of 2D conditions `c` (`(x, y, 1)` channels), in the place of the
    /// 3D encoders' ([`crate::ControlledDenoiser::encode`]).
    pub fn encode(&self, c: &Conditions) -> ConditionTokens {
        let trajectory = match self.variant {
            ControlVariant::SingleControlNet => {
                let (values, mask) = c.joint_hint();
                self.trajectory.forward(values, mask)
            }
            _ => self
                .trajectory
                .forward(c.trajectory.clone(), c.trajectory_mask.clone()),
        };
        ConditionTokens {
            trajectory,
            keypose: self
                .keypose
                .as_ref()
                .map(|e| e.forward(c.keypose.clone(), c.keypose_mask.clone())),
        }
    }
}

/// `L_match` for one condition: the batch mean of `‖s³ᴰ − s²ᴰ‖²` over tokens `[B, 1, d]` → `[1]`.
/// (The paper prints a leading minus; minimising it would push the pairs apart.)
pub fn match_loss(s3: Tensor<3>, s2: Tensor<3>) -> Tensor<1> {
    let b = s3.dims()[0] as f64;
    (s3 - s2).powi_scalar(2).sum().div_scalar(b)
}

/// Cosine similarities `[B, B]` of every 3D token (rows) with every 2D token (columns), both
/// `[B, 1, d]`.
pub fn cosine_matrix(s3: Tensor<3>, s2: Tensor<3>) -> Tensor<2> {
    let unit = |s: Tensor<3>| {
        let s: Tensor<2> = s.squeeze_dim::<2>(1);
        let norm = s.clone().powi_scalar(2).sum_dim(1).sqrt().clamp_min(1e-8);
        s / norm
    };
    unit(s3).matmul(unit(s2).transpose())
}

/// `L_contrast` for one condition: InfoNCE over the batch on cosine similarity at temperature
/// `tau`, the 3D token as anchor against every 2D candidate (the paper), and with `symmetric`
/// the mean with the 2D-anchored direction → `[1]`.
pub fn contrastive_loss(s3: Tensor<3>, s2: Tensor<3>, tau: f64, symmetric: bool) -> Tensor<1> {
    let logits = cosine_matrix(s3, s2).div_scalar(tau);
    let diagonal_nll = |l: Tensor<2>| {
        let b = l.dims()[0];
        let eye = Tensor::<2>::eye(b, &l.device());
        (log_softmax(l, 1) * eye).sum().neg().div_scalar(b as f64)
    };
    if symmetric {
        (diagonal_nll(logits.clone()) + diagonal_nll(logits.transpose())).div_scalar(2.0)
    } else {
        diagonal_nll(logits)
    }
}

/// How well 2D tokens stand in for their 3D pairs, over groups of tokens.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct AlignmentScores {
    /// Mean cosine similarity of paired (2D, 3D) tokens.
    pub paired_cosine: f64,
    /// Mean cosine similarity of unpaired ones (same group).
    pub unpaired_cosine: f64,
    /// Share of 2D tokens whose most similar 3D token in the group is their pair.
    pub top1: f64,
}

impl AlignmentScores {
    /// The scores of one group of paired tokens `[G, 1, d]` (G ≥ 2), read back. 3D tokens
    /// that are the same embedding (cosine > 1 − 10⁻⁶: one motion's keypose in several
    /// evaluation cases) count as one: retrieving either is a hit, and they are not an
    /// unpaired pair.
    pub fn of_group(s3: Tensor<3>, s2: Tensor<3>) -> Self {
        let g = s3.dims()[0];
        let read = |m: Tensor<2>| -> Vec<f64> {
            m.into_data()
                .convert::<f32>()
                .try_to_vec::<f32>()
                .expect("f32 similarities")
                .into_iter()
                .map(f64::from)
                .collect()
        };
        let sim = read(cosine_matrix(s3.clone(), s2));
        let same = read(cosine_matrix(s3.clone(), s3));
        let at = |i: usize, j: usize| sim[i * g + j];
        let twin = |i: usize, j: usize| same[i * g + j] > 1.0 - 1e-6;
        let paired = (0..g).map(|i| at(i, i)).sum::<f64>() / g as f64;
        let unpaired: Vec<f64> = (0..g)
            .flat_map(|i| (0..g).map(move |j| (i, j)))
            .filter(|&(i, j)| !twin(i, j))
            .map(|(i, j)| at(i, j))
            .collect();
        // column j: the 2D token j against every 3D token
        let hits = (0..g)
            .filter(|&j| (0..g).all(|i| twin(i, j) || at(i, j) < at(j, j)))
            .count();
        Self {
            paired_cosine: paired,
            unpaired_cosine: unpaired.iter().sum::<f64>() / unpaired.len().max(1) as f64,
            top1: hits as f64 / g as f64,
        }
    }

    /// The mean of `groups`, weighted by their sizes `(scores, size)`.
    pub fn mean(groups: &[(Self, usize)]) -> Self {
        let n = groups.iter().map(|(_, s)| s).sum::<usize>().max(1) as f64;
        let w = |f: fn(&Self) -> f64| groups.iter().map(|(g, s)| f(g) * *s as f64).sum::<f64>() / n;
        Self {
            paired_cosine: w(|g| g.paired_cosine),
            unpaired_cosine: w(|g| g.unpaired_cosine),
            top1: w(|g| g.top1),
        }
    }
}

/// Groups the retrieval scores are measured in (32, as the evaluator's R-precision).
pub const RETRIEVAL_GROUP: usize = 32;

/// `(3D token, 2D token)` pairs of the trajectory and (where the variant has one) keypose.
pub fn token_pairs(s3: &ConditionTokens, s2: &ConditionTokens) -> Vec<(Tensor<3>, Tensor<3>)> {
    let device = s2.trajectory.device();
    let mut pairs = vec![(
        s3.trajectory.clone().to_device(&device),
        s2.trajectory.clone(),
    )];
    if let (Some(k3), Some(k2)) = (&s3.keypose, &s2.keypose) {
        pairs.push((k3.clone().to_device(&device), k2.clone()));
    }
    pairs
}

/// [`AlignmentScores`] of paired tokens `[B, 1, d]` in consecutive groups of
/// [`RETRIEVAL_GROUP`] (a last group of one is left out: nothing to retrieve from).
pub fn group_scores(s3: Tensor<3>, s2: Tensor<3>) -> Vec<(AlignmentScores, usize)> {
    let b = s3.dims()[0];
    (0..b)
        .step_by(RETRIEVAL_GROUP)
        .map(|lo| (lo, (lo + RETRIEVAL_GROUP).min(b)))
        .filter(|(lo, hi)| hi - lo >= 2)
        .map(|(lo, hi)| {
            let part = |s: &Tensor<3>| s.clone().slice(s![lo..hi, .., ..]);
            (AlignmentScores::of_group(part(&s3), part(&s2)), hi - lo)
        })
        .collect()
}

/// The alignment scores of one batch, per token pair (trajectory, then keypose): the
/// generator's 3D tokens of `three_d` against `mapper`'s tokens of `two_d`, in groups of
/// [`RETRIEVAL_GROUP`] with their sizes.
pub fn batch_alignment(
    generator: &ControlledDenoiser,
    mapper: &Mapper,
    three_d: &Conditions,
    two_d: &Conditions,
) -> Vec<Vec<(AlignmentScores, usize)>> {
    let (s3, s2) = (generator.encode(three_d), mapper.encode(two_d));
    token_pairs(&s3, &s2)
        .into_iter()
        .map(|(a, b)| group_scores(a, b))
        .collect()
}

/// The terms of `L_align` for one batch, each `[1]` (a term of weight 0 is tracked, detached).
#[derive(Debug, Clone)]
pub struct AlignTerms {
    /// `w_m L_match + λ_r L_recon + λ_c L_contrast`.
    pub total: Tensor<1>,
    /// `L_match` (trajectory + keypose).
    pub matching: Tensor<1>,
    /// `L_recon`.
    pub recon: Tensor<1>,
    /// `L_contrast` (trajectory + keypose).
    pub contrast: Tensor<1>,
}

/// One batch of the mapper's training: 3D conditions for the frozen encoders, their 2D views
/// for the mapper (on its device), the noised latent and the action embeddings `[B, D]`.
pub struct AlignBatch<'a> {
    /// 3D conditions (the frozen generator's device).
    pub three_d: &'a Conditions,
    /// The 2D views as `(x, y, 1)` (the mapper's device).
    pub two_d: &'a Conditions,
    /// The motion's latent, noised (the mapper's device).
    pub noised: &'a Noised,
    /// Action embeddings (the mapper's device).
    pub text: Tensor<2>,
}

/// A term weighted by `w`, and the term itself for the log; detached when `w` is 0.
fn weighted(term: Tensor<1>, w: f64) -> (Tensor<1>, Tensor<1>) {
    if w == 0.0 {
        let t = term.detach();
        return (t.clone().mul_scalar(0.0), t);
    }
    (term.clone().mul_scalar(w), term)
}

/// `L_align` of `mapper` for `batch` through the frozen `generator` (evaluation mode; its
/// parameters get no gradient, its activations carry the 2D tokens' graph): `L_match` and
/// `L_contrast` of the 2D tokens against the 3D ones, and `L_recon`, the generator's
/// training loss with the 2D tokens in place of the 3D ones.
pub fn align_terms(
    generator: &ControlledDenoiser,
    mapper: &Mapper,
    schedule: &NoiseSchedule,
    batch: AlignBatch<'_>,
    weights: &AlignLossConfig,
    config: &MapperConfig,
) -> AlignTerms {
    let s3 = generator.encode(batch.three_d);
    let s2 = mapper.encode(batch.two_d);
    let pairs = token_pairs(&s3, &s2);
    let sum = |f: &dyn Fn(Tensor<3>, Tensor<3>) -> Tensor<1>| {
        pairs
            .iter()
            .map(|(a, b)| f(a.clone(), b.clone()))
            .reduce(|x, y| x + y)
            .expect("a trajectory pair")
    };
    let matching = sum(&match_loss);
    let (tau, symmetric) = (config.temperature, config.symmetric);
    let contrast = sum(&|a, b| contrastive_loss(a, b, tau, symmetric));
    let n = batch.noised;
    let out = generator
        .step(
            n.z_t.clone(),
            n.timesteps.clone(),
            batch.text,
            batch.two_d,
            Some(&s2),
        )
        .0;
    let recon = n.recon(schedule, out);
    let (m, matching) = weighted(matching, weights.matching);
    let (r, recon) = weighted(recon, weights.recon);
    let (c, contrast) = weighted(contrast, weights.contrast);
    AlignTerms {
        total: m + r + c,
        matching,
        recon,
        contrast,
    }
}
