//! The reconstruction game, trained with burn-train's `Learner`: a sender sees an object of
//! `--attributes` attributes with `--values` values each, sends a message of `--length`
//! symbols from a vocabulary of `--vocab` (or `--length` bits with `--vocab 2 --binary`)
//! through one of the five units, and a receiver must name every attribute back. A fraction of
//! the objects (`--holdout`) is never seen in training: the validation split measures
//! generalisation to new combinations, as in EGG's basic games.
//!
//! ```sh
//! cargo run --release --features train --example signalling_game -- --unit st-gs --vocab 8 --length 4
//! cargo run --release --features train --example signalling_game -- --unit st-dru --binary --length 12
//! cargo run --release --features train --example signalling_game -- --unit gs --vocab 8 --max-len 4
//! ```
//!
//! `--max-len N`: messages of up to N symbols from a recurrent sender, symbol 0 ending a message
//! (`burn_comm::sequence`), the loss the expectation over the step at which a message stops.
//!
//! The pattern to copy into a model of your own: a discrete bottleneck is a
//! `burn_comm::Discretizer` with its mode passed explicitly, so the model implements
//! `TrainStep` with `Mode::Train` (noisy, relaxed or straight-through messages, the units'
//! surrogate gradients) and `InferenceStep` with `Mode::Eval` (the units' discrete evaluation
//! outputs); burn-train needs nothing else. The Learner logs the per-attribute and whole-object
//! accuracies of both splits and, over each epoch's held-out objects, the language's topographic
//! similarity, PosDis, BosDis and mean length (`burn_comm::learner`, feature `train`); at the
//! end the measures over all objects are printed (`burn_comm::language`); `--artifacts DIR`
//! keeps burn-train's logs and checkpoints there. With Burn's `tui` feature (`--features train,burn/tui`) and `--dashboard` on a
//! terminal, the Learner shows its dashboard.
#![allow(missing_docs)] // an example: its items are documented for a reader, not for rustdoc

use std::path::PathBuf;
use std::sync::{Arc, Mutex};

use burn::data::dataloader::batcher::Batcher;
use burn::data::dataloader::{DataLoader, DataLoaderBuilder};
use burn::data::dataset::InMemDataset;
use burn::module::Module;
use burn::nn::loss::CrossEntropyLossConfig;
use burn::nn::{Linear, LinearConfig, Relu};
use burn::optim::AdamConfig;
use burn::optim::lr_scheduler::constant::ConstantLr;
use burn::tensor::activation::log_softmax;
use burn::tensor::{Device, Int, Tensor, TensorData};
use burn::train::metric::{Adaptor, ItemLazy, LossInput, LossMetric};
use burn::train::{InferenceStep, Learner, SupervisedTraining, TrainOutput, TrainStep};
use burn_comm::language::{Measures, MessageDistance};
use burn_comm::learner::LanguageMeasure::{BosDis, MeanLength, PosDis, TopSim};
use burn_comm::learner::{
    EpochLines, LanguageInput, LanguageMetric, ReconstructionAccuracy, ReconstructionInput,
    right_guesses,
};
use burn_comm::reinforce::{Reinforce, ReinforceConfig, Terms};
use burn_comm::sequence::{
    Message, SequenceReceiver, SequenceReceiverConfig, SequenceSender, SequenceSenderConfig,
    Symbolizer, expected_over_stopping, read_at_length, up_to_length,
};
use burn_comm::{Discretizer, DiscretizerConfig, Method, Mode};

/// How the sender's symbols are made discrete: one of the five units, or REINFORCE.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Estimator {
    /// A unit: gradients through the symbols.
    Unit(Method),
    /// REINFORCE: drawn symbols, a mean baseline, the sender's entropy bonus
    /// (`--entropy`).
    Reinforce,
}

impl std::str::FromStr for Estimator {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "reinforce" => Ok(Estimator::Reinforce),
            _ => s
                .parse()
                .map(Estimator::Unit)
                .map_err(|e: burn_comm::ConfigError| format!("{e}, or reinforce")),
        }
    }
}

/// The game and its training.
#[derive(Clone, Debug, clap::Parser)]
#[command(about = "The reconstruction game through a discrete channel, trained with burn-train")]
pub struct GameConfig {
    /// The unit: dru, ste, gs, st-dru, st-gs, or reinforce.
    #[arg(long, default_value = "st-gs")]
    pub unit: Estimator,
    /// β_s, REINFORCE's entropy bonus for the sender.
    #[arg(long, default_value_t = 0.1)]
    pub entropy: f64,
    /// K, the vocabulary of each symbol (one-hot messages).
    #[arg(long, default_value_t = 8)]
    pub vocab: usize,
    /// L, the symbols per message (bits with --binary).
    #[arg(long, default_value_t = 4)]
    pub length: usize,
    /// Binary messages: L bits through the binary unit, in place of L symbols of K.
    #[arg(long)]
    pub binary: bool,
    /// Messages of up to N symbols of K from a recurrent sender (GRU), symbol 0 ending a
    /// message, read by a recurrent receiver, in place of `--length` symbols from an MLP
    /// (`burn_comm::sequence`; `--hidden` is both cells' size).
    #[arg(long)]
    pub max_len: Option<usize>,
    /// Attributes per object.
    #[arg(long, default_value_t = 4)]
    pub attributes: usize,
    /// Values per attribute.
    #[arg(long, default_value_t = 5)]
    pub values: usize,
    /// The fraction of the objects held out of training (the validation split).
    #[arg(long, default_value_t = 0.2)]
    pub holdout: f64,
    /// Hidden units of the sender's and the receiver's MLP.
    #[arg(long, default_value_t = 256)]
    pub hidden: usize,
    /// σ_G of DRU and ST-DRU.
    #[arg(long, default_value_t = 2.0)]
    pub noise_std: f64,
    /// τ of GS and ST-GS.
    #[arg(long, default_value_t = 1.0)]
    pub temperature: f64,
    /// Epochs over the training objects.
    #[arg(long, default_value_t = 300)]
    pub epochs: usize,
    /// Objects per batch.
    #[arg(long, default_value_t = 32)]
    pub batch_size: usize,
    /// Adam's learning rate.
    #[arg(long, default_value_t = 1e-3)]
    pub learning_rate: f64,
    /// The seed of the split, the networks, the batches' order and the units' noise.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// burn-train's directory (logs, checkpoints); default: a fresh temporary one.
    #[arg(long)]
    pub artifacts: Option<PathBuf>,
    /// burn-train's own renderer: its dashboard on a terminal with Burn's `tui` feature, a line
    /// per batch otherwise (default: a line per tenth of the epochs).
    #[arg(long)]
    pub dashboard: bool,
}

/// An object: one value per attribute.
pub type Object = Vec<usize>;

/// Every object of the game, split into (training, held out) by `config.seed`.
pub fn split(config: &GameConfig) -> (Vec<Object>, Vec<Object>) {
    let n = config.values.pow(config.attributes as u32);
    let mut objects: Vec<Object> = (0..n)
        .map(|mut i| {
            (0..config.attributes)
                .map(|_| {
                    let v = i % config.values;
                    i /= config.values;
                    v
                })
                .collect()
        })
        .collect();
    // Fisher–Yates with SplitMix64: the split is the seed's alone.
    let mut state = config.seed ^ 0x9e37_79b9_7f4a_7c15;
    let mut next = || {
        state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    };
    for i in (1..n).rev() {
        let j = (next() % (i as u64 + 1)) as usize;
        objects.swap(i, j);
    }
    let held = ((n as f64 * config.holdout).round() as usize).clamp(1, n - 1);
    let train = objects.split_off(held);
    (train, objects)
}

/// A batch of objects: the sender's one-hot input and the receiver's targets.
#[derive(Clone, Debug)]
pub struct ObjectBatch {
    /// `[B, attributes · values]`, each attribute's value one-hot.
    pub input: Tensor<2>,
    /// `[B, attributes]`, the values.
    pub targets: Tensor<2, Int>,
}

#[derive(Clone, Debug)]
struct ObjectBatcher {
    values: usize,
}

impl Batcher<Object, ObjectBatch> for ObjectBatcher {
    fn batch(&self, items: Vec<Object>, device: &Device) -> ObjectBatch {
        let (b, a) = (items.len(), items[0].len());
        let mut one_hot = vec![0.0f32; b * a * self.values];
        for (r, object) in items.iter().enumerate() {
            for (i, &v) in object.iter().enumerate() {
                one_hot[(r * a + i) * self.values + v] = 1.0;
            }
        }
        let targets: Vec<i64> = items.iter().flatten().map(|&v| v as i64).collect();
        ObjectBatch {
            input: Tensor::from_data(TensorData::new(one_hot, [b, a * self.values]), device),
            targets: Tensor::from_data(TensorData::new(targets, [b, a]), device),
        }
    }
}

/// Linear → ReLU → Linear.
#[derive(Module, Debug)]
pub struct Mlp {
    hidden: Linear,
    out: Linear,
    relu: Relu,
}

impl Mlp {
    fn new(input: usize, hidden: usize, output: usize, device: &Device) -> Self {
        Self {
            hidden: LinearConfig::new(input, hidden).init(device),
            out: LinearConfig::new(hidden, output).init(device),
            relu: Relu::new(),
        }
    }

    /// # Shapes
    /// - `x`: `[B, input]`; output: `[B, output]`.
    fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        self.out.forward(self.relu.forward(self.hidden.forward(x)))
    }
}

/// Sender → unit → receiver.
#[derive(Module, Debug)]
pub struct Signalling {
    sender: Mlp,
    receiver: Mlp,
    /// With `--max-len`: the recurrent sender and receiver in place of the MLPs.
    sequence: Option<SequenceNets>,
    unit: Discretizer,
    /// With `--unit reinforce`: the estimator and its running baseline, shared by the
    /// Learner's copies of the model.
    #[module(skip)]
    reinforce: Option<Arc<Mutex<Reinforce>>>,
    attributes: usize,
    values: usize,
    /// K, or 1 for bits.
    vocab: usize,
    length: usize,
}

/// REINFORCE's log π and entropy of each message, `[B]` each.
struct Drawn {
    log_prob: Tensor<1>,
    entropy: Tensor<1>,
}

/// A recurrent sender of up to `max_len` symbols and a recurrent receiver.
#[derive(Module, Debug)]
pub struct SequenceNets {
    sender: SequenceSender,
    receiver: SequenceReceiver,
}

impl Signalling {
    /// # Panics
    /// On a `--max-len` or `--vocab` no message is defined for (the message names it).
    pub fn new(config: &GameConfig, device: &Device) -> Self {
        let vocab = if config.binary { 1 } else { config.vocab };
        let width = config.length * vocab;
        let input = config.attributes * config.values;
        let sequence = config.max_len.map(|max_len| {
            let sender = SequenceSenderConfig::new(input, config.vocab, max_len)
                .with_hidden_size(config.hidden)
                .init(device);
            let receiver = SequenceReceiverConfig::new(config.vocab, input)
                .with_hidden_size(config.hidden)
                .init(device);
            match (sender, receiver) {
                (Ok(sender), Ok(receiver)) => SequenceNets { sender, receiver },
                (Err(e), _) | (_, Err(e)) => panic!("--max-len / --vocab: {e}"),
            }
        });
        Self {
            sequence,
            sender: Mlp::new(input, config.hidden, width, device),
            receiver: Mlp::new(width, config.hidden, input, device),
            reinforce: (config.unit == Estimator::Reinforce).then(|| {
                let reinforce = ReinforceConfig::new().with_sender_entropy_coeff(config.entropy);
                Arc::new(Mutex::new(
                    reinforce.init().expect("--entropy checked in main"),
                ))
            }),
            unit: DiscretizerConfig::new(match config.unit {
                Estimator::Unit(method) => method,
                Estimator::Reinforce => Method::Ste, // unused: REINFORCE draws the symbols
            })
            .with_noise_std(config.noise_std)
            .with_temperature(config.temperature)
            .init(),
            attributes: config.attributes,
            values: config.values,
            vocab,
            length: config.length,
        }
    }

    /// The message of each object in `mode`: L bits, or L one-hot symbols side by side.
    ///
    /// # Shapes
    /// - `input`: `[B, attributes · values]`; output: `[B, L]` or `[B, L · K]`.
    pub fn message(&self, input: Tensor<2>, mode: Mode) -> Tensor<2> {
        self.message_drawn(input, mode).0
    }

    /// [`Signalling::message`], with REINFORCE's log π and entropy of each message (`[B]`, the
    /// sums over its symbols) where it draws them.
    fn message_drawn(&self, input: Tensor<2>, mode: Mode) -> (Tensor<2>, Option<Drawn>) {
        let logits = self.sender.forward(input);
        if self.vocab == 1 {
            return (self.unit.forward(logits, mode), None);
        }
        let b = logits.dims()[0];
        let symbols = logits.reshape([b * self.length, self.vocab]);
        let width = self.length * self.vocab;
        match &self.reinforce {
            Some(reinforce) => {
                let draw = reinforce
                    .lock()
                    .expect("one step at a time")
                    .sample(symbols, mode);
                let per_message =
                    |t: Tensor<1>| t.reshape([b, self.length]).sum_dim(1).reshape([b]);
                let drawn = Drawn {
                    log_prob: per_message(draw.log_prob),
                    entropy: per_message(draw.entropy),
                };
                (draw.one_hot.reshape([b, width]), Some(drawn))
            }
            None => {
                let message = self.unit.forward_categorical(symbols, mode);
                (message.reshape([b, width]), None)
            }
        }
    }

    /// The loss the optimizer follows: the task loss for a unit, REINFORCE's surrogate
    /// (against its running baseline, which takes in this batch) for REINFORCE.
    fn objective(&self, batch: ObjectBatch) -> (ReconstructionOutput, Tensor<1>) {
        let (out, per_object, drawn) = self.step_of(batch, Mode::Train);
        match (&self.reinforce, drawn) {
            (Some(reinforce), Some(drawn)) => {
                let terms = Terms {
                    loss: per_object,
                    sender_log_prob: drawn.log_prob,
                    sender_entropy: drawn.entropy,
                    receiver: None,
                    lengths: None,
                };
                let surrogate = reinforce
                    .lock()
                    .expect("one step at a time")
                    .surrogate(terms);
                (out, surrogate)
            }
            _ => {
                let loss = out.loss.clone();
                (out, loss)
            }
        }
    }

    /// The receiver's logits of every attribute and the loss: cross-entropy per attribute,
    /// the mean over attributes and objects.
    ///
    /// # Shapes
    /// - output logits: `[B, attributes, values]`.
    pub fn forward(&self, batch: ObjectBatch, mode: Mode) -> ReconstructionOutput {
        self.step_of(batch, mode).0
    }

    /// What a step computes: the output for the metrics, each object's loss (`[B]`) and, for
    /// REINFORCE, each message's log π and entropy.
    fn step_of(
        &self,
        batch: ObjectBatch,
        mode: Mode,
    ) -> (ReconstructionOutput, Tensor<1>, Option<Drawn>) {
        if let Some(nets) = &self.sequence {
            return self.forward_sequence(nets, batch, mode);
        }
        let b = batch.input.dims()[0];
        let (a, v) = (self.attributes, self.values);
        let (message, drawn) = self.message_drawn(batch.input, mode);
        let symbols = self.symbols_of(message.clone().detach());
        let logits = self.receiver.forward(message);
        let loss = CrossEntropyLossConfig::new()
            .init(&logits.device())
            .forward(
                logits.clone().reshape([b * a, v]),
                batch.targets.clone().reshape([b * a]),
            );
        let log_p = log_softmax(logits.clone().reshape([b, a, v]), 2);
        let targets = batch.targets.clone().reshape([b, a, 1]);
        let per_object = -log_p.gather(2, targets).mean_dim(1).reshape([b]);
        let out = ReconstructionOutput {
            loss,
            logits: logits.reshape([b, a, v]),
            targets: batch.targets,
            symbols,
            lengths: vec![self.length; b],
        };
        (out, per_object, drawn)
    }
}

impl Signalling {
    /// Messages of up to `max_len` symbols: the receiver's output after each symbol, each
    /// step's cross-entropy (the mean over attributes), and the loss EGG's expectation over the
    /// step at which the message stops in training (the units' relaxed end symbols), the loss
    /// after the message's last symbol in evaluation; the logits are those read after the last
    /// symbol.
    fn forward_sequence(
        &self,
        nets: &SequenceNets,
        batch: ObjectBatch,
        mode: Mode,
    ) -> (ReconstructionOutput, Tensor<1>, Option<Drawn>) {
        let [b, _] = batch.input.dims();
        let (a, v) = (self.attributes, self.values);
        let message = self.send_sequence(nets, batch.input, mode);
        let max_len = nets.sender.max_len();
        let outputs = nets.receiver.forward(message.one_hot.clone());
        let log_p = log_softmax(outputs.clone().reshape([b, max_len, a, v]), 3);
        let targets = (batch.targets.clone().reshape([b, 1, a, 1])).repeat_dim(1, max_len);
        let per_step = -log_p.gather(3, targets).mean_dim(2).reshape([b, max_len]);
        let lengths = &message.lengths;
        let at_end = read_at_length(per_step.clone().reshape([b, max_len, 1]), lengths);
        let at_end = at_end.reshape([b]);
        let drawn = (message.log_prob.zip(message.entropy)).map(|(log_prob, entropy)| Drawn {
            log_prob: up_to_length(log_prob, lengths),
            entropy: up_to_length(entropy, lengths),
        });
        // The relaxations' loss in training: the expectation over the stopping step.
        let per_object = match (mode, &drawn) {
            (Mode::Train, None) => {
                let end = message.one_hot.narrow(2, 0, 1).reshape([b, max_len]);
                expected_over_stopping(per_step, end)
            }
            _ => at_end,
        };
        let out = ReconstructionOutput {
            loss: per_object.clone().mean(),
            logits: read_at_length(outputs, lengths).reshape([b, a, v]),
            targets: batch.targets,
            symbols: message.symbols,
            lengths: message.lengths,
        };
        (out, per_object, drawn)
    }

    /// The recurrent sender's messages about `input` through the unit, or REINFORCE's draws.
    fn send_sequence(&self, nets: &SequenceNets, input: Tensor<2>, mode: Mode) -> Message {
        match &self.reinforce {
            Some(shared) => {
                let reinforce = shared.lock().expect("one step at a time");
                nets.sender
                    .forward(input, Symbolizer::Reinforce(&reinforce), mode)
            }
            None => nets
                .sender
                .forward(input, Symbolizer::Unit(&self.unit), mode),
        }
    }

    /// The symbols of fixed-length messages `[B, L]` or `[B, L · K]`: each bit (a symbol of
    /// 2), or each symbol's largest entry.
    fn symbols_of(&self, message: Tensor<2>) -> Tensor<2, Int> {
        let b = message.dims()[0];
        match self.vocab {
            1 => message.greater_elem(0.5).int(),
            k => message
                .reshape([b, self.length, k])
                .argmax(2)
                .reshape([b, self.length]),
        }
    }

    /// K of the symbols the language's measures read (a bit: 2).
    pub fn vocab_size(&self) -> usize {
        if self.vocab == 1 { 2 } else { self.vocab }
    }

    /// How the language's measures compare messages: position by position where they have one
    /// length, by edit distance where they have any.
    pub fn message_distance(&self) -> MessageDistance {
        match self.sequence {
            Some(_) => MessageDistance::Edit,
            None => MessageDistance::Hamming,
        }
    }

    /// Each object's message in evaluation as the receiver reads it: its symbols up to and
    /// including its first end symbol (variable length), or its `length` symbols.
    pub fn messages(&self, objects: &[Object], device: &Device) -> Vec<Vec<usize>> {
        let batch = ObjectBatcher {
            values: self.values,
        }
        .batch(objects.to_vec(), device);
        let b = objects.len();
        let (symbols, width, lengths) = match &self.sequence {
            Some(nets) => {
                let m = self.send_sequence(nets, batch.input, Mode::Eval);
                (m.symbols, nets.sender.max_len(), m.lengths)
            }
            None => {
                let symbols = self.symbols_of(self.message(batch.input, Mode::Eval));
                (symbols, self.length, vec![self.length; b])
            }
        };
        let symbols = (symbols.into_data().try_into_vec_as::<i64>()).expect("integers");
        (symbols.chunks(width).zip(lengths))
            .map(|(row, len)| row[..len].iter().map(|&s| s as usize).collect())
            .collect()
    }
}

impl TrainStep for Signalling {
    type Input = ObjectBatch;
    type Output = ReconstructionOutput;

    fn step(&self, batch: ObjectBatch) -> TrainOutput<ReconstructionOutput> {
        let (out, objective) = self.objective(batch);
        TrainOutput::new(self, objective.backward(), out)
    }
}

impl InferenceStep for Signalling {
    type Input = ObjectBatch;
    type Output = ReconstructionOutput;

    fn step(&self, batch: ObjectBatch) -> ReconstructionOutput {
        self.forward(batch, Mode::Eval)
    }
}

/// What a step gives the metrics.
pub struct ReconstructionOutput {
    /// The loss, `[1]`.
    pub loss: Tensor<1>,
    /// The receiver's logits, `[B, attributes, values]`.
    pub logits: Tensor<3>,
    /// The values, `[B, attributes]`.
    pub targets: Tensor<2, Int>,
    /// The message's symbols, `[B, symbols]` (bits as symbols of 2), and each message's length
    /// as the receiver read it.
    pub symbols: Tensor<2, Int>,
    pub lengths: Vec<usize>,
}

impl ItemLazy for ReconstructionOutput {
    fn sync(self) -> Result<Self, burn::tensor::ExecutionError> {
        self.loss.device().flush()?;
        Ok(Self {
            loss: self.loss.without_autodiff(),
            logits: self.logits.without_autodiff(),
            targets: self.targets.without_autodiff(),
            symbols: self.symbols.without_autodiff(),
            lengths: self.lengths,
        })
    }
}

impl Adaptor<ReconstructionInput> for ReconstructionOutput {
    fn adapt(&self) -> ReconstructionInput {
        ReconstructionInput {
            logits: self.logits.clone(),
            targets: self.targets.clone(),
        }
    }
}

impl Adaptor<LanguageInput> for ReconstructionOutput {
    fn adapt(&self) -> LanguageInput {
        let rows = |t: Tensor<2, Int>| {
            let width = t.dims()[1];
            let v = t.into_data().try_into_vec_as::<i64>().expect("integers");
            let rows: Vec<Vec<usize>> = v
                .chunks(width)
                .map(|r| r.iter().map(|&x| x as usize).collect())
                .collect();
            rows
        };
        let messages = (rows(self.symbols.clone()).into_iter().zip(&self.lengths))
            .map(|(m, &len)| m[..len].to_vec())
            .collect();
        LanguageInput {
            meanings: rows(self.targets.clone()),
            messages,
        }
    }
}

impl Adaptor<LossInput> for ReconstructionOutput {
    fn adapt(&self) -> LossInput {
        LossInput::new(self.loss.clone())
    }
}

/// Held-out (or any) objects' accuracy of a trained model, units in evaluation mode: per
/// attribute and whole objects, as fractions.
pub fn accuracy(model: &Signalling, objects: &[Object], device: &Device) -> (Vec<f64>, f64) {
    let batch = ObjectBatcher {
        values: model.values,
    }
    .batch(objects.to_vec(), device);
    let out = model.forward(batch, Mode::Eval);
    let right = right_guesses(out.logits, out.targets).float();
    let read = |t: Tensor<1>| t.into_data().try_into_vec_as::<f64>().expect("floats");
    let per_attribute = read(right.clone().mean_dim(0).flatten(0, 1));
    let object = read(right.min_dim(1).mean())[0];
    (per_attribute, object)
}

/// The language the trained sender speaks about `objects` (units in evaluation mode): each
/// object's message as symbols (a bit is a symbol of 2) and its measures
/// (`burn_comm::language::measures`: Hamming distances between objects, and between messages of
/// one length or edit distances between messages of any length).
pub fn language(
    model: &Signalling,
    objects: &[Object],
    device: &Device,
) -> Result<Measures, burn_comm::language::LanguageError> {
    let messages = model.messages(objects, device);
    burn_comm::language::measures(
        objects,
        &messages,
        model.vocab_size(),
        model.message_distance(),
    )
}

/// Trains the game with burn-train's `Learner` on `device` (an autodiff device) and returns the
/// trained model (in evaluation form) with the split.
pub fn train(config: &GameConfig, device: &Device) -> (Signalling, Vec<Object>, Vec<Object>) {
    device.seed(config.seed);
    let (train_objects, held_out) = split(config);
    let batcher = ObjectBatcher {
        values: config.values,
    };
    let loader = |objects: &[Object], shuffle: Option<u64>| -> Arc<dyn DataLoader<ObjectBatch>> {
        let builder = DataLoaderBuilder::new(batcher.clone()).batch_size(config.batch_size);
        let builder = match shuffle {
            Some(seed) => builder.shuffle(seed),
            None => builder,
        };
        builder.build(InMemDataset::new(objects.to_vec()))
    };
    let model = Signalling::new(config, device);
    let (vocab, distance) = (model.vocab_size(), model.message_distance());
    let learner = Learner::new(
        model,
        AdamConfig::new().init(),
        ConstantLr::new(config.learning_rate),
    );
    // A directory of its own for each training, also for several in one process (tests).
    static TRAININGS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let artifacts = config.artifacts.clone().unwrap_or_else(|| {
        let n = TRAININGS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        std::env::temp_dir().join(format!("signalling-game-{}-{n}", std::process::id()))
    });
    let mut training = SupervisedTraining::new(
        &artifacts,
        loader(&train_objects, Some(config.seed)),
        loader(&held_out, None),
    )
    .num_epochs(config.epochs)
    .metric_train_numeric(LossMetric::new())
    .metric_valid_numeric(LossMetric::new())
    .metric_train_numeric(ReconstructionAccuracy::object())
    .metric_valid_numeric(ReconstructionAccuracy::object());
    for i in 0..config.attributes {
        training = training
            .metric_train_numeric(ReconstructionAccuracy::attribute(i))
            .metric_valid_numeric(ReconstructionAccuracy::attribute(i));
    }
    // The held-out split's language, over each epoch's held-out objects.
    for measure in [TopSim, PosDis, BosDis, MeanLength] {
        training = training.metric_valid_numeric(LanguageMetric::new(measure, vocab, distance));
    }
    if !config.dashboard {
        training = training.renderer(Box::new(EpochLines::default()));
    }
    let result = training
        .summary()
        .with_application_logger(None)
        .launch(learner);
    if let Some(e) = result.error {
        panic!("training failed: {e}");
    }
    if config.artifacts.is_none() {
        let _ = std::fs::remove_dir_all(&artifacts);
    }
    (result.model, train_objects, held_out)
}

fn main() {
    use clap::Parser as _;
    let config = GameConfig::parse();
    let device = burn_comm::device::default_cpu_device().autodiff();
    if config.unit == Estimator::Reinforce && config.binary {
        eprintln!("signalling_game: --unit reinforce draws symbols of K: leave out --binary");
        std::process::exit(2);
    }
    if let Err(e) = ReinforceConfig::new()
        .with_sender_entropy_coeff(config.entropy)
        .init()
    {
        eprintln!("signalling_game: --entropy: {e}");
        std::process::exit(2);
    }
    if let Some(max_len) = config.max_len {
        let input = config.attributes * config.values;
        let sender = SequenceSenderConfig::new(input, config.vocab, max_len).init(&device);
        if let Err(e) = sender {
            eprintln!(
                "signalling_game: --max-len {max_len} / --vocab {}: {e}",
                config.vocab
            );
            std::process::exit(2);
        }
    }
    let (model, train_objects, held_out) = train(&config, &device);
    let device = device.without_autodiff();
    let chance = 1.0 / config.values as f64;
    for (name, objects) in [("training", &train_objects), ("held out", &held_out)] {
        let (attributes, object) = accuracy(&model, objects, &device);
        let attributes: Vec<String> = attributes.iter().map(|a| format!("{:.3}", a)).collect();
        println!(
            "{name} ({} objects): per attribute {} (chance {chance:.3}), whole object {object:.3} \
             (chance {:.4})",
            objects.len(),
            attributes.join(" "),
            chance.powi(config.attributes as i32)
        );
    }
    let all: Vec<Object> = train_objects.iter().chain(&held_out).cloned().collect();
    match language(&model, &all, &device) {
        Ok(l) => println!(
            "the language over all {} objects: topographic similarity {}, PosDis {:.3}, \
             BosDis {:.3}, mean length {:.2}",
            all.len(),
            l.topsim,
            l.posdis,
            l.bosdis,
            l.mean_length
        ),
        Err(e) => eprintln!("the language's measures: {e}"),
    }
}
