//! The A-Net: an agent's action network.

use burn::config::Config;
use burn::module::Module;
use burn::tensor::{Device, Int, Tensor};

use super::mlp::{Mlp, MlpConfig};
use super::with_agent_index;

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
}

impl ANetConfig {
    /// Builds the network on `device`.
    pub fn init(&self, device: &Device) -> ANet {
        let d_input = self.obs_size + self.message_bits + self.n_agent_ids;
        ANet {
            mlp: MlpConfig::new(d_input, self.hidden.clone(), self.n_actions).init(device),
            n_agent_ids: self.n_agent_ids,
        }
    }
}

/// Own observation + received messages → one output per action.
#[derive(Module, Debug)]
pub struct ANet {
    pub(crate) mlp: Mlp,
    n_agent_ids: usize,
}

impl ANet {
    /// # Shapes
    /// - `obs`: `[batch, obs_size]`
    /// - `messages`: `[batch, message_bits]` (the received messages, concatenated in the
    ///   environment's link order; may have 0 columns)
    /// - output: `[batch, n_actions]`
    pub fn forward(&self, obs: Tensor<2>, messages: Tensor<2>) -> Tensor<2> {
        self.mlp.forward(concat_messages(obs, messages))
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
        self.mlp.forward_one_hot(index, n_one_hot, Some(rest))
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
        if self.n_agent_ids > 0 {
            self.mlp
                .forward(with_agent_index(input, index, self.n_agent_ids))
        } else {
            self.mlp.forward(input)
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
