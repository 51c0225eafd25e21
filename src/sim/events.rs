//! The run loop's event detection: what each robot has done so far (entered
//! the success radius, tipped over, met the slide filter, touched which
//! obstacle), and the [`RunEvent`]s of a tick from the change. The loop owns
//! the physics; this unit only compares a tick's frames with the past.

use crate::config::scenario::ObstacleConfig;
use crate::geom::obstacles::{ObstacleField, ObstacleSpec};
use crate::sim::observe::{RobotFrame, RunEvent, UnicycleState};

/// A robot counts as tipped over when its up axis' world-Z component drops
/// below this (60° from vertical).
pub const TIP_OVER_UP_Z: f64 = 0.5;

/// What one physical robot has done so far (each event fires once, except
/// obstacle contacts, which fire at every new touch).
#[derive(Debug, Clone, Default)]
struct RobotTrack {
    succeeded: bool,
    tipped: bool,
    filter_engaged: bool,
}

/// The detector of one run: `n` robots, their kinematic twins and the
/// scenario's obstacles.
pub struct EventDetector {
    radius: f64,
    robots: Vec<RobotTrack>,
    /// Per kinematic twin: its centre has been inside an obstacle's footprint.
    twin_inside: Vec<bool>,
    /// The obstacles' exact footprints (the twins' pass-through test).
    footprints: ObstacleField,
    obstacle_names: Vec<String>,
    /// Robot-major `n × obstacles` flags: touching during this tick, and
    /// during the last one.
    touching: Vec<bool>,
    was_touching: Vec<bool>,
}

impl EventDetector {
    /// A detector for `robots` robots and `twins` kinematic twins among
    /// `obstacles` (named `obstacle_names`, as built), with the success
    /// radius `radius` (m).
    pub fn new(
        robots: usize,
        twins: usize,
        obstacles: &[ObstacleConfig],
        obstacle_names: Vec<String>,
        radius: f64,
    ) -> Self {
        let specs: Vec<ObstacleSpec> = obstacles.iter().map(|o| o.footprint()).collect();
        let cells = robots * obstacle_names.len();
        Self {
            radius,
            robots: vec![RobotTrack::default(); robots],
            twin_inside: vec![false; twins],
            footprints: ObstacleField::new(&specs),
            obstacle_names,
            touching: vec![false; cells],
            was_touching: vec![false; cells],
        }
    }

    /// Robots that start inside the success radius have succeeded already
    /// (no event).
    pub fn start(&mut self, frames: &[RobotFrame]) {
        for (track, f) in self.robots.iter_mut().zip(frames) {
            track.succeeded = f.distance_to_target <= self.radius;
        }
    }

    /// The flags the physics marks this tick's obstacle contacts in
    /// ([`crate::sim::world::SimWorld::mark_obstacle_contacts`]).
    pub fn contacts_mut(&mut self) -> &mut [bool] {
        &mut self.touching
    }

    /// The events of the tick from `tick_start_s` to `time_s`, given the
    /// robots' frames at its end (with the tick's command and filter flag),
    /// their up axes' world-Z components and the twins' states.
    pub fn detect(
        &mut self,
        tick_start_s: f64,
        time_s: f64,
        frames: &[RobotFrame],
        up_z: impl Fn(usize) -> f64,
        twins: &[UnicycleState],
        events: &mut Vec<RunEvent>,
    ) {
        events.clear();
        for (j, (u, inside)) in twins.iter().zip(&mut self.twin_inside).enumerate() {
            if *inside {
                continue;
            }
            // The centre at the tick's end, against the exact footprint.
            if let Some(o) = self.footprints.first_containing(u.x, u.y) {
                *inside = true;
                events.push(RunEvent::KinematicInsideObstacle {
                    robot: j,
                    obstacle: self.obstacle_names[o].clone(),
                    time_s,
                });
            }
        }
        let n_obs = self.obstacle_names.len();
        for (i, (track, f)) in self.robots.iter_mut().zip(frames).enumerate() {
            if !track.succeeded && f.distance_to_target <= self.radius {
                track.succeeded = true;
                events.push(RunEvent::EnteredSuccessRadius { robot: i, time_s });
            }
            if !track.filter_engaged && f.filtered {
                track.filter_engaged = true;
                // At the start of the tick whose command it changed.
                events.push(RunEvent::SlideFilterEngaged {
                    robot: i,
                    time_s: tick_start_s,
                });
            }
            if !track.tipped && up_z(i) < TIP_OVER_UP_Z {
                track.tipped = true;
                events.push(RunEvent::TippedOver { robot: i, time_s });
            }
            for o in 0..n_obs {
                let idx = i * n_obs + o;
                if self.touching[idx] && !self.was_touching[idx] {
                    events.push(RunEvent::ObstacleContact {
                        robot: i,
                        obstacle: self.obstacle_names[o].clone(),
                        time_s,
                    });
                }
            }
        }
        std::mem::swap(&mut self.touching, &mut self.was_touching);
        self.touching.fill(false);
    }
}
