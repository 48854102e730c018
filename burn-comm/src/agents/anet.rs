//! The A-Net: an agent's action network.

use burn::config::Config;
use burn::module::Module;
use burn::nn::gru::{Gru, GruConfig};
use burn::nn::{LinearConfig, Relu};
use burn::tensor::{Device, Int, Tensor};

use super::mlp::{Mlp, MlpConfig};
use super::{assert_same_layers, with_agent_index};

/// Configuration of an [`ANet`].
#[derive(Config, Debug)]
pub struct ANetConfig {
    /// Size of the agent's (physical) observation.
    pub obs_size: usize,
    /// Total bits of the messages the agent receives (0 for an agent that receives none).
    pub message_bits: usize,
    /// Number of discrete actions: Q-values (DIAL) or action logits (COMA-DIAL).
    pub n_actions: usize,
    /// Hidden layer sizes (the paper's setup: two layers of 128).
    #[config(default = "vec![128, 128]")]
    pub hidden: Vec<usize>,
    /// With parameter sharing, the number of agents whose one-hot index is appended (0: none).
    #[config(default = 0)]
    pub n_agent_ids: usize,
    /// The original DIAL's recurrent agent in place of the MLP: a linear embedding of the
    /// input, then one GRU layer per `hidden` size, then a linear output (see [`ANet`]).
    #[config(default = false)]
    pub recurrent: bool,
}

impl ANetConfig {
    /// Builds the network on `device`.
    ///
    /// # Panics
    /// If `recurrent` is set and `hidden` is empty.
    pub fn init(&self, device: &Device) -> ANet {
        let d_input = self.obs_size + self.message_bits + self.n_agent_ids;
        if !self.recurrent {
            return ANet {
                mlp: MlpConfig::new(d_input, self.hidden.clone(), self.n_actions).init(device),
                gru: None,
                n_agent_ids: self.n_agent_ids,
            };
        }
        assert!(
            !self.hidden.is_empty(),
            "a recurrent A-Net needs at least one hidden size"
        );
        let (first, last) = (self.hidden[0], self.hidden[self.hidden.len() - 1]);
        let gru = std::iter::once(first)
            .chain(self.hidden.iter().copied())
            .collect::<Vec<_>>()
            .windows(2)
            .map(|w| GruConfig::new(w[0], w[1], true).init(device))
            .collect();
        ANet {
            mlp: Mlp {
                layers: vec![
                    LinearConfig::new(d_input, first).init(device),
                    LinearConfig::new(last, self.n_actions).init(device),
                ],
                activation: Relu::new(),
            },
            gru: Some(gru),
            n_agent_ids: self.n_agent_ids,
        }
    }
}

/// Own observation + received messages → one output per action.
///
/// An MLP by default. Recurrent (the original DIAL's agent, Foerster et al. 2016): the input x
/// is embedded, e = W_e x + b_e (one linear map of the concatenation is the sum of the
/// original's per-input embeddings), passed through the GRU layers, and read out, Q = W_o h +
/// b_o. Every call is one step from the zero state h₀ = 0, where a GRU layer computes
/// h = (1 − z) ⊙ n with z = σ(W_z e + b_z), n = tanh(W_n e + b_n + r ⊙ b_hn) and r = σ(W_r e +
/// b_r): the one step of an episode of the matrix games, whose previous-action input is
/// always "no action yet" (a constant, which the biases hold).
#[derive(Module, Debug)]
pub struct ANet {
    pub(crate) mlp: Mlp,
    /// The GRU layers of a recurrent A-Net (`mlp` then holds its embedding and output layers).
    gru: Option<Vec<Gru>>,
    n_agent_ids: usize,
}

impl ANet {
    /// # Shapes
    /// - `obs`: `[batch, obs_size]`
    /// - `messages`: `[batch, message_bits]` (the received messages, concatenated in the
    ///   environment's link order; may have 0 columns)
    /// - output: `[batch, n_actions]`
    pub fn forward(&self, obs: Tensor<2>, messages: Tensor<2>) -> Tensor<2> {
        self.after_first(self.mlp.first(concat_messages(obs, messages)))
    }

    /// The network's MLP: all of it for the MLP A-Net; the embedding and output layers of the
    /// recurrent one (e.g. to stack into a [`crate::population::PopulationMlp`]).
    pub fn mlp(&self) -> &Mlp {
        &self.mlp
    }

    /// The recurrent A-Net's GRU layers (e.g. to stack into
    /// [`crate::population::PopulationGru`]s); None for the MLP A-Net.
    pub fn gru(&self) -> Option<&[Gru]> {
        self.gru.as_deref()
    }

    /// This recurrent A-Net with `gru` in place of its GRU layers (e.g. a population member's,
    /// given back by [`crate::population::PopulationGru::member`]).
    ///
    /// # Panics
    /// If this A-Net is not recurrent, or `gru`'s layers are not its layers' shapes.
    pub fn with_gru(self, gru: Vec<Gru>) -> Self {
        let shapes = |layers: &[Gru]| -> Vec<_> {
            layers
                .iter()
                .map(|g| (g.update_gate.input_transform.weight.dims(), g.d_hidden))
                .collect()
        };
        let own = self.gru.as_deref().expect("with_gru on a recurrent A-Net");
        assert_eq!(
            shapes(own),
            shapes(&gru),
            "GRU layers of other shapes than the network's"
        );
        Self {
            gru: Some(gru),
            ..self
        }
    }

    /// This A-Net with `mlp` in place of its own (e.g. a population member's, given back by
    /// [`crate::population::PopulationMlp::member`]), its configuration and any GRU layers kept.
    ///
    /// # Panics
    /// If `mlp`'s layer shapes are not this network's.
    pub fn with_mlp(self, mlp: Mlp) -> Self {
        assert_same_layers(&self.mlp, &mlp);
        Self { mlp, ..self }
    }

    /// Whether this is the recurrent (GRU) A-Net.
    pub fn is_recurrent(&self) -> bool {
        self.gru.is_some()
    }

    /// Everything after the first layer's pre-activation output `h`.
    fn after_first(&self, h: Tensor<2>) -> Tensor<2> {
        let Some(gru) = &self.gru else {
            return self.mlp.forward_after_first(h);
        };
        let h = gru.iter().fold(h, |h, layer| {
            let (rows, tracked) = (h.dims()[0], h.is_tracked());
            let h = layer.forward(h.unsqueeze_dim(1), None).squeeze_dim(1);
            // Counted after the step: reading a lazy parameter draws it, and Burn's Gru draws its
            // own in its own order.
            count_gru_step(rows, tracked, layer);
            h
        });
        crate::flops::count(&h, &self.mlp.layers[1].weight.val());
        self.mlp.layers[1].forward(h)
    }

    /// `forward` of a one-hot observation given by its index: `rest` holds any observation
    /// columns after the one-hot block (e.g. an appended agent index), then come `messages`;
    /// see [`crate::agents::Mlp::forward_one_hot`].
    ///
    /// # Shapes
    /// - `index`: `[batch]` in `0..n_one_hot`; `rest`: `[batch, obs_size − n_one_hot]` or `None`
    /// - `messages`: `[batch, message_bits]`; output: `[batch, n_actions]`
    pub fn forward_one_hot(
        &self,
        index: Tensor<1, Int>,
        n_one_hot: usize,
        rest: Option<Tensor<2>>,
        messages: Tensor<2>,
    ) -> Tensor<2> {
        let rest = match rest {
            Some(r) => concat_messages(r, messages),
            None => messages,
        };
        self.after_first(self.mlp.first_one_hot(index, n_one_hot, Some(rest)))
    }

    /// The outputs of agent `index` of a parameter-sharing group (one-hot index appended when
    /// configured with `n_agent_ids > 0`).
    pub fn forward_for_agent(
        &self,
        obs: Tensor<2>,
        messages: Tensor<2>,
        index: usize,
    ) -> Tensor<2> {
        let input = concat_messages(obs, messages);
        let input = if self.n_agent_ids > 0 {
            with_agent_index(input, index, self.n_agent_ids)
        } else {
            input
        };
        self.after_first(self.mlp.first(input))
    }
}

/// The matrix products of one step of Burn's `Gru` from h₀ = 0 on an input of `rows` rows
/// (`input_tracked`: in the autodiff graph): each gate's x W_x and h₀ W_h (h₀ a constant, so
/// only ∂W_h's product is in the graph).
fn count_gru_step(rows: usize, input_tracked: bool, layer: &Gru) {
    for gate in [&layer.update_gate, &layer.reset_gate, &layer.new_gate] {
        for (w, x_tracked) in [
            (gate.input_transform.weight.val(), input_tracked),
            (gate.hidden_transform.weight.val(), false),
        ] {
            let [d_in, d_out] = w.dims();
            crate::flops::count_product(rows, d_in, d_out, x_tracked, w.is_tracked());
        }
    }
}

/// `[obs, messages]` along the feature axis (messages may have no columns).
fn concat_messages(obs: Tensor<2>, messages: Tensor<2>) -> Tensor<2> {
    if messages.dims()[1] == 0 {
        obs
    } else {
        Tensor::cat(vec![obs, messages], 1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::activation::{sigmoid, tanh};

    fn values(t: Tensor<2>) -> Vec<f32> {
        t.into_data().try_into_vec_as::<f32>().unwrap()
    }

    #[test]
    fn a_recurrent_anet_is_one_gru_step_from_the_zero_state() {
        let device = crate::device::default_cpu_device();
        let anet = ANetConfig::new(4, 3, 2)
            .with_hidden(vec![5])
            .with_recurrent(true)
            .init(&device);
        assert!(anet.is_recurrent());
        let obs = Tensor::<2>::from_floats([[1.0, 0.0, 0.5, -1.0], [0.0, 2.0, 0.0, 1.0]], &device);
        let msg = Tensor::<2>::from_floats([[1.0, 0.0, 1.0], [0.0, 0.0, 1.0]], &device);
        let got = values(anet.forward(obs.clone(), msg.clone()));
        // By hand: e = W_e x + b_e; z, r = σ(W e + b_in + b_hid); n = tanh(W_n e + b_n + r ⊙
        // b_hn); h = (1 − z) ⊙ n; Q = W_o h + b_o.
        let x = Tensor::cat(vec![obs, msg], 1);
        let e = anet.mlp.layers[0].forward(x);
        let gru = &anet.gru.as_ref().unwrap()[0];
        let gate = |g: &burn::nn::GateController| {
            let hid_bias = g
                .hidden_transform
                .bias
                .as_ref()
                .unwrap()
                .val()
                .unsqueeze_dim(0);
            (g.input_transform.forward(e.clone()), hid_bias)
        };
        let (zi, zh) = gate(&gru.update_gate);
        let (ri, rh) = gate(&gru.reset_gate);
        let (ni, nh) = gate(&gru.new_gate);
        let z = sigmoid(zi + zh);
        let r = sigmoid(ri + rh);
        let n = tanh(ni + r * nh);
        let h = z.neg().add_scalar(1.0) * n;
        let expected = values(anet.mlp.layers[1].forward(h));
        assert_eq!(got.len(), 4);
        for (a, b) in got.iter().zip(&expected) {
            assert!((a - b).abs() < 1e-6, "{a} vs {b}");
        }
    }

    #[test]
    fn a_recurrent_anet_reads_one_hot_observations_like_dense_ones() {
        let device = crate::device::default_cpu_device();
        let anet = ANetConfig::new(3, 2, 2)
            .with_hidden(vec![6, 4])
            .with_recurrent(true)
            .init(&device);
        let dense = Tensor::<2>::from_floats([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], &device);
        let msg = Tensor::<2>::from_floats([[1.0, 0.0], [0.0, 1.0]], &device);
        let index = Tensor::<1, Int>::from_ints([1, 2], &device);
        let a = values(anet.forward(dense, msg.clone()));
        let b = values(anet.forward_one_hot(index, 3, None, msg));
        for (a, b) in a.iter().zip(&b) {
            assert!((a - b).abs() < 1e-6, "{a} vs {b}");
        }
    }
}
