//! Shared helpers of the recording tests: a synthetic run (scene + frames, no
//! physics), and the rerun 0.36 Python SDK / CLI used to read recordings back.

use husky_sim::sim::observe::{
    ObstacleInfo, PlacedShape, Pose3, RobotFrame, RobotGeometry, RunEvent, RunObserver, SceneInfo,
    TickFrame, UnicycleState, VisualShape,
};
use std::path::{Path, PathBuf};
use std::process::Command;

/// The Python that has `rerun` (rerun-sdk 0.36 from tests/py/requirements.txt).
pub struct Rerun {
    pub python: String,
}

impl Rerun {
    /// Find the rerun SDK/CLI (the independent second reader beside
    /// `support::rrd`), or return `None` after a visible skip notice; with
    /// `HUSKY_SIM_REQUIRE_RERUN` set (CI), panic instead.
    pub fn find() -> Option<Rerun> {
        let python = std::env::var("HUSKY_SIM_PYTHON").unwrap_or_else(|_| "python3".into());
        let probe = Command::new(&python)
            .args([
                "-c",
                "import rerun, rerun.server, sys; v = rerun.__version__; \
                 sys.exit(0 if v.startswith('0.36.') else 3)",
            ])
            .output();
        let cli = Command::new(&python)
            .args(["-m", "rerun", "--version"])
            .output();
        let ok = matches!(&probe, Ok(o) if o.status.success())
            && matches!(&cli, Ok(o) if o.status.success());
        if ok {
            return Some(Rerun { python });
        }
        let why = format!(
            "rerun 0.36 Python SDK/CLI not usable with `{python}` \
             (probe: {:?}); install it with `pip install -r tests/py/requirements.txt`",
            probe.map(|o| String::from_utf8_lossy(&o.stderr).into_owned())
        );
        if super::env_flag("HUSKY_SIM_REQUIRE_RERUN") {
            panic!("HUSKY_SIM_REQUIRE_RERUN is set but {why}");
        }
        super::notice(
            "rerun Python read-back",
            &format!(
                "SKIPPED (the Rust decoder checked the recording): {why} \
                 (set HUSKY_SIM_REQUIRE_RERUN=1 to make this a failure)"
            ),
        );
        None
    }

    /// `rerun <args…>` (via `python -m rerun`); returns (success, stdout + stderr).
    pub fn cli(&self, args: &[&str]) -> (bool, String) {
        let out = Command::new(&self.python)
            .args(["-m", "rerun"])
            .args(args)
            .output()
            .expect("running python -m rerun");
        let text = format!(
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        (out.status.success(), text)
    }

    /// `rerun rrd verify FILE` must succeed.
    pub fn verify(&self, rrd: &Path) {
        let (ok, text) = self.cli(&["rrd", "verify", rrd.to_str().unwrap()]);
        assert!(ok, "rerun rrd verify {} failed:\n{text}", rrd.display());
    }

    /// Run `tests/py/<script> args…`; panics with its output if it fails.
    pub fn script(&self, script: &str, args: &[&Path]) -> String {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/py")
            .join(script);
        let out = Command::new(&self.python)
            .arg(&path)
            .args(args)
            .output()
            .expect("running the python check");
        let text = format!(
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(out.status.success(), "{script} failed:\n{text}");
        text
    }
}

fn cyl_wheel(name: &str, x: f64, y: f64) -> (String, PlacedShape, Pose3) {
    // Cylinder along local Z turned to lie along the axle (Y): 90° about X.
    let s = std::f64::consts::FRAC_1_SQRT_2;
    (
        name.to_owned(),
        PlacedShape {
            shape: VisualShape::Cylinder {
                radius: 0.1651,
                half_height: 0.05715,
            },
            pose: Pose3 {
                translation: [0.0; 3],
                rotation_xyzw: [s, 0.0, 0.0, s],
            },
        },
        Pose3 {
            translation: [x, y, 0.03282],
            rotation_xyzw: [0.0, 0.0, 0.0, 1.0],
        },
    )
}

/// A Husky-like scene with `n` robots, every obstacle kind, and `ticks` ticks.
pub fn scene(n: usize, rate_hz: f64, ticks: u64) -> SceneInfo {
    SceneInfo {
        name: "synthetic".into(),
        robot_names: (0..n).map(|i| format!("husky_{i}")).collect(),
        robot_geometry: RobotGeometry {
            chassis: vec![PlacedShape {
                shape: VisualShape::Cuboid {
                    half_extents: [0.4937, 0.28545, 0.12375],
                },
                pose: Pose3 {
                    translation: [0.0, 0.0, 0.06],
                    rotation_xyzw: [0.0, 0.0, 0.0, 1.0],
                },
            }],
            wheels: vec![
                cyl_wheel("front_left_wheel", 0.256, 0.2854),
                cyl_wheel("front_right_wheel", 0.256, -0.2854),
                cyl_wheel("rear_left_wheel", -0.256, 0.2854),
                cyl_wheel("rear_right_wheel", -0.256, -0.2854),
            ],
        },
        obstacles: vec![
            ObstacleInfo {
                name: "wall".into(),
                placed: PlacedShape {
                    shape: VisualShape::Cuboid {
                        half_extents: [2.0, 0.2, 0.5],
                    },
                    pose: Pose3 {
                        translation: [5.0, 5.0, 0.5],
                        rotation_xyzw: [0.0, 0.0, 0.3826834, 0.9238795],
                    },
                },
            },
            ObstacleInfo {
                name: "rock".into(),
                placed: PlacedShape {
                    shape: VisualShape::Ball { radius: 0.7 },
                    pose: Pose3 {
                        translation: [-6.0, 3.0, 0.7],
                        rotation_xyzw: [0.0, 0.0, 0.0, 1.0],
                    },
                },
            },
            ObstacleInfo {
                name: "pillar".into(),
                placed: PlacedShape {
                    shape: VisualShape::Cylinder {
                        radius: 0.5,
                        half_height: 1.0,
                    },
                    pose: Pose3 {
                        translation: [3.0, -7.0, 1.0],
                        rotation_xyzw: [0.0, 0.0, 0.0, 1.0],
                    },
                },
            },
            ObstacleInfo {
                name: "block/L".into(), // a '/' must not create a sub-entity
                placed: PlacedShape {
                    shape: VisualShape::ConvexPrism {
                        points: vec![[0.0, 0.0], [2.0, 0.0], [2.5, 1.0], [0.5, 1.5]],
                        half_height: 0.4,
                    },
                    pose: Pose3 {
                        translation: [-5.0, -5.0, 0.4],
                        rotation_xyzw: [0.0, 0.0, 0.0, 1.0],
                    },
                },
            },
        ],
        target_xy: [0.0, 0.0],
        success_radius: 0.5,
        ground_half_extent: 25.0,
        control_rate_hz: rate_hz,
        ticks,
        slide_filter: true,
        separation: true,
        avoidance: true,
    }
}

/// Robot `i` at tick `k`: a spiral towards the origin (deterministic).
pub fn robot_frame(i: usize, k: u64, rate_hz: f64) -> RobotFrame {
    let t = k as f64 / rate_hz;
    let a0 = i as f64 * 1.7;
    let r = 15.0 * (-0.05 * t).exp() + 0.1 * i as f64;
    let a = a0 + 0.3 * t;
    let (x, y) = (r * a.cos(), r * a.sin());
    let yaw = a + std::f64::consts::FRAC_PI_2;
    RobotFrame {
        base: Pose3 {
            translation: [x, y, 0.1 + 0.001 * i as f64],
            rotation_xyzw: [0.0, 0.0, (0.5 * yaw).sin(), (0.5 * yaw).cos()],
        },
        wheel_angles: [t * 3.0, t * 3.1, t * 3.0, t * 3.1],
        cmd_v: 0.5 + 0.01 * i as f64,
        cmd_omega: 0.3,
        policy_cmd_v: 0.5 + 0.01 * i as f64,
        wheel_speeds: [3.0, 3.1, 3.0, 3.1],
        distance_to_target: x.hypot(y),
        // The slide filter acts on every robot for one tick in seven.
        filtered: (k + i as u64).is_multiple_of(7),
        speed_reversals: (k / 50) as u32,
        // The separation layer on one tick in five; no robot contacts.
        separated: (k + i as u64).is_multiple_of(5),
        // The obstacle avoidance on one tick in three, following on one in six.
        avoided: (k + i as u64).is_multiple_of(3),
        following: (k + i as u64).is_multiple_of(6),
        waiting: false,
        touching_robot: false,
    }
}

/// The kinematic unicycle of robot `i` at tick `k`.
pub fn kin_state(i: usize, k: u64, rate_hz: f64) -> UnicycleState {
    let f = robot_frame(i, k, rate_hz);
    UnicycleState {
        x: 0.9 * f.base.translation[0],
        y: 0.9 * f.base.translation[1],
        theta: 0.0,
    }
}

/// The re-centring offset (m) fed at tick `k`.
pub fn synthetic_offset(k: u64) -> [f64; 2] {
    [0.01 * k as f64, -0.005 * k as f64]
}

/// What a synthetic run fed to the observer.
pub struct Fed {
    pub last: Vec<RobotFrame>,
    pub last_tick: u64,
}

/// Drive `obs` through `on_start` and ticks 1..=`ticks_fed` of `scene`, with
/// some events; does not call `on_finish`.
pub fn feed(obs: &mut dyn RunObserver, scene: &SceneInfo, ticks_fed: u64) -> Fed {
    let n = scene.robot_names.len();
    let rate = scene.control_rate_hz;
    let frames = |k: u64| -> (Vec<RobotFrame>, Vec<UnicycleState>) {
        (
            (0..n).map(|i| robot_frame(i, k, rate)).collect(),
            (0..n).map(|i| kin_state(i, k, rate)).collect(),
        )
    };
    let (r0, k0) = frames(0);
    obs.on_start(
        scene,
        &TickFrame {
            tick: 0,
            time_s: 0.0,
            robots: &r0,
            kinematic: &k0,
            recentre_offset_m: Some(synthetic_offset(0)),
            slots: None,
        },
    )
    .expect("on_start");
    let mut last = r0;
    for k in 1..=ticks_fed {
        let (r, kin) = frames(k);
        let time_s = k as f64 / rate;
        obs.on_tick(&TickFrame {
            tick: k,
            time_s,
            robots: &r,
            kinematic: &kin,
            recentre_offset_m: Some(synthetic_offset(k)),
            slots: None,
        })
        .expect("on_tick");
        if k == 10 {
            obs.on_event(
                &RunEvent::ObstacleContact {
                    robot: 0,
                    obstacle: "wall".into(),
                    time_s,
                },
                scene,
            )
            .expect("event");
        }
        if k == 20 {
            obs.on_event(&RunEvent::EnteredSuccessRadius { robot: 1, time_s }, scene)
                .expect("event");
            obs.on_event(&RunEvent::TippedOver { robot: 99, time_s }, scene)
                .expect("event with an out-of-range robot index");
        }
        last = r;
    }
    Fed {
        last,
        last_tick: ticks_fed,
    }
}

/// The expectations file for tests/py/check_run_rrd.py.
pub fn expected_json(scene: &SceneInfo, fed: &Fed, out: &Path) -> PathBuf {
    let names = &scene.robot_names;
    let mut entities: Vec<String> = vec![
        "/world".into(),
        "/world/ground".into(),
        "/world/target/pole".into(),
        "/world/target/success_radius".into(),
        "/world/trajectories".into(),
        "/world/kinematic".into(),
        "/plots/distance".into(),
        "/plots/distance_kinematic".into(),
        "/plots/cmd_v".into(),
        "/plots/cmd_omega".into(),
        "/plots/wheel_speed".into(),
        "/plots/recentre_offset".into(),
        "/events".into(),
        "/world/obstacles/wall".into(),
        "/world/obstacles/rock".into(),
        "/world/obstacles/pillar".into(),
        "/world/obstacles/block\\/L".into(),
    ];
    for n in names {
        entities.push(format!("/world/{n}"));
        entities.push(format!("/world/{n}/chassis"));
        for (w, _, _) in &scene.robot_geometry.wheels {
            entities.push(format!("/world/{n}/{w}"));
            entities.push(format!("/world/{n}/{w}/spin"));
        }
    }
    let pos: serde_json::Map<String, serde_json::Value> = names
        .iter()
        .zip(&fed.last)
        .map(|(n, f)| (n.clone(), serde_json::json!(f.base.translation)))
        .collect();
    let dist: serde_json::Map<String, serde_json::Value> = names
        .iter()
        .zip(&fed.last)
        .map(|(n, f)| (n.clone(), serde_json::json!(f.distance_to_target)))
        .collect();
    let v = serde_json::json!({
        "robots": names,
        "final_position": pos,
        "final_distance": dist,
        "control_ticks": fed.last_tick,
        "last_tick": fed.last_tick,
        "control_rate_hz": scene.control_rate_hz,
        "kinematic": true,
        "entities": entities,
        "position_tol_m": 1e-3,
        "final_scalars": [
            {"plot": "/plots/recentre_offset", "last": synthetic_offset(fed.last_tick)}
        ],
    });
    let p = out.join("expected.json");
    std::fs::write(&p, serde_json::to_vec_pretty(&v).unwrap()).unwrap();
    p
}
