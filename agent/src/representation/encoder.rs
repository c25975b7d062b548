//! The encoders phi_c, phi_nc and the decoder d (section IV-A; appendix A.2, A.4).

use burn::module::Module;
use burn::tensor::{Device, Tensor, TensorData};
use csr_config::RepresentationConfig;

use crate::device::Backend;
use crate::nn::{Mlp, MlpConfig};
use crate::{AgentError, weights};

/// How many `width`-wide rows `data` holds, or a shape error.
pub(crate) fn row_count(data: &[f32], width: usize, what: &str) -> Result<usize, AgentError> {
    if data.is_empty() || !data.len().is_multiple_of(width) {
        return Err(AgentError::Shape(format!(
            "{} {what} numbers is not a positive multiple of {width}",
            data.len()
        )));
    }
    Ok(data.len() / width)
}

/// A `[rows, width]` tensor on `device` from a row-major slice.
pub(crate) fn tensor(data: &[f32], rows: usize, width: usize, device: &Device) -> Tensor<2> {
    Tensor::from_data(TensorData::new(data.to_vec(), [rows, width]), device)
}

/// The causal encoder `phi_c : S -> Z_c`, whose output is the subgoal space: an MLP with two
/// hidden layers of `hidden` (128) and ReLU (appendix A.2).
///
/// With `representation.causal = false` (the ablation with one undivided latent) this is the
/// whole encoder, of `causal_dim + non_causal_dim` outputs; its first `causal_dim` outputs are
/// the subgoal space and [`CausalEncoder::forward`] returns only those. There is then no
/// [`NonCausalEncoder`].
#[derive(Module, Debug)]
pub struct CausalEncoder {
    net: Mlp,
    /// Width of the subgoal space (`causal_dim`).
    causal_dim: usize,
}

impl CausalEncoder {
    /// A freshly initialised encoder for observations of `obs_dim` numbers.
    pub fn new(config: &RepresentationConfig, obs_dim: usize, device: &Device) -> Self {
        let output = if config.causal {
            config.causal_dim
        } else {
            config.causal_dim + config.non_causal_dim
        };
        Self {
            net: MlpConfig::new(obs_dim, vec![config.hidden; 2], output).init(device),
            causal_dim: config.causal_dim,
        }
    }

    /// An inference encoder on `backend`'s plain device whose weights are `bytes`
    /// ([`crate::representation::Representation::causal_encoder_bytes`]): what actors run per
    /// step.
    ///
    /// # Errors
    /// [`AgentError::ArchitectureMismatch`] when the bytes are of another shape than `config`
    /// and `obs_dim` give.
    pub fn from_bytes(
        config: &RepresentationConfig,
        obs_dim: usize,
        bytes: &[u8],
        backend: Backend,
    ) -> Result<Self, AgentError> {
        let mut encoder = Self::new(config, obs_dim, &backend.device());
        encoder.load(bytes)?;
        Ok(encoder)
    }

    /// Replaces the weights with newer ones of the same architecture (a broadcast).
    pub fn load(&mut self, bytes: &[u8]) -> Result<(), AgentError> {
        weights::load_bytes(self, bytes)
    }

    /// The weights as bytes.
    pub fn to_bytes(&self) -> Result<Vec<u8>, AgentError> {
        weights::to_bytes(&self.valid())
    }

    /// Width of the observations it reads.
    pub fn obs_dim(&self) -> usize {
        self.net.input_dim()
    }

    /// The device its weights live on.
    pub fn device(&self) -> Device {
        self.net.layers[0].weight.device()
    }

    /// Width of the subgoal space.
    pub fn causal_dim(&self) -> usize {
        self.causal_dim
    }

    /// `z_c = phi_c(s)`.
    ///
    /// # Shapes
    /// - `obs`: `[batch, obs_dim]`
    /// - output: `[batch, causal_dim]`
    pub fn forward(&self, obs: Tensor<2>) -> Tensor<2> {
        let z = self.net.forward(obs);
        if self.net.output_dim() == self.causal_dim {
            z
        } else {
            z.narrow(1, 0, self.causal_dim)
        }
    }

    /// The whole output of the network: `z_c` when `causal`, the undivided latent otherwise.
    ///
    /// # Shapes
    /// - `obs`: `[batch, obs_dim]`
    /// - output: `[batch, causal_dim]` (`causal`) or `[batch, causal_dim + non_causal_dim]`
    pub(crate) fn forward_all(&self, obs: Tensor<2>) -> Tensor<2> {
        self.net.forward(obs)
    }

    /// `phi_c` of row-major observations, row-major `[rows, causal_dim]`, without gradients.
    /// Runs on the encoder's own device; actors hold a plain-device encoder
    /// ([`CausalEncoder::from_bytes`]).
    pub fn encode_rows(&self, obs: &[f32]) -> Result<Vec<f32>, AgentError> {
        let rows = row_count(obs, self.obs_dim(), "observation")?;
        let z = self.forward(tensor(obs, rows, self.obs_dim(), &self.device()).inner());
        Ok(z.into_data().try_into_vec::<f32>().expect("f32 latents"))
    }
}

/// The non-causal encoder `phi_nc : S -> Z_nc`: an MLP with two hidden layers of `hidden`
/// (128) and ReLU (appendix A.2). Absent with `representation.causal = false`.
#[derive(Module, Debug)]
pub struct NonCausalEncoder {
    net: Mlp,
}

impl NonCausalEncoder {
    /// A freshly initialised encoder for observations of `obs_dim` numbers.
    pub fn new(config: &RepresentationConfig, obs_dim: usize, device: &Device) -> Self {
        Self {
            net: MlpConfig::new(obs_dim, vec![config.hidden; 2], config.non_causal_dim)
                .init(device),
        }
    }

    /// `z_nc = phi_nc(s)`.
    ///
    /// # Shapes
    /// - `obs`: `[batch, obs_dim]`
    /// - output: `[batch, non_causal_dim]`
    pub fn forward(&self, obs: Tensor<2>) -> Tensor<2> {
        self.net.forward(obs)
    }
}

/// The decoder `d : Z_c x Z_nc -> S`: an MLP with two hidden layers of `hidden` (128) and ReLU
/// (appendix A.4) on the concatenated latent.
#[derive(Module, Debug)]
pub struct Decoder {
    net: Mlp,
}

impl Decoder {
    /// A freshly initialised decoder to observations of `obs_dim` numbers.
    pub fn new(config: &RepresentationConfig, obs_dim: usize, device: &Device) -> Self {
        let latent = config.causal_dim + config.non_causal_dim;
        Self {
            net: MlpConfig::new(latent, vec![config.hidden; 2], obs_dim).init(device),
        }
    }

    /// `d(z_c, z_nc)`.
    ///
    /// # Shapes
    /// - `z_c`: `[batch, causal_dim]`
    /// - `z_nc`: `[batch, non_causal_dim]`
    /// - output: `[batch, obs_dim]`
    pub fn forward(&self, z_c: Tensor<2>, z_nc: Tensor<2>) -> Tensor<2> {
        self.net.forward(Tensor::cat(vec![z_c, z_nc], 1))
    }
}
