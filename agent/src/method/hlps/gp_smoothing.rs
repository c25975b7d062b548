//! HLPS's Gaussian-process layer over the subgoal space (Wang et al., ICML 2024; its code,
//! vi2enne/HLPS: `GPlayer` in `models/networks.py`, `algos/hlps.py`, read for this, no code
//! copied).
//!
//! `phi` is LESSON's slowness encoder. HLPS reads it through a GP whose prior covariance
//! between two states is the Matérn-3/2 kernel of their distance in the raw state space:
//!
//! ```text
//! k(s, s') = gamma^2 (1 + r) exp(-r),   r = sqrt(3) ||s - s'|| / l
//! Z        = K (K + sigma^2 I)^-1 Y  =  Y - sigma^2 (K + sigma^2 I)^-1 Y      (posterior mean)
//! ```
//!
//! with `Y` the `phi` values of the points. A state's subgoal coordinate is the posterior mean
//! at it, given itself and the `window - 1` states before it in its episode (the first state
//! repeated before the start): [`GpKernel::smooth_sequences`]. The kernel's three parameters
//! (logs of `gamma^2`, `l`, `sigma^2`) train every `hlps.gp_every_episodes` episodes, `phi`
//! frozen, on HLPS's GP loss ([`GpKernel::loss_and_gradient`]):
//!
//! ```text
//! T   = mean_i [ mean_d (Z_t - Z_t+1)^2 + max(0, m - mean_d (Z_t - Z_t+H)^2) ]   (Z of the 4b points)
//! R   = mean_i [ (1 + mean_d (e_t - e_t+1)^2) / (1 + mean_d (e_t - e_t+H)^2) ]   (e = phi, fixed)
//! L   = softplus(T) R
//! ```
//!
//! The GP of a step runs over all four states of each slowness triplet (`s_t`, `s_{t+1}`,
//! `s_t` again, `s_{t+H}`), as HLPS's code stacks them. Where that code departs from its own
//! algebra, this follows the algebra (docs/baselines.md): it solves with the Cholesky factor
//! of `K + sigma^2 I` (the code passes the matrix itself where the factor is expected), and it
//! pairs each state with its own `phi` (the code reorders `Y` by a transpose that does not
//! match the stacking of the states).

use burn::module::{Module, Param, ParamId};
use burn::optim::Optimizer;
use burn::tensor::{Tensor, TensorData};
use csr_config::HlpsConfig;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use crate::adam::{FusedAdam, FusedAdamState};
use crate::device::Backend;
use crate::state::Persisted;
use crate::{AgentError, weights};

/// The Matérn-3/2 kernel's parameters, as logs (HLPS's parametrisation).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GpKernel {
    /// `log gamma^2`, the signal variance.
    pub log_signal: f32,
    /// `log l`, the length scale in raw-state distance.
    pub log_length: f32,
    /// `log sigma^2`, the noise variance.
    pub log_noise: f32,
}

/// The kernel's parameters as a module, so that it travels and is stored as every network is
/// ([`crate::weights`]).
#[derive(Module, Debug)]
struct KernelWeights {
    /// `[3]`: `log gamma^2`, `log l`, `log sigma^2`.
    log_params: Param<Tensor<1>>,
}

impl KernelWeights {
    /// One fixed parameter id, so that equal kernels give equal bytes.
    fn of(values: [f32; 3]) -> Self {
        Self {
            log_params: Param::initialized(ParamId::from(0), vector3(values)),
        }
    }
}

/// The GP's solve of one set of points: the covariance `K`, the distances, and the Cholesky
/// factor of `K + sigma^2 I`.
struct Gram {
    distances: DMatrix<f64>,
    covariance: DMatrix<f64>,
    factor: nalgebra::Cholesky<f64, nalgebra::Dyn>,
}

impl GpKernel {
    /// The initial parameters of `config`.
    pub fn from_config(config: &HlpsConfig) -> Self {
        Self {
            log_signal: config.log_signal,
            log_length: config.log_length,
            log_noise: config.log_noise,
        }
    }

    /// The three parameters, `[log gamma^2, log l, log sigma^2]`.
    pub fn to_array(self) -> [f32; 3] {
        [self.log_signal, self.log_length, self.log_noise]
    }

    /// From `[log gamma^2, log l, log sigma^2]`; refuses numbers that are not finite (a
    /// kernel from the network).
    pub fn from_array(values: [f32; 3]) -> Result<Self, AgentError> {
        if let Some(bad) = values.iter().find(|v| !v.is_finite()) {
            return Err(AgentError::CorruptWeights(format!(
                "the GP kernel's parameters must be finite, got {bad}"
            )));
        }
        let [log_signal, log_length, log_noise] = values;
        Ok(Self {
            log_signal,
            log_length,
            log_noise,
        })
    }

    /// The kernel as the weights a bundle carries (network [`crate::networks::SUBGOAL_GP`],
    /// burnpack as every other network).
    pub fn to_bytes(self) -> Result<Vec<u8>, AgentError> {
        weights::to_bytes(&KernelWeights::of(self.to_array()))
    }

    /// The kernel in `bytes` from [`GpKernel::to_bytes`], refused where not three finite
    /// numbers.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, AgentError> {
        let loaded = weights::with_bytes(KernelWeights::of([0.0; 3]), bytes)?;
        let values: Vec<f32> = loaded
            .log_params
            .val()
            .into_data()
            .try_into_vec()
            .map_err(|e| AgentError::CorruptWeights(format!("GP kernel: {e:?}")))?;
        let values: [f32; 3] = values
            .try_into()
            .map_err(|_| AgentError::CorruptWeights("GP kernel of other than 3 numbers".into()))?;
        Self::from_array(values)
    }

    /// This kernel where each parameter lies in its `config` range (`[hlps]`), else an error
    /// naming the parameter: a kernel from the network must be one the learner could train.
    pub fn within(self, config: &HlpsConfig) -> Result<Self, AgentError> {
        let names = ["log_signal", "log_length", "log_noise"];
        for ((value, [low, high]), name) in
            self.to_array().into_iter().zip(ranges(config)).zip(names)
        {
            if !(low..=high).contains(&value) {
                return Err(AgentError::CorruptWeights(format!(
                    "the GP kernel's {name} {value} is outside hlps.{name}_range [{low}, {high}]"
                )));
            }
        }
        Ok(self)
    }

    fn signal(self) -> f64 {
        f64::from(self.log_signal).exp()
    }

    fn length(self) -> f64 {
        f64::from(self.log_length).exp()
    }

    fn noise(self) -> f64 {
        f64::from(self.log_noise).exp()
    }

    /// `k` at distance `d`.
    pub fn covariance(self, d: f64) -> f64 {
        let r = 3f64.sqrt() * d / self.length();
        self.signal() * (1.0 + r) * (-r).exp()
    }

    fn gram(self, states: &[f32], obs_dim: usize) -> Result<Gram, AgentError> {
        let n = states.len() / obs_dim;
        let row = |i: usize| &states[i * obs_dim..(i + 1) * obs_dim];
        let distances = DMatrix::from_fn(n, n, |i, j| {
            row(i)
                .iter()
                .zip(row(j))
                .map(|(a, b)| f64::from(a - b).powi(2))
                .sum::<f64>()
                .sqrt()
        });
        let covariance = distances.map(|d| self.covariance(d));
        let shifted = &covariance + DMatrix::identity(n, n) * self.noise();
        // Positive definite in exact arithmetic; in f64 it fails only for kernels far outside
        // what `[hlps]` validation and `GpKernel::within` admit.
        let factor = shifted.cholesky().ok_or_else(|| {
            AgentError::Shape(format!(
                "the GP kernel {:?} gives no Cholesky factor of K + sigma^2 I",
                self.to_array()
            ))
        })?;
        Ok(Gram {
            distances,
            covariance,
            factor,
        })
    }

    /// The posterior mean at each of the points `states` (`[n, obs_dim]`) given their values
    /// `z` (`[n, dim]`), row-major `[n, dim]`.
    pub fn posterior_mean(
        self,
        states: &[f32],
        z: &[f32],
        obs_dim: usize,
    ) -> Result<Vec<f32>, AgentError> {
        let n = states.len() / obs_dim;
        let dim = z.len() / n.max(1);
        let y =
            DMatrix::from_row_slice(n, dim, &z.iter().map(|&v| f64::from(v)).collect::<Vec<_>>());
        let b = self.gram(states, obs_dim)?.factor.solve(&y);
        let mean = &y - b * self.noise();
        Ok((0..n)
            .flat_map(|i| (0..dim).map(move |d| (i, d)))
            .map(|(i, d)| mean[(i, d)] as f32)
            .collect())
    }

    /// The subgoal coordinates at positions `from..len` of sequences of `len` consecutive
    /// states each (`states` `[sequences, len, obs_dim]`, `phi` their `phi` values
    /// `[sequences, len, dim]`): at each position the posterior mean at that state given it
    /// and the `window - 1` before it in its sequence, the sequence's first state (and its
    /// `phi`) standing in for positions before its start. Row-major `[sequences, len - from,
    /// dim]`.
    pub fn smooth_sequences(
        self,
        states: &[f32],
        phi: &[f32],
        len: usize,
        from: usize,
        obs_dim: usize,
        window: usize,
    ) -> Result<Vec<f32>, AgentError> {
        let dim = phi.len() / (states.len() / obs_dim).max(1);
        let mut out = Vec::with_capacity(phi.len());
        let (mut window_states, mut window_phi) = (Vec::new(), Vec::new());
        for (seq_states, seq_phi) in states.chunks(len * obs_dim).zip(phi.chunks(len * dim)) {
            for p in from..len {
                window_states.clear();
                window_phi.clear();
                for back in (0..window).rev() {
                    let i = p.saturating_sub(back);
                    window_states.extend_from_slice(&seq_states[i * obs_dim..(i + 1) * obs_dim]);
                    window_phi.extend_from_slice(&seq_phi[i * dim..(i + 1) * dim]);
                }
                let mean = self.posterior_mean(&window_states, &window_phi, obs_dim)?;
                out.extend_from_slice(&mean[(window - 1) * dim..]);
            }
        }
        Ok(out)
    }

    /// HLPS's GP loss `L` on a batch of slowness triplets (module docs) and its gradient with
    /// respect to `[log gamma^2, log l, log sigma^2]`. `states` are the `4b` points stacked
    /// `[s_t; s_t+1; s_t; s_t+H]` (`[4b, obs_dim]`), `phi` their `phi` values (`[4b, dim]`),
    /// `margin` the slowness hinge's.
    ///
    /// With `A = K + sigma^2 I`, `B = A^-1 Y`, `G = dL/dZ` and `C = A^-1 G`, `Z = Y - sigma^2 B`
    /// gives `dL = -d(sigma^2) <G, B> + sigma^2 sum_ij dA_ij (C B^T)_ij`, where `dA` is `K` for
    /// `log gamma^2`, `gamma^2 r^2 exp(-r)` elementwise for `log l`, and `sigma^2 I` for
    /// `log sigma^2`.
    pub fn loss_and_gradient(
        self,
        states: &[f32],
        phi: &[f32],
        obs_dim: usize,
        margin: f32,
    ) -> Result<(f64, [f64; 3]), AgentError> {
        let n = states.len() / obs_dim;
        let dim = phi.len() / n;
        let b = n / 4;
        let y = DMatrix::from_row_slice(
            n,
            dim,
            &phi.iter().map(|&v| f64::from(v)).collect::<Vec<_>>(),
        );
        let gram = self.gram(states, obs_dim)?;
        let noise = self.noise();
        let solved = gram.factor.solve(&y);
        let z = &y - &solved * noise;

        // T on Z and its gradient; R on phi, a constant of the kernel
        let mean_sq = |m: &DMatrix<f64>, i: usize, j: usize| {
            (0..dim)
                .map(|d| (m[(i, d)] - m[(j, d)]).powi(2))
                .sum::<f64>()
                / dim as f64
        };
        let margin = f64::from(margin);
        let mut t = 0.0;
        let mut r = 0.0;
        let mut grad_t = DMatrix::zeros(n, dim);
        let scale = 2.0 / (b as f64 * dim as f64);
        for i in 0..b {
            let (now, next, again, far) = (i, b + i, 2 * b + i, 3 * b + i);
            t += mean_sq(&z, now, next);
            for d in 0..dim {
                let g = scale * (z[(now, d)] - z[(next, d)]);
                grad_t[(now, d)] += g;
                grad_t[(next, d)] -= g;
            }
            let apart = mean_sq(&z, again, far);
            if margin - apart > 0.0 {
                t += margin - apart;
                for d in 0..dim {
                    let g = scale * (z[(again, d)] - z[(far, d)]);
                    grad_t[(again, d)] -= g;
                    grad_t[(far, d)] += g;
                }
            }
            r += (1.0 + mean_sq(&y, now, next)) / (1.0 + mean_sq(&y, again, far));
        }
        t /= b as f64;
        r /= b as f64;
        let softplus = t.max(0.0) + (-t.abs()).exp().ln_1p();
        let loss = softplus * r;
        let sigmoid = 1.0 / (1.0 + (-t).exp());
        let g = grad_t * (sigmoid * r);

        // back through Z = Y - sigma^2 A^-1 Y
        let c = gram.factor.solve(&g);
        let m = &c * solved.transpose();
        let along = |da: &DMatrix<f64>| noise * da.component_mul(&m).sum();
        let d_signal = along(&gram.covariance);
        let sqrt3 = 3f64.sqrt();
        let (signal, length) = (self.signal(), self.length());
        let d_length_matrix = gram.distances.map(|d| {
            let r = sqrt3 * d / length;
            signal * r * r * (-r).exp()
        });
        let d_length = along(&d_length_matrix);
        let d_noise = -noise * g.dot(&solved) + noise * noise * m.trace();
        Ok((loss, [d_signal, d_length, d_noise]))
    }
}

/// Three numbers as a tensor on the host, for [`FusedAdam`]'s step and state.
fn vector3(values: [f32; 3]) -> Tensor<1> {
    Tensor::from_data(TensorData::from(values), &Backend::Flex.device())
}

/// The inverse of [`vector3`].
fn array3(tensor: &Tensor<1>) -> [f32; 3] {
    let values: Vec<f32> = tensor.to_data().try_into_vec().expect("f32 values");
    [values[0], values[1], values[2]]
}

/// The clamps of `[log gamma^2, log l, log sigma^2]`.
fn ranges(config: &HlpsConfig) -> [[f32; 2]; 3] {
    [
        config.log_signal_range,
        config.log_length_range,
        config.log_noise_range,
    ]
}

/// The kernel and its Adam (FusedAdam over its three parameters) on the learner.
pub struct GpTrainer {
    kernel: GpKernel,
    adam: Option<FusedAdamState<1>>,
    config: HlpsConfig,
}

/// What [`GpTrainer::state_bytes`] saves: the parameters and Adam's step count and moments.
#[derive(Serialize, Deserialize)]
struct GpTrainerState {
    kernel: [f32; 3],
    adam: Option<(u64, [f32; 3], [f32; 3])>,
}

impl GpTrainer {
    /// The kernel of `config`'s initial parameters, no steps taken.
    pub fn new(config: &HlpsConfig) -> Self {
        Self {
            kernel: GpKernel::from_config(config),
            adam: None,
            config: config.clone(),
        }
    }

    /// The kernel as it is now.
    pub fn kernel(&self) -> GpKernel {
        self.kernel
    }

    /// The states one subgoal coordinate reads (`hlps.window`).
    pub fn window(&self) -> usize {
        self.config.window
    }

    /// One Adam step of `hlps.gp_lr` on HLPS's GP loss ([`GpKernel::loss_and_gradient`]),
    /// then each parameter clamped to its range. Returns the loss before the step. A step
    /// whose loss or gradient is not finite is skipped, optimiser state untouched, and the
    /// loss returned as it is (the round's mean then shows it).
    pub fn step(
        &mut self,
        states: &[f32],
        phi: &[f32],
        obs_dim: usize,
        margin: f32,
    ) -> Result<f64, AgentError> {
        let (loss, gradient) = self
            .kernel
            .loss_and_gradient(states, phi, obs_dim, margin)?;
        if !loss.is_finite() || gradient.iter().any(|g| !g.is_finite()) {
            return Ok(loss);
        }
        let (param, state) = FusedAdam::default().step(
            self.config.gp_lr,
            vector3(self.kernel.to_array()),
            vector3(gradient.map(|g| g as f32)),
            self.adam.take(),
        );
        self.adam = state;
        let mut clamped = [0.0; 3];
        for ((out, value), [low, high]) in clamped
            .iter_mut()
            .zip(array3(&param))
            .zip(ranges(&self.config))
        {
            *out = value.clamp(low, high);
        }
        self.kernel = GpKernel::from_array(clamped)?;
        Ok(loss)
    }

    /// A trainer of `config` in the state that [`GpTrainer::state_bytes`] wrote.
    pub fn from_state_bytes(config: &HlpsConfig, bytes: &[u8]) -> Result<Self, AgentError> {
        let saved: GpTrainerState = crate::state::decode(bytes, "GP kernel state")?;
        Ok(Self {
            kernel: GpKernel::from_array(saved.kernel)?,
            adam: saved.adam.map(|(time, m, v)| FusedAdamState {
                time: time as usize,
                moment_1: vector3(m),
                moment_2: vector3(v),
            }),
            config: config.clone(),
        })
    }
}

impl Persisted for GpTrainer {
    /// Everything a resumed run needs to go on as this one would.
    fn state_bytes(&self) -> Result<Vec<u8>, AgentError> {
        crate::state::encode(&GpTrainerState {
            kernel: self.kernel.to_array(),
            adam: self
                .adam
                .as_ref()
                .map(|s| (s.time as u64, array3(&s.moment_1), array3(&s.moment_2))),
        })
    }

    /// Puts back what [`Persisted::state_bytes`] wrote, refused unless it fits this one's
    /// shapes (as [`GpTrainer::from_state_bytes`]).
    fn load_state_bytes(&mut self, bytes: &[u8]) -> Result<(), AgentError> {
        *self = Self::from_state_bytes(&self.config, bytes)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn kernel() -> GpKernel {
        GpKernel {
            log_signal: 0.5,
            log_length: 0.2,
            log_noise: -1.5,
        }
    }

    #[test]
    fn one_point_shrinks_its_value_by_hand() {
        // K = [gamma^2]: Z = gamma^2 / (gamma^2 + sigma^2) y.
        let k = kernel();
        let (g, s) = (0.5f64.exp(), (-1.5f64).exp());
        let z = k.posterior_mean(&[1.0, 2.0], &[3.0, -1.0], 2).unwrap();
        let shrink = g / (g + s);
        assert!((f64::from(z[0]) - 3.0 * shrink).abs() < 1e-5, "{z:?}");
        assert!((f64::from(z[1]) + shrink).abs() < 1e-5, "{z:?}");
    }

    #[test]
    fn two_points_by_hand() {
        // Two states at distance 1: K = [[g, c], [c, g]], A = K + s I. The mean at each
        // point is (K A^-1 y), with A^-1 = [[a, -c], [-c, a]] / (a^2 - c^2), a = g + s.
        let k = kernel();
        let (g, s, l) = (0.5f64.exp(), (-1.5f64).exp(), 0.2f64.exp());
        let r = 3f64.sqrt() / l;
        let c = g * (1.0 + r) * (-r).exp();
        let a = g + s;
        let (y0, y1) = (2.0, -1.0);
        let det = a * a - c * c;
        let (b0, b1) = ((a * y0 - c * y1) / det, (-c * y0 + a * y1) / det);
        let expected = [g * b0 + c * b1, c * b0 + g * b1];
        let z = k
            .posterior_mean(&[0.0, 0.0, 1.0, 0.0], &[2.0, -1.0], 2)
            .unwrap();
        for (got, want) in z.iter().zip(expected) {
            assert!(
                (f64::from(*got) - want).abs() < 1e-5,
                "{z:?} against {expected:?}"
            );
        }
    }

    #[test]
    fn windows_repeat_the_first_state_before_the_start() {
        // Three states of one episode, window 3: position 0 reads (s0, s0, s0), position 1
        // (s0, s0, s1), position 2 (s0, s1, s2); a second sequence starts afresh.
        let k = kernel();
        let states = [0.0, 0.3, 0.9, 5.0, 5.5, 6.0];
        let phi = [1.0, 2.0, 4.0, -1.0, 0.0, 1.0];
        let z = k.smooth_sequences(&states, &phi, 3, 0, 1, 3).unwrap();
        let at = |w: [usize; 3], seq: usize| {
            let s: Vec<f32> = w.iter().map(|&i| states[seq * 3 + i]).collect();
            let p: Vec<f32> = w.iter().map(|&i| phi[seq * 3 + i]).collect();
            k.posterior_mean(&s, &p, 1).unwrap()[2]
        };
        let expected = [
            at([0, 0, 0], 0),
            at([0, 0, 1], 0),
            at([0, 1, 2], 0),
            at([0, 0, 0], 1),
            at([0, 0, 1], 1),
            at([0, 1, 2], 1),
        ];
        assert_eq!(z, expected);
        // Three copies of one state: Z = 3 g / (3 g + s) y.
        let (g, s) = (0.5f64.exp(), (-1.5f64).exp());
        assert!((f64::from(z[0]) - 3.0 * g / (3.0 * g + s)).abs() < 1e-5);
        // A window of one is phi shrunk alone.
        let alone = k.smooth_sequences(&states, &phi, 3, 0, 1, 1).unwrap();
        assert!((f64::from(alone[2]) - 4.0 * g / (g + s)).abs() < 1e-5);
    }

    /// Two slowness triplets in 2-d states and a 2-d phi, some hinges on and some off.
    fn triplets() -> (Vec<f32>, Vec<f32>) {
        let now = [0.0, 0.0, 1.0, 0.5];
        let next = [0.2, 0.1, 1.1, 0.7];
        let far = [0.9, 0.4, 3.0, 2.0];
        let states = [&now[..], &next, &now, &far].concat();
        let e_now = [0.1, 0.2, 0.5, -0.3];
        let e_next = [0.3, 0.1, 0.6, -0.2];
        let e_far = [0.8, 0.9, 2.5, 1.0];
        (states, [&e_now[..], &e_next, &e_now, &e_far].concat())
    }

    #[test]
    fn the_gp_loss_by_hand() {
        let k = kernel();
        let (states, phi) = triplets();
        let z = k.posterior_mean(&states, &phi, 2).unwrap();
        let msq = |a: usize, b: usize| {
            ((z[2 * a] - z[2 * b]).powi(2) + (z[2 * a + 1] - z[2 * b + 1]).powi(2)) as f64 / 2.0
        };
        let esq = |a: usize, b: usize| {
            ((phi[2 * a] - phi[2 * b]).powi(2) + (phi[2 * a + 1] - phi[2 * b + 1]).powi(2)) as f64
                / 2.0
        };
        let t =
            (msq(0, 2) + (1.0 - msq(4, 6)).max(0.0) + msq(1, 3) + (1.0 - msq(5, 7)).max(0.0)) / 2.0;
        let r =
            ((1.0 + esq(0, 2)) / (1.0 + esq(4, 6)) + (1.0 + esq(1, 3)) / (1.0 + esq(5, 7))) / 2.0;
        let (loss, _) = k.loss_and_gradient(&states, &phi, 2, 1.0).unwrap();
        let expected = (1.0 + t.exp()).ln() * r;
        assert!((loss - expected).abs() < 1e-5, "{loss} against {expected}");
    }

    #[test]
    fn the_gradient_matches_finite_differences() {
        let (states, phi) = triplets();
        let k = kernel();
        let (_, gradient) = k.loss_and_gradient(&states, &phi, 2, 1.0).unwrap();
        let h = 1e-3;
        for (p, analytic) in gradient.iter().enumerate() {
            let shifted = |delta: f32| {
                let mut v = k.to_array();
                v[p] += delta;
                GpKernel::from_array(v)
                    .unwrap()
                    .loss_and_gradient(&states, &phi, 2, 1.0)
                    .unwrap()
                    .0
            };
            let numeric = (shifted(h) - shifted(-h)) / (2.0 * f64::from(h));
            assert!(
                (numeric - analytic).abs() < 1e-4 * (1.0 + numeric.abs()),
                "parameter {p}: {analytic} against {numeric}"
            );
        }
    }

    #[test]
    fn steps_go_downhill_stay_in_range_and_resume_exactly() {
        let config = HlpsConfig {
            gp_lr: 0.05,
            log_signal: 0.5,
            log_length: 0.2,
            log_noise: -1.5,
            ..HlpsConfig::default()
        };
        let (states, phi) = triplets();
        let mut trainer = GpTrainer::new(&config);
        let first = trainer.step(&states, &phi, 2, 1.0).unwrap();
        for _ in 0..20 {
            trainer.step(&states, &phi, 2, 1.0).unwrap();
        }
        let saved = trainer.state_bytes().unwrap();
        let mut resumed = GpTrainer::from_state_bytes(&config, &saved).unwrap();
        let (a, b) = (
            trainer.step(&states, &phi, 2, 1.0).unwrap(),
            resumed.step(&states, &phi, 2, 1.0).unwrap(),
        );
        assert_eq!(a, b);
        assert_eq!(trainer.kernel(), resumed.kernel());
        assert!(a < first, "the loss fell: {first} to {a}");
        let v = trainer.kernel().to_array();
        let ranges = [
            config.log_signal_range,
            config.log_length_range,
            config.log_noise_range,
        ];
        for (value, [low, high]) in v.into_iter().zip(ranges) {
            assert!((low..=high).contains(&value), "{value} in [{low}, {high}]");
        }
    }

    #[test]
    fn kernels_from_the_wire_are_checked() {
        let k = kernel();
        assert_eq!(GpKernel::from_bytes(&k.to_bytes().unwrap()).unwrap(), k);
        assert_eq!(
            k.to_bytes().unwrap(),
            k.to_bytes().unwrap(),
            "equal kernels, equal bytes"
        );
        let bad = weights::to_bytes(&KernelWeights::of([1.0, f32::NAN, 0.0])).unwrap();
        assert!(GpKernel::from_bytes(&bad).is_err());
        assert!(GpKernel::from_bytes(&[1, 2]).is_err());
        // Finite, but outside the ranges a learner clamps to: refused by name.
        let config = HlpsConfig::default();
        assert!(GpKernel::from_config(&config).within(&config).is_ok());
        let tiny_noise = GpKernel {
            log_noise: -60.0,
            ..GpKernel::from_config(&config)
        };
        let err = tiny_noise.within(&config).unwrap_err().to_string();
        assert!(err.contains("log_noise") && err.contains("-60"), "{err}");
        // Such a kernel gives an error where no Cholesky factor exists, not a panic.
        let bad = GpKernel {
            log_signal: 1.0,
            log_length: -1000.0,
            log_noise: -3.0,
        };
        assert!(
            bad.posterior_mean(&[0.0, 0.0, 0.0], &[1.0, 1.0, 1.0], 1)
                .is_err()
        );
    }
}
