//! TrainRecorder, read back with the real rerun 0.36 Python SDK.

mod support;

use husky_sim::record::TrainRecorder;
use support::record::Rerun;

fn cloud(seed: usize, m: usize, dim: usize) -> Vec<f32> {
    (0..m * dim)
        .map(|j| (((j * 7919 + seed * 104_729) % 1000) as f32 / 100.0) - 5.0)
        .collect()
}

fn as_points(v: &[f32], dim: usize) -> Vec<[f32; 3]> {
    v.chunks_exact(dim)
        .map(|c| {
            let mut p = [0.0; 3];
            for (k, x) in c.iter().take(3).enumerate() {
                p[k] = *x;
            }
            p
        })
        .collect()
}

#[test]
fn training_recording_reads_back() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("train.rrd");
    let mut rec = TrainRecorder::open(&rrd).unwrap();
    assert!(!rrd.exists());
    let epochs: Vec<usize> = (0..30).collect();
    let mut clouds = serde_json::Map::new();
    let mut last_cost = 0.0;
    let mut last_kl = vec![];
    for &e in &epochs {
        last_cost = 10.0 / (1.0 + e as f64);
        last_kl = (0..5).map(|i| last_cost * (i + 1) as f64 * 0.1).collect();
        rec.log_epoch(e, last_cost, &last_kl).unwrap();
        if e % 10 == 0 {
            // A 3-D state (unicycle x, y, θ) and a 5-D one (first three coordinates).
            for (inst, dim) in [(0usize, 3usize), (4, 5)] {
                let f = cloud(e + inst, 50, dim);
                let r = cloud(e + inst + 1000, 50, dim);
                rec.log_clouds(e, inst, 0.1 * inst as f64, &f, &r, dim)
                    .unwrap();
                clouds.insert(
                    format!("clouds/instance_{inst:02}"),
                    serde_json::json!({
                        "epoch": e,
                        "forward": as_points(&f, dim),
                        "reverse": as_points(&r, dim),
                    }),
                );
            }
            // 2-D states get z = 0.
            let f = cloud(e + 7, 20, 2);
            let r = cloud(e + 8, 20, 2);
            rec.log_clouds(e, 7, 0.7, &f, &r, 2).unwrap();
            clouds.insert(
                "clouds/instance_07".into(),
                serde_json::json!({"epoch": e, "forward": as_points(&f, 2), "reverse": as_points(&r, 2)}),
            );
        }
    }
    // Bad input is an error, not a panic.
    assert!(rec.log_clouds(0, 0, 0.0, &[1.0, 2.0], &[], 0).is_err());
    assert!(rec.log_clouds(0, 0, 0.0, &[1.0, 2.0], &[], 3).is_err());
    rec.finish().unwrap();
    assert!(rrd.exists());
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        1,
        "no temp file left"
    );

    let exp = dir.path().join("expected.json");
    std::fs::write(
        &exp,
        serde_json::to_vec(&serde_json::json!({
            "epochs": epochs,
            "last_cost": last_cost,
            "last_kl": last_kl,
            "clouds": clouds,
        }))
        .unwrap(),
    )
    .unwrap();
    support::rrd::assert_train(&rrd, &exp);
    if let Some(rr) = Rerun::find() {
        rr.verify(&rrd);
        println!("{}", rr.script("check_train_rrd.py", &[&rrd, &exp]));
    }
}

#[test]
fn training_recording_dropped_without_finish_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("t.rrd");
    let mut rec = TrainRecorder::open(&rrd).unwrap();
    rec.log_epoch(0, 1.0, &[0.5]).unwrap();
    drop(rec);
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}
