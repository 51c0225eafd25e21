//! Shared by the training tests: a small, fast training config.

use husky_sim::config::train::TrainConfig;
use std::path::Path;

/// The notebook set-up shrunk to run in about a second: M = 200, a 32-16
/// network, 40 epochs, control bounds of 3.
pub fn short() -> TrainConfig {
    let mut c = TrainConfig::notebook_unicycle("short", 200, &[32, 16], 40);
    c.seed = 5;
    c.policy.control_bounds = Some(vec![3.0, 3.0]);
    c.checked(Path::new("short.toml"))
        .expect("valid short config")
}

/// [`short`] as a TOML file's text, for the CLI and for edits of the text.
pub fn short_toml() -> String {
    toml::to_string(&short()).expect("serialisable")
}
