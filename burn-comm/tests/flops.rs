//! The matrix-product FLOP counter (`burn_comm::flops`) against the count by hand. One test:
//! the counter is one per process, and this file's process runs nothing else.

use burn::module::Module;
use burn::tensor::{Distribution, Tensor};
use burn_comm::ANetConfig;
use burn_comm::agents::MlpConfig;
use burn_comm::flops::{matmul_flops, reset_matmul_flops};
use burn_comm::population::{PopulationGru, PopulationMlp};

#[test]
fn products_count_forward_and_the_backward_the_graph_tracks() {
    let device = burn_comm::device::default_cpu_device().autodiff();
    let mlp = MlpConfig::new(11, vec![64], 3).init(&device);
    let rows = 32u64;
    let x = Tensor::<2>::random([32, 11], Distribution::Default, &device);
    let (first, second) = (2 * rows * 11 * 64, 2 * rows * 64 * 3);

    // Training: the first layer's input (observations) is not in the graph: forward + ∂W; the
    // second's is: forward + ∂W + ∂x.
    reset_matmul_flops();
    let y = mlp.forward(x.clone());
    assert_eq!(matmul_flops(), 2 * first + 3 * second);
    let _ = y.sum().backward();

    // Messages in the input put the first layer's ∂x in the graph too.
    reset_matmul_flops();
    let _ = mlp.forward(x.clone().require_grad());
    assert_eq!(matmul_flops(), 3 * first + 3 * second);

    // Without autodiff (a target network, an evaluation): the forward pass only.
    reset_matmul_flops();
    let _ = mlp.valid().forward(x.clone().inner());
    assert_eq!(matmul_flops(), first + second);

    // A population of 3 counts every member's rows.
    let population = PopulationMlp::from_members(&[mlp.clone(), mlp.clone(), mlp]);
    reset_matmul_flops();
    let _ = population.forward(Tensor::<3>::random(
        [3, 32, 11],
        Distribution::Default,
        &device,
    ));
    assert_eq!(matmul_flops(), 3 * (2 * first + 3 * second));

    // One-hot rows are looked up, not multiplied: the 6 columns after them are.
    let mlp = MlpConfig::new(256 + 6, vec![64], 3).init(&device);
    let index = Tensor::<1, burn::tensor::Int>::zeros([32], &device);
    let rest = Tensor::<2>::random([32, 6], Distribution::Default, &device);
    reset_matmul_flops();
    let _ = mlp.forward_one_hot(index, 256, Some(rest));
    assert_eq!(matmul_flops(), 2 * (2 * rows * 6 * 64) + 3 * second);

    // A recurrent A-Net: embedding (input not in the graph), each GRU gate's x W_x (x in the
    // graph) and h₀ W_h (h₀ = 0 a constant: forward + ∂W), output layer; its population alike.
    let anet = ANetConfig::new(11, 0, 3)
        .with_hidden(vec![16])
        .with_recurrent(true)
        .init(&device);
    let (embed, gate, out) = (2 * rows * 11 * 16, 2 * rows * 16 * 16, 2 * rows * 16 * 3);
    let single = 2 * embed + 3 * (3 * gate) + 3 * (2 * gate) + 3 * out;
    let none = Tensor::<2>::zeros([32, 0], &device);
    reset_matmul_flops();
    let _ = anet.forward(x.clone(), none);
    assert_eq!(matmul_flops(), single);
    let mlp = PopulationMlp::from_members(&[anet.mlp().clone(), anet.mlp().clone()]);
    let gru = PopulationGru::from_members(&[
        anet.gru().unwrap()[0].clone(),
        anet.gru().unwrap()[0].clone(),
    ]);
    reset_matmul_flops();
    let h = mlp.first(Tensor::<3>::random(
        [2, 32, 11],
        Distribution::Default,
        &device,
    ));
    let _ = mlp.layers[1].forward(gru.step(h, None));
    assert_eq!(matmul_flops(), 2 * single);
}
