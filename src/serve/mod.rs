//! `s2a serve`: the storyboard editor in the browser. A local HTTP server (axum) serves one
//! static page ([`assets`]) and an API over `s2a animate` ([`jobs`]):
//!
//! - `GET /api/words`: the action words the generator was trained on;
//! - `POST /api/animate[?replaces=ID]`: a storyboard JSON → `{"job": ID}` (400 naming the
//!   frame and field of a bad storyboard; 413 above [`BODY_LIMIT`] bytes; 429 with
//!   `Retry-After` past `--max-queued`); `replaces` cancels that earlier job first;
//! - `POST /api/jobs/ID/edit`: `{"clip": K, "moves": ["pelvis:20:0.3,0,0.5", …]}` → a new job
//!   regenerating clip `K` of job `ID` from its moved 3D trajectory;
//! - `GET /api/jobs/ID`: its state (queued with its place, running with its progress and
//!   preview count, done with `animation.json`, failed with the error, cancelled);
//! - `GET /api/jobs/ID/preview`: the running job's animation so far ([`jobs::Preview`]);
//! - `POST /api/jobs/ID/cancel`: stops it at its next clip or junction;
//! - `GET /api/jobs/ID/files/NAME`: one of the job's exports ([`jobs::EXPORTS`]).
//!
//! One animation runs at a time on the one loaded generator; the others queue. Every request
//! passes [`guard`] first (Host, Origin, token, Content-Type). Static files are compiled in
//! and result files are looked up by name in a fixed list, so no path can leave their folders.

pub mod assets;
pub mod bench;
pub mod guard;
pub mod jobs;

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{Context, Result};
use axum::Router;
use axum::body::Bytes;
use axum::extract::{DefaultBodyLimit, Path, Query, State};
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use serde::Deserialize;

use jobs::{Cancel, JobId, Jobs, Limits};

/// The largest request body, bytes (a storyboard of dozens of frames is far below it).
pub const BODY_LIMIT: usize = 1 << 20;

/// `s2a serve` arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct ServeArgs {
    /// A `train-align` run: its mapper reads the sketches, its control run generates.
    #[arg(long)]
    pub align: PathBuf,
    /// The align run's control run (checked against its link).
    #[arg(long)]
    pub control: Option<PathBuf>,
    /// Port (0: any free one; the address is printed).
    #[arg(long, default_value_t = 8080)]
    pub port: u16,
    /// Address to bind; loopback unless told otherwise.
    #[arg(long, default_value = "127.0.0.1")]
    pub host: std::net::IpAddr,
    /// Folder of the jobs' outputs, kept across restarts (new ids continue after the highest
    /// there). By default a fresh private folder (mode 0700) under the user's cache.
    #[arg(long)]
    pub jobs: Option<PathBuf>,
    /// Precomputed text embeddings `(N, D)` (.npy) with `FILE.txt` beside it naming their
    /// texts, read instead of the run's text encoder (as `animate --text-embeddings`).
    #[arg(long, value_name = "FILE.npy")]
    pub text_embeddings: Option<PathBuf>,
    /// Another name the `Host` header may carry besides the bound address and the loopback
    /// names (repeat for each); requests naming any other host are refused.
    #[arg(long, value_name = "NAME")]
    pub allow_host: Vec<String>,
    /// Jobs that may wait at once; past it a submission gets 429 with `Retry-After`.
    #[arg(long, default_value_t = 8, value_parser = clap::value_parser!(u64).range(1..))]
    pub max_queued: u64,
    /// Finished jobs whose status stays in memory; older ones are read back from their
    /// folders, which stay on disk.
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u64).range(1..))]
    pub keep_jobs: u64,
    /// Clips and junctions of one job generated at once (as `animate --workers`).
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u64).range(1..))]
    pub workers: u64,
    /// A secret every request must carry (`Authorization: Bearer TOKEN`, or the cookie the
    /// printed URL sets); required to bind a non-loopback address. Also `S2A_TOKEN`.
    #[arg(long)]
    pub token: Option<String>,
}

/// What the handlers share.
struct App {
    jobs: Jobs,
    words: Vec<String>,
}

type Shared = State<Arc<App>>;

/// A response with `status` and a plain-text `message`.
fn error(status: StatusCode, message: impl Into<String>) -> Response {
    (
        status,
        [(header::CONTENT_TYPE, "text/plain; charset=utf-8")],
        message.into(),
    )
        .into_response()
}

/// The router over `jobs`, with `words` for `/api/words`, behind `guard`.
pub fn router(jobs: Jobs, words: Vec<String>, guard: guard::Guard) -> Router {
    let app = Arc::new(App { jobs, words });
    Router::new()
        .route("/", get(|| async { assets::page("index.html") }))
        .route(
            "/static/{name}",
            get(|Path(name): Path<String>| async move { assets::page(&name) }),
        )
        .route(
            "/api/words",
            get(|State(app): Shared| async move { axum::Json(app.words.clone()) }),
        )
        .route("/api/animate", post(animate))
        .route("/api/jobs/{id}", get(status))
        .route("/api/jobs/{id}/edit", post(edit))
        .route("/api/jobs/{id}/cancel", post(cancel))
        .route("/api/jobs/{id}/preview", get(preview))
        .route("/api/jobs/{id}/files/{name}", get(file))
        .layer(DefaultBodyLimit::max(BODY_LIMIT))
        .layer(axum::middleware::from_fn_with_state(
            Arc::new(guard),
            guard::check,
        ))
        .with_state(app)
}

/// The query of `POST /api/animate`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct AnimateQuery {
    /// An earlier job of the same storyboard, cancelled first.
    replaces: Option<JobId>,
}

async fn animate(State(app): Shared, Query(q): Query<AnimateQuery>, body: Bytes) -> Response {
    let text = String::from_utf8_lossy(&body);
    match data::storyboard::Storyboard::parse(&text, std::path::Path::new("storyboard")) {
        Ok(board) => {
            if let Some(old) = q.replaces {
                app.jobs.cancel(old);
            }
            submitted(app.jobs.submit(jobs::Request::Animate(board)))
        }
        Err(e) => error(StatusCode::BAD_REQUEST, e.to_string()),
    }
}

async fn cancel(State(app): Shared, Path(id): Path<JobId>) -> Response {
    let state = match app.jobs.cancel(id) {
        Cancel::Unknown => return error(StatusCode::NOT_FOUND, format!("no job {id}")),
        Cancel::Finished => {
            return error(
                StatusCode::CONFLICT,
                format!("job {id} has already finished"),
            );
        }
        Cancel::Dequeued => "cancelled",
        Cancel::Stopping => "stopping",
    };
    axum::Json(serde_json::json!({ "job": id, "state": state })).into_response()
}

async fn preview(State(app): Shared, Path(id): Path<JobId>) -> Response {
    match app.jobs.preview(id) {
        Some(p) => axum::Json(p.as_ref().clone()).into_response(),
        None => error(
            StatusCode::NOT_FOUND,
            format!("job {id} is not running or has shown nothing yet"),
        ),
    }
}

/// The answer to a submission: the job id, 429 with `Retry-After` where the queue is full.
fn submitted(result: Result<Option<JobId>>) -> Response {
    match result {
        Ok(Some(id)) => axum::Json(serde_json::json!({ "job": id })).into_response(),
        Ok(None) => {
            let mut r = error(
                StatusCode::TOO_MANY_REQUESTS,
                "the queue is full (--max-queued): try again when a job has finished",
            );
            r.headers_mut()
                .insert(header::RETRY_AFTER, header::HeaderValue::from_static("5"));
            r
        }
        Err(e) => error(StatusCode::INTERNAL_SERVER_ERROR, format!("{e:#}")),
    }
}

/// The body of `POST /api/jobs/ID/edit`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct EditBody {
    clip: usize,
    moves: Vec<String>,
}

async fn edit(State(app): Shared, Path(id): Path<JobId>, body: Bytes) -> Response {
    let parsed: Result<EditBody, _> = serde_json::from_slice(&body);
    let body = match parsed {
        Ok(b) => b,
        Err(e) => return error(StatusCode::BAD_REQUEST, format!("edit: {e}")),
    };
    let moves: Result<Vec<experiments::animate::edit::Move>, String> =
        body.moves.iter().map(|m| m.parse()).collect();
    let moves = match moves {
        Ok(m) if !m.is_empty() => m,
        Ok(_) => {
            return error(
                StatusCode::BAD_REQUEST,
                "edit: moves: expected at least one move",
            );
        }
        Err(e) => return error(StatusCode::BAD_REQUEST, format!("edit: moves: {e}")),
    };
    let Some(dir) = app.jobs.finished_dir(id) else {
        return error(
            StatusCode::NOT_FOUND,
            format!("job {id}: no finished animation to edit"),
        );
    };
    submitted(app.jobs.submit(jobs::Request::Edit {
        dir,
        clip: body.clip,
        moves,
    }))
}

async fn status(State(app): Shared, Path(id): Path<JobId>) -> Response {
    match app.jobs.status(id) {
        Some(s) => axum::Json(s).into_response(),
        None => error(StatusCode::NOT_FOUND, format!("no job {id}")),
    }
}

async fn file(State(app): Shared, Path((id, name)): Path<(JobId, String)>) -> Response {
    let Some(kind) = jobs::EXPORTS.iter().find(|(n, _)| *n == name) else {
        return error(StatusCode::NOT_FOUND, format!("{name:?} is not an export"));
    };
    let Some(dir) = app.jobs.finished_dir(id) else {
        return error(StatusCode::NOT_FOUND, format!("job {id} has no results"));
    };
    match tokio::fs::read(dir.join(kind.0)).await {
        Ok(bytes) => ([(header::CONTENT_TYPE, kind.1)], bytes).into_response(),
        Err(e) => error(StatusCode::NOT_FOUND, format!("{name}: {e}")),
    }
}

/// A fresh private folder (mode 0700, never one that exists) for the jobs, under the user's
/// cache (`$XDG_CACHE_HOME` or `~/.cache`, else the temporary folder): `s2a/serve/jobs-TIME-PID`.
fn fresh_jobs_dir() -> Result<PathBuf> {
    let cache = std::env::var_os("XDG_CACHE_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache")))
        .unwrap_or_else(std::env::temp_dir);
    let base = cache.join("s2a").join("serve");
    std::fs::create_dir_all(&base).with_context(|| format!("{}: cannot create", base.display()))?;
    let time = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    for attempt in 0..100 {
        let dir = base.join(format!("jobs-{time}-{}-{attempt}", std::process::id()));
        let mut builder = std::fs::DirBuilder::new();
        #[cfg(unix)]
        std::os::unix::fs::DirBuilderExt::mode(&mut builder, 0o700);
        match builder.create(&dir) {
            Ok(()) => return Ok(dir),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(e).with_context(|| format!("{}: cannot create", dir.display())),
        }
    }
    anyhow::bail!("{}: no fresh jobs folder after 100 tries", base.display())
}

/// The token of `args` (or `S2A_TOKEN`); an error where a non-loopback address has none.
fn token_of(args: &ServeArgs) -> Result<Option<String>> {
    let token = args
        .token
        .clone()
        .or_else(|| std::env::var("S2A_TOKEN").ok())
        .filter(|t| !t.is_empty());
    if token.is_none() && !args.host.is_loopback() {
        anyhow::bail!(
            "--host {}: a non-loopback address serves anyone on the network; give --token TOKEN (or S2A_TOKEN)",
            args.host
        );
    }
    Ok(token)
}

/// Runs `s2a serve` until interrupted.
pub fn serve(args: &ServeArgs) -> Result<()> {
    let token = token_of(args)?;
    let root = match &args.jobs {
        Some(dir) => dir.clone(),
        None => fresh_jobs_dir()?,
    };
    let limits = Limits {
        max_queued: args.max_queued as usize,
        keep_jobs: args.keep_jobs as usize,
        workers: args.workers as usize,
    };
    let (align, control, embeddings) = (
        args.align.clone(),
        args.control.clone(),
        args.text_embeddings.clone(),
    );
    let load = move || {
        experiments::animate::animator::Animator::load(
            &align,
            control.as_deref(),
            embeddings.as_deref(),
        )
    };
    let (jobs, words) = Jobs::start(load, root.clone(), limits)?;
    let words = words.unwrap_or_else(|| {
        eprintln!(
            "warning: the generator's training split cannot be read: no action words to suggest"
        );
        Vec::new()
    });
    let runtime = tokio::runtime::Runtime::new().context("starting the HTTP runtime")?;
    runtime.block_on(async move {
        let listener = tokio::net::TcpListener::bind(SocketAddr::new(args.host, args.port))
            .await
            .with_context(|| format!("cannot listen on {}:{}", args.host, args.port))?;
        let addr = listener.local_addr()?;
        let query = token
            .as_ref()
            .map(|t| format!("?token={t}"))
            .unwrap_or_default();
        println!(
            "s2a serve: http://{addr}/{query} (jobs in {})",
            root.display()
        );
        let guard = guard::Guard::new(addr, &args.allow_host, token);
        axum::serve(listener, router(jobs, words, guard))
            .with_graceful_shutdown(async {
                let _ = tokio::signal::ctrl_c().await;
            })
            .await
            .context("serving")
    })
}
