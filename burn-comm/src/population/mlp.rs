//! P multilayer perceptrons evaluated as one batched computation.

use burn::module::Module;
use burn::nn::Relu;
use burn::tensor::{Int, Tensor};

use super::PopulationLinear;
use crate::agents::Mlp;

/// y_p = W_{p,L} · ReLU(… ReLU(W_{p,1} x_p + b_{p,1}) …) + b_{p,L} for every member p: the
/// [`Mlp`] of each member, layer by layer as one batched matmul per layer.
///
/// # Shapes
/// - `forward`: `[P, batch, d_input]` → `[P, batch, d_output]`
#[derive(Module, Debug)]
pub struct PopulationMlp {
    /// The layers, each holding all members' weights.
    pub layers: Vec<PopulationLinear>,
    activation: Relu,
}

impl PopulationMlp {
    /// Stacks the members' parameters, layer by layer (copies).
    ///
    /// # Panics
    /// If `members` is empty or their layer shapes differ.
    pub fn from_members(members: &[Mlp]) -> Self {
        assert!(
            !members.is_empty(),
            "a population needs at least one member"
        );
        let n_layers = members[0].layers.len();
        assert!(
            members.iter().all(|m| m.layers.len() == n_layers),
            "every member of a population has the same layers"
        );
        let layers = (0..n_layers)
            .map(|l| {
                let layer: Vec<_> = members.iter().map(|m| m.layers[l].clone()).collect();
                PopulationLinear::from_members(&layer)
            })
            .collect();
        Self {
            layers,
            activation: Relu::new(),
        }
    }

    /// P, the number of members.
    pub fn n_members(&self) -> usize {
        self.layers[0].n_members()
    }

    /// Member `p` as an [`Mlp`] of its own (a copy, with fresh parameter ids).
    ///
    /// # Panics
    /// If `p >= self.n_members()`.
    pub fn member(&self, p: usize) -> Mlp {
        Mlp {
            layers: self.layers.iter().map(|l| l.member(p)).collect(),
            activation: Relu::new(),
        }
    }

    /// # Shapes
    /// - `x`: `[P, batch, d_input]`; output: `[P, batch, d_output]`
    pub fn forward(&self, x: Tensor<3>) -> Tensor<3> {
        self.forward_after_first(self.first(x))
    }

    /// The first layer's pre-activation output, x W_{p,1} + b_{p,1} (a recurrent A-Net's
    /// embedding).
    ///
    /// # Shapes
    /// - `x`: `[P, batch, d_input]`; output: `[P, batch, d_hidden_1]`
    pub fn first(&self, x: Tensor<3>) -> Tensor<3> {
        self.layers[0].forward(x)
    }

    /// [`Mlp::forward_one_hot`] for every member: `forward([one_hot(index, n_one_hot), rest])`
    /// with the one-hot block's product looked up as rows of each member's first-layer weights
    /// (member p's row `index[p, b]` of W_{p,1}).
    ///
    /// # Shapes
    /// - `index`: `[P, batch]`, each in `0..n_one_hot`
    /// - `rest`: `[P, batch, d_input − n_one_hot]`, or `None` when there are no other columns
    /// - output: `[P, batch, d_output]`
    pub fn forward_one_hot(
        &self,
        index: Tensor<2, Int>,
        n_one_hot: usize,
        rest: Option<Tensor<3>>,
    ) -> Tensor<3> {
        self.forward_after_first(self.first_one_hot(index, n_one_hot, rest))
    }

    /// [`PopulationMlp::first`] of `[one_hot(index, n_one_hot), rest]`, the one-hot block's
    /// product looked up (see [`PopulationMlp::forward_one_hot`]).
    ///
    /// # Shapes
    /// As [`PopulationMlp::forward_one_hot`], output `[P, batch, d_hidden_1]`.
    pub fn first_one_hot(
        &self,
        index: Tensor<2, Int>,
        n_one_hot: usize,
        rest: Option<Tensor<3>>,
    ) -> Tensor<3> {
        let first = &self.layers[0];
        let w = first.weight.val();
        let [n_members, d_in, d_out] = w.dims();
        let [_, batch] = index.dims();
        // Member p's rows of the one-hot block sit at p · n_one_hot + index in the flattened
        // [P · n_one_hot, d_out] weights.
        let offsets = Tensor::<1, Int>::arange(0..n_members as i64, &index.device())
            .mul_scalar(n_one_hot as i64)
            .reshape([n_members, 1]);
        let rows = (index + offsets).reshape([n_members * batch]);
        let table = w
            .clone()
            .slice([0..n_members, 0..n_one_hot, 0..d_out])
            .reshape([n_members * n_one_hot, d_out]);
        let mut h = table.select(0, rows).reshape([n_members, batch, d_out]);
        if let Some(rest) = rest.filter(|r| r.dims()[2] > 0) {
            let w = w.slice([0..n_members, n_one_hot..d_in, 0..d_out]);
            crate::flops::count(&rest, &w);
            h = h + rest.matmul(w);
        }
        if let Some(b) = &first.bias {
            h = h + b.val();
        }
        h
    }

    /// The layers after the first, given the first layer's pre-activation output `h`:
    /// W_{p,L} · ReLU(… ReLU(h) …) + b_{p,L}.
    pub fn forward_after_first(&self, h: Tensor<3>) -> Tensor<3> {
        self.layers[1..]
            .iter()
            .fold(h, |h, layer| layer.forward(self.activation.forward(h)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::agents::MlpConfig;
    use crate::population::test_util::{assert_close, device, values};
    use burn::tensor::{Device, Distribution};

    fn members(d: &Device, n: usize) -> Vec<Mlp> {
        (0..n)
            .map(|p| {
                d.seed(100 + p as u64);
                MlpConfig::new(6, vec![16, 8], 3).init(d)
            })
            .collect()
    }

    #[test]
    fn members_round_trip_bit_for_bit() {
        let d = device();
        let ms = members(&d, 3);
        let pop = PopulationMlp::from_members(&ms);
        assert_eq!(pop.n_members(), 3);
        for (p, m) in ms.iter().enumerate() {
            let back = pop.member(p);
            for (a, b) in back.layers.iter().zip(&m.layers) {
                assert_eq!(values(a.weight.val()), values(b.weight.val()));
                assert_eq!(
                    values(a.bias.as_ref().unwrap().val()),
                    values(b.bias.as_ref().unwrap().val())
                );
            }
        }
    }

    #[test]
    fn each_member_computes_its_own_mlp_and_gets_its_own_gradient() {
        let d = device();
        let ms = members(&d, 3);
        let pop = PopulationMlp::from_members(&ms);
        d.seed(7);
        let x: Tensor<3> = Tensor::random([3, 64, 6], Distribution::Normal(0.0, 1.0), &d);
        let target: Tensor<3> = Tensor::random([3, 64, 3], Distribution::Normal(0.0, 1.0), &d);
        // Σ_p mean((y_p − t_p)²): member p's slice of the gradient is its own loss's gradient.
        let y = pop.forward(x.clone());
        let loss = (y.clone() - target.clone())
            .square()
            .mean_dim(2)
            .mean_dim(1)
            .sum();
        let grads = loss.backward();
        for (p, m) in ms.iter().enumerate() {
            let xp = x.clone().slice(p..p + 1).squeeze_dim::<2>(0);
            let tp = target.clone().slice(p..p + 1).squeeze_dim::<2>(0);
            let yp = m.forward(xp);
            assert_close(
                &values(y.clone().slice(p..p + 1).squeeze_dim::<2>(0)),
                &values(yp.clone()),
                &format!("member {p}'s output"),
            );
            let single = (yp - tp).square().mean().backward();
            for (l, (pl, ml)) in pop.layers.iter().zip(&m.layers).enumerate() {
                let gp = pl.weight.val().grad(&grads).unwrap();
                let gm = ml.weight.val().grad(&single).unwrap();
                assert_close(
                    &values(gp.slice(p..p + 1).squeeze_dim::<2>(0)),
                    &values(gm),
                    &format!("member {p}'s layer {l} weight gradient"),
                );
                let gp = pl.bias.as_ref().unwrap().val().grad(&grads).unwrap();
                let gm = ml.bias.as_ref().unwrap().val().grad(&single).unwrap();
                assert_close(
                    &values(gp.slice(p..p + 1).reshape([gm.dims()[0]])),
                    &values(gm),
                    &format!("member {p}'s layer {l} bias gradient"),
                );
            }
        }
    }

    #[test]
    fn the_one_hot_lookup_is_each_members_own_lookup() {
        use burn::tensor::{Int, TensorData};
        let d = device();
        // Observations of a one-hot block of 4 and 2 other columns: d_input = 6.
        let ms = members(&d, 3);
        let pop = PopulationMlp::from_members(&ms);
        let index: Vec<i64> = (0..3 * 5).map(|i| (i * 7 % 4) as i64).collect();
        let idx = Tensor::<2, Int>::from_data(TensorData::new(index.clone(), [3, 5]), &d);
        d.seed(3);
        let rest: Tensor<3> = Tensor::random([3, 5, 2], Distribution::Normal(0.0, 1.0), &d);
        let y = pop.forward_one_hot(idx, 4, Some(rest.clone()));
        let grads = y.clone().square().sum().backward();
        for (p, m) in ms.iter().enumerate() {
            let ip = Tensor::<1, Int>::from_data(
                TensorData::new(index[p * 5..(p + 1) * 5].to_vec(), [5]),
                &d,
            );
            let rp = rest.clone().slice(p..p + 1).squeeze_dim::<2>(0);
            let yp = m.forward_one_hot(ip, 4, Some(rp));
            assert_close(
                &values(y.clone().slice(p..p + 1).squeeze_dim::<2>(0)),
                &values(yp.clone()),
                &format!("member {p}'s output"),
            );
            let single = yp.square().sum().backward();
            let gp = pop.layers[0].weight.val().grad(&grads).unwrap();
            let gm = m.layers[0].weight.val().grad(&single).unwrap();
            assert_close(
                &values(gp.slice(p..p + 1).squeeze_dim::<2>(0)),
                &values(gm),
                &format!("member {p}'s first-layer weight gradient"),
            );
        }
    }

    #[test]
    fn a_member_is_unaffected_by_the_others_parameters() {
        let d = device();
        let mut ms = members(&d, 3);
        d.seed(9);
        let x: Tensor<3> = Tensor::random([3, 4, 6], Distribution::Normal(0.0, 1.0), &d);
        let before = values(PopulationMlp::from_members(&ms).forward(x.clone()));
        ms[1] = MlpConfig::new(6, vec![16, 8], 3).init(&d);
        let after = values(PopulationMlp::from_members(&ms).forward(x));
        let member = |v: &[f32], p: usize| v[p * 12..(p + 1) * 12].to_vec();
        assert_eq!(member(&before, 0), member(&after, 0));
        assert_eq!(member(&before, 2), member(&after, 2));
        assert_ne!(member(&before, 1), member(&after, 1));
    }
}
