//! Results of a run: per robot and for the fleet, for the physics engine and
//! for the ideal unicycle (kinematic mode) side by side, so every report
//! shows the transfer gap. Serialisable both ways so sweeps and regression
//! suites can read reports back.
//!
//! [`ReportBuilder`] is a [`crate::sim::observe::RunObserver`]:
//! the runner feeds it like any other observer and asks it for the
//! [`RunReport`] at the end. [`stats`] holds the statistics that the report,
//! the sweep tables and the regression suite share.

mod builder;
pub mod distribution;
pub mod stats;

pub use builder::ReportBuilder;
pub use distribution::DistributionMatch;
pub use stats::{median, DistanceStats, Spread};

use crate::config::scenario::WheelModel;
use serde::{Deserialize, Serialize};

/// The wheel model of a report written before `wheel_model` was recorded.
fn joints_before_the_field() -> WheelModel {
    WheelModel::Joints
}

/// Format tag of report files.
pub const REPORT_FORMAT: &str = "husky-sim-run-report";
/// Version of the report layout.
pub const REPORT_FORMAT_VERSION: u32 = 2;

/// A planar pose.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PlanarPose {
    /// x (m).
    pub x_m: f64,
    /// y (m).
    pub y_m: f64,
    /// Heading (rad), wrapped to (-π, π].
    pub yaw_rad: f64,
}

/// One physical robot's outcome.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobotReport {
    /// Robot name, e.g. `husky_0`.
    pub name: String,
    /// Pose at t = 0.
    pub initial: PlanarPose,
    /// Pose at the end.
    pub final_pose: PlanarPose,
    /// Height of the base at the end (m).
    pub final_z_m: f64,
    /// Final planar distance to the target mean (m).
    pub final_distance_m: f64,
    /// Planar path length, summed over control ticks (m).
    pub path_length_m: f64,
    /// How it drove: reversals, backward ticks, path ratio, entries into
    /// the success radius, being stuck (flattened into the robot's entry).
    #[serde(flatten)]
    pub drive: RobotDrive,
    /// Number of times the robot started touching an obstacle.
    pub obstacle_contacts: u32,
    /// Whether it ever touched an obstacle.
    pub touched_obstacle: bool,
    /// Control ticks whose command the slide filter (`[safety]`) changed.
    #[serde(default)]
    pub filtered_ticks: u32,
    /// Control ticks whose command the separation layer (`[separation]`)
    /// changed.
    #[serde(default)]
    pub separation_ticks: u32,
    /// Control ticks whose command the obstacle avoidance (`[avoidance]`)
    /// changed.
    #[serde(default)]
    pub avoided_ticks: u32,
    /// Times the avoidance took it along an obstacle's boundary.
    #[serde(default)]
    pub boundary_follows: u32,
    /// Times its policy clock was set back after the avoidance left it
    /// behind the policy's schedule ([`crate::sim::reentry`]).
    #[serde(default)]
    pub schedule_reentries: u32,
    /// Number of times it started touching another robot.
    #[serde(default)]
    pub robot_contacts: u32,
    /// Control ticks during which it touched another robot.
    #[serde(default)]
    pub robot_contact_ticks: u32,
    /// Whether its up axis ever tilted more than 60° from vertical.
    pub tipped_over: bool,
    /// Largest |v| commanded (after saturation), m/s.
    pub max_cmd_speed_mps: f64,
    /// Largest |ω| commanded (after saturation), rad/s.
    pub max_cmd_yaw_rate_rps: f64,
    /// Largest planar speed over a control tick (displacement / period), m/s.
    pub max_ground_speed_mps: f64,
}

/// One robot's drive-quality figures.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RobotDrive {
    /// First time within the success radius (s), `None` if never.
    pub time_to_success_s: Option<f64>,
    /// The time (s) of the entry into the success radius it stayed in until
    /// the end, `None` if it ends outside.
    #[serde(default)]
    pub final_entry_s: Option<f64>,
    /// How often it left the success radius after entering it.
    #[serde(default)]
    pub left_success_radius: u32,
    /// Sign changes of the commanded speed beyond a dead band of
    /// [`crate::sim::events::REVERSAL_DEAD_BAND_MPS`].
    #[serde(default)]
    pub speed_reversals: u32,
    /// Fraction of control ticks commanded backwards (v below minus the dead band).
    #[serde(default)]
    pub backward_fraction: f64,
    /// Path length over the straight line from start to end, `None` when
    /// the two are less than [`MIN_PATH_RATIO_CHORD_M`] apart.
    #[serde(default)]
    pub path_ratio: Option<f64>,
    /// When the robot first became stuck ([`crate::sim::observe::RunEvent::Stuck`]), `None` if never.
    #[serde(default)]
    pub stuck_s: Option<f64>,
    /// Whether it was still stuck at the end.
    #[serde(default)]
    pub stuck_at_end: bool,
}

/// The ideal unicycle from the same initial state under the same policy.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KinematicRobotReport {
    /// Final state.
    pub final_pose: PlanarPose,
    /// Final distance to the target mean (m).
    pub final_distance_m: f64,
    /// Path length (m).
    pub path_length_m: f64,
    /// First time within the success radius (s), `None` if never.
    pub time_to_success_s: Option<f64>,
    /// Whether its centre was ever inside an obstacle's footprint (the ideal
    /// unicycle has no contacts: it drives through).
    #[serde(default)]
    pub passed_through_obstacle: bool,
}

/// Path ratios are reported for robots whose start and end are at least this
/// far apart (m); closer, the ratio says nothing about the path.
pub const MIN_PATH_RATIO_CHORD_M: f64 = 1.0;

/// How the fleet drove (physics robots): the spread of each per-robot
/// drive-quality figure, and counts.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DriveStats {
    /// Reversals of the commanded speed per robot.
    pub speed_reversals: Option<Spread>,
    /// Fraction of ticks driven backwards per robot.
    pub backward_fraction: Option<Spread>,
    /// Path length over straight line, of the robots that have one.
    pub path_ratio: Option<Spread>,
    /// First entry into the success radius (s), of the robots that entered.
    pub time_to_success_s: Option<Spread>,
    /// Final entry into the success radius (s), of the robots that end inside.
    pub final_entry_s: Option<Spread>,
    /// Robots that left the success radius after entering it.
    pub robots_left_success_radius: usize,
    /// Robots that were ever stuck.
    pub robots_stuck: usize,
    /// Robots still stuck at the end.
    pub robots_stuck_at_end: usize,
}

impl DriveStats {
    /// The fleet's figures from its robots' (or a sweep's robots').
    pub fn of(robots: &[RobotDrive]) -> Self {
        let spread = |f: fn(&RobotDrive) -> Option<f64>| Spread::of_some(robots.iter().map(f));
        Self {
            speed_reversals: spread(|r| Some(f64::from(r.speed_reversals))),
            backward_fraction: spread(|r| Some(r.backward_fraction)),
            path_ratio: spread(|r| r.path_ratio),
            time_to_success_s: spread(|r| r.time_to_success_s),
            final_entry_s: spread(|r| r.final_entry_s),
            robots_left_success_radius: robots.iter().filter(|r| r.left_success_radius > 0).count(),
            robots_stuck: robots.iter().filter(|r| r.stuck_s.is_some()).count(),
            robots_stuck_at_end: robots.iter().filter(|r| r.stuck_at_end).count(),
        }
    }
}

/// Physics vs kinematic.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TransferGap {
    /// Physics mean final distance − kinematic mean final distance (m).
    pub mean_final_distance_gap_m: f64,
    /// Physics median − kinematic median (m).
    pub median_final_distance_gap_m: f64,
    /// Mean distance between each robot's physical and kinematic final positions (m).
    pub mean_final_position_gap_m: f64,
    /// Physics success fraction − kinematic success fraction.
    pub success_fraction_gap: f64,
}

/// The fleet's outcome.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FleetReport {
    /// Final distances in the physics engine.
    pub physics: DistanceStats,
    /// Final distances of the ideal unicycles (`None` when the kinematic
    /// mode was off).
    pub kinematic: Option<DistanceStats>,
    /// The gap between the two (`None` when the kinematic mode was off).
    pub transfer_gap: Option<TransferGap>,
    /// Largest |v| commanded to any physical robot (m/s).
    pub max_cmd_speed_mps: f64,
    /// Number of robots that touched an obstacle.
    pub robots_touching_obstacles: usize,
    /// Number of kinematic-mode unicycles that drove through an obstacle.
    #[serde(default)]
    pub kinematic_through_obstacles: usize,
    /// Number of robots that tipped over.
    pub robots_tipped_over: usize,
    /// Drive quality of the physics robots.
    pub drive: DriveStats,
    /// What happened between the robots, and how the fleet's final
    /// positions match p_target.
    #[serde(default)]
    pub interaction: FleetInteraction,
}

/// What happened between a fleet's robots (physics robots).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct FleetInteraction {
    /// Robot–robot contacts: times a pair of robots started touching.
    pub robot_contacts: u32,
    /// Robots that touched another robot.
    pub robots_touching_robots: usize,
    /// Robots whose command the separation layer changed at least once.
    pub robots_separated: usize,
    /// Control ticks the separation layer changed, summed over the robots.
    pub separation_ticks: u64,
    /// The final positions against p_target as a distribution.
    pub distribution: Option<DistributionMatch>,
    /// The offset (m) the re-centring servo showed the policy the robots'
    /// positions shifted by at the end (`policy.after_horizon =
    /// "recentre"`; `None` without it): the crowd was sent to the target
    /// mean minus this.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recentre_offset_m: Option<[f64; 2]>,
    /// The slots of a fleet too large for its target (`policy.after_horizon
    /// = "pack"`; `None` without them).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub packing: Option<PackingReport>,
}

/// How a fleet packed into its slots ([`crate::sim::pack`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PackingReport {
    /// Slots, one per robot.
    pub slots: usize,
    /// The lattice spacing (m).
    pub spacing_m: f64,
    /// The farthest slot from the target mean (m): where the pack ends.
    pub farthest_slot_m: f64,
    /// Robots that ended on their slot: within [`crate::sim::pack::RELEASE_M`]
    /// (0.25 m) of it.
    pub robots_on_slot: usize,
    /// The largest final distance of a robot from its slot (m).
    pub max_slot_error_m: f64,
}

/// What steered a crowd about the policy, handed to the report: the
/// re-centring servo's final offset, or the slots.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CrowdMeta {
    /// The re-centring servo's final offset (m), if it ran.
    pub recentre_offset_m: Option<[f64; 2]>,
    /// The slots, if they were used.
    pub slots: Option<SlotsMeta>,
}

/// A fleet's slots at the end of a run, for [`PackingReport`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SlotsMeta {
    /// The slots (m).
    pub slots: Vec<[f64; 2]>,
    /// Each robot's slot at the end (indices into `slots`).
    pub assigned: Vec<usize>,
    /// The lattice spacing (m).
    pub spacing_m: f64,
}

/// Wall-clock figures (not reproducible; everything else is).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Timing {
    /// Wall time of the closed loop (s).
    pub wall_s: f64,
    /// Physics steps taken.
    pub physics_steps: u64,
    /// Physics steps per wall second.
    pub steps_per_s: f64,
    /// Robot-steps per wall second (steps/s × robots).
    pub robot_steps_per_s: f64,
    /// Simulated seconds per wall second.
    pub real_time_factor: f64,
}

/// Reference figures of the target itself.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TargetReport {
    /// Target mean (m).
    pub mean_m: [f64; 2],
    /// Target covariance (m²).
    pub covariance_m2: [[f64; 2]; 2],
    /// Success radius (m).
    pub success_radius_m: f64,
    /// Median distance to the mean of samples from the target itself (m):
    /// what a perfect controller would reach.
    pub reference_median_distance_m: f64,
}

/// The whole report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunReport {
    /// Always [`REPORT_FORMAT`].
    pub format: String,
    /// [`REPORT_FORMAT_VERSION`].
    pub format_version: u32,
    /// Scenario name.
    pub scenario: String,
    /// Scenario file.
    pub scenario_path: String,
    /// Policy file (or a description of the command source).
    pub policy: String,
    /// Seed used.
    pub seed: u64,
    /// False when the run was interrupted; the figures are then partial.
    pub completed: bool,
    /// Simulated time reached (s).
    pub simulated_s: f64,
    /// Control rate (Hz).
    pub control_rate_hz: f64,
    /// Physics timestep (s).
    pub timestep_s: f64,
    /// Effective-track factor used.
    pub effective_track_factor: f64,
    /// The wheel model (`robot.wheel_model`); reports written before it
    /// existed were all `joints`.
    #[serde(default = "joints_before_the_field")]
    pub wheel_model: WheelModel,
    /// Target.
    pub target: TargetReport,
    /// Fleet figures.
    pub fleet: FleetReport,
    /// Per physical robot.
    pub robots: Vec<RobotReport>,
    /// Per kinematic unicycle, same order (empty when off).
    pub kinematic: Vec<KinematicRobotReport>,
    /// Wall-clock figures.
    pub timing: Timing,
}

impl RunReport {
    /// A short human summary (a few lines).
    pub fn summary(&self) -> String {
        let p = &self.fleet.physics;
        let mut s = format!(
            "{}: {} robots, {:.1} s simulated{}\n  physics:   mean {:.3} m, median {:.3} m, p95 {:.3} m, max {:.3} m, success {:.0}% (r = {} m)\n",
            self.scenario,
            self.robots.len(),
            self.simulated_s,
            if self.completed { "" } else { " (INTERRUPTED)" },
            p.mean_m,
            p.median_m,
            p.p95_m,
            p.max_m,
            100.0 * p.success_fraction,
            self.target.success_radius_m
        );
        if let (Some(k), Some(g)) = (&self.fleet.kinematic, &self.fleet.transfer_gap) {
            s += &format!(
                "  kinematic: mean {:.3} m, median {:.3} m, p95 {:.3} m, max {:.3} m, success {:.0}%{}\n  transfer gap: mean {:+.3} m, median {:+.3} m, final positions {:.3} m apart on average\n",
                k.mean_m,
                k.median_m,
                k.p95_m,
                k.max_m,
                100.0 * k.success_fraction,
                match self.fleet.kinematic_through_obstacles {
                    0 => String::new(),
                    c => format!(" ({c} of them drove through an obstacle)"),
                },
                g.mean_final_distance_gap_m,
                g.median_final_distance_gap_m,
                g.mean_final_position_gap_m
            );
        }
        let d = &self.fleet.drive;
        let median =
            |x: &Option<Spread>, f: fn(f64) -> String| x.map_or("-".into(), |x| f(x.median));
        let p95 = |x: &Option<Spread>, f: fn(f64) -> String| x.map_or("-".into(), |x| f(x.p95));
        s += &format!(
            "  drive: reversals median {} (p95 {}), backwards {} of ticks (median), path {} the straight line (median, p95 {}), success reached after {} (median); {} left the radius again, {} stuck ({} at the end)\n",
            median(&d.speed_reversals, |v| format!("{v:.0}")),
            p95(&d.speed_reversals, |v| format!("{v:.0}")),
            median(&d.backward_fraction, |v| format!("{:.0}%", 100.0 * v)),
            median(&d.path_ratio, |v| format!("{v:.2}x")),
            p95(&d.path_ratio, |v| format!("{v:.2}x")),
            median(&d.time_to_success_s, |v| format!("{v:.1} s")),
            d.robots_left_success_radius,
            d.robots_stuck,
            d.robots_stuck_at_end,
        );
        let i = &self.fleet.interaction;
        if let Some(m) = &i.distribution {
            s += &format!(
                "  between robots: {} contacts ({} robots), {} steered by the separation layer ({} ticks); final positions vs p_target: energy distance {:.3} m (floor {:.3} m, p95 {:.3} m{})\n",
                i.robot_contacts,
                i.robots_touching_robots,
                i.robots_separated,
                i.separation_ticks,
                m.energy_distance_m,
                m.floor_mean_m,
                m.floor_p95_m,
                if m.within_floor() { ": within the floor" } else { "" }
            );
        }
        if let Some([x, y]) = i.recentre_offset_m {
            s += &format!(
                "  re-centred: the policy saw positions shifted by ({x:.2}, {y:.2}) m at the end\n"
            );
        }
        if let Some(p) = i.packing {
            s += &format!(
                "  packed: {} slots {:.2} m apart, the farthest {:.2} m out; {} robots ended on their slot (the farthest off {:.2} m)\n",
                p.slots, p.spacing_m, p.farthest_slot_m, p.robots_on_slot, p.max_slot_error_m
            );
        }
        s += &format!(
            "  max commanded speed {:.3} m/s; {} touched obstacles; {} steered round obstacles ({} boundary follows, {} schedule re-entries); {} steered by the slide filter; {} tipped over; target median {:.3} m\n  {:.0} robot-steps/s, {:.1}x real time",
            self.fleet.max_cmd_speed_mps,
            self.fleet.robots_touching_obstacles,
            self.robots.iter().filter(|r| r.avoided_ticks > 0).count(),
            self.robots.iter().map(|r| r.boundary_follows).sum::<u32>(),
            self.robots.iter().map(|r| r.schedule_reentries).sum::<u32>(),
            self.robots.iter().filter(|r| r.filtered_ticks > 0).count(),
            self.fleet.robots_tipped_over,
            self.target.reference_median_distance_m,
            self.timing.robot_steps_per_s,
            self.timing.real_time_factor
        );
        s
    }
}

/// What the report needs beyond the observer calls.
#[derive(Debug, Clone)]
pub struct ReportMeta {
    /// Scenario name.
    pub scenario: String,
    /// Scenario file.
    pub scenario_path: String,
    /// Policy description.
    pub policy: String,
    /// Seed.
    pub seed: u64,
    /// Whether the run finished.
    pub completed: bool,
    /// Control rate (Hz).
    pub control_rate_hz: f64,
    /// Physics timestep (s).
    pub timestep_s: f64,
    /// Effective-track factor.
    pub effective_track_factor: f64,
    /// The wheel model.
    pub wheel_model: WheelModel,
    /// Target figures.
    pub target: TargetReport,
    /// Wall-clock figures.
    pub timing: Timing,
    /// What steered the crowd about the policy.
    pub crowd: CrowdMeta,
}
