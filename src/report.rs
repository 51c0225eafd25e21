//! Results of a run: per robot and for the fleet, for the physics engine and
//! for the ideal unicycle (kinematic mode) side by side, so every report
//! shows the transfer gap. Serialisable both ways so sweeps and regression
//! suites can read reports back.
//!
//! [`ReportBuilder`] is a [`RunObserver`]: the runner feeds it like any other
//! observer and asks it for the [`RunReport`] at the end.

use crate::sim::observe::{RunEvent, RunObserver, SceneInfo, TickFrame};
use serde::{Deserialize, Serialize};

/// Format tag of report files.
pub const REPORT_FORMAT: &str = "husky-sim-run-report";
/// Version of the report layout.
pub const REPORT_FORMAT_VERSION: u32 = 1;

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
    /// First time within the success radius (s), `None` if never.
    pub time_to_success_s: Option<f64>,
    /// Number of times the robot started touching an obstacle.
    pub obstacle_contacts: u32,
    /// Whether it ever touched an obstacle.
    pub touched_obstacle: bool,
    /// Control ticks whose command the slide filter (`[safety]`) changed.
    #[serde(default)]
    pub filtered_ticks: u32,
    /// Whether its up axis ever tilted more than 60° from vertical.
    pub tipped_over: bool,
    /// Largest |v| commanded (after saturation), m/s.
    pub max_cmd_speed_mps: f64,
    /// Largest |ω| commanded (after saturation), rad/s.
    pub max_cmd_yaw_rate_rps: f64,
    /// Largest planar speed over a control tick (displacement / period), m/s.
    pub max_ground_speed_mps: f64,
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

/// Fleet statistics of final distances.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FleetStats {
    /// Mean final distance (m).
    pub mean_final_distance_m: f64,
    /// Median final distance (m).
    pub median_final_distance_m: f64,
    /// Largest final distance (m).
    pub max_final_distance_m: f64,
    /// Fraction of robots that end within the success radius.
    pub success_fraction: f64,
}

impl FleetStats {
    /// Statistics of a set of final distances.
    pub fn from_distances(d: &[f64], success_radius: f64) -> Self {
        if d.is_empty() {
            return Self {
                mean_final_distance_m: f64::NAN,
                median_final_distance_m: f64::NAN,
                max_final_distance_m: f64::NAN,
                success_fraction: f64::NAN,
            };
        }
        let n = d.len() as f64;
        Self {
            mean_final_distance_m: d.iter().sum::<f64>() / n,
            median_final_distance_m: median(d),
            max_final_distance_m: d.iter().cloned().fold(f64::MIN, f64::max),
            success_fraction: d.iter().filter(|&&x| x <= success_radius).count() as f64 / n,
        }
    }
}

/// The median of a list (mean of the middle two for an even length).
pub fn median(values: &[f64]) -> f64 {
    let mut v = values.to_vec();
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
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
    /// Physics engine.
    pub physics: FleetStats,
    /// Ideal unicycle (`None` when the kinematic mode was off).
    pub kinematic: Option<FleetStats>,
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
            "{}: {} robots, {:.1} s simulated{}\n  physics:   mean {:.3} m, median {:.3} m, max {:.3} m, success {:.0}% (r = {} m)\n",
            self.scenario,
            self.robots.len(),
            self.simulated_s,
            if self.completed { "" } else { " (INTERRUPTED)" },
            p.mean_final_distance_m,
            p.median_final_distance_m,
            p.max_final_distance_m,
            100.0 * p.success_fraction,
            self.target.success_radius_m
        );
        if let (Some(k), Some(g)) = (&self.fleet.kinematic, &self.fleet.transfer_gap) {
            s += &format!(
                "  kinematic: mean {:.3} m, median {:.3} m, max {:.3} m, success {:.0}%{}\n  transfer gap: mean {:+.3} m, median {:+.3} m, final positions {:.3} m apart on average\n",
                k.mean_final_distance_m,
                k.median_final_distance_m,
                k.max_final_distance_m,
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
        s += &format!(
            "  max commanded speed {:.3} m/s; {} touched obstacles; {} steered by the slide filter; {} tipped over; target median {:.3} m\n  {:.0} robot-steps/s, {:.1}x real time",
            self.fleet.max_cmd_speed_mps,
            self.fleet.robots_touching_obstacles,
            self.robots.iter().filter(|r| r.filtered_ticks > 0).count(),
            self.fleet.robots_tipped_over,
            self.target.reference_median_distance_m,
            self.timing.robot_steps_per_s,
            self.timing.real_time_factor
        );
        s
    }
}

#[derive(Debug, Clone, Default)]
struct Acc {
    initial: Option<PlanarPose>,
    last: Option<PlanarPose>,
    last_z: f64,
    last_distance: f64,
    path: f64,
    success_t: Option<f64>,
    contacts: u32,
    filtered_ticks: u32,
    tipped: bool,
    max_v: f64,
    max_w: f64,
    max_ground: f64,
}

/// Builds a [`RunReport`] from the observer calls.
#[derive(Debug, Default)]
pub struct ReportBuilder {
    robots: Vec<Acc>,
    kin: Vec<Acc>,
    names: Vec<String>,
    target: [f64; 2],
    radius: f64,
    period: f64,
    last_time: f64,
}

fn planar_of(p: &crate::sim::observe::Pose3) -> PlanarPose {
    let [x, y, z, w] = p.rotation_xyzw;
    PlanarPose {
        x_m: p.translation[0],
        y_m: p.translation[1],
        yaw_rad: (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z)),
    }
}

impl ReportBuilder {
    /// An empty builder.
    pub fn new() -> Self {
        Self::default()
    }

    fn absorb(&mut self, frame: &TickFrame<'_>, initial: bool) {
        for (i, r) in frame.robots.iter().enumerate() {
            let p = planar_of(&r.base);
            let a = &mut self.robots[i];
            if let Some(last) = a.last {
                let step = (p.x_m - last.x_m).hypot(p.y_m - last.y_m);
                a.path += step;
                a.max_ground = a.max_ground.max(step / self.period);
            }
            if initial {
                a.initial = Some(p);
            } else {
                a.max_v = a.max_v.max(r.cmd_v.abs());
                a.filtered_ticks += u32::from(r.filtered);
                a.max_w = a.max_w.max(r.cmd_omega.abs());
            }
            a.last = Some(p);
            a.last_z = r.base.translation[2];
            a.last_distance = r.distance_to_target;
            if a.success_t.is_none() && r.distance_to_target <= self.radius {
                a.success_t = Some(frame.time_s);
            }
        }
        if self.kin.len() < frame.kinematic.len() {
            self.kin.resize(frame.kinematic.len(), Acc::default());
        }
        for (i, k) in frame.kinematic.iter().enumerate() {
            let p = PlanarPose {
                x_m: k.x,
                y_m: k.y,
                yaw_rad: crate::geom::wrap_angle(k.theta),
            };
            let d = (k.x - self.target[0]).hypot(k.y - self.target[1]);
            let a = &mut self.kin[i];
            if let Some(last) = a.last {
                a.path += (p.x_m - last.x_m).hypot(p.y_m - last.y_m);
            }
            if initial {
                a.initial = Some(p);
            }
            a.last = Some(p);
            a.last_distance = d;
            if a.success_t.is_none() && d <= self.radius {
                a.success_t = Some(frame.time_s);
            }
        }
        self.last_time = frame.time_s;
    }

    /// The report so far. `meta` supplies the fields the observer calls do
    /// not carry.
    pub fn build(&self, meta: ReportMeta) -> RunReport {
        let robots: Vec<RobotReport> = self
            .robots
            .iter()
            .enumerate()
            .map(|(i, a)| RobotReport {
                name: self.names[i].clone(),
                initial: a.initial.unwrap_or(PlanarPose {
                    x_m: f64::NAN,
                    y_m: f64::NAN,
                    yaw_rad: f64::NAN,
                }),
                final_pose: a.last.unwrap_or(PlanarPose {
                    x_m: f64::NAN,
                    y_m: f64::NAN,
                    yaw_rad: f64::NAN,
                }),
                final_z_m: a.last_z,
                final_distance_m: a.last_distance,
                path_length_m: a.path,
                time_to_success_s: a.success_t,
                obstacle_contacts: a.contacts,
                touched_obstacle: a.contacts > 0,
                filtered_ticks: a.filtered_ticks,
                tipped_over: a.tipped,
                max_cmd_speed_mps: a.max_v,
                max_cmd_yaw_rate_rps: a.max_w,
                max_ground_speed_mps: a.max_ground,
            })
            .collect();
        let kinematic: Vec<KinematicRobotReport> = self
            .kin
            .iter()
            .map(|a| KinematicRobotReport {
                final_pose: a.last.unwrap(),
                final_distance_m: a.last_distance,
                path_length_m: a.path,
                time_to_success_s: a.success_t,
                passed_through_obstacle: a.contacts > 0,
            })
            .collect();
        let pd: Vec<f64> = robots.iter().map(|r| r.final_distance_m).collect();
        let physics = FleetStats::from_distances(&pd, self.radius);
        let (kin_stats, gap) = if kinematic.len() == robots.len() && !kinematic.is_empty() {
            let kd: Vec<f64> = kinematic.iter().map(|k| k.final_distance_m).collect();
            let ks = FleetStats::from_distances(&kd, self.radius);
            let pos_gap = robots
                .iter()
                .zip(&kinematic)
                .map(|(r, k)| {
                    (r.final_pose.x_m - k.final_pose.x_m).hypot(r.final_pose.y_m - k.final_pose.y_m)
                })
                .sum::<f64>()
                / robots.len() as f64;
            (
                Some(ks),
                Some(TransferGap {
                    mean_final_distance_gap_m: physics.mean_final_distance_m
                        - ks.mean_final_distance_m,
                    median_final_distance_gap_m: physics.median_final_distance_m
                        - ks.median_final_distance_m,
                    mean_final_position_gap_m: pos_gap,
                    success_fraction_gap: physics.success_fraction - ks.success_fraction,
                }),
            )
        } else {
            (None, None)
        };
        let fleet = FleetReport {
            physics,
            kinematic: kin_stats,
            transfer_gap: gap,
            max_cmd_speed_mps: robots
                .iter()
                .map(|r| r.max_cmd_speed_mps)
                .fold(0.0, f64::max),
            robots_touching_obstacles: robots.iter().filter(|r| r.touched_obstacle).count(),
            kinematic_through_obstacles: kinematic
                .iter()
                .filter(|k| k.passed_through_obstacle)
                .count(),
            robots_tipped_over: robots.iter().filter(|r| r.tipped_over).count(),
        };
        RunReport {
            format: REPORT_FORMAT.into(),
            format_version: REPORT_FORMAT_VERSION,
            scenario: meta.scenario,
            scenario_path: meta.scenario_path,
            policy: meta.policy,
            seed: meta.seed,
            completed: meta.completed,
            simulated_s: self.last_time,
            control_rate_hz: meta.control_rate_hz,
            timestep_s: meta.timestep_s,
            effective_track_factor: meta.effective_track_factor,
            target: meta.target,
            fleet,
            robots,
            kinematic,
            timing: meta.timing,
        }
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
    /// Target figures.
    pub target: TargetReport,
    /// Wall-clock figures.
    pub timing: Timing,
}

impl RunObserver for ReportBuilder {
    fn on_start(&mut self, scene: &SceneInfo, initial: &TickFrame<'_>) -> crate::Result<()> {
        self.names = scene.robot_names.clone();
        self.robots = vec![Acc::default(); scene.robot_names.len()];
        self.kin.clear();
        self.target = scene.target_xy;
        self.radius = scene.success_radius;
        self.period = 1.0 / scene.control_rate_hz;
        self.absorb(initial, true);
        Ok(())
    }

    fn on_tick(&mut self, frame: &TickFrame<'_>) -> crate::Result<()> {
        self.absorb(frame, false);
        Ok(())
    }

    fn on_event(&mut self, event: &RunEvent, _scene: &SceneInfo) -> crate::Result<()> {
        match event {
            RunEvent::ObstacleContact { robot, .. } => self.robots[*robot].contacts += 1,
            RunEvent::TippedOver { robot, .. } => self.robots[*robot].tipped = true,
            RunEvent::KinematicInsideObstacle { robot, .. } => {
                if let Some(a) = self.kin.get_mut(*robot) {
                    a.contacts += 1;
                }
            }
            RunEvent::EnteredSuccessRadius { .. } | RunEvent::SlideFilterEngaged { .. } => {}
        }
        Ok(())
    }
}
