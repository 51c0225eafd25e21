//! Outputs never replace what they must not: a device, pipe or socket at an
//! output path is refused before anything runs (the rename that commits an
//! output would replace it by a plain file: `--rrd /dev/null` did); a
//! training the divergence cannot judge ships nothing; a viewer that is not
//! there fails the run at once instead of hanging it.

mod support;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// `husky-sim args…` to run in `dir`.
fn command(dir: &Path, args: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_husky-sim"));
    c.current_dir(dir).args(args);
    c
}

fn husky_sim(dir: &Path, args: &[&str]) -> Output {
    command(dir, args).output().unwrap()
}

/// A short four_husky copy in `dir` (s.toml, its URDF and policy beside it).
fn scenario(dir: &Path) {
    let text = std::fs::read_to_string(root().join("scenarios/four_husky.toml"))
        .unwrap()
        .replace("duration_s = 80.0", "duration_s = 0.5")
        .replace("../assets/husky/husky.urdf", "husky.urdf")
        .replace("../assets/policies/husky.json", "p.json");
    std::fs::write(dir.join("s.toml"), text).unwrap();
    std::fs::copy(
        root().join("assets/husky/husky.urdf"),
        dir.join("husky.urdf"),
    )
    .unwrap();
    std::fs::copy(
        root().join("assets/policies/husky.json"),
        dir.join("p.json"),
    )
    .unwrap();
}

fn is_fifo(path: &Path) -> bool {
    use std::os::unix::fs::FileTypeExt;
    std::fs::symlink_metadata(path).is_ok_and(|m| m.file_type().is_fifo())
}

fn mkfifo(path: &Path) {
    let status = Command::new("mkfifo").arg(path).status().unwrap();
    assert!(
        status.success() && is_fifo(path),
        "mkfifo {}",
        path.display()
    );
}

#[test]
fn a_pipe_at_an_output_path_is_refused_and_left_a_pipe() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    scenario(d);
    let pipe = d.join("pipe.rrd");
    mkfifo(&pipe);
    let out = husky_sim(d, &["run", "s.toml", "--rrd", "pipe.rrd", "--quiet"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("--rrd") && stderr.contains("a named pipe"),
        "{stderr}"
    );
    assert!(is_fifo(&pipe), "the pipe was replaced");
    assert!(!d.join("report.json").exists(), "the run went ahead");

    // The report of `run` and the policy of `train`, likewise.
    std::fs::create_dir_all(d.join("o")).unwrap();
    mkfifo(&d.join("o/report.json"));
    let out = husky_sim(d, &["run", "s.toml", "--out", "o", "--no-record"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("a named pipe"), "{stderr}");
    assert!(is_fifo(&d.join("o/report.json")));
    let train = root().join("scenarios/train_notebook.toml");
    let out = husky_sim(
        d,
        &[
            "train",
            train.to_str().unwrap(),
            "--epochs",
            "1",
            "--policy",
            "pipe.rrd",
            "--out",
            "to",
        ],
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("--policy") && stderr.contains("a named pipe"),
        "{stderr}"
    );
    assert!(is_fifo(&pipe));
}

/// An evaluation kernel so wide that every divergence reads 0: the
/// learned fraction cannot be computed, so the policy (two epochs, nowhere
/// near p_target) must not replace the earlier one.
#[test]
fn a_training_the_divergence_cannot_judge_ships_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let config = std::fs::read_to_string(root().join("scenarios/train_notebook.toml"))
        .unwrap()
        .replace("eval_bandwidth = 0.07", "eval_bandwidth = 1e30")
        .replace("assets/policies/notebook.json", "tp.json")
        .replace("out/train_notebook", "to");
    assert!(config.contains("eval_bandwidth = 1e30"));
    std::fs::write(d.join("t.toml"), config).unwrap();
    std::fs::write(d.join("tp.json"), "the earlier policy").unwrap();
    // The earlier training's companions in the same output directory.
    std::fs::create_dir(d.join("to")).unwrap();
    let earlier = ["training_log.csv", "eval.json", "cost.png", "clouds.png"];
    for name in earlier {
        std::fs::write(d.join("to").join(name), "earlier").unwrap();
    }
    let out = husky_sim(d, &["train", "t.toml", "--epochs", "2"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("cannot judge"), "{stderr}");
    assert!(stderr.contains("cost.eval_bandwidth"), "{stderr}");
    assert_eq!(
        std::fs::read_to_string(d.join("tp.json")).unwrap(),
        "the earlier policy"
    );
    assert!(d.join("to/rejected_policy.json").exists());
    for name in earlier {
        let kept = std::fs::read_to_string(d.join("to").join(name)).unwrap();
        assert_eq!(kept, "earlier", "{name} was replaced");
        let (stem, ext) = name.split_once('.').unwrap();
        let rejected = d.join("to").join(format!("{stem}.rejected.{ext}"));
        assert!(
            std::fs::metadata(&rejected).unwrap().len() > 20,
            "{rejected:?}"
        );
    }
    assert!(stderr.contains("rejected"), "{stderr}");
}

#[test]
fn a_viewer_that_is_not_listening_fails_the_run_at_once() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    scenario(d);
    // A port that was free a moment ago: nothing listens there.
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let url = format!("rerun+http://127.0.0.1:{port}/proxy");
    let out = husky_sim(d, &["run", "s.toml", "--connect", &url, "--quiet"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("no viewer is listening"), "{stderr}");
    assert!(stderr.contains(&format!("127.0.0.1:{port}")), "{stderr}");
}

/// `husky-sim … | head -1`: a closed stdout drops the lines, it does not
/// panic the command (before its outputs are written, for `sweep`).
#[test]
fn a_closed_stdout_does_not_panic_the_command() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    scenario(d);
    let four_husky = root().join("scenarios/four_husky.toml");
    for args in [
        &[
            "train",
            "--scenario",
            four_husky.to_str().unwrap(),
            "--print-config",
        ][..],
        &["run", "s.toml", "--out", "o", "--no-record"],
        &["sweep", "s.toml", "--seeds", "1", "--out", "sw"],
    ] {
        let (reader, writer) = std::io::pipe().unwrap();
        drop(reader);
        let out = command(d, args).stdout(writer).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(0), "{args:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
    }
    assert!(d.join("o/report.json").is_file());
    assert!(d.join("sw/runs.json").is_file());
}

/// `kill` (SIGTERM) stops a run as Ctrl-C does: exit 130, its outputs under
/// their incomplete names, no hidden temporary file left behind.
#[test]
fn sigterm_stops_a_run_as_ctrl_c_does() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    scenario(d);
    let long = std::fs::read_to_string(d.join("s.toml"))
        .unwrap()
        .replace("duration_s = 0.5", "duration_s = 600.0");
    std::fs::write(d.join("s.toml"), long).unwrap();
    let (out, temp) = support::signal_once_recording(
        env!("CARGO_BIN_EXE_husky-sim"),
        d,
        &["run", "s.toml", "--out", "o", "--quiet"],
        |pid| d.join(format!("o/.four_husky.rrd.partial-{pid}")),
        std::time::Duration::from_millis(500),
        "-TERM",
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{stderr}");
    assert!(d.join("o/report.incomplete.json").is_file(), "{stderr}");
    assert!(d.join("o/four_husky.incomplete.rrd").is_file(), "{stderr}");
    assert!(!temp.exists(), "the temporary recording was left behind");
}

/// An output given as a symbolic link replaces the file the link names (an
/// existing one, or one a dangling link names), and the link stays a link.
#[test]
fn an_output_given_as_a_link_is_written_through_it() {
    use std::os::unix::fs::symlink;
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    scenario(d);
    std::fs::create_dir_all(d.join("keep")).unwrap();
    std::fs::write(d.join("keep/old.rrd"), "earlier").unwrap();
    symlink("keep/old.rrd", d.join("link.rrd")).unwrap();
    // A dangling link where the report goes.
    std::fs::create_dir_all(d.join("o")).unwrap();
    symlink("../keep/new.json", d.join("o/report.json")).unwrap();
    let out = husky_sim(
        d,
        &[
            "run", "s.toml", "--out", "o", "--rrd", "link.rrd", "--quiet",
        ],
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{stderr}");
    for (link, target) in [
        ("link.rrd", "keep/old.rrd"),
        ("o/report.json", "keep/new.json"),
    ] {
        let meta = std::fs::symlink_metadata(d.join(link)).unwrap();
        assert!(meta.file_type().is_symlink(), "{link} is no longer a link");
        assert!(
            std::fs::metadata(d.join(target)).unwrap().len() > 1000,
            "{target}"
        );
    }
    assert!(std::fs::read(d.join("keep/old.rrd"))
        .unwrap()
        .starts_with(b"RRF2"));
}
