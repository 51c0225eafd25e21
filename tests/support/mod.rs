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

/// Spawn `bin args…` (the test's `env!("CARGO_BIN_EXE_husky-sim")`) in
/// `dir`, wait until its recording's temporary file `temp(pid)` appears (the
/// run has started writing), let it run `after`, then send it `signal`
/// (`-INT`, `-TERM`) and collect its output.
pub fn signal_once_recording(
    bin: &str,
    dir: &std::path::Path,
    args: &[&str],
    temp: impl Fn(u32) -> std::path::PathBuf,
    after: std::time::Duration,
    signal: &str,
) -> (std::process::Output, std::path::PathBuf) {
    use std::process::{Command, Stdio};
    let mut child = Command::new(bin)
        .current_dir(dir)
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let temp = temp(child.id());
    let t0 = std::time::Instant::now();
    while !temp.exists() {
        assert!(
            t0.elapsed() < std::time::Duration::from_secs(60),
            "the recording never started"
        );
        if let Some(st) = child.try_wait().unwrap() {
            panic!("run ended before the signal: {st}");
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    std::thread::sleep(after);
    assert!(child.try_wait().unwrap().is_none(), "still running");
    let kill = Command::new("kill")
        .args([signal, &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    (child.wait_with_output().unwrap(), temp)
}
