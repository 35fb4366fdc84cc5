//! The paper's side of its tables: the column names of each table and the published
//! HumanML3D rows of Tables 1 and A3.

use std::collections::BTreeMap;

use crate::shared::columns::Stat;

/// The columns of Tables 2 and A1.
pub const SIX_COLUMNS: [&str; 6] = [
    "fid",
    "foot_skating",
    "mpjpe_3d",
    "avg_err_3d",
    "matching_score",
    "r_precision_top3",
];

/// The columns of Table A2 (and Table 1): the 2D control columns join the 3D ones.
pub const EIGHT_COLUMNS: [&str; 8] = [
    "fid",
    "foot_skating",
    "mpjpe_2d",
    "mpjpe_3d",
    "avg_err_2d",
    "avg_err_3d",
    "matching_score",
    "r_precision_top3",
];

/// A paper row of published values in [`EIGHT_COLUMNS`] order, each with a CI of 0.
pub fn paper_row(values: [f64; 8]) -> BTreeMap<String, Stat> {
    EIGHT_COLUMNS
        .iter()
        .zip(values)
        .map(|(c, v)| (c.to_string(), Stat { mean: v, ci95: 0.0 }))
        .collect()
}

/// Table A3's rows: the report-name suffix `s2a evaluate` gives each, the row name and the
/// paper's HumanML3D values (Average, then Cross) in [`EIGHT_COLUMNS`] order.
pub const A3_ROWS: [(&str, &str, [[f64; 8]; 2]); 3] = [
    (
        "",
        "w/o inf. guidance",
        [
            [0.516, 0.108, 0.0361, 0.0498, 0.158, 0.227, 3.128, 0.769],
            [0.502, 0.107, 0.0357, 0.0493, 0.159, 0.225, 2.888, 0.815],
        ],
    ),
    (
        "_igfirst",
        "w/ 1st order grad.",
        [
            [0.520, 0.105, 0.0361, 0.0490, 0.102, 0.183, 3.093, 0.797],
            [0.596, 0.104, 0.0350, 0.0471, 0.0981, 0.184, 2.906, 0.801],
        ],
    ),
    (
        "_igsecond",
        "w/ 2nd order grad.",
        [
            [0.525, 0.103, 0.0360, 0.0478, 0.0867, 0.134, 3.077, 0.802],
            [0.577, 0.102, 0.0329, 0.0462, 0.0792, 0.132, 3.042, 0.796],
        ],
    ),
];

/// The control columns of the 2D tables' orderings (Tables 1, A2 and A3): key and label.
pub const CONTROL_COLUMNS: [(&str, &str); 4] = [
    ("mpjpe_2d", "MPJPE-2D"),
    ("mpjpe_3d", "MPJPE-3D"),
    ("avg_err_2d", "Avg.Err-2D"),
    ("avg_err_3d", "Avg.Err-3D"),
];

/// The row of the full method: the mapper with second-order inference guidance.
pub const OURS_ROW: &str = "Ours (mapper + 2nd-order inf. guidance)";

/// The paper's Table 1 (HumanML3D): each method's Average, then Cross values in
/// [`EIGHT_COLUMNS`] order.
pub const PAPER_TABLE_1: [(&str, [[f64; 8]; 2]); 4] = [
    (
        "Motion Retrieval",
        [
            [0.690, 0.0640, 0.0570, 0.0760, 0.290, 0.410, 4.060, 0.640],
            [0.103, 0.0668, 0.0549, 0.0730, 0.3071, 0.423, 3.405, 0.724],
        ],
    ),
    (
        "Lift-and-Control",
        [
            [0.979, 0.0885, 0.0537, 0.0712, 0.261, 0.340, 3.297, 0.752],
            [0.738, 0.101, 0.0505, 0.0671, 0.209, 0.283, 3.135, 0.778],
        ],
    ),
    (
        "Direct 2D-to-Motion",
        [
            [2.553, 0.112, 0.0403, 0.0552, 0.193, 0.275, 3.723, 0.687],
            [2.310, 0.123, 0.0403, 0.0555, 0.189, 0.266, 3.606, 0.709],
        ],
    ),
    (
        "Ours",
        [
            [0.525, 0.103, 0.0360, 0.0478, 0.0867, 0.134, 3.077, 0.802],
            [0.577, 0.102, 0.0329, 0.0462, 0.0792, 0.132, 3.042, 0.796],
        ],
    ),
];
