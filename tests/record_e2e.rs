//! `husky-sim run` writes a recording that the rerun 0.36 Python SDK reads
//! back: the last logged base positions equal the report's final positions to
//! 1 mm, one row per control tick; and a run stopped with SIGINT still leaves
//! a recording that `rerun rrd verify` accepts. Runs the real binary.

mod support;

use husky_sim::control::policy::PolicyFile;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;
use support::record::Rerun;

/// A unicycle policy with zero weights: constant `(tanh(bv), 2 tanh(bw))`.
fn constant_policy(bv: f32, bw: f32) -> PolicyFile {
    husky_sim::bench::physics::constant_policy_file(bv, bw, 20.0)
}

/// A scenario with `n` robots for `duration_s` at 20 Hz, two obstacles (and
/// whatever TOML `extra` adds), and its output in `<dir>/out`; returns the
/// scenario path.
fn write_scenario(dir: &Path, n: usize, duration_s: f64, extra: &str) -> PathBuf {
    std::fs::write(
        dir.join("policy.json"),
        serde_json::to_string(&constant_policy(0.3, 0.2)).unwrap(),
    )
    .unwrap();
    let urdf = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/husky/husky.urdf");
    let text = format!(
        r#"name = "rec_e2e"
duration_s = {duration_s}
control_rate_hz = 20.0
seed = 5

[world]
ground_friction = 1.0

[robot]
urdf = "{urdf}"
wheel_friction = 1.0
linear_damping = 0.1

[fleet]
count = {n}
uniform = {{ x_m = [-6.0, 6.0], y_m = [-6.0, 6.0] }}

[policy]
file = "policy.json"
# (not the default "pack": the re-centring's plot is checked here)
after_horizon = "recentre"

[target]
mean_m = [0.0, 0.0]
covariance_m2 = [[0.2, 0.0], [0.0, 0.2]]
success_radius_m = 1.0

[[obstacles]]
name = "pillar"
shape = "cylinder"
radius_m = 0.5
half_height_m = 1.0
position_m = [15.0, 15.0, 1.0]

[[obstacles]]
name = "wedge"
shape = "prism"
points_m = [[-1.0, -1.0], [1.0, -1.0], [0.0, 1.0]]
half_height_m = 0.5
position_m = [-15.0, 15.0, 0.5]
yaw_rad = 0.4

[output]
dir = "{out}"
{extra}
"#,
        urdf = urdf.display(),
        out = dir.join("out").display(),
    );
    let p = dir.join("scenario.toml");
    std::fs::write(&p, text).unwrap();
    p
}

/// The expectations for tests/py/check_run_rrd.py from the report: the
/// scenario's own entities plus `extra_entities`; the separation layer's plot
/// (robot collisions are on), which must match the report's
/// `separation_ticks`; with `avoidance` the obstacle avoidance's plot,
/// nonzero on the report's `avoided_ticks` (absent without it); and with
/// `slide_filter` the
/// filter's plot, which must then match `filtered_ticks` (and must be absent
/// without it).
fn expected_from_report(
    report: &serde_json::Value,
    dir: &Path,
    extra_entities: &[&str],
    slide_filter: bool,
    avoidance: bool,
) -> PathBuf {
    let rate = report["control_rate_hz"].as_f64().unwrap();
    let ticks = (report["simulated_s"].as_f64().unwrap() * rate).round() as u64;
    let robots = report["robots"].as_array().unwrap();
    let names: Vec<String> = robots
        .iter()
        .map(|r| r["name"].as_str().unwrap().to_owned())
        .collect();
    let mut pos = serde_json::Map::new();
    let mut entities: Vec<String> = [
        "/world",
        "/world/ground",
        "/world/target/pole",
        "/world/target/success_radius",
        "/world/trajectories",
        "/world/kinematic",
        "/world/obstacles/pillar",
        "/world/obstacles/wedge",
        "/plots/distance",
        "/plots/cmd_v",
        "/plots/cmd_omega",
        "/plots/speed_reversals",
        "/plots/wheel_speed",
        "/events",
    ]
    .iter()
    .chain(extra_entities)
    .map(|s| (*s).to_owned())
    .collect();
    let mut filtered = serde_json::Map::new();
    let mut separated = serde_json::Map::new();
    let mut avoided = serde_json::Map::new();
    let mut reversals = serde_json::Map::new();
    for r in robots {
        let name = r["name"].as_str().unwrap();
        let f = &r["final_pose"];
        pos.insert(
            name.into(),
            serde_json::json!([
                f["x_m"].as_f64().unwrap(),
                f["y_m"].as_f64().unwrap(),
                r["final_z_m"].as_f64().unwrap()
            ]),
        );
        entities.push(format!("/world/{name}"));
        entities.push(format!("/world/{name}/chassis"));
        filtered.insert(name.into(), r["filtered_ticks"].clone());
        separated.insert(name.into(), r["separation_ticks"].clone());
        avoided.insert(name.into(), r["avoided_ticks"].clone());
        reversals.insert(name.into(), r["speed_reversals"].clone());
    }
    let filter_plot = "/plots/slide_filter".to_owned();
    let absent = if slide_filter {
        entities.push(filter_plot);
        Vec::new()
    } else {
        vec![filter_plot]
    };
    // These scenarios leave robot collisions on, so the separation layer is,
    // and they re-centre the crowd after the horizon.
    entities.push("/plots/separation".to_owned());
    entities.push("/plots/recentre_offset".to_owned());
    let offset = report["fleet"]["interaction"]["recentre_offset_m"].clone();
    assert!(offset.is_array(), "the report gives the offset: {offset}");
    let mut layers = vec![serde_json::json!({
        "plot": "/plots/separation", "what": "separation layer", "ticks": separated
    })];
    let avoidance_plot = "/plots/avoidance".to_owned();
    let mut absent = absent;
    if avoidance {
        entities.push(avoidance_plot);
        layers.push(serde_json::json!({
            "plot": "/plots/avoidance", "what": "obstacle avoidance", "ticks": avoided,
            "levels": [0, 1, 2]
        }));
    } else {
        absent.push(avoidance_plot);
    }
    if slide_filter {
        layers.push(serde_json::json!({
            "plot": "/plots/slide_filter", "what": "slide filter", "ticks": filtered
        }));
    }
    let mut v = serde_json::json!({
        "robots": names,
        "final_position": pos,
        "control_ticks": ticks,
        "last_tick": ticks,
        "control_rate_hz": rate,
        "kinematic": true,
        "entities": entities,
        "absent": absent,
        "position_tol_m": 1e-3,
        "speed_reversals": reversals,
    });
    v["layer_ticks"] = serde_json::Value::Array(layers);
    v["final_scalars"] = serde_json::json!([{"plot": "/plots/recentre_offset", "last": offset}]);
    let p = dir.join("expected.json");
    std::fs::write(&p, serde_json::to_vec_pretty(&v).unwrap()).unwrap();
    p
}

#[test]
fn run_recording_matches_the_report() {
    let dir = tempfile::tempdir().unwrap();
    let scen = write_scenario(dir.path(), 4, 4.0, "");
    let out = Command::new(env!("CARGO_BIN_EXE_husky-sim"))
        .args(["run", scen.to_str().unwrap(), "--quiet"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "run failed: {stderr}");
    let out_dir = dir.path().join("out");
    let rrd = out_dir.join("rec_e2e.rrd");
    assert!(rrd.exists(), "default recording path <out>/<name>.rrd");
    let leftovers: Vec<_> = std::fs::read_dir(&out_dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains("partial"))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("report.json")).unwrap())
            .unwrap();
    assert_eq!(report["completed"], true);
    // duration × control rate.
    assert!((report["simulated_s"].as_f64().unwrap() * 20.0 - 80.0).abs() < 1e-6);

    let exp = expected_from_report(&report, dir.path(), &[], false, true);
    support::rrd::assert_run(&rrd, &exp);
    if let Some(rr) = Rerun::find() {
        rr.verify(&rrd);
        println!("{}", rr.script("check_run_rrd.py", &[&rrd, &exp]));
    }

    // --rrd puts it elsewhere; --no-record writes none.
    let other = dir.path().join("elsewhere/x.rrd");
    let st = Command::new(env!("CARGO_BIN_EXE_husky-sim"))
        .args(["run", scen.to_str().unwrap(), "--quiet", "--no-record"])
        .args(["--out", dir.path().join("out2").to_str().unwrap()])
        .status()
        .unwrap();
    assert!(st.success());
    assert!(!dir.path().join("out2/rec_e2e.rrd").exists());
    let st = Command::new(env!("CARGO_BIN_EXE_husky-sim"))
        .args(["run", scen.to_str().unwrap(), "--quiet", "--rrd"])
        .arg(&other)
        .args(["--out", dir.path().join("out3").to_str().unwrap()])
        .status()
        .unwrap();
    assert!(st.success());
    assert!(other.exists());
    assert!(!dir.path().join("out3/rec_e2e.rrd").exists());
}

/// A cross of two walls through the fleet's square (centred beside the
/// target, which must stay outside every obstacle): robots circling (the
/// constant policy) run into the grown walls.
const CROSS: &str = r#"
[[obstacles]]
name = "wall_x"
shape = "cuboid"
half_extents_m = [6.0, 0.3, 0.5]
position_m = [2.0, 2.0, 0.5]

[[obstacles]]
name = "wall_y"
shape = "cuboid"
half_extents_m = [0.3, 6.0, 0.5]
position_m = [2.0, 2.0, 0.5]
"#;

/// Run 12 robots among [`CROSS`] with `layers` (TOML sections) added; the
/// report's per-robot `ticks_field` must be nonzero on several robots, and
/// the recording must agree with the report (the slide filter's plot with
/// `slide_filter`, the avoidance's with `avoidance`).
fn layer_ticks_are_recorded(layers: &str, ticks_field: &str, slide_filter: bool, avoidance: bool) {
    let dir = tempfile::tempdir().unwrap();
    let scen = write_scenario(dir.path(), 12, 8.0, &format!("{CROSS}\n{layers}"));
    let out = Command::new(env!("CARGO_BIN_EXE_husky-sim"))
        .args(["run", scen.to_str().unwrap(), "--quiet"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "run failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out_dir = dir.path().join("out");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("report.json")).unwrap())
            .unwrap();
    let ticks: Vec<u64> = report["robots"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r[ticks_field].as_u64().unwrap())
        .collect();
    let steered = ticks.iter().filter(|&&t| t > 0).count();
    assert!(
        steered >= 2,
        "the walls should make the layer act on several robots: {ticks_field} {ticks:?}"
    );

    let rrd = out_dir.join("rec_e2e.rrd");
    let walls = ["/world/obstacles/wall_x", "/world/obstacles/wall_y"];
    let exp = expected_from_report(&report, dir.path(), &walls, slide_filter, avoidance);
    support::rrd::assert_run(&rrd, &exp);
    if let Some(rr) = Rerun::find() {
        rr.verify(&rrd);
        println!("{}", rr.script("check_run_rrd.py", &[&rrd, &exp]));
    }
}

#[test]
fn slide_filter_ticks_are_recorded_as_the_report_counts_them() {
    layer_ticks_are_recorded(
        "[safety]\nslide_filter = true\n\n[avoidance]\nenabled = false\n",
        "filtered_ticks",
        true,
        false,
    );
}

#[test]
fn avoidance_ticks_are_recorded_as_the_report_counts_them() {
    layer_ticks_are_recorded("", "avoided_ticks", false, true);
}

#[test]
fn sigint_mid_run_leaves_a_recording_that_opens() {
    let dir = tempfile::tempdir().unwrap();
    // Long enough that it cannot finish before the signal (600 s simulated).
    let scen = write_scenario(dir.path(), 4, 600.0, "");
    let out_dir = dir.path().join("out");
    // An earlier, complete run's outputs: the stopped one must not replace
    // them.
    std::fs::create_dir_all(&out_dir).unwrap();
    for f in ["rec_e2e.rrd", "report.json"] {
        std::fs::write(out_dir.join(f), "earlier").unwrap();
    }
    // Let it run some ticks, then Ctrl-C.
    let (out, temp) = support::signal_once_recording(
        env!("CARGO_BIN_EXE_husky-sim"),
        dir.path(),
        &["run", scen.to_str().unwrap(), "--quiet"],
        |pid| out_dir.join(format!(".rec_e2e.rrd.partial-{pid}")),
        Duration::from_millis(700),
        "-INT",
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(
        out.status.code(),
        Some(130),
        "exit code after SIGINT: {stderr}"
    );
    for f in ["rec_e2e.rrd", "report.json"] {
        let kept = std::fs::read_to_string(out_dir.join(f)).unwrap();
        assert_eq!(kept, "earlier", "{f} was replaced");
    }
    let rrd = out_dir.join("rec_e2e.incomplete.rrd");
    assert!(rrd.exists(), "interrupted run still renames its recording");
    assert!(!temp.exists());
    assert!(stderr.contains(".incomplete"), "{stderr}");
    let report: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out_dir.join("report.incomplete.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(report["completed"], false);
    let simulated = report["simulated_s"].as_f64().unwrap();
    assert!(simulated > 0.0 && simulated < 600.0, "{simulated}");

    let exp = expected_from_report(&report, dir.path(), &[], false, true);
    support::rrd::assert_run(&rrd, &exp);
    if let Some(rr) = Rerun::find() {
        rr.verify(&rrd);
        rr.script("check_run_rrd.py", &[&rrd, &exp]);
    }
}
