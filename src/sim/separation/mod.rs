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
//! "do not close in", which standing still always meets (for robots that
//! move exactly as commanded, "not faster than 1 mm/s": see
//! [`SeparationFilter::with_relaxed_closing`]).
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
//! either turn swings a corner into the other), the one that gives way
//! backs off for a second, which makes room for the other to turn: where
//! one of them follows an obstacle's boundary, the one driving towards the
//! other while the other does not (the robot behind in a queue, the one
//! that merges into the lane), else the later in fleet order. Where it
//! cannot (pinned from behind), the other one yields
//! once both have stood still for two seconds: it drives on straight where
//! it can, else backs off. A pair inside the margin may
//! only not close in, which leaves little more than driving straight: a
//! robot backing off keeps its policy's turn only where that still lets it
//! move.
//!
//! The right-hand rule turns a robot away from what blocks it, and a robot
//! that meets the crowd about the target head-on turns away from the target
//! too: it reversed back and forth at the crowd's edge (a median of 50
//! reversals per robot in fleet16). A robot blocked by one that lies in its
//! way to the target (within 60° of that direction) therefore slides round
//! the crowd instead, for up to three seconds: it heads along the
//! circle about the target, a little inwards, at 0.4 of the speed limit, the
//! nearest such command that keeps the constraints, until the policy's own
//! command is free again. A crowd forms on the side its robots came from,
//! so each slide goes round towards the crowd's thin side: the side, within
//! 60° of the robot's bearing from the target, where fewer robots lie.
//! A robot pinned nose first in a pocket of the crowd cannot turn to
//! slide (the nearest command to its slide is standing still, and it
//! "slid" in place for the rest of the run, docs/fleets.md): it first
//! backs out straight, away from the target, for at most a second of the
//! slide, until a turn is free.
//!
//! Two robots that meet alongside, nearly parallel, hold each other's turn
//! and would drive on in lockstep; the one that gives way waits while its
//! turn is held and its way ahead is free, so the other draws ahead
//! (docs/fleets.md has the figures).

mod footprint;
mod manoeuvres;
mod qp;

pub use footprint::Footprint;
use footprint::Placed;
pub(crate) use manoeuvres::outward_sense;
use manoeuvres::{back_off_command, driving_sense, slide_command, slide_sense, start_yielding};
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

/// How long (s) a blocked robot that gives way to none of the robots that
/// constrain it, and every one of them, stand still before it yields.
const STALL_S: f64 = 2.0;

/// How long (s) a blocked robot slides round the crowd before its policy
/// has the command again (sooner where the policy's way opens).
const SLIDE_S: f64 = 3.0;

/// How often (s) at most a robot pinned in a pocket backs out of it.
const BACK_OUT_EVERY_S: f64 = 10.0;

/// The speed of a sliding robot, a fraction of the speed limit.
const SLIDE_SPEED: f64 = 0.4;

/// The inward share of a sliding robot's heading (against 1 along the
/// circle about the target).
const SLIDE_INWARD: f64 = 0.3;

/// Yaw rate per radian of heading error of a sliding robot (in units of the
/// yaw-rate limit).
const SLIDE_TURN_GAIN: f64 = 1.0;

/// The half-width (rad) of the sectors about the target, on either side of
/// a sliding robot's bearing, whose robots tell the crowd's thin side.
const THIN_SIDE_SECTOR_RAD: f64 = std::f64::consts::FRAC_PI_3;

/// Two robots whose headings differ by less than this (rad) and whose
/// centres are abreast drive alongside each other.
const ALONGSIDE_HEADING_RAD: f64 = 0.2;

/// How fast (m/s) a gap may close, where no command keeps every constraint,
/// for robots that move exactly as commanded (the contact wheel model, see
/// [`SeparationFilter::with_relaxed_closing`]).
pub const EXACT_MOTION_CLOSING_MPS: f64 = 1e-3;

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
    /// How far apart (m) two robots' centres may be, along and across the
    /// heading, and still be [`Self::abreast`]: half a length, and a width
    /// plus both margins.
    abreast_within_m: [f64; 2],
    /// Control ticks a robot that yields keeps backing off.
    yield_ticks: u32,
    /// Per row: what each robot is in the middle of.
    rows: Vec<RowState>,
    /// Where the fleet is sent (m): a blocked robot slides round the crowd
    /// about it.
    target: [f64; 2],
    /// Control ticks a blocked robot keeps sliding.
    slide_ticks: u32,
    /// Control ticks between the starts of two back-outs of one robot.
    back_out_every_ticks: u32,
    /// Control ticks a blocked robot that gives way to none of the robots
    /// that constrain it, and every one of them, stand still before it
    /// yields.
    stall_ticks: u32,
    /// How fast (m/s) a gap may close where no command keeps every
    /// constraint (0: not at all).
    relaxed_closing_mps: f64,
    /// Each row's own goal, where robots have one (their slots).
    goals: Vec<[f64; 2]>,
    /// Per row: whether it follows an obstacle's boundary (the avoidance's
    /// mode).
    following: Vec<bool>,
    /// Per row: whether it has a doorway's turn (`sim::doorways`).
    passing: Vec<bool>,
}

/// What one robot of the layer is in the middle of, carried from tick to
/// tick.
#[derive(Debug, Clone, Copy)]
struct RowState {
    /// Ticks of yielding left, and the sense the robot moves against (+1:
    /// it backs off from driving forwards; −1: it drives on).
    backing: (u32, f64),
    /// Ticks of sliding left, and which way round the target (+1
    /// counterclockwise).
    sliding: (u32, f64),
    /// Consecutive ticks standing still among others (blocked, backing off
    /// or parked).
    stalled: u32,
    /// Ticks left of backing out of a pocket, and ticks since the last
    /// back-out began.
    backing_out: (u32, u32),
}

impl Default for RowState {
    fn default() -> Self {
        Self {
            backing: (0, 1.0),
            sliding: (0, 1.0),
            stalled: 0,
            backing_out: (0, u32::MAX),
        }
    }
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
        let [length, width] = [0, 1].map(|k| footprint.max[k] - footprint.min[k]);
        let abreast_within_m = [0.5 * length, width + 2.0 * config.margin_m];
        Self {
            footprint,
            margin_m: config.margin_m,
            rate: config.rate_hz,
            limits,
            range_m: 2.0 * reach + config.margin_m + binding_gap,
            abreast_within_m,
            yield_ticks: ticks_in(YIELD_S, period_s),
            rows: Vec::new(),
            target,
            slide_ticks: ticks_in(SLIDE_S, period_s),
            back_out_every_ticks: ticks_in(BACK_OUT_EVERY_S, period_s),
            stall_ticks: ticks_in(STALL_S, period_s),
            relaxed_closing_mps: 0.0,
            goals: Vec::new(),
            following: Vec::new(),
            passing: Vec::new(),
        }
    }

    /// Let gaps close at up to `mps` where no command keeps every
    /// constraint. Robots whose wheels slip break ties on their own; robots
    /// that move exactly as commanded can end alongside with headings a
    /// hair apart (0.0002 rad), inside the margin, where driving either way
    /// closes their gap by a fraction of a millimetre per second: "not at
    /// all" then left pairs standing, or rocking back and forth together,
    /// 10-14 m out for the rest of a run (docs/fleets.md).
    pub fn with_relaxed_closing(mut self, mps: f64) -> Self {
        self.relaxed_closing_mps = mps;
        self
    }

    /// Give each row its own goal (m), its slot ([`crate::sim::pack`]): a
    /// robot abreast of another on its way to a slot beside the other's is
    /// not in its way (fleet64 seed 412 held such a pair 12.5 m out).
    pub fn set_goals(&mut self, goals: &[[f64; 2]]) {
        self.goals.clear();
        self.goals.extend_from_slice(goals);
    }

    /// Mark the rows that follow an obstacle's boundary: of two
    /// robots that block each other where one of them does, the one that
    /// drives towards the other gives way (elsewhere the later in fleet
    /// order).
    pub fn set_following(&mut self, rows: impl IntoIterator<Item = bool>) {
        self.following.clear();
        self.following.extend(rows);
    }

    /// Mark the rows that have a doorway's turn: of two robots that block
    /// each other where one of them has it, the other gives way, and the
    /// one with the turn never yields to it (the robots about a doorway
    /// stand still or back away to make room for it).
    pub fn set_passing(&mut self, rows: impl IntoIterator<Item = bool>) {
        self.passing.clear();
        self.passing.extend(rows);
    }

    /// Filter the commands (`controls`, rows × (v, ω), already within the
    /// limits) of robots at `states` (rows × (x, y, θ)); `changed[i]` tells
    /// whether row i's command changed.
    pub fn apply(&mut self, states: &[f64], controls: &mut [f64], changed: &mut [bool]) {
        let rows = states.len() / 3;
        self.rows.resize(rows, RowState::default());
        let placed: Vec<Placed> = states.chunks_exact(3).map(Placed::new).collect();
        // Neighbours by a sweep along x (deterministic order).
        let mut order: Vec<usize> = (0..rows).collect();
        order.sort_by(|&a, &b| states[3 * a].total_cmp(&states[3 * b]).then(a.cmp(&b)));
        let mut constraints: Vec<Vec<HalfPlane>> = vec![Vec::new(); rows];
        // Whether this robot gives way to one that constrains it
        // ([`Self::gives_way`]).
        let mut yields = vec![false; rows];
        // Whether a robot nearer the target constrains this one.
        let mut inward_blocker = vec![false; rows];
        // Who had stood still for `STALL_S` by the last tick, and whether
        // every robot that constrains each one had.
        let stuck_before: Vec<bool> = self
            .rows
            .iter()
            .map(|r| r.stalled >= self.stall_ticks)
            .collect();
        let mut neighbours_stuck = vec![true; rows];
        // Whether a robot this one gives way to drives alongside it
        // (waiting for a parked one to draw ahead would be for ever).
        let mut alongside = vec![false; rows];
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
                    let gives_way = self.gives_way(i, j, states, controls);
                    yields[gives_way] = true;
                    let has_way = i + j - gives_way;
                    if controls[2 * has_way].abs() > BLOCKED_MIN_COMMAND * self.limits[0]
                        && self.abreast(&states[3 * i..], &states[3 * j..])
                    {
                        alongside[gives_way] = true;
                    }
                }
                // The robot with a doorway's turn yields to nobody
                // without it.
                let yields_to = |a: usize, b: usize| self.passes(b) || !self.passes(a);
                neighbours_stuck[i] &= !grew_i || (stuck_before[j] && yields_to(i, j));
                neighbours_stuck[j] &= !grew_j || (stuck_before[i] && yields_to(j, i));
                inward_blocker[i] |=
                    grew_i && self.in_the_way(i, &states[3 * i..], &states[3 * j..]);
                inward_blocker[j] |=
                    grew_j && self.in_the_way(j, &states[3 * j..], &states[3 * i..]);
            }
        }
        for (row, ((c, cons), flag)) in controls
            .chunks_exact_mut(2)
            .zip(&constraints)
            .zip(changed.iter_mut())
            .enumerate()
        {
            *flag = false;
            // A robot with a doorway's turn keeps to its way, as near as
            // the constraints let it: the robots about it make room (a
            // turn away from them took it off its way into the next).
            let keeps_way = self.passes(row);
            let RowState {
                backing,
                sliding,
                stalled,
                backing_out,
            } = &mut self.rows[row];
            backing_out.1 = backing_out.1.saturating_add(1);
            if cons.is_empty() {
                backing.0 = 0;
                sliding.0 = 0;
                backing_out.0 = 0;
                *stalled = 0;
                continue;
            }
            let u0 = [c[0] / self.limits[0], c[1] / self.limits[1]];
            let mut u = solve(u0, cons, self.relaxed_closing_mps);
            let asked = u0[0].hypot(u0[1]);
            let change = (u[0] - u0[0]).hypot(u[1] - u0[1]);
            let blocked = asked > BLOCKED_MIN_COMMAND && change > 0.5 * asked;
            // Yields where no turn is free: the robot of a pair that gives
            // way at once; the other when it and every robot that
            // constrains it have stood still for `STALL_S` (the one that
            // gives way may have no way back, pinned by others or by a
            // parked robot).
            let must_yield = yields[row] || (stuck_before[row] && neighbours_stuck[row]);
            if keeps_way {
                backing.0 = 0;
                sliding.0 = 0;
            } else if blocked && inward_blocker[row] && backing.0 == 0 && sliding.0 == 0 {
                *sliding = (self.slide_ticks, slide_sense(states, row, self.target));
                backing_out.0 = 0;
            } else if !blocked && change < 0.1 * asked {
                // The policy's way is open again.
                sliding.0 = 0;
            }
            let (yield_ticks, closing, first) =
                (self.yield_ticks, self.relaxed_closing_mps, !yields[row]);
            let yield_now = |backing: &mut (u32, f64)| {
                start_yielding(backing, yield_ticks, u0, cons, closing, first)
            };
            if backing.0 > 0 {
                backing.0 -= 1;
                u = back_off_command(backing.1, u0, cons, closing);
            } else if sliding.0 > 0 {
                sliding.0 -= 1;
                let state = &states[3 * row..3 * row + 3];
                let slide = slide_command(state, self.target, sliding.1);
                if let Some(t) = closest_feasible(slide, cons) {
                    u = t;
                    // Pinned nose first in a pocket of the crowd, a robot
                    // cannot turn to slide: at the slide's start it backs
                    // out, straight, away from the target, for `YIELD_S`
                    // or until its slide is free; at most once every
                    // `BACK_OUT_EVERY_S`, as each back-out is two speed
                    // reversals.
                    let slide_began = sliding.0 + yield_ticks >= self.slide_ticks;
                    let pinned = t[0].hypot(t[1]) < BLOCKED_MIN_COMMAND;
                    if pinned && slide_began && backing_out.1 >= self.back_out_every_ticks {
                        *backing_out = (yield_ticks, 0);
                    }
                    if backing_out.0 > 0 {
                        backing_out.0 -= 1;
                        let out = outward_sense(state, self.target);
                        let back = solve([out * YIELD_SPEED, 0.0], cons, closing);
                        let sliding_free = t[0].hypot(t[1]) >= 0.5 * SLIDE_SPEED;
                        if back[0] * out > 0.5 * YIELD_SPEED && !sliding_free {
                            u = back;
                        } else {
                            backing_out.0 = 0;
                        }
                    }
                } else if must_yield {
                    u = yield_now(backing);
                }
            } else if blocked && !keeps_way {
                // Blocked: the nearest command that turns right (left when
                // reversing) at least `DEADLOCK_TURN`, where one keeps the
                // constraints (see the module doc).
                let mut turning = cons.clone();
                turning.push(([0.0, -driving_sense(u0)], DEADLOCK_TURN));
                if let Some(t) = closest_feasible(u0, &turning) {
                    u = t;
                } else if must_yield {
                    // No turn is free (alongside another robot, either turn
                    // swings a corner into it): the robot that gives way
                    // backs off for `YIELD_S` and makes room for the
                    // other.
                    u = yield_now(backing);
                }
            }
            // Two robots that meet alongside, nearly parallel, hold each
            // other's turn (either turn swings a corner into the other) and
            // drive on in lockstep, as far as the crowd (fleet64 seed 6: 10 m
            // so, then jammed 9 m out). The one that gives way waits
            // where its turn is held and its way ahead is free, so the
            // other draws ahead and both can turn.
            let turn_held = u0[1].abs() > BLOCKED_MIN_COMMAND
                && (u[1] - u0[1]).abs() > 0.5 * u0[1].abs()
                && u0[0].abs() > BLOCKED_MIN_COMMAND;
            if !blocked && alongside[row] && turn_held && backing.0 == 0 && sliding.0 == 0 {
                u = solve([0.0, u0[1]], cons, closing);
            }
            *stalled = if u[0].hypot(u[1]) < BLOCKED_MIN_COMMAND {
                *stalled + 1
            } else {
                0
            };
            if (u[0] - u0[0]).abs() > 1e-12 || (u[1] - u0[1]).abs() > 1e-12 {
                *flag = true;
                c[0] = u[0] * self.limits[0];
                c[1] = u[1] * self.limits[1];
            }
        }
    }

    /// Whether a robot at `other` (x, y, …) is in the way of row `row` at
    /// `s`: within 60° of the direction to its goal (the target, or its
    /// own slot: [`Self::set_goals`]), as the crowd about the target is for
    /// a robot arriving at it (not one alongside).
    fn in_the_way(&self, row: usize, s: &[f64], other: &[f64]) -> bool {
        let goal = self.goals.get(row).copied().unwrap_or(self.target);
        let to_target = [goal[0] - s[0], goal[1] - s[1]];
        within_cone(to_target, [other[0] - s[0], other[1] - s[1]])
    }

    /// Whether row `row` has a doorway's turn ([`Self::set_passing`]).
    fn passes(&self, row: usize) -> bool {
        self.passing.get(row).copied().unwrap_or(false)
    }

    /// Which of robots `i` and `j`, which constrain each other, gives way.
    /// Along a boundary (one of them follows one, [`Self::set_following`]):
    /// the one that drives towards the other while the other does not (the
    /// robot behind in a queue, the one that merges into the lane). With
    /// fleet order there, the leader of a queue along a wall that came
    /// later in the fleet backed off into the robots behind it, and they
    /// jammed (wall.toml with robot collisions: docs/fleets.md). Elsewhere,
    /// and head-on or apart, the later in fleet order: on open ground the
    /// rule moved which pack-rim deadlocks formed, not how many (fleet64
    /// and its one-sided copy, 88 seeds: 81 within 6 m against 83).
    fn gives_way(&self, i: usize, j: usize, states: &[f64], controls: &[f64]) -> usize {
        match (self.passes(i), self.passes(j)) {
            (true, false) => return j,
            (false, true) => return i,
            _ => {}
        }
        let following = |a: usize| self.following.get(a).copied().unwrap_or(false);
        if !(following(i) || following(j)) {
            return i.max(j);
        }
        let heads_for = |a: usize, b: usize| {
            let (s, other) = (&states[3 * a..], &states[3 * b..]);
            let v = controls[2 * a];
            let (sin, cos) = s[2].sin_cos();
            v.abs() > BLOCKED_MIN_COMMAND * self.limits[0]
                && within_cone(
                    [v.signum() * cos, v.signum() * sin],
                    [other[0] - s[0], other[1] - s[1]],
                )
        };
        match (heads_for(i, j), heads_for(j, i)) {
            (true, false) => i,
            (false, true) => j,
            _ => i.max(j),
        }
    }

    /// Whether robots at `s` and `other` (x, y, θ, …) drive alongside each
    /// other: headings within [`ALONGSIDE_HEADING_RAD`], the centres abreast
    /// (within half a length along `s`'s heading) and side by side (within
    /// a width and both margins across it).
    fn abreast(&self, s: &[f64], other: &[f64]) -> bool {
        let (sin, cos) = s[2].sin_cos();
        let d = [other[0] - s[0], other[1] - s[1]];
        let along = d[0] * cos + d[1] * sin;
        let across = d[1] * cos - d[0] * sin;
        let [along_within, across_within] = self.abreast_within_m;
        crate::geom::wrap_angle(s[2] - other[2]).abs() < ALONGSIDE_HEADING_RAD
            && along.abs() < along_within
            && across.abs() < across_within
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

/// Whether `b` lies within 60° of the direction `a`.
fn within_cone(a: [f64; 2], b: [f64; 2]) -> bool {
    a[0] * b[0] + a[1] * b[1] > 0.5 * a[0].hypot(a[1]) * b[0].hypot(b[1])
}

/// The whole control ticks in `seconds` (at least one) at `period_s`.
pub(crate) fn ticks_in(seconds: f64, period_s: f64) -> u32 {
    (seconds / period_s).round().max(1.0) as u32
}

#[cfg(test)]
mod tests;
