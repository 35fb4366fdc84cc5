//! `s2a forward RUN MODULE --input NAME=FILE.npy ... --out DIR`: one network of a run on
//! arrays, each output written as `DIR/NAME.npy`. Arrays are float32 (or float64), batch first;
//! lengths are integers. No text encoder is loaded: text embeddings are an input.
//!
//! | module | inputs | outputs |
//! |---|---|---|
//! | `vae.encode` | `features (B,T,263)` normalised, `lengths (B,)` | `mu`, `logvar` `(B,k,d)` |
//! | `vae.decode` | `z (B,k,d)`, `lengths (B,)` | `features (B,T,263)`, padded frames 0 |
//! | `denoiser` | `z`, `t (B,)`, `text (B,1,D)`, optional `w (B,)` | `eps (B,k,d)` |
//! | `controlled` | the denoiser's, `hint (B,T,66)`, `pose (B,T,66)`, `pose_mask (B,T)` | `eps`, `controlnet_residuals`, `adapter_residuals` `(L,S,B,d)` |
//! | `trajectory_encoder`, `mapper.trajectory` | `hint (B,T,66)` | `token (B,1,d)` |
//! | `keypose_encoder`, `mapper.keypose` | `pose (B,T,66)`, `pose_mask (B,T)` | `token (B,1,d)` |
//!
//! A trajectory entry counts as given where any of its joint's coordinates is nonzero; 2D
//! inputs (`--conditions 2d`) are `(x, y, 1)` per given joint, as the official encoders read them.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use burn::prelude::*;
use model::{ConditionSource, Conditions, ControlledDenoiser, Denoiser, Mapper, MotionVae, Time};

use crate::shared::arrays::{Array, Axis, describe, read_floats, read_lengths};
use crate::shared::artifacts::{
    CONTROL_LINK, MLD_LINK, VAE_LINK, VaeRun, linked_run, load_denoiser, load_weights, model_file,
    read_config,
};

/// The networks `s2a forward` runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ForwardModule {
    /// The VAE's encoder: `mu`, `logvar`.
    #[value(name = "vae.encode")]
    VaeEncode,
    /// The VAE's decoder: `features`.
    #[value(name = "vae.decode")]
    VaeDecode,
    /// The MLD denoiser: `eps`.
    Denoiser,
    /// The controlled generator: `eps` and both branches' residuals.
    Controlled,
    /// `E_tr` (3D).
    #[value(name = "trajectory_encoder")]
    TrajectoryEncoder,
    /// `E_k` (3D).
    #[value(name = "keypose_encoder")]
    KeyposeEncoder,
    /// The mapper's 2D trajectory encoder.
    #[value(name = "mapper.trajectory")]
    MapperTrajectory,
    /// The mapper's 2D keypose encoder.
    #[value(name = "mapper.keypose")]
    MapperKeypose,
}

/// Arguments of `s2a forward`.
#[derive(Debug, clap::Args)]
pub struct ForwardArgs {
    /// A run: train-vae, train-mld, train-control or train-align (an imported run is the last).
    pub run: PathBuf,
    /// The network.
    #[arg(value_enum)]
    pub module: ForwardModule,
    /// An input as NAME=FILE.npy (repeat for each).
    #[arg(long = "input", value_name = "NAME=FILE.npy", value_parser = parse_input)]
    pub inputs: Vec<(String, PathBuf)>,
    /// Which encoders `controlled` reads the conditions with: 3D (its own) or 2D (the mapper's).
    #[arg(long, value_enum, default_value = "3d")]
    pub conditions: ConditionSource,
    /// Folder for the outputs (NAME.npy each).
    #[arg(long)]
    pub out: PathBuf,
}

fn parse_input(s: &str) -> std::result::Result<(String, PathBuf), String> {
    match s.split_once('=') {
        Some((name, file)) if !name.is_empty() && !file.is_empty() => {
            Ok((name.to_string(), PathBuf::from(file)))
        }
        _ => Err(format!("{s:?}: expected NAME=FILE.npy")),
    }
}

/// The runs below `run`, from the top of its chain down.
struct Chain {
    align: Option<PathBuf>,
    control: Option<PathBuf>,
    mld: Option<PathBuf>,
    vae: PathBuf,
}

impl Chain {
    fn of(run: &Path) -> Result<Self> {
        let link = |r: &Path, l: &str| r.join(l).exists().then(|| linked_run(r, l)).transpose();
        let align = run.join(CONTROL_LINK).exists().then(|| run.to_path_buf());
        let control = match &align {
            Some(a) => Some(linked_run(a, CONTROL_LINK)?),
            None => run.join(MLD_LINK).exists().then(|| run.to_path_buf()),
        };
        let mld = match &control {
            Some(c) => Some(linked_run(c, MLD_LINK)?),
            None => run.join(VAE_LINK).exists().then(|| run.to_path_buf()),
        };
        let vae = match &mld {
            Some(m) => link(m, VAE_LINK)?.context("the MLD run names no VAE run")?,
            None => run.to_path_buf(),
        };
        Ok(Self {
            align,
            control,
            mld,
            vae,
        })
    }
}

/// The text width a saved denoiser reads: the rows of its `text_proj.weight`.
fn text_width(file: &Path) -> Result<usize> {
    let reader = burn::store::burn_pack::Reader::from_file(file)
        .map_err(|e| anyhow::anyhow!("{}: not a weights file: {e}", file.display()))?;
    let tensors = reader
        .into_tensors()
        .map_err(|e| anyhow::anyhow!("{}: unreadable: {e}", file.display()))?;
    let t = tensors
        .iter()
        .find(|t| t.name == "text_proj.weight")
        .with_context(|| format!("{}: no text_proj.weight (not a denoiser?)", file.display()))?;
    Ok(t.shape[0])
}

/// The networks of a run's chain that a module needs, in evaluation mode on the default
/// device, loaded without the text encoder.
pub struct Networks {
    /// The VAE (`vae.*`).
    pub vae: Option<MotionVae>,
    /// The MLD denoiser (`denoiser`).
    pub denoiser: Option<Denoiser>,
    /// The controlled generator (`controlled` and the encoders).
    pub generator: Option<ControlledDenoiser>,
    /// The mapper, where the run is a train-align run.
    pub mapper: Option<Mapper>,
    /// Where they are.
    pub device: Device,
}

fn missing(run: &Path, what: &str, kind: &str) -> anyhow::Error {
    anyhow::anyhow!(
        "{}: {what} needs a {kind} run (or one above it)",
        run.display()
    )
}

impl Networks {
    /// What `module` needs of the chain of `run`; a run too low in the chain for it is an
    /// error naming the kind of run needed.
    pub fn load(run: &Path, module: ForwardModule) -> Result<Self> {
        let device = model::Backend::from_env()?.device();
        let chain = Chain::of(run)?;
        let mut n = Self {
            vae: None,
            denoiser: None,
            generator: None,
            mapper: None,
            device: device.clone(),
        };
        use ForwardModule::*;
        if matches!(module, VaeEncode | VaeDecode) {
            n.vae = Some(VaeRun::load(&chain.vae, &device)?.vae);
            return Ok(n);
        }
        let mld = chain
            .mld
            .as_ref()
            .ok_or_else(|| missing(run, "the denoiser", "train-mld"))?;
        let config = read_config(mld, "train-mld")?;
        let file = model_file(mld);
        let denoiser = load_denoiser(&config.denoiser, text_width(&file)?, mld, &device)?.valid();
        if module == Denoiser {
            n.denoiser = Some(denoiser);
            return Ok(n);
        }
        let control = chain
            .control
            .as_ref()
            .ok_or_else(|| missing(run, "this module", "train-control"))?;
        let config = read_config(control, "train-control")?;
        let generator = config.control.init(denoiser, &device);
        n.generator = Some(load_weights(generator, &model_file(control), "generator")?.valid());
        let wants_mapper = matches!(module, MapperTrajectory | MapperKeypose | Controlled);
        if let (true, Some(align)) = (wants_mapper, &chain.align) {
            let config = read_config(align, "train-align")?;
            let fresh = config.mapper.init(&config.control, None, &device);
            n.mapper = Some(load_weights(fresh, &model_file(align), "mapper")?.valid());
        }
        Ok(n)
    }
}

/// The inputs by name, read and shape-checked on use.
struct Inputs {
    files: BTreeMap<String, PathBuf>,
    module: String,
    device: Device,
}

impl Inputs {
    fn file(&self, name: &str, shape: &str) -> Result<&Path> {
        self.files.get(name).map(PathBuf::as_path).with_context(|| {
            format!(
                "{} needs --input {name}=FILE.npy ({shape}); given: {}",
                self.module,
                self.files.keys().cloned().collect::<Vec<_>>().join(", ")
            )
        })
    }

    /// A float input of rank `D` whose axes match `axes`.
    fn floats<const D: usize>(&self, name: &str, axes: [Axis; D]) -> Result<Tensor<D>> {
        let shape = describe(&axes);
        let path = self.file(name, &format!("{shape} float32"))?;
        let a: Array<f32> = read_floats(path)?;
        a.expect(path, &axes)
            .with_context(|| format!("--input {name}: expected {shape}"))?;
        let dims: [usize; D] = a.shape.clone().try_into().expect("rank checked");
        Ok(Tensor::from_data(
            TensorData::new(a.data, dims),
            &self.device,
        ))
    }

    fn optional<const D: usize>(&self, name: &str, axes: [Axis; D]) -> Result<Option<Tensor<D>>> {
        match self.files.contains_key(name) {
            true => self.floats(name, axes).map(Some),
            false => Ok(None),
        }
    }

    /// `lengths (B,)` as a frame mask `[B, max length]`.
    fn frame_mask(&self, b: usize) -> Result<Tensor<2>> {
        let path = self.file("lengths", "(B,) int64")?;
        let lengths = read_lengths(path)?;
        if lengths.len() != b {
            bail!(
                "{}: {} lengths for a batch of {b}",
                path.display(),
                lengths.len()
            );
        }
        let t = lengths.iter().copied().max().unwrap_or(0);
        let mask: Vec<f32> = lengths
            .iter()
            .flat_map(|&n| (0..t).map(move |i| if i < n { 1.0 } else { 0.0 }))
            .collect();
        Ok(Tensor::from_data(
            TensorData::new(mask, [b, t]),
            &self.device,
        ))
    }
}

const B: Axis = Axis::Any("B");
const T: Axis = Axis::Any("T");

/// The trajectory `hint (B,T,66)` as encoder input `[B, T, 22, 3]` with its mask `[B, T, 22]`
/// (a joint is given where any coordinate is nonzero).
pub fn trajectory(hint: Tensor<3>) -> (Tensor<4>, Tensor<3>) {
    let [b, t, _] = hint.dims();
    let values = hint.reshape([b, t, 22, 3]);
    let mask = values
        .clone()
        .abs()
        .sum_dim(3)
        .squeeze_dim::<3>(3)
        .greater_elem(0.0)
        .float();
    (values, mask)
}

/// The keypose `pose (B,T,66)` on the frames of `pose_mask (B,T)`: `[B, T, 22, 3]`, `[B, T, 22]`.
pub fn keypose(pose: Tensor<3>, frames: Tensor<2>) -> (Tensor<4>, Tensor<3>) {
    let [b, t, _] = pose.dims();
    let mask = frames.unsqueeze_dim::<3>(2).repeat_dim(2, 22);
    (pose.reshape([b, t, 22, 3]), mask)
}

/// `L` residuals `[B, S, d]` as the official `(L, S, B, d)`.
fn residual_stack(r: Vec<Tensor<3>>) -> Tensor<4> {
    Tensor::stack::<4>(r, 0).swap_dims(1, 2)
}

impl ForwardArgs {
    /// Runs the module and writes its outputs.
    pub fn run(&self) -> Result<()> {
        let name = self.module.name();
        let nets = Networks::load(&self.run, self.module)?;
        let inputs = Inputs {
            files: self.inputs.iter().cloned().collect(),
            module: name,
            device: nets.device.clone(),
        };
        let outputs = self.outputs(&nets, &inputs)?;
        std::fs::create_dir_all(&self.out)
            .with_context(|| format!("{}: cannot create", self.out.display()))?;
        for (file, tensor) in outputs {
            let shape = tensor.dims();
            let data: Vec<f32> = tensor
                .into_data()
                .convert::<f32>()
                .try_to_vec()
                .map_err(|e| anyhow::anyhow!("{file}: {e:?}"))?;
            let path = self.out.join(format!("{file}.npy"));
            motion::io::write_npy(&path, &shape, &data)
                .with_context(|| format!("{}: cannot write", path.display()))?;
        }
        Ok(())
    }

    fn outputs(&self, nets: &Networks, inp: &Inputs) -> Result<Vec<(&'static str, DynTensor)>> {
        use ForwardModule::*;
        let d = Axis::Any("d");
        let k = Axis::Any("k");
        let joints = Axis::Is(66);
        Ok(match self.module {
            VaeEncode => {
                let vae = nets.vae.as_ref().expect("loaded for vae.*");
                let features = inp.floats("features", [B, T, Axis::Is(motion::FEATURE_DIM)])?;
                let mask = inp.frame_mask(features.dims()[0])?;
                let mask = pad_mask(mask, features.dims()[1]);
                let dist = vae.encode(features, mask);
                vec![("mu", dist.mean.into()), ("logvar", dist.log_var.into())]
            }
            VaeDecode => {
                let vae = nets.vae.as_ref().expect("loaded for vae.*");
                let z = inp.floats("z", [B, k, d])?;
                let mask = inp.frame_mask(z.dims()[0])?;
                vec![("features", vae.decode(z, mask).into())]
            }
            Denoiser => {
                let den = nets.denoiser.as_ref().expect("loaded for denoiser");
                let (z, time, text) = denoiser_inputs(inp, den)?;
                vec![("eps", den.forward(z, time, text, None).into())]
            }
            Controlled => self.controlled(nets, inp)?,
            TrajectoryEncoder | MapperTrajectory => {
                let enc = self.encoder(nets)?;
                let (values, mask) = trajectory(inp.floats("hint", [B, T, joints])?);
                vec![("token", enc.forward(values, mask).into())]
            }
            KeyposeEncoder | MapperKeypose => {
                let enc = self.encoder(nets)?;
                let pose = inp.floats("pose", [B, T, joints])?;
                let frames = inp.floats("pose_mask", [B, T])?;
                let (values, mask) = keypose(pose, frames);
                vec![("token", enc.forward(values, mask).into())]
            }
        })
    }

    /// The encoder of an encoder module.
    fn encoder<'a>(&self, nets: &'a Networks) -> Result<&'a model::ConditionEncoder> {
        let g = nets.generator.as_ref().expect("loaded for the encoders");
        let mapper = || {
            nets.mapper
                .as_ref()
                .ok_or_else(|| missing(&self.run, &self.module.name(), "train-align"))
        };
        Ok(match self.module {
            ForwardModule::TrajectoryEncoder => &g.trajectory_encoder,
            ForwardModule::KeyposeEncoder => g
                .keypose_encoder
                .as_ref()
                .context("this generator variant has no keypose encoder")?,
            ForwardModule::MapperTrajectory => &mapper()?.trajectory,
            _ => mapper()?
                .keypose
                .as_ref()
                .context("this mapper has no keypose encoder")?,
        })
    }

    fn controlled(&self, nets: &Networks, inp: &Inputs) -> Result<Vec<(&'static str, DynTensor)>> {
        let g = nets.generator.as_ref().expect("loaded for controlled");
        let (z, time, text) = denoiser_inputs(inp, &g.base)?;
        let joints = Axis::Is(66);
        let (trajectory, trajectory_mask) = trajectory(inp.floats("hint", [B, T, joints])?);
        let (keypose, keypose_mask) = keypose(
            inp.floats("pose", [B, T, joints])?,
            inp.floats("pose_mask", [B, T])?,
        );
        let c = Conditions {
            trajectory,
            trajectory_mask,
            keypose,
            keypose_mask,
        };
        let tokens = match (self.conditions, &nets.mapper) {
            (ConditionSource::TwoD, Some(m)) => Some(m.encode(&c)),
            (ConditionSource::TwoD, None) => {
                return Err(missing(
                    &self.run,
                    "controlled --conditions 2d",
                    "train-align",
                ));
            }
            (ConditionSource::ThreeD, _) => None,
        };
        let t = tokens.as_ref();
        let r = g.controlnet_residuals(z.clone(), time.clone(), text.clone(), &c, t);
        let (reaching, _) = g.residuals(z.clone(), time.clone(), text.clone(), &c, t);
        let (eps, _) = g.step(z, time, text, &c, t);
        Ok(vec![
            ("eps", eps.into()),
            ("controlnet_residuals", residual_stack(r).into()),
            ("adapter_residuals", residual_stack(reaching).into()),
        ])
    }
}

/// A frame mask `[B, n]` widened with zeros to `t` frames (the features' length).
fn pad_mask(mask: Tensor<2>, t: usize) -> Tensor<2> {
    let [b, n] = mask.dims();
    match n < t {
        true => Tensor::cat(
            vec![mask.clone(), Tensor::zeros([b, t - n], &mask.device())],
            1,
        ),
        false => mask.slice(s![.., 0..t]),
    }
}

/// `z (B,k,d)`, `t (B,)` with optional `w (B,)`, and `text (B,1,D)` as the denoiser reads them.
fn denoiser_inputs(inp: &Inputs, den: &Denoiser) -> Result<(Tensor<3>, Time, Tensor<2>)> {
    let z = inp.floats("z", [B, Axis::Any("k"), Axis::Any("d")])?;
    let t = inp.floats("t", [B])?;
    let w = inp.optional("w", [B])?;
    if w.is_some() && !den.embeds_guidance() {
        bail!("--input w: this denoiser has no guidance-scale embedding (not distilled)");
    }
    let text = inp.floats("text", [B, Axis::Is(1), Axis::Any("D")])?;
    let [b, _, dt] = text.dims();
    Ok((z, Time { t, w }, text.reshape([b, dt])))
}

/// An output of any rank.
enum DynTensor {
    R3(Tensor<3>),
    R4(Tensor<4>),
}

impl From<Tensor<3>> for DynTensor {
    fn from(t: Tensor<3>) -> Self {
        Self::R3(t)
    }
}

impl From<Tensor<4>> for DynTensor {
    fn from(t: Tensor<4>) -> Self {
        Self::R4(t)
    }
}

impl DynTensor {
    fn dims(&self) -> Vec<usize> {
        match self {
            Self::R3(t) => t.dims().to_vec(),
            Self::R4(t) => t.dims().to_vec(),
        }
    }

    fn into_data(self) -> TensorData {
        match self {
            Self::R3(t) => t.into_data(),
            Self::R4(t) => t.into_data(),
        }
    }
}

impl ForwardModule {
    /// Its name on the command line (clap's, from the `value` names above).
    pub fn name(self) -> String {
        use clap::ValueEnum;
        self.to_possible_value()
            .expect("no module is skipped on the command line")
            .get_name()
            .to_string()
    }
}
