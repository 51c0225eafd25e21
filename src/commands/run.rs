//! `husky-sim run`: load a scenario and its policy, check that they fit,
//! drive the fleet in rapier with the kinematic unicycle beside it, write the
//! report (atomically) and print a short summary.
//!
//! Every check on the inputs runs before anything is written, so a bad
//! scenario leaves no output behind. Ctrl-C stops the run at the next control
//! tick; the observers are finalised, the partial report is written with
//! `"completed": false`, and the command exits with code 130.

use crate::cli::RunArgs;
use crate::config::scenario::Scenario;
use crate::error::{Error, Result};
use crate::interrupt;
use crate::io::Origin;
use crate::record::RecordTarget;
use crate::sim::observe::RunObserver;
use crate::sim::runner::{self, RunOptions};
use std::io::IsTerminal;

/// The recording target named by the arguments: `--no-record`, `--spawn`,
/// `--connect [URL]`, `--rrd FILE`, else `<out dir>/<scenario name>.rrd`.
pub fn record_target(args: &RunArgs, scenario: &Scenario) -> RecordTarget {
    if args.no_record {
        RecordTarget::Off
    } else if args.spawn {
        RecordTarget::Spawn
    } else if let Some(url) = &args.connect {
        RecordTarget::Connect(if url.is_empty() {
            None
        } else {
            Some(url.clone())
        })
    } else if let Some(p) = &args.rrd {
        RecordTarget::File(p.clone())
    } else {
        RecordTarget::File(scenario.out_dir.join(format!("{}.rrd", scenario.name)))
    }
}

/// The rerun recorder for a target (`None` for `--no-record`). It is opened
/// after the scenario and policy are checked, so bad input leaves no file.
fn open_recorder(
    target: &RecordTarget,
    scenario: &Scenario,
) -> Result<Option<Box<dyn RunObserver>>> {
    Ok(crate::record::open_run_recorder(target, &scenario.name)?
        .map(|r| Box::new(r) as Box<dyn RunObserver>))
}

/// The files a run of `scenario` reads, which no output may replace.
pub fn run_inputs(scenario: &Scenario) -> [(&std::path::Path, String); 3] {
    [
        (
            scenario.path.as_path(),
            format!("the scenario {}", scenario.path.display()),
        ),
        (
            scenario.policy_path.as_path(),
            format!(
                "the policy file {} (policy.file)",
                scenario.policy_path.display()
            ),
        ),
        (
            scenario.urdf_path.as_path(),
            format!("the URDF {} (robot.urdf)", scenario.urdf_path.display()),
        ),
    ]
}

/// Execute `husky-sim run`.
pub fn execute(args: &RunArgs) -> Result<()> {
    let mut scenario = Scenario::load(&args.scenario)?;
    if let Some(dir) = &args.out {
        scenario.set_out_dir(dir.clone());
    }
    let (mut setup, mut commander) = runner::prepare(&scenario, args.seed)?;
    for note in runner::notes(&setup, &commander) {
        eprintln!("husky-sim: note: {note}");
    }
    let target = record_target(args, &scenario);
    let out_origin = if args.out.is_some() {
        Origin::Flag("--out")
    } else {
        Origin::Field(&args.scenario, "output.dir")
    };
    crate::io::check_output_dir(&scenario.out_dir, out_origin)?;
    let report_origin = Origin::Field(&args.scenario, "output.report");
    crate::io::check_output_file(&scenario.report_path, report_origin)?;
    let mut outputs = vec![(
        scenario.report_path.as_path(),
        report_origin,
        format!("the report {}", scenario.report_path.display()),
    )];
    if let RecordTarget::File(rrd) = &target {
        let origin = if args.rrd.is_some() {
            Origin::Flag("--rrd")
        } else {
            out_origin
        };
        crate::io::check_output_file(rrd, origin)?;
        let recording = (
            rrd.as_path(),
            origin,
            format!("the recording {}", rrd.display()),
        );
        // The one the user named goes last, so that it is the one refused:
        // a default recording named like output.report blames the report.
        if args.rrd.is_some() {
            outputs.push(recording);
        } else {
            outputs.insert(0, recording);
        }
    }
    crate::io::check_distinct(&run_inputs(&scenario), &outputs)?;
    let mut recorder = open_recorder(&target, &scenario)?;

    interrupt::reset();
    interrupt::install();
    let mut observers: Vec<&mut dyn RunObserver> = Vec::new();
    if let Some(r) = recorder.as_mut() {
        observers.push(r.as_mut());
    }
    let opts = RunOptions {
        kinematic: true,
        progress: !args.quiet && std::io::stderr().is_terminal(),
    };
    let outcome = runner::run_loop(&mut setup, &mut commander, &mut observers, opts)?;
    let json = serde_json::to_string_pretty(&outcome.report)
        .map_err(|e| Error::Runtime(format!("cannot serialise the report: {e}")))?;
    // A run stopped by Ctrl-C writes its outputs under their incomplete
    // names (the recorder did so in `on_finish`).
    let report_path = crate::io::name_for_outcome(&scenario.report_path);
    crate::io::write_atomic(&report_path, json.as_bytes())?;
    if args.quiet {
        let p = &outcome.report.fleet.physics;
        crate::outln!(
            "{}: mean {:.3} m, median {:.3} m, max {:.3} m, success {:.0}% -> {}",
            outcome.report.scenario,
            p.mean_m,
            p.median_m,
            p.max_m,
            100.0 * p.success_fraction,
            report_path.display()
        );
    } else {
        crate::outln!("{}", outcome.report.summary());
        crate::outln!("  report: {}", report_path.display());
        if let RecordTarget::File(rrd) = &target {
            crate::outln!(
                "  recording: {}",
                crate::io::name_for_outcome(rrd).display()
            );
        }
    }
    if outcome.interrupted {
        eprintln!(
            "husky-sim: stopped at {:.1} s of {:.1} s; the outputs so far are under their \
             .incomplete names",
            outcome.report.simulated_s, scenario.file.duration_s
        );
    }
    if outcome.interrupted {
        return Err(Error::Interrupted);
    }
    Ok(())
}
