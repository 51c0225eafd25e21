//! Slots for a fleet too large for its target (`policy.after_horizon =
//! "pack"`, the default with robot collisions).
//!
//! The policy is one robot's feedback law: sent to a target too small for
//! them, a fleet's robots arrive together, the first take the centre and
//! the rest jam behind them, leaving gaps of 0.5-1 m inside a loose pack
//! (docs/fleets.md). Where the target is that small (more than half a
//! robot per lattice cell at its peak density), each robot is given a slot
//! of a hexagonal lattice about the target mean at the start: the lattice
//! points nearest the mean in the target's own metric (an elliptical pack
//! for an elongated target), spaced by the footprint's diameter and the
//! separation margin so that neighbours of any heading fit side by side,
//! and assigned by the least total squared distance from the starts (the
//! assignment of Turpin, Michael and Kumar's CAPT, IJRR 2014, whose
//! straight paths do not cross). Until its horizon, the policy is shown
//! each robot's position less its slot's offset from the mean, so the
//! policy drives it to its own slot's part of the plane and the fleet
//! arrives spread over the pack instead of on its centre. After the
//! horizon a robot drives onto its slot and parks there, turned along the
//! lattice's rows (so parked neighbours leave latecomers room to turn);
//! the slots are re-assigned from where the robots are every
//! [`REASSIGN_S`]. A robot off its slot that has not moved for [`STALL_S`]
//! is jammed (its neighbours hold both its turn and its drive): it backs
//! out of the pack, straight, away from the mean, and seeks again. The
//! separation layer still filters every command. Where the target holds
//! the fleet (and for one robot, or more than [`MAX_SLOTTED_FLEET`]),
//! `pack` re-centres as `recentre` does.

mod lattice;
#[cfg(test)]
mod tests;

pub use lattice::{hexagonal_slots, least_squares_assignment, robots_per_cell_at_peak};

use crate::geom::obstacles::ObstacleField;
use crate::geom::wrap_angle;
use crate::sim::separation::{outward_sense, ticks_in};
use std::f64::consts::{FRAC_PI_2, PI};

/// Room (m) added to the lattice spacing beyond footprint and margin, for
/// robots parked a little off their slots.
const SPACING_SLACK_M: f64 = 0.1;
/// Slots are used where more robots than this would share a lattice cell
/// at p_target's peak density.
pub const PACK_ABOVE_ROBOTS_PER_CELL: f64 = 0.5;
/// The largest fleet given slots: the first assignment, from spread starts,
/// takes about a second for 1024 robots and grows as n³ (re-assignments
/// near the slots take milliseconds); a larger fleet is re-centred.
pub const MAX_SLOTTED_FLEET: usize = 1024;
/// After the horizon, the slots are re-assigned from the robots' positions
/// this often (s): a robot that ended nearer another's slot takes it.
pub const REASSIGN_S: f64 = 2.0;
/// A robot this near its slot (m) parks: command (0, 0).
const ARRIVE_M: f64 = 0.08;
/// A parked robot turns along the lattice's rows to within this (rad).
const ALIGNED_RAD: f64 = 0.05;
/// A parked robot pushed this far from its slot (m) drives back; the
/// report counts a robot within it as on its slot.
pub const RELEASE_M: f64 = 0.25;
/// The seek's speed (fraction of the speed limit) far from the slot.
const SEEK_SPEED: f64 = 0.5;
/// The seek's speed per metre of distance to the slot (1/s).
const SPEED_GAIN_PER_S: f64 = 1.0;
/// The seek's yaw rate per radian of heading error (1/s).
const TURN_GAIN_PER_S: f64 = 2.0;
/// A robot keeps its sense (forwards or backwards) until the slot lies
/// this far (rad) beyond its side: no chatter with the slot abeam.
const SENSE_HYSTERESIS_RAD: f64 = 0.3;
/// A robot past its horizon, off its slot, that has not moved (by
/// `STALL_MOVE_M`, 5 cm) in this long (s) is jammed (neighbours hold its
/// turn and its drive) and backs out of the pack.
pub const STALL_S: f64 = 4.0;
const STALL_MOVE_M: f64 = 0.05;
/// The back-out: this long (s), straight along its heading whichever way
/// leads away from the target mean (no turn: its neighbours hold that),
/// at this fraction of the speed limit.
const RETREAT_S: f64 = 2.0;
const RETREAT_SPEED: f64 = 0.3;

/// The slots of a fleet, for one group of rows (the robots, or their
/// kinematic twins).
#[derive(Debug, Clone)]
pub struct Packing {
    mean: [f64; 2],
    slots: Vec<[f64; 2]>,
    spacing_m: f64,
    /// Policy clock (run s) of the horizon.
    from_s: f64,
    limits: [f64; 2],
    /// Each row's slot (index into `slots`), once assigned, and its
    /// position (kept for the separation layer, read every tick).
    assigned: Option<Vec<usize>>,
    goals: Vec<[f64; 2]>,
    /// Control ticks until the next re-assignment, and between two.
    reassign_in: usize,
    reassign_ticks: usize,
    /// Per row: parked on its slot; +1 driving forwards to it, −1 backwards.
    parked: Vec<bool>,
    sense: Vec<f64>,
    /// Per row: where it last moved, ticks since then, and ticks of
    /// back-out left.
    moved_at: Vec<[f64; 2]>,
    since_moved: Vec<usize>,
    retreat_left: Vec<usize>,
    stall_ticks: usize,
    retreat_ticks: usize,
}

impl Packing {
    /// The slots of `n` robots of footprint radius `reach_m` kept
    /// `margin_m` apart, sent to N(`mean`, `covariance`), clear of the
    /// `obstacles` grown by the footprint, with the seek after the policy
    /// clock `from_s` at one step per control period `period_s` within the
    /// speed and yaw-rate `limits`. `None` where the target holds the
    /// fleet, for a single robot or more than [`MAX_SLOTTED_FLEET`], or
    /// where obstacles leave fewer than `n` lattice points.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        mean: [f64; 2],
        covariance: [[f64; 2]; 2],
        n: usize,
        reach_m: f64,
        margin_m: f64,
        obstacles: Option<&ObstacleField>,
        from_s: f64,
        period_s: f64,
        limits: [f64; 2],
    ) -> Option<Self> {
        let spacing = 2.0 * reach_m + margin_m + SPACING_SLACK_M;
        let crowded = robots_per_cell_at_peak(covariance, n, spacing) > PACK_ABOVE_ROBOTS_PER_CELL;
        if !(2..=MAX_SLOTTED_FLEET).contains(&n) || !crowded {
            return None;
        }
        let slots = hexagonal_slots(mean, covariance, n, spacing, obstacles);
        (slots.len() == n).then(|| Self {
            mean,
            slots,
            spacing_m: spacing,
            from_s,
            limits,
            assigned: None,
            goals: Vec::new(),
            reassign_in: 0,
            reassign_ticks: ticks_in(REASSIGN_S, period_s) as usize,
            parked: vec![false; n],
            sense: vec![1.0; n],
            moved_at: vec![[f64::INFINITY; 2]; n],
            since_moved: vec![0; n],
            retreat_left: vec![0; n],
            stall_ticks: ticks_in(STALL_S, period_s) as usize,
            retreat_ticks: ticks_in(RETREAT_S, period_s) as usize,
        })
    }

    /// The slots (m).
    pub fn slots(&self) -> &[[f64; 2]] {
        &self.slots
    }

    /// The lattice spacing (m).
    pub fn spacing_m(&self) -> f64 {
        self.spacing_m
    }

    /// Each row's slot, as an index into [`Self::slots`] (`None` before
    /// the first tick).
    pub fn assignment(&self) -> Option<&[usize]> {
        self.assigned.as_deref()
    }

    /// Each row's slot (m), empty before the first tick.
    pub fn goals(&self) -> &[[f64; 2]] {
        &self.goals
    }

    /// Assign the slots from where the rows are (`states`).
    fn assign(&mut self, states: &[f64]) {
        let assigned = least_squares_assignment(&positions(states), &self.slots);
        self.goals = assigned.iter().map(|&j| self.slots[j]).collect();
        self.assigned = Some(assigned);
    }

    /// Write into `seen` the states (rows of x, y, θ) the policy is to see
    /// at the rows' policy `clocks`: until its horizon, each row's
    /// position less its slot's offset from the mean. The slots are
    /// assigned from the first tick's `states`.
    pub fn show(&mut self, clocks: &[f64], states: &[f64], seen: &mut [f64]) {
        seen.copy_from_slice(states);
        if self.assigned.is_none() {
            self.assign(states);
        }
        for ((s, slot), t) in seen.chunks_exact_mut(3).zip(&self.goals).zip(clocks) {
            if *t < self.from_s - 1e-9 {
                s[0] -= slot[0] - self.mean[0];
                s[1] -= slot[1] - self.mean[1];
            }
        }
    }

    /// Replace the `controls` (rows of v, ω) of the rows past their
    /// horizon by a drive onto their slots from `states`; once all are
    /// past it, re-assign the slots every [`REASSIGN_S`] from where the
    /// robots are. Call after [`Self::show`].
    pub fn steer(&mut self, clocks: &[f64], states: &[f64], controls: &mut [f64]) {
        let from_s = self.from_s;
        let past = |t: &f64| *t >= from_s - 1e-9;
        if !clocks.iter().any(past) {
            return;
        }
        if clocks.iter().all(past) {
            if self.reassign_in == 0 {
                self.assign(states);
                self.reassign_in = self.reassign_ticks;
            }
            self.reassign_in -= 1;
        }
        if self.assigned.is_none() {
            return;
        }
        for (row, ((s, u), t)) in states
            .chunks_exact(3)
            .zip(controls.chunks_exact_mut(2))
            .zip(clocks)
            .enumerate()
        {
            if past(t) {
                let slot = self.goals[row];
                let at = self.moved_at[row];
                if self.parked[row] || (s[0] - at[0]).hypot(s[1] - at[1]) > STALL_MOVE_M {
                    self.moved_at[row] = [s[0], s[1]];
                    self.since_moved[row] = 0;
                } else if self.retreat_left[row] == 0 {
                    self.since_moved[row] += 1;
                    if self.since_moved[row] >= self.stall_ticks {
                        self.since_moved[row] = 0;
                        self.retreat_left[row] = self.retreat_ticks;
                    }
                }
                if self.retreat_left[row] > 0 {
                    self.retreat_left[row] -= 1;
                    u.copy_from_slice(&self.back_out([s[0], s[1], s[2]]));
                    continue;
                }
                let (parked, sense) = (&mut self.parked[row], &mut self.sense[row]);
                u.copy_from_slice(&seek([s[0], s[1], s[2]], slot, self.limits, parked, sense));
            }
        }
    }

    /// The back-out of a jammed robot at `s` (x, y, θ): straight along its
    /// heading, forwards or backwards, whichever leads away from the mean.
    fn back_out(&self, s: [f64; 3]) -> [f64; 2] {
        [
            outward_sense(&s, self.mean) * RETREAT_SPEED * self.limits[0],
            0.0,
        ]
    }
}

/// The (x, y) of each row of `states`.
fn positions(states: &[f64]) -> Vec<[f64; 2]> {
    states.chunks_exact(3).map(|s| [s[0], s[1]]).collect()
}

/// The (v, ω) that drives a unicycle at `s` (x, y, θ) onto `slot`: turn
/// towards it and drive, backwards where it lies behind (a robot in a
/// crowd does not turn round), slowing in its last metre; parked within
/// [`ARRIVE_M`] (turned along the lattice's rows) until pushed beyond
/// [`RELEASE_M`].
fn seek(
    s: [f64; 3],
    slot: [f64; 2],
    limits: [f64; 2],
    parked: &mut bool,
    sense: &mut f64,
) -> [f64; 2] {
    let (dx, dy) = (slot[0] - s[0], slot[1] - s[1]);
    let d = dx.hypot(dy);
    if d < ARRIVE_M || (*parked && d < RELEASE_M) {
        *parked = true;
        // Parked: turned along the lattice's rows (heading 0 or π, whichever
        // is nearer), neighbours leave each other room to turn.
        let e = wrap_angle(2.0 * -s[2]) / 2.0;
        if e.abs() <= ALIGNED_RAD {
            return [0.0, 0.0];
        }
        return [0.0, (TURN_GAIN_PER_S * e).clamp(-limits[1], limits[1])];
    }
    *parked = false;
    let bearing = dy.atan2(dx);
    let error = |sense: f64| wrap_angle(bearing - s[2] - if sense < 0.0 { PI } else { 0.0 });
    if error(*sense).abs() > FRAC_PI_2 + SENSE_HYSTERESIS_RAD {
        *sense = -*sense;
    }
    let e = error(*sense);
    let omega = (TURN_GAIN_PER_S * e).clamp(-limits[1], limits[1]);
    let speed = (SPEED_GAIN_PER_S * d).min(SEEK_SPEED * limits[0]) * e.cos().max(0.0);
    [*sense * speed, omega]
}
