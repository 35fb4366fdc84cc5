//! Pictures of motion, drawn with plotters and a vendored DejaVu Sans (no system fonts).
//!
//! - [`filmstrip`]: rows of skeleton stick figures, one row per clip, frames left to right;
//! - [`sheet2d`]: panels of projected 2D keyposes with their joint trajectories;
//! - [`overlay`]: 3D trajectory conditions over generated motions;
//! - [`curves`]: training curves on a log scale;
//! - [`animation`]: animated GIFs of a storyboard's animation with its sketch.

pub mod animation;
pub mod curves;
pub mod filmstrip;
mod fit;
mod font;
pub mod overlay;
mod palette;
mod png;
pub mod sheet2d;

pub use animation::{GifFrame, Sketch, animated_gif};
pub use curves::{Series, curves};
pub use filmstrip::{FilmstripRow, filmstrip};
pub use overlay::{OverlayPanel, trajectory_overlay};
pub use sheet2d::{Panel2d, sheet_2d};
