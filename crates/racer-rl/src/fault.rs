//! Fault injection for racer's reliability tests: named points where a test can make the
//! process die with SIGKILL, or poison a value with NaN, at a chosen moment.
//!
//! Set `RACER_FAULT=<point>[@<n>]` (several, comma-separated). The `n`-th time (default 1st)
//! the process reaches `<point>`, [`kill_point`] kills the process with SIGKILL (nothing is
//! flushed, no destructor runs: the same as `kill -9` from outside, but at an exact place)
//! and [`hit`] returns true. Unset, each point costs one relaxed atomic load.
//!
//! Points: `iteration` (after an iteration's update, before its metrics row and
//! checkpoint), `checkpoint_weights` (between a checkpoint's weight file and its JSON),
//! `checkpoint` (just after an iteration's checkpoint is complete),
//! `final_evaluation` (after the first cell of the final evaluation), and `nan_gradient`
//! (poisons one gradient with NaN in the `n`-th minibatch step, for the non-finite guard).
//!
//! Why not the `fail` crate: its points compile in only behind a cargo feature, and the
//! end-to-end tests run the ordinary release binary; what is needed here is two actions.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::OnceLock;

struct Plan {
    /// (point, hit number that fires, hits so far)
    points: Vec<(String, u64, AtomicU64)>,
}

fn plan() -> &'static Plan {
    static PLAN: OnceLock<Plan> = OnceLock::new();
    PLAN.get_or_init(|| {
        let spec = std::env::var("RACER_FAULT").unwrap_or_default();
        let points = spec
            .split(',')
            .map(str::trim)
            .filter(|s| !s.is_empty())
            .map(|s| match s.split_once('@') {
                Some((p, n)) => (p.to_string(), n.parse().unwrap_or(1), AtomicU64::new(0)),
                None => (s.to_string(), 1, AtomicU64::new(0)),
            })
            .collect::<Vec<_>>();
        ENABLED.store(!points.is_empty(), Ordering::Relaxed);
        Plan { points }
    })
}

static ENABLED: AtomicBool = AtomicBool::new(true);

/// Counts a visit to `point`; true on the visit that `RACER_FAULT` names.
pub fn hit(point: &str) -> bool {
    if !ENABLED.load(Ordering::Relaxed) {
        return false;
    }
    plan()
        .points
        .iter()
        .filter(|(p, _, _)| p == point)
        .any(|(_, n, seen)| seen.fetch_add(1, Ordering::Relaxed) + 1 == *n)
}

/// Kills the process with SIGKILL when `RACER_FAULT` names this visit of `point`.
pub fn kill_point(point: &str) {
    if hit(point) {
        eprintln!("RACER_FAULT: killing the process at `{point}`");
        // SAFETY: raise(2) with a valid signal number has no memory-safety preconditions.
        unsafe {
            libc::raise(libc::SIGKILL);
        }
        // SIGKILL cannot be caught; this is never reached.
        std::process::abort();
    }
}
