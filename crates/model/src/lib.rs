//! Burn side of sketch2anim-rs: device choice and differentiable motion operators.
//!
//! - [`device`]: the compute backend (Flex by default; `wgpu` and `ndarray` features);
//! - [`recover`]: `recover_from_ric` on `[B, T, 263]` tensors, differentiable.

pub mod device;
pub mod recover;

pub use device::Backend;
pub use recover::{recover_from_ric, recover_root_rot_pos};
