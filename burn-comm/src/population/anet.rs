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

    /// One step of a recurrent A-Net whose state runs through the episode (the DIAL paper's
    /// agents): from the embedding e_t (the first layer's output, [`PopulationMlp::first`] or
    /// [`PopulationMlp::first_one_hot`]), GRU layer l steps from its own state,
    /// h_{l,t} = GRU_l(h_{l−1,t}, h_{l,t−1}) with h_{0,t} = e_t and h_{l,−1} = 0 (`state` None),
    /// and Q_t = W_o h_{L,t} + b_o. With `state` None this is [`MemberNet::forward`]'s step.
    ///
    /// # Shapes
    /// - `first`: `[P, batch, d_hidden_1]`; `state`: per GRU layer `[P, batch, d_l]`
    /// - output: Q `[P, batch, actions]` and the layers' new states, `[P, batch, d_l]` each
    ///
    /// # Panics
    /// If the A-Net is not recurrent, or `state` has another number of layers.
    pub fn step_carried(
        &self,
        first: Tensor<3>,
        state: Option<Vec<Tensor<3>>>,
    ) -> (Tensor<3>, Vec<Tensor<3>>) {
        let layers = self
            .gru
            .as_ref()
            .expect("a carried state needs a recurrent A-Net");
        let state: Vec<Option<Tensor<3>>> = match state {
            Some(s) => {
                assert_eq!(s.len(), layers.len(), "one state per GRU layer");
                s.into_iter().map(Some).collect()
            }
            None => vec![None; layers.len()],
        };
        let mut h = first;
        let mut next = Vec::with_capacity(layers.len());
        for (layer, previous) in layers.iter().zip(state) {
            h = layer.step(h, previous);
            next.push(h.clone());
        }
        (self.mlp.layers[1].forward(h), next)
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ANetConfig;
    use crate::population::test_util::{assert_close, device, grads_of, values};
    use burn::tensor::{Device, Distribution};

    fn members(d: &Device, hidden: Vec<usize>) -> Vec<ANet> {
        (0..2)
            .map(|p| {
                d.seed(300 + p);
                ANetConfig::new(4, 3, 2)
                    .with_hidden(hidden.clone())
                    .with_recurrent(true)
                    .init(d)
            })
            .collect()
    }

    #[test]
    fn a_carried_step_from_no_state_is_the_one_step_forward() {
        let d = device();
        let pop = PopulationANet::from_members(&members(&d, vec![6, 5]));
        d.seed(1);
        let x: Tensor<3> = Tensor::random([2, 3, 7], Distribution::Normal(0.0, 1.0), &d);
        let (q, state) = pop.step_carried(pop.mlp.first(x.clone()), None);
        assert_eq!(values(q), values(MemberNet::forward(&pop, x)));
        assert_eq!(
            state.iter().map(|s| s.dims()).collect::<Vec<_>>(),
            [[2, 3, 6], [2, 3, 5]]
        );
    }

    /// Three carried steps of every member are its own network over the sequence: the
    /// embedding, Burn's `Gru::forward` over all three steps from h₀ = 0 (which carries the
    /// state itself), the output layer; outputs and every parameter's gradient.
    #[test]
    fn carried_steps_are_burns_gru_over_the_whole_sequence() {
        let d = device();
        let ms = members(&d, vec![6]);
        let pop = PopulationANet::from_members(&ms);
        d.seed(2);
        let x: Tensor<4> = Tensor::random([2, 3, 4, 7], Distribution::Normal(0.0, 1.0), &d);
        let mut state = None;
        let mut qs = Vec::new();
        for t in 0..3 {
            let xt = x.clone().narrow(1, t, 1).squeeze_dim::<3>(1);
            let (q, next) = pop.step_carried(pop.mlp.first(xt), state);
            qs.push(q);
            state = Some(next);
        }
        let loss = qs
            .iter()
            .map(|q| q.clone().square().sum())
            .reduce(|a, b| a + b)
            .unwrap();
        let pop_grads = grads_of(&pop, &loss.backward());
        for (p, m) in ms.iter().enumerate() {
            // [batch, T, d]: member p's rows, step after step.
            let xp = x
                .clone()
                .narrow(0, p, 1)
                .squeeze_dim::<3>(0)
                .swap_dims(0, 1);
            let e = m.mlp.layers[0].forward(xp);
            let h = m.gru().unwrap()[0].forward(e, None);
            let q = m.mlp.layers[1].forward(h);
            for (t, qt) in qs.iter().enumerate() {
                let want = q.clone().narrow(1, t, 1).squeeze_dim::<2>(1);
                let got = qt.clone().narrow(0, p, 1).squeeze_dim::<2>(0);
                assert_close(
                    &values(got),
                    &values(want),
                    &format!("member {p}, Q at {t}"),
                );
            }
            let single = grads_of(m, &q.square().sum().backward());
            assert_eq!(pop_grads.len(), single.len(), "parameters");
            for (i, (gp, gm)) in pop_grads.iter().zip(&single).enumerate() {
                let n = gm.len();
                let what = format!("member {p}: parameter {i}'s gradient");
                assert_close(&gp[p * n..(p + 1) * n], gm, &what);
            }
        }
    }
}
