//! The MLD denoiser: a skip-transformer encoder over the tokens `[z_t; time; text]` that
//! predicts the noise ε of a latent. Conditioning is in-context (no cross-attention); ControlNet
//! residuals enter after each block.

use burn::module::Param;
use burn::nn::activation::{Relu, SiLU};
use burn::nn::{Initializer, Linear, LinearConfig};
use burn::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{ModelError, Result};
use crate::init::xavier;
use crate::kernels;
use crate::lcm::guidance_embedding;
use crate::skip::{SkipOutput, SkipTransformer, SkipTransformerConfig, TransformerShape};

/// How the action-word embedding enters the token sequence.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum TextToken {
    /// Its own token: `[z_t; time; text]` (the official code).
    #[default]
    Separate,
    /// Added to the time token: `[z_t; time + text]` (the paper's supplementary wording).
    AddToTime,
}

/// Architecture of [`Denoiser`] (the `[denoiser]` config section).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DenoiserConfig {
    /// Latent tokens `k` (must equal the VAE's).
    pub latent_tokens: usize,
    /// Width of the sinusoidal timestep features before the time MLP.
    pub time_features: usize,
    /// Where the text goes.
    pub text_token: TextToken,
    /// The skip stack; `d_model` is the latent width `d`.
    pub transformer: TransformerShape,
    /// Learned positions available (≥ the token count).
    pub max_positions: usize,
    /// Width of the guidance-scale embedding a distilled (LCM) network adds to its timestep
    /// features through a bias-free, zero-initialised `cond_proj` (256 in MotionLCM); absent:
    /// no `cond_proj` (MLD).
    pub guidance_embedding: Option<usize>,
}

impl Default for DenoiserConfig {
    fn default() -> Self {
        Self {
            latent_tokens: 1,
            time_features: 256,
            text_token: TextToken::Separate,
            transformer: TransformerShape::paper(),
            max_positions: 500,
            guidance_embedding: None,
        }
    }
}

impl DenoiserConfig {
    /// Tokens in the sequence.
    pub fn tokens(&self) -> usize {
        match self.text_token {
            TextToken::Separate => self.latent_tokens + 2,
            TextToken::AddToTime => self.latent_tokens + 1,
        }
    }

    /// Checks sizes; the message names the field.
    pub fn validate(&self) -> Result<()> {
        self.transformer.validate("denoiser.transformer", true)?;
        if self.latent_tokens == 0 {
            return Err(ModelError::Config(
                "denoiser.latent_tokens must be positive".into(),
            ));
        }
        if self.time_features < 2 || !self.time_features.is_multiple_of(2) {
            return Err(ModelError::Config(format!(
                "denoiser.time_features {} must be even and ≥ 2",
                self.time_features
            )));
        }
        if self.guidance_embedding.is_some_and(|w| w < 2) {
            return Err(ModelError::Config(
                "denoiser.guidance_embedding must be ≥ 2 (or absent)".into(),
            ));
        }
        if self.max_positions < self.tokens() {
            return Err(ModelError::Config(format!(
                "denoiser.max_positions {} < {} tokens",
                self.max_positions,
                self.tokens()
            )));
        }
        Ok(())
    }

    /// A freshly initialised denoiser reading `text_dim`-wide embeddings (the text encoder's
    /// width: 384 for MiniLM, 512 for CLIP ViT-B/32).
    pub fn init(&self, text_dim: usize, device: &Device) -> Denoiser {
        let d = self.transformer.d_model;
        let linear = |i, o| {
            LinearConfig::new(i, o)
                .with_initializer(xavier())
                .init(device)
        };
        Denoiser {
            time_in: linear(self.time_features, d),
            time_out: linear(d, d),
            text_proj: linear(text_dim, d),
            cond_proj: self.guidance_embedding.map(|w| {
                LinearConfig::new(w, self.time_features)
                    .with_bias(false)
                    .with_initializer(Initializer::Zeros)
                    .init(device)
            }),
            positions: Initializer::Uniform { min: 0.0, max: 1.0 }
                .init([self.max_positions, d], device),
            encoder: SkipTransformerConfig::encoder(self.transformer).init(device),
            silu: SiLU::new(),
            relu: Relu::new(),
            latent_tokens: self.latent_tokens,
            time_features: self.time_features,
            add_text_to_time: self.text_token == TextToken::AddToTime,
        }
    }
}

/// Sinusoidal features of timesteps, cos first: `[cos(t·f_j), sin(t·f_j)]` with
/// `f_j = exp(−ln(10⁴)·j/half)`. `t`: `[B]` → `[B, dim]`.
pub fn timestep_features(t: Tensor<1>, dim: usize) -> Tensor<2> {
    let half = dim / 2;
    let freqs: Vec<f32> = (0..half)
        .map(|j| (-(10_000f64.ln()) * j as f64 / half as f64).exp() as f32)
        .collect();
    let freqs = Tensor::<1>::from_data(TensorData::new(freqs, [half]), &t.device());
    let args = t.unsqueeze_dim::<2>(1) * freqs.unsqueeze::<2>(); // [B, half]
    Tensor::cat(vec![args.clone().cos(), args.sin()], 1)
}

/// What a network's time token reads: the timesteps `t` `[B]` and, for a distilled network,
/// the classifier-free scales `w` `[B]` its guidance-scale embedding encodes. A tensor of
/// timesteps alone converts into it.
#[derive(Debug, Clone)]
pub struct Time {
    /// Timesteps, `[B]`.
    pub t: Tensor<1>,
    /// Guidance scales, `[B]` (read only by a network with `cond_proj`).
    pub w: Option<Tensor<1>>,
}

impl From<Tensor<1>> for Time {
    fn from(t: Tensor<1>) -> Self {
        Self { t, w: None }
    }
}

impl Time {
    /// Timesteps `t` `[B]` with the guidance scale `w` for every sample.
    pub fn guided(t: Tensor<1>, w: f64) -> Self {
        let w = Tensor::full(t.dims(), w as f32, &t.device());
        Self { t, w: Some(w) }
    }
}

/// The denoiser ε_θ(z_t, t, a) (see the module docs).
#[derive(Module, Debug)]
pub struct Denoiser {
    /// `Linear(time_features → d)`.
    pub time_in: Linear,
    /// `Linear(d → d)` after SiLU.
    pub time_out: Linear,
    /// `Linear(text_dim → d)` after ReLU.
    pub text_proj: Linear,
    /// `Linear(guidance_embedding → time_features)`, no bias: the guidance-scale embedding
    /// added to the timestep features (a distilled network only).
    pub cond_proj: Option<Linear>,
    /// Learned token positions, `[max_positions, d]`.
    pub positions: Param<Tensor<2>>,
    /// The skip stack (final norm).
    pub encoder: SkipTransformer,
    silu: SiLU,
    relu: Relu,
    /// `k`.
    pub latent_tokens: usize,
    /// Sinusoid width.
    pub time_features: usize,
    /// [`TextToken::AddToTime`].
    pub add_text_to_time: bool,
}

impl Denoiser {
    /// Standard-normal noise of the latent's shape for `b` samples, `[b, k, d]`, on `device`
    /// (from its seeded generator).
    pub fn latent_noise(&self, b: usize, device: &Device) -> Tensor<3> {
        let shape = self.latent_shape(b);
        Tensor::random(shape, burn::tensor::Distribution::Normal(0.0, 1.0), device)
    }

    /// The latent's shape for `b` samples, `[b, k, d]`.
    pub fn latent_shape(&self, b: usize) -> [usize; 3] {
        [b, self.latent_tokens, self.positions.dims()[1]]
    }

    /// Whether the network reads a guidance-scale embedding (it was distilled: one pass per
    /// step, no classifier-free batch).
    pub fn embeds_guidance(&self) -> bool {
        self.cond_proj.is_some()
    }

    /// The time token, `[B] → [B, 1, d]`; with `cond_proj` and scales in `time`, the
    /// guidance-scale embedding joins the timestep features.
    pub fn time_token(&self, time: impl Into<Time>) -> Tensor<3> {
        let Time { t, w } = time.into();
        let mut x = timestep_features(t, self.time_features);
        if let (Some(proj), Some(w)) = (&self.cond_proj, w) {
            let width = proj.weight.dims()[0];
            x = x + kernels::linear(proj, guidance_embedding(w, width));
        }
        let x = kernels::linear(
            &self.time_out,
            self.silu.forward(kernels::linear(&self.time_in, x)),
        );
        x.unsqueeze_dim(1)
    }

    /// The text token, `[B, text_dim] → [B, 1, d]`.
    pub fn text_token(&self, text: Tensor<2>) -> Tensor<3> {
        kernels::linear(&self.text_proj, self.relu.forward(text)).unsqueeze_dim(1)
    }

    /// The token sequence with positions: `z_t` `[B, k, d]`, `t` `[B]`, `text` `[B, D]` →
    /// `[B, S, d]` with `S` = k + 2 (separate text token) or k + 1.
    pub fn tokens(&self, z_t: Tensor<3>, t: impl Into<Time>, text: Tensor<2>) -> Tensor<3> {
        let time = self.time_token(t);
        let text = self.text_token(text);
        let x = if self.add_text_to_time {
            Tensor::cat(vec![z_t, time + text], 1)
        } else {
            Tensor::cat(vec![z_t, time, text], 1)
        };
        let s = x.dims()[1];
        x + self.positions.val().slice(s![0..s, ..]).unsqueeze::<3>()
    }

    /// Runs the stack on [`Self::tokens`] with optional per-block `residuals` (`L` tensors
    /// `[B, S, d]`); returns every block's output too.
    pub fn forward_blocks(
        &self,
        z_t: Tensor<3>,
        t: impl Into<Time>,
        text: Tensor<2>,
        residuals: Option<&[Tensor<3>]>,
    ) -> SkipOutput {
        let x = self.tokens(z_t, t, text);
        self.encoder.forward(x, None, None, residuals)
    }

    /// Predicted noise `[B, k, d]` for `z_t` `[B, k, d]` at timesteps `t` `[B]` (with
    /// guidance scales for a distilled network) given text embeddings `[B, D]`.
    pub fn forward(
        &self,
        z_t: Tensor<3>,
        t: impl Into<Time>,
        text: Tensor<2>,
        residuals: Option<&[Tensor<3>]>,
    ) -> Tensor<3> {
        let k = self.latent_tokens;
        self.forward_blocks(z_t, t, text, residuals)
            .hidden
            .slice(s![.., 0..k, ..])
    }
}
