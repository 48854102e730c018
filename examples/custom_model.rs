//! Adding a discretization unit to your own Burn model: three lines.
//!
//! A sender sees one of `N_VALUES` objects and sends `BITS` bits through an ST-DRU unit; a
//! receiver reads the bits and guesses the object (a Lewis signalling game). The receiver's
//! cross-entropy loss flows back through the unit into the sender — the DIAL principle.
//!
//! ```text
//! cargo run --release --example custom_model
//! ```

use burn::module::Module;
use burn::nn::loss::CrossEntropyLossConfig;
use burn::nn::{Linear, LinearConfig, Relu};
use burn::optim::{AdamConfig, GradientsParams};
use burn::prelude::*;
use burn::tensor::{Int, TensorData};
use burn_comm::{Discretizer, DiscretizerConfig, Method, Mode};

const N_VALUES: usize = 4;
const BITS: usize = 2;

#[derive(Config, Debug)]
struct SignallingConfig {
    #[config(default = 32)]
    hidden: usize,
    method: Method,
}

#[derive(Module, Debug)]
struct Signalling {
    sender: Linear,
    sender_out: Linear,
    disc: Discretizer, // (1) the unit is a field of the model
    receiver: Linear,
    receiver_out: Linear,
    relu: Relu,
}

impl SignallingConfig {
    fn init(&self, device: &Device) -> Signalling {
        Signalling {
            sender: LinearConfig::new(N_VALUES, self.hidden).init(device),
            sender_out: LinearConfig::new(self.hidden, BITS).init(device),
            disc: DiscretizerConfig::new(self.method).init(), // (2) init it with the model
            receiver: LinearConfig::new(BITS, self.hidden).init(device),
            receiver_out: LinearConfig::new(self.hidden, N_VALUES).init(device),
            relu: Relu::new(),
        }
    }
}

impl Signalling {
    /// # Shapes
    /// - `objects`: `[batch, N_VALUES]` one-hot; output: `[batch, N_VALUES]` logits
    fn forward(&self, objects: Tensor<2>, mode: Mode) -> Tensor<2> {
        let logits = self
            .sender_out
            .forward(self.relu.forward(self.sender.forward(objects)));
        let bits = self.disc.forward(logits, mode); // (3) discretize the message
        self.receiver_out
            .forward(self.relu.forward(self.receiver.forward(bits)))
    }
}

fn batch(device: &Device, step: usize, size: usize) -> (Tensor<2>, Tensor<1, Int>) {
    let labels: Vec<i64> = (0..size)
        .map(|i| ((i * 7 + step * 3) % N_VALUES) as i64)
        .collect();
    let one_hot: Vec<f32> = labels
        .iter()
        .flat_map(|&l| (0..N_VALUES).map(move |v| if v as i64 == l { 1.0 } else { 0.0 }))
        .collect();
    (
        Tensor::from_data(TensorData::new(one_hot, [size, N_VALUES]), device),
        Tensor::from_data(TensorData::new(labels, [size]), device),
    )
}

fn main() {
    let device = burn_comm::device::default_cpu_device().autodiff();
    device.seed(0);
    let mut model = SignallingConfig::new(Method::StDru).init(&device);
    let mut optim = AdamConfig::new().init();
    let loss_fn = CrossEntropyLossConfig::new().init(&device);
    for step in 0..=300 {
        let (objects, labels) = batch(&device, step, 64);
        let loss = loss_fn.forward(model.forward(objects, Mode::Train), labels);
        if step % 50 == 0 {
            let (objects, labels) = batch(&device, step, N_VALUES);
            let guess = model
                .forward(objects, Mode::Eval)
                .argmax(1)
                .squeeze_dim::<1>(1);
            let correct = guess.equal(labels).int().sum().into_scalar::<i64>();
            println!(
                "step {step:>3}  loss {:.4}  eval accuracy {correct}/{N_VALUES}",
                loss.clone().into_scalar::<f32>()
            );
        }
        let grads = GradientsParams::from_grads(loss.backward(), &model);
        model = optim.step(1e-2, model, grads);
    }
}
