//! `husky-sim sweep` end to end: `--set` variants, `--jobs`, `--shard` and
//! `--merge` give the same run list and tables as one unsharded sweep, a
//! shard writes only its own run list, an interrupted sweep keeps the runs it
//! finished, and two `run` processes give the same report.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// four_husky.toml cut to `duration_s` (paths made absolute), in `dir`.
fn short_scenario(dir: &Path, duration_s: f64) -> PathBuf {
    let text = std::fs::read_to_string(root().join("scenarios/four_husky.toml")).unwrap();
    let mut doc: toml::Table = toml::from_str(&text).unwrap();
    doc.insert("duration_s".into(), toml::Value::Float(duration_s));
    let abs =
        |rel: &str| toml::Value::String(root().join("scenarios").join(rel).display().to_string());
    doc["robot"]["urdf"] = abs("../assets/husky/husky.urdf");
    doc["policy"]["file"] = abs("../assets/policies/husky.json");
    let path = dir.join("short.toml");
    std::fs::write(&path, toml::to_string(&doc).unwrap()).unwrap();
    path
}

fn husky_sim(args: &[&str]) -> Output {
    let out = Command::new(env!("CARGO_BIN_EXE_husky-sim"))
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "husky-sim {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

const SETS: [&str; 2] = ["--set", "robot.wheel_friction=0.6,1.0"];

#[test]
fn set_applies_every_value_and_jobs_do_not_change_the_results() {
    let dir = tempfile::tempdir().unwrap();
    let scen = short_scenario(dir.path(), 6.0);
    let s = scen.to_str().unwrap();
    let one = dir.path().join("one");
    let two = dir.path().join("two");
    for (jobs, out) in [("1", &one), ("2", &two)] {
        let sweep = [
            "sweep",
            s,
            "--seeds",
            "3",
            "--first-seed",
            "7",
            SETS[0],
            SETS[1],
        ];
        husky_sim(
            &[
                &sweep[..],
                &["--jobs", jobs, "--out", out.to_str().unwrap()],
            ]
            .concat(),
        );
    }
    for f in ["runs.json", "sweep.csv", "sweep.json"] {
        assert_eq!(
            read(&one.join(f)),
            read(&two.join(f)),
            "{f}: --jobs 1 and --jobs 2 differ"
        );
    }
    let runs: Value = serde_json::from_str(&read(&one.join("runs.json"))).unwrap();
    assert_eq!(runs["complete"], true);
    assert_eq!(runs["total_runs"], 6);
    let runs = runs["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 6);
    for (i, r) in runs.iter().enumerate() {
        let friction = if i < 3 { 0.6 } else { 1.0 };
        assert_eq!(r["index"], i);
        assert_eq!(r["seed"], 7 + (i as u64 % 3));
        assert_eq!(r["assignment"][0][0], "robot.wheel_friction");
        assert_eq!(r["assignment"][0][1].as_f64(), Some(friction));
        assert_eq!(r["physics_m"].as_array().unwrap().len(), 4);
    }
    // The value reached the physics: the two frictions give other distances.
    assert_ne!(runs[0]["physics_m"], runs[3]["physics_m"]);
    // ... and each run equals a `husky-sim run` of that variant and seed.
    let out = dir.path().join("single");
    let mut doc: toml::Table = toml::from_str(&read(&scen)).unwrap();
    doc["robot"]["wheel_friction"] = toml::Value::Float(0.6);
    let variant = dir.path().join("variant.toml");
    std::fs::write(&variant, toml::to_string(&doc).unwrap()).unwrap();
    husky_sim(&[
        "run",
        variant.to_str().unwrap(),
        "--seed",
        "8",
        "--no-record",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    let report: Value = serde_json::from_str(&read(&out.join("report.json"))).unwrap();
    let single: Vec<f64> = report["robots"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["final_distance_m"].as_f64().unwrap())
        .collect();
    let swept: Vec<f64> = runs[1]["physics_m"]
        .as_array()
        .unwrap()
        .iter()
        .map(|d| d.as_f64().unwrap())
        .collect();
    assert_eq!(
        single, swept,
        "the sweep's run (friction 0.6, seed 8) and `husky-sim run` differ"
    );
}

#[test]
fn shards_merged_equal_one_sweep_and_write_no_tables() {
    let dir = tempfile::tempdir().unwrap();
    let scen = short_scenario(dir.path(), 5.0);
    let s = scen.to_str().unwrap();
    let whole = dir.path().join("whole");
    let shared = dir.path().join("shards");
    let merged = dir.path().join("merged");
    let base = ["sweep", s, "--seeds", "3", SETS[0], SETS[1]];
    husky_sim(&[&base[..], &["--out", whole.to_str().unwrap()]].concat());
    for shard in ["0/3", "1/3", "2/3"] {
        husky_sim(
            &[
                &base[..],
                &["--shard", shard, "--out", shared.to_str().unwrap()],
            ]
            .concat(),
        );
    }
    let mut names: Vec<String> = std::fs::read_dir(&shared)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(
        names,
        ["runs-0-of-3.json", "runs-1-of-3.json", "runs-2-of-3.json"],
        "shards write only their run lists"
    );
    let parts: Vec<String> = names
        .iter()
        .map(|n| shared.join(n).display().to_string())
        .collect();
    let mut args = vec!["sweep", "--merge"];
    args.extend(parts.iter().map(String::as_str));
    args.extend(["--out", merged.to_str().unwrap()]);
    husky_sim(&args);
    for f in ["runs.json", "sweep.csv", "sweep.json"] {
        assert_eq!(
            read(&whole.join(f)),
            read(&merged.join(f)),
            "{f}: merged shards differ from one sweep"
        );
    }
    // Merging a shard twice is refused (exit 2), and writes nothing.
    let again = dir.path().join("again");
    let out = Command::new(env!("CARGO_BIN_EXE_husky-sim"))
        .args([
            "sweep",
            "--merge",
            &parts[0],
            &parts[0],
            "--out",
            again.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(!again.exists());
    // So is a shard of the same sweep whose runs drove another wheel model
    // (e.g. run before the default model changed): the runs record it.
    let mut shard: serde_json::Value =
        serde_json::from_str(&read(&shared.join(&names[1]))).unwrap();
    for run in shard["runs"].as_array_mut().unwrap() {
        assert_eq!(run["wheel_model"], "contact", "{run}");
        run["wheel_model"] = "joints".into();
    }
    let other = dir.path().join("joints-1-of-3.json");
    std::fs::write(&other, shard.to_string()).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_husky-sim"))
        .args([
            "sweep",
            "--merge",
            &parts[0],
            other.to_str().unwrap(),
            &parts[2],
        ])
        .args(["--out", again.to_str().unwrap()])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("runs.wheel_model"), "{err}");
    assert!(!again.exists());
}

#[test]
fn an_interrupted_sweep_keeps_the_runs_it_finished() {
    let dir = tempfile::tempdir().unwrap();
    let scen = short_scenario(dir.path(), 20.0);
    let out = dir.path().join("out");
    // An earlier, complete sweep's outputs: the stopped one must not
    // replace them.
    std::fs::create_dir_all(&out).unwrap();
    for f in ["runs.json", "sweep.csv", "sweep.json"] {
        std::fs::write(out.join(f), "earlier").unwrap();
    }
    let mut child = Command::new(env!("CARGO_BIN_EXE_husky-sim"))
        .args([
            "sweep",
            scen.to_str().unwrap(),
            "--seeds",
            "400",
            "--jobs",
            "2",
            "--out",
        ])
        .arg(&out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Long enough for some runs to finish (a few tenths of a second each).
    std::thread::sleep(Duration::from_secs(4));
    assert!(
        child.try_wait().unwrap().is_none(),
        "400 runs cannot finish in 4 s"
    );
    assert!(Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap()
        .success());
    let t0 = Instant::now();
    let output = child.wait_with_output().unwrap();
    assert!(
        t0.elapsed() < Duration::from_secs(30),
        "the sweep took too long to stop"
    );
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(
        output.status.code(),
        Some(130),
        "exit code after SIGINT: {stderr}"
    );
    for f in ["runs.json", "sweep.csv", "sweep.json"] {
        assert_eq!(read(&out.join(f)), "earlier", "{f} was replaced");
    }
    let runs: Value = serde_json::from_str(&read(&out.join("runs.incomplete.json"))).unwrap();
    assert_eq!(runs["complete"], false, "marked incomplete");
    assert_eq!(runs["total_runs"], 400);
    let finished = runs["runs"].as_array().unwrap();
    assert!(
        !finished.is_empty() && finished.len() < 400,
        "{} runs kept",
        finished.len()
    );
    for r in finished {
        assert_eq!(
            r["physics_m"].as_array().unwrap().len(),
            4,
            "only whole runs are kept"
        );
    }
    let rows: Value = serde_json::from_str(&read(&out.join("sweep.incomplete.json"))).unwrap();
    assert_eq!(
        rows[0]["runs"].as_u64(),
        Some(finished.len() as u64),
        "the table covers the finished runs"
    );
    assert!(out.join("sweep.incomplete.csv").is_file());
    assert!(out.join("sweep.incomplete.png").is_file());
    let leftovers: Vec<_> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains("partial"))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
}

/// The report fields that measure the machine, not the run.
const TIMING_FIELDS: [&str; 1] = ["timing"];

#[test]
fn two_run_processes_give_the_same_report() {
    let dir = tempfile::tempdir().unwrap();
    let scen = short_scenario(dir.path(), 10.0);
    let report = |name: &str| -> Value {
        let out = dir.path().join(name);
        husky_sim(&[
            "run",
            scen.to_str().unwrap(),
            "--seed",
            "3",
            "--no-record",
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ]);
        let mut v: Value = serde_json::from_str(&read(&out.join("report.json"))).unwrap();
        for f in TIMING_FIELDS {
            assert!(
                v.as_object_mut().unwrap().remove(f).is_some(),
                "the report has `{f}`"
            );
        }
        v
    };
    assert_eq!(report("a"), report("b"));
}
