//! The official release's checkpoint (`adapter.ckpt`, `pretrain_22joint_combine_adapter.ckpt`)
//! in our modules: reading the `.ckpt` ([`checkpoint`]), the key table from our tensors to its
//! keys ([`keys`]), and the strict fill of each module ([`import`]).

pub mod checkpoint;
pub mod import;
pub mod keys;

pub use checkpoint::{Checkpoint, OfficialTensor};
pub use import::{Dropped, Importer, ModuleReport};
