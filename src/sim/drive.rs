//! From a unicycle command (v, ω) to wheel speeds, and the ideal unicycle
//! itself (the kinematic mode). Pure functions, no physics.

/// The differential-drive mapping of a skid-steer robot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiffDrive {
    /// Wheel radius R (m).
    pub wheel_radius_m: f64,
    /// Geometric track (m), from the URDF.
    pub track_m: f64,
    /// Effective track = track × this factor (skid-steer scrubbing).
    pub effective_track_factor: f64,
    /// |v| limit (m/s).
    pub max_speed_mps: f64,
    /// |ω| limit (rad/s).
    pub max_yaw_rate_rps: f64,
}

impl DiffDrive {
    /// Effective track L_eff (m).
    pub fn effective_track_m(&self) -> f64 {
        self.track_m * self.effective_track_factor
    }

    /// Saturate a command at the robot's limits (non-finite commands become 0).
    pub fn saturate(&self, v: f64, omega: f64) -> (f64, f64) {
        let clamp = |x: f64, m: f64| if x.is_finite() { x.clamp(-m, m) } else { 0.0 };
        (
            clamp(v, self.max_speed_mps),
            clamp(omega, self.max_yaw_rate_rps),
        )
    }

    /// Wheel angular speeds (rad/s) `(right, left)` for an already saturated
    /// command: `v_r = (v + L_eff ω / 2) / R`, `v_l = (v − L_eff ω / 2) / R`.
    pub fn wheel_speeds(&self, v: f64, omega: f64) -> (f64, f64) {
        let half = 0.5 * self.effective_track_m() * omega;
        (
            (v + half) / self.wheel_radius_m,
            (v - half) / self.wheel_radius_m,
        )
    }
}

/// Advance the ideal unicycle `ẋ = v cos θ, ẏ = v sin θ, θ̇ = ω` by `dt`
/// under a constant command, exactly (arc of a circle).
pub fn unicycle_step(state: [f64; 3], v: f64, omega: f64, dt: f64) -> [f64; 3] {
    let [x, y, th] = state;
    let dth = omega * dt;
    if dth.abs() < 1e-9 {
        // Second-order expansion of the arc for tiny turns.
        let mid = th + 0.5 * dth;
        [x + v * dt * mid.cos(), y + v * dt * mid.sin(), th + dth]
    } else {
        let r = v / omega;
        [
            x + r * ((th + dth).sin() - th.sin()),
            y - r * ((th + dth).cos() - th.cos()),
            th + dth,
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unicycle_circle_closes() {
        let mut s = [0.0, 0.0, 0.0];
        let omega = 0.5;
        let n = 1000;
        let dt = std::f64::consts::TAU / omega / n as f64;
        for _ in 0..n {
            s = unicycle_step(s, 1.0, omega, dt);
        }
        assert!(s[0].abs() < 1e-9 && s[1].abs() < 1e-9, "{s:?}");
        // Straight line.
        let s = unicycle_step([1.0, 2.0, std::f64::consts::FRAC_PI_2], 2.0, 0.0, 0.5);
        assert!((s[0] - 1.0).abs() < 1e-12 && (s[1] - 3.0).abs() < 1e-12);
    }

    #[test]
    fn saturation_and_mapping() {
        let d = DiffDrive {
            wheel_radius_m: 0.1651,
            track_m: 0.5708,
            effective_track_factor: 1.7,
            max_speed_mps: 1.0,
            max_yaw_rate_rps: 2.0,
        };
        assert_eq!(d.saturate(3.0, -5.0), (1.0, -2.0));
        assert_eq!(d.saturate(f64::NAN, 0.5), (0.0, 0.5));
        let (r, l) = d.wheel_speeds(0.5, 0.0);
        assert!((r - 0.5 / 0.1651).abs() < 1e-12 && (l - r).abs() < 1e-12);
        let (r, l) = d.wheel_speeds(0.0, 1.0);
        assert!((r * 0.1651 - 0.5 * 0.5708 * 1.7).abs() < 1e-12 && (l + r).abs() < 1e-12);
    }
}
