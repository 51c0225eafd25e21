//! The run loop's event detection: what each robot has done so far (entered
//! or left the success radius, reversed its commanded speed, tipped over, met
//! the slide filter or been held by it, touched which obstacle), and the
//! [`RunEvent`]s of a tick from the change. The loop owns the physics; this
//! unit only compares a tick's frames with the past.

use crate::config::scenario::ObstacleConfig;
use crate::geom::obstacles::{ObstacleField, ObstacleSpec};
use crate::sim::observe::{RobotFrame, RunEvent, UnicycleState};
use std::collections::BTreeSet;

/// A robot counts as tipped over when its up axis' world-Z component drops
/// below this (60° from vertical).
pub const TIP_OVER_UP_Z: f64 = 0.5;

/// Commanded speeds within this of zero (m/s) have no direction: a reversal
/// is a change of sign between two commands beyond it, and a tick counts as
/// driven backwards when its command is below minus it.
pub const REVERSAL_DEAD_BAND_MPS: f64 = 0.05;

/// How long (s) a robot must stay near one spot, outside the success radius
/// and mostly steered by the slide filter or the obstacle avoidance, to
/// count as stuck.
pub const STUCK_AFTER_S: f64 = 10.0;

/// How near (m) to the spot where it is held a stuck robot stays.
pub const STUCK_RADIUS_M: f64 = 1.0;

/// A robot that got this much nearer the target (m) over its hold window is
/// slow, not stuck (one creeping up to a target beside an obstacle).
pub const STUCK_PROGRESS_M: f64 = 0.5;

/// A layer holds a robot only where its policy asks to move: a tick counts
/// towards a hold when the filter or the avoidance changed the command and
/// the policy's own speed was at least this (m/s, twice the reversal dead
/// band). A time-varying field that waits near the target (its commands a
/// few cm/s) beside an obstacle is the policy's pace, not a trap.
pub const HOLD_MIN_POLICY_SPEED_MPS: f64 = 0.1;

/// What one physical robot has done so far. Tipping over and the slide
/// filter's first action fire once; entering and leaving the radius, being
/// stuck and freed, and obstacle contacts at every change.
#[derive(Debug, Clone, Default)]
struct RobotTrack {
    inside: bool,
    tipped: bool,
    filter_engaged: bool,
    /// Sign (±1) of the last command beyond the dead band, 0 before one.
    direction: i8,
    reversals: u32,
    /// Where the current hold window started, and its ticks (all, and those
    /// the filter changed).
    anchor: [f64; 2],
    anchor_s: f64,
    anchor_distance: f64,
    window_ticks: u32,
    window_filtered: u32,
    stuck: bool,
    following: bool,
}

impl RobotTrack {
    fn restart_window(&mut self, at: [f64; 2], distance: f64, time_s: f64) {
        self.anchor = at;
        self.anchor_distance = distance;
        self.anchor_s = time_s;
        self.window_ticks = 0;
        self.window_filtered = 0;
    }

    /// Count a reversal if `v` points against the last directed command.
    fn observe_speed(&mut self, v: f64) {
        if v.abs() <= REVERSAL_DEAD_BAND_MPS {
            return;
        }
        let sign = if v > 0.0 { 1 } else { -1 };
        if self.direction != 0 && sign != self.direction {
            self.reversals += 1;
        }
        self.direction = sign;
    }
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
    /// Robot pairs `(a, b)`, `a < b`, touching during this tick and during
    /// the last one: sets, not `n × n` flags, since few of a fleet's pairs
    /// touch at once (the flags of 100 000 robots took 20 GB); ordered, so
    /// the contact events come in pair order.
    robots_touching: BTreeSet<(usize, usize)>,
    robots_were_touching: BTreeSet<(usize, usize)>,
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
            robots_touching: BTreeSet::new(),
            robots_were_touching: BTreeSet::new(),
        }
    }

    /// Robots that start inside the success radius are inside already (no
    /// event); every hold window starts at the initial position.
    pub fn start(&mut self, frames: &[RobotFrame]) {
        for (track, f) in self.robots.iter_mut().zip(frames) {
            track.inside = f.distance_to_target <= self.radius;
            let [x, y, _] = f.base.translation;
            track.restart_window([x, y], f.distance_to_target, 0.0);
        }
    }

    /// The flags the physics marks this tick's obstacle contacts in
    /// ([`crate::sim::world::SimWorld::advance`]).
    pub fn contacts_mut(&mut self) -> &mut [bool] {
        &mut self.touching
    }

    /// The flags the physics marks this tick's robot–robot contacts in
    /// ([`crate::sim::world::SimWorld::mark_robot_contacts`]).
    pub fn robot_contacts_mut(&mut self) -> &mut BTreeSet<(usize, usize)> {
        &mut self.robots_touching
    }

    /// The events of the tick from `tick_start_s` to `time_s`, given the
    /// robots' frames at its end (with the tick's command and filter flag;
    /// their reversal counts are filled in here), their up axes' world-Z
    /// components and the twins' states.
    pub fn detect(
        &mut self,
        tick_start_s: f64,
        time_s: f64,
        frames: &mut [RobotFrame],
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
        for (i, (track, f)) in self.robots.iter_mut().zip(frames.iter_mut()).enumerate() {
            track.observe_speed(f.cmd_v);
            f.speed_reversals = track.reversals;
            let inside = f.distance_to_target <= self.radius;
            if inside != track.inside {
                track.inside = inside;
                events.push(if inside {
                    RunEvent::EnteredSuccessRadius { robot: i, time_s }
                } else {
                    RunEvent::LeftSuccessRadius { robot: i, time_s }
                });
            }
            Self::detect_hold(self.radius, i, track, f, time_s, events);
            if f.following != track.following {
                track.following = f.following;
                // At the start of the tick whose command it decided.
                events.push(if f.following {
                    RunEvent::BoundaryFollowStarted {
                        robot: i,
                        time_s: tick_start_s,
                    }
                } else {
                    RunEvent::BoundaryFollowEnded {
                        robot: i,
                        time_s: tick_start_s,
                    }
                });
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
        self.detect_robot_contacts(time_s, frames, events);
    }

    /// Robot pairs that started touching this tick, and which robots touch
    /// any other.
    fn detect_robot_contacts(
        &mut self,
        time_s: f64,
        frames: &mut [RobotFrame],
        events: &mut Vec<RunEvent>,
    ) {
        for &(a, b) in &self.robots_touching {
            frames[a].touching_robot = true;
            frames[b].touching_robot = true;
            if !self.robots_were_touching.contains(&(a, b)) {
                events.push(RunEvent::RobotContact {
                    robot: a,
                    other: b,
                    time_s,
                });
            }
        }
        std::mem::swap(&mut self.robots_touching, &mut self.robots_were_touching);
        self.robots_touching.clear();
    }

    /// The hold window: it restarts whenever the robot gets more than
    /// [`STUCK_RADIUS_M`] from where it started or [`STUCK_PROGRESS_M`]
    /// nearer the target (or is inside the success radius, or waits at a
    /// doorway); a window
    /// [`STUCK_AFTER_S`] long in which the filter or the avoidance changed at
    /// least half of the commands, each where the policy asked to move
    /// ([`HOLD_MIN_POLICY_SPEED_MPS`]), makes the robot stuck.
    fn detect_hold(
        radius: f64,
        robot: usize,
        track: &mut RobotTrack,
        f: &RobotFrame,
        time_s: f64,
        events: &mut Vec<RunEvent>,
    ) {
        let [x, y, _] = f.base.translation;
        let moved = (x - track.anchor[0]).hypot(y - track.anchor[1]) > STUCK_RADIUS_M;
        let progressed = track.anchor_distance - f.distance_to_target >= STUCK_PROGRESS_M;
        // A robot waiting for its turn at a doorway is held on purpose.
        if moved || progressed || f.distance_to_target <= radius || f.waiting {
            if track.stuck {
                track.stuck = false;
                events.push(RunEvent::Unstuck { robot, time_s });
            }
            track.restart_window([x, y], f.distance_to_target, time_s);
            return;
        }
        track.window_ticks += 1;
        let layer_acted = f.filtered || f.avoided;
        track.window_filtered +=
            u32::from(layer_acted && f.policy_cmd_v.abs() >= HOLD_MIN_POLICY_SPEED_MPS);
        let held = 2 * track.window_filtered >= track.window_ticks;
        if !track.stuck && held && time_s - track.anchor_s >= STUCK_AFTER_S - 1e-9 {
            track.stuck = true;
            events.push(RunEvent::Stuck { robot, time_s });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::observe::Pose3;

    fn frame(x: f64, v: f64, filtered: bool) -> RobotFrame {
        RobotFrame {
            base: Pose3 {
                translation: [x, 0.0, 0.1],
                ..Pose3::IDENTITY
            },
            wheel_angles: [0.0; 4],
            cmd_v: v,
            cmd_omega: 0.0,
            policy_cmd_v: v,
            wheel_speeds: [0.0; 4],
            distance_to_target: x.abs(),
            filtered,
            speed_reversals: 0,
            separated: false,
            avoided: false,
            following: false,
            waiting: false,
            touching_robot: false,
        }
    }

    /// Feed one robot `(x, v, filtered)` per tick of 0.05 s; the events and
    /// the last frame.
    fn run(ticks: &[(f64, f64, bool)]) -> (Vec<RunEvent>, RobotFrame) {
        let mut d = EventDetector::new(1, 0, &[], Vec::new(), 1.0);
        let (x0, _, _) = ticks[0];
        d.start(&[frame(x0, 0.0, false)]);
        let mut all = Vec::new();
        let mut events = Vec::new();
        let mut last = frame(x0, 0.0, false);
        for (k, &(x, v, f)) in ticks.iter().enumerate() {
            let mut frames = [frame(x, v, f)];
            let t = 0.05 * k as f64;
            d.detect(t, t + 0.05, &mut frames, |_| 1.0, &[], &mut events);
            all.extend(events.iter().cloned());
            last = frames[0];
        }
        (all, last)
    }

    /// A pair that starts touching is one event, however many ticks it
    /// stays in touch; events come in pair order, and every robot of a
    /// touching pair is flagged.
    #[test]
    fn robot_contacts_are_events_when_a_pair_starts_touching() {
        let mut d = EventDetector::new(3, 0, &[], Vec::new(), 0.1);
        let start = [frame(5.0, 0.0, false); 3];
        d.start(&start);
        let mut contacts = Vec::new();
        let mut events = Vec::new();
        let ticks: [&[(usize, usize)]; 4] = [&[(1, 2), (0, 2)], &[(0, 2)], &[], &[(0, 2)]];
        for (k, pairs) in ticks.into_iter().enumerate() {
            d.robot_contacts_mut().extend(pairs);
            let mut frames = start;
            let t = 0.05 * k as f64;
            d.detect(t, t + 0.05, &mut frames, |_| 1.0, &[], &mut events);
            let touching: Vec<bool> = frames.iter().map(|f| f.touching_robot).collect();
            assert_eq!(
                touching,
                (0..3)
                    .map(|i| pairs.iter().any(|&(a, b)| a == i || b == i))
                    .collect::<Vec<_>>()
            );
            contacts.extend(events.iter().filter_map(|e| match *e {
                RunEvent::RobotContact { robot, other, .. } => Some((k, robot, other)),
                _ => None,
            }));
        }
        assert_eq!(contacts, [(0, 0, 2), (0, 1, 2), (3, 0, 2)]);
    }

    #[test]
    fn reversals_count_sign_changes_beyond_the_dead_band() {
        // +, small -, +, -, (zero), -, +: two reversals (+ to -, - to +);
        // the small negative command is inside the dead band, so + to +.
        let vs = [0.5, -0.04, 0.6, -0.3, 0.0, -0.2, 0.8];
        let ticks: Vec<_> = vs.iter().map(|&v| (10.0, v, false)).collect();
        let (_, last) = run(&ticks);
        assert_eq!(last.speed_reversals, 2);
    }

    #[test]
    fn entering_and_leaving_the_radius_are_events() {
        let (events, _) = run(&[
            (3.0, 1.0, false),
            (0.5, 1.0, false),
            (1.5, 1.0, false),
            (0.2, 1.0, false),
        ]);
        let kinds: Vec<&str> = events
            .iter()
            .map(|e| match e {
                RunEvent::EnteredSuccessRadius { .. } => "in",
                RunEvent::LeftSuccessRadius { .. } => "out",
                _ => "other",
            })
            .collect();
        assert_eq!(kinds, ["in", "out", "in"]);
    }

    #[test]
    fn a_robot_held_by_the_filter_is_stuck_and_freed_when_it_moves_away() {
        let hold = (STUCK_AFTER_S / 0.05).round() as usize;
        // Held at x = 9 (wobbling 0.3 m) with the filter acting on 2 of 3
        // ticks; then it drives off.
        let mut ticks: Vec<_> = (0..hold + 10)
            .map(|k| (9.0 + 0.3 * (k as f64 * 0.7).sin(), 0.5, k % 3 != 0))
            .collect();
        ticks.extend((1..=30).map(|k| (9.0 - 0.1 * k as f64, 0.5, false)));
        let (events, _) = run(&ticks);
        let stuck: Vec<f64> = events
            .iter()
            .filter_map(|e| match e {
                RunEvent::Stuck { time_s, .. } => Some(*time_s),
                _ => None,
            })
            .collect();
        assert_eq!(stuck.len(), 1, "{events:?}");
        assert!(
            (stuck[0] - STUCK_AFTER_S).abs() < 0.06,
            "stuck at {}",
            stuck[0]
        );
        assert!(events.iter().any(|e| matches!(e, RunEvent::Unstuck { .. })));
        // The same wobble without the filter is only slow, not stuck.
        let free: Vec<_> = ticks.iter().map(|&(x, v, _)| (x, v, false)).collect();
        let (events, _) = run(&free);
        assert!(!events.iter().any(|e| matches!(e, RunEvent::Stuck { .. })));
    }

    #[test]
    fn a_robot_creeping_towards_the_target_beside_an_obstacle_is_not_stuck() {
        // Steered on every tick, 0.9 m nearer the target over 12 s (within
        // the 1 m hold radius): slow, not stuck. The same without progress is.
        let ticks = (12.0 / 0.05) as usize;
        let creep: Vec<_> = (0..ticks)
            .map(|k| (3.0 - 0.9 * k as f64 / ticks as f64, 0.1, true))
            .collect();
        let (events, _) = run(&creep);
        assert!(
            !events.iter().any(|e| matches!(e, RunEvent::Stuck { .. })),
            "{events:?}"
        );
        let still: Vec<_> = (0..ticks).map(|_| (3.0, 0.1, true)).collect();
        let (events, _) = run(&still);
        assert!(events.iter().any(|e| matches!(e, RunEvent::Stuck { .. })));
    }

    #[test]
    fn a_robot_whose_policy_waits_beside_an_obstacle_is_not_stuck() {
        // Steered on every tick for 12 s without progress, but the policy
        // itself asks for 3 cm/s (a time-varying field waiting near the
        // target): its pace, not a hold. Asking for 0.5 m/s, it is held.
        let ticks = (12.0 / 0.05) as usize;
        let waiting: Vec<_> = (0..ticks).map(|_| (1.3, 0.03, true)).collect();
        let (events, _) = run(&waiting);
        assert!(
            !events.iter().any(|e| matches!(e, RunEvent::Stuck { .. })),
            "{events:?}"
        );
        let pushing: Vec<_> = (0..ticks).map(|_| (1.3, 0.5, true)).collect();
        let (events, _) = run(&pushing);
        assert!(events.iter().any(|e| matches!(e, RunEvent::Stuck { .. })));
    }
}
