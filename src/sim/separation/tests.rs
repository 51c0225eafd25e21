//! Unit tests of the separation layer: footprints, the QP, and the
//! deadlock rules on hand-placed robots.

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
    assert_eq!(f.rows[0].sliding, (f.slide_ticks - 1, 1.0));
    assert_eq!(f.rows[1].sliding.0, 0, "the parked robot asks for nothing");
    // The target off to the side: robot 1 is alongside the way, not in
    // it, and robot 0 takes the right-hand rule instead of sliding.
    let mut f = filter_towards([-1.25, 50.0]);
    let mut controls = [1.0, 0.0, 0.0, 0.0];
    f.apply(&states, &mut controls, &mut changed);
    assert!(changed[0]);
    assert_eq!(f.rows[0].sliding.0, 0);
    // Apart again, the slide ends.
    let mut f = filter_towards([5.0, 0.0]);
    let mut controls = [1.0, 0.0, 0.0, 0.0];
    f.apply(&states, &mut controls, &mut changed);
    let apart = [-6.0, 0.0, 0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_2];
    let mut controls = [1.0, 0.0, 0.0, 0.0];
    f.apply(&apart, &mut controls, &mut changed);
    assert_eq!(controls, [1.0, 0.0, 0.0, 0.0]);
    assert_eq!(f.rows[0].sliding.0, 0);
}

#[test]
fn a_blocked_robot_slides_towards_the_thin_side_of_the_crowd() {
    // A robot west of the target (bearing 180°), two robots within 60°
    // counterclockwise of its bearing (south-west, 200° and 220°) and one
    // clockwise (north-west, 160°): it slides clockwise, north-west; with
    // the crowd mirrored, counterclockwise.
    let at = |bearing_deg: f64, r: f64| {
        let b = bearing_deg.to_radians();
        [r * b.cos(), r * b.sin(), 0.0]
    };
    let crowd = |mirror: f64| -> Vec<f64> {
        [at(180.0, 3.0), at(180.0 + mirror * 20.0, 2.0)]
            .into_iter()
            .chain([
                at(180.0 + mirror * 40.0, 2.5),
                at(180.0 - mirror * 20.0, 1.5),
            ])
            .flatten()
            .collect()
    };
    assert_eq!(slide_sense(&crowd(1.0), 0, [0.0, 0.0]), -1.0);
    assert_eq!(slide_sense(&crowd(-1.0), 0, [0.0, 0.0]), 1.0);
    // Robots beyond 60° do not count, nearer the target or farther out.
    let mut states = crowd(1.0);
    for bearing in [110.0, 115.0, 250.0 + 30.0] {
        states.extend(at(bearing, 2.0));
    }
    assert_eq!(slide_sense(&states, 0, [0.0, 0.0]), -1.0);
    // Within 60°, a robot farther out counts as one nearer does: two more
    // clockwise tip the balance.
    states.extend(at(165.0, 4.0));
    states.extend(at(150.0, 1.0));
    assert_eq!(slide_sense(&states, 0, [0.0, 0.0]), 1.0);
    // A tie slides counterclockwise.
    states.extend(at(230.0, 3.5));
    assert_eq!(slide_sense(&states, 0, [0.0, 0.0]), 1.0);
    // The slide command heads along the circle in that sense: facing
    // north, the clockwise slide from the west drives on.
    let cw = slide_command(&[-3.0, 0.0, std::f64::consts::FRAC_PI_2], [0.0, 0.0], -1.0);
    assert!(cw[0] > 0.3 && cw[1] < 0.0, "{cw:?}");
    let ccw = slide_command(&[-3.0, 0.0, std::f64::consts::FRAC_PI_2], [0.0, 0.0], 1.0);
    assert!(ccw[0] == 0.0 && ccw[1] < -0.9, "{ccw:?}");
}

#[test]
fn a_pair_alongside_inside_the_margin_gets_free() {
    // Robots 0 and 1 side by side, 0.08 m apart (inside the 0.1 m
    // margin), converging ahead by 0.002 rad, both sent straight on:
    // neither may turn or drive on (either closes the gap). Robot 1,
    // later in fleet order, would back off, but robot 2 sits nose to
    // tail behind it, inside the margin too. Only robot 0 can move:
    // after standing still for `STALL_S` it backs off, straight, and
    // the pair comes free without closing in. The target lies ahead.
    let mut f = filter_towards([50.0, 0.39]);
    let mut s = vec![
        0.0, 0.0, 0.001, //
        0.0, 0.78, -0.001, //
        -1.08, 1.1, -0.001,
    ];
    let start_gap = footprint_gap(&f, &s[..3], &s[3..6]);
    let mut nearest = f64::INFINITY;
    let mut moved = [0.0f64; 3];
    for _ in 0..200 {
        let mut controls = [1.0, 0.0, 1.0, 0.0, 0.0, 0.0];
        let mut changed = [false; 3];
        f.apply(&s, &mut controls, &mut changed);
        step_unicycles(&mut s, &controls);
        for (m, u) in moved.iter_mut().zip(controls.chunks_exact(2)) {
            *m += 0.05 * u[0].abs();
        }
        nearest = nearest.min(footprint_gap(&f, &s[..3], &s[3..6]));
    }
    assert!(
        nearest > start_gap - 0.01,
        "closed in: {nearest} from {start_gap}"
    );
    assert!(moved[0] > 0.2, "robot 0 stood still: {moved:?} {s:?}");
    // Free: no longer alongside (apart along x by more than a length)
    // or apart by more than the margin.
    let along = (s[0] - s[3]).abs();
    let gap = footprint_gap(&f, &s[..3], &s[3..6]);
    assert!(
        along > 1.0 || gap > 0.1,
        "still jammed: along {along}, gap {gap}, {s:?}"
    );
}

#[test]
fn robots_alongside_that_both_want_to_turn_get_staggered() {
    // Robots 0 and 1 side by side at the margin, parallel, both heading
    // for a target ahead and to the right (27° off their heading): either
    // turn swings a corner into the other, so without the waiting rule
    // both drove on straight in lockstep. The later one waits, the
    // earlier draws ahead, and both turn onto the target within 3 s.
    let target = [30.0, -15.0];
    let mut f = filter_towards(target);
    let mut s = vec![0.0, 0.0, 0.0, 0.0, -0.8, 0.0];
    let mut nearest = f64::INFINITY;
    let mut waited = 0;
    for _ in 0..60 {
        let mut controls = vec![0.0; 4];
        for r in 0..2 {
            controls[2 * r] = 1.0;
            controls[2 * r + 1] = (2.0 * heading_error(&s, r, target)).clamp(-2.0, 2.0);
        }
        let mut changed = [false; 2];
        f.apply(&s, &mut controls, &mut changed);
        waited += usize::from(controls[2].abs() < 0.05);
        step_unicycles(&mut s, &controls);
        nearest = nearest.min(footprint_gap(&f, &s[..3], &s[3..]));
    }
    assert!(waited > 0, "robot 1 never waited: {s:?}");
    for r in 0..2 {
        assert!(
            heading_error(&s, r, target).abs() < 0.1,
            "robot {r} did not turn onto the target: {s:?}"
        );
    }
    assert!(nearest > 0.1 - 0.02, "nearest {nearest}");
}

#[test]
fn a_robot_alongside_a_parked_one_drives_on() {
    // As above, but robot 0 is parked (commanded (0, 0)): robot 1 does not
    // wait for it to draw ahead (it never would: fleet16 seed 339 stood so
    // for 40 s); it drives on past it, its turn held until it is clear.
    let target = [30.0, -15.0];
    let mut f = filter_towards(target);
    let mut s = vec![0.0, 0.0, 0.0, 0.0, -0.8, 0.0];
    let mut waited = 0;
    for _ in 0..40 {
        let mut controls = vec![0.0; 4];
        controls[2] = 1.0;
        controls[3] = (2.0 * heading_error(&s, 1, target)).clamp(-2.0, 2.0);
        let mut changed = [false; 2];
        f.apply(&s, &mut controls, &mut changed);
        waited += usize::from(controls[2].abs() < 0.05);
        assert!(footprint_gap(&f, &s[..3], &s[3..]) > 0.1 - 0.02, "{s:?}");
        step_unicycles(&mut s, &controls);
    }
    assert_eq!(waited, 0, "robot 1 waited for a parked robot: {s:?}");
    assert!(s[3] > 1.5, "robot 1 did not pass robot 0: {s:?}");
    assert_eq!(&s[..3], &[0.0, 0.0, 0.0], "robot 0 stayed parked");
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
                let err = heading_error(&s, r, [goal, 0.0]);
                controls[2 * r + 1] = (2.0 * err).clamp(-2.0, 2.0);
                if (goal - s[3 * r]).abs() < 0.2 {
                    controls[2 * r] = 0.0;
                }
            }
            let mut changed = [false; 2];
            f.apply(&s, &mut controls, &mut changed);
            step_unicycles(&mut s, &controls);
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
fn a_pair_alongside_may_close_in_a_hair_where_the_motion_is_exact() {
    // The constraints of a robot alongside another inside the margin, its
    // heading 0.0002 rad off the other's (from a jammed fleet64 run of the
    // contact model): no command keeps both (omega >= 0.0017 and
    // omega <= -0.0014), and backing off at the yield speed closes the gap
    // by 2e-5 m/s. Relaxed to "not at all", it stands still; with the
    // exact-motion tolerance it backs off straight.
    let cons = [([0.0, 0.733], 0.00125), ([5.8e-5, -0.987], 0.00138)];
    assert!(closest_feasible([-0.3, 0.0], &cons).is_none());
    assert_eq!(solve([-0.3, 0.0], &cons, 0.0), [0.0, 0.0]);
    let u = solve([-0.3, 0.0], &cons, EXACT_MOTION_CLOSING_MPS);
    assert!((u[0] + 0.3).abs() < 1e-12 && u[1].abs() < 1e-3, "{u:?}");
    // A robot pressed head-on closes in no faster than the tolerance.
    let pressed = [([-1.0, 0.0], 0.05), ([1.0, 0.0], 0.05)];
    let u = solve([1.0, 0.0], &pressed, EXACT_MOTION_CLOSING_MPS);
    assert!(u[0].abs() <= EXACT_MOTION_CLOSING_MPS + 1e-12, "{u:?}");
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

/// How far (rad, wrapped) row `r` of `s` (rows of x, y, θ) must turn to
/// face `goal`.
fn heading_error(s: &[f64], r: usize, goal: [f64; 2]) -> f64 {
    let want = (goal[1] - s[3 * r + 1]).atan2(goal[0] - s[3 * r]);
    crate::geom::wrap_angle(want - s[3 * r + 2])
}

/// One 0.05 s Euler step of unicycles at `s` (rows of x, y, θ) driven by
/// `controls` (rows of v, ω).
fn step_unicycles(s: &mut [f64], controls: &[f64]) {
    for (p, u) in s.chunks_exact_mut(3).zip(controls.chunks_exact(2)) {
        p[0] += 0.05 * u[0] * p[2].cos();
        p[1] += 0.05 * u[0] * p[2].sin();
        p[2] += 0.05 * u[1];
    }
}

#[test]
fn a_robot_pinned_in_a_pocket_backs_out_at_the_start_of_its_slide() {
    // Robot 0 faces the target (+x) with robot 1 across its way and robots
    // 2 and 3 alongside, every gap at the margin: no turn is free, and the
    // nearest command to its slide is standing still (where it stood for
    // good before). It backs out, straight, whenever that is so in the
    // slide's first second, and never later in the slide.
    let states = [
        0.0,
        0.0,
        0.0, // robot 0
        0.95,
        0.0,
        std::f64::consts::FRAC_PI_2, // across its way
        0.0,
        0.8,
        0.0, // alongside, left
        0.0,
        -0.8,
        0.0, // alongside, right
    ];
    let mut f = filter_towards([5.0, 0.0]);
    let mut s = states;
    let mut changed = [false; 4];
    let mut backing_ticks = 0;
    for tick in 0..f.slide_ticks - 1 {
        let mut controls = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        f.apply(&s, &mut controls, &mut changed);
        assert!(f.rows[0].sliding.0 > 0, "tick {tick}: slides");
        let backs_out = (controls[0] + YIELD_SPEED).abs() < 1e-9;
        if tick == 0 {
            assert!(backs_out && controls[1].abs() < 1e-9, "{controls:?}");
        }
        if backs_out {
            assert!(tick < f.yield_ticks, "tick {tick}: backs out late");
            backing_ticks += 1;
        }
        controls[2..].fill(0.0); // the others park
        step_unicycles(&mut s, &controls);
        for k in 1..4 {
            let gap = footprint_gap(&f, &s[0..3], &s[3 * k..3 * k + 3]);
            assert!(gap > 0.09, "tick {tick}, robot {k}: gap {gap}");
        }
    }
    assert!(backing_ticks >= 6, "{backing_ticks} ticks backing out");
    // Its slide still creeps forwards (the pocket holds its turn), but
    // it ends out of the pocket it stood in.
    assert!(s[0] < -0.02, "ends backed out: {s:?}");
}

#[test]
fn the_robot_driving_into_another_gives_way() {
    let mut f = filter();
    let ahead = [1.0, 0.0, 1.0, 0.0];
    // On open ground: fleet order.
    let queue = [-1.15, 0.0, 0.0, 0.0, 0.0, 0.0];
    assert_eq!(f.gives_way(0, 1, &queue, &ahead), 1);
    // One of them follows a boundary.
    f.set_following([true, false]);
    // A queue along +x: the one behind gives way, whichever comes first
    // in the fleet.
    assert_eq!(f.gives_way(0, 1, &queue, &ahead), 0);
    // A robot arriving at a parked one gives way, even before it in the
    // fleet.
    assert_eq!(f.gives_way(0, 1, &queue, &[1.0, 0.0, 0.0, 0.0]), 0);
    let queue = [0.0, 0.0, 0.0, -1.15, 0.0, 0.0];
    assert_eq!(f.gives_way(0, 1, &queue, &ahead), 1);
    // Reversing into the robot behind is driving into it.
    assert_eq!(f.gives_way(0, 1, &queue, &[-1.0, 0.0, 0.0, 0.0]), 0);
    // Robot 1, to the front left of robot 0's lane, merges into it.
    let merge = [0.0, 0.0, 0.0, 0.3, 1.0, -1.9];
    assert_eq!(f.gives_way(0, 1, &merge, &ahead), 1);
    // Either may be the one along the boundary.
    f.set_following([false, true]);
    assert_eq!(f.gives_way(0, 1, &merge, &ahead), 1);
    assert_eq!(f.gives_way(0, 1, &queue, &ahead), 1);
    // Head-on, or apart: the later in fleet order.
    let head_on = [0.0, 0.0, 0.0, 1.15, 0.0, std::f64::consts::PI];
    assert_eq!(f.gives_way(0, 1, &head_on, &ahead), 1);
    assert_eq!(f.gives_way(0, 1, &head_on, &[-1.0, 0.0, -1.0, 0.0]), 1);
}
