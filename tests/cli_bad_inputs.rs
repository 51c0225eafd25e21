//! Bad input on every path (flags, scenario, URDF, policy, training config,
//! sweep run lists) exits 2 with one message that names the file or flag and
//! the field, panics never, and leaves nothing behind. Each case runs the
//! real binary in a fresh directory holding a valid scenario (`s.toml`), its
//! URDF (`husky.urdf`), a policy (`p.json`) and a training config (`t.toml`),
//! with one thing broken.

// The binary's path (`CARGO_BIN_EXE_*`) exists only for tests, so the
// fixture is not in `support`, which an example shares.
#[path = "support/case.rs"]
mod case;

use case::{root, Case};

const RUN: [&str; 2] = ["run", "s.toml"];

#[test]
fn bad_flags_exit_2_and_name_the_flag() {
    let c = Case::new();
    c.refused(
        &["sweep", "s.toml", "--shard", "5/4"],
        &["--shard", "0 <= i < n"],
    );
    c.refused(&["sweep", "s.toml", "--shard", "-1/4"], &["--shard"]);
    c.refused(
        &["sweep", "s.toml", "--set", "robot.wheel_friction"],
        &["--set", "field=v1,v2"],
    );
    c.refused(
        &["sweep", "s.toml", "--set", "robot.wheel_friction=0.5,0.5"],
        &["--set", "twice"],
    );
    c.refused(
        &[
            "sweep",
            "s.toml",
            "--set",
            "robot.wheel_friction=0.5",
            "--set",
            "robot.wheel_friction=1.0",
        ],
        &["--set", "one --set"],
    );
    c.refused(
        &["sweep", "s.toml", "--set", "seed=1,2"],
        &["--set", "--seeds"],
    );
    c.refused(
        &["sweep", "s.toml", "--set", "robot.nonexistent=1,2"],
        &["s.toml", "nonexistent", "with --set robot.nonexistent"],
    );
    c.refused(
        &["sweep", "s.toml", "--set", "robot..x=1"],
        &["--set", "empty parts"],
    );
    // A bare word is no TOML string: the message shows the quoting.
    c.refused(
        &["sweep", "s.toml", "--set", "policy.after_horizon=stop,hold"],
        &["--set", "TOML quotes", "policy.after_horizon=\"stop\""],
    );
    c.refused(&["sweep", "s.toml", "--seeds", "0"], &["--seeds"]);
    // The seed that overflows is the first one's doing.
    c.refused(
        &[
            "sweep",
            "s.toml",
            "--seeds",
            "2",
            "--first-seed",
            "18446744073709551615",
        ],
        &["--first-seed", "fit in 64 bits", "18446744073709551614"],
    );
    c.refused(
        &["sweep", "s.toml", "--seeds", "1000000000000000000"],
        &["--seeds"],
    );
    c.refused(
        &[
            "sweep",
            "s.toml",
            "--seeds",
            "1000000",
            "--set",
            "robot.wheel_friction=0.5,1.0",
        ],
        &["--set", "at most 1000000 runs"],
    );
    c.refused(&["sweep", "s.toml", "--jobs", "0"], &["--jobs"]);
    c.refused(&["sweep", "s.toml", "--jobs", "100000000"], &["--jobs"]);
    c.refused(
        &["sweep", "s.toml", "--seeds", "1", "--shard", "3/4"],
        &["--shard", "only 1 runs"],
    );
    c.refused(
        &["sweep", "--merge", "x.json", "--seeds", "4"],
        &["--seeds"],
    );
    c.refused(&["eval", "p.json", "--samples", "0"], &["--samples"]);
    c.refused(
        &[
            "eval",
            "p.json",
            "--seed",
            "18446744073709551615",
            "--draws",
            "2",
        ],
        &["--seed", "64 bits"],
    );
    c.refused(&["train", "t.toml", "--epochs", "-1"], &["--epochs"]);
    c.refused(
        &["train", "t.toml", "--epochs", "1000000000000"],
        &["--epochs", "1..=1000000"],
    );
    c.refused(
        &["figures", "--epochs", "1000000000000", "--out", "f"],
        &["--epochs", "1..=1000000"],
    );
    c.refused(&["train", "t.toml", "--rrd-every", "5"], &["--rrd"]);
    c.refused(&["bench", "train", "--reps", "0"], &["--reps"]);
    c.refused(
        &["bench", "train", "--reps", "100000000000"],
        &["--reps", "1 to 100"],
    );
    c.refused(
        &[RUN[0], RUN[1], "--rrd", "s.toml/x.rrd"],
        &["--rrd", "s.toml is a file"],
    );
    c.refused(
        &[RUN[0], RUN[1], "--out", "s.toml"],
        &["--out", "existing file"],
    );
    c.refused(&[RUN[0], RUN[1], "--connect", "not a url"], &["--connect"]);
}

#[test]
fn bad_scenarios_name_the_field() {
    for (from, to, needles) in [
        ("mean_m = [0.0, 0.0]", "mean_m = [0.0, 0.0, 0.0]", &["s.toml", "target.mean_m"][..]),
        ("[[0.2, 0.0], [0.0, 0.2]]", "[[1e300, 0.0], [0.0, 1e300]]", &["s.toml", "target.covariance_m2", "1e5"]),
        ("success_radius_m = 1.0", "success_radius_m = 1e30", &["s.toml", "target.success_radius_m"]),
        (
            "x_m = [-5.0, 5.0]",
            "x_m = [-5.0, 0.0, 5.0]",
            &["s.toml", "x_m"],
        ),
        ("[robot]\n", "[robot]\nwheel_joints = [\"front_left_wheel\", \"front_left_wheel\", \"front_right_wheel\", \"rear_right_wheel\"]\n", &["s.toml", "robot.wheel_joints", "twice"]),
        ("position_m = [3.0, 3.0, 0.5]", "position_m = [0.0, 0.0, 0.5]", &["s.toml", "target.mean_m", "obstacles[0]"]),
        ("dir = \"o\"", "dir = \"o\"\nreport = \"../../escaped.json\"", &["s.toml", "output.report"]),
        ("dir = \"o\"", "dir = \"\"", &["s.toml", "output.dir"]),
        ("name = \"bad\"", "name = \"..\"", &["s.toml", "name"]),
        // A safety layer's default that does not fit a slow control rate
        // is named as the default, with a value that fits.
        ("control_rate_hz = 20.0", "control_rate_hz = 2.0", &["s.toml", "avoidance.turn_time_s", "the default 0.25", "e.g. to 0.500"]),
        ("robot_collisions = false", "robot_collisions = true\n[separation]\nrate_hz = 50.0", &["s.toml", "separation.rate_hz", "at most half the control rate (10 1/s), found 50"]),
        // Rounded up, it simulated a whole 0.05 s.
        ("duration_s = 0.5", "duration_s = 0.026", &["s.toml", "duration_s", "at least one control period"]),
        // Too long for a file name: it failed only when the finished
        // recording was renamed.
        ("name = \"bad\"", format!("name = \"{}\"", "n".repeat(300)).as_str(), &["s.toml", "name", "at most 200 bytes"]),
        ("name = \"bad\"", "name = \"a\\nb\"", &["s.toml", "name", "control characters"]),
        ("dir = \"o\"", format!("dir = \"o\"\nreport = \"{}.json\"", "r".repeat(300)).as_str(), &["s.toml", "output.report", "at most 200 bytes"]),
        ("[robot]\n", "[robot]\nmass_scale = 1e300\n", &["s.toml", "robot.mass_scale"]),
        ("[robot]\n", "[robot]\nmass_scale = 1e-30\n", &["s.toml", "robot.mass_scale", "froze"]),
        ("[robot]\n", "[robot]\nlinear_damping = 1e30\n", &["s.toml", "robot.linear_damping", "1e3"]),
        ("[robot]\n", "[robot]\nangular_damping = 1e39\n", &["s.toml", "robot.angular_damping", "1e3"]),
        ("[robot]\n", "[robot]\nwheel_friction = 1e30\n", &["s.toml", "robot.wheel_friction", "friction"]),
        ("[world]\n", "[world]\nground_friction = 1e39\n", &["s.toml", "world.ground_friction", "friction"]),
        ("[robot]\n", "[robot]\nwheel_model = \"tracks\"\n", &["s.toml", "wheel_model", "joints", "contact"]),
        ("file = \"p.json\"", "file = \"p.json\"\ntime_scale = 1e-308", &["s.toml", "policy.time_scale", "1e-3"]),
        ("[robot]\n", "[robot]\nmotor_max_torque_nm = 1e30\n", &["s.toml", "robot.motor_max_torque_nm", "1e6"]),
        ("[robot]\n", "[robot]\nmotor_factor = 1e300\n", &["s.toml", "robot.motor_factor", "1e12"]),
        ("shape = \"ball\"", "shape = \"ball\"\nfriction = 1e30", &["s.toml", "obstacles[0].friction", "friction"]),
        ("[robot]\n", "[robot]\nwheel_model = \"contact\"\nmotor_max_torque_nm = 15.0\n", &["s.toml", "robot.motor_max_torque_nm", "no motor"]),
        ("[world]\n", "[world]\nsubsteps = 1000000000\n", &["s.toml", "world.substeps"]),
        ("[world]\n", "[world]\ngravity_mps2 = [0.0, 0.0, 9.81]\n", &["s.toml", "world.gravity_mps2"]),
        ("dir = \"o\"", "dir = \"s.toml\"", &["s.toml", "output.dir", "existing file"]),
        // Values beyond f32 (the physics) froze the robots without an error.
        ("[world]\n", "[world]\ngravity_mps2 = [0.0, 0.0, -1e39]\n", &["s.toml", "world.gravity_mps2", "at most 1000"]),
        ("[robot]\n", "[robot]\neffective_track_factor = 1e308\n", &["s.toml", "robot.effective_track_factor", "<= 1e1", "skid-steer"]),
        ("uniform = { x_m = [-5.0, 5.0], y_m = [-5.0, 5.0] }", "poses = [[1.0, 1.0, 1e39], [-1.0, -1.0, 0.0]]", &["s.toml", "fleet.poses[0][2]", "1e3"]),
        ("position_m = [3.0, 3.0, 0.5]", "position_m = [3.0, 3.0, 0.5]\nyaw_rad = -1e39", &["s.toml", "obstacles[0].yaw_rad"]),
        // Finite positions, sizes and limits far beyond a robot's world ran
        // on without an error and meant nothing.
        ("max_speed_mps = 1.0", "max_speed_mps = 1e30", &["s.toml", "robot.max_speed_mps", "<= 1e2"]),
        ("max_yaw_rate_rps = 2.0", "max_yaw_rate_rps = 1e3", &["s.toml", "robot.max_yaw_rate_rps", "<= 1e2"]),
        ("x_m = [-5.0, 5.0]", "x_m = [1e30, 1e30]", &["s.toml", "fleet.uniform.x_m[0]", "<= 1e5", "f32"]),
        ("uniform = { x_m = [-5.0, 5.0], y_m = [-5.0, 5.0] }", "poses = [[1.0, 1e6, 0.0], [-1.0, -1.0, 0.0]]", &["s.toml", "fleet.poses[0][1]", "<= 1e5"]),
        ("mean_m = [0.0, 0.0]", "mean_m = [0.0, -2e5]", &["s.toml", "target.mean_m[1]", "<= 1e5"]),
        ("position_m = [3.0, 3.0, 0.5]", "position_m = [3e9, 3.0, 0.5]", &["s.toml", "obstacles[0].position_m[0]", "<= 1e5"]),
        ("radius_m = 0.5", "radius_m = 1e30", &["s.toml", "obstacles[0].radius_m", "<= 1e5"]),
        ("[world]\n", "[world]\nground_half_extent_m = 1e30\n", &["s.toml", "world.ground_half_extent_m", "<= 1e5"]),
        // Finite ends whose span overflows f64 (the uniform draw computes it).
        ("x_m = [-5.0, 5.0]", "x_m = [-1e308, 1e308]", &["s.toml", "fleet.uniform.x_m", "span"]),
        ("y_m = [-5.0, 5.0]", "y_m = [-5.0, 5.0], yaw_rad = [-1e308, 1e308]", &["s.toml", "fleet.uniform.yaw_rad"]),
    ] {
        let c = Case::new();
        c.edit("s.toml", from, to);
        c.refused(&RUN, needles);
    }
    // An obstacle over the whole start box: the obstacles are blamed, not
    // the robots' spacing.
    let c = Case::new();
    c.edit(
        "s.toml",
        "x_m = [-5.0, 5.0], y_m = [-5.0, 5.0]",
        "x_m = [10.0, 14.0], y_m = [10.0, 14.0]",
    )
    .edit(
        "s.toml",
        "radius_m = 0.5\nposition_m = [3.0, 3.0, 0.5]",
        "radius_m = 5.0\nposition_m = [12.0, 12.0, 0.5]",
    );
    c.refused(&RUN, &["s.toml", "fleet.uniform", "obstacle"]);
    // With collisions on, robots may not start inside one another: drawn
    // ones need a spacing no headings can defeat, listed ones are checked
    // as placed (side by side at 0.8 m the Husky's 0.67 m width fits).
    let c = Case::new();
    c.edit(
        "s.toml",
        "robot_collisions = false",
        "robot_collisions = true",
    )
    .edit("s.toml", "[fleet]\n", "[fleet]\nmin_separation_m = 0.5\n");
    c.refused(
        &RUN,
        &[
            "s.toml",
            "fleet.min_separation_m",
            "1.202 m",
            "robot_collisions",
        ],
    );
    let poses = |p: &str| {
        let c = Case::new();
        c.edit(
            "s.toml",
            "robot_collisions = false",
            "robot_collisions = true",
        )
        .edit(
            "s.toml",
            "uniform = { x_m = [-5.0, 5.0], y_m = [-5.0, 5.0] }",
            &format!("poses = {p}\nmin_separation_m = 0.5"),
        );
        c
    };
    poses("[[1.0, 1.0, 0.0], [1.5, 1.0, 0.0]]").refused(
        &RUN,
        &["s.toml", "fleet.poses[1]", "overlap", "fleet.poses[0]"],
    );
    let side_by_side = poses("[[1.0, 1.0, 0.0], [1.0, 1.8, 0.0]]");
    let out = side_by_side.output(&RUN);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn bad_urdfs_name_the_link_or_joint() {
    let urdf = std::fs::read_to_string(root().join("assets/husky/husky.urdf")).unwrap();
    let wheel_radius = urdf
        .split("<cylinder")
        .nth(1)
        .and_then(|s| s.split("radius=\"").nth(1))
        .and_then(|s| s.split('"').next())
        .expect("a cylinder wheel")
        .to_string();
    let child = urdf
        .split("<child link=\"")
        .nth(1)
        .and_then(|s| s.split('"').next())
        .unwrap()
        .to_string();
    for (from, to, needles) in [
        (format!("radius=\"{wheel_radius}\""), "radius=\"-0.1651\"".to_string(), &["husky.urdf", "cylinder radius"][..]),
        (format!("radius=\"{wheel_radius}\""), "radius=\"NaN\"".to_string(), &["husky.urdf", "cylinder radius"]),
        // Zero in f32: the robot stood still without an error.
        (format!("radius=\"{wheel_radius}\""), "radius=\"1e-300\"".to_string(), &["husky.urdf", "cylinder radius", "1e-4"]),
        ("<box size=\"0.9874".to_string(), "<box size=\"1e39".to_string(), &["husky.urdf", "box size", "1e3"]),
        ("<mass value=\"46.0\"".to_string(), "<mass value=\"1e300\"".to_string(), &["husky.urdf", "mass", "1e6"]),
        (format!("<child link=\"{child}\""), "<child link=\"ghost\"".to_string(), &["husky.urdf", "ghost", "does not exist"]),
        // A massless wheel never drove; a chassis of zero inertia flew off.
        ("<mass value=\"2.637\"".to_string(), "<mass value=\"0\"".to_string(), &["husky.urdf", "front_left_wheel_link", "mass 0.0"]),
        ("ixx=\"1.4841\"".to_string(), "ixx=\"0\"".to_string(), &["husky.urdf", "base_link", "ixx, iyy, izz"]),
        (
            "<mass value=\"2.637\"/>\n      <inertia ixx=\"0.020843\" ixy=\"0\" ixz=\"0\" iyy=\"0.035940\" iyz=\"0\" izz=\"0.020843\"/>".to_string(),
            "<mass value=\"0\"/>\n      <inertia ixx=\"0\" ixy=\"0\" ixz=\"0\" iyy=\"0\" iyz=\"0\" izz=\"0\"/>".to_string(),
            &["husky.urdf", "wheel link `front_left_wheel_link` has no mass"],
        ),
        // The XML parser recursed once per level and overflowed its stack.
        ("</robot>".to_string(), format!("{}{}</robot>", "<a>".repeat(50_000), "</a>".repeat(50_000)), &["husky.urdf", "nested more than 100"]),
        (
            "</robot>".to_string(),
            "<link name=\"extra\"><collision><geometry><mesh filename=\"missing.stl\"/></geometry></collision></link>\n<joint name=\"extra_joint\" type=\"fixed\"><parent link=\"base_link\"/><child link=\"extra\"/></joint>\n</robot>".to_string(),
            &["husky.urdf", "missing.stl", "not found"],
        ),
    ] {
        let c = Case::new();
        c.edit("husky.urdf", &from, &to);
        c.refused(&RUN, needles);
    }
    // A URDF that is not there: the scenario's field is named.
    let c = Case::new();
    c.edit("s.toml", "urdf = \"husky.urdf\"", "urdf = \"nope.urdf\"");
    c.refused(&RUN, &["s.toml", "robot.urdf", "nope.urdf"]);
}

#[test]
fn bad_policies_are_refused_before_anything_runs() {
    let c = Case::new();
    c.edit_policy(|v| v["meta"]["control_bounds"] = serde_json::json!([5.0, 10.0]));
    c.refused(&RUN, &["p.json", "more than robot.max_speed_mps"]);
    let c = Case::new();
    c.edit_policy(|v| v["meta"]["control_bounds"] = serde_json::Value::Null);
    c.refused(&RUN, &["p.json", "no control bounds"]);
    let c = Case::new();
    c.edit_policy(|v| v["meta"]["target_std"] = serde_json::json!([-1.0, 1.0, 1.0]));
    c.refused(&RUN, &["p.json", "target_std"]);
    // Positive, but zero in the network's f32 (inputs would be infinite).
    let c = Case::new();
    c.edit_policy(|v| v["meta"]["state_scale"] = serde_json::json!([1e-40, 20.0, 3.0]));
    c.refused(&["eval", "p.json"], &["p.json", "meta.state_scale", "1e-9"]);
    // Blamed on meta.dt_s before (at most horizon_s).
    let c = Case::new();
    c.edit_policy(|v| v["meta"]["horizon_s"] = serde_json::json!(0.0));
    c.refused(&["eval", "p.json"], &["p.json", "meta.horizon_s"]);
    let c = Case::new();
    c.edit_policy(|v| v["meta"]["system"] = serde_json::json!("bicycle"));
    c.refused(&["eval", "p.json"], &["p.json", "meta.system"]);
    let c = Case::new();
    c.edit_policy(|v| {
        let low = v["meta"]["domain_low"].clone();
        v["meta"]["domain_low"] = v["meta"]["domain_high"].clone();
        v["meta"]["domain_high"] = low;
    });
    c.refused(&["eval", "p.json"], &["p.json", "domain_low"]);
    // A target axis for a network that sees the state, not the target frame.
    let c = Case::new();
    c.edit_policy(|v| {
        v["meta"]["target_frame"] = serde_json::json!(false);
        v["meta"]["target_axis_rad"] = serde_json::json!(0.3);
    });
    c.refused(&RUN, &["p.json", "target_axis_rad", "target_frame"]);
    let c = Case::new();
    c.edit_policy(|v| {
        let toml = v["meta"]["train_config_toml"]
            .as_str()
            .unwrap()
            .replace("system = \"unicycle\"", "system = \"brockett\"")
            .lines()
            // (Else the config is refused first: the reversing cost and the
            // target-frame inputs are the unicycle's.)
            .filter(|l| !l.starts_with("reverse_weight") && !l.starts_with("target_frame"))
            .collect::<Vec<_>>()
            .join("\n");
        v["meta"]["train_config_toml"] = serde_json::json!(toml);
    });
    c.refused(&["eval", "p.json"], &["p.json", "does not match"]);
    // A layer of zero outputs feeding one of zero inputs: consistent shapes,
    // but no network.
    let c = Case::new();
    c.edit_policy(|v| {
        let layers = v["network"]["layers"].as_array_mut().unwrap();
        let last = layers.pop().unwrap();
        layers.truncate(1);
        layers[0]["outputs"] = serde_json::json!(0);
        layers[0]["weight"] = serde_json::json!([]);
        layers[0]["bias"] = serde_json::json!([]);
        let mut empty_in = last.clone();
        empty_in["inputs"] = serde_json::json!(0);
        empty_in["weight"] = serde_json::json!([]);
        layers.push(empty_in);
    });
    c.refused(&RUN, &["p.json", "network.layers[0]", "0 outputs"]);
    c.refused(&["eval", "p.json"], &["p.json", "network.layers[0]"]);
    let c = Case::new();
    let noise: Vec<u8> = (0..4096u32)
        .map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8)
        .collect();
    std::fs::write(c.path("p.json"), noise).unwrap();
    c.refused(&RUN, &["p.json", "not a policy file"]);
}

#[test]
fn bad_training_configs_name_the_field() {
    for (from, to, needles) in [
        // A start policy of another shape: its file and field are named.
        ("hidden = [100, 50]", "hidden = [64, 32]\ninit_from = \"p.json\"", &["p.json", "`network`", "policy.init_from", "widths"][..]),
        // Both trained to a NaN cost (exit 1) instead of being refused.
        ("\nlearning_rate = 0.015", "\nlearning_rate = 1e300", &["t.toml", "optim.learning_rate", "<= 1e1"]),
        ("\nbandwidth = 0.17", "\nbandwidth = 1e300", &["t.toml", "cost.bandwidth", "<= 1e3"]),
        // The contact code used its hull, the intrusion cost the points.
        (
            "[policy]\n",
            "[[obstacles]]\nshape = \"convex_polygon\"\npoints = [[1.0, 1.0], [2.5, 1.0], [1.5, 1.5], [2.5, 2.5], [1.0, 2.5]]\n\n[policy]\n",
            &["t.toml", "obstacles[0].points", "convex polygon"],
        ),
        (
            "[policy]\n",
            "[policy]\ninit_from = \"nope.json\"\n",
            &["t.toml", "policy.init_from"][..],
        ),
        (
            "[cost]\n",
            "[cost]\ndims = [0, 0]\n",
            &["t.toml", "cost.dims"],
        ),
        (
            "std = [0.3, 0.3, 0.3]\n",
            "std = [0.3, 0.3, 0.3]\ncorrelation_xy = 1.0\n",
            &["t.toml", "target.correlation_xy", "(-1, 1)"],
        ),
        (
            "samples = 500",
            "samples = 1000000000000",
            &["t.toml", "forward.samples"],
        ),
        (
            "hidden = [100, 50]",
            "hidden = [1000000000]",
            &["t.toml", "policy.hidden"],
        ),
        (
            "[cost]\n",
            "[cost]\ndrive_floor = 1.5\n",
            &["t.toml", "cost.drive_floor", "[0, 1]"],
        ),
        (
            "[cost]\n",
            "[cost]\nangle_weight = -1.0\n",
            &["t.toml", "cost.angle_weight"],
        ),
        (
            "[cost]\n",
            "[cost]\nangle_weight = 1.0\n",
            &["t.toml", "cost.angle_weight", "domain.angle_dims"],
        ),
        (
            "[cost]\n",
            "[cost]\nself_weight = 0.0\n",
            &["t.toml", "cost.self_weight", "> 0"],
        ),
        (
            "[policy]\n",
            "[policy]\ntarget_frame = true\n",
            &["t.toml", "policy.target_frame", "planar pose"],
        ),
        (
            "kind = \"kl\"",
            "kind = \"moments\"\nangle_weight = 1.0",
            &["t.toml", "cost.angle_weight", "kl"],
        ),
        (
            "epochs = 150",
            "epochs = 1000000000000",
            &["t.toml", "optim.epochs", "1..=1000000"],
        ),
        // A domain a policy file cannot hold is refused before training.
        (
            "low = [-3.0, -3.0, -3.0]",
            "low = [-1e308, -3.0, -3.0]",
            &["t.toml", "domain.low[0]", "1e12"],
        ),
        (
            "high = [3.0, 3.0, 3.0]",
            "high = [1e13, 3.0, 3.0]",
            &["t.toml", "domain.high[0]", "1e12"],
        ),
    ] {
        let c = Case::new();
        c.edit("t.toml", from, to);
        c.refused(&["train", "t.toml"], needles);
    }
    let c = Case::new();
    c.refused(
        &["train", "t.toml", "--policy", "s.toml/p.json"],
        &["--policy"],
    );
}

/// No output may replace an input of the same command (scenario, policy,
/// URDF, training config, run list) or another of its outputs; paths are
/// compared however they are spelled.
/// A start box that obstacles cover: `run` cannot place the fleet, so
/// `train --scenario` refuses it too, before any derivation or training.
#[test]
fn a_start_box_covered_by_obstacles_is_refused_by_train_from_scenario() {
    let c = Case::new();
    c.edit(
        "s.toml",
        "x_m = [-5.0, 5.0], y_m = [-5.0, 5.0]",
        "x_m = [10.0, 15.0], y_m = [10.0, 15.0]",
    )
    .edit(
        "s.toml",
        "shape = \"ball\"\nradius_m = 0.5\nposition_m = [3.0, 3.0, 0.5]",
        "shape = \"cuboid\"\nhalf_extents_m = [5.0, 5.0, 0.5]\nposition_m = [12.5, 12.5, 0.5]",
    )
    .edit(
        "s.toml",
        "[output]",
        "[avoidance]\nenabled = false\n\n[output]",
    );
    c.refused(&RUN, &["s.toml", "fleet.uniform", "not covered"]);
    c.refused(
        &["train", "--scenario", "s.toml", "--print-config"],
        &["s.toml", "fleet.uniform", "not covered"],
    );
}

#[test]
fn outputs_that_would_replace_inputs_or_each_other_are_refused() {
    let c = Case::new();
    c.refused(
        &[RUN[0], RUN[1], "--rrd", "p.json"],
        &["--rrd", "p.json", "policy.file", "reads"],
    );
    c.refused(
        &[RUN[0], RUN[1], "--rrd", "./s.toml"],
        &["--rrd", "the scenario"],
    );
    c.refused(
        &[RUN[0], RUN[1], "--rrd", "husky.urdf"],
        &["--rrd", "robot.urdf"],
    );
    c.refused(
        &[RUN[0], RUN[1], "--rrd", "o/../o/report.json"],
        &["--rrd", "the report", "also writes"],
    );
    // A report named like the default recording: the report is blamed
    // (it was --out, which the user never gave).
    let named = Case::new();
    named.edit("s.toml", "dir = \"o\"", "dir = \"o\"\nreport = \"bad.rrd\"");
    named.refused(
        &RUN,
        &["s.toml", "output.report", "the recording", "also writes"],
    );
    c.refused(
        &["train", "t.toml", "--policy", "t.toml"],
        &["--policy", "t.toml", "reads"],
    );
    c.refused(
        &["train", "t.toml", "--rrd", "tp.json"],
        &["--rrd", "the policy", "also writes"],
    );
    c.refused(
        &["train", "t.toml", "--policy", "to/eval.json"],
        &["--policy", "eval.json", "also writes"],
    );
    std::fs::copy(c.path("p.json"), c.path("eval.json")).unwrap();
    c.refused(
        &["eval", "eval.json", "--out", "."],
        &["--out", "eval.json", "reads"],
    );
    // The report beside the scenario, under the policy's name.
    let c = Case::new();
    c.edit("s.toml", "dir = \"o\"", "dir = \".\"\nreport = \"p.json\"");
    c.refused(&RUN, &["s.toml", "output.report", "policy.file"]);
}

/// Every variant of a sweep is prepared as `run` prepares it before the
/// first run: a bad one exits 2 with the run's message and leaves an earlier
/// sweep's outputs in the same --out as they were.
#[test]
fn bad_sweep_variants_are_refused_before_any_run() {
    let c = Case::new();
    let out = c.output(&["sweep", "s.toml", "--seeds", "1", "--out", "sw"]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let sweep = ["sweep", "s.toml", "--seeds", "2", "--out", "sw", "--set"];
    let with = |set: &'static str| [&sweep[..], &[set]].concat();
    c.refused(
        &with("policy.file=\"nope.json\""),
        &[
            "s.toml",
            "policy.file",
            "nope.json",
            "with --set policy.file",
        ],
    );
    c.refused(
        &with("fleet.count=1,0"),
        &["s.toml", "fleet.count", "with --set fleet.count=0"],
    );
    c.refused(
        &with("policy.file=\".\""),
        &["policy.file", "is a directory"],
    );
    c.refused(
        &with("robot.max_speed_mps=2.0,0.1"),
        &[
            "p.json",
            "more than robot.max_speed_mps",
            "with --set robot.max_speed_mps=0.1",
        ],
    );
    c.refused(&with("robot.urdf=\"s.toml\""), &["URDF", "s.toml"]);
}

#[test]
fn bad_run_lists_are_refused_by_merge() {
    let c = Case::new();
    let runs = serde_json::json!({
        "format": "husky-sim-sweep-runs",
        "scenario": "s.toml",
        "axes": [],
        "seeds": [1, 2],
        "total_runs": 2,
        "complete": true,
        "runs": [{
            "index": 0, "variant": 0, "assignment": [], "seed": 777,
            "physics_m": [0.5], "kinematic_m": [0.4], "obstacle_contacts": [0],
            "success_radius_m": 1.0
        }]
    });
    std::fs::write(c.path("r.json"), serde_json::to_string(&runs).unwrap()).unwrap();
    c.refused(
        &["sweep", "--merge", "r.json", "--out", "m"],
        &["r.json", "runs[0].seed"],
    );
    let mut bad = runs.clone();
    bad["runs"][0]["seed"] = serde_json::json!(1);
    bad["runs"][0]["physics_m"] = serde_json::json!([-3.0]);
    std::fs::write(c.path("r.json"), serde_json::to_string(&bad).unwrap()).unwrap();
    c.refused(
        &["sweep", "--merge", "r.json", "--out", "m"],
        &["r.json", "runs[0].physics_m"],
    );
    // Finite, but its mean overflows to inf (and the plot looped forever).
    bad["runs"][0]["physics_m"] = serde_json::json!([1.7e308]);
    std::fs::write(c.path("r.json"), serde_json::to_string(&bad).unwrap()).unwrap();
    c.refused(
        &["sweep", "--merge", "r.json", "--out", "m"],
        &["r.json", "runs[0].physics_m", "1e7"],
    );
    let mut extra = bad.clone();
    extra["runs"][0]["physics_m"] = serde_json::json!([0.5]);
    extra["seed_offset"] = serde_json::json!(5);
    std::fs::write(c.path("r.json"), serde_json::to_string(&extra).unwrap()).unwrap();
    c.refused(
        &["sweep", "--merge", "r.json", "--out", "m"],
        &["r.json", "unknown field `seed_offset`"],
    );
    std::fs::write(c.path("r.json"), "{\"format\": 3}").unwrap();
    c.refused(&["sweep", "--merge", "r.json", "--out", "m"], &["r.json"]);
    // 10 values on each of 9 axes: 1e9 variants, refused before any is built.
    let mut bomb = runs.clone();
    bomb["axes"] = (0..9)
        .map(|i| serde_json::json!({"field": format!("f{i}"), "values": (0..10).collect::<Vec<_>>()}))
        .collect();
    bomb["seeds"] = serde_json::json!([1]);
    bomb["total_runs"] = serde_json::json!(1_000_000_000u64);
    bomb["runs"] = serde_json::json!([]);
    std::fs::write(c.path("r.json"), serde_json::to_string(&bomb).unwrap()).unwrap();
    c.refused(
        &["sweep", "--merge", "r.json", "--out", "m"],
        &["r.json", "axes", "at most 1000000 runs"],
    );
    // A merge into the directory of its input would replace it.
    let mut good = runs.clone();
    good["runs"][0]["seed"] = serde_json::json!(1);
    std::fs::create_dir(c.path("m")).unwrap();
    std::fs::write(c.path("m/runs.json"), serde_json::to_string(&good).unwrap()).unwrap();
    c.refused(
        &["sweep", "--merge", "m/runs.json", "--out", "m"],
        &["--out", "runs.json", "reads"],
    );
}

/// The stderr of a `run` of the case's scenario, which must succeed.
fn stderr_of_run(c: &Case) -> String {
    let out = c.output(&["run", "s.toml", "--no-record", "--quiet"]);
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    assert_eq!(out.status.code(), Some(0), "{stderr}");
    stderr
}

/// A policy file whose training config cannot be read still runs, but the
/// run says that the avoidance's schedule re-entry is off; with a readable
/// one it says nothing of it.
#[test]
fn a_policy_without_a_readable_schedule_runs_with_a_note() {
    let note = "do not re-enter its schedule";
    assert!(!stderr_of_run(&Case::new()).contains(note));
    let c = Case::new();
    c.edit_policy(|v| v["meta"]["train_config_toml"] = serde_json::json!("not toml ["));
    let stderr = stderr_of_run(&c);
    assert!(
        stderr.contains(note) && stderr.contains("p.json"),
        "{stderr}"
    );
}

/// A policy aiming elsewhere is refused whatever the success radius (a
/// radius of 20 m passed one steering 15 m off), and obstacles out of the
/// robots' height, which every layer would take as walls, are refused.
#[test]
fn a_policy_for_another_target_and_obstacles_out_of_reach_are_refused() {
    let c = Case::new();
    c.edit("s.toml", "mean_m = [0.0, 0.0]", "mean_m = [15.0, 0.0]")
        .edit(
            "s.toml",
            "success_radius_m = 1.0",
            "success_radius_m = 20.0",
        );
    c.refused(&RUN, &["p.json", "steers to", "15.000 m apart", "0.447 m"]);
    // Within a metre but two stds off: the old bar (the radius) passed it.
    let c = Case::new();
    c.edit("s.toml", "mean_m = [0.0, 0.0]", "mean_m = [0.9, 0.0]");
    c.refused(&RUN, &["p.json", "steers to", "0.900 m apart"]);
    for z in ["10.0", "-5.0"] {
        let c = Case::new();
        c.edit(
            "s.toml",
            "position_m = [3.0, 3.0, 0.5]",
            &format!("position_m = [3.0, 3.0, {z}]"),
        );
        c.refused(
            &RUN,
            &["s.toml", "obstacles[0].position_m", "robots' height"],
        );
        c.refused(
            &["train", "--scenario", "s.toml", "--print-config"],
            &["s.toml", "obstacles[0].position_m", "robots' height"],
        );
    }
}

/// A scenario whose target the policy was not trained for (another
/// covariance), whose target mean is closer to an obstacle than a robot's
/// footprint reaches, or that ends before the policy's horizon, runs with a
/// note saying so (a sweep, once per variant); the plain scenario gets only
/// the last.
#[test]
fn a_mismatched_or_cramped_target_runs_with_a_note() {
    let (covariance, cramped) = (
        "trained to end with the covariance",
        "may not be able to stop",
    );
    let plain = stderr_of_run(&Case::new());
    assert!(
        !plain.contains(covariance) && !plain.contains(cramped),
        "{plain}"
    );
    // The case's 0.5 s end long before husky.json's 44 s horizon.
    let cut = "robots may still be on their way";
    assert!(plain.contains(cut) && plain.contains("44.0 s"), "{plain}");
    let edited = |from: &str, to: &str| {
        let c = Case::new();
        c.edit("s.toml", from, to);
        stderr_of_run(&c)
    };
    let whole = edited("duration_s = 0.5", "duration_s = 44.0");
    assert!(!whole.contains(cut), "{whole}");
    // A sweep gives each variant's notes once, naming its --set.
    let out = Case::new().output(&[
        "sweep",
        "s.toml",
        "--seeds",
        "2",
        "--set",
        "duration_s=0.5,44.0",
        "--out",
        "sw",
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    assert_eq!(out.status.code(), Some(0), "{stderr}");
    assert_eq!(stderr.matches(cut).count(), 1, "{stderr}");
    assert!(
        stderr.contains(&format!("{cut} (with --set duration_s=0.5)")),
        "{stderr}"
    );
    let stderr = edited("[[0.2, 0.0], [0.0, 0.2]]", "[[1.0, 0.6], [0.6, 0.5]]");
    assert!(
        stderr.contains(covariance) && stderr.contains("[[0.200, 0.000]"),
        "{stderr}"
    );
    // A ball of 0.5 m whose surface is 0.4 m from the target mean.
    let stderr = edited(
        "position_m = [3.0, 3.0, 0.5]",
        "position_m = [0.0, 0.9, 0.5]",
    );
    assert!(
        stderr.contains(cramped) && stderr.contains("0.400 m from obstacles[0]"),
        "{stderr}"
    );
}
