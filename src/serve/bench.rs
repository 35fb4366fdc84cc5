//! `s2a bench serve`: the editor's latency through its HTTP API on loopback. A server of
//! this binary is started in-process on the generator of `configs/tiny.toml`'s shapes
//! (random weights, random text embeddings: the cost of a clip depends on the shapes), warmed
//! with one animation, then `examples/storyboards/walk_jump_sit.json` (three frames) is
//! animated three times: seconds from the POST to the first clip's preview, to the last
//! junction's, and to the whole animation exported, medians.

use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use data::storyboard::Storyboard;
use experiments::animate::animator::Animator;
use experiments::bench::Measurement;
use experiments::shared::config::ExperimentConfig;
use experiments::shared::texts::{EmbeddingFile, TextSource};

use super::jobs::{Jobs, Limits};

/// The storyboard it animates.
const STORYBOARD: &str = "examples/storyboards/walk_jump_sit.json";

/// Random embeddings of every text `board` needs, at `config`'s text width.
fn embeddings(board: &Storyboard) -> EmbeddingFile {
    let (actions, junctions) = experiments::animate::texts_of(board);
    let mut lines: Vec<String> = actions
        .iter()
        .chain(&junctions)
        .map(|w| data::captions::simplified_text(w))
        .collect();
    lines.push(String::new());
    let dim = experiments::bench::mld::TEXT_DIM;
    let rows = (0..lines.len() * dim)
        .map(|i| ((i * 37) % 19) as f32 / 19.0 - 0.5)
        .collect();
    EmbeddingFile {
        path: PathBuf::from("random"),
        list: PathBuf::from("random.txt"),
        lines,
        dim,
        rows,
    }
}

/// One HTTP/1.1 exchange with the server at `addr`: the status and the body.
fn exchange(addr: &str, method: &str, path: &str, body: &[u8]) -> Result<(u16, Vec<u8>)> {
    let mut stream = std::net::TcpStream::connect(addr).with_context(|| addr.to_string())?;
    let head = format!(
        "{method} {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n",
        body.len()
    );
    stream.write_all(head.as_bytes())?;
    stream.write_all(body)?;
    let mut reply = Vec::new();
    stream.read_to_end(&mut reply)?;
    let split = reply
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .context("no header end in the answer")?;
    let code = String::from_utf8_lossy(&reply[..split])
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .context("no status line")?;
    Ok((code, reply[split + 4..].to_vec()))
}

/// One animation through the API, seconds.
struct Latency {
    /// To the first clip's preview.
    first: f64,
    /// To the last preview: every clip generated and every junction blended.
    blended: f64,
    /// To the whole animation, exported.
    whole: f64,
    /// Generating the clips, blending the junctions: the record's own timing, summed over
    /// the workers that ran side by side.
    clips: f64,
    junctions: f64,
}

/// Submits `board`, of `steps` clips and junctions, and follows it to its end.
fn animate_once(addr: &str, board: &[u8], steps: u64) -> Result<Latency> {
    let started = Instant::now();
    let (code, body) = exchange(addr, "POST", "/api/animate", board)?;
    if code != 200 {
        bail!(
            "POST /api/animate: {code} {}",
            String::from_utf8_lossy(&body)
        );
    }
    let job: serde_json::Value = serde_json::from_slice(&body)?;
    let id = job["job"].as_u64().context("a job id")?;
    let (mut first, mut blended) = (None, None);
    loop {
        let (_, body) = exchange(addr, "GET", &format!("/api/jobs/{id}"), b"")?;
        let s: serde_json::Value = serde_json::from_slice(&body)?;
        let previews = s["previews"].as_u64().unwrap_or(0);
        if blended.is_none() && previews >= steps {
            blended = Some(started.elapsed().as_secs_f64());
        }
        if first.is_none() && previews > 0 {
            let (code, _) = exchange(addr, "GET", &format!("/api/jobs/{id}/preview"), b"")?;
            if code == 200 {
                first = Some(started.elapsed().as_secs_f64());
            }
        }
        match s["state"].as_str() {
            Some("done") => {
                let whole = started.elapsed().as_secs_f64();
                let sum = |key: &str| -> f64 {
                    let list = s["record"]["timing"][key].as_array();
                    list.map_or(0.0, |l| l.iter().filter_map(|v| v.as_f64()).sum())
                };
                return Ok(Latency {
                    first: first.unwrap_or(whole),
                    blended: blended.unwrap_or(whole),
                    whole,
                    clips: sum("clips_s"),
                    junctions: sum("junctions_s"),
                });
            }
            Some("failed") | Some("cancelled") | None => bail!("job {id}: {s}"),
            _ => std::thread::sleep(Duration::from_millis(10)),
        }
    }
}

/// The measurements (run from the repository root).
pub fn bench_serve() -> Result<Vec<Measurement>> {
    let path = Path::new("configs/tiny.toml");
    let config = ExperimentConfig::read(path).with_context(|| {
        format!(
            "bench serve reads {} (run it from the repository root)",
            path.display()
        )
    })?;
    let board = Storyboard::read(Path::new(STORYBOARD))?;
    let texts = embeddings(&board);
    let jobs_dir = std::env::temp_dir().join(format!("s2a-bench-serve-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&jobs_dir);
    let started = Instant::now();
    let load = move || {
        let device = model::Backend::from_env()?.device();
        device.seed(0);
        let run = experiments::bench::animate::random_run(config, &[], &device);
        Ok(Animator::new(
            PathBuf::from("random"),
            run,
            TextSource::File(texts),
            PathBuf::new(),
        ))
    };
    let limits = Limits {
        max_queued: 8,
        keep_jobs: 100,
        workers: 2,
    };
    let (jobs, words) = Jobs::start(load, jobs_dir.clone(), limits)?;
    let load_s = started.elapsed().as_secs_f64();
    let listener = std::net::TcpListener::bind("127.0.0.1:0")?;
    let addr = listener.local_addr()?;
    listener.set_nonblocking(true)?;
    let guard = super::guard::Guard::new(addr, &[], None);
    let router = super::router(jobs, words.unwrap_or_default(), guard);
    std::thread::spawn(move || {
        let runtime = tokio::runtime::Runtime::new().expect("the HTTP runtime");
        runtime.block_on(async move {
            let listener = tokio::net::TcpListener::from_std(listener).expect("the listener");
            let _ = axum::serve(listener, router).await;
        });
    });
    let body = serde_json::to_vec(&board)?;
    let addr = addr.to_string();
    let steps = 2 * board.frames.len() as u64 - 1;
    animate_once(&addr, &body, steps)?;
    let runs = (0..3)
        .map(|_| animate_once(&addr, &body, steps))
        .collect::<Result<Vec<_>>>()?;
    let _ = std::fs::remove_dir_all(&jobs_dir);
    let median = |f: fn(&Latency) -> f64| {
        let mut v: Vec<f64> = runs.iter().map(f).collect();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let m = |name: &str, value: f64| Measurement {
        name: name.into(),
        value,
        unit: "s",
    };
    Ok(vec![
        m("serve_load_tiny_s", load_s),
        m("serve_first_clip_tiny_s", median(|l| l.first)),
        m("serve_whole_animation_tiny_s", median(|l| l.whole)),
        // where the whole goes: the last junction shown, then the export; the workers'
        // seconds generating and blending, side by side
        m("serve_blended_tiny_s", median(|l| l.blended)),
        m("serve_export_tiny_s", median(|l| l.whole - l.blended)),
        m("serve_clips_worker_tiny_s", median(|l| l.clips)),
        m("serve_junctions_worker_tiny_s", median(|l| l.junctions)),
    ])
}
