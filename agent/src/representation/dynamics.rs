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
use burn::nn::attention::{MhaInput, MultiHeadAttention, MultiHeadAttentionConfig};
use burn::tensor::activation::relu;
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
        let device = z_c.device();
        // one scalar per token: [tokens, batch, 1]
        let x = Tensor::cat(vec![z_c, z_nc, action], 1)
            .transpose()
            .unsqueeze_dim::<3>(2);
        // per-token embedding MLP: [tokens, batch, width] -> [batch, tokens, width]
        let embedded = self
            .embed_out
            .forward(relu(self.embed_hidden.forward(x)))
            .swap_dims(0, 1);
        // one self-attention block, masked by eq. (3), with a residual
        let mut input = MhaInput::self_attn(embedded.clone());
        if let Some(mask) = self.mask(&device) {
            input = input.mask_attn(mask.unsqueeze_dim::<3>(0).expand([batch, tokens, tokens]));
        }
        let attended = embedded + self.attention.forward(input).context;
        // per-token heads on the latent tokens: [latent, batch, width] -> [batch, latent]
        let latent_tokens = attended.swap_dims(0, 1).narrow(0, 0, latent);
        let head = |layer: &TokenLinear| {
            layer
                .forward(latent_tokens.clone())
                .squeeze_dim::<2>(2)
                .transpose()
        };
        DynamicsPrediction {
            mu: head(&self.mu_head),
            log_sigma: head(&self.log_sigma_head).clamp(LOG_SIGMA_MIN, LOG_SIGMA_MAX),
        }
    }
}
