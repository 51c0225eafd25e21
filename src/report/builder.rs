//! [`ReportBuilder`]: the observer that accumulates a run's figures per
//! robot and per kinematic twin, and builds the [`RunReport`].

use super::{
    DistanceStats, DistributionMatch, DriveStats, FleetInteraction, FleetReport,
    KinematicRobotReport, PackingReport, PlanarPose, ReportMeta, RobotDrive, RobotReport,
    RunReport, SlotsMeta, TransferGap, MIN_PATH_RATIO_CHORD_M, REPORT_FORMAT,
    REPORT_FORMAT_VERSION,
};
use crate::sim::events::REVERSAL_DEAD_BAND_MPS;
use crate::sim::observe::{RunEvent, RunObserver, SceneInfo, TickFrame};
use crate::sim::pack::RELEASE_M;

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
    final_entry: Option<f64>,
    left_radius: u32,
    reversals: u32,
    ticks: u32,
    backward_ticks: u32,
    stuck_s: Option<f64>,
    stuck_now: bool,
    separation_ticks: u32,
    avoided_ticks: u32,
    boundary_follows: u32,
    schedule_reentries: u32,
    robot_contacts: u32,
    robot_contact_ticks: u32,
}

impl Acc {
    fn path_ratio(&self) -> Option<f64> {
        let (a, b) = (self.initial?, self.last?);
        let chord = (b.x_m - a.x_m).hypot(b.y_m - a.y_m);
        (chord >= MIN_PATH_RATIO_CHORD_M).then(|| self.path / chord)
    }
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
                if r.distance_to_target <= self.radius {
                    a.final_entry = Some(frame.time_s);
                }
            } else {
                a.max_v = a.max_v.max(r.cmd_v.abs());
                a.filtered_ticks += u32::from(r.filtered);
                a.separation_ticks += u32::from(r.separated);
                a.avoided_ticks += u32::from(r.avoided);
                a.robot_contact_ticks += u32::from(r.touching_robot);
                a.max_w = a.max_w.max(r.cmd_omega.abs());
                a.ticks += 1;
                a.backward_ticks += u32::from(r.cmd_v < -REVERSAL_DEAD_BAND_MPS);
                a.reversals = r.speed_reversals;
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
                drive: RobotDrive {
                    time_to_success_s: a.success_t,
                    final_entry_s: a.final_entry,
                    left_success_radius: a.left_radius,
                    speed_reversals: a.reversals,
                    backward_fraction: f64::from(a.backward_ticks) / f64::from(a.ticks.max(1)),
                    path_ratio: a.path_ratio(),
                    stuck_s: a.stuck_s,
                    stuck_at_end: a.stuck_now,
                },
                obstacle_contacts: a.contacts,
                touched_obstacle: a.contacts > 0,
                filtered_ticks: a.filtered_ticks,
                separation_ticks: a.separation_ticks,
                avoided_ticks: a.avoided_ticks,
                boundary_follows: a.boundary_follows,
                schedule_reentries: a.schedule_reentries,
                robot_contacts: a.robot_contacts,
                robot_contact_ticks: a.robot_contact_ticks,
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
        let physics = DistanceStats::of(&pd, self.radius);
        let (kin_stats, gap) = if kinematic.len() == robots.len() && !kinematic.is_empty() {
            let kd: Vec<f64> = kinematic.iter().map(|k| k.final_distance_m).collect();
            let ks = DistanceStats::of(&kd, self.radius);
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
                    mean_final_distance_gap_m: physics.mean_m - ks.mean_m,
                    median_final_distance_gap_m: physics.median_m - ks.median_m,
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
            drive: DriveStats::of(&robots.iter().map(|r| r.drive).collect::<Vec<_>>()),
            interaction: FleetInteraction {
                robot_contacts: robots.iter().map(|r| r.robot_contacts).sum::<u32>() / 2,
                robots_touching_robots: robots.iter().filter(|r| r.robot_contacts > 0).count(),
                robots_separated: robots.iter().filter(|r| r.separation_ticks > 0).count(),
                separation_ticks: robots.iter().map(|r| u64::from(r.separation_ticks)).sum(),
                distribution: DistributionMatch::of(
                    &robots
                        .iter()
                        .map(|r| [r.final_pose.x_m, r.final_pose.y_m])
                        .collect::<Vec<_>>(),
                    meta.target.mean_m,
                    meta.target.covariance_m2,
                    meta.seed,
                ),
                recentre_offset_m: meta.crowd.recentre_offset_m,
                packing: meta
                    .crowd
                    .slots
                    .as_ref()
                    .map(|s| packing_report(s, &robots, meta.target.mean_m)),
            },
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
            wheel_model: meta.wheel_model,
            target: meta.target,
            fleet,
            robots,
            kinematic,
            timing: meta.timing,
        }
    }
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
            RunEvent::EnteredSuccessRadius { robot, time_s } => {
                self.robots[*robot].final_entry = Some(*time_s);
            }
            RunEvent::LeftSuccessRadius { robot, .. } => {
                let a = &mut self.robots[*robot];
                a.left_radius += 1;
                a.final_entry = None;
            }
            RunEvent::Stuck { robot, time_s } => {
                let a = &mut self.robots[*robot];
                a.stuck_s.get_or_insert(*time_s);
                a.stuck_now = true;
            }
            RunEvent::Unstuck { robot, .. } => self.robots[*robot].stuck_now = false,
            RunEvent::RobotContact { robot, other, .. } => {
                self.robots[*robot].robot_contacts += 1;
                self.robots[*other].robot_contacts += 1;
            }
            RunEvent::BoundaryFollowStarted { robot, .. } => {
                self.robots[*robot].boundary_follows += 1;
            }
            RunEvent::ScheduleReentered { robot, .. } => {
                self.robots[*robot].schedule_reentries += 1;
            }
            RunEvent::SlideFilterEngaged { .. } | RunEvent::BoundaryFollowEnded { .. } => {}
        }
        Ok(())
    }
}

/// How the robots ended against their slots.
fn packing_report(meta: &SlotsMeta, robots: &[RobotReport], mean: [f64; 2]) -> PackingReport {
    let slots = &meta.slots;
    let errors: Vec<f64> = robots
        .iter()
        .zip(&meta.assigned)
        .map(|(r, &j)| (r.final_pose.x_m - slots[j][0]).hypot(r.final_pose.y_m - slots[j][1]))
        .collect();
    PackingReport {
        slots: slots.len(),
        spacing_m: meta.spacing_m,
        farthest_slot_m: slots
            .iter()
            .map(|s| (s[0] - mean[0]).hypot(s[1] - mean[1]))
            .fold(0.0, f64::max),
        robots_on_slot: errors.iter().filter(|&&e| e <= RELEASE_M).count(),
        max_slot_error_m: errors.iter().copied().fold(0.0, f64::max),
    }
}
