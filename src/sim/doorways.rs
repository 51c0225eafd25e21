//! Doorways: a fleet that can collide takes a narrow gap between obstacles
//! in turn.
//!
//! The separation layer keeps robots apart but has no notion of whose turn
//! a bottleneck is. Sixteen robots sent through a 3 m doorway all reached
//! its mouth together and held each other there: after 90 s, 28 of 128
//! were through (docs/fleets.md, "Doorways").
//!
//! A *doorway* is the narrowest gap between two parts of the avoidance's
//! band (`sim::avoidance`) narrower than [`WIDEST_DOOR_REACHES`] robot
//! reaches. Its *line* runs through the gap's middle, across the corridor
//! the robots' centres may use. A robot *needs* a doorway when it is in
//! the door's zone (half the gap and six reaches from its centre) on the
//! other side of the line from its goal; one that needs it and drives
//! towards it, or stands still, queues for it:
//!
//! - the queue is in order of distance to the door's centre; its head
//!   passes when its straight way to the centre is clear of the robots on
//!   its side, else the next in order goes first;
//! - a robot follows the one passing when it comes from the same side and
//!   that one is in the door's throat and a spacing nearer the centre (a
//!   platoon); from the other side only once the door is clear;
//! - a robot passes until it is across the line or out of the zone, or
//!   loses its turn when it has got no nearer the centre for a while (and
//!   may not queue again for as long);
//! - a waiting robot stands still, or makes room: away from a robot
//!   passing near it and out of the door's mouth.
//!
//! A waiting robot's policy clock is held, as a follower's is: the wait is
//! a detour in time. In the separation layer the robot passing has the way
//! ([`crate::sim::separation::SeparationFilter::set_passing`]).
//!
//! Every decision depends on the robots' poses, goals and commands only,
//! in a fixed order, so a run stays reproducible.

use crate::geom::steer_onto;
use crate::sim::avoidance::ObstacleAvoidance;
use std::f64::consts::PI;

/// The widest band gap (in robot reaches, the footprint's half diagonal)
/// that is a doorway: a robot turning sweeps a disc of its reach, so two
/// robots turning side by side need four; at three and more, queueing
/// gained nothing (a 4.8 m doorway for the Husky) or cost (a random layout
/// with a 4.4 m gap: 4 robots more than 3 m out became 20; docs/fleets.md).
pub const WIDEST_DOOR_REACHES: f64 = 3.0;

/// How far from a door's centre (reaches, beyond half its width) a robot
/// is in its zone: about three robot lengths, the room a queue of robots
/// drawn to the mouth along the walls takes.
const ZONE_REACHES: f64 = 6.0;

/// How far from a door's centre (reaches, beyond half its width) its mouth
/// reaches: a robot waiting there stands in the way of one coming through.
const MOUTH_REACHES: f64 = 4.0;

/// How near (reaches, centre to centre) a waiting robot may stand to one
/// passing: nearer, a passer's turn in place swings a corner into it.
const CLEAR_REACHES: f64 = 3.0;

/// How much nearer the centre (reaches) the robot passing ahead must be
/// for the next one from its side to follow it.
const SPACING_REACHES: f64 = 2.0;

/// How near the centre (reaches, beyond half the door's width) the robot
/// passing ahead must be for the next one from its side to follow it: in
/// the door's throat, past where robots from either flank merge.
const THROAT_REACHES: f64 = 2.0;

/// How far (m) beyond a door's line a goal must lie for a robot to need
/// the door: a goal on the line is reached beside the door, not through it.
const GOAL_BEYOND_M: f64 = 0.25;

/// How near (reaches) another robot's centre may stand to a robot's
/// straight way to a door's centre for the way to be clear: about its
/// width and a margin.
const WAY_CLEARANCE_REACHES: f64 = 1.5;

/// How long (s) a robot may pass without getting [`PASS_PROGRESS_M`]
/// nearer the door's centre before it loses its turn.
const PASS_STALL_S: f64 = 6.0;

/// See [`PASS_STALL_S`] (m).
const PASS_PROGRESS_M: f64 = 0.25;

/// A robot commanded slower than this (a fraction of the speed limit)
/// stands still.
const STILL_FRACTION: f64 = 0.05;

/// How fast a waiting robot makes room (a fraction of the speed limit).
const MAKE_ROOM_SPEED: f64 = 0.3;

/// How fast a waiting robot turns onto the way it makes room (yaw rate per
/// radian of heading error, as a fraction of the yaw-rate limit, at most
/// half of it).
const MAKE_ROOM_TURN_GAIN: f64 = 1.0;

/// A narrow gap between two parts of the band.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Doorway {
    /// The middle of the gap (m).
    pub centre: [f64; 2],
    /// Unit normal of the door's line: the way through the gap.
    pub through: [f64; 2],
    /// The gap's width (m): the corridor left to a robot's centre.
    pub width_m: f64,
}

impl Doorway {
    /// The doorway between two points on the band, one on each side.
    pub fn between(a: [f64; 2], b: [f64; 2]) -> Self {
        let across = [b[0] - a[0], b[1] - a[1]];
        let width_m = across[0].hypot(across[1]);
        let through = if width_m > 1e-12 {
            [-across[1] / width_m, across[0] / width_m]
        } else {
            [1.0, 0.0]
        };
        Self {
            centre: [0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])],
            through,
            width_m,
        }
    }

    /// The signed distance (m) of `p` from the door's line, positive on
    /// the side `through` points to.
    fn side(&self, p: [f64; 2]) -> f64 {
        (p[0] - self.centre[0]) * self.through[0] + (p[1] - self.centre[1]) * self.through[1]
    }

    /// The distance (m) of `p` from the door's centre.
    fn distance(&self, p: [f64; 2]) -> f64 {
        (p[0] - self.centre[0]).hypot(p[1] - self.centre[1])
    }
}

/// Where one robot stands with the doorways.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
enum Turn {
    #[default]
    Free,
    /// Waiting for door k.
    Waiting(usize),
    /// Passing through door k.
    Passing(usize),
}

/// How one robot with a doorway's turn gets on: its least distance to the
/// door's centre so far, and the ticks since it last got nearer.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Progress {
    nearest_m: f64,
    stalled_ticks: u32,
}

/// The doorways' queues of one fleet (the robots, or their twins).
#[derive(Debug, Clone)]
pub struct DoorwayQueues {
    doors: Vec<Doorway>,
    reach_m: f64,
    /// The speed and yaw-rate limits (m/s, rad/s).
    limits: [f64; 2],
    turns: Vec<Turn>,
    /// Per robot: how its passage gets on (while it passes).
    progress: Vec<Progress>,
    /// Per robot: ticks left in which it may not queue (it lost its turn).
    deferred: Vec<u32>,
    /// Ticks without progress after which a robot loses its turn, and for
    /// how many it then may not queue.
    stall_ticks: u32,
}

impl DoorwayQueues {
    /// The queues at `avoidance`'s doorways for `rows` robots of footprint
    /// reach `reach_m` (m) and speed and yaw-rate `limits` (m/s, rad/s),
    /// commanded every `period_s`; `None` where the layout has no doorway.
    pub fn new(
        avoidance: &ObstacleAvoidance,
        reach_m: f64,
        limits: [f64; 2],
        period_s: f64,
        rows: usize,
    ) -> Option<Self> {
        let doors: Vec<Doorway> = avoidance
            .gaps(WIDEST_DOOR_REACHES * reach_m)
            .into_iter()
            .map(|(a, b)| Doorway::between(a, b))
            .collect();
        (!doors.is_empty()).then(|| Self {
            doors,
            reach_m,
            limits,
            turns: vec![Turn::Free; rows],
            progress: vec![Progress::default(); rows],
            deferred: vec![0; rows],
            stall_ticks: (PASS_STALL_S / period_s).round().max(1.0) as u32,
        })
    }

    /// The doorways.
    pub fn doors(&self) -> &[Doorway] {
        &self.doors
    }

    /// Whether robot `row` has a doorway's turn.
    pub fn passes(&self, row: usize) -> bool {
        matches!(self.turns[row], Turn::Passing(_))
    }

    /// Whether robot `row` waits for a doorway.
    pub fn waits(&self, row: usize) -> bool {
        matches!(self.turns[row], Turn::Waiting(_))
    }

    /// Which way (a unit vector) robot `row`, waiting at `p` for door `k`,
    /// must move to make room: away from the robots passing nearer than
    /// [`CLEAR_REACHES`], and out of the door's mouth; `None` where it
    /// stands clear of both.
    fn room_to_make(
        &self,
        k: usize,
        row: usize,
        p: [f64; 2],
        pose: &impl Fn(usize) -> [f64; 3],
    ) -> Option<[f64; 2]> {
        let door = &self.doors[k];
        let mut away = [0.0, 0.0];
        let mut push = |from: [f64; 2], within: f64| {
            let (dx, dy) = (p[0] - from[0], p[1] - from[1]);
            let d = dx.hypot(dy);
            if d < within && d > 1e-9 {
                away[0] += dx / d;
                away[1] += dy / d;
            }
        };
        for q in (0..self.turns.len()).filter(|&q| q != row && self.turns[q] == Turn::Passing(k)) {
            let at = pose(q);
            push([at[0], at[1]], CLEAR_REACHES * self.reach_m);
        }
        push(
            door.centre,
            0.5 * door.width_m + MOUTH_REACHES * self.reach_m,
        );
        let norm = away[0].hypot(away[1]);
        (norm > 1e-6).then(|| [away[0] / norm, away[1] / norm])
    }

    /// Whether robot `row`'s straight way to door `k`'s centre is clear of
    /// the other robots on its side of the line (their centres at least
    /// [`WAY_CLEARANCE_REACHES`] from it): a robot whose way another
    /// stands in lets the next in the queue go first.
    fn clear_way(&self, k: usize, row: usize, pose: &impl Fn(usize) -> [f64; 3]) -> bool {
        let door = &self.doors[k];
        let [x, y, _] = pose(row);
        let side = door.side([x, y]);
        let way = [door.centre[0] - x, door.centre[1] - y];
        let length2 = way[0] * way[0] + way[1] * way[1];
        let clearance = WAY_CLEARANCE_REACHES * self.reach_m;
        (0..self.turns.len()).filter(|&q| q != row).all(|q| {
            let [qx, qy, _] = pose(q);
            if door.side([qx, qy]) * side <= 0.0 {
                return true;
            }
            let (dx, dy) = (qx - x, qy - y);
            let along = ((dx * way[0] + dy * way[1]) / length2.max(1e-12)).clamp(0.0, 1.0);
            (dx - along * way[0]).hypot(dy - along * way[1]) >= clearance
        })
    }

    /// Whether the robot at `p` driving to `goal` needs door `k`.
    fn needs(&self, k: usize, p: [f64; 2], goal: [f64; 2]) -> bool {
        let door = &self.doors[k];
        let zone = 0.5 * door.width_m + ZONE_REACHES * self.reach_m;
        let (side, beyond) = (door.side(p), door.side(goal));
        door.distance(p) < zone && side * beyond < 0.0 && beyond.abs() > GOAL_BEYOND_M
    }

    /// One tick: `states` rows (x, y, θ), `goals` per row, `controls` rows
    /// (v, ω) after the obstacle avoidance, changed in place for the
    /// robots that wait (`waiting[row]` set for them, cleared for the
    /// others).
    pub fn apply(
        &mut self,
        states: &[f64],
        goals: impl Fn(usize) -> [f64; 2],
        controls: &mut [f64],
        waiting: &mut [bool],
    ) {
        let rows = self.turns.len();
        let pose = |r: usize| [states[3 * r], states[3 * r + 1], states[3 * r + 2]];
        // Robots across the line or out of the zone are done with a door;
        // one that has passed without getting nearer it for
        // `PASS_STALL_S` loses its turn, and may not queue again for as
        // long (it cannot get through from where it is, and held the door
        // for the others).
        for r in 0..rows {
            self.deferred[r] = self.deferred[r].saturating_sub(1);
            if let Turn::Waiting(k) | Turn::Passing(k) = self.turns[r] {
                let p = pose(r);
                if !self.needs(k, [p[0], p[1]], goals(r)) {
                    self.turns[r] = Turn::Free;
                }
            }
            if let Turn::Passing(k) = self.turns[r] {
                let p = pose(r);
                let distance = self.doors[k].distance([p[0], p[1]]);
                let progress = &mut self.progress[r];
                if distance < progress.nearest_m - PASS_PROGRESS_M {
                    *progress = Progress {
                        nearest_m: distance,
                        stalled_ticks: 0,
                    };
                } else {
                    progress.stalled_ticks += 1;
                }
                if progress.stalled_ticks >= self.stall_ticks {
                    self.turns[r] = Turn::Free;
                    self.deferred[r] = self.stall_ticks;
                }
            }
        }
        for k in 0..self.doors.len() {
            let door = self.doors[k];
            let mut queue: Vec<(f64, usize)> = (0..rows)
                .filter(|&r| {
                    let [x, y, theta] = pose(r);
                    match self.turns[r] {
                        Turn::Waiting(j) => j == k,
                        Turn::Passing(_) => false,
                        // A robot that stands still joins the queue too
                        // (it is not going elsewhere); one that drives
                        // away from the door does not.
                        Turn::Free => {
                            let to_centre = [door.centre[0] - x, door.centre[1] - y];
                            let v = controls[2 * r];
                            let approach =
                                v * (theta.cos() * to_centre[0] + theta.sin() * to_centre[1]);
                            let still = v.abs() < STILL_FRACTION * self.limits[0];
                            (approach > 0.0 || still)
                                && self.deferred[r] == 0
                                && self.needs(k, [x, y], goals(r))
                        }
                    }
                })
                .map(|r| {
                    let p = pose(r);
                    (door.distance([p[0], p[1]]), r)
                })
                .collect();
            queue.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            let mut passing: Vec<(f64, f64)> = (0..rows)
                .filter(|&r| self.turns[r] == Turn::Passing(k))
                .map(|r| {
                    let p = pose(r);
                    (
                        door.side([p[0], p[1]]).signum(),
                        door.distance([p[0], p[1]]),
                    )
                })
                .collect();
            let spacing = SPACING_REACHES * self.reach_m;
            let throat = 0.5 * door.width_m + THROAT_REACHES * self.reach_m;
            let mut held = false;
            for (distance, r) in queue {
                let p = pose(r);
                let side = door.side([p[0], p[1]]).signum();
                let free = passing
                    .iter()
                    .all(|&(s, d)| s == side && d <= throat && d + spacing <= distance);
                held |= !free;
                if !held && self.clear_way(k, r, &pose) {
                    self.turns[r] = Turn::Passing(k);
                    self.progress[r] = Progress {
                        nearest_m: distance,
                        stalled_ticks: 0,
                    };
                    passing.push((side, distance));
                } else {
                    self.turns[r] = Turn::Waiting(k);
                }
            }
        }
        for r in 0..rows {
            waiting[r] = false;
            let Turn::Waiting(k) = self.turns[r] else {
                continue;
            };
            waiting[r] = true;
            let [x, y, theta] = pose(r);
            let away = self.room_to_make(k, r, [x, y], &pose);
            let u = &mut controls[2 * r..2 * r + 2];
            (u[0], u[1]) = (0.0, 0.0);
            let Some(away) = away else {
                continue;
            };
            // Along `away`, forwards or backwards, whichever needs the
            // smaller turn; the speed falls with the turn still to make.
            let forwards = theta.cos() * away[0] + theta.sin() * away[1] >= 0.0;
            let (sense, facing) = if forwards {
                (1.0, theta)
            } else {
                (-1.0, theta + PI)
            };
            let (speed, err) = steer_onto(
                away[1].atan2(away[0]),
                facing,
                MAKE_ROOM_SPEED * self.limits[0],
            );
            u[0] = sense * speed;
            u[1] = (MAKE_ROOM_TURN_GAIN * err).clamp(-0.5, 0.5) * self.limits[1];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    /// A door at the origin, 0.6 m wide, the way through along y, and
    /// robots of reach 0.6 m (zone 3.9 m, mouth 2.7 m, throat 1.5 m,
    /// spacing 1.2 m, passers kept 1.8 m clear).
    fn queues(rows: usize) -> DoorwayQueues {
        DoorwayQueues {
            doors: vec![Doorway::between([-0.3, 0.0], [0.3, 0.0])],
            reach_m: 0.6,
            limits: [1.0, 2.0],
            turns: vec![Turn::Free; rows],
            progress: vec![Progress::default(); rows],
            deferred: vec![0; rows],
            stall_ticks: 100,
        }
    }

    /// Robots at `at`, each heading straight for the door's centre at
    /// 1 m/s, all driving to a goal 6 m beyond the door.
    fn tick(q: &mut DoorwayQueues, at: &[[f64; 2]]) -> (Vec<f64>, Vec<bool>) {
        let states: Vec<f64> = at
            .iter()
            .flat_map(|p| [p[0], p[1], (-p[1]).atan2(-p[0])])
            .collect();
        let mut controls: Vec<f64> = at.iter().flat_map(|_| [1.0, 0.2]).collect();
        let mut waiting = vec![false; at.len()];
        q.apply(&states, |_| [0.0, -6.0], &mut controls, &mut waiting);
        (controls, waiting)
    }

    #[test]
    fn a_doorway_lies_between_the_two_sides_of_its_gap() {
        let door = Doorway::between([-0.3, 0.0], [0.3, 0.0]);
        assert_eq!(door.centre, [0.0, 0.0]);
        assert!((door.width_m - 0.6).abs() < 1e-12);
        assert!((door.through[1].abs() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn the_nearest_passes_and_the_others_stand_still() {
        let mut q = queues(3);
        let (controls, waiting) = tick(&mut q, &[[2.5, 2.5], [0.0, 2.0], [-2.6, 2.6]]);
        assert_eq!(waiting, [true, false, true]);
        // The passer keeps its command; the others, out of the mouth and
        // clear of the passer, stand still.
        assert_eq!(&controls[2..4], &[1.0, 0.2]);
        assert_eq!(&controls[0..2], &[0.0, 0.0]);
        assert_eq!(&controls[4..6], &[0.0, 0.0]);
        assert!(q.passes(1) && q.waits(0) && q.waits(2));
    }

    #[test]
    fn a_robot_follows_the_one_ahead_once_it_is_in_the_throat() {
        let mut q = queues(2);
        let (_, waiting) = tick(&mut q, &[[0.0, 1.0], [-3.2, 0.8]]);
        assert_eq!(waiting, [false, false]);
        // The one ahead still 2 m out, short of the 1.5 m throat.
        let mut q = queues(2);
        let (_, waiting) = tick(&mut q, &[[0.0, 2.0], [-3.2, 0.8]]);
        assert_eq!(waiting, [false, true]);
    }

    #[test]
    fn the_other_side_waits_until_the_door_is_clear_and_backs_out_of_the_mouth() {
        let mut q = queues(2);
        // Robot 0 comes through from above; robot 1, below, drives up to
        // a goal above.
        let states = [0.0, 1.0, -FRAC_PI_2, 0.0, -1.2, FRAC_PI_2];
        let mut controls = [1.0, 0.0, 1.0, 0.0];
        let mut waiting = [false; 2];
        let goals = |r: usize| if r == 0 { [0.0, -6.0] } else { [0.0, 6.0] };
        q.apply(&states, goals, &mut controls, &mut waiting);
        assert_eq!(waiting, [false, true]);
        // Robot 1 stands 1.2 m from the centre, in the mouth: it backs
        // straight out (it faces the door).
        assert!(
            controls[2] < -0.2 && controls[3].abs() < 1e-9,
            "{controls:?}"
        );
        // Once robot 0 is across the line, robot 1 goes.
        let states = [1.5, -3.0, -FRAC_PI_2, 0.0, -1.5, FRAC_PI_2];
        let mut controls = [1.0, 0.0, 1.0, 0.0];
        q.apply(&states, goals, &mut controls, &mut waiting);
        assert_eq!(waiting, [false, false]);
        assert_eq!(controls, [1.0, 0.0, 1.0, 0.0]);
    }

    #[test]
    fn a_robot_whose_way_another_stands_in_lets_the_next_go_first() {
        let mut q = queues(3);
        // Robot 2 stands between robot 0 and the door, driving away (so it
        // does not queue); robot 1 comes from the side.
        let states = [0.0, 2.0, -FRAC_PI_2, 3.0, 0.5, PI, 0.0, 1.0, FRAC_PI_2];
        let mut controls = [1.0, 0.0, 1.0, 0.0, 0.5, 0.0];
        let mut waiting = [false; 3];
        q.apply(&states, |_| [0.0, -6.0], &mut controls, &mut waiting);
        assert_eq!(waiting, [true, false, false]);
        assert!(q.passes(1));
    }

    #[test]
    fn a_robot_that_gets_no_nearer_loses_its_turn() {
        let mut q = queues(2);
        let at = [[0.0, 2.0], [2.5, 2.5]];
        for _ in 0..100 {
            let (_, waiting) = tick(&mut q, &at);
            assert_eq!(waiting, [false, true]);
        }
        // Held where it is for 100 ticks after its turn came: robot 1 goes,
        // and robot 0 may
        // not queue again for as long (it drives freely meanwhile).
        let (controls, waiting) = tick(&mut q, &at);
        assert_eq!(waiting, [false, false]);
        assert!(q.passes(1) && !q.passes(0));
        assert_eq!(&controls[0..2], &[1.0, 0.2]);
    }

    #[test]
    fn robots_driving_away_or_with_the_goal_on_their_side_do_not_queue() {
        let mut q = queues(2);
        let states = [0.0, 1.0, -FRAC_PI_2, 0.5, 1.2, FRAC_PI_2];
        let mut controls = [1.0, 0.0, 1.0, 0.0];
        let mut waiting = [false; 2];
        // Robot 0's goal is on its own side; robot 1's is across, but it
        // drives away from the door (+y).
        let goals = |r: usize| if r == 0 { [0.0, 6.0] } else { [0.0, -6.0] };
        q.apply(&states, goals, &mut controls, &mut waiting);
        assert_eq!(waiting, [false, false]);
        assert!(!q.passes(0) && !q.passes(1));
        // Out of the zone (0.3 + 3.6 m), nobody queues.
        let states = [0.0, 4.0, -FRAC_PI_2, 0.0, 5.0, -FRAC_PI_2];
        q.apply(&states, |_| [0.0, -6.0], &mut controls, &mut waiting);
        assert_eq!(waiting, [false, false]);
        assert!(!q.passes(0) && !q.passes(1));
    }
}
