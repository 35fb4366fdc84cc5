//! Evaluation metrics on plain arrays (no networks, f64 accumulation):
//!
//! - [`skating`]: the foot-skating ratio of GMD/OmniControl/Sketch2Anim;
//! - [`control`]: root-aligned MPJPE (3D/2D) and the trajectory Avg.Err with failure rates;
//! - [`retrieval`]: matching score and R-precision, Diversity, MultiModality, replications;
//! - [`ranking`]: TMR's retrieval protocols (R@k and median rank, both directions);
//! - [`interval`]: intervals over replications or seeds (the official 1.96·σ/√n and Student's
//!   t) and the verdict they give an ordering (holds, tie, fails);
//! - [`fid`]: the Fréchet distance of two embedding sets, robust to rank-deficient covariances;
//! - [`jerk`]: FlowMDM's transition jerk curve, PJ and AUJ;
//! - [`speed`]: the root-relative joint speed (how much a motion moves);
//! - [`error`]: why a metric cannot be computed (an empty mask is an error, never a 0).

pub mod control;
pub mod error;
pub mod fid;
pub mod interval;
pub mod jerk;
pub mod ranking;
pub mod retrieval;
pub mod skating;
pub mod speed;

pub use control::{Mpjpe, TrajectoryErrors, mpjpe, trajectory_errors};
pub use error::MetricError;
pub use fid::fid;
pub use interval::{IntervalMethod, Replicated, Verdict, replicated, replicated_with};
pub use jerk::{HUMANML3D_JERK, TransitionJerk, jerk_curve, transition_jerk};
pub use ranking::{
    RankScores, Retrieval, retrieval, retrieval_in_groups, retrieval_with_threshold,
};
pub use retrieval::{Matching, diversity, draw_pairs, matching, multimodality};
pub use skating::{foot_skating_ratio, foot_skating_ratio_at};
pub use speed::{root_relative_speed, root_speed};
