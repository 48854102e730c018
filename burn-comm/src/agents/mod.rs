//! Communication agents as Burn modules: the C-Net (observation → message logits) and the A-Net
//! (observation + received messages → Q-values or action logits), kept separate as in the paper
//! (the C-Net does not see incoming messages).
//!
//! Parameter sharing among identical agents is one module used for all of them, optionally with
//! a one-hot agent index appended to the input (`n_agent_ids` in the configs,
//! [`with_agent_index`]); agents with different roles get separate modules.

mod anet;
mod cnet;
mod mlp;

pub use anet::{ANet, ANetConfig};
pub use cnet::{CNet, CNetConfig};
pub use mlp::{Mlp, MlpConfig};

use burn::tensor::Tensor;

/// Appends the one-hot of `index` among `n_agents` to every row of `input`.
///
/// # Shapes
/// - `input`: `[batch, d]`; output: `[batch, d + n_agents]`
///
/// # Panics
/// If `index >= n_agents`.
pub fn with_agent_index(input: Tensor<2>, index: usize, n_agents: usize) -> Tensor<2> {
    assert!(
        index < n_agents,
        "agent index {index} out of range for {n_agents} agents"
    );
    let [batch, _] = input.dims();
    let options =
        burn::tensor::TensorCreationOptions::new(input.device()).with_dtype(input.dtype());
    let mut ids = Tensor::<2>::zeros([batch, n_agents], options);
    ids = ids.slice_assign(
        [0..batch, index..index + 1],
        Tensor::ones([batch, 1], (&input.device(), input.dtype())),
    );
    Tensor::cat(vec![input, ids], 1)
}

/// Panics unless `b` has `a`'s layers: the same number, each of the same weight shape and
/// with a bias where `a` has one.
fn assert_same_layers(a: &Mlp, b: &Mlp) {
    let shapes = |m: &Mlp| -> Vec<_> {
        m.layers
            .iter()
            .map(|l| (l.weight.dims(), l.bias.is_some()))
            .collect()
    };
    assert_eq!(
        shapes(a),
        shapes(b),
        "an MLP with other layers (shape, bias) than the network's"
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{DiscretizerConfig, Method, Mode};
    use burn::tensor::{DType, Device, TensorData};

    fn device() -> Device {
        crate::device::default_cpu_device()
    }

    fn values(t: Tensor<2>) -> Vec<f32> {
        t.into_data().try_into_vec_as::<f32>().unwrap()
    }

    #[test]
    fn agent_index_is_appended_as_one_hot() {
        let x = Tensor::<2>::from_floats([[5.0, 6.0], [7.0, 8.0]], &device());
        assert_eq!(
            values(with_agent_index(x, 1, 3)),
            [5.0, 6.0, 0.0, 1.0, 0.0, 7.0, 8.0, 0.0, 1.0, 0.0]
        );
    }

    #[test]
    fn nets_have_the_configured_shapes_and_defaults() {
        let d = device();
        let c = CNetConfig::new(4, 2).init(&d);
        assert_eq!(CNetConfig::new(4, 2).hidden, vec![64]);
        assert_eq!(ANetConfig::new(4, 4, 2).hidden, vec![128, 128]);
        let obs = Tensor::<2>::zeros([7, 4], &d);
        assert_eq!(c.forward(obs.clone()).dims(), [7, 2]);
        let shared = CNetConfig::new(4, 3).with_n_agent_ids(5).init(&d);
        assert_eq!(shared.forward_for_agent(obs.clone(), 4).dims(), [7, 3]);
        let a = ANetConfig::new(4, 6, 2).init(&d);
        assert_eq!(
            a.forward(obs.clone(), Tensor::zeros([7, 6], &d)).dims(),
            [7, 2]
        );
        // A receiver of nothing (e.g. a speaker's own A-Net) takes zero message columns.
        let silent = ANetConfig::new(4, 0, 5).init(&d);
        assert_eq!(
            silent.forward(obs, Tensor::zeros([7, 0], &d)).dims(),
            [7, 5]
        );
    }

    #[test]
    fn a_one_hot_index_gives_the_outputs_and_gradients_of_the_one_hot_observation() {
        use burn::module::{Module, ModuleVisitor, Param};
        use burn::tensor::Int;
        let d = device().autodiff();
        d.seed(3);
        let (m, extra, bits) = (6, 2, 3);
        let cnet = CNetConfig::new(m + extra, bits).init(&d);
        let anet = ANetConfig::new(m + extra, bits, 4).init(&d);
        let index = [4i64, 0, 5, 4];
        let rows = index.len();
        let mut dense = vec![0f32; rows * (m + extra)];
        let mut rest = Vec::new();
        for (r, &i) in index.iter().enumerate() {
            dense[r * (m + extra) + i as usize] = 1.0;
            for k in 0..extra {
                let v = 0.5 - r as f32 + k as f32;
                dense[r * (m + extra) + m + k] = v;
                rest.push(v);
            }
        }
        let dense = Tensor::<2>::from_data(TensorData::new(dense, [rows, m + extra]), &d);
        let rest = Tensor::<2>::from_data(TensorData::new(rest, [rows, extra]), &d);
        let idx = Tensor::<1, Int>::from_data(TensorData::new(index.to_vec(), [rows]), &d);
        let msgs = Tensor::<2>::from_floats(
            [
                [1.0, 0.0, 1.0],
                [0.0, 0.0, 1.0],
                [1.0, 1.0, 0.0],
                [0.0, 1.0, 0.0],
            ],
            &d,
        );
        let via_dense = anet.forward(dense.clone(), msgs.clone()).sum() + cnet.forward(dense).sum();
        let via_index = anet
            .forward_one_hot(idx.clone(), m, Some(rest.clone()), msgs)
            .sum()
            + cnet.forward_one_hot(idx, m, Some(rest)).sum();
        struct Grads<'a>(&'a burn::tensor::Gradients, Vec<f32>);
        impl ModuleVisitor for Grads<'_> {
            fn visit_float<const D: usize>(&mut self, p: &Param<Tensor<D>>) {
                let g = p
                    .val()
                    .grad(self.0)
                    .expect("every parameter gets a gradient");
                self.1
                    .extend(g.into_data().try_into_vec_as::<f32>().unwrap());
            }
        }
        let (a, b) = (
            via_dense.clone().into_scalar::<f32>(),
            via_index.clone().into_scalar::<f32>(),
        );
        assert!((a - b).abs() <= 1e-5 * a.abs().max(1.0), "{a} vs {b}");
        let (ga, gb) = (via_dense.backward(), via_index.backward());
        let (mut va, mut vb) = (Grads(&ga, Vec::new()), Grads(&gb, Vec::new()));
        anet.visit(&mut va);
        cnet.visit(&mut va);
        anet.visit(&mut vb);
        cnet.visit(&mut vb);
        assert_eq!(va.1.len(), vb.1.len());
        for (x, y) in va.1.iter().zip(&vb.1) {
            assert!(
                (x - y).abs() <= 1e-5 * x.abs().max(1.0),
                "gradient {x} vs {y}"
            );
        }
        assert!(va.1.iter().any(|g| *g != 0.0));
    }

    /// loss(θ) = Σ w ⊙ ANet(obs_r, DRU(CNet_θ(obs_s), n)) at fixed noise n.
    fn dial_loss(cnet: &CNet, anet: &ANet, d: &Device) -> Tensor<1> {
        let obs_s = Tensor::<2>::from_floats([[1.0, 0.0, 0.5, -1.0], [0.0, 1.0, -0.5, 2.0]], d);
        let obs_r = Tensor::<2>::from_floats([[0.3, -0.2], [0.1, 0.4]], d);
        let noise = Tensor::<2>::from_floats([[0.4, -1.3], [0.9, 0.2]], d);
        let w = Tensor::<2>::from_floats([[1.0, -2.0, 0.5], [0.25, 1.5, -1.0]], d);
        let dru = DiscretizerConfig::new(Method::Dru).init();
        let m = dru.forward_with_noise(cnet.forward(obs_s), noise, Mode::Train);
        (anet.forward(obs_r, m) * w).sum()
    }

    #[test]
    fn receiver_loss_flows_into_the_sender_c_net_as_finite_differences_say() {
        let d = device().autodiff();
        d.seed(0);
        let cnet = CNetConfig::new(4, 2).with_hidden(vec![8]).init(&d);
        let anet = ANetConfig::new(2, 2, 3).with_hidden(vec![8]).init(&d);
        let grads = dial_loss(&cnet, &anet, &d).backward();
        let w0 = cnet.mlp.layers[0].weight.val();
        let g = w0
            .grad(&grads)
            .expect("the C-Net gets a gradient through the channel");
        let g = g.into_data().try_into_vec_as::<f32>().unwrap();
        // Central differences on three weights of the first C-Net layer, in f64 arithmetic
        // over the f32 network: perturb, rebuild the layer, re-evaluate.
        let base = w0.detach().into_data().try_into_vec_as::<f32>().unwrap();
        let [rows, cols] = cnet.mlp.layers[0].weight.val().dims();
        for k in [0, 5, 17] {
            let eps = 1e-2f32;
            let eval = |delta: f32| -> f64 {
                let mut w = base.clone();
                w[k] += delta;
                let mut c = cnet.clone();
                c.mlp.layers[0].weight = burn::module::Param::from_tensor(Tensor::from_data(
                    TensorData::new(w, [rows, cols]),
                    (&d, DType::F32),
                ));
                dial_loss(&c, &anet, &d).into_scalar::<f32>() as f64
            };
            let numeric = (eval(eps) - eval(-eps)) / (2.0 * eps as f64);
            assert!(
                (numeric - g[k] as f64).abs() <= 2e-3 + 2e-2 * numeric.abs(),
                "weight {k}: finite differences {numeric}, autodiff {}",
                g[k]
            );
        }
    }

    #[test]
    fn cutting_the_channel_leaves_the_c_net_without_gradient() {
        let d = device().autodiff();
        let cnet = CNetConfig::new(4, 2).init(&d);
        let anet = ANetConfig::new(2, 2, 3).init(&d);
        let obs_s = Tensor::<2>::ones([3, 4], &d);
        let dru = DiscretizerConfig::new(Method::StDru).init();
        let m = dru.forward(cnet.forward(obs_s), Mode::Train).detach();
        let grads = anet.forward(Tensor::ones([3, 2], &d), m).sum().backward();
        assert!(cnet.mlp.layers[0].weight.val().grad(&grads).is_none());
        assert!(anet.mlp.layers[0].weight.val().grad(&grads).is_some());
    }
}
