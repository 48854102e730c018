//! P A-Nets evaluated as one batched computation: [`crate::ANet`] with a member axis.

use burn::module::Module;
use burn::nn::gru::Gru;
use burn::tensor::{Int, Tensor};

use super::{MemberNet, PopulationGru, PopulationMlp};
use crate::ANet;

/// The A-Nets of P members: an MLP (observation and received messages → one output per
/// action), or DIAL's recurrent A-Net (an embedding, GRU layers stepped once from h₀ = 0, an
/// output layer), every parameter `[P, …]`.
///
/// # Shapes
/// - `forward`: `[P, batch, obs + messages]` → `[P, batch, actions]`
#[derive(Module, Debug)]
pub struct PopulationANet {
    /// The MLP (a recurrent A-Net's embedding and output layers).
    pub mlp: PopulationMlp,
    /// A recurrent A-Net's GRU layers (after `mlp`: the order a member's parameters are
    /// visited in, which its optimizer file follows).
    pub gru: Option<Vec<PopulationGru>>,
}

impl PopulationANet {
    /// Stacks the members' A-Nets (copies).
    ///
    /// # Panics
    /// If `members` is empty, or some are recurrent and others not, or their shapes differ.
    pub fn from_members(members: &[ANet]) -> Self {
        let mlps: Vec<_> = members.iter().map(|m| m.mlp().clone()).collect();
        let grus: Option<Vec<&[Gru]>> = members.iter().map(|m| m.gru()).collect();
        assert!(
            grus.is_some() || members.iter().all(|m| !m.is_recurrent()),
            "a population's members need the same A-Nets (all recurrent or none)"
        );
        let gru = grus.map(|grus| {
            (0..grus[0].len())
                .map(|l| {
                    let layer: Vec<Gru> = grus.iter().map(|g| g[l].clone()).collect();
                    PopulationGru::from_members(&layer)
                })
                .collect()
        });
        Self {
            mlp: PopulationMlp::from_members(&mlps),
            gru,
        }
    }

    /// Member `p` as an [`ANet`]: `template` (a single run's A-Net of the same configuration)
    /// with member p's parameters in place (copies).
    pub fn member(&self, p: usize, template: &ANet) -> ANet {
        let a = template.clone().with_mlp(self.mlp.member(p));
        match &self.gru {
            Some(layers) => a.with_gru(layers.iter().map(|g| g.member(p)).collect()),
            None => a,
        }
    }

    /// P, the number of members.
    pub fn n_members(&self) -> usize {
        self.mlp.n_members()
    }

    /// [`PopulationANet::forward`] from one-hot observations: `index` of each row's 1 among the
    /// first `n_one_hot` columns, `rest` the columns after them (messages included).
    ///
    /// # Shapes
    /// - `index`: `[P, batch]`; `rest`: `[P, batch, rest]`; output: `[P, batch, actions]`
    pub fn forward_one_hot(
        &self,
        index: Tensor<2, Int>,
        n_one_hot: usize,
        rest: Option<Tensor<3>>,
    ) -> Tensor<3> {
        self.after_first(self.mlp.first_one_hot(index, n_one_hot, rest))
    }

    /// Everything after the first layer's pre-activation output `h`.
    fn after_first(&self, h: Tensor<3>) -> Tensor<3> {
        match &self.gru {
            None => self.mlp.forward_after_first(h),
            Some(layers) => {
                let h = layers.iter().fold(h, |h, layer| layer.step(h, None));
                self.mlp.layers[1].forward(h)
            }
        }
    }
}

impl MemberNet for PopulationANet {
    /// Every member's outputs: the observation and its received messages side by side in,
    /// one output per action out.
    fn forward(&self, x: Tensor<3>) -> Tensor<3> {
        self.after_first(self.mlp.first(x))
    }

    fn forward_one_hot(
        &self,
        index: Tensor<2, Int>,
        n_one_hot: usize,
        rest: Option<Tensor<3>>,
    ) -> Tensor<3> {
        PopulationANet::forward_one_hot(self, index, n_one_hot, rest)
    }
}
