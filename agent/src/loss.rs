//! Every loss of CSR, one function per equation of the paper (sections IV-A to IV-C), then the
//! baselines' own: LESSON's slowness objective, HRAC's adjacency loss and penalty, and the flat
//! SAC's squashed-Gaussian log-likelihood and temperature loss (last).
//!
//! The learner and [`crate::representation::Representation`] call these and never re-derive
//! them. Conventions shared by all functions:
//! - a "squared norm" `||x||_2^2` is summed over the feature axis, then averaged over the
//!   batch (the expectation `E_{s ~ B}` of the paper is a minibatch mean);
//! - a loss is returned as a one-element tensor, ready for `backward()`;
//! - stop-gradients are applied here, where the equation puts them, so a caller cannot forget
//!   them.

use burn::tensor::Tensor;

use csr_config::{CriticLoss, DynamicsGradient};

use crate::representation::{Latent, LatentDynamics};

/// `log(2 pi) / 2`, the constant of the Gaussian negative log-likelihood.
const HALF_LN_2PI: f32 = 0.918_938_5;

/// Squared L2 norm of each row: `||x_b||_2^2`.
///
/// # Shapes
/// - `x`: `[batch, dim]`
/// - output: `[batch]`
fn row_squared_norm(x: Tensor<2>) -> Tensor<1> {
    x.square().sum_dim(1).squeeze_dim(1)
}

/// Numerically stable `log(sum_k exp(x_k))` along the last axis.
///
/// # Shapes
/// - `x`: `[batch, k]`
/// - output: `[batch]`
fn log_sum_exp(x: Tensor<2>) -> Tensor<1> {
    // The shift is a constant: its gradient contributions cancel exactly.
    let max = x.clone().max_dim(1).detach();
    let shifted = (x - max.clone()).exp().sum_dim(1).log();
    (shifted + max).squeeze_dim(1)
}

/// A TD3 critic's regression loss on its TD errors `q - y`, averaged over the batch: the
/// squared error (TD3) or Huber's with delta 1 (`td3.high_critic_loss`).
///
/// # Shapes
/// - `q`, `y`: `[batch, 1]`
/// - output: `[1]`
pub fn critic_regression(q: Tensor<2>, y: Tensor<2>, loss: CriticLoss) -> Tensor<1> {
    let error = q - y;
    match loss {
        CriticLoss::Mse => error.square().mean(),
        CriticLoss::Huber => {
            // 0.5 min(|d|, 1)^2 + (|d| - min(|d|, 1)): d^2 / 2 inside, |d| - 1/2 beyond.
            let size = error.abs();
            let inside = size.clone().clamp_max(1.0);
            (inside.clone().square() * 0.5 + (size - inside)).mean()
        }
    }
}

/// Reconstruction loss `L_rec`, eq. (4) (section IV-A):
/// `E[ ||s_t - d(phi_c(s_t), phi_nc(s_t))||^2 + ||s_{t+1} - d(phi_c(s_{t+1}), phi_nc(s_{t+1}))||^2 ]`.
///
/// Gradients flow into the decoder and both encoders.
///
/// # Shapes
/// - `state`, `reconstructed`, `next_state`, `next_reconstructed`: `[batch, obs_dim]`
/// - output: `[1]`
pub fn reconstruction_loss(
    state: Tensor<2>,
    reconstructed: Tensor<2>,
    next_state: Tensor<2>,
    next_reconstructed: Tensor<2>,
) -> Tensor<1> {
    // (4): both squared errors, summed over observation dims, averaged over the batch
    (row_squared_norm(state - reconstructed) + row_squared_norm(next_state - next_reconstructed))
        .mean()
}

/// Negative log-likelihood of `target` under the diagonal Gaussian `N(mu, exp(log_sigma)^2)`,
/// summed over dimensions and averaged over the batch: the `-log p(.)` terms of eq. (5).
///
/// # Shapes
/// - `mu`, `log_sigma`, `target`: `[batch, dim]`
/// - output: `[1]`
pub fn gaussian_nll(mu: Tensor<2>, log_sigma: Tensor<2>, target: Tensor<2>) -> Tensor<1> {
    let [_, dim] = mu.dims();
    // -log N(x; mu, sigma) = (x - mu)^2 / (2 sigma^2) + log sigma + log(2 pi) / 2
    let inv_var = log_sigma.clone().mul_scalar(-2.0).exp();
    let nll = (target - mu).square().mul(inv_var).mul_scalar(0.5) + log_sigma;
    nll.sum_dim(1)
        .squeeze_dim::<1>(1)
        .mean()
        .add_scalar(HALF_LN_2PI * dim as f32)
}

/// Causal dynamics loss `L_dyn`, eq. (5) (section IV-A; appendix A.3):
/// `E[ -log p_c(sg(z_{c,t+1}) | sg(z_{c,t}), sg(z_{nc,t}), a_t) - log p_nc(sg(z_{nc,t+1}) | sg(z_{nc,t}), a_t) ]`.
///
/// With [`DynamicsGradient::Detached`] every latent input and target is behind a stop-gradient
/// exactly as eq. (5) writes it, so this term trains the dynamics model only; it never moves
/// the encoders. With [`DynamicsGradient::ThroughInputs`] the inputs `z_{c,t}, z_{nc,t}` carry
/// gradients into the encoders (the targets stay detached), so the causal mask of eq. (3)
/// shapes phi_c: a z_c that the masked model cannot predict costs. The two log-terms of
/// the factorisation (3) are the causal and the non-causal dimensions of one diagonal Gaussian:
/// the mask inside [`LatentDynamics`] makes the non-causal means and scales independent of
/// `z_c`, so their sum is the sum over all latent dimensions.
///
/// # Shapes
/// - `latent.z_c`, `next_latent.z_c`: `[batch, causal_dim]`
/// - `latent.z_nc`, `next_latent.z_nc`: `[batch, non_causal_dim]`
/// - `action`: `[batch, action_dim]`
/// - output: `[1]`
pub fn dynamics_loss(
    dynamics: &LatentDynamics,
    latent: &Latent,
    action: Tensor<2>,
    next_latent: &Latent,
    gradient: DynamicsGradient,
) -> Tensor<1> {
    // (5): sg(z_{c,t}), sg(z_{nc,t}) as inputs (or z_{c,t}, z_{nc,t} through the inputs)
    let (z_c, z_nc) = (latent.z_c.clone(), latent.z_nc.clone());
    let prediction = match gradient {
        DynamicsGradient::Detached => dynamics.forward(z_c.detach(), z_nc.detach(), action),
        DynamicsGradient::ThroughInputs => dynamics.forward(z_c, z_nc, action),
    };
    // (5): sg(z_{c,t+1}), sg(z_{nc,t+1}) as targets
    let target = Tensor::cat(
        vec![
            next_latent.z_c.clone().detach(),
            next_latent.z_nc.clone().detach(),
        ],
        1,
    );
    gaussian_nll(prediction.mu, prediction.log_sigma, target)
}

/// Causal representation loss `L_cau`, eq. (6) (section IV-A): `dyn_coef * L_dyn + c * L_rec`.
///
/// `dyn_coef` is Table II's "coefficient of L_dyn" (1); eq. (6) writes it as 1.
///
/// # Shapes
/// - `dynamics`, `reconstruction`: `[1]`
/// - output: `[1]`
pub fn causal_loss(
    dynamics: Tensor<1>,
    reconstruction: Tensor<1>,
    dyn_coef: f32,
    rec_coef: f32,
) -> Tensor<1> {
    // (6)
    dynamics.mul_scalar(dyn_coef) + reconstruction.mul_scalar(rec_coef)
}

/// Similarity of eq. (8): `sim(s_1, s_2) = -||phi_c(s_1) - phi_c(s_2)||_2^2`, of each anchor
/// with each of its own candidates.
///
/// # Shapes
/// - `anchor`: `[batch, causal_dim]`
/// - `candidates`: `[batch, k, causal_dim]`
/// - output: `[batch, k]`
pub fn similarity(anchor: Tensor<2>, candidates: Tensor<3>) -> Tensor<2> {
    // (8)
    (candidates - anchor.unsqueeze_dim::<3>(1))
        .square()
        .sum_dim(2)
        .squeeze_dim::<2>(2)
        .neg()
}

/// Per-anchor InfoNCE loss of eq. (7) (section IV-B.1), before the expectation:
/// `-log[ sum_p e^{sim(s, s_p)/tau} / (sum_p e^{sim(s, s_p)/tau} + sum_n e^{(sim(s, s_n) + eps)/tau}) ]`
/// with the similarity of eq. (8).
///
/// Used to rank states for the priority set of eq. (9) and, averaged, as `L_nce`.
///
/// # Shapes
/// - `anchor`: `[batch, causal_dim]` (`phi_c(s)`)
/// - `positives`: `[batch, num_positives, causal_dim]` (`phi_c(S_p)`, adjacent states)
/// - `negatives`: `[batch, num_negatives, causal_dim]` (`phi_c(S_n)`, non-adjacent states)
/// - output: `[batch]`
pub fn nce_loss_per_anchor(
    anchor: Tensor<2>,
    positives: Tensor<3>,
    negatives: Tensor<3>,
    temperature: f32,
    offset: f32,
) -> Tensor<1> {
    // (8) for both sets; (7): offset epsilon on the negatives only, temperature tau on both
    let positive_logits = similarity(anchor.clone(), positives).div_scalar(temperature);
    let negative_logits = similarity(anchor, negatives)
        .add_scalar(offset)
        .div_scalar(temperature);
    // (7): -log(numerator / denominator) = log-sum-exp(all) - log-sum-exp(positives)
    let all_logits = Tensor::cat(vec![positive_logits.clone(), negative_logits], 1);
    log_sum_exp(all_logits) - log_sum_exp(positive_logits)
}

/// Contrastive loss `L_nce`, eq. (7)-(8) (section IV-B.1): the batch mean of
/// [`nce_loss_per_anchor`].
///
/// # Shapes
/// - `anchor`: `[batch, causal_dim]`
/// - `positives`: `[batch, num_positives, causal_dim]`
/// - `negatives`: `[batch, num_negatives, causal_dim]`
/// - output: `[1]`
pub fn nce_loss(
    anchor: Tensor<2>,
    positives: Tensor<3>,
    negatives: Tensor<3>,
    temperature: f32,
    offset: f32,
) -> Tensor<1> {
    // (7): expectation over anchors
    nce_loss_per_anchor(anchor, positives, negatives, temperature, offset).mean()
}

/// Stability loss `L_stb`, eq. (9) (section IV-B.2):
/// `E_{s in S_prio u S_start} ||phi_c(s) - phi_{c,old}(s)||_2^2`.
///
/// `old` is the frozen copy of `phi_c` from the start of the update round; it is detached
/// here, so only the current `phi_c` moves.
///
/// # Shapes
/// - `current`, `old`: `[batch, causal_dim]`
/// - output: `[1]`
pub fn stability_loss(current: Tensor<2>, old: Tensor<2>) -> Tensor<1> {
    // (9)
    row_squared_norm(current - old.detach()).mean()
}

/// Overall representation loss `L_repr`, eq. (10) (section IV-B):
/// `L_cau + alpha * L_nce + beta * L_stb`.
///
/// # Shapes
/// - `causal`, `nce`, `stability`: `[1]`
/// - output: `[1]`
pub fn representation_loss(
    causal: Tensor<1>,
    nce: Tensor<1>,
    stability: Tensor<1>,
    nce_coef: f32,
    stb_coef: f32,
) -> Tensor<1> {
    // (10)
    causal + nce.mul_scalar(nce_coef) + stability.mul_scalar(stb_coef)
}

/// RND prediction error of each state, the inner term of eq. (11) and (12):
/// `||psi_pre[phi_c(s)] - psi_tar[phi_c(s)]||_2^2`. The target is detached.
///
/// # Shapes
/// - `predicted`, `target`: `[batch, rnd_output_dim]`
/// - output: `[batch]`
pub fn rnd_error(predicted: Tensor<2>, target: Tensor<2>) -> Tensor<1> {
    // (11), (12)
    row_squared_norm(predicted - target.detach())
}

/// Intrinsic reward `r_int`, eq. (11) (section IV-C.1):
/// `min(r_max, ||psi_pre[phi_c(s)] - psi_tar[phi_c(s)]||_2^2)`.
///
/// # Shapes
/// - `predicted`, `target`: `[batch, rnd_output_dim]`
/// - output: `[batch]`
pub fn intrinsic_reward(predicted: Tensor<2>, target: Tensor<2>, r_max: f32) -> Tensor<1> {
    // (11)
    rnd_error(predicted, target).clamp_max(r_max)
}

/// RND predictor loss `L_rnd`, eq. (12) (section IV-C.1): the batch mean of [`rnd_error`].
///
/// # Shapes
/// - `predicted`, `target`: `[batch, rnd_output_dim]`
/// - output: `[1]`
pub fn rnd_loss(predicted: Tensor<2>, target: Tensor<2>) -> Tensor<1> {
    // (12)
    rnd_error(predicted, target).mean()
}

/// LESSON's slowness objective (Li et al., ICLR 2021; `method = "lesson"`, not CSR's), with
/// its code's per-dimension means and unit margin `m`:
/// `E[ mean_d (phi(s_t) - phi(s_{t+1}))^2 + max(0, m - mean_d (phi(s_t) - phi(s_{t+H}))^2) ]`.
/// Consecutive states pull together, states `H` steps apart push apart until the margin.
///
/// # Shapes
/// - `z`, `z_next`, `z_far`: `[batch, causal_dim]`
/// - output: `[1]`
pub fn slowness_loss(z: Tensor<2>, z_next: Tensor<2>, z_far: Tensor<2>, margin: f32) -> Tensor<1> {
    slowness_loss_per_sample(z, z_next, z_far, margin).mean()
}

/// [`slowness_loss`] of each triple, before the expectation: what HESS ranks states by for its
/// stability term (`method = "hess"`).
///
/// # Shapes
/// - `z`, `z_next`, `z_far`: `[batch, causal_dim]`
/// - output: `[batch]`
pub fn slowness_loss_per_sample(
    z: Tensor<2>,
    z_next: Tensor<2>,
    z_far: Tensor<2>,
    margin: f32,
) -> Tensor<1> {
    let dim = z.dims()[1] as f32;
    let slow = row_squared_norm(z.clone() - z_next).div_scalar(dim);
    let far = row_squared_norm(z - z_far).div_scalar(dim);
    slow + far.neg().add_scalar(margin).clamp_min(0.0)
}

/// A small constant under the square root of a distance: `||x||_2` has no gradient at 0
/// (identical cells, a zero subgoal), and `sqrt(||x||^2 + eps)` has 0 there.
const DISTANCE_EPS: f32 = 1e-8;

/// `||x_b - y_b||_2` of each row, with [`DISTANCE_EPS`] under the root.
///
/// # Shapes
/// - `x`, `y`: `[batch, dim]`
/// - output: `[batch]`
fn row_distance(x: Tensor<2>, y: Tensor<2>) -> Tensor<1> {
    row_squared_norm(x - y).add_scalar(DISTANCE_EPS).sqrt()
}

/// HRAC's adjacency loss (Zhang et al., NeurIPS 2020, eq. 5; `method = "hrac"`), with
/// `d = ||psi(x) - psi(y)||_2`:
/// `E[ l max(0, d - m_pos) + (1 - l) max(0, m_neg - d) ]`.
/// Adjacent pairs (`l = 1`) are pulled within `m_pos`, the others pushed beyond `m_neg`.
///
/// # Shapes
/// - `psi_x`, `psi_y`: `[batch, embedding_dim]`
/// - `adjacent`: `[batch]`, 1 for adjacent pairs, 0 for the others
/// - output: `[1]`
pub fn adjacency_loss(
    psi_x: Tensor<2>,
    psi_y: Tensor<2>,
    adjacent: Tensor<1>,
    margin_pos: f32,
    margin_neg: f32,
) -> Tensor<1> {
    let d = row_distance(psi_x, psi_y);
    let pull = d.clone().sub_scalar(margin_pos).clamp_min(0.0);
    let push = d.neg().add_scalar(margin_neg).clamp_min(0.0);
    let apart = adjacent.clone().neg().add_scalar(1.0);
    (adjacent * pull + apart * push).mean()
}

/// HRAC's adjacency penalty on the high level's subgoals (its eq. 7's constraint as a loss
/// term): `E[ max(0, ||psi(z) - psi(z + sg)||_2 - m) ]`, `z` the state's subgoal-space
/// coordinates and `sg` the relative subgoal, `m` the middle of the two margins. Added to
/// the high-level actor's loss with weight `adjacency.loss_coef`; its gradient reaches the
/// actor through `psi_target`, the embedding of `z + sg`.
///
/// # Shapes
/// - `psi_state`, `psi_target`: `[batch, embedding_dim]`
/// - output: `[1]`
pub fn adjacency_penalty(psi_state: Tensor<2>, psi_target: Tensor<2>, margin: f32) -> Tensor<1> {
    row_distance(psi_state, psi_target)
        .sub_scalar(margin)
        .clamp_min(0.0)
        .mean()
}

/// `log pi(a|s)` of SAC's squashed Gaussian policy (SAC, Haarnoja et al. 2018, appendix C,
/// eq. 21): `a = tanh(u)`, `u = mu + sigma eps`, so
/// `log pi(a|s) = sum_i [log N(u_i; mu_i, sigma_i) - log(1 - a_i^2)]`, with
/// `log N(u; mu, sigma) = -eps^2/2 - log sigma - log(2 pi)/2`. The `1e-6` inside the last log
/// keeps it finite where tanh saturates (cleanrl's constant).
///
/// # Shapes
/// - `eps`, `log_std`, `action`: `[batch, action_dim]` (`action = tanh(mu + exp(log_std) eps)`)
/// - output: `[batch, 1]`
pub fn squashed_gaussian_log_prob(
    eps: Tensor<2>,
    log_std: Tensor<2>,
    action: Tensor<2>,
) -> Tensor<2> {
    let gaussian = eps.square() * -0.5 - log_std - HALF_LN_2PI;
    let squash = (action.square() * -1.0 + (1.0 + 1e-6)).log();
    (gaussian - squash).sum_dim(1)
}

/// SAC's temperature loss (SAC v2, eq. 18), on `log alpha` as cleanrl writes it:
/// `J(alpha) = E[-alpha (log pi(a|s) + H_target)]`, with `log pi` a constant here. Its gradient
/// lowers alpha while the policy's entropy `-E[log pi]` is above the target and raises it below.
///
/// # Shapes
/// - `log_alpha`: `[1]`, `log_prob`: `[batch, 1]`
/// - output: `[1]`
pub fn temperature_loss(
    log_alpha: Tensor<1>,
    log_prob: Tensor<2>,
    target_entropy: f32,
) -> Tensor<1> {
    let gap = (log_prob.detach() + target_entropy).mean();
    -(log_alpha.exp() * gap)
}
