//! Adam (Kingma & Ba, 2015) in one pass over each parameter: the optimiser every network of
//! this crate trains with.
//!
//! burn's `Adam` composes about a dozen element-wise tensor operations per parameter (two
//! moment updates, the square, the square root, the bias corrections, the step), each a pass over
//! memory and several an allocation: 14% of a TD3 update in `perf`. [`FusedAdam`] computes the
//! same arithmetic, in the same order, in one loop over the parameter, its gradient and its two
//! moments. With burn-flex the tensors' buffers move in and out without copies when they are not
//! shared.
//!
//! The update, with `t` the step count of the parameter (burn's formulation, epsilon included):
//!
//! ```text
//! m = b1 m + (1 - b1) g          v = b2 v + (1 - b2) g^2
//! c2 = sqrt(1 - b2^t)            c = c2 / (1 - b1^t)
//! p = p - lr * (c m) / (sqrt(v) + epsilon c2)
//! ```

use burn::optim::{LearningRate, ModuleOptimizer, Optimizer, RecordState, StateSink, StateSource};
use burn::store::burn_pack::Scalar;
use burn::tensor::{Device, Tensor, TensorData};

/// Adam's hyperparameters; the defaults are burn's `AdamConfig` defaults.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FusedAdam {
    /// Decay of the first moment.
    pub beta_1: f32,
    /// Decay of the second moment.
    pub beta_2: f32,
    /// Added to the second moment's square root (scaled by its bias correction).
    pub epsilon: f32,
}

impl Default for FusedAdam {
    fn default() -> Self {
        Self {
            beta_1: 0.9,
            beta_2: 0.999,
            epsilon: 1e-5,
        }
    }
}

impl FusedAdam {
    /// A whole-module optimiser that applies this Adam to every parameter.
    pub fn init(self) -> ModuleOptimizer {
        ModuleOptimizer::from(self)
    }
}

/// One parameter's Adam state.
#[derive(Clone)]
pub struct FusedAdamState<const D: usize> {
    /// Steps taken on this parameter.
    pub time: usize,
    /// First moment.
    pub moment_1: Tensor<D>,
    /// Second moment.
    pub moment_2: Tensor<D>,
}

/// Saved as the step count `time` and the two moments, under the parameter's prefix.
impl<const D: usize> RecordState for FusedAdamState<D> {
    fn state_flatten(&self, prefix: &str, out: &mut StateSink) {
        out.push_scalar(prefix, "time", Scalar::UInt(self.time as u64));
        out.push_tensor(prefix, "moment_1", self.moment_1.to_data());
        out.push_tensor(prefix, "moment_2", self.moment_2.to_data());
    }

    fn state_unflatten(prefix: &str, src: &mut StateSource, device: &Device) -> Option<Self> {
        let time = match src.take_scalar(prefix, "time")? {
            Scalar::UInt(t) => usize::try_from(t).ok()?,
            Scalar::Int(t) => usize::try_from(t).ok()?,
            Scalar::Float(_) | Scalar::Bool(_) => return None,
        };
        let moment = |src: &mut StateSource, leaf| {
            let data = src.take_tensor(prefix, leaf)?;
            (data.shape().len() == D).then(|| Tensor::from_data(data, device))
        };
        Some(Self {
            time,
            moment_1: moment(src, "moment_1")?,
            moment_2: moment(src, "moment_2")?,
        })
    }
}

impl Optimizer for FusedAdam {
    type State<const D: usize> = FusedAdamState<D>;

    fn step<const D: usize>(
        &self,
        lr: LearningRate,
        tensor: Tensor<D>,
        grad: Tensor<D>,
        state: Option<Self::State<D>>,
    ) -> (Tensor<D>, Option<Self::State<D>>) {
        let device = tensor.device();
        let shape = tensor.shape();
        let (time, moment_1, moment_2) = match state {
            Some(state) => (state.time + 1, state.moment_1, state.moment_2),
            None => (
                1,
                Tensor::zeros(shape.clone(), &device),
                Tensor::zeros(shape, &device),
            ),
        };
        let mut param = f32_data(tensor);
        let grad = f32_data(grad);
        let (mut m, mut v) = (f32_data(moment_1), f32_data(moment_2));

        let (b1, b2) = (self.beta_1, self.beta_2);
        let correction_2 = (1.0 - b2.powi(time as i32)).sqrt();
        let step = lr as f32 * correction_2 / (1.0 - b1.powi(time as i32));
        let epsilon = self.epsilon * correction_2;
        let p = param.as_mut_slice::<f32>().expect("converted to f32");
        let g = grad.as_slice::<f32>().expect("converted to f32");
        let m_values = m.as_mut_slice::<f32>().expect("converted to f32");
        let v_values = v.as_mut_slice::<f32>().expect("converted to f32");
        for (((p, &g), m), v) in p.iter_mut().zip(g).zip(m_values).zip(v_values) {
            *m = b1 * *m + (1.0 - b1) * g;
            *v = b2 * *v + (1.0 - b2) * (g * g);
            *p -= step * *m / (v.sqrt() + epsilon);
        }
        let state = FusedAdamState {
            time,
            moment_1: Tensor::from_data(m, &device),
            moment_2: Tensor::from_data(v, &device),
        };
        (Tensor::from_data(param, &device), Some(state))
    }

    fn to_device<const D: usize>(state: Self::State<D>, device: &Device) -> Self::State<D> {
        FusedAdamState {
            time: state.time,
            moment_1: state.moment_1.to_device(device),
            moment_2: state.moment_2.to_device(device),
        }
    }
}

/// A tensor's values as f32 data (a no-op conversion for the f32 tensors of this crate).
fn f32_data<const D: usize>(tensor: Tensor<D>) -> TensorData {
    tensor.into_data().convert::<f32>()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::device::Backend;
    use crate::nn::{Mlp, MlpConfig};
    use burn::module::Module;
    use burn::optim::{AdamConfig, GradientsParams};
    use burn::tensor::Distribution;

    fn values(net: &Mlp) -> Vec<f32> {
        net.layers
            .iter()
            .flat_map(|l| {
                let mut v = l.weight.val().into_data().try_to_vec::<f32>().unwrap();
                v.extend(
                    l.bias
                        .as_ref()
                        .unwrap()
                        .val()
                        .into_data()
                        .try_to_vec::<f32>()
                        .unwrap(),
                );
                v
            })
            .collect()
    }

    #[test]
    fn fused_adam_takes_the_steps_burns_adam_takes() {
        let device = Backend::Flex.autodiff_device();
        device.seed(7);
        let start = MlpConfig::new(5, vec![16], 3).init(&device);
        let (mut ours, mut burns) = (start.clone(), start.clone());
        let mut fused = FusedAdam::default().init();
        let mut reference = AdamConfig::new().init();
        for step in 0..5 {
            let x = Tensor::<2>::random([8, 5], Distribution::Default, &device);
            let loss = |net: &Mlp| net.forward(x.clone()).square().mean();
            let grads = GradientsParams::from_grads(loss(&ours).backward(), &ours);
            ours = fused.step(1e-2, ours, grads);
            let grads = GradientsParams::from_grads(loss(&burns).backward(), &burns);
            burns = reference.step(1e-2, burns, grads);
            let (a, b) = (values(&ours), values(&burns));
            let worst = a
                .iter()
                .zip(&b)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f32::max);
            assert!(worst < 1e-6, "step {step}: parameters differ by {worst}");
            assert_ne!(
                a,
                values(&start),
                "step {step} left the parameters unchanged"
            );
        }
        assert_eq!(ours.valid().widths(), start.widths());
    }
}
