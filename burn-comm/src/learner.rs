//! burn-train's pieces for a communication game (feature `train`): metrics the `Learner` logs
//! for each split and epoch, and a quiet progress renderer.
//!
//! - [`ReconstructionAccuracy`]: the share of attributes (one, or all of an object's) the
//!   receiver names right, from its logits `[B, attributes, values]`, in per cent.
//! - [`LanguageMetric`]: a measure of the language ([`crate::language::measures`]: topographic
//!   similarity, PosDis, BosDis, mean length) over all of an epoch's items of the split, the
//!   meanings and the messages the receiver read. A measure of a whole set, not a mean over
//!   batches: it accumulates the epoch's items and is computed once at the epoch's end (burn-train
//!   logs "N/A" per batch, as for its AUC metrics).
//! - [`EpochLines`]: a line per tenth of the epochs and burn-train's summary at the end, where its
//!   plain renderer prints a line per batch.
//!
//! A model's step output implements `Adaptor<ReconstructionInput>` and `Adaptor<LanguageInput>`;
//! `examples/signalling_game.rs` is the reconstruction game built on them.

use burn::tensor::{Int, Tensor};
use burn::train::logger::{EvaluationProgressLogger, TrainingProgressLogger};
use burn::train::metric::state::{FormatOptions, NumericMetricState};
use burn::train::metric::{
    Metric, MetricAttributes, MetricDefinition, MetricMetadata, MetricName, Numeric,
    NumericAttributes, NumericEntry, SerializedEntry, format_float,
};
use burn::train::renderer::{
    EvaluationName, MetricState, MetricsRenderer, MetricsRendererEvaluation,
    MetricsRendererTraining,
};

use crate::language::{Measures, MessageDistance, measures};

/// The receiver's guesses against the values: what [`ReconstructionAccuracy`] reads.
pub struct ReconstructionInput {
    /// The receiver's logits, `[B, attributes, values]`.
    pub logits: Tensor<3>,
    /// The values, `[B, attributes]`.
    pub targets: Tensor<2, Int>,
}

/// The share of one attribute guessed right (the largest logit is its value), or of whole
/// objects (every attribute right), in per cent, over the split's items.
#[derive(Clone)]
pub struct ReconstructionAccuracy {
    attribute: Option<usize>,
    name: MetricName,
    state: NumericMetricState,
}

impl ReconstructionAccuracy {
    /// Attribute `i`'s accuracy ("Accuracy attribute i").
    pub fn attribute(i: usize) -> Self {
        Self::named(Some(i), format!("Accuracy attribute {i}"))
    }

    /// Whole objects' accuracy ("Accuracy object").
    pub fn object() -> Self {
        Self::named(None, "Accuracy object".into())
    }

    fn named(attribute: Option<usize>, name: String) -> Self {
        Self {
            attribute,
            name: MetricName::new(name),
            state: NumericMetricState::default(),
        }
    }
}

/// 1 where the receiver's guess (its largest logit) is the attribute's value, else 0.
///
/// # Shapes
/// - `logits`: `[B, attributes, values]`; `targets`, output: `[B, attributes]`.
pub fn right_guesses(logits: Tensor<3>, targets: Tensor<2, Int>) -> Tensor<2, Int> {
    let [b, a, _] = logits.dims();
    logits.argmax(2).reshape([b, a]).equal(targets).int()
}

impl Metric for ReconstructionAccuracy {
    type Input = ReconstructionInput;

    fn name(&self) -> MetricName {
        self.name.clone()
    }

    fn update(
        &mut self,
        input: &ReconstructionInput,
        _metadata: &MetricMetadata,
    ) -> Result<SerializedEntry, burn::tensor::TensorReadError> {
        let b = input.logits.dims()[0];
        let right = right_guesses(input.logits.clone(), input.targets.clone());
        let right = match self.attribute {
            Some(i) => right.slice([0..b, i..i + 1]),
            None => right.min_dim(1),
        };
        let share = right.sum().try_into_scalar::<f64>()? / b as f64;
        self.state.update(100.0 * share, b);
        Ok(self
            .state
            .compute_update(FormatOptions::new(self.name()).unit("%").precision(2)))
    }

    fn compute(&mut self) -> Result<SerializedEntry, burn::tensor::TensorReadError> {
        Ok(self
            .state
            .compute_final(FormatOptions::new(self.name()).unit("%").precision(2)))
    }

    fn clear(&mut self) {
        self.state.reset()
    }

    fn attributes(&self) -> MetricAttributes {
        NumericAttributes {
            unit: Some("%".into()),
            higher_is_better: true,
        }
        .into()
    }
}

impl Numeric for ReconstructionAccuracy {
    fn value(&self) -> Option<NumericEntry> {
        Some(self.state.current_value())
    }

    fn running_value(&self) -> Option<NumericEntry> {
        Some(self.state.running_value())
    }

    fn final_value(&self) -> NumericEntry {
        self.state.final_value()
    }
}

/// A batch's items for [`LanguageMetric`]: each item's meaning (attribute values) and the
/// message the receiver read (its symbols, up to and including an end symbol where the messages
/// have one).
pub struct LanguageInput {
    /// One attribute vector per item.
    pub meanings: Vec<Vec<usize>>,
    /// One message per item.
    pub messages: Vec<Vec<usize>>,
}

/// Which measure of the language a [`LanguageMetric`] logs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LanguageMeasure {
    /// Topographic similarity.
    TopSim,
    /// Positional disentanglement.
    PosDis,
    /// Bag-of-symbols disentanglement.
    BosDis,
    /// Symbols per message.
    MeanLength,
}

impl LanguageMeasure {
    fn name(self) -> &'static str {
        match self {
            LanguageMeasure::TopSim => "Topographic similarity",
            LanguageMeasure::PosDis => "PosDis",
            LanguageMeasure::BosDis => "BosDis",
            LanguageMeasure::MeanLength => "Mean message length",
        }
    }

    fn of(self, m: &Measures) -> f64 {
        match self {
            LanguageMeasure::TopSim => m.topsim.value,
            LanguageMeasure::PosDis => m.posdis,
            LanguageMeasure::BosDis => m.bosdis,
            LanguageMeasure::MeanLength => m.mean_length,
        }
    }
}

/// A measure of the language over an epoch's items of a split ([`crate::language::measures`]
/// on all of them at the epoch's end); "N/A" where it is undefined (fewer than two items, or
/// every message alike for topographic similarity).
#[derive(Clone)]
pub struct LanguageMetric {
    measure: LanguageMeasure,
    vocab_size: usize,
    message_distance: MessageDistance,
    name: MetricName,
    meanings: Vec<Vec<usize>>,
    messages: Vec<Vec<usize>>,
    value: Option<f64>,
}

impl LanguageMetric {
    /// `measure` of messages of symbols from a vocabulary of `vocab_size` (a bit: 2), messages
    /// compared by `message_distance` (Hamming for one length, edit for any).
    pub fn new(
        measure: LanguageMeasure,
        vocab_size: usize,
        message_distance: MessageDistance,
    ) -> Self {
        Self {
            measure,
            vocab_size,
            message_distance,
            name: MetricName::new(measure.name().to_string()),
            meanings: Vec::new(),
            messages: Vec::new(),
            value: None,
        }
    }

    /// The measure over the items accumulated so far (None where undefined).
    pub fn measure_now(&self) -> Option<f64> {
        let all = measures(
            &self.meanings,
            &self.messages,
            self.vocab_size,
            self.message_distance,
        );
        all.ok()
            .map(|m| self.measure.of(&m))
            .filter(|v| v.is_finite())
    }
}

impl Metric for LanguageMetric {
    type Input = LanguageInput;

    fn name(&self) -> MetricName {
        self.name.clone()
    }

    fn update(
        &mut self,
        input: &LanguageInput,
        _metadata: &MetricMetadata,
    ) -> Result<SerializedEntry, burn::tensor::TensorReadError> {
        self.meanings.extend_from_slice(&input.meanings);
        self.messages.extend_from_slice(&input.messages);
        Ok(SerializedEntry::not_available(None))
    }

    fn compute(&mut self) -> Result<SerializedEntry, burn::tensor::TensorReadError> {
        self.value = self.measure_now();
        Ok(match self.value {
            Some(v) => SerializedEntry::new(
                format!("epoch {} - batch N/A", format_float(v, 3)),
                NumericEntry::Value(v).serialize(),
            ),
            None => SerializedEntry::not_available(None),
        })
    }

    fn clear(&mut self) {
        (self.meanings, self.messages, self.value) = (Vec::new(), Vec::new(), None);
    }

    fn attributes(&self) -> MetricAttributes {
        NumericAttributes {
            unit: None,
            higher_is_better: self.measure != LanguageMeasure::MeanLength,
        }
        .into()
    }
}

impl Numeric for LanguageMetric {
    /// None: a measure of the whole epoch's set, not of a batch.
    fn value(&self) -> Option<NumericEntry> {
        None
    }

    fn running_value(&self) -> Option<NumericEntry> {
        None
    }

    fn final_value(&self) -> NumericEntry {
        NumericEntry::Value(self.value.unwrap_or(f64::NAN))
    }
}

/// A renderer that prints a line per tenth of the epochs ("epoch 30/300") and nothing per
/// batch; burn-train's summary of every metric comes at the end.
#[derive(Clone, Debug, Default)]
pub struct EpochLines {
    every: usize,
    epochs: usize,
}

impl MetricsRendererTraining for EpochLines {
    fn update_train(&mut self, _state: MetricState) {}
    fn update_valid(&mut self, _state: MetricState) {}
}

impl MetricsRendererEvaluation for EpochLines {
    fn update_test(&mut self, _name: EvaluationName, _state: MetricState) {}
}

impl TrainingProgressLogger for EpochLines {
    fn start(&mut self, epochs: usize, _from: usize, _items: Option<usize>, _label: Option<&str>) {
        (self.epochs, self.every) = (epochs, (epochs / 10).max(1));
    }
    fn update_epoch(&mut self, epoch: usize) {
        if epoch.is_multiple_of(self.every) || epoch == self.epochs {
            println!("epoch {epoch}/{}", self.epochs);
        }
    }
    fn start_split(&mut self, _split: &str, _items: usize) {}
    fn update_split(&mut self, _items: usize) {}
    fn end_split(&mut self) {}
    fn end(&mut self) {}
    fn log_event_training(&mut self, _event: String) {}
}

impl EvaluationProgressLogger for EpochLines {
    fn start_global_progress(&mut self, _tests: usize) {}
    fn start_test(&mut self, _name: &str, _items: usize) {}
    fn update_test_progress(&mut self, _items: usize) {}
    fn end_test(&mut self) {}
    fn end_global_progress(&mut self) {}
    fn log_event_evaluation(&mut self, _event: String) {}
}

impl MetricsRenderer for EpochLines {
    fn manual_close(&mut self) {}
    fn register_metric(&mut self, _definition: MetricDefinition) {}
}
