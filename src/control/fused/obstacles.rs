//! Obstacles in the fused epoch: what a reverse step into an obstacle does
//! (slide along its boundary, stop, or pass: `cost.obstacle_contact`) and
//! the intrusion cost, as [`crate::control::rollout::Rollout::run_full`]
//! computes them on the burn path.
//!
//! A step proposes `p = x + f(x, u) dt`; a proposal inside an obstacle is
//! replaced by `q` (slid: `p + n ((e − p) · n + ε)` with `e` the nearest
//! boundary point and `n` the unit way out; stopped: the planar position of
//! `x`), and the domain clamp acts on `q`. The intrusion cost adds
//! `weight · dt / M · (e' − p) · n'` for each proposal inside the obstacles
//! grown by the clearance (`e'`, `n'` theirs). Exit points and directions
//! are constants of the step, as on the burn path (detached), so the slide's
//! Jacobian is the projection `I − n nᵀ` and the intrusion's gradient is
//! `−weight · dt / M · n'`.
//!
//! Contacts are rare, so each step keeps a short list of them (lane, exit,
//! direction) for the reverse pass, which recomputes the proposal.

use super::*;
use crate::config::train::ObstacleContact;
use crate::control::rollout::EXIT_CLEARANCE;
use crate::geom::obstacles::{ObstacleField, WayOut};

/// The obstacles of a training problem, as the kernels use them.
pub(super) struct Obstacles<'a> {
    field: &'a ObstacleField,
    /// The field the intrusion is measured against (the grown obstacles, or
    /// `field` without a clearance); `None` without an intrusion cost.
    near: Option<&'a ObstacleField>,
    contact: ObstacleContact,
    /// `cost.obstacle_weight · dt / M`.
    per_sample_step: f64,
}

/// One sample's encounter with the obstacles in one step.
#[derive(Debug, Clone, Copy)]
pub(super) struct Contact {
    lane: u32,
    /// The proposal lay inside an obstacle: the exit point and the way out.
    hit: Option<WayOut>,
    /// The proposal lay inside the grown obstacles: the way out of them.
    near: Option<[f32; 2]>,
}

impl<'a> Obstacles<'a> {
    /// `None` for a problem without obstacles.
    pub(super) fn of(problem: &'a Problem<'a>) -> Option<Self> {
        if problem.obstacles.is_empty() {
            return None;
        }
        let cost = &problem.config.cost;
        let weight = cost.obstacle_weight;
        Some(Self {
            field: &problem.obstacles,
            near: (weight > 0.0).then(|| problem.clearance.as_ref().unwrap_or(&problem.obstacles)),
            contact: cost.obstacle_contact,
            per_sample_step: weight * problem.config.forward.dt_s
                / problem.forward_final.len() as f64,
        })
    }

    /// Apply the obstacles to the proposals `p` (rows of `cw` lanes, the
    /// first two planar) of the states `x`, for the `n` real lanes, in place;
    /// record the contacts and return the step's intrusion cost.
    pub(super) fn forward(
        &self,
        contacts: &mut Vec<Contact>,
        x: &[f32],
        p: &mut [f32],
        cw: usize,
        n: usize,
    ) -> f64 {
        contacts.clear();
        let mut cost = 0.0;
        for lane in 0..n {
            let (px, py) = (p[lane], p[cw + lane]);
            let near = self.near.and_then(|f| f.way_out(px as f64, py as f64));
            if let Some(e) = &near {
                cost += self.per_sample_step * e.depth(px, py) as f64;
            }
            let hit = self.field.way_out(px as f64, py as f64);
            if let Some(e) = &hit {
                let q = self.resolve(e, x, px, py, lane, cw);
                p[lane] = q[0];
                p[cw + lane] = q[1];
            }
            if hit.is_some() || near.is_some() {
                contacts.push(Contact {
                    lane: lane as u32,
                    hit,
                    near: near.map(|e| e.dir),
                });
            }
        }
        cost
    }

    /// Where a proposal (px, py) inside an obstacle ends.
    fn resolve(&self, e: &WayOut, x: &[f32], px: f32, py: f32, lane: usize, cw: usize) -> [f32; 2] {
        match self.contact {
            ObstacleContact::Slide => {
                let push = e.depth(px, py) + EXIT_CLEARANCE as f32;
                [px + e.dir[0] * push, py + e.dir[1] * push]
            }
            ObstacleContact::Stop => [x[lane], x[cw + lane]],
            ObstacleContact::Pass => [px, py],
        }
    }

    /// The reverse of [`Self::forward`] and the domain clamp after it: from
    /// the adjoint `adj` of the next states and the recomputed proposals
    /// `p` (overwritten with the clamp's inputs), the adjoint of the
    /// proposals into `adjp`; the planar adjoint that a stopped sample
    /// passes straight to its state `x` goes to `direct`.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn backward(
        &self,
        contacts: &[Contact],
        x: &[f32],
        p: &mut [f32],
        adj: &[f32],
        adjp: &mut [f32],
        direct: &mut Vec<(u32, [f32; 2])>,
        s: &Setup,
        cw: usize,
    ) {
        for c in contacts {
            if let Some(e) = &c.hit {
                let lane = c.lane as usize;
                let q = self.resolve(e, x, p[lane], p[cw + lane], lane, cw);
                p[lane] = q[0];
                p[cw + lane] = q[1];
            }
        }
        for i in 0..s.d {
            let (lo, hi) = (s.low[i], s.high[i]);
            for lane in 0..cw {
                let o = i * cw + lane;
                // Burn's clamp passes the gradient unless q < low or high < q.
                adjp[o] = if p[o] < lo || hi < p[o] { 0.0 } else { adj[o] };
            }
        }
        direct.clear();
        let w = self.per_sample_step as f32;
        for c in contacts {
            let lane = c.lane as usize;
            let (ix, iy) = (lane, cw + lane);
            if let Some(e) = &c.hit {
                let a = [adjp[ix], adjp[iy]];
                match self.contact {
                    ObstacleContact::Slide => {
                        let along = e.dir[0] * a[0] + e.dir[1] * a[1];
                        adjp[ix] = a[0] - e.dir[0] * along;
                        adjp[iy] = a[1] - e.dir[1] * along;
                    }
                    ObstacleContact::Stop => {
                        direct.push((c.lane, a));
                        adjp[ix] = 0.0;
                        adjp[iy] = 0.0;
                    }
                    ObstacleContact::Pass => {}
                }
            }
            if let Some(dir) = c.near {
                adjp[ix] -= w * dir[0];
                adjp[iy] -= w * dir[1];
            }
        }
    }
}
