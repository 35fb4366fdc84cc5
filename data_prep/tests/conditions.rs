//! Synthetic dataset → reader → keypose table → conditions → Burn batches, end to end.

use std::sync::Arc;

use burn::data::dataset::Dataset;
use burn::prelude::*;
use data::conditions::{ConditionMode, condition_stats};
use data::{
    ConditionBatch, ConditionBatcher, ConditionConfig, ConditionDataset, KEYPOSE_FILE,
    KeyposeTable, MotionDataset, Protocol, ReaderConfig, dataloader,
};
use motion::io::read_joints;

mod common;

fn dataset() -> tempfile::TempDir {
    common::prepared(76, 4)
}

fn values<const D: usize>(t: &Tensor<D>) -> Vec<f32> {
    t.clone().into_data().try_to_vec::<f32>().unwrap()
}

fn same(a: &ConditionBatch, b: &ConditionBatch) -> bool {
    a.names == b.names
        && values(&a.motion) == values(&b.motion)
        && values(&a.keypose_2d) == values(&b.keypose_2d)
        && values(&a.trajectory_3d) == values(&b.trajectory_3d)
        && values(&a.trajectory_mask) == values(&b.trajectory_mask)
        && values(&a.camera) == values(&b.camera)
}

#[test]
fn synthetic_keyposes_mark_the_action() {
    let dir = dataset();
    let root = dir.path();
    let table = KeyposeTable::read(&root.join(KEYPOSE_FILE)).unwrap();
    let index = std::fs::read_to_string(root.join("index.csv")).unwrap();
    let mut checked = 0;
    for line in index.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let (id, action, side) = (f[0], f[1], f[7]);
        let e = table
            .get(id, 0)
            .unwrap_or_else(|| panic!("{id} has no keypose row"));
        let joints = read_joints(&root.join(format!("new_joints/{id}.npy"))).unwrap();
        let k = e.frames[0];
        assert!(
            k < joints.len() && e.window.0 <= k && k < e.window.1 && e.window.1 <= joints.len()
        );
        // the keypose is the extreme of the action: kicking foot highest, jump apex, deepest squat
        let (joint, highest) = match (action, side) {
            ("kick", "left") => (10, true),
            ("kick", _) => (11, true),
            ("jump", _) => (0, true),
            ("squat", _) => (0, false),
            _ => continue,
        };
        let h: Vec<f32> = joints.iter().map(|p| p[joint][1]).collect();
        let extreme = if highest {
            h.iter().cloned().fold(f32::MIN, f32::max)
        } else {
            h.iter().cloned().fold(f32::MAX, f32::min)
        };
        assert!(
            (h[k] - extreme).abs() < 0.03,
            "{id} {action}: joint {joint} at key frame {k} is {:.3} m, extreme {extreme:.3} m",
            h[k]
        );
        checked += 1;
    }
    assert!(checked >= 12, "{checked} clips checked");
}

#[test]
fn batches_are_padded_masked_and_deterministic() {
    let dir = dataset();
    let device = model::device::Backend::from_env().unwrap().device();
    let reader = ReaderConfig::default();
    let data = Arc::new(MotionDataset::load(dir.path(), "train", &reader).unwrap());
    let keyposes = Arc::new(KeyposeTable::read(&dir.path().join(KEYPOSE_FILE)).unwrap());
    let config = ConditionConfig::default();
    let stats = condition_stats(&config, &data).unwrap();
    let loader = |seed: u64| {
        let ds =
            ConditionDataset::train(data.clone(), keyposes.clone(), config.clone(), seed).unwrap();
        let epoch = ds.epoch();
        (
            dataloader(
                ds,
                ConditionBatcher::new(stats.clone()),
                8,
                Some(seed),
                &device,
            ),
            epoch,
        )
    };
    let (a, epoch_a) = loader(9);
    let (b, _) = loader(9);
    let first_a: Vec<ConditionBatch> = a.iter().map(|r| r.unwrap()).collect();
    let first_b: Vec<ConditionBatch> = b.iter().map(|r| r.unwrap()).collect();
    assert_eq!(first_a.len(), data.segments.len().div_ceil(8));
    assert!(
        first_a.iter().zip(&first_b).all(|(x, y)| same(x, y)),
        "same seed, same batches"
    );
    let batch = &first_a[0];
    assert_eq!(batch.motion.dims(), [8, 40, 263]);
    assert_eq!(batch.joints.dims(), [8, 40, 22, 3]);
    assert_eq!(batch.keypose_2d.dims(), [8, 40, 22, 2]);
    assert_eq!(batch.camera.dims(), [8, 4]);
    assert!(values(&batch.frame_mask).iter().all(|&m| m == 1.0));
    // each item's keypose mask covers exactly the 22 joints of one end frame
    let km = values(&batch.keypose_mask);
    for (i, &kf) in batch.keypose_frames.iter().enumerate() {
        assert!(kf == 0 || kf == 39);
        let row: f32 = km[i * 40 * 22..(i + 1) * 40 * 22].iter().sum();
        assert_eq!(row, 22.0);
        assert!(
            km[(i * 40 + kf) * 22..(i * 40 + kf + 1) * 22]
                .iter()
                .all(|&m| m == 1.0)
        );
    }
    // a new epoch draws new conditions for the same seed
    epoch_a.set(1);
    let second: Vec<ConditionBatch> = a.iter().map(|r| r.unwrap()).collect();
    assert!(!same(&first_a[0], &second[0]));
    // a different seed shuffles differently
    let (c, _) = loader(10);
    let other: Vec<ConditionBatch> = c.iter().map(|r| r.unwrap()).collect();
    assert_ne!(other[0].names, first_a[0].names);

    // evaluation cases are fixed: built twice, identical; Cross covers one subset per sample
    let test = Arc::new(MotionDataset::load(dir.path(), "test", &reader).unwrap());
    let cross = ConditionDataset::eval(
        test.clone(),
        keyposes.clone(),
        config.clone(),
        Protocol::Cross,
        3,
    )
    .unwrap();
    assert_eq!(cross.len(), test.segments.len());
    for i in 0..cross.len() {
        assert_eq!(cross.item(i).unwrap(), cross.item(i).unwrap());
        let item = cross.item(i).unwrap();
        let joints: Vec<usize> = item.spec.trajectory.iter().map(|(j, _)| *j).collect();
        assert_eq!(joints, cross.cases()[i].joints);
        // evaluation keypose = the table's first candidate, so the window starts or ends there
        let seg = &test.segments[cross.cases()[i].sample];
        let k = keyposes
            .get(&test.motions[seg.motion].id, 0)
            .unwrap()
            .frames[0];
        if k + 40 <= seg.frames() || k >= 39 {
            assert_eq!(item.spec.start + item.spec.keypose, k, "{}", item.name);
        }
    }

    // the official variant: variable lengths, padded with zeros and masked
    let official = ConditionConfig::official();
    assert_eq!(official.mode, ConditionMode::Official);
    let ds = ConditionDataset::train(data.clone(), keyposes, official, 1).unwrap();
    let items: Vec<_> = (0..6).map(|i| ds.item(i).unwrap()).collect();
    let batch = burn::data::dataloader::batcher::Batcher::batch(
        &ConditionBatcher::new(stats),
        items.clone(),
        &device,
    );
    let n = items.iter().map(|i| i.features.len()).max().unwrap();
    assert_eq!(batch.motion.dims(), [6, n, 263]);
    let fm = values(&batch.frame_mask);
    let motion = values(&batch.motion);
    let tm = values(&batch.trajectory_mask);
    for (i, item) in items.iter().enumerate() {
        let len = item.features.len();
        assert_eq!(batch.lengths[i], len);
        for f in 0..n {
            assert_eq!(fm[i * n + f], (f < len) as u8 as f32);
            if f >= len {
                assert!(
                    motion[(i * n + f) * 263..(i * n + f + 1) * 263]
                        .iter()
                        .all(|&v| v == 0.0)
                );
                assert!(
                    tm[(i * n + f) * 22..(i * n + f + 1) * 22]
                        .iter()
                        .all(|&v| v == 0.0)
                );
            }
        }
        // the keypose frame is fully controlled in the hint
        let kf = item.conditions.keypose_frame;
        assert!(
            tm[(i * n + kf) * 22..(i * n + kf + 1) * 22]
                .iter()
                .all(|&v| v == 1.0)
        );
    }
}
