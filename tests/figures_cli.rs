//! `husky-sim figures`: the paper's figures from the shipped configs. Here
//! with two epochs per training: every figure and number must be written,
//! the curves must hold the evaluated epochs, and bad arguments must fail.

use std::path::PathBuf;
use std::process::{Command, Output};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn husky_sim(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_husky-sim"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn figures_1_and_4_are_drawn_with_their_numbers() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("figs");
    let configs = root().join("scenarios");
    let policy = root().join("assets/policies/notebook_obstacle.json");
    let figures = |which: &[&str]| {
        let paths = [&out, &configs, &policy].map(|p| p.to_str().unwrap().to_string());
        let mut args = vec!["figures"];
        args.extend(which);
        args.extend([
            "--out",
            &paths[0],
            "--configs",
            &paths[1],
            "--policy",
            &paths[2],
        ]);
        husky_sim(&args)
    };
    let r = figures(&["1", "4", "--epochs", "2"]);
    let stderr = String::from_utf8_lossy(&r.stderr);
    assert!(r.status.success(), "{stderr}");
    for png in [
        "fig1_clouds.png",
        "fig4a_unicycle_kl_by_n.png",
        "fig4b_unicycle_kl_by_m.png",
    ] {
        let bytes = std::fs::read(out.join(png)).unwrap();
        assert!(bytes.starts_with(b"\x89PNG"), "{png} is not a PNG");
    }
    assert!(
        !out.join("fig3a_five_d_kl_m2000.png").exists(),
        "figure 3 not asked for"
    );
    let numbers: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("figures.json")).unwrap()).unwrap();
    // Figure 1 is the shipped policy's evaluation: its stored figure comes back.
    let f1 = &numbers["figure_1"];
    let stored: serde_json::Value =
        serde_json::from_str::<serde_json::Value>(&std::fs::read_to_string(&policy).unwrap())
            .unwrap()["meta"]["metrics"]["eval"]
            .clone();
    let (now, then) = (
        f1["mean_xy_distance"].as_f64().unwrap(),
        stored["mean_xy_distance"].as_f64().unwrap(),
    );
    assert!(
        now < 0.45 && (now - then).abs() < 0.05,
        "figure 1 distance {now} (stored {then})"
    );
    // Figure 4: five trainings (N = 2, 10, 40 at the base M; M = 100, 300 at N = 10).
    let runs = numbers["figure_4"].as_array().unwrap();
    let variants: Vec<(u64, u64)> = runs
        .iter()
        .map(|r| {
            (
                r["samples"].as_u64().unwrap(),
                r["instances"].as_u64().unwrap(),
            )
        })
        .collect();
    assert_eq!(
        variants,
        [(1000, 2), (1000, 10), (1000, 40), (100, 10), (300, 10)]
    );
    for r in runs {
        let epochs: Vec<u64> = r["test_kl"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p[0].as_u64().unwrap())
            .collect();
        assert_eq!(epochs, [1, 2], "{r}");
        let floor = r["test_kl_floor"].as_f64().unwrap();
        // Two epochs leave the test states far from p_target: far above the floor.
        for p in r["test_kl"].as_array().unwrap() {
            let kl = p[1].as_f64().unwrap();
            assert!(
                kl.is_finite() && kl > 10.0 * floor,
                "KL {kl}, floor {floor}"
            );
        }
        assert!(floor > 0.0 && floor < 1.0, "floor {floor}");
        assert_eq!(r["cost"].as_array().unwrap().len(), 2);
    }
    // Redrawing figure 1 alone keeps figure 4's numbers.
    let r = figures(&["1"]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let again: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("figures.json")).unwrap()).unwrap();
    assert_eq!(again["figure_4"], numbers["figure_4"]);
    assert!(again["figure_1"].is_object());
}

#[test]
fn figures_refuse_bad_arguments() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("figs");
    let r = husky_sim(&["figures", "2", "--out", out.to_str().unwrap()]);
    assert_eq!(
        r.status.code(),
        Some(2),
        "figure 2 is not one of the paper's redrawn"
    );
    let missing = dir.path().join("none.json");
    let r = husky_sim(&[
        "figures",
        "1",
        "--policy",
        missing.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("none.json"), "{stderr}");
    let r = husky_sim(&[
        "figures",
        "4",
        "--epochs",
        "0",
        "--out",
        out.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("--epochs"), "{stderr}");
    assert!(!out.join("figures.json").exists());
}
