//! The job queue behind `POST /api/animate`: one worker thread holds the loaded generator
//! ([`Animator`]) and runs one job at a time, in submission order; each job writes into
//! `ROOT/ID`. While a job runs, the animation so far is kept as a [`Preview`]; a job can be
//! cancelled (it stops at its next clip or junction, and `ROOT/ID/cancelled.json` says so).
//! Finished jobs' status is kept for the last `keep_jobs`; older ones are read back from their
//! folders.

use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::path::{Path, PathBuf};
use std::sync::mpsc::{Sender, channel};
use std::sync::{Arc, Mutex};

use anyhow::{Context, Result};
use data::storyboard::Storyboard;
use experiments::animate::animator::{Animator, Cancelled, Partial};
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
    /// Running.
    Running {
        /// The last clip or junction done.
        step: Option<Step>,
        /// How many previews it has published (`GET /api/jobs/ID/preview`).
        previews: u64,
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
    /// Stopped before the end (a newer animation replaced it).
    Cancelled,
}

impl Status {
    fn finished(&self) -> bool {
        matches!(
            self,
            Self::Done { .. } | Self::Failed { .. } | Self::Cancelled
        )
    }
}

/// The animation so far of a running job: the generated joints `[T][22][3]` (metres, rounded
/// to 0.1 mm), the first frame of each clip, and the step it shows.
#[derive(Debug, Clone, Serialize)]
pub struct Preview {
    /// The job.
    pub job: JobId,
    /// Its number among the job's previews (1 for the first clip).
    pub version: u64,
    /// What was just done.
    pub step: Step,
    /// First frame of each clip.
    pub starts: Vec<usize>,
    /// Global joints per frame.
    pub joints: Vec<Vec<[f32; 3]>>,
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

/// A finished job's record.
const RECORD: &str = "animation.json";

/// The file that marks a cancelled job's folder.
pub const CANCELLED: &str = "cancelled.json";

/// How much the queue holds and how a job is run.
#[derive(Debug, Clone, Copy)]
pub struct Limits {
    /// Jobs that may wait at once.
    pub max_queued: usize,
    /// Finished jobs whose status stays in memory.
    pub keep_jobs: usize,
    /// Clips and junctions of one job generated at once (`animate --workers`).
    pub workers: usize,
}

#[derive(Default)]
struct Table {
    next: JobId,
    queue: VecDeque<JobId>,
    status: BTreeMap<JobId, Status>,
    /// Finished jobs in memory, oldest first.
    finished: VecDeque<JobId>,
    /// Jobs asked to stop.
    cancelled: BTreeSet<JobId>,
    /// The running job's latest preview.
    preview: Option<Arc<Preview>>,
}

impl Table {
    /// Records `id`'s end, forgets its preview, and drops the oldest finished statuses past
    /// `keep` (their folders stay).
    fn finish(&mut self, id: JobId, status: Status, keep: usize) {
        self.cancelled.remove(&id);
        self.preview = None;
        self.status.insert(id, status);
        self.finished.retain(|&f| f != id);
        self.finished.push_back(id);
        while self.finished.len() > keep {
            if let Some(old) = self.finished.pop_front() {
                self.status.remove(&old);
            }
        }
    }
}

/// The answer to a cancellation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cancel {
    /// It was waiting and will not run.
    Dequeued,
    /// It runs and stops at its next clip or junction.
    Stopping,
    /// It had already finished.
    Finished,
    /// No such job in memory.
    Unknown,
}

/// The queue and its worker.
#[derive(Clone)]
pub struct Jobs {
    table: Arc<Mutex<Table>>,
    sender: Sender<(JobId, Request)>,
    root: PathBuf,
    limits: Limits,
}

impl Jobs {
    /// Starts the worker: it loads the generator with `load` (the server is up once it has),
    /// then runs jobs into `root`. The generator's trained words, `None` where unknown.
    pub fn start(
        load: impl FnOnce() -> Result<Animator> + Send + 'static,
        root: PathBuf,
        limits: Limits,
    ) -> Result<(Self, Option<Vec<String>>)> {
        std::fs::create_dir_all(&root)
            .with_context(|| format!("{}: cannot create", root.display()))?;
        let table = Arc::new(Mutex::new(Table {
            next: first_free_id(&root)?,
            ..Table::default()
        }));
        let (sender, receiver) = channel::<(JobId, Request)>();
        let (loaded, ready) = channel::<Result<Option<Vec<String>>>>();
        let worker = Worker {
            table: table.clone(),
            root: root.clone(),
            keep_jobs: limits.keep_jobs,
            workers: limits.workers,
        };
        std::thread::Builder::new()
            .name("s2a-serve-jobs".into())
            .spawn(move || {
                let mut animator = match load() {
                    Ok(a) => a,
                    Err(e) => return drop(loaded.send(Err(e))),
                };
                let _ = loaded.send(Ok(animator.words().map(<[String]>::to_vec)));
                for (id, request) in receiver {
                    worker.run(&mut animator, id, request);
                }
            })
            .context("starting the job worker")?;
        let words = ready
            .recv()
            .context("the job worker stopped while loading")??;
        let jobs = Self {
            table,
            sender,
            root,
            limits,
        };
        Ok((jobs, words))
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Table> {
        self.table.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Queues `request`: its id, or `None` where `max_queued` jobs already wait.
    pub fn submit(&self, request: Request) -> Result<Option<JobId>> {
        let mut t = self.lock();
        if t.queue.len() >= self.limits.max_queued {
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

    /// Asks job `id` to stop.
    pub fn cancel(&self, id: JobId) -> Cancel {
        let mut t = self.lock();
        match t.status.get(&id) {
            None => Cancel::Unknown,
            Some(s) if s.finished() => Cancel::Finished,
            Some(Status::Queued { .. }) => {
                t.queue.retain(|&q| q != id);
                t.cancelled.insert(id);
                t.status.insert(id, Status::Cancelled);
                Cancel::Dequeued
            }
            Some(_) => {
                t.cancelled.insert(id);
                Cancel::Stopping
            }
        }
    }

    /// Where job `id` is: in memory, else read back from its folder (a job evicted from
    /// memory, or one of an earlier server on the same folder).
    pub fn status(&self, id: JobId) -> Option<Status> {
        {
            let t = self.lock();
            match t.status.get(&id) {
                Some(Status::Queued { .. }) => {
                    let place = t.queue.iter().position(|&q| q == id).map_or(1, |p| p + 1);
                    return Some(Status::Queued { place });
                }
                Some(s) => return Some(s.clone()),
                None if id >= t.next => return None,
                None => {}
            }
        }
        let dir = self.root.join(id.to_string());
        if dir.join(CANCELLED).is_file() {
            return Some(Status::Cancelled);
        }
        read_record(&dir).ok().map(|record| Status::Done { record })
    }

    /// The latest preview of job `id` while it runs.
    pub fn preview(&self, id: JobId) -> Option<Arc<Preview>> {
        self.lock().preview.clone().filter(|p| p.job == id)
    }

    /// The output folder of job `id` once it is done (known from memory, else from its
    /// folder, without reading its record).
    pub fn finished_dir(&self, id: JobId) -> Option<PathBuf> {
        let dir = self.root.join(id.to_string());
        let t = self.lock();
        let done = match t.status.get(&id) {
            Some(s) => matches!(s, Status::Done { .. }),
            None => id < t.next && !dir.join(CANCELLED).exists() && dir.join(RECORD).is_file(),
        };
        done.then_some(dir)
    }
}

/// The worker's side of the table.
struct Worker {
    table: Arc<Mutex<Table>>,
    root: PathBuf,
    keep_jobs: usize,
    workers: usize,
}

impl Worker {
    fn lock(&self) -> std::sync::MutexGuard<'_, Table> {
        self.table.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Runs job `id` (unless it was cancelled while it waited) and records how it ended.
    fn run(&self, animator: &mut Animator, id: JobId, request: Request) {
        let out = self.root.join(id.to_string());
        let waited_out = self.lock().cancelled.contains(&id);
        let outcome = match waited_out {
            true => Err(Cancelled.into()),
            false => {
                self.set(
                    id,
                    Status::Running {
                        step: None,
                        previews: 0,
                    },
                );
                // a panic anywhere in the pipeline fails this job, not the server
                std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                    self.animate(animator, id, request)
                }))
                .unwrap_or_else(|panic| {
                    Err(anyhow::anyhow!(
                        "the job panicked: {}",
                        panic_message(panic.as_ref())
                    ))
                })
                .and_then(|()| read_record(&out))
            }
        };
        let status = match outcome {
            Ok(record) => Status::Done { record },
            Err(e) if e.is::<Cancelled>() => match mark_cancelled(&out, id) {
                Ok(()) => Status::Cancelled,
                Err(e) => Status::Failed {
                    error: format!("cancelled, but {e:#}"),
                },
            },
            Err(e) => Status::Failed {
                error: format!("{e:#}"),
            },
        };
        self.finish(id, status);
    }

    fn set(&self, id: JobId, status: Status) {
        let mut t = self.lock();
        t.queue.retain(|&q| q != id);
        t.status.insert(id, status);
    }

    fn finish(&self, id: JobId, status: Status) {
        self.lock().finish(id, status, self.keep_jobs);
    }

    /// One job into `root/id`, publishing a preview at every step and stopping where it
    /// was cancelled.
    fn animate(&self, animator: &mut Animator, id: JobId, request: Request) -> Result<()> {
        let mut args = AnimateArgs {
            out: self.root.join(id.to_string()),
            workers: self.workers,
            ..AnimateArgs::defaults(20)
        };
        match request {
            Request::Animate(board) => {
                let file = self.root.join(format!("{id}.storyboard.json"));
                std::fs::write(&file, serde_json::to_string_pretty(&board)?)
                    .with_context(|| format!("{}: cannot write", file.display()))?;
                args.storyboard = Some(file);
            }
            Request::Edit { dir, clip, moves } => {
                (args.edit, args.clip, args.moves) = (Some(dir), Some(clip), moves);
            }
        }
        let mut version = 0;
        let mut watch = |p: Partial| -> Result<()> {
            if self.lock().cancelled.contains(&id) {
                return Err(Cancelled.into());
            }
            version += 1;
            let preview = preview_of(id, version, &p)?;
            let mut t = self.lock();
            t.preview = Some(Arc::new(preview));
            t.status.insert(
                id,
                Status::Running {
                    step: Some(p.step),
                    previews: version,
                },
            );
            Ok(())
        };
        animator.animate(&args, &mut watch).map(|_| ())
    }
}

/// The preview of `partial`, number `version` of job `id`.
fn preview_of(id: JobId, version: u64, partial: &Partial) -> Result<Preview> {
    let round = |v: f32| (v * 1e4).round() / 1e4;
    let joints = partial
        .joints()?
        .iter()
        .map(|pose| pose.iter().map(|p| p.map(round)).collect())
        .collect();
    Ok(Preview {
        job: id,
        version,
        step: partial.step,
        starts: partial.starts.clone(),
        joints,
    })
}

/// Writes `out/cancelled.json`: the folder of a job that was stopped.
fn mark_cancelled(out: &Path, id: JobId) -> Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("{}: cannot create", out.display()))?;
    let note = serde_json::json!({"job": id, "state": "cancelled",
        "why": "stopped before its end (POST /api/jobs/ID/cancel, or a newer animation that replaced it)"});
    experiments::shared::artifacts::write_json(&out.join(CANCELLED), &note)
}

/// The id after every job that `root` already holds (a folder `N` or a file `N.*`), so that a
/// reused jobs folder keeps every earlier result.
fn first_free_id(root: &Path) -> Result<JobId> {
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

fn read_record(out: &Path) -> Result<serde_json::Value> {
    let file = out.join(RECORD);
    let text = std::fs::read_to_string(&file)
        .with_context(|| format!("{}: cannot read", file.display()))?;
    Ok(serde_json::from_str(&text)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finished_statuses_past_keep_are_dropped_oldest_first_and_running_ones_stay() {
        let mut t = Table::default();
        t.status.insert(
            9,
            Status::Running {
                step: None,
                previews: 0,
            },
        );
        for id in 0..5 {
            t.finish(id, Status::Cancelled, 2);
        }
        assert_eq!(t.status.keys().copied().collect::<Vec<_>>(), vec![3, 4, 9]);
        // a job finishing twice (cancelled while it ended) is counted once
        t.finish(4, Status::Failed { error: "x".into() }, 2);
        assert_eq!(t.finished, VecDeque::from(vec![3, 4]));
    }

    #[test]
    fn ids_continue_after_every_job_on_disk() {
        let dir = tempfile::tempdir().unwrap();
        assert_eq!(first_free_id(dir.path()).unwrap(), 0);
        std::fs::create_dir(dir.path().join("3")).unwrap();
        std::fs::write(dir.path().join("7.storyboard.json"), "{}").unwrap();
        std::fs::create_dir(dir.path().join("notes")).unwrap();
        assert_eq!(first_free_id(dir.path()).unwrap(), 8);
    }
}
