//! The job queue behind `POST /api/animate`: one worker thread runs `s2a animate` on one job
//! at a time, in submission order; each job writes into `ROOT/ID`.

use std::collections::{BTreeMap, VecDeque};
use std::path::PathBuf;
use std::sync::mpsc::{Sender, channel};
use std::sync::{Arc, Mutex};

use anyhow::{Context, Result};
use data::storyboard::Storyboard;
use experiments::animate::edit::Move;
use experiments::animate::{AnimateArgs, Step};
use serde::Serialize;

/// A job's number.
pub type JobId = u64;

/// What a job does.
#[derive(Debug, Clone)]
pub enum Request {
    /// Animate a storyboard.
    Animate(Storyboard),
    /// The editing loop on a finished job's folder.
    Edit {
        /// The finished job's output.
        dir: PathBuf,
        /// The clip to regenerate.
        clip: usize,
        /// The moves of its 3D trajectory.
        moves: Vec<Move>,
    },
}

/// Where a job is.
#[derive(Debug, Clone, Serialize)]
#[serde(tag = "state", rename_all = "snake_case")]
pub enum Status {
    /// Waiting; `place` 1 runs next.
    Queued {
        /// Its place in the queue.
        place: usize,
    },
    /// Running; the last clip or junction done.
    Running {
        /// Progress, once a clip is done.
        step: Option<Step>,
    },
    /// Written.
    Done {
        /// Its `animation.json`.
        record: serde_json::Value,
    },
    /// Refused or failed.
    Failed {
        /// Why.
        error: String,
    },
}

/// The files a finished job serves, with their content types.
pub const EXPORTS: [(&str, &str); 8] = [
    ("animation.json", "application/json"),
    ("animation.bvh", "text/plain; charset=utf-8"),
    ("animation.gif", "image/gif"),
    ("animation_sheet.png", "image/png"),
    ("animation.joints.npy", "application/octet-stream"),
    ("animation.features.npy", "application/octet-stream"),
    ("storyboard.json", "application/json"),
    ("edit.png", "image/png"),
];

#[derive(Default)]
struct Table {
    next: JobId,
    queue: VecDeque<JobId>,
    status: BTreeMap<JobId, Status>,
}

/// The queue and its worker.
/// The runs a job generates with: the align run, its control run (checked against its link
/// when given), and precomputed text embeddings that replace the text encoder.
#[derive(Debug, Clone)]
pub struct Runs {
    /// The `train-align` run.
    pub align: PathBuf,
    /// Its control run.
    pub control: Option<PathBuf>,
    /// `--text-embeddings FILE.npy`.
    pub text_embeddings: Option<PathBuf>,
}

#[derive(Clone)]
pub struct Jobs {
    table: Arc<Mutex<Table>>,
    sender: Sender<(JobId, Request)>,
    root: PathBuf,
    max_queued: usize,
}

impl Jobs {
    /// A queue of at most `max_queued` waiting jobs writing into `root`, generating with `runs`.
    pub fn start(runs: Runs, root: PathBuf, max_queued: usize) -> Result<Self> {
        std::fs::create_dir_all(&root)
            .with_context(|| format!("{}: cannot create", root.display()))?;
        let table = Arc::new(Mutex::new(Table {
            next: first_free_id(&root)?,
            ..Table::default()
        }));
        let (sender, receiver) = channel::<(JobId, Request)>();
        let (worker_table, worker_root) = (table.clone(), root.clone());
        std::thread::Builder::new()
            .name("s2a-serve-jobs".into())
            .spawn(move || {
                for (id, request) in receiver {
                    let set = |s: Status| {
                        let mut t = worker_table.lock().expect("job table");
                        t.queue.retain(|&q| q != id);
                        t.status.insert(id, s);
                    };
                    set(Status::Running { step: None });
                    let report = |step: Step| set(Status::Running { step: Some(step) });
                    let out = worker_root.join(id.to_string());
                    // a panic anywhere in the pipeline fails this job, not the server
                    let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                        run(&runs, &worker_root, id, request, &report)
                    }))
                    .unwrap_or_else(|panic| {
                        Err(anyhow::anyhow!(
                            "the job panicked: {}",
                            panic_message(panic.as_ref())
                        ))
                    })
                    .and_then(|()| read_record(&out));
                    set(match outcome {
                        Ok(record) => Status::Done { record },
                        Err(e) => Status::Failed {
                            error: format!("{e:#}"),
                        },
                    });
                }
            })
            .context("starting the job worker")?;
        Ok(Self {
            table,
            sender,
            root,
            max_queued,
        })
    }

    /// Queues `request`: its id, or `None` where `max_queued` jobs already wait.
    pub fn submit(&self, request: Request) -> Result<Option<JobId>> {
        let mut t = self.table.lock().expect("job table");
        if t.queue.len() >= self.max_queued {
            return Ok(None);
        }
        let id = t.next;
        t.next += 1;
        t.queue.push_back(id);
        let place = t.queue.len();
        t.status.insert(id, Status::Queued { place });
        self.sender
            .send((id, request))
            .context("the job worker has stopped")?;
        Ok(Some(id))
    }

    /// Where job `id` is.
    pub fn status(&self, id: JobId) -> Option<Status> {
        let t = self.table.lock().expect("job table");
        match t.status.get(&id)? {
            Status::Queued { .. } => {
                let place = t.queue.iter().position(|&q| q == id).map_or(1, |p| p + 1);
                Some(Status::Queued { place })
            }
            s => Some(s.clone()),
        }
    }

    /// The output folder of job `id` once it is done.
    pub fn finished_dir(&self, id: JobId) -> Option<PathBuf> {
        let t = self.table.lock().expect("job table");
        matches!(t.status.get(&id), Some(Status::Done { .. }))
            .then(|| self.root.join(id.to_string()))
    }
}

/// The id after every job that `root` already holds (a folder `N` or a file `N.*`), so that a
/// reused jobs folder keeps every earlier result.
fn first_free_id(root: &std::path::Path) -> Result<JobId> {
    let entries = std::fs::read_dir(root)
        .with_context(|| format!("{}: cannot list the jobs folder", root.display()))?;
    let taken = entries
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().to_string();
            let stem = name.split('.').next().unwrap_or("").to_string();
            stem.parse::<JobId>().ok()
        })
        .max();
    Ok(taken.map_or(0, |id| id + 1))
}

/// The message of a caught panic.
fn panic_message(panic: &(dyn std::any::Any + Send)) -> String {
    match (panic.downcast_ref::<&str>(), panic.downcast_ref::<String>()) {
        (Some(s), _) => s.to_string(),
        (_, Some(s)) => s.clone(),
        _ => "(no message)".into(),
    }
}

fn read_record(out: &std::path::Path) -> Result<serde_json::Value> {
    let file = out.join("animation.json");
    let text = std::fs::read_to_string(&file)
        .with_context(|| format!("{}: cannot read", file.display()))?;
    Ok(serde_json::from_str(&text)?)
}

/// Runs one job into `root/id`.
fn run(
    runs: &Runs,
    root: &std::path::Path,
    id: JobId,
    request: Request,
    report: &dyn Fn(Step),
) -> Result<()> {
    let mut args = AnimateArgs {
        align: runs.align.clone(),
        control: runs.control.clone(),
        text_embeddings: runs.text_embeddings.clone(),
        out: root.join(id.to_string()),
        ..AnimateArgs::defaults(20)
    };
    match request {
        Request::Animate(board) => {
            let file = root.join(format!("{id}.storyboard.json"));
            std::fs::write(&file, serde_json::to_string_pretty(&board)?)
                .with_context(|| format!("{}: cannot write", file.display()))?;
            args.storyboard = Some(file);
        }
        Request::Edit { dir, clip, moves } => {
            (args.edit, args.clip, args.moves) = (Some(dir), Some(clip), moves);
        }
    }
    args.run_with(report).map(|_| ())
}
