//! Every metric against the official numpy code paths on small random inputs: the values of
//! `fixtures/conformance.json`, written by `fixtures/make_conformance.py` (see its header to
//! regenerate). FID agrees within 1e-4 relative, everything else within 1e-6, absolute below 1
//! and relative above (see [`deviation`]).

use std::sync::LazyLock;

use eval::{
    diversity, fid, jerk_curve, matching, mpjpe, multimodality, replicated, trajectory_errors,
    transition_jerk,
};
use motion::Pose;
use serde_json::Value;

static FIXTURE: LazyLock<Value> = LazyLock::new(|| {
    serde_json::from_str(include_str!("fixtures/conformance.json")).expect("conformance.json")
});

/// Tolerance of everything but FID.
const TOL: f64 = 1e-6;
/// Relative tolerance of FID (SciPy's `sqrtm` against the symmetric eigenvalue route).
const FID_TOL: f64 = 1e-4;

fn num(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

fn list(v: &Value) -> &[Value] {
    v.as_array().unwrap_or_else(|| panic!("not a list: {v}"))
}

fn nums(v: &Value) -> Vec<f64> {
    list(v).iter().map(num).collect()
}

/// The float32 the fixture's short decimals stand for (the Python side scores the same).
fn row(v: &Value) -> Vec<f32> {
    list(v).iter().map(|x| num(x) as f32).collect()
}

fn rows(v: &Value) -> Vec<Vec<f32>> {
    list(v).iter().map(row).collect()
}

/// `[T][J][C]` frames.
fn frames<const C: usize>(v: &Value) -> Vec<Vec<[f32; C]>> {
    list(v)
        .iter()
        .map(|f| {
            rows(f)
                .into_iter()
                .map(|p| p[..C].try_into().expect("C channels"))
                .collect()
        })
        .collect()
}

/// `[T][22][3]` poses.
fn poses(v: &Value) -> Vec<Pose> {
    frames::<3>(v)
        .into_iter()
        .map(|f| f.try_into().expect("22 joints"))
        .collect()
}

fn mask(v: &Value) -> Vec<Vec<bool>> {
    list(v)
        .iter()
        .map(|f| list(f).iter().map(|b| b.as_bool().expect("bool")).collect())
        .collect()
}

fn pairs(v: &Value) -> Vec<(usize, usize)> {
    list(v)
        .iter()
        .map(|p| {
            let p = list(p);
            let index = |x: &Value| x.as_u64().expect("index") as usize;
            (index(&p[0]), index(&p[1]))
        })
        .collect()
}

/// `|actual − expected| / max(1, |expected|)`: absolute for quantities below 1 (ratios,
/// errors in metres), relative above (distances of embeddings).
fn deviation(actual: f64, expected: f64) -> f64 {
    (actual - expected).abs() / expected.abs().max(1.0)
}

/// Checks `actual` against `expected` value by value and prints the largest deviation.
fn check(name: &str, actual: &[f64], expected: &[f64]) {
    assert_eq!(actual.len(), expected.len(), "{name}: lengths");
    let worst = actual
        .iter()
        .zip(expected)
        .map(|(a, e)| deviation(*a, *e))
        .fold(0.0, f64::max);
    eprintln!(
        "{name}: max deviation {worst:.3e} over {} values",
        actual.len()
    );
    assert!(
        worst <= TOL,
        "{name}: {actual:?} against {expected:?} (deviation {worst:e})"
    );
}

#[test]
fn fid_matches_scipy_sqrtm() {
    let cases = list(&FIXTURE["fid"]);
    assert_eq!(cases.len(), 2);
    for case in cases {
        let name = case["name"].as_str().expect("name");
        let expected = num(&case["expected"]);
        let actual = fid(&rows(&case["real"]), &rows(&case["generated"])).unwrap();
        let relative = (actual - expected).abs() / expected.abs();
        eprintln!("fid {name}: {actual} against {expected}, relative deviation {relative:.3e}");
        assert!(
            relative <= FID_TOL,
            "fid {name}: {actual} against {expected}"
        );
    }
}

/// The crate measures `|t − m|` directly and ranks ties in index order; the fixture's rows have
/// no near-ties and no identical vectors, where the expanded form (NaN, then 0 by
/// `nan_to_num`) and the unstable argsort could differ (asserted by the generator).
#[test]
fn matching_matches_the_expanded_distances_and_argsort() {
    let m = &FIXTURE["matching"];
    let group = m["group"].as_u64().expect("group") as usize;
    let got = matching(&rows(&m["text"]), &rows(&m["motion"]), group).unwrap();
    assert_eq!(got.pairs as u64, m["pairs"].as_u64().expect("pairs"));
    let mut actual = vec![got.matching_score];
    actual.extend(got.r_precision);
    let mut expected = vec![num(&m["matching_score"])];
    expected.extend(nums(&m["r_precision"]));
    check("matching score, R@1/2/3", &actual, &expected);
}

#[test]
fn diversity_and_multimodality_match_the_given_draws() {
    let d = &FIXTURE["diversity"];
    let value = diversity(&rows(&d["features"]), &pairs(&d["pairs"])).unwrap();
    check("diversity", &[value], &[num(&d["expected"])]);
    let m = &FIXTURE["multimodality"];
    let activations: Vec<Vec<Vec<f32>>> = list(&m["activations"]).iter().map(rows).collect();
    let value = multimodality(&activations, &pairs(&m["pairs"])).unwrap();
    check("multimodality", &[value], &[num(&m["expected"])]);
}

#[test]
fn replications_match_the_mean_and_ddof0_interval() {
    let r = &FIXTURE["replications"];
    let got = replicated(&nums(&r["values"])).unwrap();
    check(
        "replications mean, ci95",
        &[got.mean, got.ci95],
        &[num(&r["mean"]), num(&r["ci95"])],
    );
}

#[test]
fn skating_matches_uniform_filter1d() {
    let s = &FIXTURE["skating"];
    let ratio = eval::foot_skating_ratio(&poses(&s["joints"]));
    check(
        "foot skating ratio",
        &[ratio as f64],
        &[num(&s["expected"])],
    );
}

#[test]
fn control_matches_the_strict_trajectory_error() {
    let c = &FIXTURE["control"];
    let joints = &c["joints"];
    let cases = list(&c["cases"]);
    assert_eq!(cases.len(), 3);
    for case in cases {
        let name = case["name"].as_str().expect("name");
        let m = mask(&case["mask"]);
        // the official order: traj_fail_20cm, traj_fail_50cm, kps_fail_20cm, kps_fail_50cm, mean
        let flat = |e: eval::TrajectoryErrors| {
            [
                e.traj_fail_20cm,
                e.traj_fail_50cm,
                e.kps_fail_20cm,
                e.kps_fail_50cm,
                e.avg_err,
            ]
        };
        let e3 = trajectory_errors(&frames::<3>(joints), &frames::<3>(&case["hint"]), &m);
        check(
            &format!("control 3D {name}"),
            &flat(e3.unwrap()),
            &nums(&case["expected_3d"]),
        );
        // 2D: the first two channels, the same mask
        let e2 = trajectory_errors(&frames::<2>(joints), &frames::<2>(&case["hint"]), &m);
        check(
            &format!("control 2D {name}"),
            &flat(e2.unwrap()),
            &nums(&case["expected_2d"]),
        );
    }
}

#[test]
fn mpjpe_matches_the_root_aligned_formula() {
    let check_case = |name: &str, got: eval::Mpjpe, case: &Value| {
        check(
            &format!("mpjpe {name} per frame"),
            &got.per_frame,
            &nums(&case["per_frame"]),
        );
        check(
            &format!("mpjpe {name} mean"),
            &[got.mean],
            &[num(&case["mean"])],
        );
    };
    let c3 = &FIXTURE["mpjpe"]["3d"];
    check_case(
        "3D",
        mpjpe(&frames::<3>(&c3["gt"]), &frames::<3>(&c3["pred"])).unwrap(),
        c3,
    );
    let c2 = &FIXTURE["mpjpe"]["2d"];
    check_case(
        "2D",
        mpjpe(&frames::<2>(&c2["gt"]), &frames::<2>(&c2["pred"])).unwrap(),
        c2,
    );
}

#[test]
fn jerk_matches_the_third_difference_curves() {
    let j = &FIXTURE["jerk"];
    let windows: Vec<Vec<Pose>> = list(&j["windows"]).iter().map(poses).collect();
    for (i, (w, curve)) in windows.iter().zip(list(&j["curves"])).enumerate() {
        check(
            &format!("jerk curve of window {i}"),
            &jerk_curve(w),
            &nums(curve),
        );
    }
    assert_eq!(num(&j["reference"]), eval::HUMANML3D_JERK);
    let slices: Vec<&[Pose]> = windows.iter().map(Vec::as_slice).collect();
    let t = transition_jerk(&slices, num(&j["reference"])).unwrap();
    check("jerk mean curve", &t.curve, &nums(&j["mean_curve"]));
    check(
        "jerk PJ, AUJ",
        &[t.pj, t.auj],
        &[num(&j["pj"]), num(&j["auj"])],
    );
}
