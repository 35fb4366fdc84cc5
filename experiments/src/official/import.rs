//! `s2a import-official`: the release's checkpoint as runs of our own layout. `--out RUN` is a
//! `train-align` run (what `animate`, `serve` and `evaluate` take) holding its chain beside its
//! own files: `RUN/control` (the generator), `RUN/mld` (the frozen denoiser), `RUN/vae`. The
//! feature statistics are the release's `Mean/Std`, the condition statistics its
//! `Mean_raw/Std_raw`. Nothing is left behind on failure: the runs are written into a staging
//! folder that becomes `RUN` only when every tensor has been placed.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use burn::prelude::*;
use data::{ConditionStats, FeatureStats, PositionStats};
use model::SamplerKind;
use model::official::{Checkpoint, Dropped, Importer, ModuleReport, keys};
use serde::Serialize;

use crate::shared::artifacts::{
    CONFIG, CONTROL_LINK, MLD_LINK, VAE_LINK, model_file, save_condition_stats, save_stats,
    write_file, write_json,
};
use crate::shared::config::ExperimentConfig;

/// The official key whose presence marks a distilled (LCM) checkpoint.
pub const LCM_KEY: &str = "denoiser.denoiser.time_embedding.cond_proj.weight";
/// The official key of the base's text projection (`[d, text width]`).
const TEXT_KEY: &str = "denoiser.denoiser.emb_proj.1.weight";
/// The report written into the imported run.
pub const REPORT: &str = "import_report.json";

/// Arguments of `s2a import-official`.
#[derive(Debug, clap::Args)]
pub struct ImportOfficialArgs {
    /// The release's checkpoint (`save/checkpoints/adapter.ckpt`).
    #[arg(long)]
    pub ckpt: PathBuf,
    /// A second checkpoint whose tensors fill what --ckpt lacks
    /// (`pretrain_22joint_combine_adapter.ckpt`).
    #[arg(long)]
    pub pretrained: Option<PathBuf>,
    /// Folder with the release's statistics: `Mean.npy`, `Std.npy` (263 features) and
    /// `Mean_raw.npy`, `Std_raw.npy` (66 joint coordinates).
    #[arg(long)]
    pub stats: PathBuf,
    /// The train-align run to write (with control/, mld/ and vae/ inside); must not exist.
    #[arg(long)]
    pub out: PathBuf,
    /// The configuration the runs record (its shapes must be the checkpoint's).
    #[arg(long, default_value = "configs/official.toml")]
    pub config: PathBuf,
    /// The prepared HumanML3D the runs are evaluated on, overriding the config's `data.root`.
    #[arg(long)]
    pub data: Option<PathBuf>,
}

/// What the import did, per module, and the official tensors it dropped.
#[derive(Debug, Serialize)]
pub struct ImportReport {
    /// The checkpoint files read.
    pub checkpoints: Vec<PathBuf>,
    /// Tensors the --pretrained file supplied.
    pub from_pretrained: Vec<String>,
    /// Per module: tensors mapped, kept (with reasons) and parameters.
    pub modules: Vec<ModuleSummary>,
    /// Official tensors no module reads, with reasons.
    pub dropped: Vec<DroppedTensor>,
}

/// One module of [`ImportReport`].
#[derive(Debug, Serialize)]
pub struct ModuleSummary {
    /// Its name.
    pub name: String,
    /// Tensors filled: our path and the official key each came from.
    pub mapped: Vec<(String, String)>,
    /// Tensors that kept their own values, with reasons.
    pub kept: Vec<(String, String)>,
    /// Parameters.
    pub parameters: usize,
}

/// One dropped tensor of [`ImportReport`].
#[derive(Debug, Serialize)]
pub struct DroppedTensor {
    /// Its key.
    pub key: String,
    /// Its shape.
    pub shape: Vec<usize>,
    /// Why.
    pub reason: String,
}

impl From<ModuleReport> for ModuleSummary {
    fn from(r: ModuleReport) -> Self {
        Self {
            name: r.name,
            mapped: r.mapped,
            kept: r
                .kept
                .into_iter()
                .map(|(k, w)| (k, w.to_string()))
                .collect(),
            parameters: r.parameters,
        }
    }
}

impl From<Dropped> for DroppedTensor {
    fn from(d: Dropped) -> Self {
        Self {
            key: d.key,
            shape: d.shape,
            reason: d.reason.to_string(),
        }
    }
}

/// The release's statistics from `dir`: features (263) and conditions (66); a missing file
/// or a wrong width is an error naming the file and the width expected.
fn read_statistics(dir: &Path) -> Result<(FeatureStats, PositionStats)> {
    let features = FeatureStats::read(&dir.join("Mean.npy"), &dir.join("Std.npy"))
        .with_context(|| format!("{}: the feature statistics Mean.npy/Std.npy", dir.display()))?;
    let raw = PositionStats::read(&dir.join("Mean_raw.npy"), &dir.join("Std_raw.npy"))
        .with_context(|| {
            format!(
                "{}: the condition statistics Mean_raw.npy/Std_raw.npy",
                dir.display()
            )
        })?;
    Ok((features, raw))
}

/// The checkpoint(s) of `args`, checked to be a distilled control checkpoint where the config
/// says so.
fn read_checkpoint(
    args: &ImportOfficialArgs,
    config: &ExperimentConfig,
) -> Result<(Checkpoint, Vec<String>)> {
    let mut ckpt = Checkpoint::read(&args.ckpt)?;
    let taken = match &args.pretrained {
        Some(p) => ckpt.fill_from(Checkpoint::read(p)?),
        None => Vec::new(),
    };
    let file = args.ckpt.display();
    if !ckpt.has_prefix("controlnet.") || !ckpt.has_prefix("traj_encoder.") {
        bail!(
            "{file}: no ControlNet keys (controlnet.*, traj_encoder.*): an MLD-only checkpoint? \
             import-official needs the release's control checkpoint (adapter.ckpt)"
        );
    }
    let distilled = ckpt.tensors.contains_key(LCM_KEY);
    let wants_lcm = config.diffusion.sampler == SamplerKind::Lcm;
    if wants_lcm && !distilled {
        bail!(
            "{file}: not an LCM checkpoint (no `{LCM_KEY}`), but {} sets diffusion.sampler = \"lcm\": \
             use a config with sampler = \"ddim\" and no denoiser.guidance_embedding",
            args.config.display()
        );
    }
    if distilled != config.denoiser.guidance_embedding.is_some() {
        bail!(
            "{file}: `{LCM_KEY}` is {}, but {} has denoiser.guidance_embedding = {:?}",
            if distilled { "present" } else { "absent" },
            args.config.display(),
            config.denoiser.guidance_embedding
        );
    }
    Ok((ckpt, taken))
}

/// The four networks of the release, filled from `ckpt`.
struct Imported {
    vae: model::MotionVae,
    denoiser: model::Denoiser,
    generator: model::ControlledDenoiser,
    mapper: model::Mapper,
    report: ImportReport,
}

fn fill_all(ckpt: &Checkpoint, config: &ExperimentConfig, device: &Device) -> Result<Imported> {
    let text_dim = match ckpt.tensors.get(TEXT_KEY).map(|t| t.shape.as_slice()) {
        Some(&[_, w]) => w,
        other => bail!(
            "{}: `{TEXT_KEY}` is {other:?}; expected a matrix [d, text width]",
            ckpt.path.display()
        ),
    };
    let mut importer = Importer::new(ckpt);
    let none = |_: &str| None;
    let (vae, r_vae) = importer.fill(
        config.vae.init(device),
        "vae",
        |n| keys::vae("vae", n),
        none,
    )?;
    let base = config.denoiser.init(text_dim, device);
    let (denoiser, r_den) = importer.fill(
        base,
        "denoiser",
        |n| keys::denoiser("denoiser.denoiser", n),
        none,
    )?;
    let generator = config.control.init(denoiser.clone(), device);
    let (generator, r_gen) = importer.fill(generator, "generator", keys::generator, keys::kept)?;
    let mapper = config.mapper.init(&config.control, None, device);
    let (mapper, r_map) = importer.fill(mapper, "mapper", keys::mapper, none)?;
    let dropped = importer.finish()?;
    Ok(Imported {
        vae,
        denoiser,
        generator,
        mapper,
        report: ImportReport {
            checkpoints: Vec::new(),
            from_pretrained: Vec::new(),
            modules: [r_vae, r_den, r_gen, r_map]
                .into_iter()
                .map(Into::into)
                .collect(),
            dropped: dropped.into_iter().map(Into::into).collect(),
        },
    })
}

/// Writes one run: its config, weights and the link to the run below it (as the final path,
/// since the staging folder is renamed afterwards).
fn write_run<M: Module>(
    dir: &Path,
    config: &ExperimentConfig,
    module: M,
    link: Option<(&str, &Path)>,
) -> Result<()> {
    std::fs::create_dir_all(dir.join("checkpoint"))
        .with_context(|| format!("{}: cannot create", dir.display()))?;
    write_file(&dir.join(CONFIG), config.to_toml().as_bytes())?;
    module
        .save_file(model_file(dir))
        .with_context(|| format!("{}: cannot save the weights", dir.display()))?;
    if let Some((name, target)) = link {
        write_file(
            &dir.join(name),
            format!("{}\n", target.display()).as_bytes(),
        )?;
    }
    Ok(())
}

impl ImportOfficialArgs {
    /// Runs the import (see the module docs) and prints its report.
    pub fn run(&self) -> Result<()> {
        if self.out.exists() {
            bail!(
                "{}: already exists; import-official writes a new run and never overwrites one",
                self.out.display()
            );
        }
        let mut config = ExperimentConfig::read(&self.config)?;
        if let Some(root) = &self.data {
            config.data.root = root.clone();
        }
        let config = config.with_absolute_paths()?;
        let (ckpt, taken) = read_checkpoint(self, &config)?;
        let (features, raw) = read_statistics(&self.stats)?;
        let device = Device::flex();
        let mut imported = fill_all(&ckpt, &config, &device)?;
        imported.report.checkpoints = std::iter::once(self.ckpt.clone())
            .chain(self.pretrained.clone())
            .collect();
        imported.report.from_pretrained = taken;
        let out = std::path::absolute(&self.out)
            .with_context(|| format!("{}: cannot make the path absolute", self.out.display()))?;
        let staging = out.with_file_name(format!(
            ".{}.importing-{}",
            out.file_name()
                .map(|n| n.to_string_lossy())
                .unwrap_or_default(),
            std::process::id()
        ));
        let written = self.write(&staging, &out, &config, imported, (&features, &raw));
        if let Err(e) = written {
            let _ = std::fs::remove_dir_all(&staging);
            return Err(e);
        }
        std::fs::rename(&staging, &out)
            .with_context(|| format!("{}: cannot move the import into place", out.display()))?;
        Ok(())
    }

    /// The four runs under `staging` (to become `out`), the statistics and the report.
    fn write(
        &self,
        staging: &Path,
        out: &Path,
        config: &ExperimentConfig,
        imported: Imported,
        (features, raw): (&FeatureStats, &PositionStats),
    ) -> Result<()> {
        let Imported {
            vae,
            denoiser,
            generator,
            mapper,
            report,
        } = imported;
        write_run(&staging.join("vae"), config, vae, None)?;
        let mld = staging.join("mld");
        write_run(&mld, config, denoiser, Some((VAE_LINK, &out.join("vae"))))?;
        save_stats(&mld, features)?;
        let control = staging.join("control");
        write_run(
            &control,
            config,
            generator,
            Some((MLD_LINK, &out.join("mld"))),
        )?;
        let conditions = ConditionStats {
            trajectory: raw.clone(),
            keypose: raw.clone(),
        };
        save_condition_stats(&control, &conditions)?;
        write_run(
            staging,
            config,
            mapper,
            Some((CONTROL_LINK, &out.join("control"))),
        )?;
        write_json(&staging.join(REPORT), &report)?;
        print_report(&report, out);
        Ok(())
    }
}

fn print_report(report: &ImportReport, out: &Path) {
    println!(
        "imported {} into {}",
        report
            .checkpoints
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(" + "),
        out.display()
    );
    for m in &report.modules {
        println!(
            "  {:<10} {:>4} tensors mapped, {} kept, {:>11} parameters",
            m.name,
            m.mapped.len(),
            m.kept.len(),
            m.parameters
        );
        for (key, why) in &m.kept {
            println!("    kept {key}: {why}");
        }
    }
    println!("  {} official tensors dropped:", report.dropped.len());
    for d in &report.dropped {
        println!("    {} {:?}: {}", d.key, d.shape, d.reason);
    }
    if !report.from_pretrained.is_empty() {
        println!(
            "  {} tensors from --pretrained",
            report.from_pretrained.len()
        );
    }
    println!(
        "runs: {} (align: animate, serve, evaluate), {}/control, {}/mld, {}/vae",
        out.display(),
        out.display(),
        out.display(),
        out.display()
    );
}
