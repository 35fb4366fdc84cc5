//! Datasets and conditions for sketch2anim-rs.
//!
//! - [`layout`]: HumanML3D folder and file names; [`captions`]: caption lines, action words,
//!   the simplified text "a person [action word]", mirroring;
//! - [`config`]: the `[reader]`/`[conditions]` TOML sections;
//! - [`reader`]: a prepared root → motion segments with captions, in memory;
//! - [`stats`]: feature Mean/Std and the position statistics conditions are normalised with;
//! - [`keypose`]: the keypose table (`keyposes.csv`);
//! - [`conditions`]: windows, 3D keyposes and trajectories, masks, the 2D view;
//! - [`augment`]: cameras, joint noise, body-proportion perturbation;
//! - [`protocol`]: the Average and Cross evaluation protocols;
//! - [`batcher`]: the Burn dataset, batcher and data loader;
//! - [`word_vectors`]: the T2M evaluator's text input (GloVe or a vocabulary table);
//! - [`storyboard`]: the storyboard JSON format and its checks.

pub mod augment;
pub mod batcher;
pub mod captions;
pub mod conditions;
pub mod config;
pub mod error;
pub mod keypose;
pub mod layout;
pub mod protocol;
pub mod reader;
pub mod stats;
pub mod storyboard;
pub mod word_vectors;

pub use batcher::{ConditionBatch, ConditionBatcher, ConditionDataset, EpochCounter, dataloader};
pub use conditions::{ConditionConfig, ConditionItem, ConditionMode, TRAJECTORY_JOINTS};
pub use config::DataConfig;
pub use error::{DataError, Result};
pub use keypose::{KEYPOSE_FILE, KeyposeTable};
pub use protocol::Protocol;
pub use reader::{MotionDataset, ReaderConfig};
pub use stats::{ConditionStats, FeatureStats, PositionStats};
pub use word_vectors::{TextInput, WordVectors};
