//! Benchmarks of the data side: `process_file`, `recover_from_ric`, `prepare`, `synth`, the
//! condition pipeline and the text encoder.

use std::time::Instant;

use anyhow::Result;
use data_prep::{PrepareOptions, SynthOptions, prepare, synth};
use motion::{FEET_THRESHOLD, Skeleton, process_file, recover_from_ric};

use super::timer::{Measurement, time_per_call};

/// A 170-frame procedural clip: the first walking clip of seed 0 played forward then backward.
fn walk_170() -> Vec<motion::Pose> {
    let clip = data_prep::synth::generate(0, 0).joints;
    let period = 2 * clip.len() - 2;
    (0..170)
        .map(|t| t % period)
        .map(|p| clip[if p < clip.len() { p } else { period - p }])
        .collect()
}

/// `process_file` on one 170-frame clip, on one thread.
pub fn bench_process_file() -> Vec<Measurement> {
    let clip = walk_170();
    let target = Skeleton::default();
    let s = time_per_call(20, 3.0, || {
        std::hint::black_box(
            process_file(std::hint::black_box(&clip), &target, FEET_THRESHOLD).expect("valid clip"),
        );
    });
    vec![
        Measurement {
            name: "process_file_170_frames_1_thread".into(),
            value: s.median * 1e3,
            unit: "ms",
        },
        Measurement {
            name: "process_file_170_frames_1_thread_fastest".into(),
            value: s.min * 1e3,
            unit: "ms",
        },
    ]
}

/// Plain `recover_from_ric` on one 169-row clip.
pub fn bench_recover() -> Vec<Measurement> {
    let clip = walk_170();
    let rows = process_file(&clip, &Skeleton::default(), FEET_THRESHOLD).expect("valid clip");
    let s = time_per_call(20, 1.0, || {
        std::hint::black_box(recover_from_ric(std::hint::black_box(&rows)));
    });
    vec![Measurement {
        name: "recover_from_ric_169_rows".into(),
        value: s.median * 1e6,
        unit: "us",
    }]
}

/// `prepare` of 400 procedural clips (2–8 s) on all cores, with and without mirroring.
pub fn bench_prepare() -> Result<Vec<Measurement>> {
    let dir = tempfile::tempdir()?;
    let clips = 400;
    synth(&SynthOptions {
        out: dir.path().to_path_buf(),
        clips,
        seed: 7,
        progress: false,
    })?;
    let mut out = Vec::new();
    for (mirror, name) in [
        (false, "prepare_clips_per_s_all_cores"),
        (true, "prepare_mirror_clips_per_s_all_cores"),
    ] {
        let opts = PrepareOptions {
            mirror,
            force: true,
            progress: false,
            ..PrepareOptions::new(dir.path())
        };
        let t = Instant::now();
        let summary = prepare(&opts)?;
        let s = t.elapsed().as_secs_f64();
        out.push(Measurement {
            name: name.into(),
            value: summary.processed() as f64 / s,
            unit: "clips/s",
        });
    }
    out.push(Measurement {
        name: "prepare_threads".into(),
        value: rayon::current_num_threads() as f64,
        unit: "threads",
    });
    Ok(out)
}

/// `synth` of 2,000 clips (joints, texts, splits, manifest) on all cores.
pub fn bench_synth() -> Result<Vec<Measurement>> {
    let dir = tempfile::tempdir()?;
    let t = Instant::now();
    synth(&SynthOptions {
        out: dir.path().to_path_buf(),
        clips: 2000,
        seed: 1,
        progress: false,
    })?;
    let s = t.elapsed().as_secs_f64();
    Ok(vec![
        Measurement {
            name: "synth_2000_clips".into(),
            value: s,
            unit: "s",
        },
        Measurement {
            name: "synth_clips_per_s_all_cores".into(),
            value: 2000.0 / s,
            unit: "clips/s",
        },
    ])
}

/// The data pipeline on 400 procedural clips: loading the train split, building one epoch of
/// paper-mode training items (window, conditions, augmented 2D view) on one thread, and
/// batching them (64 per batch) into Flex tensors.
pub fn bench_conditions() -> Result<Vec<Measurement>> {
    use burn::data::dataloader::batcher::Batcher;
    use data::conditions::condition_stats;
    use data::{ConditionBatcher, ConditionConfig, ConditionDataset, KeyposeTable};
    use std::sync::Arc;

    let dir = tempfile::tempdir()?;
    synth(&SynthOptions {
        out: dir.path().to_path_buf(),
        clips: 400,
        seed: 3,
        progress: false,
    })?;
    prepare(&PrepareOptions {
        progress: false,
        ..PrepareOptions::new(dir.path())
    })?;
    let t = Instant::now();
    let data = data::MotionDataset::load(dir.path(), "train", &data::ReaderConfig::default())?;
    let load_s = t.elapsed().as_secs_f64();
    let motions = data.motions.len();
    let keyposes = KeyposeTable::read(&dir.path().join(data::KEYPOSE_FILE))?;
    let config = ConditionConfig::default();
    let stats = condition_stats(&config, &data)?;
    let ds = ConditionDataset::train(Arc::new(data), Arc::new(keyposes), config, 0)?;
    let n = ds.cases().len();
    let t = Instant::now();
    let items = (0..n)
        .map(|i| ds.item(i))
        .collect::<data::Result<Vec<_>>>()?;
    let item_s = t.elapsed().as_secs_f64();
    let device = model::device::Backend::from_env()?.device();
    let batcher = ConditionBatcher::new(stats);
    let t = Instant::now();
    let batches: Vec<_> = items
        .chunks(64)
        .map(|c| batcher.batch(c.to_vec(), &device))
        .collect();
    let batch_s = t.elapsed().as_secs_f64();
    Ok(vec![
        Measurement {
            name: "dataset_load_motions_per_s_all_cores".into(),
            value: motions as f64 / load_s,
            unit: "motions/s",
        },
        Measurement {
            name: "condition_items_per_s_1_thread".into(),
            value: n as f64 / item_s,
            unit: "items/s",
        },
        Measurement {
            name: "condition_batches_of_64_per_s".into(),
            value: batches.len() as f64 / batch_s,
            unit: "batches/s",
        },
    ])
}

/// The default text encoder (all-MiniLM-L6-v2, Candle on the CPU): texts per second for
/// batches of 1 and 64 simplified texts, and the embedding cache's hit path.
pub fn bench_text() -> Result<Vec<Measurement>> {
    use text::{EmbeddingCache, SentenceBert, TextEncoder};
    let encoder = SentenceBert::load(&text::default_model_dir())?;
    let words = [
        "walks",
        "runs",
        "jumps",
        "kicks",
        "punches",
        "waves",
        "bows",
        "squats",
        "raises",
        "throws",
        "kneels",
        "turns",
        "sidesteps",
        "sits",
        "stands",
        "dances",
    ];
    let texts: Vec<String> = (0..64)
        .map(|i| {
            format!(
                "a person {} {}",
                words[i % 16],
                ["", "slowly", "quickly", "twice"][i / 16]
            )
        })
        .map(|t| t.trim_end().to_string())
        .collect();
    let refs: Vec<&str> = texts.iter().map(String::as_str).collect();
    let mut k = 0;
    let single = time_per_call(20, 3.0, || {
        encoder.encode(&refs[k % 64..k % 64 + 1]).expect("encode");
        k += 1;
    });
    let batch = time_per_call(20, 6.0, || {
        encoder.encode(&refs).expect("encode");
    });
    let dir = tempfile::tempdir()?;
    let mut cache = EmbeddingCache::open(dir.path(), &encoder)?;
    cache.lookup(&refs, &encoder)?;
    let hits = time_per_call(20, 1.0, || {
        cache.lookup(&refs, &encoder).expect("cached");
    });
    Ok(vec![
        Measurement {
            name: "text_encode_batch_1_texts_per_s".into(),
            value: 1.0 / single.median,
            unit: "texts/s",
        },
        Measurement {
            name: "text_encode_batch_64_texts_per_s".into(),
            value: 64.0 / batch.median,
            unit: "texts/s",
        },
        Measurement {
            name: "text_cache_hit_lookups_per_s".into(),
            value: 64.0 / hits.median,
            unit: "texts/s",
        },
    ])
}
