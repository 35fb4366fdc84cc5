//! The objective of the 3D-conditioned generator (paper Sec. 4):
//! `L_gen = L_recon + λ_tr L_tr + λ_key L_key`, the condition losses on the one-step clean
//! estimate `x̂₀` decoded by the frozen VAE.

use burn::prelude::*;

use crate::control::{Conditions, ControlledDenoiser};
use crate::diffusion::{LatentMap, NoiseSchedule, Noised};
use crate::losses::{
    ConditionLossSpace, ControlLossConfig, FeatureNorm, PositionNorm, masked_pose_loss,
    masked_position_loss,
};
use crate::vae::MotionVae;

/// Condition statistics on the device.
#[derive(Debug, Clone)]
pub struct ConditionNorm {
    /// Trajectory (canonical positions).
    pub trajectory: PositionNorm,
    /// Keypose (root-relative positions).
    pub keypose: PositionNorm,
}

/// The terms of `L_gen`, each a scalar `[1]`.
#[derive(Debug, Clone)]
pub struct GeneratorTerms {
    /// `L_recon + λ_tr L_tr + λ_key L_key`.
    pub total: Tensor<1>,
    /// `L_recon`: the MSE of the denoiser's output (ε, or x̂₀ under `prediction = "sample"`).
    pub recon: Tensor<1>,
    /// `L_tr`.
    pub trajectory: Tensor<1>,
    /// `L_key`.
    pub keypose: Tensor<1>,
}

impl GeneratorTerms {
    /// `[total, recon, trajectory, keypose]` read back as numbers.
    pub fn values(self) -> [f64; 4] {
        [self.total, self.recon, self.trajectory, self.keypose]
            .map(|t| t.into_scalar::<f32>() as f64)
    }
}

/// One training batch of the generator.
#[derive(Debug, Clone)]
pub struct GeneratorBatch {
    /// Normalised motion `[B, N, 263]` (the VAE's device).
    pub motion: Tensor<3>,
    /// `[B, N]`, 1 on real frames.
    pub frame_mask: Tensor<2>,
    /// Action embeddings `[B, D]` (the model's device).
    pub text: Tensor<2>,
    /// What the generator's encoders read: the 3D conditions, or their 2D views for the
    /// Direct 2D-to-Motion baseline (the model's device).
    pub inputs: Conditions,
    /// Normalised 3D conditions, the condition losses' targets (the model's device).
    pub targets: Conditions,
    /// One diffusion timestep per sample.
    pub timesteps: Vec<usize>,
    /// The noise `[B, k, d]` (the model's device).
    pub noise: Tensor<3>,
    /// The standard-normal draw `[B, k, d]` of the posterior sample under
    /// `train_latent = "sample"` (the VAE's device); `None`: drawn from the device generator.
    pub posterior_noise: Option<Tensor<3>>,
}

/// `L_gen` with the frozen VAE.
pub struct GeneratorLoss {
    /// Frozen VAE (plain device).
    pub vae: MotionVae,
    /// DDPM schedule.
    pub schedule: NoiseSchedule,
    /// How a motion's latent becomes `z₀` and back (the MLD's).
    pub latent: LatentMap,
    /// Loss weights and space.
    pub config: ControlLossConfig,
    /// Feature statistics.
    pub norm: FeatureNorm,
    /// Condition statistics.
    pub cond_norm: ConditionNorm,
}

impl GeneratorLoss {
    /// The loss terms of `model` on `batch`.
    pub fn terms(&self, model: &ControlledDenoiser, batch: GeneratorBatch) -> GeneratorTerms {
        let GeneratorBatch {
            motion,
            frame_mask,
            text,
            inputs,
            targets: c,
            timesteps: t,
            noise,
            posterior_noise,
        } = batch;
        let device = noise.device();
        let noised = self.noised(motion, frame_mask.clone(), &t, noise, posterior_noise);
        let out = model.forward(noised.z_t.clone(), noised.timesteps.clone(), text, &inputs);
        let recon = noised.recon(&self.schedule, out.clone());
        let x0 = self.schedule.origin_of(out, noised.z_t, &t);
        let mask = frame_mask.to_device(&device);
        let joints = self
            .norm
            .joints(self.vae.decode(self.latent.to_vae(x0), mask));
        let (l_tr, l_key) = self.condition_losses(joints, c, &t);
        let total = recon.clone()
            + l_tr.clone().mul_scalar(self.config.trajectory)
            + l_key.clone().mul_scalar(self.config.keypose);
        GeneratorTerms {
            total,
            recon,
            trajectory: l_tr,
            keypose: l_key,
        }
    }

    /// The diffusion input of `motion` `[B, N, 263]` (mask `frame_mask` `[B, N]`, on the
    /// VAE's device) at timesteps `t` with `noise` `[B, k, d]`, on `noise`'s device; the
    /// posterior's draw takes `posterior_noise` `[B, k, d]` if given (see
    /// [`GeneratorBatch::posterior_noise`]).
    pub fn noised(
        &self,
        motion: Tensor<3>,
        frame_mask: Tensor<2>,
        t: &[usize],
        noise: Tensor<3>,
        posterior_noise: Option<Tensor<3>>,
    ) -> Noised {
        let device = noise.device();
        let dist = self.vae.encode(motion, frame_mask);
        let z0 = match posterior_noise {
            Some(draw) => self.latent.to_diffusion_with(dist, draw),
            None => self.latent.to_diffusion(dist),
        }
        .to_device(&device);
        let z_t = self.schedule.add_noise(z0.clone(), noise.clone(), t);
        let tf: Vec<f32> = t.iter().map(|&v| v as f32).collect();
        Noised {
            z0,
            z_t,
            noise,
            timesteps: Tensor::<1>::from_data(TensorData::new(tf, [t.len()]), &device),
            steps: t.to_vec(),
        }
    }

    /// A condition mask `[B, N, 22]`, each sample scaled by its `ᾱ_t` under
    /// [`ControlLossConfig::alpha_weighting`].
    fn weight(&self, m: &Tensor<3>, t: &[usize]) -> Tensor<3> {
        if !self.config.alpha_weighting {
            return m.clone();
        }
        let a: Vec<f32> = t
            .iter()
            .map(|&t| self.schedule.alphas_cumprod[t] as f32)
            .collect();
        m.clone() * Tensor::<3>::from_data(TensorData::new(a, [t.len(), 1, 1]), &m.device())
    }

    /// `(L_tr, L_key)` of decoded `joints` `[B, N, 22, 3]` (metres) against the conditions.
    fn condition_losses(
        &self,
        joints: Tensor<4>,
        c: Conditions,
        t: &[usize],
    ) -> (Tensor<1>, Tensor<1>) {
        let rel = joints.clone() - joints.clone().slice(s![.., .., 0..1, ..]);
        let (traj, key) = (&self.cond_norm.trajectory, &self.cond_norm.keypose);
        let (tr_mask, key_mask) = (
            self.weight(&c.trajectory_mask, t),
            self.weight(&c.keypose_mask, t),
        );
        match self.config.space {
            ConditionLossSpace::Metres => {
                let target = |n: &PositionNorm, v: Tensor<4>, m: &Tensor<3>| {
                    n.denormalize(v) * m.clone().unsqueeze_dim::<4>(3)
                };
                let tr_target = target(traj, c.trajectory, &c.trajectory_mask);
                let key_target = target(key, c.keypose, &c.keypose_mask);
                (
                    masked_position_loss(joints, tr_target, &tr_mask),
                    masked_pose_loss(rel, key_target, &key_mask),
                )
            }
            ConditionLossSpace::Normalised => (
                masked_position_loss(traj.normalize(joints), c.trajectory, &tr_mask),
                masked_position_loss(key.normalize(rel), c.keypose, &key_mask),
            ),
        }
    }
}
