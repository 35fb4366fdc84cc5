//! Evaluation metrics. For now: the foot-skating ratio of GMD/OmniControl/Sketch2Anim.

pub mod skating;

pub use skating::foot_skating_ratio;
