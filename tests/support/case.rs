//! The CLI-input fixture: a fresh directory holding a valid scenario
//! (`s.toml`), its URDF (`husky.urdf`), a policy (`p.json`) and a training
//! config (`t.toml`), into which a test breaks one thing and runs the real
//! binary.

use std::path::{Path, PathBuf};
use std::process::Command;

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

pub const SCENARIO: &str = r#"name = "bad"
duration_s = 0.5
control_rate_hz = 20.0
seed = 1

[world]
robot_collisions = false

[robot]
urdf = "husky.urdf"
max_speed_mps = 1.0
max_yaw_rate_rps = 2.0

[fleet]
count = 2
uniform = { x_m = [-5.0, 5.0], y_m = [-5.0, 5.0] }

[policy]
file = "p.json"

[target]
mean_m = [0.0, 0.0]
covariance_m2 = [[0.2, 0.0], [0.0, 0.2]]
success_radius_m = 1.0

[[obstacles]]
name = "rock"
shape = "ball"
radius_m = 0.5
position_m = [3.0, 3.0, 0.5]

[output]
dir = "o"
"#;

pub struct Case {
    dir: tempfile::TempDir,
}

impl Case {
    pub fn new() -> Self {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        std::fs::write(d.join("s.toml"), SCENARIO).unwrap();
        std::fs::copy(root().join("assets/husky/husky.urdf"), d.join("husky.urdf")).unwrap();
        std::fs::copy(root().join("assets/policies/husky.json"), d.join("p.json")).unwrap();
        let train = std::fs::read_to_string(root().join("scenarios/train_notebook.toml"))
            .unwrap()
            .replace("assets/policies/notebook.json", "tp.json")
            .replace("out/train_notebook", "to");
        std::fs::write(d.join("t.toml"), train).unwrap();
        Self { dir }
    }

    pub fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }

    /// Replace `from` by `to` in file `name` (which must contain it).
    pub fn edit(&self, name: &str, from: &str, to: &str) -> &Self {
        let text = std::fs::read_to_string(self.path(name)).unwrap();
        assert!(text.contains(from), "{name} lacks {from:?}");
        std::fs::write(self.path(name), text.replacen(from, to, 1)).unwrap();
        self
    }

    /// Edit the policy's JSON.
    pub fn edit_policy(&self, edit: impl FnOnce(&mut serde_json::Value)) -> &Self {
        let mut v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(self.path("p.json")).unwrap()).unwrap();
        edit(&mut v);
        std::fs::write(self.path("p.json"), serde_json::to_string(&v).unwrap()).unwrap();
        self
    }

    pub fn listing(&self) -> Vec<(String, Vec<u8>)> {
        fn walk(dir: &Path, base: &Path, out: &mut Vec<(String, Vec<u8>)>) {
            for e in std::fs::read_dir(dir).unwrap() {
                let p = e.unwrap().path();
                let name = p.strip_prefix(base).unwrap().display().to_string();
                if p.is_dir() {
                    out.push((name + "/", Vec::new()));
                    walk(&p, base, out);
                } else {
                    out.push((name, std::fs::read(&p).unwrap()));
                }
            }
        }
        let mut out = Vec::new();
        walk(self.dir.path(), self.dir.path(), &mut out);
        out.sort();
        out
    }

    /// Run `husky-sim args…` in the case directory.
    pub fn output(&self, args: &[&str]) -> std::process::Output {
        Command::new(env!("CARGO_BIN_EXE_husky-sim"))
            .current_dir(self.dir.path())
            .args(args)
            .output()
            .unwrap()
    }

    /// Run `husky-sim args…` in the case directory: exit 2, no panic, a
    /// message with every needle, and the directory exactly as before.
    pub fn refused(&self, args: &[&str], needles: &[&str]) {
        let before = self.listing();
        let out = self.output(args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "husky-sim {args:?}: {stderr}");
        assert!(
            !stderr.contains("panicked"),
            "husky-sim {args:?} panicked: {stderr}"
        );
        for n in needles {
            assert!(
                stderr.contains(n),
                "husky-sim {args:?}: the message lacks {n:?}: {stderr}"
            );
        }
        let after = self.listing();
        let changed: Vec<&String> = after
            .iter()
            .filter(|e| !before.contains(e))
            .map(|(n, _)| n)
            .collect();
        assert!(changed.is_empty(), "husky-sim {args:?} left {changed:?}");
    }
}
