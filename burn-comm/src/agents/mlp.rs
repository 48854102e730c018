//! A multilayer perceptron: Linear → ReLU → … → Linear.

use burn::config::Config;
use burn::module::Module;
use burn::nn::{Linear, LinearConfig, Relu};
use burn::tensor::{Device, Int, Tensor};

/// Configuration of an [`Mlp`].
#[derive(Config, Debug)]
pub struct MlpConfig {
    /// Input size.
    pub d_input: usize,
    /// Hidden layer sizes (may be empty: a single linear layer).
    pub hidden: Vec<usize>,
    /// Output size.
    pub d_output: usize,
}

impl MlpConfig {
    /// Builds the network on `device`.
    pub fn init(&self, device: &Device) -> Mlp {
        let sizes: Vec<usize> = std::iter::once(self.d_input)
            .chain(self.hidden.iter().copied())
            .chain(std::iter::once(self.d_output))
            .collect();
        Mlp {
            layers: sizes
                .windows(2)
                .map(|w| LinearConfig::new(w[0], w[1]).init(device))
                .collect(),
            activation: Relu::new(),
        }
    }
}

/// y = W_L · ReLU(… ReLU(W_1 x + b_1) …) + b_L.
#[derive(Module, Debug)]
pub struct Mlp {
    pub(crate) layers: Vec<Linear>,
    pub(crate) activation: Relu,
}

impl Mlp {
    /// # Shapes
    /// - `x`: `[batch, d_input]`; output: `[batch, d_output]`
    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        self.forward_after_first(self.first(x))
    }

    /// The first layer's pre-activation output, W_1 x + b_1.
    pub(crate) fn first(&self, x: Tensor<2>) -> Tensor<2> {
        crate::flops::count(&x, &self.layers[0].weight.val());
        self.layers[0].forward(x)
    }

    /// `forward([one_hot(index, n_one_hot), rest])` without building the one-hot block: its
    /// product with the first layer's weights is a row lookup, `W[index]`, so a batch of one-hot
    /// observations costs `batch × d_hidden` instead of `batch × n_one_hot × d_hidden` (the
    /// complex matrix game: M = 256). Values equal `forward` up to summation order; gradients
    /// reach the same parameters (tested).
    ///
    /// # Shapes
    /// - `index`: `[batch]`, each in `0..n_one_hot`
    /// - `rest`: `[batch, d_input − n_one_hot]` (the columns after the one-hot block), or `None`
    ///   when there are none
    /// - output: `[batch, d_output]`
    pub fn forward_one_hot(
        &self,
        index: Tensor<1, Int>,
        n_one_hot: usize,
        rest: Option<Tensor<2>>,
    ) -> Tensor<2> {
        self.forward_after_first(self.first_one_hot(index, n_one_hot, rest))
    }

    /// The first layer's pre-activation output for a one-hot block given by its index; see
    /// [`Mlp::forward_one_hot`].
    pub(crate) fn first_one_hot(
        &self,
        index: Tensor<1, Int>,
        n_one_hot: usize,
        rest: Option<Tensor<2>>,
    ) -> Tensor<2> {
        let first = &self.layers[0];
        let w = first.weight.val();
        let [d_in, d_out] = w.dims();
        let mut h = w.clone().slice([0..n_one_hot, 0..d_out]).select(0, index);
        if let Some(rest) = rest.filter(|r| r.dims()[1] > 0) {
            let w = w.slice([n_one_hot..d_in, 0..d_out]);
            crate::flops::count(&rest, &w);
            h = h + rest.matmul(w);
        }
        if let Some(b) = &first.bias {
            h = h + b.val().unsqueeze_dim(0);
        }
        h
    }

    /// The layers after the first, given the first layer's pre-activation output.
    pub(crate) fn forward_after_first(&self, h: Tensor<2>) -> Tensor<2> {
        self.layers[1..].iter().fold(h, |h, layer| {
            let x = self.activation.forward(h);
            crate::flops::count(&x, &layer.weight.val());
            layer.forward(x)
        })
    }
}
