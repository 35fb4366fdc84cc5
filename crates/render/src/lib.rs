//! Pictures of motion, drawn with plotters and a vendored DejaVu Sans (no system fonts).
//!
//! - [`filmstrip`]: rows of skeleton stick figures, one row per clip, frames left to right;
//! - [`sheet2d`]: panels of projected 2D keyposes with their joint trajectories;
//! - [`curves`]: training curves on a log scale.

pub mod curves;
pub mod filmstrip;
mod font;
mod png;
pub mod sheet2d;

pub use curves::{Series, curves};
pub use filmstrip::{FilmstripRow, filmstrip};
pub use sheet2d::{Panel2d, sheet_2d};
