//! The recurrent sender: up to `max_len` symbols, each through a unit or REINFORCE.

use burn::config::Config;
use burn::module::{Module, Param};
use burn::nn::gru::{Gru, GruConfig};
use burn::nn::lstm::{Lstm, LstmConfig, LstmState};
use burn::nn::{Linear, LinearConfig};
use burn::tensor::{Device, Distribution, Int, Tensor};

use super::{Cell, SequenceError, check, message_lengths};
use crate::reinforce::Reinforce;
use crate::{Discretizer, Mode};

/// A recurrent sender's shape.
#[derive(Config, Debug, PartialEq)]
pub struct SequenceSenderConfig {
    /// The width of the user's encoding of what the sender sees (the cell's first hidden state
    /// is a linear map of it).
    pub input_size: usize,
    /// K, the symbols of the vocabulary (symbol 0 ends a message with `end_of_sequence`).
    pub vocab_size: usize,
    /// The most symbols a message has.
    pub max_len: usize,
    /// The cell's hidden size.
    #[config(default = 64)]
    pub hidden_size: usize,
    /// The width of a symbol's embedding (the cell's input at the next step).
    #[config(default = 16)]
    pub embedding_size: usize,
    /// GRU or LSTM.
    #[config(default = "Cell::Gru")]
    pub cell: Cell,
    /// Whether symbol 0 ends a message (false: every message has `max_len` symbols).
    #[config(default = true)]
    pub end_of_sequence: bool,
}

impl SequenceSenderConfig {
    /// The sender on `device`.
    ///
    /// # Errors
    /// `max_len` 0, K under 2 (under 3 with an end symbol), a size of 0.
    pub fn init(&self, device: &Device) -> Result<SequenceSender, SequenceError> {
        check(self.max_len, self.vocab_size, self.end_of_sequence)?;
        super::check_sizes([
            ("input_size", self.input_size),
            ("hidden_size", self.hidden_size),
            ("embedding_size", self.embedding_size),
        ])?;
        let (e, h, k) = (self.embedding_size, self.hidden_size, self.vocab_size);
        Ok(SequenceSender {
            to_hidden: LinearConfig::new(self.input_size, h).init(device),
            gru: (self.cell == Cell::Gru).then(|| GruConfig::new(e, h, true).init(device)),
            lstm: (self.cell == Cell::Lstm).then(|| LstmConfig::new(e, h, true).init(device)),
            embedding: LinearConfig::new(k, e).init(device),
            // EGG's start embedding: N(0, 0.01²).
            start: Param::from_tensor(Tensor::random([e], Distribution::Normal(0.0, 0.01), device)),
            to_logits: LinearConfig::new(h, k).init(device),
            max_len: self.max_len,
            end_of_sequence: self.end_of_sequence,
        })
    }
}

/// How each symbol is made discrete: one of the units (categorical, relaxed or
/// straight-through in training, a one-hot in evaluation), or REINFORCE's draw.
#[derive(Clone, Copy, Debug)]
pub enum Symbolizer<'a> {
    /// A discretization unit: gradients flow through the symbols into the sender.
    Unit(&'a Discretizer),
    /// REINFORCE: a drawn one-hot without gradient; the sender learns from the log-probabilities.
    Reinforce(&'a Reinforce),
}

/// A batch of messages.
///
/// # Shapes
/// - `symbols`: `[B, max_len]`; `one_hot`: `[B, max_len, K]`; `log_prob`, `entropy`:
///   `[B, max_len]`
#[derive(Clone, Debug)]
pub struct Message {
    /// Each step's symbol (the unit's output's argmax; REINFORCE's draw).
    pub symbols: Tensor<2, Int>,
    /// What the receiver reads at each step: the unit's output (relaxed or straight-through,
    /// with its gradient), or REINFORCE's one-hot.
    pub one_hot: Tensor<3>,
    /// Each message's length ([`super::message_lengths`]).
    pub lengths: Vec<usize>,
    /// REINFORCE's log π of each step's symbol (None for a unit).
    pub log_prob: Option<Tensor<2>>,
    /// REINFORCE's entropy of each step's distribution (None for a unit).
    pub entropy: Option<Tensor<2>>,
}

/// The sender: h₀ = W x, then at each step h_t = cell(embed(m_{t−1}), h_{t−1}) (a learned start
/// embedding first), logits_t = V h_t, m_t = the symbolizer's symbol of logits_t.
#[derive(Module, Debug)]
pub struct SequenceSender {
    to_hidden: Linear,
    gru: Option<Gru>,
    lstm: Option<Lstm>,
    embedding: Linear,
    start: Param<Tensor<1>>,
    to_logits: Linear,
    max_len: usize,
    end_of_sequence: bool,
}

impl SequenceSender {
    /// The messages about `x` (`[B, input_size]`), each of the `max_len` symbols through
    /// `symbolizer` in `mode`.
    pub fn forward(&self, x: Tensor<2>, symbolizer: Symbolizer<'_>, mode: Mode) -> Message {
        let b = x.dims()[0];
        let mut hidden = self.to_hidden.forward(x);
        let mut cell = hidden.zeros_like();
        let e = self.start.val().dims()[0];
        let mut input = self.start.val().reshape([1, e]).repeat_dim(0, b);
        let (mut one_hots, mut symbols, mut log_probs, mut entropies) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for _ in 0..self.max_len {
            let step = input.reshape([b, 1, e]);
            hidden = match (&self.gru, &self.lstm) {
                (Some(gru), _) => {
                    let h = gru.forward(step, Some(hidden));
                    h.reshape([b, self.hidden_size()])
                }
                (_, Some(lstm)) => {
                    let state = LstmState::new(cell.clone(), hidden);
                    let (_, state) = lstm.forward(step, Some(state));
                    cell = state.cell;
                    state.hidden
                }
                _ => unreachable!("one cell"),
            };
            let logits = self.to_logits.forward(hidden.clone());
            let one_hot = match symbolizer {
                Symbolizer::Unit(unit) => unit.forward_categorical(logits, mode),
                Symbolizer::Reinforce(reinforce) => {
                    let draw = reinforce.sample(logits, mode);
                    log_probs.push(draw.log_prob);
                    entropies.push(draw.entropy);
                    draw.one_hot
                }
            };
            symbols.push(one_hot.clone().detach().argmax(1));
            input = self.embedding.forward(one_hot.clone());
            one_hots.push(one_hot);
        }
        let symbols = Tensor::cat(symbols, 1);
        let stack = |steps: Vec<Tensor<1>>| (!steps.is_empty()).then(|| Tensor::stack(steps, 1));
        Message {
            lengths: message_lengths(&symbols, self.end_of_sequence),
            symbols,
            one_hot: Tensor::stack(one_hots, 1),
            log_prob: stack(log_probs),
            entropy: stack(entropies),
        }
    }

    /// The most symbols a message has.
    pub fn max_len(&self) -> usize {
        self.max_len
    }

    /// Whether symbol 0 ends a message.
    pub fn end_of_sequence(&self) -> bool {
        self.end_of_sequence
    }

    fn hidden_size(&self) -> usize {
        self.to_logits.weight.val().dims()[0]
    }
}

#[cfg(test)]
mod tests {
    use burn::module::ModuleVisitor;
    use burn::tensor::TensorData;

    use super::*;
    use crate::reinforce::ReinforceConfig;
    use crate::sequence::{SequenceReceiverConfig, read_at_length};
    use crate::{DiscretizerConfig, Method};

    fn device() -> Device {
        crate::device::default_cpu_device().autodiff()
    }

    /// The sum of |∂loss/∂θ| over the sender's parameters (0: no gradient reaches it).
    fn gradient_mass(sender: &SequenceSender, loss: Tensor<1>) -> f64 {
        struct Mass<'a>(&'a burn::tensor::Gradients, f64);
        impl ModuleVisitor for Mass<'_> {
            fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
                if let Some(g) = param.val().grad(self.0) {
                    let g = g.abs().sum().into_data().try_into_vec_as::<f64>().unwrap();
                    self.1 += g[0];
                }
            }
        }
        let gradients = loss.backward();
        let mut mass = Mass(&gradients, 0.0);
        sender.visit(&mut mass);
        mass.1
    }

    fn sender(cell: Cell, device: &Device) -> SequenceSender {
        SequenceSenderConfig::new(5, 4, 3)
            .with_hidden_size(8)
            .with_embedding_size(4)
            .with_cell(cell)
            .init(device)
            .unwrap()
    }

    #[test]
    fn every_unit_and_reinforce_emit_max_len_symbols_and_their_gradients_reach_the_sender_as_each_should()
     {
        let _rng = crate::device::rng_lock();
        let device = device();
        device.seed(1);
        let x = Tensor::<2>::random([6, 5], Distribution::Normal(0.0, 1.0), &device);
        let weights = Tensor::<3>::random([6, 3, 4], Distribution::Normal(0.0, 1.0), &device);
        for cell in [Cell::Gru, Cell::Lstm] {
            let sender = sender(cell, &device);
            for method in Method::ALL {
                let unit = DiscretizerConfig::new(method).init();
                let message = sender.forward(x.clone(), Symbolizer::Unit(&unit), Mode::Train);
                assert_eq!(message.one_hot.dims(), [6, 3, 4], "{method}");
                assert_eq!(message.symbols.dims(), [6, 3]);
                assert!(message.log_prob.is_none());
                let loss = (message.one_hot * weights.clone()).sum();
                assert!(
                    gradient_mass(&sender, loss) > 0.0,
                    "{cell:?} {method}: no gradient"
                );
            }
            let reinforce = ReinforceConfig::new().init().unwrap();
            let message = sender.forward(x.clone(), Symbolizer::Reinforce(&reinforce), Mode::Train);
            let symbols = message
                .symbols
                .clone()
                .into_data()
                .try_into_vec_as::<i64>()
                .unwrap();
            let picked = message.one_hot.clone().argmax(2).reshape([6, 3]);
            assert_eq!(
                picked.into_data().try_into_vec_as::<i64>().unwrap(),
                symbols
            );
            let through_symbols = (message.one_hot * weights.clone()).sum();
            assert!(
                !through_symbols.is_require_grad(),
                "{cell:?}: REINFORCE's symbols carry no gradient"
            );
            let log_prob = message.log_prob.unwrap();
            assert_eq!(log_prob.dims(), [6, 3]);
            assert!(
                gradient_mass(&sender, log_prob.sum()) > 0.0,
                "{cell:?}: log π"
            );
        }
    }

    #[test]
    fn evaluation_emits_one_hot_symbols_and_lengths_end_at_the_first_end_symbol() {
        let _rng = crate::device::rng_lock();
        let device = device();
        device.seed(2);
        let sender = sender(Cell::Gru, &device);
        let x = Tensor::<2>::random([32, 5], Distribution::Normal(0.0, 3.0), &device);
        let unit = DiscretizerConfig::new(Method::StGs).init();
        let message = sender.forward(x.clone(), Symbolizer::Unit(&unit), Mode::Eval);
        let one_hot = message
            .one_hot
            .into_data()
            .try_into_vec_as::<f32>()
            .unwrap();
        assert!(one_hot.chunks(4).all(|s| s.iter().sum::<f32>() == 1.0));
        let symbols = message
            .symbols
            .into_data()
            .try_into_vec_as::<i64>()
            .unwrap();
        for (row, &len) in symbols.chunks(3).zip(&message.lengths) {
            let want = row.iter().position(|&s| s == 0).map_or(3, |p| p + 1);
            assert_eq!(len, want, "{row:?}");
        }
        let fixed = SequenceSenderConfig::new(5, 4, 3)
            .with_end_of_sequence(false)
            .init(&device)
            .unwrap();
        let message = fixed.forward(x, Symbolizer::Unit(&unit), Mode::Eval);
        assert!(message.lengths.iter().all(|&l| l == 3));
    }

    #[test]
    fn the_receiver_reads_a_message_up_to_its_end_whatever_follows() {
        let device = device();
        let receiver = SequenceReceiverConfig::new(4, 2).init(&device).unwrap();
        // Both messages are [2, 0, …]: length 2; what follows the end differs.
        let one_hot = |symbols: [usize; 4]| -> Vec<f32> {
            symbols
                .iter()
                .flat_map(|&s| (0..4).map(move |k| f32::from(u8::from(k == s))))
                .collect()
        };
        let mut data = one_hot([2, 0, 1, 3]);
        data.extend(one_hot([2, 0, 3, 3]));
        let messages = Tensor::<3>::from_data(TensorData::new(data, [2, 4, 4]), &device);
        let symbols = messages.clone().argmax(2).reshape([2, 4]);
        let lengths = crate::sequence::message_lengths(&symbols, true);
        assert_eq!(lengths, [2, 2]);
        let outputs = receiver.forward(messages);
        let read = read_at_length(outputs.clone(), &lengths);
        let read = read.into_data().try_into_vec_as::<f32>().unwrap();
        assert_eq!(read[..2], read[2..], "the same up to the end");
        let last = outputs
            .narrow(1, 3, 1)
            .into_data()
            .try_into_vec_as::<f32>()
            .unwrap();
        assert_ne!(last[..2], last[2..], "after the end they differ");
    }

    #[test]
    fn a_sender_of_no_symbol_or_no_input_is_refused_by_name() {
        let device = device();
        let e = SequenceSenderConfig::new(5, 4, 0)
            .init(&device)
            .unwrap_err();
        assert_eq!(e, SequenceError::MaxLen);
        let e = SequenceSenderConfig::new(0, 4, 2)
            .init(&device)
            .unwrap_err();
        assert_eq!(
            e.to_string(),
            "input_size = 0: the layer needs at least one unit"
        );
        let e = SequenceSenderConfig::new(5, 2, 2)
            .init(&device)
            .unwrap_err();
        assert!(matches!(
            e,
            SequenceError::VocabSize {
                vocab_size: 2,
                least: 3,
                ..
            }
        ));
        let e = SequenceReceiverConfig::new(1, 2).init(&device).unwrap_err();
        assert!(matches!(
            e,
            SequenceError::VocabSize {
                vocab_size: 1,
                least: 2,
                ..
            }
        ));
    }
}
