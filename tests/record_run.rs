//! RunRecorder, driven by a synthetic run (fabricated scene and frames), read
//! back with the real rerun 0.36 Python SDK and CLI.

mod support;

use husky_sim::record::{open_run_recorder, RecordTarget};
use husky_sim::sim::observe::{RunObserver, TickFrame};
use support::record::{expected_json, feed, scene, Rerun};

#[test]
fn full_run_reads_back_with_expected_paths_positions_and_tick_count() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("out/synthetic.rrd");
    // 10 s at 20 Hz: 200 control ticks (duration × control rate).
    let sc = scene(4, 20.0, 200);
    let mut rec = open_run_recorder(&RecordTarget::File(rrd.clone()), &sc.name)
        .unwrap()
        .expect("a file target records");
    // Several chunks, and a partial last one.
    rec.set_chunk_rows(64);
    let temp = rec.temp_file().unwrap().to_path_buf();
    let fed = feed(&mut rec, &sc, sc.ticks);
    assert!(temp.exists(), "written to the temporary name while running");
    assert!(
        !rrd.exists(),
        "nothing under the final name before on_finish"
    );
    assert_eq!(rec.rows_recorded(), sc.ticks + 1);
    rec.on_finish().unwrap();
    assert!(rrd.exists(), "renamed to the final name by on_finish");
    assert!(!temp.exists(), "no temporary file left behind");
    // A second on_finish is harmless.
    rec.on_finish().unwrap();
    drop(rec);
    assert!(rrd.exists());

    let needles = [
        "/viewport",
        "VisibleTimeRanges",
        "EyeControls3D",
        "TimeAxis",
        "/world/husky_3/rear_right_wheel",
        "/world/husky_3/rear_right_wheel/spin",
    ];
    let names = support::rrd::Recording::read(&rrd).names();
    for needle in needles {
        assert!(
            names.iter().any(|n| n.contains(needle)),
            "the recording lacks {needle}: {names:?}"
        );
    }
    let exp = expected_json(&sc, &fed, dir.path());
    support::rrd::assert_run(&rrd, &exp);
    if let Some(rr) = Rerun::find() {
        rr.verify(&rrd);
        let (ok, stats) = rr.cli(&["rrd", "stats", rrd.to_str().unwrap()]);
        assert!(ok, "rerun rrd stats failed:\n{stats}");
        for needle in needles {
            assert!(stats.contains(needle), "rrd stats lacks {needle}:\n{stats}");
        }
        println!("{}", rr.script("check_run_rrd.py", &[&rrd, &exp]));
    }
}

#[test]
fn interrupted_run_is_finalised_and_opens() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("interrupted.rrd");
    // Planned 400 ticks; "SIGINT" after 123: the runner then calls on_finish.
    let sc = scene(3, 40.0, 400);
    let mut rec = open_run_recorder(&RecordTarget::File(rrd.clone()), &sc.name)
        .unwrap()
        .unwrap();
    let fed = feed(&mut rec, &sc, 123);
    rec.on_finish().unwrap();
    assert!(rrd.exists());

    let exp = expected_json(&sc, &fed, dir.path());
    support::rrd::assert_run(&rrd, &exp);
    if let Some(rr) = Rerun::find() {
        rr.verify(&rrd);
        rr.script("check_run_rrd.py", &[&rrd, &exp]);
    }
}

#[test]
fn dropped_without_finish_leaves_no_file() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("err.rrd");
    let sc = scene(2, 20.0, 100);
    let mut rec = open_run_recorder(&RecordTarget::File(rrd.clone()), &sc.name)
        .unwrap()
        .unwrap();
    let temp = rec.temp_file().unwrap().to_path_buf();
    feed(&mut rec, &sc, 30);
    drop(rec); // an error path: on_finish never called
    assert!(!rrd.exists(), "no partial recording under the final name");
    assert!(!temp.exists(), "temporary file removed");
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}

#[test]
fn a_previous_good_recording_survives_a_failed_run() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("keep.rrd");
    std::fs::write(&rrd, b"previous").unwrap();
    let sc = scene(1, 20.0, 10);
    let mut rec = open_run_recorder(&RecordTarget::File(rrd.clone()), &sc.name)
        .unwrap()
        .unwrap();
    feed(&mut rec, &sc, 5);
    drop(rec);
    assert_eq!(std::fs::read(&rrd).unwrap(), b"previous");
}

#[test]
fn bad_frames_are_errors_not_panics() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("bad.rrd");
    let sc = scene(2, 20.0, 10);
    let mut rec = open_run_recorder(&RecordTarget::File(rrd.clone()), &sc.name)
        .unwrap()
        .unwrap();
    // on_tick before on_start.
    let one = [support::record::robot_frame(0, 1, 20.0)];
    let frame = TickFrame {
        tick: 1,
        time_s: 0.05,
        robots: &one,
        kinematic: &[],
        recentre_offset_m: None,
        slots: None,
    };
    assert!(rec.on_tick(&frame).is_err());
    feed(&mut rec, &sc, 2);
    // Wrong number of robots.
    let err = rec.on_tick(&frame).unwrap_err().to_string();
    assert!(err.contains("1 robots") && err.contains("has 2"), "{err}");
    rec.on_finish().unwrap();
    assert!(rrd.exists());
}

#[test]
fn off_target_records_nothing() {
    assert!(open_run_recorder(&RecordTarget::Off, "x")
        .unwrap()
        .is_none());
}

#[test]
fn unwritable_path_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("a_file");
    std::fs::write(&file, b"").unwrap();
    // The parent "directory" is a regular file.
    let err = open_run_recorder(&RecordTarget::File(file.join("x.rrd")), "x")
        .err()
        .expect("cannot create a file under a regular file")
        .to_string();
    assert!(err.contains("a_file"), "{err}");
}
