//! Pictures of motion, drawn with plotters and a vendored DejaVu Sans (no system fonts).
//!
//! - [`filmstrip`]: rows of skeleton stick figures, one row per clip, frames left to right.

pub mod filmstrip;
mod font;

pub use filmstrip::{FilmstripRow, filmstrip};
