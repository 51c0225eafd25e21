//! The obstacle avoidance on layouts nobody tuned it on: eight seeded
//! random layouts of three to seven boxes and cylinders of random size,
//! place and turn between the fleet's start box and the target (the
//! random layouts of docs/fleets.md, drawn here in Rust), 16 robots that
//! cannot collide, 90 s. Every robot must get round them: none touches an
//! obstacle, tips or is stuck, and the fleet meets the success radius as
//! without obstacles (the same layouts in Python, 24 of them at seeds
//! 1-4: 1535 of 1536 robots within 1 m, none touching).

use husky_sim::config::scenario::Scenario;
use husky_sim::sim::runner::{self, RunOptions};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::fmt::Write;

/// Layout `k`'s `[[obstacles]]` tables: obstacles at x in (−8, 8) m and y
/// in (2.5, 8.5) m, each at least 2 m (beyond its extent) from the
/// target mean at the origin and clear of the start box above y = 10 m.
fn layout(k: u64) -> String {
    let mut rng = ChaCha8Rng::seed_from_u64(1000 + k);
    let count = rng.random_range(3..=7);
    let mut tables = String::new();
    let mut placed = 0;
    while placed < count {
        let (x, y) = (rng.random_range(-8.0..8.0), rng.random_range(2.5..8.5));
        let table = if rng.random_bool(0.5) {
            let (hx, hy): (f64, f64) = (rng.random_range(0.3..4.0), rng.random_range(0.3..1.0));
            let yaw: f64 = rng.random_range(-0.8..0.8);
            let extent = hx.hypot(hy);
            if f64::hypot(x, y) < extent + 2.0 || y + extent > 9.5 {
                continue;
            }
            format!(
                "shape = \"cuboid\"\nhalf_extents_m = [{hx:.3}, {hy:.3}, 0.5]\nposition_m = [{x:.3}, {y:.3}, 0.5]\nyaw_rad = {yaw:.3}\n"
            )
        } else {
            let radius: f64 = rng.random_range(0.3..1.2);
            if f64::hypot(x, y) < radius + 2.0 || y + radius > 9.5 {
                continue;
            }
            format!(
                "shape = \"cylinder\"\nradius_m = {radius:.3}\nhalf_height_m = 0.5\nposition_m = [{x:.3}, {y:.3}, 0.5]\n"
            )
        };
        write!(tables, "\n[[obstacles]]\n{table}").unwrap();
        placed += 1;
    }
    tables
}

/// Layout `k` in `dir`: `scenarios/doorway.toml`'s fleet, policy and
/// target (its start box above the obstacles' band, the target below), for
/// 90 s, the robots unable to collide, and the layout's obstacles instead
/// of the doorway.
fn scenario(dir: &std::path::Path, k: u64) -> Scenario {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("scenarios/doorway.toml")).unwrap();
    let mut file: toml::Table = text.parse().unwrap();
    file.insert("name".into(), format!("layout{k}").into());
    file.insert("duration_s".into(), 90.0.into());
    file["world"]["robot_collisions"] = false.into();
    let assets = root.join("assets");
    file["robot"]["urdf"] = assets.join("husky/husky.urdf").display().to_string().into();
    file["policy"]["file"] = assets
        .join("policies/husky_obstacles.json")
        .display()
        .to_string()
        .into();
    file.remove("separation");
    file.remove("obstacles");
    let text = toml::to_string(&file).unwrap() + &layout(k);
    let path = dir.join(format!("layout{k}.toml"));
    std::fs::write(&path, text).unwrap();
    Scenario::load(&path).unwrap()
}

#[test]
fn a_fleet_gets_round_random_layouts() {
    let dir = tempfile::tempdir().unwrap();
    let (mut within, mut robots) = (0.0, 0);
    for k in 0..8 {
        let s = scenario(dir.path(), k);
        let (mut setup, mut commander) = runner::prepare(&s, None).unwrap();
        let r = runner::run_loop(&mut setup, &mut commander, &mut [], RunOptions::default())
            .unwrap()
            .report;
        println!(
            "layout {k} ({} obstacles):\n{}",
            s.file.obstacles.len(),
            r.summary()
        );
        let f = &r.fleet;
        assert_eq!(f.robots_touching_obstacles, 0, "layout {k}");
        assert_eq!(f.drive.robots_stuck, 0, "layout {k}");
        assert_eq!(f.robots_tipped_over, 0, "layout {k}");
        within += f.physics.success_fraction * r.robots.len() as f64;
        robots += r.robots.len();
    }
    // p_target itself puts 0.918 of its mass within the 1 m radius; now
    // 0.930 (layout 4, seven obstacles, ends a median 1.05 m out: 7 of 16
    // within 1 m; the other seven layouts 16 of 16).
    let success = within / robots as f64;
    assert!(success >= 0.9, "{success:.3} of {robots} robots within 1 m");
}
