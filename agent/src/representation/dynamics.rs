//! The latent dynamics model `p(z' | z, a)` (section IV-A, eq. 3; appendix A.3).
//!
//! Tokens are the scalars of the model's input: each latent dimension (`z_c` first, then
//! `z_nc`) and each action dimension. Each token is embedded by its own MLP
//! `1 -> token_hidden -> heads * head_dim` (32 hidden, 4 x 32 = 128 wide), the tokens pass one
//! multi-head self-attention block (4 heads of 32, with a residual connection: the token's own
//! embedding plus what it attends to), and each latent token is read out by its own two
//! single-layer heads into the next-step `mu` and `log sigma` of its dimension. Action tokens
//! are read by nobody after attention (the appendix: "others are discarded").
//!
//! The factorisation of eq. (3) is the attention mask: a `z_c'` token attends to every token
//! (`Pa(Z'_c) = {Z_c, Z_nc, A}`), a `z_nc'` token only to `z_nc` and action tokens
//! (`Pa(Z'_nc) = {Z_nc, A}`). As a token's read-out depends only on its own embedding and what
//! it attends to, the predicted `z_nc'` is then exactly independent of `z_c`. The appendix
//! describes a causal and a non-causal network, each one such block; one block with this mask
//! computes the same two conditionals with shared weights, at half the cost. With
//! `representation.causal = false` there is no mask.
//!
//! The per-token MLPs and heads are [`TokenLinear`] layers: one weight matrix per token,
//! evaluated for all tokens at once by a batched matmul (the crate's [`crate::nn::Mlp`] shares
//! one matrix across its whole input, which is the wrong structure here).

use burn::module::{Initializer, Module, Param};
use burn::nn::Linear;
use burn::nn::attention::{MultiHeadAttention, MultiHeadAttentionConfig};
use burn::tensor::activation::{relu, softmax};
use burn::tensor::{Bool, Device, Tensor, TensorData};
use csr_config::RepresentationConfig;

/// Bounds of the predicted `log sigma`, so the Gaussian NLL of eq. (5) stays finite.
const LOG_SIGMA_MIN: f32 = -5.0;
const LOG_SIGMA_MAX: f32 = 2.0;

/// Score given to masked attention pairs; `exp` of it is exactly 0 in `f32`.
const MASKED_SCORE: f64 = -1.0e9;

/// `tokens` independent linear layers `input -> output`, one per token, applied together.
#[derive(Module, Debug)]
pub struct TokenLinear {
    /// `[tokens, input, output]`, Kaiming-uniform like [`burn::nn::Linear`].
    weight: Param<Tensor<3>>,
    /// `[tokens, 1, output]`.
    bias: Param<Tensor<3>>,
}

impl TokenLinear {
    /// `tokens` fresh layers of `input -> output`.
    pub fn new(tokens: usize, input: usize, output: usize, device: &Device) -> Self {
        let init = Initializer::KaimingUniform {
            gain: 1.0 / 3.0f64.sqrt(),
            fan_out_only: false,
        };
        Self {
            weight: init.init_with([tokens, input, output], Some(input), Some(output), device),
            bias: init.init_with([tokens, 1, output], Some(input), Some(output), device),
        }
    }

    /// Token `t`'s layer applied to token `t`'s features.
    ///
    /// # Shapes
    /// - `x`: `[tokens, batch, input]`
    /// - output: `[tokens, batch, output]`
    pub fn forward(&self, x: Tensor<3>) -> Tensor<3> {
        x.matmul(self.weight.val()) + self.bias.val()
    }
}

/// The next-step Gaussian predicted for every latent dimension.
#[derive(Debug, Clone)]
pub struct DynamicsPrediction {
    /// Means, `[batch, causal_dim + non_causal_dim]` (`z_c'` dims first).
    pub mu: Tensor<2>,
    /// Log standard deviations, same shape, clamped to `[-5, 2]`.
    pub log_sigma: Tensor<2>,
}

/// The latent dynamics model: per-token embedding, one masked self-attention block, per-token
/// Gaussian heads (see the module docs).
#[derive(Module, Debug)]
pub struct LatentDynamics {
    embed_hidden: TokenLinear,
    embed_out: TokenLinear,
    attention: MultiHeadAttention,
    mu_head: TokenLinear,
    log_sigma_head: TokenLinear,
    causal_dim: usize,
    non_causal_dim: usize,
    action_dim: usize,
    /// Whether the eq. (3) mask is applied (`representation.causal`).
    masked: bool,
}

impl LatentDynamics {
    /// A fresh model for the latent sizes of `config` and actions of `action_dim`.
    pub fn new(config: &RepresentationConfig, action_dim: usize, device: &Device) -> Self {
        let latent = config.causal_dim + config.non_causal_dim;
        let tokens = latent + action_dim;
        let width = config.dynamics_heads * config.dynamics_head_dim;
        Self {
            embed_hidden: TokenLinear::new(tokens, 1, config.token_hidden, device),
            embed_out: TokenLinear::new(tokens, config.token_hidden, width, device),
            attention: MultiHeadAttentionConfig::new(width, config.dynamics_heads)
                .with_dropout(0.0)
                .with_min_float(MASKED_SCORE)
                .init(device),
            mu_head: TokenLinear::new(latent, width, 1, device),
            log_sigma_head: TokenLinear::new(latent, width, 1, device),
            causal_dim: config.causal_dim,
            non_causal_dim: config.non_causal_dim,
            action_dim,
            masked: config.causal,
        }
    }

    /// Number of tokens: latent dims plus action dims.
    pub fn tokens(&self) -> usize {
        self.causal_dim + self.non_causal_dim + self.action_dim
    }

    /// The attention mask of eq. (3), `true` where a query token may NOT attend to a key
    /// token: rows of `z_nc'` tokens, columns of `z_c` tokens. `None` without `causal`.
    ///
    /// # Shapes
    /// - output: `[tokens, tokens]`
    pub fn mask(&self, device: &Device) -> Option<Tensor<2, Bool>> {
        if !self.masked {
            return None;
        }
        let (c, nc, t) = (self.causal_dim, self.non_causal_dim, self.tokens());
        let blocked: Vec<bool> = (0..t * t)
            .map(|i| {
                let (query, key) = (i / t, i % t);
                (c..c + nc).contains(&query) && key < c
            })
            .collect();
        Some(Tensor::from_data(TensorData::new(blocked, [t, t]), device))
    }

    /// The next-step Gaussian of every latent dimension.
    ///
    /// The same function as embedding every token, running burn's `MultiHeadAttention` on
    /// them with the mask and reading the latent tokens out (the test keeps that form as the
    /// reference), in fewer multiplications: a token's embedding enters the attention only
    /// through linear maps, so each token's embedding matrix is multiplied into the query,
    /// key and value projections once per call (`[hidden, width]` per token instead of
    /// `[width, width]` per token and sample), and the output projection and residual into
    /// the read-out heads; queries and read-outs are computed for the latent tokens only,
    /// the only ones read. About a third of the multiply-adds of the plain form.
    ///
    /// # Shapes
    /// - `z_c`: `[batch, causal_dim]`
    /// - `z_nc`: `[batch, non_causal_dim]`
    /// - `action`: `[batch, action_dim]`
    /// - output: `mu`, `log_sigma`: `[batch, causal_dim + non_causal_dim]`
    pub fn forward(
        &self,
        z_c: Tensor<2>,
        z_nc: Tensor<2>,
        action: Tensor<2>,
    ) -> DynamicsPrediction {
        let [batch, _] = z_c.dims();
        let (tokens, latent) = (self.tokens(), self.causal_dim + self.non_causal_dim);
        let attention = &self.attention;
        let (heads, head_dim) = (attention.n_heads, attention.d_k);
        let width = heads * head_dim;
        let device = z_c.device();
        // one scalar per token -> its hidden embedding: [tokens, batch, token_hidden]
        let hidden = relu(self.embed_hidden.forward(scalar_tokens(z_c, z_nc, action)));
        let hidden_dim = hidden.dims()[2];
        let latent_hidden = hidden.clone().narrow(0, 0, latent);
        // e_t = h_t W2_t + b2_t for token t; e_t P + p = h_t (W2_t P) + (b2_t P + p), per head:
        // matrices [count, heads, hidden, head_dim], offsets [count, heads, 1, head_dim]
        let (embed_weight, embed_bias) = (self.embed_out.weight.val(), self.embed_out.bias.val());
        let fold = |linear: &Linear, count: usize| {
            let weight = linear.weight.val();
            let matrix = embed_weight
                .clone()
                .narrow(0, 0, count)
                .reshape([count * hidden_dim, width])
                .matmul(weight.clone())
                .reshape([count, hidden_dim, heads, head_dim])
                .permute([0, 2, 1, 3]);
            let mut offset = embed_bias
                .clone()
                .narrow(0, 0, count)
                .reshape([count, width])
                .matmul(weight);
            if let Some(bias) = &linear.bias {
                offset = offset + bias.val().unsqueeze_dim::<2>(0);
            }
            (matrix, offset.reshape([count, heads, 1, head_dim]))
        };
        // [count, batch, hidden] -> [heads, batch, count, head_dim]; the heads stay an axis of
        // their own from the projection on and the offset is added after the permutation, so
        // neither pass needs a copy into another layout
        let project = |linear: &Linear, input: Tensor<3>, count: usize| {
            let (matrix, offset) = fold(linear, count);
            let to_attention = [1, 2, 0, 3];
            input
                .unsqueeze_dim::<4>(1)
                .matmul(matrix)
                .permute(to_attention)
                + offset.permute(to_attention)
        };
        let query = project(&attention.query, latent_hidden.clone(), latent);
        let key = project(&attention.key, hidden.clone(), tokens);
        let value = project(&attention.value, hidden, tokens);
        // scores [heads, batch, latent, tokens], eq. (3)'s mask, softmax over keys
        let mut scores = query.matmul(key.swap_dims(2, 3)) / (head_dim as f32).sqrt();
        if let Some(mask) = self.mask(&device) {
            let blocked = mask.narrow(0, 0, latent).float() * MASKED_SCORE;
            scores = scores + blocked.unsqueeze_dim::<3>(0).unsqueeze_dim::<4>(0);
        }
        // [heads, batch, latent, head_dim] -> [latent, heads, batch, head_dim]
        let context = softmax(scores, 3).matmul(value).permute([2, 0, 1, 3]);
        // heads G (mu, log sigma) on a_t = e_t + c_t O + o:
        // a_t G_t + g_t = h_t (W2_t G_t) + c_t (O G_t) + (b2_t + o) G_t + g_t
        let read_weight = Tensor::cat(
            vec![self.mu_head.weight.val(), self.log_sigma_head.weight.val()],
            2,
        ); // [latent, width, 2]
        let read_bias = Tensor::cat(
            vec![self.mu_head.bias.val(), self.log_sigma_head.bias.val()],
            2,
        ); // [latent, 1, 2]
        let output = &attention.output;
        let through_output = output
            .weight
            .val()
            .unsqueeze_dim::<3>(0)
            .matmul(read_weight.clone())
            .reshape([latent, heads, head_dim, 2]);
        // c_t (O G_t), summed over the heads' slices of c_t: [latent, batch, 2]
        let context_read = context
            .matmul(through_output)
            .sum_dim(1)
            .reshape([latent, batch, 2]);
        let mut residual_bias = embed_bias.narrow(0, 0, latent);
        if let Some(bias) = &output.bias {
            residual_bias = residual_bias + bias.val().unsqueeze_dim::<2>(0).unsqueeze_dim::<3>(0);
        }
        let read = latent_hidden.matmul(
            embed_weight
                .narrow(0, 0, latent)
                .matmul(read_weight.clone()),
        ) + context_read
            + residual_bias.matmul(read_weight)
            + read_bias; // [latent, batch, 2]
        let head = |i: usize| read.clone().narrow(2, i, 1).squeeze_dim::<2>(2).transpose();
        DynamicsPrediction {
            mu: head(0),
            log_sigma: head(1).clamp(LOG_SIGMA_MIN, LOG_SIGMA_MAX),
        }
    }
}

/// The model's input as one scalar per token, `z_c` dims first, then `z_nc`, then the action.
///
/// # Shapes
/// - output: `[tokens, batch, 1]`
fn scalar_tokens(z_c: Tensor<2>, z_nc: Tensor<2>, action: Tensor<2>) -> Tensor<3> {
    Tensor::cat(vec![z_c, z_nc, action], 1)
        .transpose()
        .unsqueeze_dim::<3>(2)
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::nn::attention::MhaInput;
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};

    /// The plain form of [`LatentDynamics::forward`]: every token embedded, burn's
    /// `MultiHeadAttention` over all of them with the eq. (3) mask, a residual, per-token
    /// read-out heads.
    fn reference_forward(
        model: &LatentDynamics,
        z_c: Tensor<2>,
        z_nc: Tensor<2>,
        action: Tensor<2>,
    ) -> DynamicsPrediction {
        let [batch, _] = z_c.dims();
        let (tokens, latent) = (model.tokens(), model.causal_dim + model.non_causal_dim);
        let device = z_c.device();
        let x = scalar_tokens(z_c, z_nc, action);
        let embedded = model
            .embed_out
            .forward(relu(model.embed_hidden.forward(x)))
            .swap_dims(0, 1);
        let mut input = MhaInput::self_attn(embedded.clone());
        if let Some(mask) = model.mask(&device) {
            input = input.mask_attn(mask.unsqueeze_dim::<3>(0).expand([batch, tokens, tokens]));
        }
        let attended = embedded + model.attention.forward(input).context;
        let latent_tokens = attended.swap_dims(0, 1).narrow(0, 0, latent);
        let head = |layer: &TokenLinear| {
            layer
                .forward(latent_tokens.clone())
                .squeeze_dim::<2>(2)
                .transpose()
        };
        DynamicsPrediction {
            mu: head(&model.mu_head),
            log_sigma: head(&model.log_sigma_head).clamp(LOG_SIGMA_MIN, LOG_SIGMA_MAX),
        }
    }

    fn values(t: Tensor<2>) -> Vec<f32> {
        t.into_data().try_to_vec::<f32>().unwrap()
    }

    #[test]
    fn the_folded_attention_computes_what_plain_attention_computes() {
        for causal in [true, false] {
            let device = crate::device::Backend::Flex.autodiff_device();
            let config = RepresentationConfig {
                causal,
                ..RepresentationConfig::default()
            };
            let (batch, action_dim) = (16, 8);
            let model = LatentDynamics::new(&config, action_dim, &device);
            let mut rng = StdRng::seed_from_u64(3);
            let mut input = |width: usize| {
                let data: Vec<f32> = (0..batch * width)
                    .map(|_| rng.random_range(-2.0..2.0))
                    .collect();
                Tensor::<2>::from_data(TensorData::new(data, [batch, width]), &device)
                    .require_grad()
            };
            let (z_c, z_nc, a) = (input(2), input(10), input(action_dim));
            let folded = model.forward(z_c.clone(), z_nc.clone(), a.clone());
            let plain = reference_forward(&model, z_c.clone(), z_nc.clone(), a.clone());
            for (new, old) in [
                (folded.mu.clone(), plain.mu.clone()),
                (folded.log_sigma.clone(), plain.log_sigma.clone()),
            ] {
                for (x, y) in values(new).into_iter().zip(values(old)) {
                    assert!((x - y).abs() < 1e-5, "causal {causal}: {x} against {y}");
                }
            }
            // and the same gradients reach the inputs (and so the encoders)
            let sum = |p: DynamicsPrediction| (p.mu + p.log_sigma).sum();
            let (g_new, g_old) = (sum(folded).backward(), sum(plain).backward());
            for input in [&z_c, &z_nc, &a] {
                let (x, y) = (input.grad(&g_new).unwrap(), input.grad(&g_old).unwrap());
                let (x, y) = (values(x), values(y));
                for (x, y) in x.into_iter().zip(y) {
                    assert!(
                        (x - y).abs() < 1e-4,
                        "causal {causal}: grad {x} against {y}"
                    );
                }
            }
        }
    }
}
