//! Obstacle avoidance in the policy's stage: the trained field, bent around
//! the scenario's obstacles before a robot gets near them.
//!
//! The learned policy is a feedback law of the pose alone: unless it was
//! trained around exactly these obstacles it drives straight into them, and
//! even then it relies on the training model's slide. This layer makes any
//! policy avoid any layout, planner-free, from the distance field D of the
//! obstacles' footprints grown by the robot's half diagonal plus
//! `margin_m` (the band the robot's centre keeps out of):
//!
//! - **Modulation** (after Khansari-Zadeh and Billard, 2012): within
//!   `range_m` of the band, a robot moving towards it has its direction of
//!   travel rotated towards the band's tangent, the more the nearer it is
//!   (tangent at the band): its heading turns, its speed falls with the
//!   cosine of the turn still to make.
//! - **Barrier**: the approach speed towards the band is at most
//!   `rate_hz` · D, so D never reaches 0 on the unicycle (Ames et al.).
//! - **Boundary following** (Bug2, Lumelsky and Stepanov, 1987): a robot
//!   blocked near the band (its target behind the band and out of sight)
//!   follows the band's boundary in one sense until it is nearer the target
//!   than where it started following and no longer blocked: the target on
//!   the free side, or the straight way to it clear of the band, as through
//!   a gap between two obstacles. That is what gets a robot out of a pocket
//!   (a concave corner, the inside of a U), where the modulation alone would
//!   hold it. The sense is the one whose way round is shorter, probed along
//!   the band's contour from where the follow begins (the layer knows the
//!   layout: the probe asks where each way would let the robot leave); where
//!   neither way leaves within the probe's reach, the one that turns towards
//!   the target.
//!
//! Elsewhere the policy's command passes unchanged. The slide filter
//! (`sim::safety`) stays behind this layer as the last resort; its band is
//! narrower, so with this layer on it rarely acts.

use crate::config::scenario::{AvoidanceConfig, ObstacleConfig};
use crate::geom::obstacles::ObstacleSpec;
use crate::geom::steer_onto;
use parts::{components, gaps_between};

/// Step of the finite differences of the distance field (m).
const GRADIENT_STEP_M: f64 = 1e-4;
/// Commands slower than this (m/s) have no direction of travel to bend.
const STILL_MPS: f64 = 1e-3;
/// How much nearer the target (m) than at the start of a follow a robot must
/// be to leave the boundary.
const LEAVE_PROGRESS_M: f64 = 0.25;
/// How far outside the band the target mean stays (m): obstacles nearer
/// the target than the band's growth are grown less.
const TARGET_CLEARANCE_M: f64 = 0.3;
/// No boundary follow begins nearer the target than this (m): there the
/// robot is bent along the band but not sent round it (a follow that began
/// a metre from the target could not get nearer to leave, and would take
/// the robot round the whole obstacle).
const FOLLOW_BEYOND_M: f64 = 3.0;
/// The least speed of a boundary follow, a fraction of the speed limit.
const FOLLOW_SPEED: f64 = 0.8;
/// A robot whose travel the layer bends keeps being bent until its travel
/// leaves the band by at least this (the cosine to the band's normal,
/// about 12°). Released at the tangent, the policy's turn brought the
/// travel back in at once and the two alternated tick by tick; a robot
/// inside a band, where the barrier stops all but outward motion, stood
/// still so for 40 s.
const RELEASE_OUTWARD: f64 = 0.2;

/// The least distance to the band (m) a straight way to the goal keeps for
/// the goal to count as in sight: a robot on it is kept outside by the
/// barrier, so a small margin suffices.
const CLEAR_WAY_MARGIN_M: f64 = 0.05;
/// The most sphere-tracing steps of a straight way's check.
const CLEAR_WAY_STEPS: usize = 64;

/// Step of the contour probe that picks a follow's sense (m).
const PROBE_STEP_M: f64 = 0.25;
/// The contour probe looks this far along the boundary (m), at most: far
/// enough round any obstacle of a scenario's size, and a bounded cost
/// (at most about 2 ms per follow begun among six obstacles, linear in
/// their number; measured on the 2-core AMD EPYC).
const PROBE_REACH_M: f64 = 150.0;

/// What one robot is doing about the obstacles.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum AvoidMode {
    /// Driven by the policy (bent near obstacles).
    #[default]
    Free,
    /// Following the band's boundary.
    Following {
        /// +1: along the counter-clockwise tangent of the outward normal
        /// (counter-clockwise round the obstacle, which is then on the
        /// robot's left); −1: the other way.
        sense: f64,
        /// Distance to the target when the follow began (m).
        hit_distance: f64,
        /// The part of the band whose boundary it follows: footprints whose
        /// contours `follow_distance_m` outside them meet.
        component: usize,
    },
}

/// What the layer did to one command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Avoided {
    /// The command (v m/s, ω rad/s), before saturation.
    pub v: f64,
    /// Yaw rate.
    pub omega: f64,
    /// Whether the command was changed.
    pub changed: bool,
}

/// The layer of a scenario's `[avoidance]` section, one mode per robot.
#[derive(Debug, Clone)]
pub struct ObstacleAvoidance {
    band: Vec<ObstacleSpec>,
    /// Per footprint of the band: which part of it the footprint belongs
    /// to. Footprints nearer each other than the narrowest open gap (about
    /// twice `follow_distance_m`, where their contours at that distance
    /// meet) form one part, whose boundary a follow traces. Across a wider
    /// gap (a doorway) a follow that took the nearer footprint's contour
    /// jumped to the far side's and went on along it.
    component: Vec<usize>,
    /// The pairs of footprints of one part nearer each other than the
    /// narrowest open gap: the gaps between them are closed to a straight
    /// way (see [`Self::clear_way`]).
    narrow_pairs: Vec<(usize, usize)>,
    config: AvoidanceConfig,
    /// Per robot: where it is driving (the target, or its slot when the
    /// fleet is packed: [`Self::set_goals`]).
    goals: Vec<[f64; 2]>,
    max_speed: f64,
    modes: Vec<AvoidMode>,
    /// Per robot: whether the layer bent its travel at the last tick.
    bending: Vec<bool>,
    /// Per robot: the sense of its last follow and where it ended.
    last_follow: Vec<Option<(f64, [f64; 2])>>,
}

impl ObstacleAvoidance {
    /// The layer for `rows` robots around `obstacles`, for a robot of
    /// `half_diagonal_m` driving at most `max_speed` to `target`; `None` when
    /// the section turns it off or there are no obstacles.
    pub fn new(
        config: &AvoidanceConfig,
        obstacles: &[ObstacleConfig],
        half_diagonal_m: f64,
        target: [f64; 2],
        max_speed: f64,
        rows: usize,
    ) -> Option<Self> {
        if !config.active(!obstacles.is_empty()) || obstacles.is_empty() {
            return None;
        }
        let grow = half_diagonal_m + config.margin_m;
        // An obstacle near the target is grown less, so that the target
        // stays `TARGET_CLEARANCE_M` outside the band (else no robot could
        // reach it, and one following the band would circle for ever).
        let band: Vec<ObstacleSpec> = obstacles
            .iter()
            .map(|o| {
                let target_gap = o.footprint().signed_distance(target[0], target[1]);
                o.grown_footprint(grow.min(target_gap - TARGET_CLEARANCE_M).max(0.0))
            })
            .collect();
        let (component, narrow_pairs) = components(&band, config.narrowest_open_gap());
        Some(Self {
            band,
            component,
            narrow_pairs,
            config: config.clone(),
            goals: vec![target; rows],
            max_speed,
            modes: vec![AvoidMode::Free; rows],
            bending: vec![false; rows],
            last_follow: vec![None; rows],
        })
    }

    /// Where each robot is driving, one point per row: a packed fleet's
    /// robots drive to their slots, and which side of a band is "behind"
    /// and when a follow may end depend on that point, not the target.
    /// `goals` are those of the rows from `first_row` on.
    pub fn set_goals(&mut self, first_row: usize, goals: &[[f64; 2]]) {
        self.goals[first_row..first_row + goals.len()].copy_from_slice(goals);
    }

    /// Where robot `row` is driving.
    pub fn goal(&self, row: usize) -> [f64; 2] {
        self.goals[row]
    }

    /// The narrowest gap narrower than `widest` (m) between each two parts
    /// of the band: a point on each side (`sim::doorways`).
    pub fn gaps(&self, widest: f64) -> Vec<([f64; 2], [f64; 2])> {
        gaps_between(&self.band, &self.component, widest)
    }

    /// Robot `row`'s mode.
    pub fn mode(&self, row: usize) -> AvoidMode {
        self.modes[row]
    }

    /// Whether robot `row`'s policy clock stands still: while it follows a
    /// boundary. The learned field is time-varying, made for robots that
    /// keep to its schedule; a detour must not use up the time the field
    /// gives a robot to reach the target.
    pub fn holds_clock(&self, row: usize) -> bool {
        self.follows_boundary(row)
    }

    /// Whether robot `row` follows the band's boundary.
    pub fn follows_boundary(&self, row: usize) -> bool {
        matches!(self.modes[row], AvoidMode::Following { .. })
    }

    /// The distance (m) from (x, y) to the band (negative inside).
    pub fn distance(&self, x: f64, y: f64) -> f64 {
        self.band
            .iter()
            .map(|s| s.signed_distance(x, y))
            .fold(f64::INFINITY, f64::min)
    }

    /// The distance (m) from (x, y) to the band's part `component`.
    fn distance_to(&self, component: usize, x: f64, y: f64) -> f64 {
        self.band
            .iter()
            .zip(&self.component)
            .filter(|(_, &c)| c == component)
            .map(|(s, _)| s.signed_distance(x, y))
            .fold(f64::INFINITY, f64::min)
    }

    /// The part of the band nearest (x, y).
    fn nearest_component(&self, x: f64, y: f64) -> usize {
        let (nearest, _) = self
            .band
            .iter()
            .enumerate()
            .map(|(k, s)| (k, s.signed_distance(x, y)))
            .fold((0, f64::INFINITY), |a, b| if b.1 < a.1 { b } else { a });
        self.component[nearest]
    }

    /// The band's outward unit normal at (x, y): the distance's gradient
    /// (where two footprints meet, the nearer one's).
    fn normal(&self, x: f64, y: f64) -> [f64; 2] {
        gradient(|x, y| self.distance(x, y), x, y)
    }

    /// The outward unit normal of the band's part `component` at (x, y).
    fn normal_to(&self, component: usize, x: f64, y: f64) -> [f64; 2] {
        gradient(|x, y| self.distance_to(component, x, y), x, y)
    }

    /// The command for robot `row` at `(x, y, θ)`, which the policy (after
    /// saturation) asked to do `(v, ω)`.
    pub fn apply(&mut self, row: usize, pose: [f64; 3], v: f64, omega: f64) -> Avoided {
        let [x, y, theta] = pose;
        let unchanged = Avoided {
            v,
            omega,
            changed: false,
        };
        let c = &self.config;
        let d = self.distance(x, y);
        let was_bending = std::mem::take(&mut self.bending[row]);
        // A follower's distance to its own part of the band (and below, the
        // part's normal): computed once a tick, for the leave test and the
        // follow command.
        let own_distance = match self.modes[row] {
            AvoidMode::Following { component, .. } => self.distance_to(component, x, y),
            AvoidMode::Free => d,
        };
        // Out of range (most robots, most ticks): nothing more to compute.
        match self.modes[row] {
            AvoidMode::Free if d >= c.range_m || v.abs() < STILL_MPS => return unchanged,
            AvoidMode::Following { sense, .. } if own_distance > c.range_m => {
                self.modes[row] = AvoidMode::Free;
                self.last_follow[row] = Some((sense, [x, y]));
                return unchanged;
            }
            _ => {}
        }
        let n = self.normal(x, y);
        let goal = self.goals[row];
        let to_target = [goal[0] - x, goal[1] - y];
        let target_distance = to_target[0].hypot(to_target[1]);
        let target_dir = if target_distance > 1e-9 {
            [
                to_target[0] / target_distance,
                to_target[1] / target_distance,
            ]
        } else {
            [0.0, 0.0]
        };
        let tangent = [-n[1], n[0]];

        // The followed part, its distance and normal, where the robot was
        // following at the start of the tick.
        let mut own = None;
        if let AvoidMode::Following {
            hit_distance,
            sense,
            component,
        } = self.modes[row]
        {
            let own_normal = self.normal_to(component, x, y);
            own = Some((component, (own_distance, own_normal)));
            if self.may_leave([x, y], own_normal, hit_distance, goal) {
                self.modes[row] = AvoidMode::Free;
                self.last_follow[row] = Some((sense, [x, y]));
            }
        }
        if self.modes[row] == AvoidMode::Free {
            if v.abs() < STILL_MPS {
                return unchanged;
            }
            let (s, co) = theta.sin_cos();
            let heading = [co, s];
            let travel = [v.signum() * co, v.signum() * s];
            let release = if was_bending { RELEASE_OUTWARD } else { 0.0 };
            if dot(travel, n) >= release {
                // Moving away from the band, or along it.
                return unchanged;
            }
            // Round the side that turns towards the target (the robot's
            // own direction of travel where the target is straight ahead).
            let towards = dot(target_dir, tangent);
            let side = if towards.abs() > 0.1 {
                towards
            } else {
                dot(travel, tangent)
            };
            let sense = if side >= 0.0 { 1.0 } else { -1.0 };
            if d < c.follow_within_m
                && target_distance > FOLLOW_BEYOND_M
                && self.blocked([x, y], n, goal)
            {
                // The shorter way round; where the probe finds none and
                // the band is met again near where the last follow ended,
                // the same way round (else a robot that the policy turns
                // back at a wall's end would follow it back the other way).
                let repeat = match self.last_follow[row] {
                    Some((last, at)) if (at[0] - x).hypot(at[1] - y) < c.range_m => Some(last),
                    _ => None,
                };
                let component = self.nearest_component(x, y);
                let sense = self
                    .shorter_way_round(component, [x, y], target_distance, goal)
                    .or(repeat)
                    .unwrap_or(sense);
                self.modes[row] = AvoidMode::Following {
                    sense,
                    hit_distance: target_distance,
                    component,
                };
            } else {
                // Bend the travel towards the tangent on its own side, and
                // out to `follow_distance_m` (a robot that starts inside
                // the band, where the barrier allows no approach at all,
                // must turn out before it can move).
                let w = smoothstep(1.0 - d / c.range_m);
                let out = c.follow_gain * (c.follow_distance_m - d).max(0.0);
                let bent = [
                    (1.0 - w) * travel[0] + w * (sense * tangent[0] + out * n[0]),
                    (1.0 - w) * travel[1] + w * (sense * tangent[1] + out * n[1]),
                ];
                let (v_new, err) =
                    steer_onto(bent[1].atan2(bent[0]), travel[1].atan2(travel[0]), v);
                self.bending[row] = true;
                return Avoided {
                    v: self.barrier(v_new, heading, n, d),
                    // The turn onto the bent travel takes over from the
                    // policy's as the band nears (added to it, a turn the
                    // policy fights could be too slow to skid the wheels).
                    // A slow command (a policy that dithers about v = 0
                    // while it turns) leaves its turn to the policy.
                    omega: {
                        let wt = w * (v.abs() / (0.5 * self.max_speed)).min(1.0);
                        (1.0 - wt) * omega + wt * err / c.turn_time_s
                    },
                    changed: true,
                };
            }
        }
        match self.modes[row] {
            AvoidMode::Following {
                sense, component, ..
            } => {
                // A follow begun this tick has no part measured yet.
                let own = match own {
                    Some((part, measured)) if part == component => measured,
                    _ => (
                        self.distance_to(component, x, y),
                        self.normal_to(component, x, y),
                    ),
                };
                self.follow(sense, theta, v, own, (d, n))
            }
            AvoidMode::Free => unchanged,
        }
    }

    /// Whether a follow that began `hit_distance` from `goal` may end at
    /// `p`, where the band's outward normal is `n`: nearer the goal, and
    /// not [`Self::blocked`] from it.
    fn may_leave(&self, p: [f64; 2], n: [f64; 2], hit_distance: f64, goal: [f64; 2]) -> bool {
        let distance = (goal[0] - p[0]).hypot(goal[1] - p[1]);
        distance < hit_distance - LEAVE_PROGRESS_M && !self.blocked(p, n, goal)
    }

    /// Whether the band stands between `p` (outward normal `n`) and `goal`:
    /// the goal lies beyond the band's local tangent and the straight way
    /// to it meets the band. The second test matters at a gap: there the
    /// normal points across the gap, so the goal beyond the gap looks
    /// "behind" by the normal alone and a follow went on past the gap.
    fn blocked(&self, p: [f64; 2], n: [f64; 2], goal: [f64; 2]) -> bool {
        let to_goal = [goal[0] - p[0], goal[1] - p[1]];
        dot(to_goal, n) < 0.0 && !self.clear_way(p, goal)
    }

    /// Whether the segment from `p` to `goal` stays outside the band, by
    /// sphere tracing the distance field (exact for every footprint, so a
    /// step of D never crosses the band), and out of the gaps between the
    /// footprints of one part: where two such footprints' distances sum to
    /// less than the narrowest open gap (a corridor too narrow for a follow
    /// to enter, which a robot leaving the boundary could thread only by
    /// luck). A way that grazes the band so closely that
    /// [`CLEAR_WAY_STEPS`] do not cover it counts as blocked.
    fn clear_way(&self, p: [f64; 2], goal: [f64; 2]) -> bool {
        let length = (goal[0] - p[0]).hypot(goal[1] - p[1]);
        if length < 1e-9 {
            return true;
        }
        let dir = [(goal[0] - p[0]) / length, (goal[1] - p[1]) / length];
        let mut t = 0.0;
        let closed = self.config.narrowest_open_gap();
        for _ in 0..CLEAR_WAY_STEPS {
            let q = [p[0] + t * dir[0], p[1] + t * dir[1]];
            let d = self.distance(q[0], q[1]);
            if d <= CLEAR_WAY_MARGIN_M {
                return false;
            }
            if self.narrow_pairs.iter().any(|&(i, j)| {
                self.band[i].signed_distance(q[0], q[1]) + self.band[j].signed_distance(q[0], q[1])
                    < closed
            }) {
                return false;
            }
            t += d;
            if t >= length {
                return true;
            }
        }
        false
    }

    /// The sense (+1 or −1, as [`AvoidMode::Following`]) in which a follow
    /// of the band's part `component` beginning at `start`, `hit_distance`
    /// from `goal`, reaches a point where it may leave after the shorter way
    /// along the part's contour `follow_distance_m` outside it; `None` where neither does
    /// within [`PROBE_REACH_M`] (or the contour closes first).
    fn shorter_way_round(
        &self,
        component: usize,
        start: [f64; 2],
        hit_distance: f64,
        goal: [f64; 2],
    ) -> Option<f64> {
        // The probe's steps along the contour in `sense` to the first point
        // where the follow may leave, within `most` steps.
        let way = |sense: f64, most: usize| -> Option<usize> {
            let level = self.config.follow_distance_m;
            let mut p = start;
            let mut n = self.normal_to(component, p[0], p[1]);
            for k in 1..=most {
                if n == [0.0, 0.0] {
                    return None;
                }
                p = [
                    p[0] - sense * PROBE_STEP_M * n[1],
                    p[1] + sense * PROBE_STEP_M * n[0],
                ];
                // Back onto the contour (two Newton steps on D).
                for _ in 0..2 {
                    let off = self.distance_to(component, p[0], p[1]) - level;
                    let n = self.normal_to(component, p[0], p[1]);
                    p = [p[0] - off * n[0], p[1] - off * n[1]];
                }
                n = self.normal_to(component, p[0], p[1]);
                if self.may_leave(p, n, hit_distance, goal) {
                    return Some(k);
                }
                // Round the whole contour without a way out.
                if k > 8 && (p[0] - start[0]).hypot(p[1] - start[1]) < PROBE_STEP_M {
                    return None;
                }
            }
            None
        };
        let reach = (PROBE_REACH_M / PROBE_STEP_M) as usize;
        // The other way only wins if strictly shorter: it need not look
        // further than the first way's length less a step.
        match way(1.0, reach) {
            Some(a) => Some(match way(-1.0, a - 1) {
                Some(_) => -1.0,
                None => 1.0,
            }),
            None => way(-1.0, reach).map(|_| -1.0),
        }
    }

    /// The command of a robot following the boundary in `sense`, at
    /// distance `d` with outward normal `n` from the part of the band it
    /// follows (`own`) and from the whole band (`band`): along the part's
    /// boundary, steering back to `follow_distance_m` outside it; forwards,
    /// at the policy's speed `v` or at least `FOLLOW_SPEED` of the limit,
    /// with the barrier of the whole band.
    fn follow(
        &self,
        sense: f64,
        theta: f64,
        v: f64,
        own: (f64, [f64; 2]),
        band: (f64, [f64; 2]),
    ) -> Avoided {
        let c = &self.config;
        let (d, n) = own;
        let tangent = [-n[1], n[0]];
        let pull = c.follow_gain * (c.follow_distance_m - d);
        let mut dir = [
            sense * tangent[0] + pull * n[0],
            sense * tangent[1] + pull * n[1],
        ];
        // Where another part of the band is the nearer (the far side of a
        // gap), the robot slides along it rather than into it, and is
        // pushed off it inside the follow distance as its own part's pull
        // would push it: the barrier held still, for the rest of a run, a
        // robot whose own part's contour lay across a gap with the far
        // side's band in the way.
        if band.0 < d {
            let m = band.1;
            let into = dot(dir, m).min(0.0);
            let push = c.follow_gain * (c.follow_distance_m - band.0).max(0.0);
            dir = [dir[0] + (push - into) * m[0], dir[1] + (push - into) * m[1]];
        }
        let speed = v.abs().max(FOLLOW_SPEED * self.max_speed);
        let (forward, err) = steer_onto(dir[1].atan2(dir[0]), theta, speed);
        let heading = [theta.cos(), theta.sin()];
        Avoided {
            v: self.barrier(forward, heading, band.1, band.0),
            omega: err / c.turn_time_s,
            changed: true,
        }
    }

    /// The speed `v` along `heading` limited so that the approach to the
    /// band is at most `rate_hz` · d.
    fn barrier(&self, v: f64, heading: [f64; 2], n: [f64; 2], d: f64) -> f64 {
        let closing = -v * dot(heading, n);
        if closing <= 0.0 {
            return v;
        }
        let allowed = self.config.rate_hz * d.max(0.0);
        if closing <= allowed {
            v
        } else {
            v * allowed / closing
        }
    }
}

/// The unit gradient of `f` at (x, y) by central differences; zero where
/// it vanishes.
fn gradient(f: impl Fn(f64, f64) -> f64, x: f64, y: f64) -> [f64; 2] {
    let h = GRADIENT_STEP_M;
    let gx = f(x + h, y) - f(x - h, y);
    let gy = f(x, y + h) - f(x, y - h);
    let len = gx.hypot(gy);
    if len < 1e-12 {
        return [0.0, 0.0];
    }
    [gx / len, gy / len]
}

fn dot(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

/// 0 at 0, 1 at 1, flat at both ends.
fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

mod head_on;
mod parts;
#[cfg(test)]
mod tests;
pub use head_on::HeadOnTurns;
