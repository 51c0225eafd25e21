//! The manoeuvres of the separation layer's deadlock rules: backing off,
//! yielding and sliding round the crowd about the target, each the command
//! (in units of the limits) nearest the manoeuvre that keeps the
//! constraints.

use super::qp::{solve, HalfPlane};
use super::{SLIDE_INWARD, SLIDE_SPEED, SLIDE_TURN_GAIN, THIN_SIDE_SECTOR_RAD, YIELD_SPEED};

/// +1 for a command `u0` that drives forwards (or stands), −1 backwards.
pub(super) fn driving_sense(u0: [f64; 2]) -> f64 {
    if u0[0] < 0.0 {
        -1.0
    } else {
        1.0
    }
}

/// +1 where driving forwards takes a robot at `s` (x, y, θ) away from
/// `target`, −1 where reversing does.
pub(crate) fn outward_sense(s: &[f64], target: [f64; 2]) -> f64 {
    let outward = [s[0] - target[0], s[1] - target[1]];
    if outward[0] * s[2].cos() + outward[1] * s[2].sin() >= 0.0 {
        1.0
    } else {
        -1.0
    }
}

/// Start a robot yielding for `yield_ticks`: backing off against the sense
/// its command `u0` drives in, keeping its turn; the command of the first
/// tick. A robot `first`, which gives way to none of its neighbours (it
/// yields only after standing still), drives on straight instead where it
/// can: the one that gives way to it backs off, and the two come apart
/// instead of backing off together.
pub(super) fn start_yielding(
    backing: &mut (u32, f64),
    yield_ticks: u32,
    u0: [f64; 2],
    cons: &[HalfPlane],
    closing_mps: f64,
    first: bool,
) -> [f64; 2] {
    let sense = driving_sense(u0);
    if first {
        let on = back_off_command(-sense, u0, cons, closing_mps);
        if on[0] * sense >= 0.5 * YIELD_SPEED {
            *backing = (yield_ticks, -sense);
            return on;
        }
    }
    *backing = (yield_ticks, sense);
    back_off_command(sense, u0, cons, closing_mps)
}

/// The command of a robot backing off against `sense`: at `YIELD_SPEED`,
/// keeping the turn of its command `u0` where the constraints allow it;
/// straight back where they allow only that. Two robots alongside inside the
/// margin may only not close in, which leaves them a thin wedge of commands
/// about pure translation (any turn swings a corner into the other), and
/// the nearest point of it to a turning command is standing still: such a
/// pair stood side by side for ever (docs/fleets.md).
pub(super) fn back_off_command(
    sense: f64,
    u0: [f64; 2],
    cons: &[HalfPlane],
    closing_mps: f64,
) -> [f64; 2] {
    let turning = solve([-sense * YIELD_SPEED, u0[1]], cons, closing_mps);
    if turning[0].abs() >= 0.5 * YIELD_SPEED {
        return turning;
    }
    let straight = solve([-sense * YIELD_SPEED, 0.0], cons, closing_mps);
    if straight[0].abs() > turning[0].abs() {
        straight
    } else {
        turning
    }
}

/// Which way round `target` row `row` of `states` slides (+1
/// counterclockwise): towards the crowd's thin side, the one of the two
/// sectors about the target within [`THIN_SIDE_SECTOR_RAD`] of the robot's
/// bearing that holds fewer robots (a crowd forms on the side its robots
/// came from, and its rim is nearest the target where the fewest lie).
/// Counterclockwise on a tie.
pub(super) fn slide_sense(states: &[f64], row: usize, target: [f64; 2]) -> f64 {
    let bearing = |k: usize| (states[3 * k + 1] - target[1]).atan2(states[3 * k] - target[0]);
    let own = bearing(row);
    // Robots in the counterclockwise sector minus those in the clockwise one.
    let balance: i64 = (0..states.len() / 3)
        .filter(|&k| k != row)
        .map(|k| crate::geom::wrap_angle(bearing(k) - own))
        .filter(|d| d.abs() <= THIN_SIDE_SECTOR_RAD)
        .map(|d| if d > 0.0 { 1 } else { -1 })
        .sum();
    if balance > 0 {
        -1.0
    } else {
        1.0
    }
}

/// The command (in units of the limits) that slides a robot at `s`
/// (x, y, θ) round the crowd about `target`: heading along the circle about
/// it in `sense` (+1 counterclockwise, to the right of a robot facing the
/// target), a little inwards, at `SLIDE_SPEED`.
pub(super) fn slide_command(s: &[f64], target: [f64; 2], sense: f64) -> [f64; 2] {
    let inward = [target[0] - s[0], target[1] - s[1]];
    let r = inward[0].hypot(inward[1]).max(1e-9);
    let (ix, iy) = (inward[0] / r, inward[1] / r);
    let (tx, ty) = (sense * iy, -sense * ix);
    let heading = (ty + SLIDE_INWARD * iy).atan2(tx + SLIDE_INWARD * ix);
    let (forward, error) = crate::geom::steer_onto(heading, s[2], SLIDE_SPEED);
    [forward, (SLIDE_TURN_GAIN * error).clamp(-1.0, 1.0)]
}
