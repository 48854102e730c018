//! The C-Net: an agent's communication network.

use burn::config::Config;
use burn::module::Module;
use burn::tensor::{Device, Int, Tensor};

use super::mlp::{Mlp, MlpConfig};
use super::{assert_same_layers, with_agent_index};

/// Configuration of a [`CNet`].
#[derive(Config, Debug)]
pub struct CNetConfig {
    /// Size of the agent's (physical) observation.
    pub obs_size: usize,
    /// B, message bits: one logit per bit, the input of the discretization unit.
    pub bits: usize,
    /// Hidden layer sizes (the paper's setup: one layer of 64).
    #[config(default = "vec![64]")]
    pub hidden: Vec<usize>,
    /// With parameter sharing, the number of agents whose one-hot index is appended to the
    /// observation (0: no index input).
    #[config(default = 0)]
    pub n_agent_ids: usize,
}

impl CNetConfig {
    /// Builds the network on `device`.
    pub fn init(&self, device: &Device) -> CNet {
        CNet {
            mlp: MlpConfig::new(
                self.obs_size + self.n_agent_ids,
                self.hidden.clone(),
                self.bits,
            )
            .init(device),
            n_agent_ids: self.n_agent_ids,
        }
    }
}

/// Observation → message logits x (one per bit), fed to a [`crate::Discretizer`].
/// It does not see incoming messages.
#[derive(Module, Debug)]
pub struct CNet {
    pub(crate) mlp: Mlp,
    n_agent_ids: usize,
}

impl CNet {
    /// The network's MLP (e.g. to stack into a [`crate::population::PopulationMlp`]).
    pub fn mlp(&self) -> &Mlp {
        &self.mlp
    }

    /// This C-Net with `mlp` in place of its own (e.g. a population member's, given back by
    /// [`crate::population::PopulationMlp::member`]), its configuration kept.
    ///
    /// # Panics
    /// If `mlp`'s layer shapes are not this network's.
    pub fn with_mlp(self, mlp: Mlp) -> Self {
        assert_same_layers(&self.mlp, &mlp);
        Self { mlp, ..self }
    }

    /// # Shapes
    /// - `obs`: `[batch, obs_size (+ n_agent_ids if the caller appended the index)]`
    /// - output: `[batch, bits]`
    pub fn forward(&self, obs: Tensor<2>) -> Tensor<2> {
        self.mlp.forward(obs)
    }

    /// `forward` of a one-hot observation given by its index (`rest`: any columns after the
    /// one-hot block, such as an appended agent index); see [`crate::agents::Mlp::forward_one_hot`].
    ///
    /// # Shapes
    /// - `index`: `[batch]` in `0..n_one_hot`; `rest`: `[batch, obs_size − n_one_hot]`
    /// - output: `[batch, bits]`
    pub fn forward_one_hot(
        &self,
        index: Tensor<1, Int>,
        n_one_hot: usize,
        rest: Option<Tensor<2>>,
    ) -> Tensor<2> {
        self.mlp.forward_one_hot(index, n_one_hot, rest)
    }

    /// The logits of agent `index` of a parameter-sharing group (the index is appended as a
    /// one-hot when the network was configured with `n_agent_ids > 0`).
    pub fn forward_for_agent(&self, obs: Tensor<2>, index: usize) -> Tensor<2> {
        if self.n_agent_ids > 0 {
            self.forward(with_agent_index(obs, index, self.n_agent_ids))
        } else {
            self.forward(obs)
        }
    }
}
