//! Inputs at the edges of what the CLI reads and writes: files saved with a
//! byte-order mark, syntax errors on very long lines, edited policy files,
//! run lists of one sweep that disagree, flags naming missing files, and
//! output names as long as the file system allows. Each case runs the real
//! binary in the `support/case.rs` fixture.

// The binary's path (`CARGO_BIN_EXE_*`) exists only for tests, so the
// fixture is not in `support`, which an example shares.
#[path = "support/case.rs"]
mod case;

use case::Case;

const RUN: [&str; 4] = ["run", "s.toml", "--no-record", "--quiet"];

fn stderr_of(out: &std::process::Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// Windows editors start UTF-8 files with a byte-order mark; serde_json
/// refused such a policy with a bare "expected value at line 1 column 1".
#[test]
fn files_with_a_byte_order_mark_are_read() {
    let c = Case::new();
    for name in ["p.json", "s.toml"] {
        let text = std::fs::read_to_string(c.path(name)).unwrap();
        std::fs::write(c.path(name), format!("\u{feff}{text}")).unwrap();
    }
    let out = c.output(&RUN);
    assert_eq!(out.status.code(), Some(0), "{}", stderr_of(&out));
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(c.path("o/report.json")).unwrap()).unwrap();
    assert_eq!(report["completed"], serde_json::json!(true));
    assert_eq!(report["robots"].as_array().map(Vec::len), Some(2));
}

/// toml quotes the offending line whole: a 100 000-character line made a
/// 200 KB message. The quote is cut; the file, line and column stay.
#[test]
fn a_syntax_error_on_a_long_line_is_quoted_short() {
    let c = Case::new();
    let long = format!("seed = 1 {}", "x".repeat(100_000));
    c.edit("s.toml", "seed = 1", &long);
    c.refused(&["run", "s.toml"], &["s.toml", "line 4", "…"]);
    let stderr = stderr_of(&c.output(&["run", "s.toml"]));
    let longest = stderr.lines().map(|l| l.chars().count()).max().unwrap();
    assert!(
        (100..=200).contains(&longest),
        "longest line {longest}: {stderr}"
    );
}

/// `run` refused an edited policy only where `eval` did: a file whose
/// metadata no longer matches its stored training config (here the
/// horizon, which scales the network's time input) is refused by both.
#[test]
fn a_policy_whose_metadata_contradicts_its_config_is_refused_by_run_too() {
    let c = Case::new();
    c.edit_policy(|v| {
        let h = v["meta"]["horizon_s"].as_f64().unwrap();
        v["meta"]["horizon_s"] = serde_json::json!(h * 0.75);
    });
    for args in [&["run", "s.toml"][..], &["eval", "p.json", "--out", "e"]] {
        c.refused(args, &["p.json", "does not match", "horizon_s"]);
    }
}

/// Shards of one sweep whose scenario changed its success radius between
/// them would be judged by the first run's radius: refused, naming both.
#[test]
fn run_lists_of_one_variant_with_different_targets_are_not_merged() {
    let c = Case::new();
    let list = |index: u64, seed: u64, radius: f64| {
        serde_json::json!({
            "format": "husky-sim-sweep-runs",
            "scenario": "s.toml",
            "axes": [],
            "seeds": [1, 2],
            "total_runs": 2,
            "complete": false,
            "runs": [{
                "index": index, "variant": 0, "assignment": [], "seed": seed,
                "physics_m": [0.5], "kinematic_m": [0.4], "obstacle_contacts": [0],
                "success_radius_m": radius
            }]
        })
    };
    for (name, list) in [("a.json", list(0, 1, 1.0)), ("b.json", list(1, 2, 2.0))] {
        std::fs::write(c.path(name), serde_json::to_string(&list).unwrap()).unwrap();
    }
    c.refused(
        &["sweep", "--merge", "a.json", "b.json", "--out", "m"],
        &["b.json", "runs.success_radius_m", "a.json", "1 m", "2 m"],
    );
    // The same radius merges.
    std::fs::write(
        c.path("b.json"),
        serde_json::to_string(&list(1, 2, 1.0)).unwrap(),
    )
    .unwrap();
    let out = c.output(&["sweep", "--merge", "a.json", "b.json", "--out", "m"]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr_of(&out));
}

/// `figures` reads its inputs from flags with defaults; a missing file is
/// an error about the flag, not a bare "No such file or directory".
#[test]
fn figures_name_the_flag_of_a_missing_input() {
    let c = Case::new();
    c.refused(
        &["figures", "3", "--configs", "nowhere", "--out", "f"],
        &["--configs", "nowhere", "train_five_d.toml"],
    );
    c.refused(
        &["figures", "1", "--policy", "none.json", "--out", "f"],
        &["--policy", "none.json"],
    );
}

/// An output whose own name fits the file system (255 bytes) is written
/// even though its hidden temporary name (`.<name>.partial-<pid>`) would
/// not fit; that failed with the temporary's name in the message.
#[test]
fn an_output_name_of_250_characters_is_written() {
    let c = Case::new();
    let name = format!("{}.rrd", "r".repeat(250));
    let out = c.output(&["run", "s.toml", "--quiet", "--rrd", &name]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr_of(&out));
    let size = std::fs::metadata(c.path(&name)).unwrap().len();
    assert!(size > 1000, "recording of {size} bytes");
    let left: Vec<_> = std::fs::read_dir(c.path("."))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains("partial"))
        .collect();
    assert!(left.is_empty(), "temporary files left: {left:?}");
}
