//! The reusable multilayer perceptron that every network of this crate is built from.

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use burn::nn::{Linear, LinearConfig};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor};

/// Layer sizes of an [`Mlp`]: `input -> hidden[0] -> ... -> hidden[n-1] -> output`, ReLU after
/// every hidden layer, a linear output (callers add their own output activation).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MlpConfig {
    /// Width of the input.
    pub input: usize,
    /// Widths of the hidden layers, in order (may be empty: one linear layer).
    pub hidden: Vec<usize>,
    /// Width of the output.
    pub output: usize,
}

impl MlpConfig {
    /// A config with the given sizes.
    pub fn new(input: usize, hidden: Vec<usize>, output: usize) -> Self {
        Self {
            input,
            hidden,
            output,
        }
    }

    /// The widths of all layers' inputs and the final output: `[input, hidden.., output]`.
    pub fn widths(&self) -> Vec<usize> {
        let mut widths = Vec::with_capacity(self.hidden.len() + 2);
        widths.push(self.input);
        widths.extend_from_slice(&self.hidden);
        widths.push(self.output);
        widths
    }

    /// Builds the network with burn's default (Kaiming-uniform, like PyTorch) initialisation.
    pub fn init(&self, device: &Device) -> Mlp {
        let widths = self.widths();
        let layers = widths
            .windows(2)
            .map(|w| LinearConfig::new(w[0], w[1]).init(device))
            .collect();
        Mlp { layers }
    }
}

/// A multilayer perceptron: linear layers with ReLU between them, linear output.
#[derive(Module, Debug)]
pub struct Mlp {
    /// The linear layers, input first.
    pub layers: Vec<Linear>,
}

impl Mlp {
    /// Applies the network to a batch.
    ///
    /// # Shapes
    /// - `input`: `[batch, input]`
    /// - output: `[batch, output]`
    pub fn forward(&self, input: Tensor<2>) -> Tensor<2> {
        let last = self.layers.len() - 1;
        self.layers.iter().enumerate().fold(input, |x, (i, layer)| {
            let y = layer.forward(x);
            if i < last { relu(y) } else { y }
        })
    }

    /// Width of the input.
    pub fn input_dim(&self) -> usize {
        self.layers[0].weight.dims()[0]
    }

    /// Width of the output.
    pub fn output_dim(&self) -> usize {
        self.layers[self.layers.len() - 1].weight.dims()[1]
    }

    /// The layer widths `[input, hidden.., output]`, as [`MlpConfig::widths`] gives them.
    pub fn widths(&self) -> Vec<usize> {
        let mut widths = vec![self.input_dim()];
        widths.extend(self.layers.iter().map(|l| l.weight.dims()[1]));
        widths
    }
}

/// Polyak averaging of a target network: `target <- (1 - tau) * target + tau * online`, parameter
/// by parameter in visiting order. `online` may live on the autodiff device; the result stays on
/// `target`'s device and carries no gradient graph.
pub fn polyak_update<M: Module>(target: M, online: &M, tau: f32) -> M {
    struct Collect(Vec<Tensor<1>>);
    impl ModuleVisitor for Collect {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            let t = param.val().inner();
            let n = t.shape().num_elements();
            self.0.push(t.reshape([n]));
        }
    }
    struct Blend(std::vec::IntoIter<Tensor<1>>, f32);
    impl ModuleMapper for Blend {
        fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
            let online = self.0.next().expect("target and online networks differ");
            let tau = self.1;
            param.map(|t| {
                let shape = t.shape();
                (t * (1.0 - tau) + online.reshape(shape) * tau).detach()
            })
        }
    }
    let mut collect = Collect(Vec::new());
    online.visit(&mut collect);
    target.map(&mut Blend(collect.0.into_iter(), tau))
}
