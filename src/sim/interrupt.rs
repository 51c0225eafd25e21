//! Stopping a run at the next control tick. Ctrl-C is handled by
//! [`crate::interrupt`] (one handler per process: the first Ctrl-C sets its
//! flag, a second exits at once); this module adds a local stop request that
//! tests and embedding code can raise and clear without a signal. The runner
//! polls [`requested`] once per control tick, finalises its observers and
//! reports the run as interrupted.

use std::sync::atomic::{AtomicBool, Ordering};

static LOCAL: AtomicBool = AtomicBool::new(false);

/// Install the process's Ctrl-C handler (idempotent).
pub fn install() {
    crate::interrupt::install();
}

/// Ask the running loop to stop at its next tick, as Ctrl-C does.
pub fn request() {
    LOCAL.store(true, Ordering::SeqCst);
}

/// Whether a stop was requested (Ctrl-C or [`request`]).
pub fn requested() -> bool {
    LOCAL.load(Ordering::Relaxed) || crate::interrupt::requested()
}

/// Clear a pending [`request`] (a Ctrl-C cannot be taken back).
pub fn reset() {
    LOCAL.store(false, Ordering::SeqCst);
}
