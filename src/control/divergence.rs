//! Divergences between two sample sets, as differentiable burn scalars.
//!
//! The kernel (blob) KL estimate of the paper's section 5.1 with a Gaussian
//! kernel of bandwidth δ:
//! `KL(Q|R) ≈ (1/M) Σ_i log( Σ_j K_δ(x_i − x_j) / Σ_j K_δ(x_i − y_j) )`,
//! computed with log-sum-exp so it stays finite when the sets are far apart.
//! The kernel's normalising constant cancels in the ratio when |Q| = |R|;
//! for unequal sizes the 1/M factors are kept so the estimate stays unbiased.

use burn::tensor::Tensor;

/// Pairwise squared distances `[Mq, Mr]`.
fn squared_distances(q: Tensor<2>, r: Tensor<2>) -> Tensor<2> {
    let q2 = (q.clone() * q.clone()).sum_dim(1);
    let r2 = (r.clone() * r.clone()).sum_dim(1).transpose();
    let cross = q.matmul(r.transpose());
    (q2 + r2 - cross.mul_scalar(2.0)).clamp_min(0.0)
}

/// Row-wise log Σ_j exp(a_ij), `[M, 1]`.
fn log_sum_exp_rows(a: Tensor<2>) -> Tensor<2> {
    let max = a.clone().max_dim(1).detach();
    (a - max.clone()).exp().sum_dim(1).log() + max
}

/// The kernel KL estimate KL(Q | R) for `q: [Mq, d]`, `r: [Mr, d]`; a 1-element tensor.
///
/// `self_weight` weighs each sample's own term K(0) = 1 in the self sum (1:
/// the estimate as written above; see `cost.self_weight`).
pub fn kernel_kl(q: Tensor<2>, r: Tensor<2>, bandwidth: f64, self_weight: f64) -> Tensor<1> {
    let [mq, _] = q.dims();
    let [mr, _] = r.dims();
    let scale = -0.5 / (bandwidth * bandwidth);
    let mut self_kernel = squared_distances(q.clone(), q.clone()).mul_scalar(scale);
    if self_weight != 1.0 {
        // The diagonal is ln K(0) = 0: add ln w there.
        let eye = Tensor::<2>::eye(mq, &q.device());
        self_kernel = self_kernel + eye.mul_scalar(self_weight.ln());
    }
    let self_term = log_sum_exp_rows(self_kernel);
    let cross_term = log_sum_exp_rows(squared_distances(q, r).mul_scalar(scale));
    let size_correction = (mr as f64 / mq as f64).ln();
    (self_term - cross_term).mean().add_scalar(size_correction)
}

/// Moment matching: Σ_d (mean_q − mean_r)² + (std_q − std_r)²; a 1-element tensor.
pub fn moment_distance(q: Tensor<2>, r: Tensor<2>) -> Tensor<1> {
    let (vq, mq) = q.var_mean(0);
    let (vr, mr) = r.var_mean(0);
    let dm = mq - mr;
    let ds = vq.add_scalar(1e-12).sqrt() - vr.add_scalar(1e-12).sqrt();
    (dm.clone() * dm + ds.clone() * ds).sum().reshape([1])
}
