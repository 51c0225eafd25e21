//! Guards `[obstacles_from]`: a training config takes its obstacles from the
//! scenario the policy will drive, each footprint grown by `inflate_m`, so the
//! two lists cannot drift apart and the grown shapes really cover the margin.

use husky_sim::config::load_toml;
use husky_sim::config::scenario::{footprint_distance, ScenarioFile};
use husky_sim::config::train::TrainConfig;
use std::path::Path;

#[test]
fn shipped_obstacle_config_covers_every_scenario_footprint_by_its_margin() {
    let config = TrainConfig::load(Path::new("scenarios/train_husky_obstacles.toml")).unwrap();
    let scenario: ScenarioFile = load_toml(Path::new("scenarios/obstacles.toml")).unwrap();
    assert_eq!(config.obstacles.len(), scenario.obstacles.len());
    assert!(config.obstacles_from.is_none(), "resolved on load");
    let margin = 0.9;
    // A grid over the field: a point within the margin of a footprint must be
    // blocked; one farther than margin·√2 (a grown rectangle's corner) must not.
    let (mut near, mut far) = (0, 0);
    for i in -200..=200 {
        for j in -200..=200 {
            let (x, y) = (i as f64 * 0.1, j as f64 * 0.1);
            let d = scenario
                .obstacles
                .iter()
                .map(|o| footprint_distance(o, x, y))
                .fold(f64::INFINITY, f64::min);
            let blocked = config.obstacles.iter().any(|o| o.contains(x, y));
            if d <= margin - 1e-3 {
                near += 1;
                assert!(blocked, "({x}, {y}) is {d:.3} m from a footprint but free");
            } else if d >= margin * std::f64::consts::SQRT_2 + 1e-3 {
                far += 1;
                assert!(
                    !blocked,
                    "({x}, {y}) is {d:.3} m from every footprint but blocked"
                );
            }
        }
    }
    assert!(
        near > 2_500 && far > 120_000,
        "grid reached both sides: {near} {far}"
    );
}

#[test]
fn stored_config_lists_the_obstacles_and_reparses_identically() {
    let config = TrainConfig::load(Path::new("scenarios/train_husky_obstacles.toml")).unwrap();
    let text = toml::to_string(&config).unwrap();
    assert!(!text.contains("obstacles_from"), "{text}");
    let again = TrainConfig::from_toml_str(&text, Path::new("stored.toml")).unwrap();
    assert_eq!(again, config);
}

#[test]
fn bad_obstacles_from_names_the_field() {
    // A copy of the config beside copies of the scenarios its path names.
    let dir = tempfile::tempdir().unwrap();
    for name in ["obstacles.toml", "four_husky.toml"] {
        std::fs::copy(Path::new("scenarios").join(name), dir.path().join(name)).unwrap();
    }
    let base = std::fs::read_to_string("scenarios/train_husky_obstacles.toml").unwrap();
    for (edit, from, to, needle) in [
        (
            "missing",
            "scenario = \"obstacles.toml\"",
            "scenario = \"nowhere.toml\"",
            "obstacles_from.scenario",
        ),
        (
            "no_obstacles",
            "scenario = \"obstacles.toml\"",
            "scenario = \"four_husky.toml\"",
            "obstacles_from.scenario",
        ),
        (
            "negative",
            "inflate_m = 0.9",
            "inflate_m = -0.5",
            "obstacles_from.inflate_m",
        ),
    ] {
        assert!(base.contains(from), "fixture edit {edit}");
        let path = dir.path().join(format!("_test_{edit}.toml"));
        std::fs::write(&path, base.replacen(from, to, 1)).unwrap();
        let err = TrainConfig::load(&path)
            .map(|_| ())
            .unwrap_err()
            .to_string();
        assert!(err.contains(needle), "{edit}: {err}");
        assert!(err.contains(&format!("_test_{edit}.toml")), "{edit}: {err}");
    }
}
