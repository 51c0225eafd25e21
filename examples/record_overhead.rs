//! What recording costs: a synthetic run of N robots × T ticks fed to a
//! [`RunRecorder`] writing a file, against the same loop without it.
//!
//! `cargo run --release --example record_overhead -- [ROBOTS] [TICKS] [RATE_HZ]`
//! (defaults 4, 2400, 40). Prints the recording time in total and per tick,
//! the file size, and the size per robot-minute of simulated time.

use husky_sim::record::{open_run_recorder, RecordTarget};
use husky_sim::sim::observe::{NullObserver, RobotFrame, RunObserver, SceneInfo, TickFrame};
use std::time::Instant;

/// The recording tests' synthetic run (scene and frames), shared.
#[path = "../tests/support/mod.rs"]
mod support;
use support::record::{kin_state, robot_frame, scene};

fn frames(
    n: usize,
    k: u64,
    rate: f64,
    robots: &mut [RobotFrame],
    kin: &mut [husky_sim::sim::observe::UnicycleState],
) {
    for i in 0..n {
        robots[i] = robot_frame(i, k, rate);
        kin[i] = kin_state(i, k, rate);
    }
}

fn drive(obs: &mut dyn RunObserver, sc: &SceneInfo) -> f64 {
    let n = sc.robot_names.len();
    let rate = sc.control_rate_hz;
    let mut robots: Vec<RobotFrame> = (0..n).map(|i| robot_frame(i, 0, rate)).collect();
    let mut kin: Vec<_> = (0..n).map(|i| kin_state(i, 0, rate)).collect();
    let start = Instant::now();
    frames(n, 0, rate, &mut robots, &mut kin);
    obs.on_start(
        sc,
        &TickFrame {
            tick: 0,
            time_s: 0.0,
            robots: &robots,
            kinematic: &kin,
            recentre_offset_m: None,
            slots: None,
        },
    )
    .unwrap();
    let t_start = start.elapsed().as_secs_f64();
    for k in 1..=sc.ticks {
        frames(n, k, rate, &mut robots, &mut kin);
        let f = TickFrame {
            tick: k,
            time_s: k as f64 / rate,
            robots: &robots,
            kinematic: &kin,
            recentre_offset_m: None,
            slots: None,
        };
        obs.on_tick(&f).unwrap();
    }
    let t_ticks = start.elapsed().as_secs_f64();
    obs.on_finish().unwrap();
    let t = start.elapsed().as_secs_f64();
    if std::env::var_os("TIMING").is_some() {
        eprintln!(
            "  on_start {:.1} ms, ticks {:.1} ms, on_finish {:.1} ms",
            t_start * 1e3,
            (t_ticks - t_start) * 1e3,
            (t - t_ticks) * 1e3
        );
    }
    t
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(4);
    let ticks: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(2400);
    let rate: f64 = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(40.0);
    let sc = scene(n, rate, ticks);
    let dir = std::env::temp_dir().join(format!("husky-sim-overhead-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("overhead.rrd");

    let base = drive(&mut NullObserver, &sc);
    let mut times = Vec::new();
    for _ in 0..3 {
        let mut rec = open_run_recorder(&RecordTarget::File(path.clone()), &sc.name)
            .unwrap()
            .unwrap();
        let t0 = Instant::now();
        let t = drive(&mut rec, &sc);
        drop(rec);
        times.push((t, t0.elapsed().as_secs_f64()));
    }
    times.sort_by(|a, b| a.1.total_cmp(&b.1));
    let (_, total) = times[1];
    let rec_s = total - base;
    let bytes = std::fs::metadata(&path).unwrap().len();
    let sim_min = ticks as f64 / rate / 60.0;
    println!(
        "robots {n}, ticks {ticks} at {rate} Hz ({:.1} s simulated)",
        ticks as f64 / rate
    );
    println!(
        "recording: {:.1} ms total (median of 3, incl. open/blueprint/flush/finalise), {:.1} µs per tick, {:.2} µs per robot-tick",
        rec_s * 1e3,
        rec_s * 1e6 / ticks as f64,
        rec_s * 1e6 / (ticks as f64 * n as f64)
    );
    println!(
        "file: {:.2} MB, {:.1} kB per robot-minute",
        bytes as f64 / 1e6,
        bytes as f64 / 1e3 / (n as f64 * sim_min)
    );
    if std::env::var_os("KEEP_RRD").is_some() {
        println!("kept {}", path.display());
    } else {
        std::fs::remove_dir_all(&dir).ok();
    }
}
