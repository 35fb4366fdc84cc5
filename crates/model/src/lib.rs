//! Burn side of sketch2anim-rs: devices, differentiable motion operators and the networks.
//!
//! - [`device`]: the compute backend (Flex by default; `wgpu` and `ndarray` features);
//! - [`recover`]: `recover_from_ric` on `[B, T, 263]` tensors, differentiable;
//! - [`attention`]: multi-head attention and the feed-forward network on those kernels;
//! - [`kernels`]: fused GELU, dropout and softmax (a backend extension; Flex kernels);
//! - [`skip`]: the skip-transformer stack shared by every network;
//! - `init`: the Xavier initialisation every network's matrices start from;
//! - [`vae`]: the motion VAE (`[B, T, 263]` ↔ latent `[B, k, d]`);
//! - [`denoiser`]: the MLD ε-predictor over `[z_t; time; text]`;
//! - [`diffusion`]: noise schedule, DDPM targets and posterior, the DDIM step and its inverse,
//!   the text scale of classifier-free guidance per timestep, a latent noised for training;
//! - [`lcm`]: latent consistency sampling and the guidance-scale embedding of distilled networks;
//! - [`sampling`]: the one guided sampler, DDIM or LCM (classifier-free guidance, ε hooks,
//!   inversion);
//! - [`inference_guidance`]: first- and second-order (L-BFGS) guidance of ε towards a 2D
//!   trajectory through the decoder and the camera;
//! - [`losses`]: masked SmoothL1 on features and joints, the VAE objective;
//! - [`generator_loss`]: the 3D-conditioned generator's `L_recon + λ_tr L_tr + λ_key L_key`;
//! - [`encoders`]: the trajectory and keypose encoders `E_tr`, `E_k`;
//! - [`control`]: the trajectory ControlNet, the keypose adapter and the Table 2 variants;
//! - [`mapper`]: the 2D encoders of the 2D–3D mapper and the terms of `L_align`;
//! - [`lifter`]: the DSTformer lifting network of the Lift-and-Control baseline and its loss;
//! - [`optim`]: AdamW with each tensor's update in one fused pass;
//! - [`official`]: the official release's checkpoint in our modules (reader, key table, strict
//!   fill);
//! - [`t2m`]: the T2M evaluator (Guo et al.) and its official weights;
//! - [`error`]: the crate's error type.

pub mod attention;
pub mod control;
pub mod denoiser;
pub mod device;
pub mod diffusion;
pub mod encoders;
pub mod error;
pub mod generator_loss;
pub mod inference_guidance;
mod init;
pub mod kernels;
pub mod lcm;
pub mod lifter;
pub mod losses;
pub mod mapper;
pub mod official;
pub mod optim;
pub mod recover;
pub mod sampling;
pub mod skip;
pub mod t2m;
pub mod tmr;
pub mod vae;

pub use control::{
    BranchDepth, ConditionSource, ConditionTokens, Conditions, ControlConfig, ControlVariant,
    ControlledDenoiser, DoubleKeypose, PlanarChannel, ScaleAt, TextUpdate,
};
pub use denoiser::{Denoiser, DenoiserConfig, TextToken, Time};
pub use device::Backend;
pub use diffusion::{
    Ddim, DdimStep, DiffusionConfig, LatentMap, LatentNorm, LatentStats, NoiseSchedule, Noised,
    Prediction, SamplerKind, TextScale, TrainLatent,
};
pub use encoders::{ConditionEncoder, ConditionEncoderConfig};
pub use error::ModelError;
pub use inference_guidance::{
    GuidanceOrder, GuidanceTiming, InferenceGuidance, InferenceGuidanceConfig, LatentDecoder,
    LbfgsScope, TrajectoryObjective, TrajectoryTarget,
};
pub use lcm::Lcm;
pub use lifter::{LiftLossConfig, Lifter, LifterConfig};
pub use losses::{
    ConditionLossSpace, ControlLossConfig, FeatureNorm, PositionNorm, VaeLoss, VaeLossConfig,
    masked_mean, masked_pose_loss, masked_position_loss,
};
pub use mapper::{AlignLossConfig, AlignmentScores, Mapper, MapperConfig, MapperInit};
pub use recover::{recover_from_ric, recover_root_rot_pos};
pub use sampling::{ConditionGuidance, Guidance, GuidedEps, Sampler};
pub use skip::{
    NormPlacement, PositionInit, SkipTransformer, SkipTransformerConfig, TransformerShape,
};
pub use t2m::{T2mEvaluator, T2mShape};
pub use tmr::{SketchTmr, Tmr, TmrBatch, TmrConfig, TmrLossConfig, TmrLossTerms};
pub use vae::{LatentDistribution, LogVarHead, MotionVae, MotionVaeConfig};
