//! The forward (noising) process and the sampling of p_target / p_initial.
//!
//! Euler–Maruyama `X += V(X) dt + σ(t) √dt ξ` on the noised coordinates,
//! reflected at the box walls, wrapped on angle coordinates, and a move that
//! would end inside an obstacle is not taken (the sample stays put), which
//! keeps the uniform density on the free space stationary. Plain f64 with a
//! seeded ChaCha RNG: the same config and seed give the same samples.

use crate::config::train::{NoiseSchedule, TrainConfig};
use crate::geom::obstacles::ObstacleField;
use crate::geom::wrap_angle;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// Row-major `[M, d]` samples.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Samples {
    /// State dimension d.
    pub dim: usize,
    /// `M * d` values.
    pub data: Vec<f64>,
}

impl Samples {
    /// Number of samples M.
    pub fn len(&self) -> usize {
        self.data.len() / self.dim
    }
    /// Whether there are no samples.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }
    /// Sample `i`.
    pub fn row(&self, i: usize) -> &[f64] {
        &self.data[i * self.dim..(i + 1) * self.dim]
    }
    /// The data as f32 (for tensors).
    pub fn to_f32(&self) -> Vec<f32> {
        self.data.iter().map(|&v| v as f32).collect()
    }
    /// (x, y) of every sample (coordinates 0 and 1).
    pub fn xy(&self) -> Vec<[f64; 2]> {
        (0..self.len())
            .map(|i| [self.data[i * self.dim], self.data[i * self.dim + 1]])
            .collect()
    }
}

/// The geometry a sample must respect: the box, angle coordinates and obstacles.
pub struct Region<'a> {
    config: &'a TrainConfig,
    obstacles: ObstacleField,
}

impl<'a> Region<'a> {
    /// The region of a training config: where test states start and where
    /// every trajectory must stay.
    pub fn new(config: &'a TrainConfig) -> Self {
        Self {
            config,
            obstacles: ObstacleField::new(&config.obstacles),
        }
    }

    /// The region the forward process explores: the obstacles grown by
    /// `forward.obstacle_margin`, so the densities the policy learns to track
    /// have no mass within that margin of an obstacle.
    pub fn forward(config: &'a TrainConfig) -> Self {
        match ObstacleField::grown(&config.obstacles, config.forward.obstacle_margin) {
            Some(obstacles) => Self { config, obstacles },
            None => Self::new(config),
        }
    }

    /// Whether a state lies in the free space (inside the box, outside obstacles).
    pub fn admits(&self, x: &[f64]) -> bool {
        let dom = &self.config.domain;
        let in_box = (0..x.len())
            .all(|i| dom.angle_dims.contains(&i) || (x[i] >= dom.low[i] && x[i] <= dom.high[i]));
        in_box && (x.len() < 2 || !self.obstacles.blocked(x[0], x[1]))
    }

    /// Reflect coordinate `i` into the box (or wrap it, for an angle).
    fn confine(&self, i: usize, v: f64) -> f64 {
        let dom = &self.config.domain;
        if dom.angle_dims.contains(&i) {
            return wrap_angle(v);
        }
        let (lo, hi) = (dom.low[i], dom.high[i]);
        let width = hi - lo;
        // Fold onto [lo, lo + 2 width) then mirror the upper half.
        let r = (v - lo).rem_euclid(2.0 * width);
        lo + if r > width { 2.0 * width - r } else { r }
    }

    /// Draw one state by rejection from `draw` (up to a bounded number of tries).
    fn draw_admitted(&self, mut draw: impl FnMut() -> Vec<f64>) -> Vec<f64> {
        let mut last = draw();
        for _ in 0..10_000 {
            if self.admits(&last) {
                return last;
            }
            last = draw();
        }
        last
    }
}

/// M samples of p_target (Gaussian on the noised coordinates, uniform on
/// `target.uniform_dims`), redrawn until they lie in the free space.
pub fn sample_target(config: &TrainConfig, rng: &mut ChaCha8Rng, m: usize) -> Samples {
    let region = Region::forward(config);
    let d = config.state_dim();
    let t = &config.target;
    let rho = t.correlation_xy;
    let mut data = Vec::with_capacity(m * d);
    for _ in 0..m {
        let x = region.draw_admitted(|| {
            let mut z0 = 0.0;
            (0..d)
                .map(|i| {
                    if t.uniform_dims.contains(&i) {
                        rng.random_range(config.domain.low[i]..config.domain.high[i])
                    } else {
                        let mut z: f64 = StandardNormal.sample(rng);
                        // Coordinate 1 from coordinate 0's draw: the
                        // Cholesky factor of the 2x2 correlation.
                        match i {
                            0 => z0 = z,
                            1 if rho != 0.0 => z = rho * z0 + (1.0 - rho * rho).sqrt() * z,
                            _ => {}
                        }
                        t.mean[i] + t.std[i] * z
                    }
                })
                .collect()
        });
        data.extend(x);
    }
    Samples { dim: d, data }
}

/// M test states from p_initial: uniform on the free space when V = 0, else
/// the drift's stationary Gaussian N(c, σ²/(2k)) (truncated to the region).
pub fn sample_initial(config: &TrainConfig, rng: &mut ChaCha8Rng, m: usize) -> Samples {
    let region = Region::new(config);
    let d = config.state_dim();
    let dom = &config.domain;
    let f = &config.forward;
    let mut data = Vec::with_capacity(m * d);
    for _ in 0..m {
        let x = region.draw_admitted(|| {
            (0..d)
                .map(|i| {
                    let uniform = f.drift_k == 0.0 || config.target.uniform_dims.contains(&i);
                    if uniform {
                        rng.random_range(dom.low[i]..dom.high[i])
                    } else {
                        let s = f.sigma / (2.0 * f.drift_k).sqrt();
                        let z: f64 = StandardNormal.sample(rng);
                        config.drift_center()[i] + s * z
                    }
                })
                .collect()
        });
        data.extend(x);
    }
    Samples { dim: d, data }
}

/// The noise scale σ(t) at forward time `t_s`: 0 during `forward.hold_s`,
/// then the schedule from its start.
pub fn noise_scale(config: &TrainConfig, t_s: f64) -> f64 {
    let f = &config.forward;
    if t_s < f.hold_s {
        return 0.0;
    }
    let t_s = t_s - f.hold_s;
    let sigma = match f.schedule {
        NoiseSchedule::Constant => f.sigma,
        NoiseSchedule::Geometric if f.std_rate > 0.0 => {
            // s(t) = s0 e^{αt/2} until it grows by c per second, at s_c.
            let (s0, c) = (f.sigma / f.alpha.sqrt(), f.std_rate);
            let s_c = 2.0 * c / f.alpha;
            let t_c = 2.0 / f.alpha * (s_c / s0).ln();
            if s_c <= s0 || t_s >= t_c {
                let s = s_c.max(s0) + c * (t_s - t_c.max(0.0));
                (2.0 * c * s).sqrt()
            } else {
                f.sigma * (0.5 * f.alpha * t_s).exp()
            }
        }
        NoiseSchedule::Geometric => f.sigma * (0.5 * f.alpha * t_s).exp(),
    };
    sigma.max(f.sigma_min)
}

/// Run the forward process from `start` for K = T/dt steps and return the
/// samples after each step index listed in `keep` (0 = `start` itself).
pub fn run_forward(
    config: &TrainConfig,
    rng: &mut ChaCha8Rng,
    start: &Samples,
    keep: &[usize],
) -> Vec<Samples> {
    let region = Region::forward(config);
    let dims = config.noise_dims();
    let dt = config.forward.dt_s;
    let k_drift = config.forward.drift_k;
    let center = config.drift_center();
    let d = start.dim;
    let mut x = start.clone();
    let mut out: Vec<Option<Samples>> = vec![None; keep.len()];
    let mut store = |step: usize, x: &Samples| {
        for (slot, &k) in out.iter_mut().zip(keep) {
            if k == step {
                *slot = Some(x.clone());
            }
        }
    };
    store(0, &x);
    let mut proposal = vec![0.0; d];
    for step in 1..=config.steps() {
        let t_s = (step - 1) as f64 * dt;
        if t_s < config.forward.hold_s {
            store(step, &x);
            continue;
        }
        let sigma = noise_scale(config, t_s);
        let amp = sigma * dt.sqrt();
        for s in 0..x.len() {
            let row = &mut x.data[s * d..(s + 1) * d];
            proposal.copy_from_slice(row);
            for &i in &dims {
                let z: f64 = StandardNormal.sample(rng);
                let drift = -k_drift * (row[i] - center[i]);
                proposal[i] = region.confine(i, row[i] + drift * dt + amp * z);
            }
            if region.admits(&proposal) {
                row.copy_from_slice(&proposal);
            }
        }
        store(step, &x);
    }
    out.into_iter()
        .map(|s| s.expect("every kept step is within 0..=K"))
        .collect()
}
