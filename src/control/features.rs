//! The network's inputs: how a state and a time become the feature vector
//! the policy network sees, by [`PolicyMeta`]'s mapping. Inference
//! ([`super::policy::Policy`]) calls these functions; the burn rollout and
//! the fused engine compute the same features on tensors and SIMD lanes
//! (and a test holds them to these).
//!
//! Two forms of the state features:
//! - the state itself, each coordinate `(x − offset) / scale` (an angle
//!   wrapped first), or an angle as (cos θ, sin θ) with `cos_sin_angles`;
//! - with `target_frame` (a planar pose), the target mean in the robot's
//!   frame, the [`box_radius`], and for a target that is not round in
//!   (x, y) its major axis as seen from the robot ([`target_axis_inputs`]).

use super::policy::PolicyMeta;
use crate::geom::wrap_angle;

/// Width of the network's input for `meta`: the state features, then time.
pub fn input_width(meta: &PolicyMeta) -> usize {
    state_features(meta) + 1
}

/// Number of state features (time excluded).
pub fn state_features(meta: &PolicyMeta) -> usize {
    if meta.target_frame {
        return 3 + if meta.target_axis_rad.is_some() { 2 } else { 0 };
    }
    meta.state_dim
        + if meta.cos_sin_angles {
            meta.angle_dims.len()
        } else {
            0
        }
}

/// The length (state units) that divides the target-frame inputs: the mean
/// of the x and y input scales, one length for both since the frame turns
/// with the robot.
pub fn target_frame_scale(meta: &PolicyMeta) -> f64 {
    0.5 * (meta.state_scale[0] + meta.state_scale[1])
}

/// The target mean in the frame of a robot at pose (x, y, θ), over
/// [`target_frame_scale`]: (p, q) = R(−θ)(μ − (x, y)) / S, p ahead, q to
/// the left.
pub fn target_in_robot_frame(x: &[f64], meta: &PolicyMeta) -> [f64; 2] {
    let s = target_frame_scale(meta);
    let (dx, dy) = (meta.target_mean[0] - x[0], meta.target_mean[1] - x[1]);
    let (sn, cs) = x[2].sin_cos();
    [(dx * cs + dy * sn) / s, (dy * cs - dx * sn) / s]
}

/// How far out in the domain box a position is, max(|x̂|, |ŷ|) of the
/// scaled (x, y): 0 at the box's centre, 1 on its sides. The third
/// target-frame input: it tells the box's corners from its sides, which
/// the target alone cannot (a start 28 m out can only be in a corner of a
/// 40 m square), and it is the same under quarter turns about the centre.
pub fn box_radius(x: &[f64], meta: &PolicyMeta) -> f64 {
    let a = ((x[0] - meta.state_offset[0]) / meta.state_scale[0]).abs();
    let b = ((x[1] - meta.state_offset[1]) / meta.state_scale[1]).abs();
    a.max(b)
}

/// The target's major axis φ as seen from a robot of heading θ, at φ − θ
/// in its frame: (cos 2(φ − θ), sin 2(φ − θ)), the fourth and fifth
/// target-frame inputs where the target is not round
/// (`PolicyMeta::target_axis_rad`). They are the direction of the
/// traceless part of the target's covariance in the robot's frame,
/// R(−θ) Σ R(θ): without them a policy that turns with the robot cannot
/// tell the target's long side from its short one. An axis is a line, so
/// φ and φ + π give the same inputs.
pub fn target_axis_inputs(theta: f64, axis_rad: f64) -> [f64; 2] {
    let (s, c) = (2.0 * (axis_rad - theta)).sin_cos();
    [c, s]
}

/// The major axis (radians, in (−π/2, π/2]) of a 2-D covariance with
/// variances `var_x`, `var_y` and covariance `cov_xy`, or `None` where it
/// is round (no axis).
pub fn major_axis(var_x: f64, var_y: f64, cov_xy: f64) -> Option<f64> {
    let (a, b) = (var_x - var_y, 2.0 * cov_xy);
    (a != 0.0 || b != 0.0).then(|| 0.5 * b.atan2(a))
}

/// The network's state features of one state `x` into `out` (length
/// [`state_features`]).
pub fn network_inputs(x: &[f64], meta: &PolicyMeta, out: &mut [f32]) {
    if meta.target_frame {
        let [p, q] = target_in_robot_frame(x, meta);
        out[0] = p as f32;
        out[1] = q as f32;
        out[2] = box_radius(x, meta) as f32;
        if let Some(axis) = meta.target_axis_rad {
            let [c, s] = target_axis_inputs(x[2], axis);
            out[3] = c as f32;
            out[4] = s as f32;
        }
        return;
    }
    let d = meta.state_dim;
    for i in 0..d {
        let angle = meta.angle_dims.iter().position(|&a| a == i);
        out[i] = match angle {
            Some(j) if meta.cos_sin_angles => {
                out[d + j] = x[i].sin() as f32;
                x[i].cos() as f32
            }
            Some(_) => ((wrap_angle(x[i]) - meta.state_offset[i]) / meta.state_scale[i]) as f32,
            None => ((x[i] - meta.state_offset[i]) / meta.state_scale[i]) as f32,
        };
    }
}

/// The network's time input for reverse time `t_s`.
pub fn time_input(t_s: f64, meta: &PolicyMeta) -> f64 {
    t_s.clamp(0.0, meta.horizon_s) / meta.time_scale_s
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

    /// The axis of a covariance: along x, along y, the diagonals, none
    /// for a round one; and the inputs are those of R(−θ) Σ R(θ).
    #[test]
    fn major_axis_and_its_inputs_follow_the_covariance() {
        assert_eq!(major_axis(2.0, 1.0, 0.0), Some(0.0));
        assert!((major_axis(1.0, 2.0, 0.0).unwrap() - FRAC_PI_2).abs() < 1e-12);
        assert!((major_axis(1.0, 1.0, 0.5).unwrap() - FRAC_PI_4).abs() < 1e-12);
        assert!((major_axis(1.0, 1.0, -0.5).unwrap() + FRAC_PI_4).abs() < 1e-12);
        assert_eq!(major_axis(0.3, 0.3, 0.0), None);
        // Σ = [[0.5, 0.2], [0.2, 0.3]] seen from heading θ: the traceless
        // part of R(−θ) Σ R(θ), (Σ'xx − Σ'yy, 2 Σ'xy), points along the inputs.
        let (vx, vy, c) = (0.5, 0.3, 0.2);
        let axis = major_axis(vx, vy, c).unwrap();
        for theta in [0.0, 0.7, -2.0, PI] {
            let (s, k) = f64::sin_cos(theta);
            // R(−θ) Σ R(θ) with R(θ) = [[k, −s], [s, k]].
            let xx = k * k * vx + 2.0 * s * k * c + s * s * vy;
            let yy = s * s * vx - 2.0 * s * k * c + k * k * vy;
            let xy = (k * k - s * s) * c + s * k * (vy - vx);
            let (u, w) = (xx - yy, 2.0 * xy);
            let norm = u.hypot(w);
            let [ci, si] = target_axis_inputs(theta, axis);
            assert!(
                (ci - u / norm).abs() < 1e-12,
                "θ {theta}: {ci} vs {}",
                u / norm
            );
            assert!(
                (si - w / norm).abs() < 1e-12,
                "θ {theta}: {si} vs {}",
                w / norm
            );
            let [c2, s2] = target_axis_inputs(theta, axis + PI);
            assert!((c2 - ci).abs() < 1e-12 && (s2 - si).abs() < 1e-12);
        }
    }
}
