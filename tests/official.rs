//! The official release's modules against ours (tests/fixtures/official/, written by
//! scripts/official_reference/make_reference.sh from the official code itself): its checkpoint
//! goes through `s2a import-official`, each module through `s2a forward` within 1e-4 of
//! PyTorch, and whole 2-step LCM samples through our one sampler within 1e-3; bad checkpoints
//! and statistics are named errors that leave no folder behind; `animate` and `serve` run the
//! imported model on the demo's storyboard.

#[allow(dead_code)]
#[path = "common/browser.rs"]
mod browser;
#[allow(dead_code)]
mod common;

use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use burn::prelude::*;
use common::{assert_ok, repo, s2a};
use experiments::official::forward::{self, ForwardModule, Networks};
use experiments::shared::config::ExperimentConfig;
use model::diffusion::{LatentMap, TrainLatent};
use model::inference_guidance::{TrajectoryObjective, TrajectoryTarget};
use model::sampling::{
    ConditionGuidance, Direction, Guidance, GuidedEps, Sampler, StepHook, StepInfo, run,
};
use model::{Conditions, FeatureNorm, InferenceGuidance, LatentDecoder};

fn fixtures() -> PathBuf {
    repo().join("tests/fixtures/official")
}

fn config() -> PathBuf {
    repo().join("tests/fixtures/official-micro.toml")
}

/// `name` of the fixtures, gunzipped into `dir`.
fn gunzip(name: &str, dir: &Path) -> PathBuf {
    let mut bytes = Vec::new();
    let file = std::fs::File::open(fixtures().join(format!("{name}.gz"))).unwrap();
    flate2::read::GzDecoder::new(file)
        .read_to_end(&mut bytes)
        .unwrap();
    let out = dir.join(name);
    std::fs::write(&out, bytes).unwrap();
    out
}

/// `s2a import-official --ckpt CKPT --stats STATS --out OUT` with the fixture's config.
fn import(ckpt: &Path, stats: &Path, out: &Path) -> std::process::Output {
    s2a(&[
        "import-official",
        "--ckpt",
        ckpt.to_str().unwrap(),
        "--stats",
        stats.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--config",
        config().to_str().unwrap(),
    ])
}

/// The fixture checkpoint imported once for every test of this file.
fn imported() -> &'static Path {
    static RUN: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    &RUN.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let ckpt = gunzip("official.ckpt", dir.path());
        let run = dir.path().join("official");
        let out = import(&ckpt, &fixtures(), &run);
        assert_ok(&out);
        let report = String::from_utf8_lossy(&out.stdout);
        assert!(report.contains("13 official tensors dropped"), "{report}");
        assert!(
            report.contains("t2m_textencoder.pos_emb.weight"),
            "{report}"
        );
        // the JSON report names the source of every tensor
        let json: serde_json::Value =
            serde_json::from_slice(&std::fs::read(run.join("import_report.json")).unwrap())
                .unwrap();
        let generator = &json["modules"][2];
        assert_eq!(generator["name"], "generator");
        let pairs = generator["mapped"].as_array().unwrap();
        assert_eq!(pairs.len(), 292);
        assert!(pairs.contains(&serde_json::json!([
            "adapter.heads.0.weight",
            "denoiser.controlnet_down_mid_blocks.0.weight"
        ])));
        (dir, run)
    })
    .1
}

fn npy(path: &Path) -> (Vec<usize>, Vec<f32>) {
    let a = motion::io::read_npy_f32(path).unwrap();
    (a.shape, a.data)
}

fn max_diff(a: &[f32], b: &[f32]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

/// Runs `s2a forward` on the fixture inputs and compares each output with the official one.
fn forward(module: &str, conditions: &str, inputs: &[(&str, &str)], outputs: &[(&str, &str)]) {
    let dir = tempfile::tempdir().unwrap();
    let mut args = vec![
        "forward".to_string(),
        imported().display().to_string(),
        module.to_string(),
        "--conditions".into(),
        conditions.into(),
        "--out".into(),
        dir.path().display().to_string(),
    ];
    for (name, file) in inputs {
        args.push("--input".into());
        args.push(format!(
            "{name}={}",
            fixtures().join(format!("in_{file}.npy")).display()
        ));
    }
    assert_ok(&s2a(&args));
    for (name, reference) in outputs {
        let (shape, ours) = npy(&dir.path().join(format!("{name}.npy")));
        let (want_shape, theirs) = npy(&fixtures().join(format!("out_{reference}.npy")));
        assert_eq!(shape, want_shape, "{module} {name}");
        let d = max_diff(&ours, &theirs);
        eprintln!("{module:<20} {conditions} {name:<22} max |Δ| {d:.2e}");
        assert!(d < 1e-4, "{module} {name}: max |Δ| {d} against PyTorch");
    }
}

#[test]
fn every_module_matches_the_official_forward_pass() {
    let z = [("z", "z")];
    forward(
        "vae.encode",
        "3d",
        &[("features", "features"), ("lengths", "lengths")],
        &[("mu", "vae.encode_mu"), ("logvar", "vae.encode_logvar")],
    );
    forward(
        "vae.decode",
        "3d",
        &[z[0], ("lengths", "lengths")],
        &[("features", "vae.decode_features")],
    );
    let den = [z[0], ("t", "t"), ("text", "text"), ("w", "w")];
    forward("denoiser", "3d", &den, &[("eps", "denoiser_eps")]);
    for (c, hint, pose) in [("3d", "hint", "pose"), ("2d", "hint_2d", "pose_2d")] {
        let mut inputs = den.to_vec();
        inputs.extend([("hint", hint), ("pose", pose), ("pose_mask", "pose_mask")]);
        let refs = [
            format!("controlled_{c}_eps"),
            format!("controlled_{c}_controlnet_residuals"),
            format!("controlled_{c}_adapter_residuals"),
        ];
        let outputs = [
            ("eps", refs[0].as_str()),
            ("controlnet_residuals", refs[1].as_str()),
            ("adapter_residuals", refs[2].as_str()),
        ];
        forward("controlled", c, &inputs, &outputs);
    }
    for (module, hint) in [
        ("trajectory_encoder", "hint"),
        ("mapper.trajectory", "hint_2d"),
    ] {
        let reference = format!("{module}_token");
        forward(module, "3d", &[("hint", hint)], &[("token", &reference)]);
    }
    for (module, pose) in [("keypose_encoder", "pose"), ("mapper.keypose", "pose_2d")] {
        let reference = format!("{module}_token");
        let inputs = [("pose", pose), ("pose_mask", "pose_mask")];
        forward(module, "3d", &inputs, &[("token", &reference)]);
    }
}

fn tensor<const D: usize>(name: &str, device: &Device) -> Tensor<D> {
    let (shape, data) = npy(&fixtures().join(format!("{name}.npy")));
    let dims: [usize; D] = shape.try_into().unwrap();
    Tensor::from_data(TensorData::new(data, dims), device)
}

/// Inference guidance that replays the release's recorded step noise.
struct Replay<'a> {
    guidance: Option<InferenceGuidance<'a>>,
    noise: Tensor<3>,
}

impl StepHook for Replay<'_> {
    fn correct(&mut self, step: StepInfo, z_t: &Tensor<3>, eps: Tensor<3>) -> Tensor<3> {
        match &mut self.guidance {
            Some(g) => g.correct(step, z_t, eps),
            None => eps,
        }
    }

    fn noise(&mut self, _step: StepInfo, _shape: [usize; 3]) -> Option<Tensor<3>> {
        Some(self.noise.clone())
    }
}

/// The conditions of a whole sample: the every-frame trajectory and the keypose, read as
/// `s2a forward` reads them.
fn sample_conditions(source: &str, device: &Device) -> Conditions {
    let suffix = if source == "2d" { "_2d" } else { "" };
    let (trajectory, trajectory_mask) =
        forward::trajectory(tensor(&format!("in_sample_hint{suffix}"), device));
    let (keypose, keypose_mask) = forward::keypose(
        tensor(&format!("in_pose{suffix}"), device),
        tensor("in_pose_mask", device),
    );
    Conditions {
        trajectory,
        trajectory_mask,
        keypose,
        keypose_mask,
    }
}

/// The release's guidance target: the 2D hint de-normalised with `Mean_raw`/`Std_raw`, on the
/// entries whose normalised channels do not sum to 0, through each case's rotation.
fn release_target(device: &Device) -> TrajectoryTarget {
    let hint: Tensor<3> = tensor("in_sample_hint_2d", device);
    let [b, t, _] = hint.dims();
    let hint = hint.reshape([b, t, 22, 3]);
    let mask = hint
        .clone()
        .sum_dim(3)
        .squeeze_dim::<3>(3)
        .not_equal_elem(0.0)
        .float();
    let mean: Tensor<1> = tensor("Mean_raw", device);
    let std: Tensor<1> = tensor("Std_raw", device);
    let stat = |v: Tensor<1>| v.reshape([1, 1, 22, 3]).slice(s![.., .., .., 0..2]);
    let points = (hint.slice(s![.., .., .., 0..2]) * stat(std) + stat(mean))
        * mask.clone().unsqueeze_dim::<4>(3);
    let rotation: Tensor<3> = tensor("in_rotation", device);
    // p · Rᵀ[:, :2] = (R p)[:2]
    let projection = rotation.swap_dims(1, 2).slice(s![.., .., 0..2]);
    TrajectoryTarget {
        points,
        mask,
        projection,
    }
}

/// What a whole sample reads: the imported networks, their sampler and the release's guidance
/// setting, decoder and target.
struct SampleSetup {
    generator: model::ControlledDenoiser,
    mapper: model::Mapper,
    vae: model::MotionVae,
    config: ExperimentConfig,
    sampler: Sampler,
    decoder: LatentDecoder,
    target: TrajectoryTarget,
    text: Tensor<2>,
    device: Device,
}

impl SampleSetup {
    fn load() -> Self {
        let dir = imported();
        let nets = Networks::load(dir, ForwardModule::Controlled).unwrap();
        let vae = Networks::load(dir, ForwardModule::VaeEncode)
            .unwrap()
            .vae
            .unwrap();
        let device = nets.device.clone();
        let config = ExperimentConfig::read(&dir.join("config.toml")).unwrap();
        let sampler = config.diffusion.sampler().unwrap();
        let text: Tensor<3> = tensor("in_text", &device);
        let [b, _, width] = text.dims();
        let (mean, std) = (
            npy(&fixtures().join("Mean.npy")).1,
            npy(&fixtures().join("Std.npy")).1,
        );
        let decoder = LatentDecoder {
            vae: vae.clone(),
            latents: LatentMap {
                draw: TrainLatent::Sample,
                scale: 1.0,
                stats: None,
            },
            norm: FeatureNorm::new(&mean, &std, &device),
            frame_mask: Tensor::ones([b, 12], &device),
        };
        Self {
            generator: nets.generator.unwrap(),
            mapper: nets.mapper.unwrap(),
            vae,
            config,
            sampler,
            decoder,
            target: release_target(&device),
            text: text.reshape([b, width]),
            device,
        }
    }

    /// The sample `name` (3D or 2D `source`, `guided` or not) from the release's recorded
    /// noise: its latent `[B, 1, d]` and decoded features, flattened.
    fn sample(&self, name: &str, source: &str, guided: bool) -> (Vec<f32>, Vec<f32>) {
        let device = &self.device;
        let drawn: Tensor<4> = tensor(&format!("in_{name}_noise"), device);
        let [_, nb, k, d] = drawn.dims();
        let noise = |i: usize| drawn.clone().slice(s![i..i + 1]).reshape([nb, k, d]);
        let c = sample_conditions(source, device);
        let guidance = Guidance::Controlled {
            model: &self.generator,
            conditions: &c,
            mapper: (source == "2d").then_some(&self.mapper),
            w: self.config.diffusion.text_scale(),
            wiring: ConditionGuidance::Separate { conditions: 7.5 },
        };
        let schedule = self.sampler.schedule();
        let mut eps = GuidedEps::new(guidance, schedule, self.text.clone(), self.text.clone());
        let mut hook = Replay {
            guidance: guided.then(|| {
                let g = &self.config.guidance;
                InferenceGuidance::new(g, schedule, &self.decoder, &self.target).unwrap()
            }),
            noise: noise(1),
        };
        let z = run(
            &self.sampler,
            &mut eps,
            noise(0),
            0..2,
            Direction::Denoise,
            &mut hook,
        )
        .unwrap();
        if let Some(g) = &hook.guidance {
            first_guided_step(g, name, device);
        }
        let features = self.vae.decode(z.clone(), Tensor::ones([nb, 12], device));
        let values = |t: Tensor<3>| t.into_data().try_to_vec::<f32>().unwrap();
        (values(z), values(features))
    }

    /// The release's trajectory objective of decoded features `[B, 12, 263]`, flattened.
    fn objective(&self, features: Vec<f32>) -> f64 {
        let b = features.len() / (12 * motion::FEATURE_DIM);
        let shape = [b, 12, motion::FEATURE_DIM];
        let f = Tensor::<3>::from_data(TensorData::new(features, shape), &self.device);
        let joints = self.decoder.norm.joints(f);
        self.target
            .objective(joints, TrajectoryObjective::AllEntries)
            .into_scalar::<f64>()
    }
}

#[test]
fn whole_two_step_samples_match_the_official_sampler() {
    let setup = SampleSetup::load();
    assert_eq!(setup.sampler.timesteps(), [999, 499]);
    let reference =
        |name: &str, what: &str| npy(&fixtures().join(format!("out_{name}_{what}.npy"))).1;
    for source in ["3d", "2d"] {
        for guided in [false, true] {
            let name = format!(
                "sample_{source}_{}",
                if guided { "guided" } else { "plain" }
            );
            let (zs, fs) = setup.sample(&name, source, guided);
            let (want_z, want_f) = (reference(&name, "z"), reference(&name, "features"));
            let scale = want_z.iter().fold(0.0f32, |m, v| m.max(v.abs()));
            let (dz, df) = (max_diff(&zs, &want_z), max_diff(&fs, &want_f));
            eprintln!(
                "{name:<18} max |Δ| z {dz:.2e} (|z| ≤ {scale:.1}), decoded features {df:.2e}"
            );
            if !guided {
                assert!(df < 1e-3, "{name}: decoded features differ by {df}");
                assert!(
                    dz < 1e-3 * scale.max(1.0),
                    "{name}: z differs by {dz} (|z| ≤ {scale})"
                );
                continue;
            }
            // A guided sample is chaotic in rounding (PyTorch itself moves z by 62 of 108 between
            // 1 and 2 threads), so what is held is how far guidance takes the motion.
            let plain = reference(&format!("sample_{source}_plain"), "features");
            let g = |f| setup.objective(f);
            let (ours, theirs, unguided) = (g(fs), g(want_f), g(plain));
            eprintln!("{name:<18} G: ours {ours:.4}, PyTorch {theirs:.4}, unguided {unguided:.4}");
            assert!(
                ours < 0.7 * unguided && theirs < 0.7 * unguided,
                "guidance lowers G"
            );
            assert!(
                (ours / theirs - 1.0).abs() < 0.5,
                "ours {ours} against PyTorch {theirs}"
            );
        }
    }
}

/// The first guided step of `name` against the release's: the objective and its gradient at
/// the same ε and z_t (one evaluation: no optimiser path to diverge), and the first L-BFGS
/// evaluations.
fn first_guided_step(g: &InferenceGuidance, name: &str, device: &Device) {
    let eps: Tensor<3> = tensor(&format!("in_{name}_first_eps"), device);
    let z: Tensor<3> = tensor(&format!("in_{name}_first_latents"), device);
    let trace = npy(&fixtures().join(format!("out_{name}_first_trace.npy"))).1;
    let want = npy(&fixtures().join(format!("out_{name}_first_gradient.npy"))).1;
    let (value, grad) = g.objective_and_gradient(&z, eps, 999);
    let grad: Vec<f32> = grad.into_data().try_to_vec().unwrap();
    let scale = want.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    let dg = max_diff(&grad, &want) / scale;
    let dv = (value / trace[0] as f64 - 1.0).abs();
    eprintln!("{name:<18} first step: objective rel. Δ {dv:.2e}, gradient rel. max |Δ| {dg:.2e}");
    assert!(
        dv < 1e-5 && dg < 1e-4,
        "{name}: objective {dv}, gradient {dg}"
    );
    // the unguided ε and the first step along −∇ agree; from the line search's interpolated
    // steps on, the two optimisers part by rounding
    let ours = &g.trace[0].losses;
    let parts: Vec<f64> = ours
        .iter()
        .zip(&trace)
        .map(|(a, b)| (a / *b as f64 - 1.0).abs())
        .collect();
    let shown: Vec<String> = parts.iter().map(|d| format!("{d:.1e}")).collect();
    eprintln!(
        "{name:<18} first step's L-BFGS evaluations, rel. Δ: {}",
        shown.join(" ")
    );
    assert!(parts[..2].iter().all(|d| *d < 1e-4), "{name}: {parts:?}");
}

/// `s2a import-official` of the fixture `ckpt` (a path) with `stats` into a fresh folder:
/// it must fail, its message contain `expected`, and neither the run nor a staging folder
/// remain.
fn refused(ckpt: &Path, stats: &Path, expected: &str) {
    let dir = tempfile::tempdir().unwrap();
    let result = import(ckpt, stats, &dir.path().join("run"));
    let err = String::from_utf8_lossy(&result.stderr);
    assert!(!result.status.success(), "imported: {err}");
    assert!(err.contains(expected), "expected {expected:?} in: {err}");
    assert!(!err.contains("panicked"), "{err}");
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert!(left.is_empty(), "left behind: {left:?}");
}

#[test]
fn bad_checkpoints_and_statistics_are_named_errors_leaving_nothing_behind() {
    let dir = tempfile::tempdir().unwrap();
    let stats = fixtures();
    let good = gunzip("official.ckpt", dir.path());
    let bytes = std::fs::read(&good).unwrap();
    let truncated = dir.path().join("truncated.ckpt");
    std::fs::write(&truncated, &bytes[..bytes.len() / 2]).unwrap();
    refused(
        &truncated,
        &stats,
        "truncated.ckpt: not a readable PyTorch checkpoint",
    );
    let corrupt = dir.path().join("corrupt.ckpt");
    let mut flipped = bytes.clone();
    flipped[..64].fill(0x5a);
    std::fs::write(&corrupt, &flipped).unwrap();
    refused(
        &corrupt,
        &stats,
        "corrupt.ckpt: not a readable PyTorch checkpoint",
    );
    let mld = gunzip("bad_mld_only.ckpt", dir.path());
    refused(&mld, &stats, "no ControlNet keys");
    let non_lcm = gunzip("bad_non_lcm.ckpt", dir.path());
    refused(&non_lcm, &stats, "not an LCM checkpoint");
    let missing = gunzip("bad_missing_one.ckpt", dir.path());
    refused(
        &missing,
        &stats,
        "missing `vae.final_layer.bias` (expected for our `head.bias`, shape [263])",
    );
    let wrong = gunzip("bad_wrong_shape.ckpt", dir.path());
    refused(
        &wrong,
        &stats,
        "`vae.final_layer.weight` has shape [262, 32], which gives [32, 262]; our `head.weight` needs [32, 263]",
    );
    // statistics of the wrong width
    let narrow = dir.path().join("narrow");
    std::fs::create_dir(&narrow).unwrap();
    for name in ["Mean_raw.npy", "Std_raw.npy"] {
        std::fs::copy(fixtures().join(name), narrow.join(name)).unwrap();
    }
    motion::io::write_npy(&narrow.join("Mean.npy"), &[100], &[0.0f32; 100]).unwrap();
    motion::io::write_npy(&narrow.join("Std.npy"), &[100], &[1.0f32; 100]).unwrap();
    refused(&good, &narrow, "Mean.npy: shape [100], expected (263,)");
    let out = dir.path().join("taken");
    std::fs::create_dir(&out).unwrap();
    let result = import(&good, &stats, &out);
    assert!(String::from_utf8_lossy(&result.stderr).contains("already exists"));
}

#[test]
fn forward_names_missing_and_misshapen_inputs() {
    let dir = tempfile::tempdir().unwrap();
    let run = imported().display().to_string();
    let out = dir.path().display().to_string();
    let z = format!("z={}", fixtures().join("in_z.npy").display());
    let result = s2a(&["forward", &run, "denoiser", "--input", &z, "--out", &out]);
    let err = String::from_utf8_lossy(&result.stderr);
    assert!(!result.status.success());
    assert!(
        err.contains("denoiser needs --input t=FILE.npy ((B) float32)"),
        "{err}"
    );
    let wrong = format!("features={}", fixtures().join("in_z.npy").display());
    let lengths = format!("lengths={}", fixtures().join("in_lengths.npy").display());
    let result = s2a(&[
        "forward",
        &run,
        "vae.encode",
        "--input",
        &wrong,
        "--input",
        &lengths,
        "--out",
        &out,
    ]);
    let err = String::from_utf8_lossy(&result.stderr);
    assert!(
        err.contains("in_z.npy: shape [2, 1, 32], expected (B, T, 263)"),
        "{err}"
    );
    let result = s2a(&["forward", &run, "denoiser", "--input", "z", "--out", &out]);
    assert!(String::from_utf8_lossy(&result.stderr).contains("expected NAME=FILE.npy"));
    let vae = imported().join("vae").display().to_string();
    let result = s2a(&["forward", &vae, "denoiser", "--input", &z, "--out", &out]);
    let err = String::from_utf8_lossy(&result.stderr);
    assert!(err.contains("the denoiser needs a train-mld run"), "{err}");
}

/// Embeddings `texts.npy` (+ `texts.txt`) in `dir` of "a person kicks", the empty prompt and
/// the junction of two kicks at the fixture's text width 24: what `--text-embeddings` reads
/// where sentence-T5 is absent.
fn kick_embeddings(dir: &Path) -> PathBuf {
    let texts = ["a person kicks", "", "a person kicks and then kicks"];
    common::text_table(dir, "texts", &texts)
}

/// The demo's storyboard with its one frame three times over: three clips, two junctions.
fn three_kicks() -> Vec<u8> {
    let text = std::fs::read_to_string(repo().join("examples/official/kick_demo.json")).unwrap();
    let mut board: serde_json::Value = serde_json::from_str(&text).unwrap();
    let frame = board["frames"][0].clone();
    board["frames"] = serde_json::json!([frame.clone(), frame.clone(), frame]);
    board.to_string().into_bytes()
}

/// One raw HTTP/1.1 exchange: `head` (request line and headers, no blank line) and `body`;
/// the status, the response's headers (lower-cased) and its body.
fn raw(addr: &str, head: &str, body: &[u8]) -> (u16, String, String) {
    use std::io::Write;
    let mut stream = std::net::TcpStream::connect(addr).unwrap();
    let head = format!(
        "{head}\r\nHost: {addr}\r\nConnection: close\r\nContent-Length: {}\r\n\r\n",
        body.len()
    );
    stream.write_all(head.as_bytes()).unwrap();
    let _ = stream.write_all(body);
    let mut reply = Vec::new();
    let _ = stream.read_to_end(&mut reply);
    let reply = String::from_utf8_lossy(&reply).to_string();
    let (headers, body) = reply.split_once("\r\n\r\n").unwrap_or((&reply, ""));
    let code = headers
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or(0);
    (code, headers.to_ascii_lowercase(), body.to_string())
}

#[test]
fn the_imported_model_animates_the_demo_storyboard() {
    let dir = tempfile::tempdir().unwrap();
    let run = imported().display().to_string();
    let board = repo().join("examples/official/kick_demo.json");
    let out = dir.path().join("kick");
    let animate = |extra: &[&str]| {
        let mut args = vec![
            "animate",
            board.to_str().unwrap(),
            "--align",
            &run,
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        s2a(&args)
    };
    // sentence-T5-large is not here: a named error, and the way around it
    let err = String::from_utf8_lossy(&animate(&[]).stderr).into_owned();
    assert!(err.contains("sentence-t5-large"), "{err}");
    let table = kick_embeddings(dir.path());
    assert_ok(&animate(&["--text-embeddings", table.to_str().unwrap()]));
    let (shape, joints) = npy(&out.join("animation.joints.npy"));
    assert_eq!(shape, [35, 22, 3]);
    assert!(joints.iter().all(|v| v.is_finite()));
    assert!(out.join("animation.bvh").is_file() && out.join("animation.gif").is_file());
}

/// The arguments of `s2a serve` on the imported model with `table`'s embeddings, any free
/// port, and `extra`.
fn serve_args<'a>(table: &'a Path, extra: &[&'a str]) -> Vec<&'a str> {
    let mut args = vec![
        "serve",
        "--align",
        imported().to_str().unwrap(),
        "--port",
        "0",
        "--text-embeddings",
        table.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    args
}

/// `s2a serve` of the imported model with `table`'s embeddings and `extra` flags, writing into
/// `jobs`, `env` set: the process and the address it printed.
fn serve(
    jobs: &Path,
    table: &Path,
    env: &[(&str, &str)],
    extra: &[&str],
) -> (std::process::Child, String) {
    let mut flags = vec!["--jobs", jobs.to_str().unwrap()];
    flags.extend_from_slice(extra);
    common::spawn_serve(&serve_args(table, &flags), env)
}

#[test]
fn the_editor_serves_the_imported_model() {
    let dir = tempfile::tempdir().unwrap();
    let table = kick_embeddings(dir.path());
    let (mut server, addr) = serve(&dir.path().join("jobs"), &table, &[], &[]);
    let board = std::fs::read(repo().join("examples/official/kick_demo.json")).unwrap();
    let (code, body) = browser::http(&addr, "POST", "/api/animate", &board);
    let body = String::from_utf8_lossy(&body).to_string();
    assert_eq!(code, 200, "{body}");
    let state = finished(&addr, 0);
    // refusals: a text/plain POST (415), a foreign Origin (403), a foreign Host (403)
    let status = |head: String, body: &[u8]| -> u16 {
        use std::io::{Read, Write};
        let mut stream = std::net::TcpStream::connect(&addr).unwrap();
        stream.write_all(head.as_bytes()).unwrap();
        let _ = stream.write_all(body);
        let mut reply = Vec::new();
        let _ = stream.read_to_end(&mut reply);
        let line = String::from_utf8_lossy(&reply)
            .lines()
            .next()
            .unwrap_or("")
            .to_string();
        line.split_whitespace()
            .nth(1)
            .and_then(|c| c.parse().ok())
            .unwrap_or(0)
    };
    let post = |host: &str, extra: &str| {
        format!(
            "POST /api/animate HTTP/1.1\r\nHost: {host}\r\nConnection: close\r\n{extra}Content-Length: {}\r\n\r\n",
            board.len()
        )
    };
    assert_eq!(
        status(post(&addr, "Content-Type: text/plain\r\n"), &board),
        415
    );
    let json = "Content-Type: application/json\r\n";
    let foreign = format!("{json}Origin: https://evil.example\r\n");
    assert_eq!(status(post(&addr, &foreign), &board), 403);
    let port = addr.rsplit(':').next().unwrap();
    assert_eq!(
        status(post(&format!("rebound.example:{port}"), json), &board),
        403
    );
    let own = format!("{json}Origin: http://{addr}\r\n");
    assert_eq!(status(post(&addr, &own), &board), 200);
    let _ = server.kill();
    let _ = server.wait();
    assert!(
        state.contains("\"done\"") && state.contains("\"frames\":35"),
        "{state}"
    );
    // the record names the run the server loaded
    let align = format!("\"align_run\":{:?}", imported().display().to_string());
    assert!(state.contains(&align), "{state}");
    // a restart on the same jobs folder continues after the highest id: job 0 is kept
    let (mut again, addr) = serve(&dir.path().join("jobs"), &table, &[], &[]);
    let (code, body) = browser::http(&addr, "POST", "/api/animate", &board);
    let _ = again.kill();
    let _ = again.wait();
    assert_eq!(code, 200);
    let id: serde_json::Value = serde_json::from_slice(&body).unwrap();
    assert!(
        id["job"].as_u64().unwrap() >= 1,
        "job 0's id is not reused: {id}"
    );
    assert!(dir.path().join("jobs/0/animation.json").is_file());
}

/// The state of job `id` once it has left the queue.
fn finished(addr: &str, id: u64) -> String {
    let mut state = String::new();
    for _ in 0..600 {
        let (_, status) = browser::http(addr, "GET", &format!("/api/jobs/{id}"), b"");
        state = String::from_utf8_lossy(&status).to_string();
        if !state.contains("\"queued\"") && !state.contains("\"running\"") {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    state
}

#[test]
fn a_panicking_job_fails_alone_and_the_server_keeps_serving() {
    let dir = tempfile::tempdir().unwrap();
    let table = kick_embeddings(dir.path());
    let env = [("S2A_PANIC_AT", "animate-clip:1")];
    let (mut server, addr) = serve(&dir.path().join("jobs"), &table, &env, &[]);
    let board = std::fs::read(repo().join("examples/official/kick_demo.json")).unwrap();
    assert_eq!(browser::http(&addr, "POST", "/api/animate", &board).0, 200);
    let first = finished(&addr, 0);
    assert_eq!(browser::http(&addr, "POST", "/api/animate", &board).0, 200);
    let second = finished(&addr, 1);
    let _ = server.kill();
    let _ = server.wait();
    assert!(
        first.contains("\"failed\"") && first.contains("injected panic at animate-clip"),
        "{first}"
    );
    assert!(second.contains("\"done\""), "{second}");
}

#[test]
fn past_the_queue_bound_a_submission_waits_with_429() {
    let dir = tempfile::tempdir().unwrap();
    let table = kick_embeddings(dir.path());
    let jobs = dir.path().join("jobs");
    let (mut server, addr) = serve(&jobs, &table, &[], &["--max-queued", "1"]);
    let board = std::fs::read(repo().join("examples/official/kick_demo.json")).unwrap();
    // one job runs (about a second), one may wait: of five at once, the later ones are refused
    let codes: Vec<u16> = (0..5)
        .map(|_| browser::http(&addr, "POST", "/api/animate", &board).0)
        .collect();
    let accepted = codes.iter().filter(|&&c| c == 200).count();
    let _ = finished(&addr, accepted as u64 - 1);
    let _ = server.kill();
    let _ = server.wait();
    assert!(codes.contains(&429), "{codes:?}");
    assert!((1..=2).contains(&accepted), "{codes:?}");
    assert!(codes.iter().all(|&c| c == 200 || c == 429), "{codes:?}");
}

#[test]
fn clips_stream_as_previews_and_a_new_animation_replaces_the_running_one() {
    let dir = tempfile::tempdir().unwrap();
    let table = kick_embeddings(dir.path());
    let jobs = dir.path().join("jobs");
    // each clip waits 400 ms first, so the first job is caught running
    let env = [("S2A_SLOW_AT", "animate-clip:400")];
    let (mut server, addr) = serve(&jobs, &table, &env, &[]);
    let board = three_kicks();
    let json = "Content-Type: application/json";
    let (code, _, body) = raw(
        &addr,
        &format!("POST /api/animate HTTP/1.1\r\n{json}"),
        &board,
    );
    assert_eq!(code, 200, "{body}");
    // the first clip is shown before the last is generated (two workers generate the first
    // two side by side: the first preview may already hold both)
    let mut preview = serde_json::Value::Null;
    for _ in 0..300 {
        let (code, body) = browser::http(&addr, "GET", "/api/jobs/0/preview", b"");
        if code == 200 {
            preview = serde_json::from_slice(&body).unwrap();
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let shown = preview["version"].as_u64().unwrap();
    assert!((1..=2).contains(&shown), "{preview}");
    let starts: Vec<u64> = (0..shown).map(|k| 35 * k).collect();
    assert_eq!(preview["starts"], serde_json::json!(starts));
    assert_eq!(
        preview["joints"].as_array().unwrap().len() as u64,
        35 * shown
    );
    assert_eq!(preview["joints"][0].as_array().unwrap().len(), 22);
    // Animate again on the same storyboard: job 0 stops at its next clip
    let head = format!("POST /api/animate?replaces=0 HTTP/1.1\r\n{json}");
    let (code, _, body) = raw(&addr, &head, &board);
    assert_eq!(code, 200, "{body}");
    let first = finished(&addr, 0);
    let second = finished(&addr, 1);
    let cancel = |id: u64| {
        raw(
            &addr,
            &format!("POST /api/jobs/{id}/cancel HTTP/1.1\r\n{json}"),
            b"{}",
        )
        .0
    };
    let (late, unknown) = (cancel(1), cancel(7));
    let _ = server.kill();
    let _ = server.wait();
    assert!(first.contains("\"cancelled\""), "{first}");
    assert!(jobs.join("0/cancelled.json").is_file());
    assert!(!jobs.join("0/animation.json").exists());
    assert!(
        second.contains("\"done\"") && second.contains("\"frames\":105"),
        "{second}"
    );
    assert_eq!((late, unknown), (409, 404));
}

#[test]
fn off_loopback_a_token_is_required_and_every_request_carries_it() {
    let dir = tempfile::tempdir().unwrap();
    let table = kick_embeddings(dir.path());
    let open = common::s2a(&serve_args(&table, &["--host", "0.0.0.0"]));
    let err = String::from_utf8_lossy(&open.stderr);
    assert!(!open.status.success() && err.contains("--token"), "{err}");
    // with a token (and no --jobs: a fresh private folder under XDG_CACHE_HOME)
    let cache = dir.path().join("cache");
    let args = serve_args(&table, &["--token", "s3cret"]);
    let cache_s = cache.to_str().unwrap().to_string();
    let (mut server, addr) = common::spawn_serve(&args, &[("XDG_CACHE_HOME", &cache_s)]);
    let get = |path: &str, extra: &str| raw(&addr, &format!("GET {path} HTTP/1.1{extra}"), b"");
    let without = get("/api/words", "");
    let bearer = get("/api/words", "\r\nAuthorization: Bearer s3cret");
    let wrong = get("/api/words", "\r\nAuthorization: Bearer s3cret2");
    let page = get("/?token=s3cret", "");
    let cookie = get("/static/editor.js", "\r\nCookie: s2a_token=s3cret");
    let _ = server.kill();
    let _ = server.wait();
    assert_eq!(without.0, 401, "{}", without.2);
    assert!(without.2.contains("token"), "{}", without.2);
    assert_eq!((bearer.0, wrong.0, cookie.0), (200, 401, 200));
    assert_eq!(page.0, 200);
    assert!(
        page.1
            .contains("set-cookie: s2a_token=s3cret; path=/; httponly; samesite=strict"),
        "{}",
        page.1
    );
    let folders: Vec<_> = std::fs::read_dir(cache.join("s2a/serve"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(folders.len(), 1, "{folders:?}");
    use std::os::unix::fs::PermissionsExt;
    let mode = std::fs::metadata(&folders[0]).unwrap().permissions().mode();
    assert_eq!(mode & 0o777, 0o700, "{mode:o}");
}
