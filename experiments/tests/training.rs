//! The training loop on a micro VAE over a small procedural dataset: learning happens, resume
//! is exact, a NaN stops the run and keeps the last good checkpoint, a torn or garbled last
//! checkpoint falls back to the previous one, one seed writes the same checkpoint bytes, and a
//! run directory is locked while it is open.

use std::sync::Arc;

use anyhow::Result;
use burn::prelude::*;
use data::{MotionDataset, ReaderConfig};
use data_prep::{PrepareOptions, SynthOptions, prepare, synth};
use experiments::shared::config::{DataSection, TrainConfig};
use experiments::shared::motions::MotionSampler;
use experiments::train::vae::VaeObjective;
use experiments::train::{
    clip::clip_global_norm,
    objective::{Objective, StepLoss},
    run_dir::RunDir,
    schedule::learning_rate,
    trainer::Trainer,
};
use model::{
    FeatureNorm, MotionVae, MotionVaeConfig, NormPlacement, TransformerShape, VaeLossConfig,
};

/// The device generator is process-wide: tests that check exact numbers run one at a time.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn dataset() -> (tempfile::TempDir, Arc<MotionDataset>, Arc<MotionDataset>) {
    let dir = tempfile::tempdir().unwrap();
    synth(&SynthOptions {
        out: dir.path().to_path_buf(),
        clips: 40,
        seed: 3,
        progress: false,
    })
    .unwrap();
    prepare(&PrepareOptions {
        progress: false,
        ..PrepareOptions::new(dir.path())
    })
    .unwrap();
    let r = ReaderConfig::default();
    let train = Arc::new(MotionDataset::load(dir.path(), "train", &r).unwrap());
    let val = Arc::new(MotionDataset::load(dir.path(), "test", &r).unwrap());
    (dir, train, val)
}

fn section() -> DataSection {
    DataSection {
        crop_min_frames: 20,
        crop_max_frames: 24,
        ..DataSection::default()
    }
}

fn vae_config() -> MotionVaeConfig {
    MotionVaeConfig {
        max_positions: 32,
        transformer: TransformerShape {
            d_model: 16,
            d_ff: 32,
            heads: 2,
            layers: 3,
            dropout: 0.1,
            norm: NormPlacement::Post,
        },
        ..MotionVaeConfig::default()
    }
}

fn train_config(steps: usize) -> TrainConfig {
    TrainConfig {
        steps,
        batch_size: 4,
        lr: 2e-3,
        warmup_steps: 2,
        val_every: 3,
        val_batches: 1,
        checkpoint_every: 3,
        ..TrainConfig::default()
    }
}

fn objective(train: &Arc<MotionDataset>, val: &Arc<MotionDataset>, dev: &Device) -> VaeObjective {
    let sampler = MotionSampler::new(train.clone(), &section(), 11);
    let val_sampler = MotionSampler::new(val.clone(), &section(), 11);
    VaeObjective {
        train: sampler,
        val: val_sampler.fixed_batches(4, 4, dev),
        norm: FeatureNorm::new(&train.stats.mean, &train.stats.std, dev),
        loss: VaeLossConfig::default(),
        batch_size: 4,
        seed: 11,
    }
}

fn trainer(steps: usize, ad: &Device) -> Trainer {
    Trainer {
        config: train_config(steps),
        seed: 11,
        resume: false,
        stop_after: None,
        progress: false,
        device: ad.clone(),
        devices: Vec::new(),
    }
}

fn params(m: &MotionVae) -> Vec<f32> {
    let mut out = Vec::new();
    for p in [
        m.embedding.weight.val().into_data(),
        m.positions.val().into_data(),
        m.head.weight.val().into_data(),
    ] {
        out.extend(p.try_to_vec::<f32>().unwrap());
    }
    out
}

/// The micro VAE objective on a fresh dataset, its devices and an empty runs folder.
struct Setup {
    _data: tempfile::TempDir,
    dev: Device,
    ad: Device,
    obj: VaeObjective,
    runs: tempfile::TempDir,
}

fn setup() -> Setup {
    let (data, train, val) = dataset();
    let dev = Device::flex();
    let ad = dev.clone().autodiff();
    let obj = objective(&train, &val, &dev);
    Setup {
        _data: data,
        dev,
        ad,
        obj,
        runs: tempfile::tempdir().unwrap(),
    }
}

impl Setup {
    /// The run `runs/name` of `trainer`, from weights drawn with seed 5.
    fn train(
        &self,
        name: &str,
        trainer: Trainer,
    ) -> (
        Result<experiments::train::trainer::TrainOutcome<MotionVae>>,
        RunDir,
    ) {
        self.dev.seed(5);
        let run = RunDir::create(&self.runs.path().join(name)).unwrap();
        let out = trainer.run(&self.obj, vae_config().init(&self.ad), &run, "vae");
        (out, run)
    }

    /// `train` resumed by a fresh trainer of `steps` (weights drawn with another seed).
    fn resume(
        &self,
        run: &RunDir,
        steps: usize,
    ) -> Result<experiments::train::trainer::TrainOutcome<MotionVae>> {
        self.dev.seed(12345);
        let mut t = trainer(steps, &self.ad);
        t.resume = true;
        t.run(&self.obj, vae_config().init(&self.ad), run, "vae")
    }
}

#[test]
fn resume_after_n_steps_equals_an_uninterrupted_run_bit_for_bit() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let s = setup();
    let full = s.train("whole", trainer(8, &s.ad)).0.unwrap();
    assert_eq!(full.steps, 8);
    assert_eq!(full.metrics.rows.len(), 8);

    let mut first = trainer(8, &s.ad);
    first.stop_after = Some(4);
    let (part, split) = s.train("split", first);
    assert_eq!(part.unwrap().steps, 4);
    assert!(split.model_file().is_file());
    // a fresh process would start from other random weights: resume must load them
    let rest = s.resume(&split, 8).unwrap();
    assert_eq!(rest.steps, 8);

    let losses =
        |t: &experiments::train::table::Table| t.rows.iter().map(|r| r[2]).collect::<Vec<_>>();
    assert_eq!(
        losses(&full.metrics),
        losses(&rest.metrics),
        "losses differ after resume"
    );
    assert_eq!(full.validation.rows, rest.validation.rows);
    assert_eq!(
        params(&full.model),
        params(&rest.model),
        "weights differ after resume"
    );
    for f in ["metrics.csv", "validation.csv", "loss.png", "train.log"] {
        assert!(split.path.join(f).is_file(), "{f}");
    }
    let csv = std::fs::read_to_string(split.path.join("metrics.csv")).unwrap();
    assert_eq!(csv.lines().count(), 9, "{csv}");
    assert!(csv.starts_with("step,lr,loss,features,joints,kl,velocity,foot_contact,grad_norm"));
}

#[test]
fn training_lowers_the_validation_loss() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let (_d, train, val) = dataset();
    let dev = Device::flex();
    let ad = dev.clone().autodiff();
    dev.seed(5);
    let obj = objective(&train, &val, &dev);
    let runs = tempfile::tempdir().unwrap();
    let run = RunDir::create(runs.path()).unwrap();
    let mut t = trainer(60, &ad);
    t.config.val_every = 20;
    t.config.checkpoint_every = 60;
    t.config.warmup_steps = 3;
    let model = vae_config().init(&ad);
    let before = obj.validate(&model.valid(), 0).unwrap()[0];
    let out = t.run(&obj, model, &run, "vae").unwrap();
    let after = *out.validation.rows.last().unwrap().get(1).unwrap();
    assert!(after < 0.9 * before, "validation loss {before} → {after}");
}

/// The VAE objective with its loss replaced by NaN from step `bad` on.
struct Poisoned {
    inner: VaeObjective,
    bad: usize,
}

impl Objective for Poisoned {
    type Model = MotionVae;
    fn term_names(&self) -> Vec<&'static str> {
        self.inner.term_names()
    }
    fn validation_names(&self) -> Vec<&'static str> {
        self.inner.validation_names()
    }
    fn loss(&self, model: &MotionVae, step: usize) -> Result<StepLoss> {
        let mut l = self.inner.whole_loss(model, step, &Device::flex())?;
        if step >= self.bad {
            l.total = l.total.mul_scalar(f32::NAN);
        }
        Ok(l)
    }
    fn validate(&self, model: &MotionVae, done: usize) -> Result<Vec<f64>> {
        self.inner.validate(model, done)
    }
    fn samples_per_step(&self) -> usize {
        4
    }
}

#[test]
fn a_nan_loss_stops_the_run_and_keeps_the_last_good_checkpoint() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let (_d, train, val) = dataset();
    let dev = Device::flex();
    let ad = dev.clone().autodiff();
    let obj = Poisoned {
        inner: objective(&train, &val, &dev),
        bad: 4,
    };
    let runs = tempfile::tempdir().unwrap();
    let run = RunDir::create(runs.path()).unwrap();
    let err = trainer(8, &ad)
        .run(&obj, vae_config().init(&ad), &run, "vae")
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("NaN") && err.contains("step 5") && err.contains("step 3"),
        "{err}"
    );
    let state = std::fs::read_to_string(run.checkpoint().join("state.json")).unwrap();
    assert!(state.contains("\"step\": 3"), "{state}");
    assert!(
        std::fs::read_to_string(run.path.join("train.log"))
            .unwrap()
            .contains("NaN")
    );
}

#[test]
fn schedule_warms_up_then_decays_to_zero_and_clipping_uses_the_global_norm() {
    let c = TrainConfig {
        steps: 110,
        lr: 1e-3,
        warmup_steps: 10,
        ..TrainConfig::default()
    };
    assert!((learning_rate(&c, 0) - 1e-4).abs() < 1e-12);
    assert!((learning_rate(&c, 9) - 1e-3).abs() < 1e-12);
    assert!((learning_rate(&c, 10) - 1e-3).abs() < 1e-12);
    assert!((learning_rate(&c, 60) - 5e-4).abs() < 1e-9);
    assert!(learning_rate(&c, 109) < 1e-6);
    let constant = TrainConfig {
        decay: experiments::shared::config::LrDecay::Constant,
        ..c.clone()
    };
    assert!(
        (learning_rate(&constant, 5) - 6e-4).abs() < 1e-12,
        "the warm-up stays"
    );
    assert_eq!(learning_rate(&constant, 109), 1e-3);

    // two parameters with gradients (3, 4): global norm 5, clipped to 1 → (0.6, 0.8)
    #[derive(Module, Debug)]
    struct Two {
        a: burn::module::Param<Tensor<1>>,
        b: burn::module::Param<Tensor<1>>,
    }
    let ad = Device::flex().autodiff();
    let m = Two {
        a: burn::module::Param::from_tensor(Tensor::from_floats([1.0], &ad)),
        b: burn::module::Param::from_tensor(Tensor::from_floats([1.0], &ad)),
    };
    let loss = m.a.val().mul_scalar(3.0).sum() + m.b.val().mul_scalar(4.0).sum();
    let mut g = burn::optim::GradientsParams::from_grads(loss.backward(), &m);
    let norm = clip_global_norm(&m, &mut g, 1.0);
    assert!((norm - 5.0).abs() < 1e-5);
    let ga = g.get::<1>(m.a.id).unwrap().into_scalar::<f32>();
    let gb = g.get::<1>(m.b.id).unwrap().into_scalar::<f32>();
    assert!(
        (ga - 0.6).abs() < 1e-5 && (gb - 0.8).abs() < 1e-5,
        "{ga} {gb}"
    );
}

#[test]
fn a_run_directory_is_locked_while_it_is_open() {
    let runs = tempfile::tempdir().unwrap();
    let first = RunDir::create(runs.path()).unwrap();
    let copy = first.clone();
    let err = RunDir::create(runs.path()).unwrap_err().to_string();
    assert!(
        err.contains(&format!("in use by process {}", std::process::id())),
        "{err}"
    );
    drop(first);
    // a copy keeps the lock
    assert!(RunDir::create(runs.path()).is_err());
    drop(copy);
    assert!(RunDir::create(runs.path()).is_ok());
}

#[test]
fn a_corrupt_last_checkpoint_resumes_from_the_previous_one() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let s = setup();
    let full = s.train("whole", trainer(8, &s.ad)).0.unwrap();
    // checkpoints at steps 3 and 6, then 7 where the run stops: the last two are kept
    let resume_after = |name: &str, damage: &dyn Fn(&RunDir)| {
        let mut first = trainer(8, &s.ad);
        first.stop_after = Some(7);
        let (part, run) = s.train(name, first);
        part.unwrap();
        damage(&run);
        (s.resume(&run, 8), run)
    };
    let truncate = |run: &RunDir| {
        let f = run.checkpoint().join("model.bpk");
        let bytes = std::fs::read(&f).unwrap();
        std::fs::write(&f, &bytes[..bytes.len() / 2]).unwrap();
    };
    let garble = |run: &RunDir| {
        std::fs::write(run.checkpoint().join("state.json"), b"{\"step\": 7, \"se").unwrap();
    };
    for (name, damage) in [
        ("torn", &truncate as &dyn Fn(&RunDir)),
        ("garbled", &garble),
    ] {
        let (rest, run) = resume_after(name, damage);
        let rest = rest.unwrap();
        assert_eq!(params(&rest.model), params(&full.model), "{name}");
        assert_eq!(rest.validation.rows, full.validation.rows, "{name}");
        let log = std::fs::read_to_string(run.path.join("train.log")).unwrap();
        assert!(log.contains("resumed at step 6"), "{name}: {log}");
        assert!(log.contains("checkpoint.old instead"), "{name}: {log}");
    }
    // with both damaged the run stops, naming the file
    let (rest, _run) = resume_after("both", &|run: &RunDir| {
        truncate(run);
        std::fs::write(run.previous_checkpoint().join("state.json"), b"[]").unwrap();
    });
    let err = format!("{:#}", rest.unwrap_err());
    assert!(err.contains("checkpoint.old/state.json"), "{err}");
}

#[test]
fn the_same_seed_writes_the_same_checkpoint_bytes() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let s = setup();
    let bytes: Vec<Vec<Vec<u8>>> = ["a", "b"]
        .iter()
        .map(|name| {
            let (out, run) = s.train(name, trainer(8, &s.ad));
            out.unwrap();
            ["model.bpk", "optim.bpk", "state.json"]
                .iter()
                .map(|f| std::fs::read(run.checkpoint().join(f)).unwrap())
                .collect()
        })
        .collect();
    for (f, (a, b)) in ["model.bpk", "optim.bpk", "state.json"]
        .iter()
        .zip(bytes[0].iter().zip(&bytes[1]))
    {
        assert!(a == b, "{f} differs between two runs of one seed");
    }
}

/// A resumed stage keeps its recorded configuration: the data folder named another way (a
/// link to it) is the same folder, and a changed section is refused by name.
#[test]
fn a_resumed_stage_accepts_the_same_data_by_another_path_and_names_a_changed_section() {
    use experiments::shared::config::StageKind;
    use experiments::train::stage::{Stage, StageArgs};
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    std::fs::create_dir(&data).unwrap();
    let link = dir.path().join("link");
    std::os::unix::fs::symlink(&data, &link).unwrap();
    let micro = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../configs/micro.toml"
    ))
    .unwrap();
    let config = dir.path().join("micro.toml");
    std::fs::write(&config, &micro).unwrap();
    let args = |root: &std::path::Path, resume: bool| StageArgs {
        config: config.clone(),
        run: dir.path().join("run"),
        data: Some(root.to_path_buf()),
        resume,
        stop_after: None,
        seed: None,
        devices: Vec::new(),
    };
    drop(Stage::open(&args(&data, false), StageKind::Vae).unwrap());
    drop(Stage::open(&args(&link, true), StageKind::Vae).unwrap());
    let changed = micro.replace("[train_vae]\nsteps = 200\n", "[train_vae]\nsteps = 201\n");
    assert_ne!(changed, micro);
    std::fs::write(&config, changed).unwrap();
    let err = Stage::open(&args(&data, true), StageKind::Vae)
        .err()
        .unwrap()
        .to_string();
    assert!(
        err.contains("another configuration") && err.contains("train_vae"),
        "{err}"
    );
}
