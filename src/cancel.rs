//! Cooperative cancellation. The runner (the CLI's Ctrl-C handler) raises one process-wide
//! flag; the long loops poll it (the eigensolver once per Lanczos step, the pair histogram once
//! per tile) and return [`Interrupted`], so a stop takes effect within a fraction of a second
//! even on a large mesh. Stages finished before the stop keep their cached artifacts.
//!
//! The flag is process-wide because a stop is: every mesh in flight ends. Only a runner (the
//! CLI, the Python module) sets it; library unit tests never do (`tests/cancel.rs` runs as its
//! own test binary).

use std::sync::atomic::{AtomicBool, Ordering};

static STOP: AtomicBool = AtomicBool::new(false);

/// Asks every long loop to stop.
pub fn request() {
    STOP.store(true, Ordering::SeqCst);
}

/// Re-arms the flag once a stop has been handled (a long-lived host such as the Python module
/// stops one call, then takes the next).
pub fn reset() {
    STOP.store(false, Ordering::SeqCst);
}

/// Whether a stop was asked for.
pub fn requested() -> bool {
    STOP.load(Ordering::Relaxed)
}

/// `Err(Interrupted)` once a stop was asked for.
pub fn check() -> Result<(), Interrupted> {
    if requested() {
        Err(Interrupted)
    } else {
        Ok(())
    }
}

/// A computation stopped because a stop was asked for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("interrupted")]
pub struct Interrupted;
