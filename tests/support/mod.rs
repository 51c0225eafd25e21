//! The fixtures and helpers the tests (and examples/record_overhead.rs)
//! share: visible notices, the Rust .rrd reader, the synthetic recorded run
//! and the rerun Python client, closed-loop fixtures, a short training config.
#![allow(dead_code)]

pub mod record;
pub mod rrd;
pub mod sim;
pub mod train;

use std::io::Write;

/// Print `message` so that it shows in `cargo test` output even when the
/// test passes: libtest captures `println!`/`eprintln!`, not direct writes to
/// the process's stderr. For skips and fallbacks a user must not miss.
pub fn notice(test: &str, message: &str) {
    let line = "#".repeat(72);
    let _ = writeln!(std::io::stderr(), "\n{line}\n## {test}: {message}\n{line}");
}

/// Whether the environment variable `name` is set to something other than
/// empty or `0` (CI sets the `HUSKY_SIM_REQUIRE_*` switches that turn a skip
/// into a failure).
pub fn env_flag(name: &str) -> bool {
    std::env::var(name).is_ok_and(|v| !v.is_empty() && v != "0")
}
