//! Plausibility of the procedural mini-HumanML3D over a generated set of 228 clips
//! (12 per action), and its dataset layout.

use std::collections::{BTreeMap, BTreeSet};

use data_prep::synth::actions::{ACTIONS, Action};
use data_prep::synth::{Clip, FRAME_RANGE, SynthOptions, generate, split_of, synth};
use motion::quat::{cross, dot, norm, normalize, sub};
use motion::skeleton::{JOINTS, bone_lengths};

/// Fastest any joint may move (m/s): above elite sprint-punch hand speeds of ~10 m/s.
const MAX_JOINT_SPEED: f32 = 12.0;
/// Most a knee or elbow may flex (degrees between the two bones).
const MAX_FLEXION_DEG: f32 = 155.0;

fn clips() -> Vec<Clip> {
    (0..228).map(|i| generate(11, i)).collect()
}

fn angle_deg(a: [f32; 3], b: [f32; 3]) -> f32 {
    (dot(normalize(a), normalize(b)).clamp(-1.0, 1.0))
        .acos()
        .to_degrees()
}

#[test]
fn every_clip_is_physically_plausible() {
    let mut worst = BTreeMap::new();
    for (i, clip) in clips().iter().enumerate() {
        let name = format!("clip {i} ({})", clip.action.name());
        let j = &clip.joints;
        assert!(
            (FRAME_RANGE.0..=FRAME_RANGE.1).contains(&j.len()),
            "{name}: {} frames",
            j.len()
        );
        let rest = bone_lengths(&j[0]);
        let mut slide = 0.0f32;
        let mut speed = 0.0f32;
        for (t, pose) in j.iter().enumerate() {
            let lengths = bone_lengths(pose);
            for b in 1..JOINTS {
                assert!(
                    (lengths[b] - rest[b]).abs() <= 1e-5,
                    "{name} frame {t}: bone {b} length changes"
                );
            }
            let lowest = pose.iter().map(|p| p[1]).fold(f32::INFINITY, f32::min);
            assert!(
                lowest >= -0.01,
                "{name} frame {t}: joint below the floor at {lowest}"
            );
            if clip.planted[t].iter().any(|&p| p) {
                assert!(
                    lowest <= 0.01,
                    "{name} frame {t}: planted but lowest joint at {lowest}"
                );
            }
            // knees bend forward only and not past the limit; elbows within the limit
            let across = sub(pose[1], pose[2]);
            for (hip, knee, ankle) in [(1, 4, 7), (2, 5, 8)] {
                let (thigh, shin) = (sub(pose[knee], pose[hip]), sub(pose[ankle], pose[knee]));
                assert!(
                    angle_deg(thigh, shin) <= MAX_FLEXION_DEG,
                    "{name} frame {t}: knee {knee} over-flexed"
                );
                let bend = dot(cross(thigh, shin), normalize(across)) / (norm(thigh) * norm(shin));
                assert!(
                    bend >= -0.09,
                    "{name} frame {t}: knee {knee} hyperextended ({bend})"
                );
            }
            for (sh, el, wr) in [(16, 18, 20), (17, 19, 21)] {
                let a = angle_deg(sub(pose[el], pose[sh]), sub(pose[wr], pose[el]));
                assert!(
                    a <= MAX_FLEXION_DEG,
                    "{name} frame {t}: elbow {el} flexed {a}°"
                );
            }
            if t + 1 < j.len() {
                let next = &j[t + 1];
                for b in 0..JOINTS {
                    speed = speed.max(norm(sub(next[b], pose[b])) * 20.0);
                }
                for (side, feet) in [(0, [7, 10]), (1, [8, 11])] {
                    if clip.planted[t][side] && clip.planted[t + 1][side] {
                        for f in feet {
                            slide = slide.max(norm(sub(next[f], pose[f])));
                        }
                    }
                }
            }
        }
        assert!(
            slide < 0.01,
            "{name}: planted foot moves {slide} m in a frame"
        );
        assert!(
            speed <= MAX_JOINT_SPEED,
            "{name}: a joint moves at {speed} m/s"
        );
        let entry = worst.entry(clip.action.name()).or_insert((0.0f32, 0.0f32));
        entry.0 = entry.0.max(slide);
        entry.1 = entry.1.max(speed);
    }
    for (action, (slide, speed)) in worst {
        eprintln!(
            "{action:>15}: max planted-foot motion {:.2} mm/frame, max joint speed {speed:.2} m/s",
            slide * 1e3
        );
    }
}

#[test]
fn foot_skating_ratio_is_below_real_data() {
    let clips = clips();
    let ratios: Vec<f32> = clips
        .iter()
        .map(|c| eval::foot_skating_ratio(&c.joints))
        .collect();
    let mean = ratios.iter().sum::<f32>() / ratios.len() as f32;
    eprintln!(
        "foot skating ratio over {} clips: mean {mean:.4}, max {:.4}",
        ratios.len(),
        ratios.iter().fold(0.0f32, |a, &b| a.max(b))
    );
    assert!(mean < 0.05, "mean skating ratio {mean}");
}

#[test]
fn same_seed_same_clip_and_clips_of_one_action_differ() {
    let (a, b) = (generate(5, 23), generate(5, 23));
    assert_eq!(a.joints, b.joints);
    assert_eq!(a.params, b.params);
    assert_ne!(generate(6, 23).joints, a.joints);
    // 23 and 23 + 19 are the same action with different draws
    let c = generate(5, 23 + ACTIONS.len());
    assert_eq!(c.action, a.action);
    assert_ne!(c.params, a.params);
}

#[test]
fn actions_cover_the_library_and_every_split() {
    let words: BTreeSet<&str> = ACTIONS.iter().map(|a| a.word()).collect();
    assert!(words.len() >= 14, "{words:?}");
    let mut seen: BTreeMap<Action, BTreeSet<&str>> = BTreeMap::new();
    for i in 0..228 {
        seen.entry(ACTIONS[i % ACTIONS.len()])
            .or_default()
            .insert(split_of(i));
    }
    for action in ACTIONS {
        assert_eq!(seen[&action].len(), 3, "{action:?} in {:?}", seen[&action]);
    }
}

#[test]
fn synth_writes_the_humanml3d_layout() {
    let dir = tempfile::tempdir().unwrap();
    let ids = synth(&SynthOptions {
        out: dir.path().to_path_buf(),
        clips: 38,
        seed: 2,
        progress: false,
    })
    .unwrap();
    assert_eq!(ids.len(), 38);
    let joints = motion::io::read_joints(&dir.path().join("joints/000005.npy")).unwrap();
    assert_eq!(joints, generate(2, 5).joints);
    let text = std::fs::read_to_string(dir.path().join("texts/000005.txt")).unwrap();
    assert!(text.lines().count() >= 2);
    for line in text.lines() {
        let fields: Vec<&str> = line.split('#').collect();
        assert_eq!(fields.len(), 4, "{line}");
        assert_eq!(&fields[2..], ["0.0", "0.0"]);
        assert!(fields[1].split(' ').all(|t| t.contains('/')), "{line}");
    }
    let index = std::fs::read_to_string(dir.path().join("index.csv")).unwrap();
    assert!(index.starts_with(
        "id,action,word,caption,frames,seconds,split,side,body_size,start_x,start_z,key_frame,params"
    ));
    assert_eq!(index.lines().count(), 39);
    // one keypose row per caption line, the clip's key frame inside its feature frames
    let table = data::KeyposeTable::read(&dir.path().join(data::KEYPOSE_FILE)).unwrap();
    let captions: usize = (0..38)
        .map(|i| {
            std::fs::read_to_string(dir.path().join(format!("texts/{i:06}.txt")))
                .unwrap()
                .lines()
                .count()
        })
        .sum();
    assert_eq!(table.len(), captions);
    let clip = generate(2, 5);
    let entry = table.get("000005", 1).unwrap();
    assert_eq!(entry.frames, vec![clip.key.0]);
    assert!(clip.key.0 + 1 < clip.joints.len() && entry.window.1 < clip.joints.len());
    let split = |n: &str| {
        std::fs::read_to_string(dir.path().join(n))
            .unwrap()
            .lines()
            .count()
    };
    assert_eq!(
        split("train.txt") + split("val.txt") + split("test.txt"),
        38
    );
    assert_eq!(split("all.txt"), 38);
    assert_eq!(
        split("train_val.txt"),
        split("train.txt") + split("val.txt")
    );
}

#[test]
fn composites_know_where_their_second_action_starts() {
    for clip in clips() {
        let composite = matches!(clip.action, Action::WalkThenJump | Action::WalkThenTurn);
        assert_eq!(clip.second_action.is_some(), composite, "{:?}", clip.action);
        let Some(s) = clip.second_action else {
            continue;
        };
        assert!(
            s > 10 && s + 1 < clip.joints.len(),
            "{:?}: {s} of {}",
            clip.action,
            clip.joints.len()
        );
        // the walk moves the pelvis forward before s; a jump lifts it, a turn spins the hips after
        let pelvis = |t: usize| clip.joints[t][0];
        let walked = norm(sub(pelvis(s), pelvis(0)));
        assert!(
            walked > 0.5,
            "{:?}: walked {walked} m before frame {s}",
            clip.action
        );
    }
}
