//! The storyboard format: the shipped examples parse with their defaults, spans resolve to clip
//! frames, and every kind of bad storyboard is refused naming the file, the frame and the field
//! (malformed JSON with its line and column).

use std::path::{Path, PathBuf};

use data::storyboard::{DEFAULT_FRAMES, Span, Storyboard, StoryboardError};
use serde_json::{Value, json};

fn examples() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/storyboards")
}

fn example(name: &str) -> Value {
    serde_json::from_str(&std::fs::read_to_string(examples().join(name)).unwrap()).unwrap()
}

/// The error of `board` as text, parsed as if read from `bad.json`.
fn refusal(board: &Value) -> String {
    let e = Storyboard::parse(&board.to_string(), Path::new("bad.json")).unwrap_err();
    e.to_string()
}

fn assert_names(message: &str, parts: &[&str]) {
    for p in parts {
        assert!(message.contains(p), "{p:?} missing from {message:?}");
    }
}

#[test]
fn the_examples_parse_with_their_defaults() {
    let mut count = 0;
    for entry in std::fs::read_dir(examples()).unwrap() {
        let path = entry.unwrap().path();
        let board = Storyboard::read(&path).unwrap_or_else(|e| panic!("{e}"));
        assert!(board.frames.len() >= 2, "{}", path.display());
        count += 1;
    }
    assert!(count >= 3, "at least three example storyboards");
    let board = Storyboard::read(&examples().join("walk_jump_sit.json")).unwrap();
    let actions: Vec<&str> = board.frames.iter().map(|f| f.action.as_str()).collect();
    assert_eq!(actions, ["walk", "jump", "sit"]);
    assert_eq!(board.frames[0].frames, DEFAULT_FRAMES);
    assert_eq!(board.frames[2].frames, 44);
    // the derived placement: the walk starts at its stroke, the jump's stroke leads into its
    // keypose, the sit starts from its keypose; 512 px span 2.5 m
    use data::storyboard::KeyposeAt;
    assert_eq!(board.frames[0].origin(), [120.0, 300.0]);
    assert_eq!(board.frames[1].origin(), board.frames[1].keypose["pelvis"]);
    let at: Vec<KeyposeAt> = board.frames.iter().map(|f| f.keypose_at()).collect();
    assert_eq!(at, [KeyposeAt::Start, KeyposeAt::End, KeyposeAt::Start]);
    assert_eq!(board.frames[0].canvas.pixels_per_metre(), 512.0 / 2.5);
    assert_eq!(board.frames[0].keypose.len(), 22);
    assert_eq!(
        board.frames[1].trajectories[0].span,
        Span::End { frames: 24 }
    );
    let known = ["walk".to_string(), "jump".to_string()];
    assert_eq!(board.unknown_actions(&known), vec![(2, "sit")]);
}

#[test]
fn spans_resolve_to_clip_frames() {
    assert_eq!(Span::Clip.range(40), Some((0, 39)));
    assert_eq!(Span::Start { frames: 10 }.range(40), Some((0, 9)));
    assert_eq!(Span::End { frames: 10 }.range(40), Some((30, 39)));
    assert_eq!(Span::Frames { first: 5, last: 5 }.range(40), Some((5, 5)));
    for bad in [
        Span::Start { frames: 0 },
        Span::Start { frames: 41 },
        Span::End { frames: 0 },
        Span::End { frames: 41 },
        Span::Frames {
            first: 30,
            last: 40,
        },
        Span::Frames { first: 9, last: 3 },
    ] {
        assert_eq!(bad.range(40), None, "{bad:?}");
    }
}

#[test]
fn bad_storyboards_name_the_frame_and_the_field() {
    let base = example("kick_punch.json");
    let with = |edit: &dyn Fn(&mut Value)| {
        let mut b = base.clone();
        edit(&mut b);
        refusal(&b)
    };
    let cases: Vec<(String, Vec<&str>)> = vec![
        (
            with(&|b| b["frames"][1]["keypose"]["left_hnad"] = json!([10.0, 10.0])),
            vec![
                "bad.json",
                "frame 1",
                "keypose.left_hnad",
                "unknown joint",
                "left_wrist",
            ],
        ),
        (
            with(&|b| b["frames"][0]["keypose"]["head"] = json!([600.0, 10.0])),
            vec!["frame 0", "keypose.head", "off the 512×512 canvas"],
        ),
        (
            with(&|b| b["frames"][0]["trajectories"][0]["points"] = json!([])),
            vec!["frame 0", "trajectories[0].points", "at least one point"],
        ),
        (
            with(&|b| b["frames"][0]["trajectories"][0]["points"][2] = json!([-1.0, 5.0])),
            vec!["trajectories[0].points[2]", "off the"],
        ),
        (
            with(&|b| {
                b["frames"][0]["trajectories"][0]["span"] =
                    json!({"frames": {"first": 30, "last": 45}})
            }),
            vec![
                "frame 0",
                "trajectories[0].span",
                "inside the clip's 40 frames",
            ],
        ),
        (
            with(&|b| b["frames"][1]["frames"] = json!(8)),
            vec!["frame 1", "frames", "at least 16 frames"],
        ),
        (
            with(&|b| b["frames"][1]["trajectories"][0]["joint"] = json!("tail")),
            vec!["frame 1", "trajectories[0].joint", "unknown joint \"tail\""],
        ),
        (
            with(&|b| b["frames"][0]["canvas"]["width"] = json!(0.0)),
            vec!["frame 0", "canvas", "positive size"],
        ),
        (
            with(&|b| b["frames"][0]["action"] = json!("  ")),
            vec!["frame 0", "action"],
        ),
        (
            with(&|b| {
                b["frames"][0]["trajectories_3d"] =
                    json!([{"joint": "pelvis", "points": [[0.0, 0.9, 0.0]], "span": "clip"}])
            }),
            vec!["trajectories_3d[0].points", "1 points for the 40 frames"],
        ),
        (
            with(&|b| b["frames"][0]["colour"] = json!("red")),
            vec!["bad.json:", "unknown field `colour`"],
        ),
        (
            refusal(&json!({"frames": []})),
            vec!["bad.json", "at least one frame"],
        ),
        (
            with(&|b| {
                b["frames"][0]["keypose"]
                    .as_object_mut()
                    .unwrap()
                    .retain(|k, _| k != "pelvis")
            }),
            vec!["frame 0", "keypose", "needs its pelvis"],
        ),
        (
            with(&|b| {
                b["frames"][1]["camera"] = json!({"pitch_deg": 10, "yaw_deg": 0, "scale": 0})
            }),
            vec!["frame 1", "camera", "scale > 0"],
        ),
        (
            with(&|b| b["frames"][0]["canvas"]["pixels_per_metre"] = json!(-3)),
            vec!["frame 0", "canvas.pixels_per_metre", "positive"],
        ),
        (
            with(&|b| b["frames"][0]["origin"] = json!([-5, 10])),
            vec!["frame 0", "origin", "off the 512×512 canvas"],
        ),
    ];
    for (message, parts) in &cases {
        assert_names(message, parts);
    }
}

#[test]
fn malformed_json_and_non_finite_numbers_give_line_and_column() {
    let text = "{\n  \"frames\": [\n    {\"action\": \"walk\", \"canvas\": {\"width\": 512, \"height\": NaN}}\n  ]\n}";
    // the NaN token's own line and 1-based column
    let nan_column = text.lines().nth(2).unwrap().find("NaN").unwrap() + 1;
    match Storyboard::parse(text, Path::new("nan.json")) {
        Err(StoryboardError::Json { line, column, .. }) => {
            assert_eq!((line, column), (3, nan_column))
        }
        other => panic!("{other:?}"),
    }
    let e = Storyboard::parse("{\"frames\": [", Path::new("cut.json")).unwrap_err();
    assert_names(&e.to_string(), &["cut.json:1:"]);
    let missing = Storyboard::read(Path::new("/nowhere/board.json")).unwrap_err();
    assert_names(
        &missing.to_string(),
        &["/nowhere/board.json", "cannot read"],
    );
}

#[test]
fn the_schema_lists_exactly_the_fields_the_parser_reads() {
    let schema: Value = serde_json::from_str(
        &std::fs::read_to_string(examples().join("../../docs/storyboard.schema.json")).unwrap(),
    )
    .unwrap();
    let board = Storyboard::read(&examples().join("kick_punch.json")).unwrap();
    let frame = serde_json::to_value(&board.frames[0]).unwrap();
    let fields = |v: &Value| {
        let mut k: Vec<String> = v.as_object().unwrap().keys().cloned().collect();
        k.sort();
        k
    };
    assert_eq!(
        fields(&schema["$defs"]["frame"]["properties"]),
        fields(&frame)
    );
    let joints = schema["$defs"]["frame"]["properties"]["keypose"]["propertyNames"]["enum"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap().to_string())
        .collect::<Vec<_>>();
    assert_eq!(joints, motion::skeleton::JOINT_NAMES.map(String::from));
}
