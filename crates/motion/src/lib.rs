//! HumanML3D's motion representation on plain `f32` arrays (no Burn).
//!
//! - [`skeleton`]: the 22-joint SMPL body skeleton, inverse and forward kinematics;
//! - [`quat`]: quaternions and 6D rotations in HumanML3D's conventions;
//! - [`features`]: the 263-dim features and `process_file` (joints → features);
//! - [`recover`]: `recover_from_ric` / `recover_from_rot` (features → joints);
//! - [`mirror`]: left/right mirroring; [`stats`]: Mean/Std as the dataset computes them;
//! - [`camera`]: the orthographic storyboard camera; [`bvh`]: BVH export;
//! - [`interpolate`]: slerp and SQUAD of joint rotations across a gap;
//! - [`io`]: `.npy` reading and writing, atomic file replacement.
//!
//! The official code's quirks are reproduced on purpose and documented where they live
//! (see `docs/paper-vs-code.md` in the repository): the hip index swap in IK, the identity root
//! rotation on frame 0, the half-angle root yaw velocity, and the velocity of row `t` being
//! rotated by frame `t+1`'s facing for the root and frame `t`'s for the joints.

pub mod bvh;
pub mod camera;
pub mod error;
pub mod features;
pub mod filter;
pub mod interpolate;
pub mod io;
pub mod mirror;
pub mod quat;
pub mod recover;
pub mod skeleton;
pub mod stats;

/// Frames per second of HumanML3D motions (and of everything derived from them here).
pub const FPS: f32 = 20.0;

pub use camera::OrthoCamera;
pub use error::{MotionError, Result};
pub use features::{FEATURE_DIM, FEET_THRESHOLD, FeatureRow, process_file, uniform_skeleton};
pub use recover::{recover_from_ric, recover_from_rot, recover_root_rot_pos};
pub use skeleton::{JOINTS, Pose, Skeleton};
