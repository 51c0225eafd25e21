//! Followers that meet head-on: two robots that follow one part of the
//! band in opposite senses meet on the one lane along its contour, and
//! neither can pass the other (the separation layer holds them nose to
//! nose for the rest of the run: wall.toml with robot collisions, seed 6,
//! two robots for the last 30 s). The later in fleet order turns back:
//! its follow's sense is reversed, and it goes round the other way.

use super::{AvoidMode, ObstacleAvoidance};

/// How near (robot reaches, centre to centre) two followers meet head-on.
const MEET_REACHES: f64 = 3.0;

/// How nearly each must face the other (the cosine of the angle between
/// its heading and the direction to the other): within about 45°.
const FACING_COS: f64 = 0.7;

/// How long (s) a robot that turned back does not turn back again (else two
/// robots could swap senses tick by tick).
const TURN_BACK_EVERY_S: f64 = 20.0;

impl ObstacleAvoidance {
    /// The sense of robot `row`'s follow (0 where it follows none).
    fn follow_sense(&self, row: usize) -> f64 {
        match self.modes[row] {
            AvoidMode::Following { sense, .. } => sense,
            AvoidMode::Free => 0.0,
        }
    }

    /// Reverse robot `row`'s follow (if it follows a boundary).
    fn turn_back(&mut self, row: usize) {
        if let AvoidMode::Following { sense, .. } = &mut self.modes[row] {
            *sense = -*sense;
        }
    }
}

/// When each robot of one fleet (the robots, or their twins) last turned
/// back.
#[derive(Debug, Clone)]
pub struct HeadOnTurns {
    reach_m: f64,
    last_s: Vec<f64>,
}

impl HeadOnTurns {
    /// For `rows` robots of footprint reach `reach_m` (m).
    pub fn new(reach_m: f64, rows: usize) -> Self {
        Self {
            reach_m,
            last_s: vec![f64::NEG_INFINITY; rows],
        }
    }

    /// At `time_s`, turn back the later of each two robots of rows
    /// `first_row..` (`states`: x, y, θ per row, from `first_row`) that
    /// follow one part of `avoidance`'s band in opposite senses and face
    /// each other nearer than three reaches.
    pub fn apply(
        &mut self,
        avoidance: &mut ObstacleAvoidance,
        first_row: usize,
        states: &[f64],
        time_s: f64,
    ) {
        let rows = self.last_s.len();
        // The followers and their parts: only they can meet.
        let followers: Vec<(usize, usize)> = (0..rows)
            .filter_map(|r| match avoidance.modes[first_row + r] {
                AvoidMode::Following { component, .. } => Some((r, component)),
                AvoidMode::Free => None,
            })
            .collect();
        let within = MEET_REACHES * self.reach_m;
        for (a, &(i, part_i)) in followers.iter().enumerate() {
            for &(j, part_j) in &followers[a + 1..] {
                // The senses as they stand now: a robot turned back this
                // tick no longer meets the others head-on.
                let (sense_i, sense_j) = (
                    avoidance.follow_sense(first_row + i),
                    avoidance.follow_sense(first_row + j),
                );
                if part_i != part_j || sense_i == sense_j {
                    continue;
                }
                let (pi, pj) = (&states[3 * i..3 * i + 3], &states[3 * j..3 * j + 3]);
                let (dx, dy) = (pj[0] - pi[0], pj[1] - pi[1]);
                let d = dx.hypot(dy);
                if d >= within || d < 1e-9 || time_s - self.last_s[j] < TURN_BACK_EVERY_S {
                    continue;
                }
                let faces = |theta: f64, ux: f64, uy: f64| {
                    (theta.cos() * ux + theta.sin() * uy) / d >= FACING_COS
                };
                if faces(pi[2], dx, dy) && faces(pj[2], -dx, -dy) {
                    avoidance.turn_back(first_row + j);
                    self.last_s[j] = time_s;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::scenario::{AvoidanceConfig, ObstacleConfig};

    /// Two robots on top of a 16 m wall (the band's edge at y = 7.6 m),
    /// 1.2 m apart, following it in opposite senses.
    fn meeting(heading_0: f64, heading_1: f64) -> (ObstacleAvoidance, [f64; 6]) {
        let wall: ObstacleConfig = toml::from_str(
            "shape = \"cuboid\"\nhalf_extents_m = [8.0, 0.4, 0.5]\nposition_m = [0.0, 6.0, 0.5]",
        )
        .unwrap();
        let config = AvoidanceConfig::default();
        let mut a = ObstacleAvoidance::new(&config, &[wall], 0.6, [0.0, 0.0], 1.0, 2).unwrap();
        for (row, sense) in [(0, 1.0), (1, -1.0)] {
            a.modes[row] = AvoidMode::Following {
                sense,
                hit_distance: 9.0,
                component: 0,
            };
        }
        (a, [-0.6, 7.9, heading_0, 0.6, 7.9, heading_1])
    }

    fn senses(a: &ObstacleAvoidance) -> Vec<f64> {
        (0..2).map(|r| a.follow_sense(r)).collect()
    }

    #[test]
    fn the_later_of_two_followers_that_meet_head_on_turns_back_once() {
        let (mut a, states) = meeting(0.0, std::f64::consts::PI);
        let mut turns = HeadOnTurns::new(0.6, 2);
        turns.apply(&mut a, 0, &states, 10.0);
        assert_eq!(senses(&a), [1.0, 1.0]);
        // Met again at once (the senses set back by hand): not for
        // `TURN_BACK_EVERY_S`.
        a.turn_back(1);
        turns.apply(&mut a, 0, &states, 10.05);
        assert_eq!(senses(&a), [1.0, -1.0]);
        turns.apply(&mut a, 0, &states, 10.0 + TURN_BACK_EVERY_S);
        assert_eq!(senses(&a), [1.0, 1.0]);
    }

    #[test]
    fn followers_that_do_not_face_each_other_keep_their_ways() {
        // Back to back, and one behind the other.
        for (h0, h1) in [(std::f64::consts::PI, 0.0), (0.0, 0.0)] {
            let (mut a, states) = meeting(h0, h1);
            HeadOnTurns::new(0.6, 2).apply(&mut a, 0, &states, 10.0);
            assert_eq!(senses(&a), [1.0, -1.0], "headings {h0}, {h1}");
        }
        // Facing, but 2 m apart (beyond three reaches).
        let (mut a, mut states) = meeting(0.0, std::f64::consts::PI);
        states[3] = 1.4;
        HeadOnTurns::new(0.6, 2).apply(&mut a, 0, &states, 10.0);
        assert_eq!(senses(&a), [1.0, -1.0]);
    }
}
