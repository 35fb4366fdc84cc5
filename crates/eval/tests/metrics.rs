//! The metrics on small inputs computed by hand.

use eval::{
    MetricError, diversity, draw_pairs, matching, mpjpe, multimodality, replicated,
    trajectory_errors,
};

/// Equal to f32 input precision.
fn close(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-6
}

#[test]
fn mpjpe_aligns_the_roots_and_averages_joints_then_frames() {
    let gt = vec![
        vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]],
        vec![[2.0, 0.0, 0.0], [2.0, 1.0, 0.0]],
    ];
    // frame 0: the root moved by (5, 5, 5) and the second joint by (0, 0, 1) relative to it;
    // frame 1: the same pose translated, so 0
    let pred = vec![
        vec![[5.0, 5.0, 5.0], [5.0, 5.0, 6.0]],
        vec![[-1.0, 3.0, 7.0], [-1.0, 4.0, 7.0]],
    ];
    let m = mpjpe(&gt, &pred).unwrap();
    let frame0 = 2f64.sqrt() / 2.0;
    assert!(
        close(m.per_frame[0], frame0) && close(m.per_frame[1], 0.0),
        "{m:?}"
    );
    assert!(close(m.mean, frame0 / 2.0));
    // 2D works the same way
    let gt2 = vec![vec![[0.0, 0.0], [3.0, 0.0]]];
    let pred2 = vec![vec![[1.0, 1.0], [1.0, 5.0]]];
    assert!(close(mpjpe(&gt2, &pred2).unwrap().mean, 5.0 / 2.0));
    assert_eq!(
        mpjpe::<3>(&[], &[]).unwrap_err(),
        MetricError::Empty {
            what: "mpjpe frames"
        }
    );
    assert!(matches!(
        mpjpe(&gt, &pred[..1]).unwrap_err(),
        MetricError::Mismatch {
            left: 2,
            right: 1,
            ..
        }
    ));
}

#[test]
fn trajectory_errors_count_only_controlled_entries() {
    let joints = vec![
        vec![[0.1, 0.0, 0.0], [0.0, 0.3, 0.0]],
        vec![[0.0, 0.0, 0.6], [9.0, 9.0, 9.0]],
    ];
    let hint = vec![vec![[0.0; 3]; 2]; 2];
    let mask = vec![vec![true, true], vec![true, false]];
    let e = trajectory_errors(&joints, &hint, &mask).unwrap();
    assert!(close(e.avg_err, (0.1 + 0.3 + 0.6) / 3.0), "{e:?}");
    assert_eq!([e.traj_fail_20cm, e.traj_fail_50cm], [1.0, 1.0]);
    assert!(close(e.kps_fail_20cm, 2.0 / 3.0) && close(e.kps_fail_50cm, 1.0 / 3.0));
    // within 20 cm everywhere: no failure
    let near = vec![vec![[0.1, 0.0, 0.0], [0.0, 0.15, 0.0]]];
    let e = trajectory_errors(&near, &hint[..1], &mask[..1]).unwrap();
    assert_eq!([e.traj_fail_20cm, e.kps_fail_20cm], [0.0, 0.0]);
    let none = vec![vec![false, false]; 2];
    assert_eq!(
        trajectory_errors(&joints, &hint, &none).unwrap_err(),
        MetricError::Empty {
            what: "control mask"
        }
    );
}

#[test]
fn matching_ranks_within_consecutive_groups_and_drops_the_remainder() {
    let v = |x: f32| vec![x];
    let text = vec![v(0.0), v(10.0), v(0.0), v(10.0), v(99.0)];
    let motion = vec![v(1.0), v(11.0), v(10.0), v(0.0), v(0.0)];
    let m = matching(&text, &motion, 2).unwrap();
    // group 0: each text's own motion is nearest; group 1: each is second; row 4 is dropped
    assert_eq!(m.pairs, 4);
    assert!(
        close(m.matching_score, (1.0 + 1.0 + 10.0 + 10.0) / 4.0),
        "{m:?}"
    );
    assert_eq!(m.r_precision, [0.5, 1.0, 1.0]);
    // identical vectors: distance 0 (the expanded form would give NaN), ties in index order
    let same = vec![v(1.0); 2];
    let m = matching(&same, &same, 2).unwrap();
    assert_eq!(m.matching_score, 0.0);
    assert_eq!(m.r_precision, [0.5, 1.0, 1.0]);
    assert!(matches!(
        matching(&text[..1], &motion[..1], 2).unwrap_err(),
        MetricError::Empty { .. }
    ));
}

#[test]
fn diversity_and_multimodality_average_the_given_pairs() {
    let f = vec![vec![0.0, 0.0], vec![3.0, 4.0], vec![6.0, 8.0]];
    assert!(close(diversity(&f, &[(0, 1), (0, 2)]).unwrap(), 7.5));
    assert_eq!(
        diversity(&f, &[(0, 3)]).unwrap_err(),
        MetricError::Index {
            what: "diversity pairs",
            index: 3,
            len: 3
        }
    );
    let a = vec![
        vec![vec![0.0], vec![1.0], vec![3.0]],
        vec![vec![0.0], vec![0.0], vec![4.0]],
    ];
    assert!(close(
        multimodality(&a, &[(0, 1), (1, 2)]).unwrap(),
        (1.5 + 2.0) / 2.0
    ));
}

#[test]
fn pairs_are_drawn_without_replacement_and_repeat_per_seed() {
    let pairs = draw_pairs(50, 20, 7).unwrap();
    assert_eq!(pairs.len(), 20);
    assert_eq!(pairs, draw_pairs(50, 20, 7).unwrap());
    assert_ne!(pairs, draw_pairs(50, 20, 8).unwrap());
    for side in [0, 1] {
        let mut idx: Vec<usize> = pairs
            .iter()
            .map(|p| if side == 0 { p.0 } else { p.1 })
            .collect();
        assert!(idx.iter().all(|&i| i < 50), "{idx:?}");
        idx.sort_unstable();
        idx.dedup();
        assert_eq!(idx.len(), 20, "side {side} repeats an index");
    }
    // the two sides are drawn independently, not the same permutation
    assert!(pairs.iter().any(|(i, j)| i != j));
    // all of a set: each side is a permutation of it
    let all = draw_pairs(30, 30, 1).unwrap();
    let mut first: Vec<usize> = all.iter().map(|p| p.0).collect();
    first.sort_unstable();
    assert_eq!(first, (0..30).collect::<Vec<_>>());
    assert_eq!(draw_pairs(0, 0, 1).unwrap(), vec![]);
    assert_eq!(
        draw_pairs(30, 31, 1).unwrap_err(),
        MetricError::TooFew {
            what: "index pairs",
            wanted: 31,
            available: 30
        }
    );
    assert_eq!(
        draw_pairs(30, 31, 1).unwrap_err().to_string(),
        "index pairs: 31 distinct draws asked of only 30 entries"
    );
}

#[test]
fn replications_give_the_mean_and_a_ddof0_confidence_interval() {
    let r = replicated(&[1.0, 2.0, 3.0, 4.0]).unwrap();
    assert!(close(r.mean, 2.5));
    assert!(close(r.ci95, 1.96 * 1.25f64.sqrt() / 2.0), "{r:?}");
    assert!(replicated(&[]).is_err());
}

#[test]
fn fid_matches_the_closed_forms_and_survives_rank_deficiency() {
    let col = |v: &[f32]| v.iter().map(|x| vec![*x]).collect::<Vec<_>>();
    // 1-D: (1 − 3)² + 2 + 8 − 2·√(2·8)
    assert!(close(
        eval::fid(&col(&[0.0, 2.0]), &col(&[1.0, 5.0])).unwrap(),
        6.0
    ));
    // 2-D, diagonal covariances 4/3 and 16/3: |(1, 1)|² + Σ (√(4/3) − √(16/3))²
    let real = vec![
        vec![0.0, 0.0],
        vec![2.0, 0.0],
        vec![0.0, 2.0],
        vec![2.0, 2.0],
    ];
    let doubled: Vec<Vec<f32>> = real
        .iter()
        .map(|r| r.iter().map(|x| 2.0 * x).collect())
        .collect();
    assert!(close(eval::fid(&real, &doubled).unwrap(), 2.0 + 8.0 / 3.0));
    assert!(eval::fid(&real, &real).unwrap().abs() < 1e-9);
    // three samples in five dimensions: singular covariances, still finite and ≥ 0
    let a: Vec<Vec<f32>> = (0..3)
        .map(|i| (0..5).map(|j| ((i * 5 + j) as f32 * 0.7).sin()).collect())
        .collect();
    let b: Vec<Vec<f32>> = (0..3)
        .map(|i| (0..5).map(|j| ((i * 5 + j) as f32 * 1.3).cos()).collect())
        .collect();
    let f = eval::fid(&a, &b).unwrap();
    assert!(f.is_finite() && f > 0.0, "{f}");
    // √ of the zero eigenvalues' rounding (~1e-17) leaves a few 1e-9
    assert!(eval::fid(&a, &a).unwrap().abs() < 1e-6);
    assert!(eval::fid(&a[..1], &b).is_err());
}

/// A clip of `frames` rest poses whose joint 5 moves along x as `scale · t³`.
fn cubic(frames: usize, scale: f32) -> Vec<motion::Pose> {
    (0..frames)
        .map(|t| {
            let mut p = [[0.0f32; 3]; 22];
            p[5][0] = scale * (t as f32).powi(3);
            p
        })
        .collect()
}

#[test]
fn jerk_is_the_third_difference_peak_and_area_against_the_reference() {
    // the third difference of t³ is 6 on every frame
    let curve = eval::jerk_curve(&cubic(10, 0.001));
    assert_eq!(curve.len(), 7);
    assert!(curve.iter().all(|&j| close(j, 0.006)), "{curve:?}");
    assert!(eval::jerk_curve(&cubic(10, 0.0)).iter().all(|&j| j == 0.0));
    let (moving, still) = (cubic(10, 0.001), cubic(10, 0.0));
    let t = eval::transition_jerk(&[&moving, &still], 0.001).unwrap();
    assert!(close(t.pj, 0.003));
    assert!(close(t.auj, 7.0 * 0.002), "{t:?}");
    assert!(eval::transition_jerk(&[], 0.0).is_err());
    assert!(eval::transition_jerk(&[&moving, &moving[..9]], 0.0).is_err());
}

#[test]
fn root_relative_speed_ignores_the_root_and_averages_joints_and_steps() {
    // joint 1 moves 0.1 m per frame relative to the root, the others ride with the root, which
    // itself glides 1 m per frame
    let clip: Vec<motion::Pose> = (0..3)
        .map(|t| {
            let mut p = [[t as f32, 0.0, 0.0]; 22];
            p[1][1] = 0.1 * t as f32;
            p
        })
        .collect();
    let v = eval::root_relative_speed(&clip, 20.0);
    assert!(close(v, 20.0 * 0.1 / 21.0), "{v}");
    assert_eq!(eval::root_relative_speed(&clip[..1], 20.0), 0.0);
}
