//! Sweeps: one scenario over a range of seeds and over parameter variants, so a
//! single run becomes a statistical statement about the transfer.
//!
//! A sweep is a list of *runs*: every combination of the `--set` values (the
//! variants) times every seed. Runs are spread over worker threads; `--shard
//! i/n` keeps every n-th run starting at i, so a batch scheduler can split one
//! sweep over machines, and [`merge`] joins the shards' run lists. Tables are
//! always computed from the run list, so a merged table equals the table of an
//! unsharded sweep.

mod axes;
mod merge;
mod table;

pub use crate::report::{DistanceStats, DriveStats};
use crate::report::{PackingReport, RobotDrive};
pub use axes::{run_count, scenario_with, variants, Assignment, Axis, MAX_RUNS};
use axes::{set_suffix, with_assignment};
pub use merge::merge;
pub use table::{describe, table, table_csv, table_text, VariantRow};

use crate::config::scenario::{Scenario, WheelModel};
use crate::error::{Error, Result};
use crate::sim::runner::{notes, prepare, run_loop, RunOptions};
use crate::sim::setup::initial_poses;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// File format tag of a sweep's run list.
pub const SWEEP_FORMAT: &str = "husky-sim-sweep-runs";

/// The largest final distance a run list may hold: a run's world is
/// bounded by 1e5 m (scenario validation), so anything beyond is corrupt
/// (1e308 overflowed the tables' means to inf and hung the plot).
const MAX_DISTANCE_M: f64 = 1e7;

/// The outcome of one run of a sweep.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepRun {
    /// Index of the run in the whole (unsharded) sweep.
    pub index: usize,
    /// Index of its variant.
    pub variant: usize,
    /// The variant's values.
    pub assignment: Assignment,
    /// Scenario seed.
    pub seed: u64,
    /// Final distance of every robot to the target mean (m), physics.
    pub physics_m: Vec<f64>,
    /// The same for the kinematic (ideal unicycle) mode.
    pub kinematic_m: Vec<f64>,
    /// Obstacle contacts of every robot (physics).
    #[serde(default)]
    pub obstacle_contacts: Vec<u32>,
    /// How every robot drove (physics; empty in run lists written before
    /// the drive figures existed).
    #[serde(default)]
    pub drive: Vec<RobotDrive>,
    /// Where every robot ended and what happened between robots (physics;
    /// empty in run lists written before these figures existed).
    #[serde(default)]
    pub fleet: Vec<RobotOutcome>,
    /// The target distribution, for the pooled distribution match.
    #[serde(default)]
    pub target: Option<TargetShape>,
    /// Success radius (m).
    pub success_radius_m: f64,
    /// The wheel model the run resolved (none in run lists written before
    /// it was recorded, when a scenario without `robot.wheel_model` meant
    /// the joints).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wheel_model: Option<WheelModel>,
    /// What steered the crowd about the policy (the report's
    /// `fleet.interaction`): the re-centring servo's final offset (m) ...
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recentre_offset_m: Option<[f64; 2]>,
    /// ... or how the fleet packed into its slots.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub packing: Option<PackingReport>,
}

/// One robot's end and its encounters with the other robots.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RobotOutcome {
    /// Final (x, y), m.
    pub final_xy_m: [f64; 2],
    /// Whether it tipped over.
    pub tipped_over: bool,
    /// Times it started touching another robot.
    pub robot_contacts: u32,
    /// Ticks the separation layer changed its command.
    pub separation_ticks: u32,
}

/// p_target's mean (m) and covariance (m²).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TargetShape {
    /// Mean, m.
    pub mean_m: [f64; 2],
    /// Covariance, m².
    pub covariance_m2: [[f64; 2]; 2],
}

/// The run list a sweep (or a shard of one) writes. Unknown top-level
/// fields are refused: a hand-edited or foreign list would otherwise merge
/// with its extra settings silently dropped.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepRuns {
    /// Always [`SWEEP_FORMAT`].
    pub format: String,
    /// The scenario file.
    pub scenario: String,
    /// The swept axes.
    pub axes: Vec<Axis>,
    /// The seeds.
    pub seeds: Vec<u64>,
    /// Total number of runs of the whole sweep.
    pub total_runs: usize,
    /// False when the sweep stopped early (interrupted, or a run failed):
    /// `runs` holds the runs that finished.
    #[serde(default = "yes")]
    pub complete: bool,
    /// The runs of this shard (or of all shards, merged), sorted by index.
    pub runs: Vec<SweepRun>,
}

impl SweepRuns {
    /// Check a run list read from `path`: its size follows from its axes and
    /// seeds, and every run's variant, values and seed from its index.
    pub fn validate(&self, path: &Path) -> Result<()> {
        if run_count(&self.axes, self.seeds.len()).is_none() {
            return Err(Error::invalid(
                path,
                "axes",
                format!(
                    "at most {MAX_RUNS} runs (the axes' value counts multiplied, times {} seeds)",
                    self.seeds.len()
                ),
            ));
        }
        let all = variants(&self.axes);
        let total = all.len() * self.seeds.len();
        if self.total_runs != total || total == 0 {
            return Err(Error::invalid(
                path,
                "total_runs",
                format!(
                    "{total} (variants × seeds) and at least 1, found {}",
                    self.total_runs
                ),
            ));
        }
        for (k, r) in self.runs.iter().enumerate() {
            let field = |f: &str| format!("runs[{k}].{f}");
            if r.index >= total {
                return Err(Error::invalid(
                    path,
                    field("index"),
                    format!("below {total}, found {}", r.index),
                ));
            }
            let (variant, seed) = (
                r.index / self.seeds.len(),
                self.seeds[r.index % self.seeds.len()],
            );
            if r.variant != variant || r.assignment != all[variant] {
                return Err(Error::invalid(
                    path,
                    field("variant"),
                    format!(
                        "variant {variant} ({}) for run {}",
                        describe(&all[variant]),
                        r.index
                    ),
                ));
            }
            if r.seed != seed {
                return Err(Error::invalid(
                    path,
                    field("seed"),
                    format!("{seed} for run {}, found {}", r.index, r.seed),
                ));
            }
            if r.physics_m.is_empty()
                || r.kinematic_m.len() != r.physics_m.len()
                || !(r.obstacle_contacts.is_empty()
                    || r.obstacle_contacts.len() == r.physics_m.len())
                || !(r.drive.is_empty() || r.drive.len() == r.physics_m.len())
                || !(r.fleet.is_empty() || r.fleet.len() == r.physics_m.len())
            {
                return Err(Error::invalid(path, field("physics_m"), "one final distance per robot, the same number in kinematic_m, obstacle_contacts, drive and fleet"));
            }
            if let Some(d) = r
                .physics_m
                .iter()
                .chain(&r.kinematic_m)
                .find(|d| !(d.is_finite() && (0.0..=MAX_DISTANCE_M).contains(*d)))
            {
                return Err(Error::invalid(
                    path,
                    field("physics_m"),
                    format!("distances in [0, {MAX_DISTANCE_M:e}] m, found {d}"),
                ));
            }
            if !(r.success_radius_m.is_finite() && r.success_radius_m > 0.0) {
                return Err(Error::invalid(
                    path,
                    field("success_radius_m"),
                    format!("a finite number > 0, found {}", r.success_radius_m),
                ));
            }
        }
        Ok(())
    }
}

fn yes() -> bool {
    true
}

/// `i/n`: this process runs the runs whose index ≡ i (mod n).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shard {
    /// 0-based shard index.
    pub index: usize,
    /// Number of shards.
    pub count: usize,
}

impl Shard {
    /// Parse `i/n` with 0 ≤ i < n.
    pub fn parse(s: &str) -> Result<Self> {
        let bad = || Error::arg("--shard", s, "i/n with 0 <= i < n, e.g. 0/4");
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let index: usize = i.trim().parse().map_err(|_| bad())?;
        let count: usize = n.trim().parse().map_err(|_| bad())?;
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Self { index, count })
    }
}

/// What [`run_sweep`] did: the runs that finished, and what stopped it early.
pub struct SweepOutcome {
    /// The finished runs (`complete` false when stopped early).
    pub runs: SweepRuns,
    /// Why the sweep stopped before its last run: [`Error::Interrupted`]
    /// (Ctrl-C) or the first run that failed.
    pub stopped_by: Option<Error>,
}

/// Run a sweep (or one shard of it) on `jobs` worker threads. Every variant
/// is validated before the first run; after that, an interrupt or a failing
/// run stops the workers from starting new runs, and the runs that finished
/// are returned with the reason.
pub fn run_sweep(
    scenario: &Path,
    axes: &[Axis],
    seeds: &[u64],
    shard: Shard,
    jobs: usize,
    mut progress: impl FnMut(usize, usize) + Send,
) -> Result<SweepOutcome> {
    let variants = variants(axes);
    let scenarios = variants
        .iter()
        .map(|a| scenario_with(scenario, a))
        .collect::<Result<Vec<_>>>()?;
    let total = variants.len() * seeds.len();
    let mine: Vec<usize> = (0..total)
        .filter(|i| i % shard.count == shard.index)
        .collect();
    let suffixes: Vec<String> = variants.iter().map(set_suffix).collect();
    check_runs(&scenarios, &suffixes, seeds, &mine)
        .map_err(|(variant, e)| with_assignment(e, &variants[variant]))?;
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let finished: Mutex<Vec<SweepRun>> = Mutex::new(Vec::new());
    let failure: Mutex<Option<Error>> = Mutex::new(None);
    let progress = Mutex::new(&mut progress);
    let stop = || {
        crate::interrupt::requested() || failure.lock().expect("no panics while locked").is_some()
    };
    std::thread::scope(|scope| {
        for _ in 0..jobs.max(1) {
            scope.spawn(|| loop {
                if stop() {
                    break;
                }
                let k = next.fetch_add(1, Ordering::SeqCst);
                let Some(&index) = mine.get(k) else { break };
                let variant = index / seeds.len();
                let seed = seeds[index % seeds.len()];
                match final_distances(&scenarios[variant], seed) {
                    Ok(f) => finished
                        .lock()
                        .expect("no panics while locked")
                        .push(SweepRun {
                            index,
                            variant,
                            assignment: variants[variant].clone(),
                            seed,
                            physics_m: f.physics_m,
                            kinematic_m: f.kinematic_m,
                            obstacle_contacts: f.obstacle_contacts,
                            drive: f.drive,
                            fleet: f.fleet,
                            target: Some(f.target),
                            success_radius_m: f.success_radius_m,
                            wheel_model: Some(f.wheel_model),
                            recentre_offset_m: f.recentre_offset_m,
                            packing: f.packing,
                        }),
                    // A run cut short by Ctrl-C is not a result.
                    Err(Error::Interrupted) => break,
                    Err(e) => {
                        let mut first = failure.lock().expect("no panics while locked");
                        first.get_or_insert(Error::Runtime(format!(
                            "run {index} (seed {seed}, {}): {e}",
                            describe(&variants[variant])
                        )));
                        break;
                    }
                }
                let d = done.fetch_add(1, Ordering::SeqCst) + 1;
                (progress.lock().expect("no panics while locked"))(d, mine.len());
            });
        }
    });
    let mut runs = finished.into_inner().expect("workers finished");
    runs.sort_by_key(|r| r.index);
    let stopped_by = failure.into_inner().expect("workers finished").or_else(|| {
        (runs.len() < mine.len() && crate::interrupt::requested()).then_some(Error::Interrupted)
    });
    Ok(SweepOutcome {
        runs: SweepRuns {
            format: SWEEP_FORMAT.into(),
            scenario: scenario.display().to_string(),
            axes: axes.to_vec(),
            seeds: seeds.to_vec(),
            total_runs: total,
            complete: stopped_by.is_none(),
            runs,
        },
        stopped_by,
    })
}

/// Everything a run checks before it starts, for every run of `mine`: each
/// variant's policy, URDF and the policy against the robot once (at its
/// first seed, by building the world as the run will), and the start poses
/// of every seed. A bad variant is then bad input, refused with the message
/// `run` gives, before the first run, instead of a failed run midway.
///
/// The notes `run` would give are printed once per variant, followed by
/// `suffixes[variant]` (which `--set` made it).
fn check_runs(
    scenarios: &[Scenario],
    suffixes: &[String],
    seeds: &[u64],
    mine: &[usize],
) -> Result<(), (usize, Error)> {
    let mut prepared = vec![false; scenarios.len()];
    for &index in mine {
        let (variant, seed) = (index / seeds.len(), seeds[index % seeds.len()]);
        if crate::interrupt::requested() {
            return Err((variant, Error::Interrupted));
        }
        let checked = if std::mem::replace(&mut prepared[variant], true) {
            initial_poses(&scenarios[variant], seed).map(|_| ())
        } else {
            prepare(&scenarios[variant], Some(seed)).map(|(setup, commander)| {
                for note in notes(&setup, &commander) {
                    eprintln!("husky-sim: note: {note}{}", suffixes[variant]);
                }
            })
        };
        checked.map_err(|e| (variant, e))?;
    }
    Ok(())
}

/// What a sweep keeps of one run: per robot, its final distances (physics,
/// kinematic) and obstacle contacts, and the success radius.
#[derive(Debug, Clone, PartialEq)]
pub struct FinalDistances {
    /// Final distance of every robot to the target mean (m), physics.
    pub physics_m: Vec<f64>,
    /// The same in the kinematic (ideal unicycle) mode.
    pub kinematic_m: Vec<f64>,
    /// Obstacle contacts of every robot (physics).
    pub obstacle_contacts: Vec<u32>,
    /// How every robot drove (physics).
    pub drive: Vec<RobotDrive>,
    /// Where every robot ended, and its encounters with the others.
    pub fleet: Vec<RobotOutcome>,
    /// The target distribution.
    pub target: TargetShape,
    /// Success radius (m).
    pub success_radius_m: f64,
    /// The wheel model the run resolved (`robot.wheel_model`).
    pub wheel_model: WheelModel,
    /// The re-centring servo's final offset (m), if it ran.
    pub recentre_offset_m: Option<[f64; 2]>,
    /// How the fleet packed into its slots, if it had them.
    pub packing: Option<PackingReport>,
}

/// Run `scenario` at `seed` without recording.
pub fn final_distances(scenario: &Scenario, seed: u64) -> Result<FinalDistances> {
    let (mut setup, mut commander) = prepare(scenario, Some(seed))?;
    let outcome = run_loop(
        &mut setup,
        &mut commander,
        &mut [],
        RunOptions {
            kinematic: true,
            progress: false,
        },
    )?;
    let r = &outcome.report;
    Ok(FinalDistances {
        physics_m: r.robots.iter().map(|x| x.final_distance_m).collect(),
        kinematic_m: r.kinematic.iter().map(|x| x.final_distance_m).collect(),
        obstacle_contacts: r.robots.iter().map(|x| x.obstacle_contacts).collect(),
        drive: r.robots.iter().map(|x| x.drive).collect(),
        fleet: r
            .robots
            .iter()
            .map(|x| RobotOutcome {
                final_xy_m: [x.final_pose.x_m, x.final_pose.y_m],
                tipped_over: x.tipped_over,
                robot_contacts: x.robot_contacts,
                separation_ticks: x.separation_ticks,
            })
            .collect(),
        target: TargetShape {
            mean_m: r.target.mean_m,
            covariance_m2: r.target.covariance_m2,
        },
        success_radius_m: r.target.success_radius_m,
        wheel_model: r.wheel_model,
        recentre_offset_m: r.fleet.interaction.recentre_offset_m,
        packing: r.fleet.interaction.packing,
    })
}
