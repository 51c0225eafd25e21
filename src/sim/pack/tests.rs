use super::*;
use crate::geom::obstacles::ObstacleSpec;

const ISO: [[f64; 2]; 2] = [[0.2, 0.0], [0.0, 0.2]];
/// The Husky's footprint diameter with a 0.1 m margin and the slack.
const HUSKY_SPACING: f64 = 2.0 * 0.6035 + 0.1 + SPACING_SLACK_M;

fn pairwise_min(points: &[[f64; 2]]) -> f64 {
    let mut min = f64::INFINITY;
    for (i, p) in points.iter().enumerate() {
        for q in &points[i + 1..] {
            min = min.min((p[0] - q[0]).hypot(p[1] - q[1]));
        }
    }
    min
}

fn farthest(points: &[[f64; 2]], mean: [f64; 2]) -> f64 {
    points
        .iter()
        .map(|p| (p[0] - mean[0]).hypot(p[1] - mean[1]))
        .fold(0.0, f64::max)
}

#[test]
fn the_slots_of_16_and_64_huskies_are_a_compact_balanced_lattice() {
    for (n, bar) in [(16, 3.0), (64, 6.0)] {
        let mean = [1.0, -2.0];
        let slots = hexagonal_slots(mean, ISO, n, HUSKY_SPACING, None);
        assert_eq!(slots.len(), n);
        // Neighbours of any heading fit side by side, no closer.
        assert!((pairwise_min(&slots) - HUSKY_SPACING).abs() < 1e-9);
        // No farther out than a disc of n lattice cells (0.525 a √n), and
        // 0.2 m inside the bars (16 Huskies within 3 m, 64 within
        // 6 m): 2.75 and 5.75 m.
        let r = farthest(&slots, mean);
        let disc = (n as f64 * 3f64.sqrt() / (2.0 * PI)).sqrt() * HUSKY_SPACING;
        assert!(
            r <= disc && r <= bar - 0.2,
            "{n} slots reach {r:.3} m (disc {disc:.3} m)"
        );
        let centroid = slots.iter().fold([0.0, 0.0], |c, p| {
            [c[0] + p[0] / n as f64, c[1] + p[1] / n as f64]
        });
        let off = (centroid[0] - mean[0]).hypot(centroid[1] - mean[1]);
        assert!(off < 0.1, "{n} slots: centroid {off:.3} m off the mean");
    }
}

#[test]
fn an_elongated_target_gets_an_elongated_pack() {
    // σ_x = 2 σ_y: the pack is wider along x.
    let slots = hexagonal_slots(
        [0.0, 0.0],
        [[0.8, 0.0], [0.0, 0.2]],
        32,
        HUSKY_SPACING,
        None,
    );
    let span = |k: usize| slots.iter().map(|p| p[k].abs()).fold(0.0, f64::max);
    assert!(
        span(0) > 1.5 * span(1),
        "x {:.2} m, y {:.2} m",
        span(0),
        span(1)
    );
}

#[test]
fn slots_keep_clear_of_the_grown_obstacles() {
    let spec = ObstacleSpec::Ball {
        center: [0.0, 0.0],
        radius: 1.5,
    };
    let field = ObstacleField::new(&[spec]);
    let slots = hexagonal_slots([0.0, 0.0], ISO, 16, HUSKY_SPACING, Some(&field));
    assert_eq!(slots.len(), 16);
    assert!(slots.iter().all(|p| p[0].hypot(p[1]) >= 1.5 - 1e-6));
}

#[test]
fn a_target_that_holds_the_fleet_gets_no_slots() {
    let limits = [1.0, 2.0];
    let new = |cov, n| Packing::new([0.0, 0.0], cov, n, 0.6035, 0.1, None, 40.0, 0.05, limits);
    assert!(new(ISO, 16).is_some());
    // 16 Huskies over N(0, 25 I): 0.16 of a robot per cell at the peak.
    assert!(new([[25.0, 0.0], [0.0, 25.0]], 16).is_none());
    assert!(new(ISO, 0).is_none());
    // Nothing to pack for one robot; too many to assign for 1025.
    assert!(new(ISO, 1).is_none() && new(ISO, 2).is_some());
    assert!(new(ISO, MAX_SLOTTED_FLEET + 1).is_none());
    let per_cell = robots_per_cell_at_peak([[25.0, 0.0], [0.0, 25.0]], 16, HUSKY_SPACING);
    assert!(
        (per_cell - 16.0 * HUSKY_SPACING.powi(2) * 0.75f64.sqrt() / (2.0 * PI * 25.0)).abs()
            < 1e-12
    );
}

#[test]
fn the_assignment_is_the_least_total_squared_distance() {
    // Every assignment of 5 starts to 6 slots, against the Hungarian one.
    let starts: [[f64; 2]; 5] = [[0.3, 4.0], [-2.0, 1.0], [5.0, -1.0], [0.0, 0.0], [1.0, 1.2]];
    let slots: [[f64; 2]; 6] = [
        [0.0, 0.0],
        [1.0, 0.0],
        [0.0, 1.0],
        [-1.0, 0.0],
        [0.0, -1.0],
        [1.0, 1.0],
    ];
    let cost = |a: &[usize]| -> f64 {
        a.iter()
            .enumerate()
            .map(|(i, &j)| {
                (starts[i][0] - slots[j][0]).powi(2) + (starts[i][1] - slots[j][1]).powi(2)
            })
            .sum()
    };
    let mut best = f64::INFINITY;
    let mut pick = vec![0usize; 5];
    fn all(k: usize, pick: &mut Vec<usize>, used: &mut [bool; 6], f: &mut dyn FnMut(&[usize])) {
        if k == pick.len() {
            return f(pick);
        }
        for j in 0..6 {
            if !used[j] {
                used[j] = true;
                pick[k] = j;
                all(k + 1, pick, used, f);
                used[j] = false;
            }
        }
    }
    all(0, &mut pick, &mut [false; 6], &mut |a| {
        best = best.min(cost(a))
    });
    let hungarian = least_squares_assignment(&starts, &slots);
    let mut seen = hungarian.clone();
    seen.sort_unstable();
    seen.dedup();
    assert_eq!(seen.len(), 5, "one slot each: {hungarian:?}");
    assert!(
        (cost(&hungarian) - best).abs() < 1e-9,
        "{} against {best}",
        cost(&hungarian)
    );
}

#[test]
fn the_policy_sees_each_robot_less_its_slot_until_the_horizon() {
    let mut p = Packing::new(
        [0.0, 0.0],
        ISO,
        2,
        0.6035,
        0.1,
        None,
        40.0,
        0.05,
        [1.0, 2.0],
    )
    .unwrap();
    // Two robots far east and far west take the eastern and western slot.
    let states = [10.0, 0.0, 1.0, -10.0, 0.0, 2.0];
    let mut seen = [0.0; 6];
    p.show(&[0.0, 0.0], &states, &mut seen);
    let slots = p.slots().to_vec();
    let a = p.assignment().unwrap().to_vec();
    assert!(slots[a[0]][0] > slots[a[1]][0]);
    for r in 0..2 {
        assert!((seen[3 * r] - (states[3 * r] - slots[a[r]][0])).abs() < 1e-12);
        assert!((seen[3 * r + 1] - (states[3 * r + 1] - slots[a[r]][1])).abs() < 1e-12);
        assert_eq!(
            seen[3 * r + 2],
            states[3 * r + 2],
            "headings are not shifted"
        );
    }
    // Past the horizon: the true positions, and the seek drives.
    p.show(&[40.0, 40.0], &states, &mut seen);
    assert_eq!(seen, states);
    let mut controls = [9.0; 4];
    p.steer(&[39.0, 39.0], &states, &mut controls);
    assert_eq!(controls, [9.0; 4], "no seek before the horizon");
    p.steer(&[40.0, 40.0], &states, &mut controls);
    assert_ne!(controls, [9.0; 4]);
}

#[test]
fn the_seek_drives_onto_the_slot_and_parks() {
    // A unicycle 3 m from its slot, facing away from it: it backs in (it
    // does not turn round), arrives and parks, and stays parked.
    let (slot, limits) = ([3.0, 0.5], [1.0, 2.0]);
    let (mut s, mut parked, mut sense) = ([0.0, 0.0, PI], false, 1.0);
    let dt = 0.05;
    let mut backwards = 0;
    for _ in 0..600 {
        let [v, w] = seek(s, slot, limits, &mut parked, &mut sense);
        assert!(v.abs() <= SEEK_SPEED * limits[0] + 1e-12 && w.abs() <= limits[1] + 1e-12);
        backwards += usize::from(v < 0.0);
        s = [
            s[0] + v * s[2].cos() * dt,
            s[1] + v * s[2].sin() * dt,
            s[2] + w * dt,
        ];
    }
    let d = (s[0] - slot[0]).hypot(s[1] - slot[1]);
    assert!(parked && d < ARRIVE_M, "{d:.3} m from the slot");
    assert!(backwards > 100, "backed in: {backwards} ticks");
    // Parked, it has turned in place along the lattice's rows (0 or π).
    let along_rows = (s[2].rem_euclid(PI)).min(PI - s[2].rem_euclid(PI));
    assert!(along_rows <= ALIGNED_RAD, "heading {:.3} rad", s[2]);
    assert_eq!(seek(s, slot, limits, &mut parked, &mut sense), [0.0, 0.0]);
}

#[test]
fn a_jammed_robot_backs_out_of_the_pack_then_seeks_again() {
    let (period, limits) = (0.05, [1.0, 2.0]);
    let mut p = Packing::new([0.0, 0.0], ISO, 2, 0.6035, 0.1, None, 40.0, period, limits).unwrap();
    // Each robot a metre off its slot, turned across the way to it, and
    // held there (its neighbours block every command it gets).
    let mut seen = [0.0; 6];
    p.show(&[0.0, 0.0], &[5.0, 0.0, 0.0, -5.0, 0.0, 0.0], &mut seen);
    let slots: Vec<[f64; 2]> = p.goals().to_vec();
    let states: Vec<f64> = slots
        .iter()
        .flat_map(|s| {
            let out = [s[0] / s[0].hypot(s[1]), s[1] / s[0].hypot(s[1])];
            [
                s[0] + out[0],
                s[1] + out[1],
                out[1].atan2(out[0]) + FRAC_PI_2,
            ]
        })
        .collect();
    let (stall, retreat) = ((STALL_S / period) as usize, (RETREAT_S / period) as usize);
    let mut controls = [0.0; 4];
    for tick in 0..stall + retreat + 5 {
        p.steer(&[40.0, 40.0], &states, &mut controls);
        for r in 0..2 {
            let (s, u) = (&states[3 * r..3 * r + 3], &controls[2 * r..2 * r + 2]);
            let backing_out = tick >= stall && tick < stall + retreat;
            if backing_out {
                // Straight (no turn), away from the target mean.
                let away = u[0] * (s[0] * s[2].cos() + s[1] * s[2].sin());
                assert_eq!(u[1], 0.0, "tick {tick}");
                assert!((u[0].abs() - RETREAT_SPEED * limits[0]).abs() < 1e-12);
                assert!(away >= 0.0, "tick {tick}: {u:?} at {s:?}");
            } else {
                // The seek: it turns towards its slot.
                assert!(u[1].abs() > 0.5, "tick {tick}: {u:?}");
            }
        }
    }
}
