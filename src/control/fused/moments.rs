//! The moment cost (`cost.kind = "moments"`) at every instance and its
//! gradient, as [`crate::control::divergence::moment_distance`] computes
//! it on the burn path: Σ_d (mean_q − mean_r)² + (std_q − std_r)², the
//! standard deviations with Bessel's correction (burn's `var_mean`).

use super::*;

/// Per instance: the distance and its gradient with respect to the reverse
/// states' cost coordinates, `[dc][m8]`, weighted as the KL's in
/// [`Kl::run`] (instance weight, `cost.log_divergence`).
pub(super) fn moments(
    problem: &Problem,
    chunks: &[Chunk],
    s: &Setup,
    m: usize,
    m8: usize,
) -> (Vec<f64>, Vec<Vec<f32>>) {
    let dc = s.cost_dims.len();
    let mut values = Vec::with_capacity(s.instance_steps.len());
    let mut grads = Vec::with_capacity(s.instance_steps.len());
    for (k, &step) in s.instance_steps.iter().enumerate() {
        let forward = &problem.forward_at_instances[k];
        let mut value = 0.0;
        // Per cost coordinate: ∂D/∂q_i = a + b (q_i − mean_q).
        let mut slopes = Vec::with_capacity(dc);
        for &dim in &s.cost_dims {
            let q: Vec<f64> = chunks
                .iter()
                .flat_map(|c| {
                    let row = &c.xs[(step * s.d + dim) * c.cw..];
                    row[..c.n].iter().map(|&v| v as f64)
                })
                .collect();
            let r: Vec<f64> = (0..forward.len())
                .map(|j| forward.data[j * forward.dim + dim])
                .collect();
            let (mq, sq) = mean_std(&q);
            let (mr, sr) = mean_std(&r);
            value += (mq - mr).powi(2) + (sq - sr).powi(2);
            let a = 2.0 * (mq - mr) / m as f64;
            let b = 2.0 * (sq - sr) / ((m as f64 - 1.0) * sq);
            slopes.push((mq, a, b));
        }
        let chain = if problem.config.cost.log_divergence {
            log_divergence_slope(value)
        } else {
            1.0
        } * problem.weights[k];
        let mut g = vec![0.0f32; dc * m8];
        for (dd, &(mq, a, b)) in slopes.iter().enumerate() {
            let dim = s.cost_dims[dd];
            for c in chunks {
                let row = &c.xs[(step * s.d + dim) * c.cw..];
                for lane in 0..c.n {
                    let gi = a + b * (row[lane] as f64 - mq);
                    g[dd * m8 + c.offset + lane] = (chain * gi) as f32;
                }
            }
        }
        values.push(value);
        grads.push(g);
    }
    (values, grads)
}

/// Mean and standard deviation (Bessel's correction, +1e-12 under the root
/// as the burn path).
fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, (var + 1e-12).sqrt())
}
