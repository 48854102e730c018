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
