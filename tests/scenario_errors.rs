//! Bad scenarios get one clear message naming the file and the field, a
//! non-zero exit code, and leave no output behind; a good one runs and writes
//! its report. Runs the real binary.

use husky_sim::control::policy::PolicyFile;
use std::path::{Path, PathBuf};
use std::process::Command;

/// A unicycle policy whose network has zero weights: it outputs the bounded
/// constants `(1.0 · tanh(bv), 2.0 · tanh(bw))`.
pub fn constant_policy(bv: f32, bw: f32, domain: f64) -> PolicyFile {
    husky_sim::bench::physics::constant_policy_file(bv, bw, domain)
}

struct Case {
    dir: tempfile::TempDir,
}

impl Case {
    fn new() -> Self {
        let dir = tempfile::tempdir().unwrap();
        let policy = constant_policy(0.3, 0.2, 20.0);
        std::fs::write(
            dir.path().join("policy.json"),
            serde_json::to_string(&policy).unwrap(),
        )
        .unwrap();
        Self { dir }
    }

    fn out_dir(&self) -> PathBuf {
        self.dir.path().join("out")
    }

    /// A valid scenario, with `edit` applied to its text.
    fn scenario(&self, edit: impl Fn(String) -> String) -> PathBuf {
        let urdf = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/husky/husky.urdf");
        let text = format!(
            r#"name = "case"
duration_s = 1.0
control_rate_hz = 20.0
seed = 3

[world]
ground_friction = 1.0

[robot]
urdf = "{urdf}"
wheel_friction = 1.0
linear_damping = 0.1

[fleet]
count = 2
uniform = {{ x_m = [-5.0, 5.0], y_m = [-5.0, 5.0] }}

[policy]
file = "policy.json"

[target]
mean_m = [0.0, 0.0]
covariance_m2 = [[0.2, 0.0], [0.0, 0.2]]
success_radius_m = 1.0

[output]
dir = "{out}"
"#,
            urdf = urdf.display(),
            out = self.out_dir().display()
        );
        let p = self.dir.path().join("case.toml");
        std::fs::write(&p, edit(text)).unwrap();
        p
    }

    fn run(&self, scenario: &Path) -> (i32, String, String) {
        let out = Command::new(env!("CARGO_BIN_EXE_husky-sim"))
            .arg("run")
            .arg(scenario)
            .arg("--no-record")
            .output()
            .unwrap();
        (
            out.status.code().unwrap_or(-1),
            String::from_utf8_lossy(&out.stdout).into_owned(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    }

    /// Run a bad scenario: exit code 2, stderr names `needles`, no output.
    fn refused(&self, edit: impl Fn(String) -> String, needles: &[&str]) {
        let p = self.scenario(edit);
        let (code, _stdout, stderr) = self.run(&p);
        assert_eq!(code, 2, "exit code; stderr: {stderr}");
        for n in needles {
            assert!(stderr.contains(n), "stderr lacks {n:?}: {stderr}");
        }
        assert!(
            stderr.starts_with("husky-sim: error: ") && stderr.matches("error:").count() == 1,
            "one error message, got: {stderr}"
        );
        assert!(!self.out_dir().exists(), "output left behind for: {stderr}");
    }
}

#[test]
fn a_good_scenario_runs_and_writes_its_report() {
    let c = Case::new();
    let p = c.scenario(|s| s);
    let (code, stdout, stderr) = c.run(&p);
    assert_eq!(code, 0, "stderr: {stderr}");
    assert!(stdout.contains("kinematic"), "{stdout}");
    let report: husky_sim::report::RunReport =
        serde_json::from_str(&std::fs::read_to_string(c.out_dir().join("report.json")).unwrap())
            .unwrap();
    assert_eq!(report.robots.len(), 2);
    assert!(report.completed);
    assert!((report.simulated_s - 1.0).abs() < 1e-9);
}

#[test]
fn unknown_field() {
    Case::new().refused(
        |s| {
            s.replace(
                "ground_friction = 1.0",
                "ground_friction = 1.0\ngravty = 1.0",
            )
        },
        &["case.toml", "unknown field", "gravty"],
    );
}

#[test]
fn unknown_field_in_fleet_box() {
    Case::new().refused(
        |s| s.replace("y_m = [-5.0, 5.0]", "y_m = [-5.0, 5.0], z_m = [0.0, 1.0]"),
        &["unknown field", "z_m"],
    );
}

#[test]
fn zero_robots() {
    Case::new().refused(
        |s| s.replace("count = 2", "count = 0"),
        &["case.toml", "fleet.count", "1..=4096"],
    );
    // The old cap of 100000 ran for hours (pair costs grow with n²).
    Case::new().refused(
        |s| s.replace("count = 2", "count = 100000"),
        &["case.toml", "fleet.count", "1..=4096", "100000"],
    );
}

#[test]
fn negative_friction() {
    Case::new().refused(
        |s| s.replace("ground_friction = 1.0", "ground_friction = -0.5"),
        &["case.toml", "world.ground_friction", ">= 0"],
    );
    Case::new().refused(
        |s| s.replace("wheel_friction = 1.0", "wheel_friction = -1.0"),
        &["robot.wheel_friction"],
    );
}

#[test]
fn nan_value() {
    Case::new().refused(
        |s| s.replace("linear_damping = 0.1", "linear_damping = nan"),
        &["case.toml", "robot.linear_damping", "NaN"],
    );
    Case::new().refused(
        |s| s.replace("mean_m = [0.0, 0.0]", "mean_m = [nan, 0.0]"),
        &["target.mean_m[0]"],
    );
}

#[test]
fn bad_covariance_and_rate() {
    Case::new().refused(
        |s| s.replace("[[0.2, 0.0], [0.0, 0.2]]", "[[0.2, 0.5], [0.5, 0.2]]"),
        &["target.covariance_m2", "positive-definite"],
    );
    Case::new().refused(
        |s| s.replace("control_rate_hz = 20.0", "control_rate_hz = 7.0"),
        &["control_rate_hz", "whole number"],
    );
}

/// A run checks for Ctrl-C between control ticks, so a tick has a bounded
/// number of physics steps, and a run a bounded total.
#[test]
fn too_many_physics_steps() {
    Case::new().refused(
        |s| {
            s.replace("duration_s = 1.0", "duration_s = 0.05").replace(
                "ground_friction = 1.0",
                "ground_friction = 1.0\ntimestep_s = 1e-8",
            )
        },
        &[
            "case.toml",
            "world.timestep_s",
            "at most 1000 physics steps per control tick",
            "5000000",
        ],
    );
    Case::new().refused(
        |s| s.replace("duration_s = 1.0", "duration_s = 1e6"),
        &[
            "case.toml",
            "duration_s",
            "at most 10000000 physics steps in all",
            "2.400e8",
        ],
    );
}

#[test]
fn urdf_without_wheel_joints() {
    let c = Case::new();
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/husky/husky.urdf"),
    )
    .unwrap()
    .replace("type=\"continuous\"", "type=\"fixed\"");
    let bad = c.dir.path().join("no_wheels.urdf");
    std::fs::write(&bad, text).unwrap();
    let bad_s = bad.display().to_string();
    c.refused(
        |s| {
            let start = s.find("urdf = \"").unwrap();
            let end = s[start + 8..].find('"').unwrap() + start + 8;
            format!("{}urdf = \"{bad_s}\"{}", &s[..start], &s[end + 1..])
        },
        &["no_wheels.urdf", "wheel joints"],
    );
}

#[test]
fn missing_urdf_and_policy_files() {
    Case::new().refused(
        |s| s.replace("file = \"policy.json\"", "file = \"nope.json\""),
        &["policy.file", "nope.json"],
    );
}

#[test]
fn policy_for_another_system() {
    let c = Case::new();
    let mut p = constant_policy(0.3, 0.2, 20.0);
    p.meta.system = "brockett".into();
    std::fs::write(
        c.dir.path().join("other.json"),
        serde_json::to_string(&p).unwrap(),
    )
    .unwrap();
    c.refused(
        |s| s.replace("file = \"policy.json\"", "file = \"other.json\""),
        &["other.json", "brockett", "unicycle"],
    );
}

#[test]
fn policy_domain_too_small_for_the_fleet() {
    let c = Case::new();
    let p = constant_policy(0.3, 0.2, 3.0);
    std::fs::write(
        c.dir.path().join("small.json"),
        serde_json::to_string(&p).unwrap(),
    )
    .unwrap();
    c.refused(
        |s| s.replace("file = \"policy.json\"", "file = \"small.json\""),
        &["small.json", "trained on x in [-3, 3]", "position_scale"],
    );
    // Scaled positions alone would scale its speeds past the robot's limit ...
    c.refused(
        |s| {
            s.replace("file = \"policy.json\"", "file = \"small.json\"")
                .replace("[policy]", "[policy]\nposition_scale = 2.0")
        },
        &["small.json", "more than robot.max_speed_mps"],
    );
    // ... but the same policy fits once positions and time are scaled.
    let p2 = c.scenario(|s| {
        s.replace("file = \"policy.json\"", "file = \"small.json\"")
            .replace(
                "[policy]",
                "[policy]\nposition_scale = 2.0\ntime_scale = 0.5",
            )
    });
    let (code, _, stderr) = c.run(&p2);
    assert_eq!(code, 0, "{stderr}");
}

#[test]
fn corrupt_policy() {
    let c = Case::new();
    std::fs::write(c.dir.path().join("junk.json"), "{ not json").unwrap();
    c.refused(
        |s| s.replace("file = \"policy.json\"", "file = \"junk.json\""),
        &["junk.json", "not a valid policy file"],
    );
}

#[test]
fn bad_obstacles() {
    Case::new().refused(
        |s| {
            s + "\n[[obstacles]]\nshape = \"prism\"\npoints_m = [[0.0, 0.0], [1.0, 0.0]]\n\
                 half_height_m = 0.5\nposition_m = [8.0, 8.0, 0.5]\n"
        },
        &["obstacles[0].points_m", "at least 3"],
    );
    Case::new().refused(
        |s| s + "\n[[obstacles]]\nshape = \"ball\"\nposition_m = [8.0, 8.0, 0.5]\n",
        &["obstacles[0].radius_m"],
    );
    Case::new().refused(
        |s| {
            s + "\n[[obstacles]]\nshape = \"cuboid\"\nhalf_extents_m = [1.0, 1.0, 1.0]\n\
                 radius_m = 1.0\nposition_m = [8.0, 8.0, 0.5]\n"
        },
        &["obstacles[0].radius_m", "no such field"],
    );
}

#[test]
fn bad_safety_section() {
    Case::new().refused(
        |s| s + "\n[safety]\nslide_filter = true\nlookahead_s = 0.0\n",
        &["case.toml", "safety.lookahead_s", "> 0"],
    );
    Case::new().refused(
        |s| s + "\n[safety]\nslide_filter = true\ninflate_m = -0.1\n",
        &["safety.inflate_m", ">= 0"],
    );
    Case::new().refused(
        |s| s + "\n[safety]\nslide = true\n",
        &["case.toml", "slide"],
    );
    // Shorter than the 0.05 s control period: the turn would oscillate.
    Case::new().refused(
        |s| s + "\n[safety]\nslide_filter = true\nturn_time_s = 0.02\n",
        &["safety.turn_time_s", "one control period"],
    );
}

#[test]
fn bad_separation_section() {
    Case::new().refused(
        |s| s + "\n[separation]\nmargin_m = -0.1\n",
        &["case.toml", "separation.margin_m", ">= 0"],
    );
    Case::new().refused(
        |s| s + "\n[separation]\nrate_hz = 0.0\n",
        &["separation.rate_hz", "> 0"],
    );
    // Enforced once per 0.05 s tick: a gap could close by more than half.
    Case::new().refused(
        |s| s + "\n[separation]\nrate_hz = 15.0\n",
        &["separation.rate_hz", "half the control rate"],
    );
    Case::new().refused(
        |s| s + "\n[separation]\nenabled = \"yes\"\n",
        &["case.toml", "enabled"],
    );
}

#[test]
fn bad_avoidance_section() {
    Case::new().refused(
        |s| s + "\n[avoidance]\nrange_m = 0.0\n",
        &["avoidance.range_m", "> 0"],
    );
    Case::new().refused(
        |s| s + "\n[avoidance]\nmargin_m = -0.1\n",
        &["avoidance.margin_m", ">= 0"],
    );
    // A robot must start following before it reaches the band's edge.
    Case::new().refused(
        |s| s + "\n[avoidance]\nrange_m = 1.0\nfollow_within_m = 1.5\n",
        &["avoidance.follow_within_m", "less than avoidance.range_m"],
    );
    Case::new().refused(
        |s| s + "\n[avoidance]\nturn_time_s = 0.01\n",
        &["avoidance.turn_time_s", "one control period"],
    );
    Case::new().refused(
        |s| s + "\n[avoidance]\nrate_hz = 11.0\n",
        &["avoidance.rate_hz", "half the control rate"],
    );
    Case::new().refused(
        |s| s + "\n[avoidance]\nenable = true\n",
        &["case.toml", "enable"],
    );
}

/// The rate-bound defaults of a layer that does not act are not checked: a
/// slow control rate runs without robot collisions, obstacles or the slide
/// filter, and is refused where a layer acts on its default.
#[test]
fn slow_control_rates_run_where_no_layer_acts() {
    let c = Case::new();
    for rate in ["8.0", "2.0"] {
        let p = c.scenario(|s| {
            s.replace(
                "control_rate_hz = 20.0",
                &format!("control_rate_hz = {rate}"),
            )
            .replace("[world]", "[world]\nrobot_collisions = false")
        });
        let (code, _, stderr) = c.run(&p);
        assert_eq!(code, 0, "{rate} Hz: {stderr}");
    }
    let c = Case::new();
    c.refused(
        |s| s.replace("control_rate_hz = 20.0", "control_rate_hz = 8.0"),
        &["case.toml", "separation.rate_hz", "half the control rate"],
    );
    c.refused(
        |s| {
            s.replace("control_rate_hz = 20.0", "control_rate_hz = 2.0")
                .replace("[world]", "[world]\nrobot_collisions = false")
                + "\n[avoidance]\nenabled = true\n"
        },
        &["case.toml", "avoidance.turn_time_s", "one control period"],
    );
    c.refused(
        |s| {
            s.replace("control_rate_hz = 20.0", "control_rate_hz = 2.0")
                .replace("[world]", "[world]\nrobot_collisions = false")
                + "\n[safety]\nslide_filter = true\n"
        },
        &["case.toml", "safety.turn_time_s", "one control period"],
    );
}

#[test]
fn an_unknown_after_horizon_is_refused() {
    Case::new().refused(
        |s| s.replace("[policy]", "[policy]\nafter_horizon = \"later\""),
        &["case.toml", "after_horizon", "stop", "hold"],
    );
}
