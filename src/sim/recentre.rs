//! Fleet re-centring after the policy's horizon
//! (`policy.after_horizon = "recentre"`).
//!
//! The policy maps each start to its own part of p_target, and robots held
//! back by the crowd pack on the side they came from: a fleet from one side
//! ends as a pack beside the target, and a fleet from all round ends with
//! its centroid 0.3-0.5 m off where the last arrivals came from
//! (docs/fleets.md). The field of the horizon's end is a feedback law on
//! position, so showing it every robot's position shifted by an offset `o`
//! moves where it sends the robots by `−o`. An integral servo sets `o` from
//! the fleet's centroid error, with a deadband of the spread a centroid of
//! `n` draws of p_target has anyway, and a bound of the fleet's packed
//! radius (an error beyond it is not the pack's lopsidedness).

/// The servo's integral gain (1/s): the offset grows by this fraction of
/// the centroid's error per second.
const GAIN_PER_S: f64 = 0.1;

/// The deadband in standard deviations of the centroid of `n` draws of
/// p_target (along its widest axis).
const DEADBAND_SIGMAS: f64 = 2.0;

/// One group of rows (the robots, or their kinematic twins) re-centred
/// together.
#[derive(Debug, Clone)]
pub struct Recentring {
    target: [f64; 2],
    /// Policy clock (run s) from which the servo acts: the policy's horizon.
    from_s: f64,
    deadband_m: f64,
    max_offset_m: f64,
    period_s: f64,
    offset: [f64; 2],
}

impl Recentring {
    /// A servo for `n` robots of footprint area `footprint_m2` (with their
    /// separation margin) sent to N(`mean`, `covariance`), acting from the
    /// policy clock `from_s` on, once per control period `period_s`.
    pub fn new(
        mean: [f64; 2],
        covariance: [[f64; 2]; 2],
        n: usize,
        footprint_m2: f64,
        from_s: f64,
        period_s: f64,
    ) -> Self {
        let n = n.max(1) as f64;
        let (_, widest) = crate::geom::symmetric_eigenvalues(covariance);
        // A pack of n footprints at the density of a loose hexagonal
        // packing (0.9) has this radius.
        let packed_radius = (n * footprint_m2 / (0.9 * std::f64::consts::PI)).sqrt();
        Self {
            target: mean,
            from_s,
            deadband_m: DEADBAND_SIGMAS * (widest.max(0.0) / n).sqrt(),
            max_offset_m: packed_radius,
            period_s,
            offset: [0.0, 0.0],
        }
    }

    /// The offset the policy's positions are shifted by (m).
    pub fn offset(&self) -> [f64; 2] {
        self.offset
    }

    /// Update the offset from this tick's `states` (rows of x, y, θ) at the
    /// rows' policy `clocks`, then write into `seen` the states the policy
    /// is to see. The servo acts once every row's clock has reached the
    /// horizon: before, robots are still on their way and the centroid
    /// says where they came from.
    pub fn apply(&mut self, clocks: &[f64], states: &[f64], seen: &mut [f64]) {
        seen.copy_from_slice(states);
        let rows = clocks.len();
        if rows == 0 || clocks.iter().any(|&t| t < self.from_s - 1e-9) {
            return;
        }
        let mut centroid = [0.0, 0.0];
        for s in states.chunks_exact(3) {
            centroid[0] += s[0] / rows as f64;
            centroid[1] += s[1] / rows as f64;
        }
        let error = [centroid[0] - self.target[0], centroid[1] - self.target[1]];
        let norm = error[0].hypot(error[1]);
        if norm > self.deadband_m {
            let step = GAIN_PER_S * self.period_s * (1.0 - self.deadband_m / norm);
            self.offset[0] += step * error[0];
            self.offset[1] += step * error[1];
            let length = self.offset[0].hypot(self.offset[1]);
            if length > self.max_offset_m {
                let k = self.max_offset_m / length;
                self.offset = [self.offset[0] * k, self.offset[1] * k];
            }
        }
        for s in seen.chunks_exact_mut(3) {
            s[0] += self.offset[0];
            s[1] += self.offset[1];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn servo() -> Recentring {
        // 16 robots of 1 m² each sent to N(0, 0.2 I), from 10 s on, at 20 Hz.
        Recentring::new([0.0, 0.0], [[0.2, 0.0], [0.0, 0.2]], 16, 1.0, 10.0, 0.05)
    }

    #[test]
    fn nothing_moves_before_the_horizon_or_within_the_deadband() {
        let mut r = servo();
        // A pack 1.5 m east of the target, before the horizon.
        let states = [1.5, 0.0, 0.0, 1.5, 1.0, 0.0];
        let mut seen = [0.0; 6];
        r.apply(&[9.0, 10.0], &states, &mut seen);
        assert_eq!(seen, states);
        // The centroid of 16 draws of N(0, 0.2 I) has a standard deviation
        // of 0.112 m: 0.2 m off is within the deadband of 2 of them.
        let near = [0.2, 0.0, 0.0, 0.2, 0.0, 0.0];
        for _ in 0..100 {
            r.apply(&[10.0, 10.0], &near, &mut seen);
        }
        assert_eq!(r.offset(), [0.0, 0.0]);
        assert_eq!(seen, near);
    }

    #[test]
    fn a_pack_beside_the_target_is_shown_farther_out_until_the_bound() {
        let mut r = servo();
        let states = [1.5, 0.5, 0.3, 1.5, -0.5, -0.3];
        let mut seen = [0.0; 6];
        r.apply(&[10.0, 10.0], &states, &mut seen);
        // One tick: 0.1 /s × 0.05 s of the error beyond the deadband
        // (1.5 − 0.224 m), along the error.
        let deadband = 2.0 * (0.2f64 / 16.0).sqrt();
        let step = 0.1 * 0.05 * (1.5 - deadband);
        assert!((r.offset()[0] - step).abs() < 1e-12, "{:?}", r.offset());
        assert_eq!(r.offset()[1], 0.0);
        assert!((seen[0] - (1.5 + step)).abs() < 1e-12);
        assert_eq!((seen[2], seen[5]), (0.3, -0.3), "headings are not shifted");
        // Held there, the offset grows up to the packed radius of 16 m²
        // (2.38 m) and stays.
        for _ in 0..10_000 {
            r.apply(&[10.0, 10.0], &states, &mut seen);
        }
        let bound = (16.0 / (0.9 * std::f64::consts::PI)).sqrt();
        assert!((r.offset()[0] - bound).abs() < 1e-9, "{:?}", r.offset());
    }
}
