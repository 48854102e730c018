//! The recurrent receiver: reads a message symbol by symbol.

use burn::config::Config;
use burn::module::Module;
use burn::nn::gru::{Gru, GruConfig};
use burn::nn::lstm::{Lstm, LstmConfig};
use burn::nn::{Linear, LinearConfig};
use burn::tensor::{Device, Tensor};

use super::{Cell, SequenceError};

/// A recurrent receiver's shape.
#[derive(Config, Debug, PartialEq)]
pub struct SequenceReceiverConfig {
    /// K, the symbols of the vocabulary.
    pub vocab_size: usize,
    /// The width of its output after each symbol (the user's head reads it).
    pub output_size: usize,
    /// The cell's hidden size.
    #[config(default = 64)]
    pub hidden_size: usize,
    /// The width of a symbol's embedding.
    #[config(default = 16)]
    pub embedding_size: usize,
    /// GRU or LSTM.
    #[config(default = "Cell::Gru")]
    pub cell: Cell,
}

impl SequenceReceiverConfig {
    /// The receiver on `device`.
    ///
    /// # Errors
    /// K under 2, a size of 0.
    pub fn init(&self, device: &Device) -> Result<SequenceReceiver, SequenceError> {
        super::check(1, self.vocab_size, false)?;
        super::check_sizes([
            ("output_size", self.output_size),
            ("hidden_size", self.hidden_size),
            ("embedding_size", self.embedding_size),
        ])?;
        let (e, h) = (self.embedding_size, self.hidden_size);
        Ok(SequenceReceiver {
            embedding: LinearConfig::new(self.vocab_size, e)
                .with_bias(false)
                .init(device),
            gru: (self.cell == Cell::Gru).then(|| GruConfig::new(e, h, true).init(device)),
            lstm: (self.cell == Cell::Lstm).then(|| LstmConfig::new(e, h, true).init(device)),
            to_output: LinearConfig::new(h, self.output_size).init(device),
        })
    }
}

/// The receiver: h_t = cell(embed(m_t), h_{t−1}) from h₀ = 0, output_t = W h_t. Its output
/// after symbol t reads the symbols up to t only, so the output after a message's last symbol
/// ([`super::read_at_length`]) is the same whatever follows the end.
#[derive(Module, Debug)]
pub struct SequenceReceiver {
    embedding: Linear,
    gru: Option<Gru>,
    lstm: Option<Lstm>,
    to_output: Linear,
}

impl SequenceReceiver {
    /// The output after each symbol of `message`.
    ///
    /// # Shapes
    /// - `message`: `[B, max_len, K]` (one-hot or relaxed symbols); output: `[B, max_len,
    ///   output_size]`
    pub fn forward(&self, message: Tensor<3>) -> Tensor<3> {
        let embedded = self.embedding.forward(message);
        let hidden = match (&self.gru, &self.lstm) {
            (Some(gru), _) => gru.forward(embedded, None),
            (_, Some(lstm)) => lstm.forward(embedded, None).0,
            _ => unreachable!("one cell"),
        };
        self.to_output.forward(hidden)
    }
}
