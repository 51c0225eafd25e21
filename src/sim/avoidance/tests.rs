use super::*;
use crate::sim::drive::unicycle_step;

const DT: f64 = 0.05;

fn obstacles(toml_tables: &[&str]) -> Vec<ObstacleConfig> {
    toml_tables
        .iter()
        .map(|t| toml::from_str(t).unwrap())
        .collect()
}

fn layer(obs: &[ObstacleConfig]) -> ObstacleAvoidance {
    // A Husky-sized robot (half diagonal 0.6 m): the band is each
    // footprint grown by 1.2 m.
    ObstacleAvoidance::new(&AvoidanceConfig::default(), obs, 0.6, [0.0, 0.0], 1.0, 1).unwrap()
}

/// A policy that knows nothing of obstacles: heading for the origin (the
/// target; for another goal, pass the pose relative to it), at full speed
/// until a metre out.
fn go_to(p: [f64; 3]) -> (f64, f64) {
    let bearing = (-p[1]).atan2(-p[0]);
    let (speed, err) = steer_onto(bearing, p[2], p[0].hypot(p[1]).min(1.0));
    (speed, (3.0 * err).clamp(-2.0, 2.0))
}

struct Drive {
    final_distance: f64,
    /// Least distance to the band over the drive (m).
    closest: f64,
    follows: u32,
    held_ticks: u32,
}

/// Drive the unicycle from `start` for `seconds` through the layer.
fn drive(a: &mut ObstacleAvoidance, start: [f64; 3], seconds: f64) -> Drive {
    let mut p = start;
    let mut out = Drive {
        final_distance: 0.0,
        closest: f64::INFINITY,
        follows: 0,
        held_ticks: 0,
    };
    let mut was_following = false;
    for _ in 0..(seconds / DT) as usize {
        let (v, w) = go_to(p);
        let cmd = a.apply(0, p, v, w);
        let following = a.holds_clock(0);
        out.follows += u32::from(following && !was_following);
        out.held_ticks += u32::from(following);
        was_following = following;
        p = unicycle_step(p, cmd.v.clamp(-1.0, 1.0), cmd.omega.clamp(-2.0, 2.0), DT);
        out.closest = out.closest.min(a.distance(p[0], p[1]));
    }
    out.final_distance = p[0].hypot(p[1]);
    out
}

/// The stall of obstacles.toml seed 1013: a robot just inside a
/// pillar's band, target in the clear, whose policy backs along the
/// band while turning its travel into it. Released at the tangent, the
/// policy's turn and the layer's alternated every tick with the robot
/// in place (the barrier stops all but outward motion there); bent
/// until its travel clearly leaves, it backs out of the band.
#[test]
fn a_policy_turning_back_into_a_band_does_not_hold_the_robot_there() {
    let mut a = layer(&obstacles(&[
        "shape = \"ball\"\nradius_m = 2.0\nposition_m = [8.0, -8.0, 0.5]",
    ]));
    // 3.12 m from the centre, band radius 3.2 m; backing travel along
    // the band, clockwise round it; the policy turns counter-clockwise.
    // Released at the tangent: 160 switches, still 0.06 m inside.
    let mut p = [6.0, -5.6, 0.64f64.atan2(0.768)];
    let start = a.distance(p[0], p[1]);
    assert!(start < 0.0, "starts inside the band: {start:.3}");
    let (mut flips, mut was) = (0, false);
    for _ in 0..(10.0 / DT) as usize {
        let cmd = a.apply(0, p, -0.27, 1.3);
        flips += u32::from(cmd.changed != was);
        was = cmd.changed;
        p = unicycle_step(p, cmd.v, cmd.omega.clamp(-2.0, 2.0), DT);
    }
    let end = a.distance(p[0], p[1]);
    assert!(
        flips <= 80,
        "{flips} switches between the policy and the layer in 10 s"
    );
    assert!(
        end > 0.0,
        "still inside the band after 10 s: {end:.3} m (from {start:.3})"
    );
}

#[test]
fn far_from_obstacles_or_moving_away_the_command_passes() {
    let mut a = layer(&obstacles(&[
        "shape = \"cuboid\"\nhalf_extents_m = [0.5, 4.0, 0.5]\nposition_m = [-5.0, 0.0, 0.5]",
    ]));
    // 5 m from the band, heading for it.
    let far = a.apply(0, [-11.7, 0.0, 0.0], 1.0, 0.3);
    assert_eq!((far.v, far.omega, far.changed), (1.0, 0.3, false));
    // 0.5 m from the band's face at x = -6.7, driving away from it.
    let away = a.apply(0, [-7.2, 0.0, std::f64::consts::PI], 1.0, -0.2);
    assert_eq!((away.v, away.omega, away.changed), (1.0, -0.2, false));
}

#[test]
fn a_robot_sent_straight_at_a_wall_goes_round_it_without_entering_the_band() {
    // A wall across the straight line from (-12, 0.3) to the target.
    let mut a = layer(&obstacles(&[
        "shape = \"cuboid\"\nhalf_extents_m = [0.5, 4.0, 0.5]\nposition_m = [-5.0, 0.0, 0.5]",
    ]));
    let d = drive(&mut a, [-12.0, 0.3, 0.0], 60.0);
    assert!(d.closest >= 0.0, "entered the band: {:.3} m", d.closest);
    assert_eq!(d.follows, 1, "one follow round the wall's end");
    // Round the wall (about 8 m of detour at 0.8-1 m/s) and home.
    assert!(
        d.final_distance < 0.1,
        "ended {:.2} m out",
        d.final_distance
    );
    assert!(
        d.held_ticks > 0 && d.held_ticks < 400,
        "held {} ticks",
        d.held_ticks
    );
}

/// Whether the goal lies behind the band is judged from each robot's own
/// goal ([`ObstacleAvoidance::set_goals`], a packed fleet's slots): a
/// robot whose goal is on its own side of a wall is not sent round it.
#[test]
fn a_follow_begins_only_where_the_robots_own_goal_is_behind_the_band() {
    let wall = obstacles(&[
        "shape = \"cuboid\"\nhalf_extents_m = [0.5, 4.0, 0.5]\nposition_m = [-5.0, 0.0, 0.5]",
    ]);
    let mut to_target = layer(&wall);
    assert_eq!(drive(&mut to_target, [-12.0, 0.3, 0.0], 10.0).follows, 1);
    let mut to_own_goal = layer(&wall);
    // Short of the band (its near edge at x = -6.7).
    to_own_goal.set_goals(0, &[[-9.0, 0.3]]);
    let d = drive(&mut to_own_goal, [-12.0, 0.3, 0.0], 10.0);
    assert_eq!(d.follows, 0, "no follow towards a goal on this side");
    assert!(d.closest >= 0.0, "entered the band: {:.3} m", d.closest);
}

#[test]
fn a_robot_inside_a_pocket_facing_away_from_the_target_gets_out() {
    // A U whose closed side faces the target: the robot starts inside,
    // where every straight line to the target meets the wall.
    let mut a = layer(&obstacles(&[
        "shape = \"cuboid\"\nhalf_extents_m = [0.5, 4.5, 0.5]\nposition_m = [-8.0, 0.0, 0.5]",
        "shape = \"cuboid\"\nhalf_extents_m = [4.0, 0.5, 0.5]\nposition_m = [-12.0, 4.0, 0.5]",
        "shape = \"cuboid\"\nhalf_extents_m = [4.0, 0.5, 0.5]\nposition_m = [-12.0, -4.0, 0.5]",
    ]));
    let d = drive(&mut a, [-12.0, 0.2, 0.0], 90.0);
    assert!(d.closest >= 0.0, "entered the band: {:.3} m", d.closest);
    assert!(
        d.final_distance < 0.1,
        "ended {:.2} m out",
        d.final_distance
    );
}

#[test]
fn the_modulation_turns_a_robot_before_it_meets_a_disc() {
    // Heading straight for a disc (band radius 2.2 m) 1 m from its band:
    // the target is behind the disc, but the robot is not yet near
    // enough to follow; it is slowed and turned.
    let mut a = layer(&obstacles(&[
        "shape = \"ball\"\nradius_m = 1.0\nposition_m = [-6.0, 0.0, 0.5]",
    ]));
    let cmd = a.apply(0, [-9.2, 0.01, 0.0], 1.0, 0.0);
    assert!(cmd.changed && !a.holds_clock(0));
    assert!(cmd.v < 0.9 && cmd.v >= 0.0, "v {}", cmd.v);
    assert!(cmd.omega.abs() > 0.5, "ω {}", cmd.omega);
}

#[test]
fn a_dithering_command_keeps_the_policys_own_turn() {
    // Creeping at 1 cm/s towards a wall 0.9 m away, turning left: the
    // avoidance does not replace the turn.
    let mut a = layer(&obstacles(&[
        "shape = \"cuboid\"\nhalf_extents_m = [0.5, 4.0, 0.5]\nposition_m = [0.0, 8.0, 0.5]",
    ]));
    // The band's face is at y = 6.3; the target (0, 0) is not behind it.
    let cmd = a.apply(0, [1.0, 5.4, 1.5], 0.01, 1.2);
    assert!((cmd.omega - 1.2).abs() < 0.05, "ω {}", cmd.omega);
}

#[test]
fn an_obstacle_beside_the_target_is_grown_less_and_a_robot_still_arrives() {
    // A wall whose face is 1 m from the target: grown by the full 1.2 m
    // the band would cover the target. It is grown by 0.7 m, leaving
    // the target 0.3 m outside the band.
    let mut a = layer(&obstacles(&[
        "shape = \"cuboid\"\nhalf_extents_m = [0.5, 3.0, 0.5]\nposition_m = [1.5, 0.0, 0.5]",
    ]));
    assert!(
        (a.distance(0.0, 0.0) - 0.3).abs() < 1e-9,
        "{}",
        a.distance(0.0, 0.0)
    );
    // From behind the wall: round it, into the band nowhere, and to
    // the target.
    let d = drive(&mut a, [5.0, 0.5, std::f64::consts::PI], 60.0);
    assert!(d.closest >= 0.0, "entered the band: {:.3} m", d.closest);
    assert!(
        d.final_distance < 0.35,
        "ended {:.2} m out",
        d.final_distance
    );
}

/// An L: a wall across the way from the north, and at its east end a long
/// arm down past the target. The target lies a little east, so turning
/// towards it would take the robot east along the wall and down the whole
/// arm; the contour probe sends it west, round the wall's free end.
#[test]
fn a_follow_goes_the_shorter_way_round() {
    let l_shape = [
        "shape = \"cuboid\"\nhalf_extents_m = [4.0, 0.4, 0.5]\nposition_m = [-2.0, 5.0, 0.5]",
        "shape = \"cuboid\"\nhalf_extents_m = [0.4, 7.9, 0.5]\nposition_m = [2.4, -2.5, 0.5]",
    ];
    let a = layer(&obstacles(&l_shape));
    // Above the wall, 1.3 m from its band; turning towards the target is
    // east (sense −1 on the top face, whose counterclockwise tangent points
    // west).
    let hit = [-1.5, 6.9];
    assert_eq!(
        a.shorter_way_round(
            a.nearest_component(hit[0], hit[1]),
            hit,
            hit[0].hypot(hit[1]),
            [0.0, 0.0]
        ),
        Some(1.0)
    );
    // Mirrored, the other way.
    let mirrored = [
        "shape = \"cuboid\"\nhalf_extents_m = [4.0, 0.4, 0.5]\nposition_m = [2.0, 5.0, 0.5]",
        "shape = \"cuboid\"\nhalf_extents_m = [0.4, 7.9, 0.5]\nposition_m = [-2.4, -2.5, 0.5]",
    ];
    let b = layer(&obstacles(&mirrored));
    assert_eq!(
        b.shorter_way_round(
            b.nearest_component(1.5, 6.9),
            [1.5, 6.9],
            1.5f64.hypot(6.9),
            [0.0, 0.0]
        ),
        Some(-1.0)
    );
    // A closed ring round the start has no way out either way.
    let ring = layer(&obstacles(&[
        "shape = \"cuboid\"\nhalf_extents_m = [6.0, 0.4, 0.5]\nposition_m = [0.0, 6.0, 0.5]",
        "shape = \"cuboid\"\nhalf_extents_m = [6.0, 0.4, 0.5]\nposition_m = [0.0, 18.0, 0.5]",
        "shape = \"cuboid\"\nhalf_extents_m = [0.4, 6.4, 0.5]\nposition_m = [-6.0, 12.0, 0.5]",
        "shape = \"cuboid\"\nhalf_extents_m = [0.4, 6.4, 0.5]\nposition_m = [6.0, 12.0, 0.5]",
    ]));
    let part = ring.nearest_component(0.0, 8.5);
    assert_eq!(
        ring.shorter_way_round(part, [0.0, 8.5], 8.5, [0.0, 0.0]),
        None
    );
    // Driven: round the free end and home, well inside the time the long
    // way (about 35 m along the band at 0.8 m/s) would take.
    let mut a = layer(&obstacles(&l_shape));
    let d = drive(&mut a, [-1.5, 12.0, -std::f64::consts::FRAC_PI_2], 30.0);
    assert!(d.closest >= 0.0, "entered the band: {:.3} m", d.closest);
    assert_eq!(d.follows, 1);
    assert!(
        d.final_distance < 0.2,
        "ended {:.2} m out",
        d.final_distance
    );
}

/// A doorway: two walls in a line with a 3 m gap above the target. A robot
/// that meets the wall beside the gap follows it into the gap and leaves
/// the boundary where the way to its goal is clear, instead of going on
/// round the wall's far end. Two things sent it there: in a gap the band's
/// normal points across the gap, so by the normal alone the goal stayed
/// "behind" the band; and the gap is narrower than twice the follow
/// distance, so the walls' contours do not meet and a follow that reached
/// the gap's mouth jumped to the other wall's contour. The second matters
/// for a goal that is not in sight from the mouth (a packed fleet's slot
/// off to the side).
#[test]
fn a_follow_leaves_through_a_gap() {
    let door = [
        "shape = \"cuboid\"\nhalf_extents_m = [6.0, 0.4, 0.5]\nposition_m = [-7.5, 6.0, 0.5]",
        "shape = \"cuboid\"\nhalf_extents_m = [6.0, 0.4, 0.5]\nposition_m = [7.5, 6.0, 0.5]",
    ];
    // The Husky's half diagonal (0.6 m) and the default margin leave the
    // centres a corridor 0.6 m wide, twice the follow distance: the
    // narrowest open gap, so the walls are two parts of the band.
    let mut a = layer(&obstacles(&door));
    assert_ne!(a.component[0], a.component[1]);
    for (start, goal) in [
        ([4.0, 12.0, -1.8], [0.0, 0.0]),
        ([-6.0, 11.0, -1.2], [0.0, 0.0]),
        ([4.0, 12.0, -1.8], [-2.5, 1.0]),
        ([-6.0, 11.0, -1.2], [2.5, 2.0]),
    ] {
        a.set_goals(0, &[goal]);
        a.modes[0] = AvoidMode::Free;
        a.last_follow[0] = None;
        let mut p = start;
        let mut farthest_x: f64 = 0.0;
        let mut closest = f64::INFINITY;
        let mut follows = 0;
        for _ in 0..(25.0 / DT) as usize {
            let (v, w) = go_to([p[0] - goal[0], p[1] - goal[1], p[2]]);
            let cmd = a.apply(0, p, v, w);
            follows += u32::from(a.follows_boundary(0));
            p = unicycle_step(p, cmd.v.clamp(-1.0, 1.0), cmd.omega.clamp(-2.0, 2.0), DT);
            farthest_x = farthest_x.max(p[0].abs());
            closest = closest.min(a.distance(p[0], p[1]));
        }
        let case = format!("from {start:?} to {goal:?}");
        assert!(follows > 0, "{case}: never followed the wall");
        assert!(closest >= 0.0, "{case}: entered the band ({closest:.3} m)");
        // The way round a far end (x = 14.7 m) is about 30 m: not in 25 s.
        assert!(
            farthest_x < 7.0,
            "{case}: went out to x = {farthest_x:.1} m"
        );
        let d = (p[0] - goal[0]).hypot(p[1] - goal[1]);
        assert!(d < 0.2, "{case}: ended {d:.2} m from the goal");
    }
    // A gap of 2.8 m leaves a corridor narrower than a follow's two
    // contours: one part, closed to the straight way, and a robot from
    // above goes round a wall's far end instead of trying to thread it.
    let narrow = layer(&obstacles(&[
        "shape = \"cuboid\"\nhalf_extents_m = [6.0, 0.4, 0.5]\nposition_m = [-7.4, 6.0, 0.5]",
        "shape = \"cuboid\"\nhalf_extents_m = [6.0, 0.4, 0.5]\nposition_m = [7.4, 6.0, 0.5]",
    ]));
    assert_eq!(narrow.component[0], narrow.component[1]);
    assert!(!narrow.clear_way([0.0, 9.0], [0.0, 0.0]));
    assert!(a.clear_way([0.0, 9.0], [0.0, 0.0]));
}

/// A robot that follows the far side of a gap while it stands at the near
/// side's band (a random layout's doorway, robot 5 of seed 8): its own
/// part's contour lies across the gap, the near side's band in the way.
/// It slides along the near side instead of pressing into it, where the
/// barrier held it still for the rest of the run (it moved 0 m in 3 s;
/// now 0.9 m).
#[test]
fn a_follow_slides_along_the_near_side_of_a_gap() {
    let walls = [
        "shape = \"cuboid\"\nhalf_extents_m = [6.42, 0.3, 0.5]\nposition_m = [11.15, -16.37, 0.5]\nyaw_rad = 1.010",
        "shape = \"cuboid\"\nhalf_extents_m = [6.42, 0.3, 0.5]\nposition_m = [19.59, -2.92, 0.5]\nyaw_rad = 1.010",
    ];
    let mut a = ObstacleAvoidance::new(
        &AvoidanceConfig::default(),
        &obstacles(&walls),
        0.57,
        [0.0, 0.0],
        1.0,
        1,
    )
    .unwrap();
    assert_ne!(a.component[0], a.component[1]);
    let p = [16.43, -10.73, 1.45];
    assert!(a.distance(p[0], p[1]) < 0.01, "not at the near side's band");
    a.modes[0] = AvoidMode::Following {
        sense: -1.0,
        hit_distance: 30.0,
        component: a.component[1],
    };
    let mut q = p;
    for _ in 0..(3.0 / DT) as usize {
        let cmd = a.apply(0, q, 0.5, 0.0);
        q = unicycle_step(q, cmd.v.clamp(-1.0, 1.0), cmd.omega.clamp(-2.0, 2.0), DT);
        assert!(a.distance(q[0], q[1]) > -0.01, "entered the band at {q:?}");
    }
    let moved = (q[0] - p[0]).hypot(q[1] - p[1]);
    assert!(moved > 0.5, "moved {moved:.2} m in 3 s");
}
