//! The separation layer: robots that can collide yield to each other instead
//! of pushing.
//!
//! The policy is one robot's feedback law and knows nothing of the others:
//! a fleet sent to one target crowds it, and Huskies that push each other at
//! full torque climb onto each other and tip over. This layer changes a
//! command only where two robots are about to meet.
//!
//! Each robot's footprint is its URDF collision shapes' extent seen from
//! above, a rectangle in the base frame. Two disjoint rectangles are nearest
//! at a corner of one of them, so for every corner p of robot i and the
//! rectangle of robot j (and the other way round), the gap
//! h = sd_j(p) − `separation.margin_m` (sd_j the signed distance to j's
//! rectangle, negative inside) is a control barrier function: the pair must
//! keep ḣ ≥ −γ h, so a gap closes at most exponentially and never below
//! zero. With q the nearest point of j's rectangle and n the unit normal
//! from q to p, ḣ = n · (ṗ − q̇), and a body point w of a robot at (x, y, θ)
//! moves at v e + ω J (w − (x, y)) (e the heading, J the quarter turn),
//! linear in the command (v, ω). The pair's budget is split evenly, the
//! reciprocal, decentralised form of the safety barrier certificates of
//! Wang, Ames and Egerstedt (IEEE T-RO 2017): robot i keeps n · ṗ ≥ −γ h / 2
//! and robot j keeps −n · q̇ ≥ −γ h / 2, which needs only the other robot's
//! pose, not its command; when both keep theirs, ḣ ≥ −γ h. A robot parked
//! at the target takes no share, and the other then stops short of it on
//! its own.
//!
//! The command is the one closest to the policy's, in units of the speed
//! limits, that keeps every constraint and the limits: a small quadratic
//! programme in two variables, solved exactly (the unconstrained optimum, the
//! projections on each constraint line and the lines' crossings, the nearest
//! feasible one). Where no command keeps them all (robots already closer
//! than the margin, pressed from several sides), the constraints relax to
//! "do not close in", which standing still always meets.
//!
//! A barrier alone can deadlock: a robot blocked head-on has no constraint
//! that a turn would relieve, so it stops and waits for ever, and two or
//! three robots that meet on their way to the target hold each other far
//! from it, and two side by side can hold each other's turn towards the
//! target for ever. A robot whose command the layer has changed by more than
//! half of it therefore takes the nearest command that turns it right at half the
//! yaw-rate limit or more (left when reversing; often backing off a little
//! to swing its nose clear), where one keeps the constraints, and so slides
//! along what blocks it: the right-hand rule,
//! the same for every robot, so they pass each other and flow round a
//! crowd until they find room. Where no turn is free (two robots alongside:
//! either turn swings a corner into the other), the one later in fleet
//! order backs off for a second, which makes room for the earlier one to
//! turn.
//!
//! The right-hand rule turns a robot away from what blocks it, and a robot
//! that meets the crowd about the target head-on turns away from the target
//! too: it reversed back and forth at the crowd's edge (a median of 50
//! reversals per robot in fleet16). A robot blocked by one that lies in its
//! way to the target (within 60° of that direction) therefore slides round
//! the crowd instead, for up to three seconds: it heads along the
//! circle about the target, a little inwards, at 0.4 of the speed limit, the
//! nearest such command that keeps the constraints, until the policy's own
//! command is free again; to the right of a robot facing the target
//! (counterclockwise about it) for every robot, so sliding robots flow
//! the same way round and fill the gaps (docs/fleets.md has the figures).

mod footprint;
mod qp;

pub use footprint::Footprint;
use footprint::Placed;
use qp::{closest_feasible, solve, HalfPlane};

use crate::config::scenario::SeparationConfig;

/// A command smaller than this (in units of the limits) is not blocked: it
/// was not going anywhere.
const BLOCKED_MIN_COMMAND: f64 = 0.05;

/// How fast (a fraction of the speed limit) a robot that must yield backs
/// off.
const YIELD_SPEED: f64 = 0.3;

/// How long (s) a robot that must yield backs off.
const YIELD_S: f64 = 1.0;

/// The least turn (a fraction of the yaw-rate limit) of a blocked robot, in
/// a fixed sense for every robot, so two robots that block each other turn
/// the same way and pass (the right-hand rule of traffic).
const DEADLOCK_TURN: f64 = 0.5;

/// How long (s) a blocked robot slides round the crowd before its policy
/// has the command again (sooner where the policy's way opens).
const SLIDE_S: f64 = 3.0;

/// The speed of a sliding robot, a fraction of the speed limit.
const SLIDE_SPEED: f64 = 0.4;

/// The inward share of a sliding robot's heading (against 1 along the
/// circle about the target).
const SLIDE_INWARD: f64 = 0.3;

/// Yaw rate per radian of heading error of a sliding robot (in units of the
/// yaw-rate limit).
const SLIDE_TURN_GAIN: f64 = 1.0;

/// The layer of one run, for a group of robots that can meet each other.
#[derive(Debug, Clone)]
pub struct SeparationFilter {
    footprint: Footprint,
    margin_m: f64,
    rate: f64,
    limits: [f64; 2],
    /// Base origins farther apart than this cannot constrain each other
    /// within the limits (m).
    range_m: f64,
    /// Control ticks a robot that yields keeps backing off.
    yield_ticks: u32,
    /// Per row: ticks of backing off left, and in which sense (+1: it was
    /// driving forwards).
    backing_off: Vec<(u32, f64)>,
    /// Where the fleet is sent (m): a blocked robot slides round the crowd
    /// about it.
    target: [f64; 2],
    /// Control ticks a blocked robot keeps sliding.
    slide_ticks: u32,
    /// Per row: ticks of sliding left.
    sliding: Vec<u32>,
}

impl SeparationFilter {
    /// The layer for robots of `footprint` with the speed and yaw-rate
    /// limits `limits` (m/s, rad/s), applied once per control period
    /// `period_s`.
    pub fn new(
        config: &SeparationConfig,
        footprint: Footprint,
        limits: [f64; 2],
        period_s: f64,
        target: [f64; 2],
    ) -> Self {
        let reach = footprint.reach();
        // |n · ṗ| ≤ v_max + ω_max · reach, so a gap wider than this never binds.
        let binding_gap = 2.0 * (limits[0] + limits[1] * reach) / config.rate_hz;
        Self {
            footprint,
            margin_m: config.margin_m,
            rate: config.rate_hz,
            limits,
            range_m: 2.0 * reach + config.margin_m + binding_gap,
            yield_ticks: (YIELD_S / period_s).round().max(1.0) as u32,
            backing_off: Vec::new(),
            target,
            slide_ticks: (SLIDE_S / period_s).round().max(1.0) as u32,
            sliding: Vec::new(),
        }
    }

    /// Filter the commands (`controls`, rows × (v, ω), already within the
    /// limits) of robots at `states` (rows × (x, y, θ)); `changed[i]` tells
    /// whether row i's command changed.
    pub fn apply(&mut self, states: &[f64], controls: &mut [f64], changed: &mut [bool]) {
        let rows = states.len() / 3;
        self.backing_off.resize(rows, (0, 1.0));
        self.sliding.resize(rows, 0);
        let placed: Vec<Placed> = states.chunks_exact(3).map(Placed::new).collect();
        // Neighbours by a sweep along x (deterministic order).
        let mut order: Vec<usize> = (0..rows).collect();
        order.sort_by(|&a, &b| states[3 * a].total_cmp(&states[3 * b]).then(a.cmp(&b)));
        let mut constraints: Vec<Vec<HalfPlane>> = vec![Vec::new(); rows];
        // Whether a robot earlier in the fleet constrains this one.
        let mut yields = vec![false; rows];
        // Whether a robot nearer the target constrains this one.
        let mut inward_blocker = vec![false; rows];
        for (k, &i) in order.iter().enumerate() {
            for &j in &order[k + 1..] {
                let dx = states[3 * j] - states[3 * i];
                if dx > self.range_m {
                    break;
                }
                let dy = states[3 * j + 1] - states[3 * i + 1];
                if dx.hypot(dy) > self.range_m {
                    continue;
                }
                let (before_i, before_j) = (constraints[i].len(), constraints[j].len());
                self.corner_constraints(&placed, i, j, &mut constraints);
                self.corner_constraints(&placed, j, i, &mut constraints);
                let (grew_i, grew_j) = (
                    constraints[i].len() > before_i,
                    constraints[j].len() > before_j,
                );
                if grew_i || grew_j {
                    yields[i.max(j)] = true;
                }
                inward_blocker[i] |= grew_i && self.in_the_way(&states[3 * i..], &states[3 * j..]);
                inward_blocker[j] |= grew_j && self.in_the_way(&states[3 * j..], &states[3 * i..]);
            }
        }
        for (row, ((c, cons), flag)) in controls
            .chunks_exact_mut(2)
            .zip(&constraints)
            .zip(changed.iter_mut())
            .enumerate()
        {
            *flag = false;
            let backing = &mut self.backing_off[row];
            let sliding = &mut self.sliding[row];
            if cons.is_empty() {
                backing.0 = 0;
                *sliding = 0;
                continue;
            }
            let u0 = [c[0] / self.limits[0], c[1] / self.limits[1]];
            let mut u = solve(u0, cons);
            let asked = u0[0].hypot(u0[1]);
            let change = (u[0] - u0[0]).hypot(u[1] - u0[1]);
            let blocked = asked > BLOCKED_MIN_COMMAND && change > 0.5 * asked;
            if blocked && inward_blocker[row] && backing.0 == 0 && *sliding == 0 {
                *sliding = self.slide_ticks;
            } else if !blocked && change < 0.1 * asked {
                // The policy's way is open again.
                *sliding = 0;
            }
            if backing.0 > 0 {
                backing.0 -= 1;
                u = solve([-backing.1 * YIELD_SPEED, u0[1]], cons);
            } else if *sliding > 0 {
                *sliding -= 1;
                let slide = slide_command(&states[3 * row..3 * row + 3], self.target);
                if let Some(t) = closest_feasible(slide, cons) {
                    u = t;
                } else if yields[row] {
                    u = start_backing_off(backing, self.yield_ticks, u0, cons);
                }
            } else if blocked {
                // Blocked: the nearest command that turns right (left when
                // reversing) at least `DEADLOCK_TURN`, where one keeps the
                // constraints (see the module doc).
                let mut turning = cons.clone();
                turning.push(([0.0, -driving_sense(u0)], DEADLOCK_TURN));
                if let Some(t) = closest_feasible(u0, &turning) {
                    u = t;
                } else if yields[row] {
                    // No turn is free (alongside another robot, either turn
                    // swings a corner into it): the later robot in fleet
                    // order backs off for `YIELD_S` and makes room for the
                    // earlier one.
                    u = start_backing_off(backing, self.yield_ticks, u0, cons);
                }
            }
            if (u[0] - u0[0]).abs() > 1e-12 || (u[1] - u0[1]).abs() > 1e-12 {
                *flag = true;
                c[0] = u[0] * self.limits[0];
                c[1] = u[1] * self.limits[1];
            }
        }
    }

    /// Whether a robot at `other` (x, y, …) is in the way of one at `s`:
    /// within 60° of the direction to the target, as the crowd about the
    /// target is for a robot arriving at it (not one alongside).
    fn in_the_way(&self, s: &[f64], other: &[f64]) -> bool {
        let to_target = [self.target[0] - s[0], self.target[1] - s[1]];
        let to_other = [other[0] - s[0], other[1] - s[1]];
        let dot = to_target[0] * to_other[0] + to_target[1] * to_other[1];
        dot > 0.5 * to_target[0].hypot(to_target[1]) * to_other[0].hypot(to_other[1])
    }

    /// The constraints from robot `a`'s corners against robot `b`'s
    /// rectangle, on both rows, unless no command within the limits could
    /// break them.
    fn corner_constraints(
        &self,
        placed: &[Placed],
        a: usize,
        b: usize,
        constraints: &mut [Vec<HalfPlane>],
    ) {
        let (pa, pb) = (&placed[a], &placed[b]);
        for corner in self.footprint.corners() {
            let p = pa.world_point(corner);
            let (sd, q_body, n_body) = self.footprint.signed_distance(pb.body_point(p));
            let h = sd - self.margin_m;
            let bound = -0.5 * self.rate * h;
            let n = pb.rotate(n_body);
            let q = pb.world_point(q_body);
            let rate_a = pa.rate_along(n, p, self.limits);
            let rate_b = pb.rate_along(n, q, self.limits);
            for (row, coeff) in [(a, rate_a), (b, [-rate_b[0], -rate_b[1]])] {
                // Over the box |u| ≤ 1, coeff · u ≥ -(|coeff_0| + |coeff_1|).
                if bound > -(coeff[0].abs() + coeff[1].abs()) {
                    constraints[row].push((coeff, bound));
                }
            }
        }
    }
}

/// +1 for a command `u0` that drives forwards (or stands), −1 backwards.
fn driving_sense(u0: [f64; 2]) -> f64 {
    if u0[0] < 0.0 {
        -1.0
    } else {
        1.0
    }
}

/// Start a robot backing off for `yield_ticks` against the sense its
/// command `u0` drives in, keeping its turn; the command of the first tick.
fn start_backing_off(
    backing: &mut (u32, f64),
    yield_ticks: u32,
    u0: [f64; 2],
    cons: &[HalfPlane],
) -> [f64; 2] {
    let sense = driving_sense(u0);
    *backing = (yield_ticks, sense);
    solve([-sense * YIELD_SPEED, u0[1]], cons)
}

/// The command (in units of the limits) that slides a robot at `s`
/// (x, y, θ) round the crowd about `target`: heading along the circle about
/// it, to the right of a robot facing the target (counterclockwise about
/// it), a little inwards, at `SLIDE_SPEED`.
fn slide_command(s: &[f64], target: [f64; 2]) -> [f64; 2] {
    let inward = [target[0] - s[0], target[1] - s[1]];
    let r = inward[0].hypot(inward[1]).max(1e-9);
    let (ix, iy) = (inward[0] / r, inward[1] / r);
    let (tx, ty) = (iy, -ix);
    let heading = (ty + SLIDE_INWARD * iy).atan2(tx + SLIDE_INWARD * ix);
    let error = crate::geom::wrap_angle(heading - s[2]);
    let omega = (SLIDE_TURN_GAIN * error).clamp(-1.0, 1.0);
    [SLIDE_SPEED * error.cos().max(0.0), omega]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A Husky-like footprint: 1.0 m long, 0.7 m wide, centred on the base;
    /// margin 0.1 m, γ = 2 /s, limits 1 m/s and 2 rad/s; the target far off
    /// to the side (+y), so no robot on the x axis is in another's way.
    fn filter() -> SeparationFilter {
        filter_towards([0.0, 50.0])
    }

    fn filter_towards(target: [f64; 2]) -> SeparationFilter {
        let footprint = Footprint::of_extent([-0.5, 0.5, -0.35, 0.35]);
        let config = SeparationConfig {
            rate_hz: 2.0,
            ..SeparationConfig::default()
        };
        SeparationFilter::new(&config, footprint, [1.0, 2.0], 0.05, target)
    }

    #[test]
    fn a_robot_blocked_on_its_way_to_the_target_slides_round_the_crowd() {
        // Robot 0 drives at robot 1, parked between it and the target
        // (+x): it slides round the target to its right (so near,
        // backing a little to swing its nose clear) and keeps sliding for
        // SLIDE_S.
        let states = [-1.25, 0.0, 0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_2];
        let mut f = filter_towards([5.0, 0.0]);
        let mut controls = [1.0, 0.0, 0.0, 0.0];
        let mut changed = [false; 2];
        f.apply(&states, &mut controls, &mut changed);
        assert!(changed[0], "{controls:?}");
        assert!(controls[1] < -0.5, "turns right: {controls:?}");
        assert_eq!(f.sliding[0], f.slide_ticks - 1);
        assert_eq!(f.sliding[1], 0, "the parked robot asks for nothing");
        // The target off to the side: robot 1 is alongside the way, not in
        // it, and robot 0 takes the right-hand rule instead of sliding.
        let mut f = filter_towards([-1.25, 50.0]);
        let mut controls = [1.0, 0.0, 0.0, 0.0];
        f.apply(&states, &mut controls, &mut changed);
        assert!(changed[0]);
        assert_eq!(f.sliding[0], 0);
        // Apart again, the slide ends.
        let mut f = filter_towards([5.0, 0.0]);
        let mut controls = [1.0, 0.0, 0.0, 0.0];
        f.apply(&states, &mut controls, &mut changed);
        let apart = [-6.0, 0.0, 0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_2];
        let mut controls = [1.0, 0.0, 0.0, 0.0];
        f.apply(&apart, &mut controls, &mut changed);
        assert_eq!(controls, [1.0, 0.0, 0.0, 0.0]);
        assert_eq!(f.sliding[0], 0);
    }

    /// Two robots on the x axis, `gap` m between their noses, facing each
    /// other, commanded `(v, ω)` each.
    fn nose_to_nose(gap: f64, v: f64, w: f64) -> ([f64; 4], [bool; 2]) {
        let half = 0.5 + 0.5 * gap;
        let states = [-half, 0.0, 0.0, half, 0.0, std::f64::consts::PI];
        let mut controls = [v, w, v, w];
        let mut changed = [false; 2];
        filter().apply(&states, &mut controls, &mut changed);
        (controls, changed)
    }

    #[test]
    fn the_footprint_signed_distance_is_exact() {
        let f = Footprint::of_extent([-0.5, 0.5, -0.35, 0.35]);
        // Beside the long side, past a corner, and inside near the nose.
        let (d, q, n) = f.signed_distance([0.2, 1.35]);
        assert!((d - 1.0).abs() < 1e-12 && q == [0.2, 0.35] && n == [0.0, 1.0]);
        let (d, q, n) = f.signed_distance([0.8, -0.75]);
        assert!((d - 0.5).abs() < 1e-12 && q == [0.5, -0.35]);
        assert!((n[0] - 0.6).abs() < 1e-12 && (n[1] + 0.8).abs() < 1e-12);
        let (d, q, n) = f.signed_distance([0.45, 0.1]);
        assert!((d + 0.05).abs() < 1e-12 && q == [0.5, 0.1] && n == [1.0, 0.0]);
        assert!((f.reach() - 0.5f64.hypot(0.35)).abs() < 1e-12);
    }

    #[test]
    fn robots_far_apart_are_left_alone() {
        let mut f = filter();
        let states = [0.0, 0.0, 0.0, 10.0, 0.0, std::f64::consts::PI];
        let mut controls = [1.0, 0.3, 1.0, -0.2];
        let mut changed = [true; 2];
        f.apply(&states, &mut controls, &mut changed);
        assert_eq!(controls, [1.0, 0.3, 1.0, -0.2]);
        assert_eq!(changed, [false, false]);
    }

    #[test]
    fn head_on_robots_slow_to_the_barrier_rate() {
        // Each robot's share: n · ṗ ≥ -γ h / 2 with h = gap - margin, so at
        // full speed v ≤ γ h / 2 = h: at a 1.2 m gap (h = 1.1) full speed is
        // allowed; at 0.7 m (h = 0.6) it is cut to 0.6 m/s, straight on.
        assert_eq!(
            nose_to_nose(1.2, 1.0, 0.0),
            ([1.0, 0.0, 1.0, 0.0], [false, false])
        );
        let (c, changed) = nose_to_nose(0.7, 1.0, 0.0);
        assert_eq!(changed, [true, true]);
        for r in 0..2 {
            assert!(
                (c[2 * r] - 0.6).abs() < 1e-9 && c[2 * r + 1].abs() < 1e-9,
                "{c:?}"
            );
        }
        // Backing away is always allowed.
        assert_eq!(
            nose_to_nose(0.3, -1.0, 0.5),
            ([-1.0, 0.5, -1.0, 0.5], [false, false])
        );
    }

    #[test]
    fn a_blocked_robot_turns_right() {
        // At a 0.3 m gap (h = 0.2) straight on would be cut to 0.2 m/s: both
        // turn right (ω < 0), the same way, and so pass each other.
        let (c, changed) = nose_to_nose(0.3, 1.0, 0.0);
        assert_eq!(changed, [true, true]);
        for r in 0..2 {
            assert!(c[2 * r + 1] < -0.1, "{c:?}");
            assert!(c[2 * r] <= 0.2 + 1e-9, "{c:?}");
        }
    }

    /// The nearest approach of two footprints: the least signed distance of
    /// a corner of one to the other.
    fn footprint_gap(f: &SeparationFilter, a: &[f64], b: &[f64]) -> f64 {
        let (pa, pb) = (Placed::new(a), Placed::new(b));
        let one_way = |p: &Placed, q: &Placed| {
            f.footprint
                .corners()
                .iter()
                .map(|&c| {
                    f.footprint
                        .signed_distance(q.body_point(p.world_point(c)))
                        .0
                })
                .fold(f64::INFINITY, f64::min)
        };
        one_way(&pa, &pb).min(one_way(&pb, &pa))
    }

    #[test]
    fn robots_driven_at_each_other_keep_the_margin_and_pass() {
        // Two unicycles commanded straight at each other's start, stepped
        // with the layer at 20 Hz: their footprints never come nearer than
        // the margin (less one tick's first-order error), they do come near
        // it, and they get past each other.
        let mut f = filter();
        for angle in [0.0, 0.2, -0.3] {
            let mut s = [-4.0, 0.0, angle, 4.0, 0.0, std::f64::consts::PI + angle];
            let mut nearest = f64::INFINITY;
            for _ in 0..600 {
                let mut controls = [1.0, 0.0, 1.0, 0.0];
                for r in 0..2 {
                    // Each heads for the other's start.
                    let goal = if r == 0 { 4.0 } else { -4.0 };
                    let want = (0.0 - s[3 * r + 1]).atan2(goal - s[3 * r]);
                    let err = crate::geom::wrap_angle(want - s[3 * r + 2]);
                    controls[2 * r + 1] = (2.0 * err).clamp(-2.0, 2.0);
                    if (goal - s[3 * r]).abs() < 0.2 {
                        controls[2 * r] = 0.0;
                    }
                }
                let mut changed = [false; 2];
                f.apply(&s, &mut controls, &mut changed);
                for r in 0..2 {
                    let [v, w] = [controls[2 * r], controls[2 * r + 1]];
                    let th = s[3 * r + 2];
                    s[3 * r] += 0.05 * v * th.cos();
                    s[3 * r + 1] += 0.05 * v * th.sin();
                    s[3 * r + 2] += 0.05 * w;
                }
                nearest = nearest.min(footprint_gap(&f, &s[..3], &s[3..]));
            }
            assert!(nearest > 0.1 - 0.02, "angle {angle}: nearest {nearest}");
            assert!(nearest < 0.1 + 0.3, "angle {angle}: nearest {nearest}");
            assert!(
                s[0] > 2.0 && s[3] < -2.0,
                "angle {angle}: they did not pass: {s:?}"
            );
        }
    }

    #[test]
    fn the_nearest_feasible_command_is_exact() {
        // One constraint u_0 + u_1 ≥ 1 from u0 = (0, 0): the projection
        // (0.5, 0.5).
        let u = closest_feasible([0.0, 0.0], &[([1.0, 1.0], 1.0)]).unwrap();
        assert!((u[0] - 0.5).abs() < 1e-12 && (u[1] - 0.5).abs() < 1e-12);
        // With u_1 ≤ 0.2 as well: the vertex (0.8, 0.2).
        let u = closest_feasible([0.0, 0.0], &[([1.0, 1.0], 1.0), ([0.0, -1.0], -0.2)]).unwrap();
        assert!((u[0] - 0.8).abs() < 1e-12 && (u[1] - 0.2).abs() < 1e-12);
        // u_0 ≥ 1.5 leaves the box: no command.
        assert!(closest_feasible([0.0, 0.0], &[([1.0, 0.0], 1.5)]).is_none());
    }

    #[test]
    fn robots_pressed_together_may_only_move_apart() {
        // Three in a row, nose to tail and touching (0.1 m inside the
        // margin). The rear robot must back off at γ · 0.1 / 2 = 0.1 m/s;
        // the middle one, pressed from both sides, cannot satisfy both and
        // may only not close in (it stops); the front one drives on.
        let mut f = filter();
        let states = [-1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0];
        let mut controls = [1.0, 0.0, 1.0, 0.0, 1.0, 0.0];
        let mut changed = [false; 3];
        f.apply(&states, &mut controls, &mut changed);
        // (Blocked, the rear robot also turns right at half the limit, which
        // swings a front corner 0.35 m/s forwards: it backs off that much
        // more.)
        assert!((controls[0] + 0.45).abs() < 1e-9, "rear robot {controls:?}");
        assert!((controls[1] + 1.0).abs() < 1e-9, "rear robot {controls:?}");
        assert!(controls[2].abs() < 1e-9, "middle robot {controls:?}");
        assert_eq!(&controls[4..], &[1.0, 0.0], "front robot");
        assert_eq!(changed, [true, true, false]);
    }
}
