//! Fault injection for the crash and full-disk tests (`tests/kill.rs`), read from the
//! environment: `S2A_CRASH_AT=POINT:N` aborts the process at the `N`-th passage (from 1)
//! through `POINT`, as a SIGKILL would; `S2A_DISK_FULL_AT=POINT:N` fails that passage as a full
//! disk does. Unset, both cost one environment lookup per passage.
//!
//! `S2A_PANIC_AT=POINT:N` panics there instead, as a bug would (the editor's job isolation is
//! tested with it). `S2A_SLOW_AT=POINT:MS` waits `MS` milliseconds at every passage, as a slow
//! machine would (the editor's streaming and cancellation are tested with it).
//!
//! The points: `checkpoint-write` (a checkpoint's model written, its optimiser not yet),
//! `between-renames` (the last checkpoint moved aside, the new one not yet in place),
//! `validation` (a validation pass about to start) and `animate-clip` (a storyboard frame's
//! clip about to be generated).
//!
//! `S2A_NAN_AT=loss:STEP` makes training step `STEP` (from 1) see a NaN loss, as a NaN in its
//! batch would give; `S2A_NAN_AT=weights:STEP` sets the model's first parameter to NaN before
//! that step.

use std::sync::atomic::{AtomicUsize, Ordering};

/// Whether `var` (`POINT:N`) names `point` and this is its `N`-th passage, counted in
/// `passes`.
fn hits(var: &str, point: &str, passes: &AtomicUsize) -> bool {
    let Ok(spec) = std::env::var(var) else {
        return false;
    };
    spec.split_once(':').is_some_and(|(name, n)| {
        name == point && n.parse() == Ok(passes.fetch_add(1, Ordering::SeqCst) + 1)
    })
}

/// The faults asked for at `point` (see the module docs).
pub(crate) fn fault(point: &str) -> std::io::Result<()> {
    static CRASHES: AtomicUsize = AtomicUsize::new(0);
    static FULL: AtomicUsize = AtomicUsize::new(0);
    static PANICS: AtomicUsize = AtomicUsize::new(0);
    if let Some(ms) = std::env::var("S2A_SLOW_AT").ok().and_then(|spec| {
        let (name, ms) = spec.split_once(':')?;
        (name == point).then(|| ms.parse::<u64>().ok()).flatten()
    }) {
        std::thread::sleep(std::time::Duration::from_millis(ms));
    }
    if hits("S2A_CRASH_AT", point, &CRASHES) {
        std::process::abort();
    }
    if hits("S2A_PANIC_AT", point, &PANICS) {
        panic!("injected panic at {point} (S2A_PANIC_AT)");
    }
    if hits("S2A_DISK_FULL_AT", point, &FULL) {
        return Err(std::io::Error::new(
            std::io::ErrorKind::StorageFull,
            "no space left on device (S2A_DISK_FULL_AT)",
        ));
    }
    Ok(())
}

/// Where a NaN goes under `S2A_NAN_AT`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum NanAt {
    /// The step's loss.
    Loss,
    /// The model's first parameter.
    Weights,
}

/// Where `S2A_NAN_AT` puts a NaN at training step `step` (from 1), if it does.
pub(crate) fn nan_at(step: usize) -> Option<NanAt> {
    let spec = std::env::var("S2A_NAN_AT").ok()?;
    let (what, n) = spec.split_once(':')?;
    if n.parse() != Ok(step) {
        return None;
    }
    match what {
        "loss" => Some(NanAt::Loss),
        "weights" => Some(NanAt::Weights),
        _ => None,
    }
}
