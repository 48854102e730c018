//! Messages of several symbols: a recurrent sender that emits up to `max_len` symbols of a
//! vocabulary of K through any of the five units (categorical) or REINFORCE, a recurrent
//! receiver, and the losses of a message that may end early (EGG's `RnnSenderGS`,
//! `RnnSenderReinforce`, `RnnReceiverGS` and `SenderReceiverRnnGS`).
//!
//! # Semantics
//! - **End of sequence.** With `end_of_sequence` (the default) symbol 0 ends a message. A
//!   message's **length** is the position of its first 0 plus one (the end symbol counts), or
//!   `max_len` where it has none ([`message_lengths`]): `[3, 0, 2]` has length 2, `[3, 1, 2]`
//!   length 3, `[0, …]` length 1. Without it every symbol, 0 included, is a symbol and every
//!   message has `max_len`.
//! - **After the end.** The sender emits `max_len` symbols regardless; the ones after the first
//!   end symbol are not part of the message: the receiver's output is read after the message's
//!   last symbol ([`read_at_length`]), REINFORCE's log-probabilities, entropies and length cost
//!   count the symbols up to it only ([`up_to_length`]).
//! - **Which outputs the loss is taken from.** For REINFORCE (and in evaluation, where every
//!   unit's symbols are discrete) the loss is the receiver's output read after the message's
//!   last symbol. For the relaxations in training the end symbol is a relaxed value e_t ∈ [0, 1]
//!   at each step, and the loss is EGG's expectation over the step at which the message stops
//!   ([`expected_over_stopping`]): Σ_t e_t Π_{s<t}(1 − e_s) L_t, the mass left after the last
//!   step on its L. A straight-through unit's e_t is 0 or 1, so this is the loss at its length.

mod receiver;
mod sender;

pub use receiver::{SequenceReceiver, SequenceReceiverConfig};
pub use sender::{Message, SequenceSender, SequenceSenderConfig, Symbolizer};

use burn::tensor::{Int, Tensor, TensorData};
use serde::{Deserialize, Serialize};

/// The recurrent cell of a sequence sender or receiver.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Cell {
    /// A GRU (Burn's `Gru`, reset gate after the product as PyTorch's).
    #[default]
    Gru,
    /// An LSTM (Burn's `Lstm`).
    Lstm,
}

/// A sequence configuration no message is defined for; the message names the value.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SequenceError {
    /// `max_len` 0.
    #[error("max_len = 0: a message has at least one symbol")]
    MaxLen,
    /// A vocabulary too small for a choice (with the end symbol, one more).
    #[error(
        "vocab_size = {vocab_size}: at least {least} symbols {}",
        if *end_of_sequence { "(symbol 0 ends a message; two more to choose from)" } else { "to choose from" }
    )]
    VocabSize {
        /// K.
        vocab_size: usize,
        /// Whether symbol 0 ends a message.
        end_of_sequence: bool,
        /// The least K.
        least: usize,
    },
    /// A size of 0.
    #[error("{0} = 0: the layer needs at least one unit")]
    Size(&'static str),
}

/// Checks `max_len` and K.
pub(crate) fn check(
    max_len: usize,
    vocab_size: usize,
    end_of_sequence: bool,
) -> Result<(), SequenceError> {
    if max_len == 0 {
        return Err(SequenceError::MaxLen);
    }
    let least = if end_of_sequence { 3 } else { 2 };
    if vocab_size < least {
        return Err(SequenceError::VocabSize {
            vocab_size,
            end_of_sequence,
            least,
        });
    }
    Ok(())
}

/// Checks that no layer size is 0, naming the first that is.
pub(crate) fn check_sizes<const N: usize>(
    sizes: [(&'static str, usize); N],
) -> Result<(), SequenceError> {
    match sizes.iter().find(|(_, size)| *size == 0) {
        Some((name, _)) => Err(SequenceError::Size(name)),
        None => Ok(()),
    }
}

/// Each message's length: the position of its first end symbol (0) plus one, or its
/// `max_len` symbols where it has none (`end_of_sequence` false: always `max_len`).
///
/// # Shapes
/// - `symbols`: `[B, max_len]`; output: B lengths
pub fn message_lengths(symbols: &Tensor<2, Int>, end_of_sequence: bool) -> Vec<usize> {
    let [b, max_len] = symbols.dims();
    let values = symbols
        .clone()
        .into_data()
        .try_into_vec_as::<i64>()
        .expect("integer symbols");
    (0..b)
        .map(|i| {
            let row = &values[i * max_len..(i + 1) * max_len];
            match end_of_sequence {
                true => row.iter().position(|&s| s == 0).map_or(max_len, |p| p + 1),
                false => max_len,
            }
        })
        .collect()
}

/// 1 at the positions of each message up to its length, 0 after (`[B, max_len]`).
pub fn length_mask(lengths: &[usize], max_len: usize, device: &burn::tensor::Device) -> Tensor<2> {
    let values: Vec<f32> = (lengths.iter())
        .flat_map(|&len| (0..max_len).map(move |t| f32::from(u8::from(t < len))))
        .collect();
    Tensor::from_data(TensorData::new(values, [lengths.len(), max_len]), device)
}

/// The sum over each message's positions up to its length of `per_symbol` (`[B, max_len]` →
/// `[B]`): a message's log-probability or entropy without the symbols after its end.
pub fn up_to_length(per_symbol: Tensor<2>, lengths: &[usize]) -> Tensor<1> {
    let [b, max_len] = per_symbol.dims();
    let mask = length_mask(lengths, max_len, &per_symbol.device());
    (per_symbol * mask).sum_dim(1).reshape([b])
}

/// The receiver's output after each message's last symbol: row i of `outputs` at step
/// `lengths[i] − 1`.
///
/// # Shapes
/// - `outputs`: `[B, max_len, D]`; output: `[B, D]`
pub fn read_at_length(outputs: Tensor<3>, lengths: &[usize]) -> Tensor<2> {
    let [b, _, d] = outputs.dims();
    let index: Vec<i64> = (lengths.iter())
        .flat_map(|&len| std::iter::repeat_n(len as i64 - 1, d))
        .collect();
    let index = Tensor::<3, Int>::from_data(TensorData::new(index, [b, 1, d]), &outputs.device());
    outputs.gather(1, index).reshape([b, d])
}

/// EGG's expected loss over the step at which a message stops: Σ_t e_t Π_{s<t}(1 − e_s) L_t,
/// with the mass left after the last step on the last step's L (`e`: each step's end-symbol
/// value, `loss`: the loss of the receiver's output at each step).
///
/// # Shapes
/// - `loss`, `end`: `[B, max_len]`; output: `[B]`
pub fn expected_over_stopping(loss: Tensor<2>, end: Tensor<2>) -> Tensor<1> {
    let [b, max_len] = loss.dims();
    let mut running = Tensor::<1>::ones([b], &loss.device());
    let mut total = Tensor::<1>::zeros([b], &loss.device());
    for t in 0..max_len {
        let step_loss = loss.clone().narrow(1, t, 1).reshape([b]);
        let stops = end.clone().narrow(1, t, 1).reshape([b]);
        if t + 1 == max_len {
            total = total + running.clone() * step_loss;
        } else {
            total = total + running.clone() * stops.clone() * step_loss;
            running = running * (stops.neg() + 1.0);
        }
    }
    total
}

#[cfg(test)]
mod tests {
    use super::*;

    fn device() -> burn::tensor::Device {
        crate::device::default_cpu_device().autodiff()
    }

    fn ints(rows: &[[i64; 4]]) -> Tensor<2, Int> {
        let flat: Vec<i64> = rows.iter().flatten().copied().collect();
        Tensor::from_data(TensorData::new(flat, [rows.len(), 4]), &device())
    }

    #[test]
    fn a_message_ends_at_its_first_end_symbol_which_counts_or_runs_to_max_len() {
        let symbols = ints(&[[3, 0, 2, 1], [3, 2, 1, 4], [0, 0, 0, 0], [1, 2, 3, 0]]);
        assert_eq!(message_lengths(&symbols, true), [2, 4, 1, 4]);
        assert_eq!(message_lengths(&symbols, false), [4, 4, 4, 4]);
    }

    #[test]
    fn symbols_after_the_end_count_for_nothing() {
        let d = device();
        let per_symbol = Tensor::<2>::from_data(
            TensorData::new(vec![1.0f32, 2.0, 4.0, 8.0, 1.0, 2.0, 4.0, 8.0], [2, 4]),
            &d,
        );
        let sums = up_to_length(per_symbol, &[2, 4]).into_data();
        assert_eq!(sums.try_into_vec_as::<f32>().unwrap(), [3.0, 15.0]);
        // The output after the last symbol: step 1 of row 0, step 3 of row 1.
        let outputs: Vec<f32> = (0..2 * 4 * 2).map(|x| x as f32).collect();
        let outputs = Tensor::<3>::from_data(TensorData::new(outputs, [2, 4, 2]), &d);
        let read = read_at_length(outputs, &[2, 4]).into_data();
        assert_eq!(
            read.try_into_vec_as::<f32>().unwrap(),
            [2.0, 3.0, 14.0, 15.0]
        );
    }

    #[test]
    fn the_relaxed_loss_is_the_expectation_over_the_stopping_step() {
        let d = device();
        let t = |v: Vec<f32>| Tensor::<2>::from_data(TensorData::new(v, [1, 3]), &d);
        // Stops at step 0 w.p. 0.5, at step 1 w.p. 0.5 · 0.25, else at the last step.
        let loss = expected_over_stopping(t(vec![1.0, 2.0, 3.0]), t(vec![0.5, 0.25, 0.1]));
        let want = 0.5 * 1.0 + 0.125 * 2.0 + 0.375 * 3.0;
        let got = loss.into_data().try_into_vec_as::<f32>().unwrap()[0];
        assert!((f64::from(got) - want).abs() < 1e-6, "{got} vs {want}");
        // Straight-through end symbols: the loss at the length.
        let hard = expected_over_stopping(t(vec![1.0, 2.0, 3.0]), t(vec![0.0, 1.0, 0.0]));
        assert_eq!(hard.into_data().try_into_vec_as::<f32>().unwrap(), [2.0]);
    }

    #[test]
    fn a_message_of_no_symbol_or_no_choice_is_refused_by_name() {
        assert_eq!(check(0, 4, true), Err(SequenceError::MaxLen));
        let e = check(4, 2, true).unwrap_err();
        assert_eq!(
            e.to_string(),
            "vocab_size = 2: at least 3 symbols (symbol 0 ends a message; two more to choose from)"
        );
        assert_eq!(
            check(4, 1, false).unwrap_err().to_string(),
            "vocab_size = 1: at least 2 symbols to choose from"
        );
        assert_eq!(check(1, 2, false), Ok(()));
    }
}
