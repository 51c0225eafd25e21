//! The slide filter: the training model's obstacle contact, realised on a
//! unicycle.
//!
//! In training, a reverse step that would end inside an (inflated) obstacle
//! footprint slides along its boundary instead (`cost.obstacle_contact =
//! "slide"`), so the policy learns to rely on that: near an obstacle its field
//! may point into it and the model still goes round. A real robot does not
//! slide sideways: it drives into the obstacle and is held there. The filter
//! gives the robot the model's behaviour: when the point the robot would reach
//! within `lookahead_s` lies inside a footprint grown by `inflate_m`, the
//! command's velocity component into the footprint is removed, and the robot
//! turns its heading (or its tail, when reversing) along what is left, the
//! boundary's tangent, at the speed of that tangential component. Outside
//! that band the policy's command passes unchanged.

use crate::config::scenario::{ObstacleConfig, SafetyConfig};
use crate::geom::obstacles::{ObstacleField, ObstacleSpec};
use crate::geom::steer_onto;

/// The filter of a scenario's `[safety]` section.
pub struct SlideFilter {
    keep_out: ObstacleField,
    lookahead_s: f64,
    turn_time_s: f64,
}

impl SlideFilter {
    /// The filter around `obstacles`' footprints, `None` when the scenario
    /// turns it off or has no obstacles.
    pub fn new(safety: &SafetyConfig, obstacles: &[ObstacleConfig]) -> Option<Self> {
        if !safety.slide_filter || obstacles.is_empty() {
            return None;
        }
        let specs: Vec<ObstacleSpec> = obstacles
            .iter()
            .map(|o| o.grown_footprint(safety.inflate_m))
            .collect();
        Some(Self {
            keep_out: ObstacleField::new(&specs),
            lookahead_s: safety.lookahead_s,
            turn_time_s: safety.turn_time_s,
        })
    }

    /// The command for a robot at `(x, y, θ)` that the policy asked to do
    /// `(v, ω)`, and whether the filter changed it.
    pub fn apply(&self, pose: [f64; 3], v: f64, omega: f64) -> (f64, f64, bool) {
        let [x, y, theta] = pose;
        let (s, c) = theta.sin_cos();
        let vel = [v * c, v * s];
        // Inside the band already: the current position decides; else the
        // look-ahead point.
        let probe = if self.keep_out.blocked(x, y) {
            [x, y]
        } else {
            [x + vel[0] * self.lookahead_s, y + vel[1] * self.lookahead_s]
        };
        let normals = self.normals_at(probe, vel);
        let allowed = |u: [f64; 2]| normals.iter().all(|n| u[0] * n[0] + u[1] * n[1] >= -1e-12);
        if allowed(vel) {
            // Clear, or already moving out of (or along) every footprint.
            return (v, omega, false);
        }
        // The slide: the allowed velocity closest to the command. The allowed
        // set is a cone (u · n_i >= 0 for every footprint), so the closest
        // point is the command without its component along one normal, or,
        // in a corner between footprints, nothing at all.
        let tangent = normals
            .iter()
            .map(|n| {
                let d = vel[0] * n[0] + vel[1] * n[1];
                [vel[0] - d * n[0], vel[1] - d * n[1]]
            })
            .filter(|&u| allowed(u))
            .min_by(|a, b| {
                let gap = |u: &[f64; 2]| (u[0] - vel[0]).hypot(u[1] - vel[1]);
                gap(a).total_cmp(&gap(b))
            })
            .unwrap_or([0.0, 0.0]);
        let speed = tangent[0].hypot(tangent[1]);
        if speed < 1e-6 {
            // Head-on: nothing tangential is left; stop and keep the turn.
            return (0.0, omega, true);
        }
        // Drive along the tangent the way the policy drives (forwards or
        // backwards): turn the heading, or the tail, onto it.
        let along = tangent[1].atan2(tangent[0]);
        let heading = if v >= 0.0 {
            along
        } else {
            along + std::f64::consts::PI
        };
        let (forward, err) = steer_onto(heading, theta, speed);
        (v.signum() * forward, err / self.turn_time_s, true)
    }
}

impl SlideFilter {
    /// The outward unit normal of every footprint that contains `probe` (two
    /// where footprints overlap, e.g. at the corner of an L-shaped wall). A
    /// probe exactly on a boundary is its own nearest boundary point, so it
    /// is looked at again a millimetre further along the velocity `vel`.
    fn normals_at(&self, probe: [f64; 2], vel: [f64; 2]) -> Vec<[f64; 2]> {
        let of = |p: [f64; 2]| -> Vec<[f64; 2]> {
            self.keep_out
                .exit_points(p[0], p[1])
                .into_iter()
                .filter_map(|e| {
                    let out = [e[0] - p[0], e[1] - p[1]];
                    let len = out[0].hypot(out[1]);
                    (len > 1e-9).then(|| [out[0] / len, out[1] / len])
                })
                .collect()
        };
        let normals = of(probe);
        let speed = vel[0].hypot(vel[1]);
        if !normals.is_empty() || speed == 0.0 || !self.keep_out.blocked(probe[0], probe[1]) {
            return normals;
        }
        of([
            probe[0] + 1e-3 * vel[0] / speed,
            probe[1] + 1e-3 * vel[1] / speed,
        ])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wall_filter() -> SlideFilter {
        // A wall along x = 0 (from y = -5 to 5), 1 m thick, grown by 0.5 m:
        // the keep-out band's face is at x = -1.
        let wall: ObstacleConfig = toml::from_str(
            "shape = \"cuboid\"\nhalf_extents_m = [0.5, 5.0, 0.5]\nposition_m = [0.0, 0.0, 0.5]",
        )
        .unwrap();
        SlideFilter::new(&wall_filter_config(), &[wall]).unwrap()
    }

    fn wall_filter_config() -> SafetyConfig {
        SafetyConfig {
            slide_filter: true,
            inflate_m: 0.5,
            lookahead_s: 0.5,
            turn_time_s: 0.25,
        }
    }

    #[test]
    fn a_clear_path_passes_unchanged() {
        let f = wall_filter();
        // 3 m away heading at the wall, and beside the wall heading along it.
        assert_eq!(f.apply([-4.0, 0.0, 0.0], 1.0, 0.3), (1.0, 0.3, false));
        assert_eq!(
            f.apply([-1.2, 0.0, std::f64::consts::FRAC_PI_2], 1.0, -0.2),
            (1.0, -0.2, false)
        );
    }

    #[test]
    fn a_slanted_approach_turns_along_the_wall_at_the_tangential_speed() {
        let f = wall_filter();
        // Heading 45° into the wall, the look-ahead point 0.30 m inside.
        let th = std::f64::consts::FRAC_PI_4;
        let (v, w, changed) = f.apply([-1.05, 0.0, th], 1.0, 0.0);
        assert!(changed);
        // The tangent is +y, 45° to the left: turn left at err / 0.25 s, and
        // drive at (1 · sin 45°) · cos 45° = 0.5 m/s meanwhile.
        // (parry3d works in f32: 1e-5.)
        assert!((w - th / 0.25).abs() < 1e-5, "ω {w}");
        assert!((v - 0.5).abs() < 1e-5, "v {v}");
        // Reversing into the wall (tail first): the tail turns along it.
        let (v, w, changed) = f.apply([-1.05, 0.0, std::f64::consts::PI + th], -1.0, 0.0);
        assert!(changed && (v + 0.5).abs() < 1e-5 && (w - th / 0.25).abs() < 1e-5);
    }

    #[test]
    fn in_the_corner_between_two_footprints_nothing_is_left() {
        // A second wall along y = 0 (x from -10 to 0) across the first: the
        // grown footprints meet in a concave corner at (-1, -1). From
        // (-1.3, -1.3) the look-ahead point is inside both.
        let walls: Vec<ObstacleConfig> = [
            "shape = \"cuboid\"\nhalf_extents_m = [0.5, 5.0, 0.5]\nposition_m = [0.0, 0.0, 0.5]",
            "shape = \"cuboid\"\nhalf_extents_m = [5.0, 0.5, 0.5]\nposition_m = [-5.0, 0.0, 0.5]",
        ]
        .iter()
        .map(|t| toml::from_str(t).unwrap())
        .collect();
        let f = SlideFilter::new(&wall_filter_config(), &walls).unwrap();
        let quarter = std::f64::consts::FRAC_PI_4;
        // Into the corner: nothing is left but the turn.
        let (v, w, changed) = f.apply([-1.3, -1.3, quarter], 1.0, 0.1);
        assert!(changed && v == 0.0 && w == 0.1, "({v}, {w})");
        // Into the first wall only, away from the second: it slides along -y.
        let (v, w, changed) = f.apply([-1.3, -1.3, -quarter], 1.0, 0.0);
        assert!(
            changed && (v - 0.5).abs() < 1e-5 && (w + quarter / 0.25).abs() < 1e-5,
            "({v}, {w})"
        );
    }

    #[test]
    fn between_a_slab_and_a_disc_the_closest_allowed_velocity_is_taken() {
        // The robot at (0, 0.05) is inside a slab (y in [0, 1]) and a disc of
        // radius 1 at (-0.57, 0.81): outward normals (0, -1) and (0.6, -0.8),
        // not at right angles. Exact footprints (inflate 0).
        let shapes: Vec<ObstacleConfig> = [
            "shape = \"cuboid\"\nhalf_extents_m = [5.0, 0.5, 0.5]\nposition_m = [0.0, 0.5, 0.5]",
            "shape = \"ball\"\nradius_m = 1.0\nposition_m = [-0.57, 0.81, 0.5]",
        ]
        .iter()
        .map(|t| toml::from_str(t).unwrap())
        .collect();
        let config = SafetyConfig {
            inflate_m: 0.0,
            ..wall_filter_config()
        };
        let f = SlideFilter::new(&config, &shapes).unwrap();
        let deg = std::f64::consts::PI / 180.0;
        // At 120° into both: neither single projection is allowed, so it stops.
        let (v, w, changed) = f.apply([0.0, 0.05, 120.0 * deg], 1.0, 0.3);
        assert!(changed && v == 0.0 && w == 0.3, "({v}, {w})");
        // At 60°: dropping the slab's normal leaves (0.5, 0), which also
        // leaves the disc; the robot turns by -60° and drives at 0.5 cos 60°.
        let (v, w, changed) = f.apply([0.0, 0.05, 60.0 * deg], 1.0, 0.0);
        assert!(changed && (v - 0.25).abs() < 1e-4, "v {v}");
        assert!((w + 60.0 * deg / 0.25).abs() < 1e-4, "ω {w}");
        // Along the slab and out of the disc (heading 0°): left alone.
        assert_eq!(f.apply([0.0, 0.05, 0.0], 1.0, 0.1), (1.0, 0.1, false));
    }

    #[test]
    fn head_on_stops_and_moving_away_is_free() {
        let f = wall_filter();
        let (v, w, changed) = f.apply([-1.2, 0.0, 0.0], 1.0, 0.4);
        assert!(changed && v == 0.0 && w == 0.4);
        // Inside the band, backing out of it is left alone.
        assert_eq!(f.apply([-0.8, 0.0, 0.0], -1.0, 0.0), (-1.0, 0.0, false));
    }
}
