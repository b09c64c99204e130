//! Cooperative interruption (Ctrl-C): the binary's signal handler sets a
//! flag; the readers check it between records and stop with an error, so
//! outputs still being written are dropped (their temporary files deleted)
//! rather than left half-written.
//!
//! In: a signal. Out: [`requested`] turns true.

use std::sync::atomic::{AtomicBool, Ordering};

static REQUESTED: AtomicBool = AtomicBool::new(false);

/// Asks every reader to stop.
pub fn request() {
    REQUESTED.store(true, Ordering::SeqCst);
}

/// Whether stopping was asked for.
pub fn requested() -> bool {
    REQUESTED.load(Ordering::Relaxed)
}
