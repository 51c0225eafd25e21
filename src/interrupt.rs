//! SIGINT handling: Ctrl-C (and SIGTERM or SIGHUP, as `kill` and a closed
//! terminal send) sets a flag that long loops poll (the runner once per
//! control tick, training once per epoch, a sweep between runs), so they
//! stop cleanly, finalise their outputs and return [`crate::Error::Interrupted`].

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Once;

static REQUESTED: AtomicBool = AtomicBool::new(false);
static INSTALL: Once = Once::new();

/// Install the Ctrl-C handler (once per process; later calls do nothing).
/// Failing to install it is not fatal: the run just cannot be interrupted cleanly.
pub fn install() {
    INSTALL.call_once(|| {
        if let Err(e) = ctrlc::set_handler(|| REQUESTED.store(true, Ordering::SeqCst)) {
            eprintln!("husky-sim: warning: cannot install the Ctrl-C handler: {e}");
        }
    });
}

/// Ask the running loop to stop at its next tick (what Ctrl-C does).
pub fn request() {
    REQUESTED.store(true, Ordering::SeqCst);
}

/// Whether a stop was requested.
pub fn requested() -> bool {
    REQUESTED.load(Ordering::Relaxed)
}

/// Clear a pending request (before a new run).
pub fn reset() {
    REQUESTED.store(false, Ordering::SeqCst);
}
