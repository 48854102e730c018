//! The resolved configuration of a training run: one TOML file, every hyperparameter visible.
//!
//! Presets (`presets/*.toml`, compiled into the binary) give one file per experiment of the
//! paper; `--set key=value` overrides any key of it (dotted for tables: `dial.learning_rate`),
//! and an unknown key is an error, not a silent no-op. The run directory keeps the resolved file
//! as `config.toml`, from which `--resume` and `eval` rebuild the run.

use std::path::Path;

use burn_comm::{BitFlipChannelConfig, DiscretizerConfig, Method};
use burn_comm_envs::matrix::MatrixConfig;
use serde::{Deserialize, Serialize};

use crate::error::TrainError;
pub use crate::experiment::schedule::Schedule;

/// The experiments that have a preset: the paper's seven, and categorical messages beside them.
pub const PRESETS: [(&str, &str, &str); 8] = [
    (
        "simple-matrix",
        "matrix game N = 3, M = 4, 2 bits (DIAL)",
        include_str!("../../presets/simple-matrix.toml"),
    ),
    (
        "complex-matrix",
        "matrix game N = 5, M = 256, 8 bits (DIAL)",
        include_str!("../../presets/complex-matrix.toml"),
    ),
    (
        "complex-matrix-symbols",
        "matrix game N = 5, M = 256, one symbol of K = 256 (DIAL; beyond the paper)",
        include_str!("../../presets/complex-matrix-symbols.toml"),
    ),
    (
        "error-correction",
        "matrix game N = 10, M = 2, 3 bits, bit flips p = 0.5, k = 1 (DIAL)",
        include_str!("../../presets/error-correction.toml"),
    ),
    (
        "speaker-listener-dial",
        "MPE speaker listener, 2 bits, 25 steps (DIAL)",
        include_str!("../../presets/speaker-listener-dial.toml"),
    ),
    (
        "speaker-listener-coma",
        "MPE speaker listener, 2 bits, 25 steps (COMA-DIAL)",
        include_str!("../../presets/speaker-listener-coma.toml"),
    ),
    (
        "simple-reference-coma",
        "MPE simple reference, 2 bits each way, 25 steps (COMA-DIAL)",
        include_str!("../../presets/simple-reference-coma.toml"),
    ),
    (
        "parallel-speaker-listener-coma",
        "parallel speaker listener, 2 listeners, 2 bits, 25 steps (COMA-DIAL)",
        include_str!("../../presets/parallel-speaker-listener-coma.toml"),
    ),
];

/// The environment of a run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum EnvConfig {
    /// The matrix communication game (simple, complex, error correction).
    Matrix {
        /// N.
        n_agents: usize,
        /// M.
        n_values: usize,
        /// Message bits per agent.
        #[serde(default, skip_serializing_if = "is_zero")]
        bits: usize,
        /// Symbols per message, with `vocab_size` (default 1).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        message_length: Option<usize>,
        /// K: messages of `message_length` symbols from a vocabulary of K (one-hot each),
        /// in place of `bits`.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        vocab_size: Option<usize>,
    },
    /// mpe2's speaker listener.
    SpeakerListener {
        /// Message bits from the speaker.
        #[serde(default, skip_serializing_if = "is_zero")]
        bits: usize,
        /// Symbols per message, with `vocab_size` (default 1).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        message_length: Option<usize>,
        /// K: messages of `message_length` symbols from a vocabulary of K (one-hot each),
        /// in place of `bits`.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        vocab_size: Option<usize>,
    },
    /// mpe2's simple reference (both agents speak and move).
    SimpleReference {
        /// Message bits from each agent.
        #[serde(default, skip_serializing_if = "is_zero")]
        bits: usize,
        /// Symbols per message, with `vocab_size` (default 1).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        message_length: Option<usize>,
        /// K: messages of `message_length` symbols from a vocabulary of K (one-hot each),
        /// in place of `bits`.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        vocab_size: Option<usize>,
    },
    /// The parallel speaker listener: one speaker, K listeners, one shared goal.
    ParallelSpeakerListener {
        /// K, the listeners.
        listeners: usize,
        /// Message bits from the speaker.
        #[serde(default, skip_serializing_if = "is_zero")]
        bits: usize,
        /// Symbols per message, with `vocab_size` (default 1).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        message_length: Option<usize>,
        /// K: messages of `message_length` symbols from a vocabulary of K (one-hot each),
        /// in place of `bits`.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        vocab_size: Option<usize>,
    },
}

fn is_zero(v: &usize) -> bool {
    *v == 0
}

/// What a sender sends: binary units, or symbols from a vocabulary (one-hot each).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Message {
    /// `bits` independent bits.
    Bits(usize),
    /// `length` symbols from a vocabulary of `vocab` (K).
    Symbols {
        /// Symbols per message.
        length: usize,
        /// K.
        vocab: usize,
    },
}

impl Message {
    /// The message vector's width: bits, or length · K (the one-hots side by side).
    pub fn width(self) -> usize {
        match self {
            Message::Bits(b) => b,
            Message::Symbols { length, vocab } => length * vocab,
        }
    }

    /// K for symbol messages.
    pub fn vocab(self) -> Option<usize> {
        match self {
            Message::Bits(_) => None,
            Message::Symbols { vocab, .. } => Some(vocab),
        }
    }
}

impl EnvConfig {
    /// The message each sender sends: `vocab_size` (with `message_length`, default 1) makes
    /// symbol messages, otherwise `bits` bits.
    pub fn message(&self) -> Message {
        let (bits, length, vocab) = match *self {
            EnvConfig::Matrix {
                bits,
                message_length,
                vocab_size,
                ..
            }
            | EnvConfig::SpeakerListener {
                bits,
                message_length,
                vocab_size,
            }
            | EnvConfig::SimpleReference {
                bits,
                message_length,
                vocab_size,
            }
            | EnvConfig::ParallelSpeakerListener {
                bits,
                message_length,
                vocab_size,
                ..
            } => (bits, message_length, vocab_size),
        };
        match vocab {
            Some(vocab) => Message::Symbols {
                length: length.unwrap_or(1),
                vocab,
            },
            None => Message::Bits(bits),
        }
    }

    /// Checks the message fields: exactly one of `bits` ≥ 1 and `vocab_size` ≥ 2, and
    /// `message_length` ≥ 1 only with `vocab_size`.
    fn validate_message(&self) -> Result<(), TrainError> {
        let (bits, length) = match *self {
            EnvConfig::Matrix {
                bits,
                message_length,
                ..
            }
            | EnvConfig::SpeakerListener {
                bits,
                message_length,
                ..
            }
            | EnvConfig::SimpleReference {
                bits,
                message_length,
                ..
            }
            | EnvConfig::ParallelSpeakerListener {
                bits,
                message_length,
                ..
            } => (bits, message_length),
        };
        match self.message() {
            Message::Bits(0) => Err(bad("env.bits", "at least 1 (or env.vocab_size)", 0)),
            Message::Bits(_) if length.is_some() => Err(bad(
                "env.message_length",
                "absent without env.vocab_size",
                length.unwrap_or(0),
            )),
            Message::Symbols { .. } if bits != 0 => Err(bad(
                "env.bits",
                "absent (or 0) with env.vocab_size: a message is bits or symbols",
                bits,
            )),
            Message::Symbols { vocab, .. } if vocab < 2 => {
                Err(bad("env.vocab_size", "at least 2", vocab))
            }
            Message::Symbols { length: 0, .. } => Err(bad("env.message_length", "at least 1", 0)),
            _ => Ok(()),
        }
    }
}

/// The discretization unit's hyperparameters (the method comes from [`RunConfig::method`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UnitConfig {
    /// σ_G of DRU and ST-DRU: a number, or a schedule ([`Schedule`]).
    pub noise_std: Schedule,
    /// τ of GS and ST-GS: a number, or a schedule ([`Schedule`]).
    pub temperature: Schedule,
    /// Whether GS and ST-GS keep their Gumbel noise in evaluation (the paper: yes).
    pub gs_eval_noise: bool,
    /// The name of a user's own unit that replaced `method` (set by `Dial::with_unit` /
    /// `ComaDial::with_unit`; such a run is resumed through the library, with the unit).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub custom: Option<String>,
}

/// The bit-flip error channel (error correction).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChannelConfig {
    /// p, the probability that a message is corrupted.
    pub error_prob: f64,
    /// k, the bits flipped in a corrupted message.
    pub flips: usize,
    /// Each receiver its own corrupted copy (true) or one copy for all (false).
    pub per_receiver: bool,
    /// Flip every bit independently with probability p instead of exactly k bits of a message
    /// corrupted with probability p (not the paper's model; off: absent from the file).
    #[serde(default, skip_serializing_if = "is_false")]
    pub per_bit: bool,
    /// Corrupt the messages of evaluation plays only; training messages arrive intact (not the
    /// paper's setup; off: absent from the file).
    #[serde(default, skip_serializing_if = "is_false")]
    pub eval_only: bool,
}

/// The optimizer.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OptimizerKind {
    /// Adam (β = 0.9, 0.999, ε = 1e-5: Burn's defaults).
    Adam,
    /// RMSprop (α = 0.99, momentum 0.9, ε = 1e-5: Burn's defaults), as the original DIAL.
    Rmsprop,
}

/// DIAL's hyperparameters, the same for every discretization method.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DialConfig {
    /// E, parallel episodes per training iteration.
    pub episodes_per_iteration: usize,
    /// Adam or RMSprop.
    pub optimizer: OptimizerKind,
    /// The optimizer's learning rate.
    pub learning_rate: f64,
    /// ε of the ε-greedy exploration.
    pub epsilon: f64,
    /// γ, the discount (unused for one-step episodes).
    pub gamma: f64,
    /// τ of the target network's soft update θ⁻ ← τθ + (1 − τ)θ⁻, once per iteration (unused
    /// for one-step episodes, whose Q target is the reward).
    pub target_update: f64,
    /// Gradient-norm clipping (0: off).
    pub grad_clip_norm: f64,
    /// Hidden layers of the C-Net.
    pub cnet_hidden: Vec<usize>,
    /// Hidden layers of the A-Net.
    pub anet_hidden: Vec<usize>,
    /// Append a one-hot agent index to the inputs of networks shared by several agents.
    pub agent_index: bool,
    /// The original DIAL's recurrent A-Net (an embedding, one GRU layer per `anet_hidden`
    /// size, a linear output) in place of the MLP, for the one-step matrix games only (not the
    /// paper's setup; off: absent from the file).
    #[serde(default, skip_serializing_if = "is_false")]
    pub recurrent_anet: bool,
}

fn is_false(v: &bool) -> bool {
    !*v
}

fn is_zero_f64(v: &f64) -> bool {
    *v == 0.0
}

/// Everything a run needs; `config.toml` in the run directory.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// The experiment's name (a preset name, or your own).
    pub experiment: String,
    /// The discretization method.
    pub method: Method,
    /// The run's seed.
    pub seed: u64,
    /// Training iterations.
    pub iterations: usize,
    /// Evaluate every this many iterations (and before the first).
    pub eval_every: usize,
    /// Episodes per evaluation.
    pub eval_episodes: usize,
    /// Checkpoint every this many iterations (a multiple of `eval_every`; 0: only at the end).
    pub checkpoint_every: usize,
    /// A name for what sets this run apart from its preset, e.g. a sweep's
    /// `unit.noise_std=0.5`: `report` shows (experiment, method, label) as one cell, and
    /// `reproduce` puts the run under `runs/EXPERIMENT/METHOD/LABEL/`. None: the preset itself.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub label: Option<String>,
    /// The environment.
    pub env: EnvConfig,
    /// The unit.
    pub unit: UnitConfig,
    /// The bit-flip channel, where the experiment has one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub channel: Option<ChannelConfig>,
    /// DIAL's hyperparameters (a DIAL run).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dial: Option<DialConfig>,
    /// COMA-DIAL's hyperparameters (a COMA-DIAL run).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub coma_dial: Option<ComaDialConfig>,
}

/// COMA-DIAL's hyperparameters, the same for every discretization method.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ComaDialConfig {
    /// E, parallel episodes per training iteration (on-policy).
    pub episodes_per_iteration: usize,
    /// α_max, the actor's (and the C-Nets') Adam learning rate before scaling.
    pub actor_lr_max: f64,
    /// The critic's Adam learning rate.
    pub critic_lr: f64,
    /// γ, the discount.
    pub gamma: f64,
    /// λ of the critic's TD(λ) target (0: the paper's one-step target).
    pub td_lambda: f64,
    /// ε of the behaviour policy π_b = (1 − ε)π + ε/|U|.
    pub epsilon: f64,
    /// η_min of the actor learning-rate scaling (Eq. lr_scaling).
    pub eta_min: f64,
    /// η_max of the actor learning-rate scaling.
    pub eta_max: f64,
    /// Factor of the exponential moving average of the critic loss that the scaling reads.
    pub critic_loss_smoothing: f64,
    /// τ of the target critic's soft update, once per iteration.
    pub target_update: f64,
    /// Train the critic on the team reward (the mean over agents of their rewards), as COMA
    /// assumes, instead of each agent's own; they differ only in simple reference. Absent in
    /// files written before it existed, which trained on each agent's own reward.
    #[serde(default)]
    pub team_reward: bool,
    /// Divide the advantages by their batch standard deviation (not in the paper).
    pub normalize_advantage: bool,
    /// Coefficient of the L1 penalty on the actor weights (the paper's "+|θ|"; 0: off).
    pub l1_coefficient: f64,
    /// Gradient-norm clipping of both optimizers (0: off).
    pub grad_clip_norm: f64,
    /// Hidden layers of the C-Net.
    pub cnet_hidden: Vec<usize>,
    /// Hidden layers of the A-Net (the actor).
    pub anet_hidden: Vec<usize>,
    /// Hidden layers of the critic.
    pub critic_hidden: Vec<usize>,
    /// Append a one-hot agent index to the inputs of networks shared by several agents.
    pub agent_index: bool,
    /// Append the time left (T − t)/T to the critic's input (not in the paper; off: absent from
    /// the file). The episodes end after T steps, so Q of the same state depends on t.
    #[serde(default, skip_serializing_if = "is_false")]
    pub critic_time_feature: bool,
    /// Coefficient β of an entropy bonus: the actor minimizes its loss − β · mean H(π) (not in
    /// the paper; 0: off, absent from the file).
    #[serde(default, skip_serializing_if = "is_zero_f64")]
    pub entropy_coefficient: f64,
    /// Floor of the behaviour weight π(u)/π_b(u) in the actor loss, so that an explored action
    /// the policy has all but ruled out still carries its advantage (not in the paper; 0: off,
    /// absent from the file).
    #[serde(default, skip_serializing_if = "is_zero_f64")]
    pub behaviour_weight_floor: f64,
}

/// Which trainer a configuration names.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Algorithm {
    /// DIAL with deep Q-learning.
    Dial,
    /// COMA-DIAL.
    ComaDial,
}

/// How long the runs of a grid train, relative to their preset.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Budget {
    /// The presets' iterations: the paper's curves.
    Full,
    /// A tenth of each preset's iterations (at least one evaluation period), for a first look.
    Quick,
}

impl Budget {
    /// The budget's name, as `--budget` takes it.
    pub fn name(self) -> &'static str {
        match self {
            Budget::Full => "full",
            Budget::Quick => "quick",
        }
    }

    /// The iterations of `preset` under this budget.
    pub fn iterations(self, preset: &RunConfig) -> usize {
        match self {
            Budget::Full => preset.iterations,
            Budget::Quick => (preset.iterations / 10).max(preset.eval_every),
        }
    }

    /// The budget a run of `config` was trained with: `full` or `quick` when its experiment is
    /// a preset and its iterations are that budget's, `custom` otherwise.
    pub fn name_of(config: &RunConfig) -> String {
        let Ok(preset) = RunConfig::preset(&config.experiment) else {
            return "custom".into();
        };
        [Budget::Full, Budget::Quick]
            .into_iter()
            .find(|b| b.iterations(&preset) == config.iterations)
            .map_or_else(|| "custom".into(), |b| b.name().into())
    }
}

impl std::str::FromStr for Budget {
    type Err = TrainError;
    fn from_str(s: &str) -> Result<Self, TrainError> {
        match s {
            "full" => Ok(Budget::Full),
            "quick" => Ok(Budget::Quick),
            other => Err(bad("--budget", "full or quick", other)),
        }
    }
}

fn bad(field: &str, expected: &str, value: impl ToString) -> TrainError {
    TrainError::Value {
        field: field.to_string(),
        expected: expected.to_string(),
        value: value.to_string(),
    }
}

impl RunConfig {
    /// The preset `name`, with `method` and `seed` set.
    pub fn preset(name: &str) -> Result<Self, TrainError> {
        let (_, _, text) = PRESETS
            .iter()
            .find(|(n, _, _)| *n == name)
            .ok_or_else(|| TrainError::UnknownExperiment(name.to_string()))?;
        Self::from_toml(text, &[], &format!("preset {name}"))
    }

    /// Parses `text`, applies the `key=value` overrides, and validates.
    pub fn from_toml(text: &str, sets: &[String], source: &str) -> Result<Self, TrainError> {
        let mut table: toml::Table = text.parse().map_err(|e: toml::de::Error| {
            TrainError::Malformed(source.to_string(), e.message().to_string())
        })?;
        for set in sets {
            apply_set(&mut table, set)?;
        }
        let config: RunConfig =
            toml::Value::Table(table)
                .try_into()
                .map_err(|e: toml::de::Error| {
                    TrainError::Malformed(source.to_string(), e.message().to_string())
                })?;
        config.validate()?;
        Ok(config)
    }

    /// Reads and validates a TOML file.
    pub fn load(path: &Path, sets: &[String]) -> Result<Self, TrainError> {
        let text = std::fs::read_to_string(path).map_err(|e| crate::error::read_err(path, e))?;
        Self::from_toml(&text, sets, &path.display().to_string())
    }

    /// The resolved TOML text.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a RunConfig serializes")
    }

    /// A hash of the resolved configuration (FNV-1a, 64 bits, of [`RunConfig::to_toml`]), as
    /// 16 hex digits: equal hashes, equal runs (bar the code version).
    pub fn hash(&self) -> String {
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        for b in self.to_toml().bytes() {
            h = (h ^ b as u64).wrapping_mul(0x0100_0000_01b3);
        }
        format!("{h:016x}")
    }

    /// Every key whose value differs between `self` and `other`, as `key: A vs B` (dotted
    /// keys, sorted; a key present in one only shows `(absent)` for the other).
    pub fn differences(&self, other: &RunConfig) -> Vec<String> {
        fn table(c: &RunConfig) -> toml::Table {
            c.to_toml().parse().expect("resolved TOML parses")
        }
        fn walk(prefix: &str, a: &toml::Table, b: &toml::Table, out: &mut Vec<String>) {
            let keys: std::collections::BTreeSet<&String> = a.keys().chain(b.keys()).collect();
            for k in keys {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                match (a.get(k), b.get(k)) {
                    (Some(toml::Value::Table(x)), Some(toml::Value::Table(y))) => {
                        walk(&key, x, y, out)
                    }
                    (x, y) if x != y => {
                        let show = |v: Option<&toml::Value>| {
                            v.map_or_else(|| "(absent)".to_string(), |v| v.to_string())
                        };
                        out.push(format!("{key}: {} vs {}", show(x), show(y)));
                    }
                    _ => {}
                }
            }
        }
        let mut out = Vec::new();
        walk("", &table(self), &table(other), &mut out);
        out
    }

    /// The trainer: DIAL or COMA-DIAL (validated: exactly one table is present).
    pub fn algorithm(&self) -> Algorithm {
        if self.coma_dial.is_some() {
            Algorithm::ComaDial
        } else {
            Algorithm::Dial
        }
    }

    /// E, whichever the trainer.
    pub fn episodes_per_iteration(&self) -> usize {
        match (&self.dial, &self.coma_dial) {
            (Some(d), _) => d.episodes_per_iteration,
            (None, Some(c)) => c.episodes_per_iteration,
            (None, None) => 0,
        }
    }

    /// Sets E, whichever the trainer.
    pub fn set_episodes_per_iteration(&mut self, e: usize) {
        if let Some(d) = &mut self.dial {
            d.episodes_per_iteration = e;
        }
        if let Some(c) = &mut self.coma_dial {
            c.episodes_per_iteration = e;
        }
    }

    /// The matrix game's configuration, if the environment is one.
    pub fn matrix(&self) -> Option<MatrixConfig> {
        match self.env {
            EnvConfig::Matrix {
                n_agents, n_values, ..
            } => Some(MatrixConfig::new(n_agents, n_values).with_bits(self.env.message().width())),
            _ => None,
        }
    }

    /// What each sender sends.
    pub fn message(&self) -> Message {
        self.env.message()
    }

    /// The width of each sender's message vector: its bits, or its symbols' one-hots side by
    /// side (length · K).
    pub fn bits(&self) -> usize {
        self.env.message().width()
    }

    /// The unit's name: the user's unit's (`unit.custom`), or the method's.
    pub fn unit_name(&self) -> String {
        match &self.unit.custom {
            Some(name) => name.clone(),
            None => self.method.to_string(),
        }
    }

    /// The unit's Burn configuration at the start of training (iteration 0).
    pub fn discretizer(&self) -> DiscretizerConfig {
        self.discretizer_at(0)
    }

    /// The unit's Burn configuration at training iteration `iteration`: σ_G and τ from their
    /// schedules.
    pub fn discretizer_at(&self, iteration: usize) -> DiscretizerConfig {
        DiscretizerConfig::new(self.method)
            .with_noise_std(self.unit.noise_std.at(iteration))
            .with_temperature(self.unit.temperature.at(iteration))
            .with_gs_eval_noise(self.unit.gs_eval_noise)
    }

    /// The channel's Burn configuration.
    pub fn channel_config(&self) -> Option<BitFlipChannelConfig> {
        self.channel.as_ref().map(|c| {
            BitFlipChannelConfig::new()
                .with_error_prob(c.error_prob)
                .with_flips(c.flips)
                .with_per_receiver(c.per_receiver)
                .with_per_bit(c.per_bit)
        })
    }

    /// Checks every value; the error names the first bad one.
    pub fn validate(&self) -> Result<(), TrainError> {
        if let Some(label) = &self.label
            && (label.is_empty() || label.contains(['/', '\\']) || label.starts_with('.'))
        {
            return Err(bad(
                "label",
                "a non-empty name without '/' that does not start with '.'",
                format!("{label:?}"),
            ));
        }
        self.env.validate_message()?;
        if let Some(name) = &self.unit.custom {
            let ok = !name.is_empty()
                && name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
                && name.parse::<Method>().is_err();
            if !ok {
                return Err(bad(
                    "unit.custom",
                    "a name of letters, digits, '-' and '_' that is not one of the five methods",
                    format!("{name:?}"),
                ));
            }
        }
        match (self.matrix(), self.message()) {
            (Some(m), Message::Bits(_)) => m.validate()?,
            (Some(m), Message::Symbols { length, vocab }) => {
                let capacity = (vocab as f64).powi(length as i32);
                if capacity < m.n_values as f64 {
                    return Err(bad(
                        "env.vocab_size",
                        format!("K^message_length ≥ n_values = {}", m.n_values).as_str(),
                        format!("{vocab}^{length}"),
                    ));
                }
            }
            _ => {}
        }
        for (field, schedule) in [
            ("unit.noise_std", &self.unit.noise_std),
            ("unit.temperature", &self.unit.temperature),
        ] {
            if let Some(why) = schedule.shape_error() {
                return Err(bad(field, "a valid schedule", why));
            }
        }
        // The paths are monotone: their ends are their extremes.
        for i in 0..2 {
            let unit = DiscretizerConfig::new(self.method)
                .with_noise_std(self.unit.noise_std.extremes()[i])
                .with_temperature(self.unit.temperature.extremes()[i]);
            unit.validate()?;
        }
        if let Some(c) = self.channel_config() {
            match self.message() {
                Message::Bits(bits) => c.validate_for_bits(bits)?,
                // On symbols the channel replaces `flips` of a message's symbols.
                Message::Symbols { length, .. } => {
                    c.validate()?;
                    if c.flips > length {
                        return Err(bad(
                            "channel.flips",
                            format!("at most env.message_length = {length} (symbols replaced)")
                                .as_str(),
                            c.flips,
                        ));
                    }
                }
            }
        }
        if self.iterations == 0 {
            return Err(bad("iterations", "at least 1", 0));
        }
        if self.eval_every == 0 {
            return Err(bad("eval_every", "at least 1", 0));
        }
        if self.eval_episodes == 0 {
            return Err(bad("eval_episodes", "at least 1", 0));
        }
        if !self.checkpoint_every.is_multiple_of(self.eval_every) {
            return Err(bad(
                "checkpoint_every",
                "a multiple of eval_every (or 0)",
                self.checkpoint_every,
            ));
        }
        match (&self.dial, &self.coma_dial) {
            (Some(d), None) => {
                validate_dial(d)?;
                if d.recurrent_anet && self.matrix().is_none() {
                    // Each call is one step from the zero state: no hidden state is carried.
                    return Err(bad(
                        "dial.recurrent_anet",
                        "false outside the one-step matrix games",
                        true,
                    ));
                }
                Ok(())
            }
            (None, Some(c)) => validate_coma(c),
            _ => Err(bad(
                "dial / coma_dial",
                "exactly one of the tables [dial] and [coma_dial]",
                if self.dial.is_some() {
                    "both"
                } else {
                    "neither"
                },
            )),
        }
    }
}

fn check_hidden(field: &str, layers: &[usize]) -> Result<(), TrainError> {
    if layers.contains(&0) {
        return Err(bad(field, "layer sizes ≥ 1", format!("{layers:?}")));
    }
    Ok(())
}

fn validate_coma(c: &ComaDialConfig) -> Result<(), TrainError> {
    if c.episodes_per_iteration == 0 {
        return Err(bad("coma_dial.episodes_per_iteration", "at least 1", 0));
    }
    for (field, v) in [
        ("coma_dial.actor_lr_max", c.actor_lr_max),
        ("coma_dial.critic_lr", c.critic_lr),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(bad(field, "a finite number > 0", v));
        }
    }
    for (field, v) in [
        ("coma_dial.gamma", c.gamma),
        ("coma_dial.td_lambda", c.td_lambda),
        ("coma_dial.epsilon", c.epsilon),
        ("coma_dial.critic_loss_smoothing", c.critic_loss_smoothing),
    ] {
        if !(0.0..=1.0).contains(&v) {
            return Err(bad(field, "in [0, 1]", v));
        }
    }
    if !(c.eta_min.is_finite() && c.eta_min >= 0.0) {
        return Err(bad("coma_dial.eta_min", "a finite number ≥ 0", c.eta_min));
    }
    if !(c.entropy_coefficient.is_finite() && c.entropy_coefficient >= 0.0) {
        return Err(bad(
            "coma_dial.entropy_coefficient",
            "a finite number ≥ 0",
            c.entropy_coefficient,
        ));
    }
    if !(0.0..=1.0).contains(&c.behaviour_weight_floor) {
        return Err(bad(
            "coma_dial.behaviour_weight_floor",
            "in [0, 1]",
            c.behaviour_weight_floor,
        ));
    }
    if !(c.eta_max.is_finite() && c.eta_max > c.eta_min) {
        return Err(bad(
            "coma_dial.eta_max",
            "a finite number > coma_dial.eta_min",
            c.eta_max,
        ));
    }
    if !(c.target_update > 0.0 && c.target_update <= 1.0) {
        return Err(bad("coma_dial.target_update", "in (0, 1]", c.target_update));
    }
    for (field, v) in [
        ("coma_dial.l1_coefficient", c.l1_coefficient),
        ("coma_dial.grad_clip_norm", c.grad_clip_norm),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(bad(field, "a finite number ≥ 0", v));
        }
    }
    check_hidden("coma_dial.cnet_hidden", &c.cnet_hidden)?;
    check_hidden("coma_dial.anet_hidden", &c.anet_hidden)?;
    check_hidden("coma_dial.critic_hidden", &c.critic_hidden)
}

fn validate_dial(d: &DialConfig) -> Result<(), TrainError> {
    {
        if d.episodes_per_iteration == 0 {
            return Err(bad("dial.episodes_per_iteration", "at least 1", 0));
        }
        if !(d.learning_rate.is_finite() && d.learning_rate > 0.0) {
            return Err(bad(
                "dial.learning_rate",
                "a finite number > 0",
                d.learning_rate,
            ));
        }
        if !(0.0..=1.0).contains(&d.epsilon) {
            return Err(bad("dial.epsilon", "in [0, 1]", d.epsilon));
        }
        if !(0.0..=1.0).contains(&d.gamma) {
            return Err(bad("dial.gamma", "in [0, 1]", d.gamma));
        }
        if !(d.target_update > 0.0 && d.target_update <= 1.0) {
            return Err(bad("dial.target_update", "in (0, 1]", d.target_update));
        }
        if !(d.grad_clip_norm.is_finite() && d.grad_clip_norm >= 0.0) {
            return Err(bad(
                "dial.grad_clip_norm",
                "a finite number ≥ 0",
                d.grad_clip_norm,
            ));
        }
        check_hidden("dial.cnet_hidden", &d.cnet_hidden)?;
        check_hidden("dial.anet_hidden", &d.anet_hidden)
    }
}

/// Applies one `key=value` override; `value` is read as TOML (`0.5`, `true`, `[64, 64]`,
/// `"adam"`), or as a bare string when it does not parse (`optimizer=rmsprop`).
/// Keys a configuration may leave out that `--set` may still add: symbol messages in place of
/// bits (`env.bits=0 env.vocab_size=K [env.message_length=L]`) and bits in place of symbols.
const OPTIONAL_KEYS: [&str; 9] = [
    "channel.per_bit",
    "dial.recurrent_anet",
    "channel.eval_only",
    "env.bits",
    "env.message_length",
    "env.vocab_size",
    "coma_dial.critic_time_feature",
    "coma_dial.entropy_coefficient",
    "coma_dial.behaviour_weight_floor",
];

fn apply_set(table: &mut toml::Table, set: &str) -> Result<(), TrainError> {
    let (key, value) = set
        .split_once('=')
        .ok_or_else(|| TrainError::BadSet(set.to_string(), "expected KEY=VALUE".into()))?;
    let (key, value) = (key.trim(), value.trim());
    let parsed = format!("v = {value}")
        .parse::<toml::Table>()
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(value.to_string()));
    let mut parts: Vec<&str> = key.split('.').collect();
    let last = parts.pop().filter(|l| !l.is_empty());
    let suggestion = closest_keys(table, key);
    let unknown = || {
        let hint = match suggestion.as_slice() {
            [] => String::new(),
            [one] => format!(" (did you mean `{one}`?)"),
            many => format!(
                " (did you mean one of {}?)",
                many.iter()
                    .map(|k| format!("`{k}`"))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        };
        TrainError::BadSet(set.to_string(), format!("unknown key `{key}`{hint}"))
    };
    let mut node = table;
    for part in parts {
        node = node
            .get_mut(part)
            .and_then(toml::Value::as_table_mut)
            .ok_or_else(unknown)?;
    }
    let last = last.ok_or_else(unknown)?;
    // Keys that a resolved file may leave out (absent = their default) can still be set.
    if OPTIONAL_KEYS.contains(&key) && !node.contains_key(last) {
        node.insert(last.to_string(), toml::Value::Integer(0));
    }
    let slot = node.get_mut(last).ok_or_else(unknown)?;
    if slot.is_table() {
        return Err(TrainError::BadSet(
            set.to_string(),
            format!("`{key}` is a table; set one of its keys"),
        ));
    }
    *slot = parsed;
    Ok(())
}

/// Every settable (non-table) key of `table`, dotted.
fn leaf_keys(table: &toml::Table, prefix: &str, out: &mut Vec<String>) {
    for (k, v) in table {
        let key = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        match v {
            toml::Value::Table(t) => leaf_keys(t, &key, out),
            _ => out.push(key),
        }
    }
}

/// The valid keys closest to a misspelt `key`: those at the smallest edit distance, if it is
/// at most a third of the key's length (at least 2), or that end with the same last part.
fn closest_keys(table: &toml::Table, key: &str) -> Vec<String> {
    let mut keys = Vec::new();
    leaf_keys(table, "", &mut keys);
    if keys.iter().any(|k| k == key) {
        return Vec::new();
    }
    let limit = (key.chars().count() / 3).max(2);
    let scored: Vec<(usize, &String)> = keys
        .iter()
        .map(|k| (strsim::levenshtein(k, key), k))
        .filter(|(d, _)| *d <= limit)
        .collect();
    if let Some(best) = scored.iter().map(|(d, _)| *d).min() {
        return scored
            .iter()
            .filter(|(d, _)| *d == best)
            .map(|(_, k)| (*k).clone())
            .collect();
    }
    // A key in the wrong table, e.g. `learning_rate` for `dial.learning_rate`.
    let last = key.rsplit('.').next().unwrap_or(key);
    keys.into_iter()
        .filter(|k| k.rsplit('.').next() == Some(last))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn differences_name_each_changed_key_and_the_hash_follows_the_config() {
        let a = RunConfig::preset("simple-matrix").unwrap();
        let mut b = a.clone();
        assert_eq!(a.hash(), b.hash());
        assert!(a.differences(&b).is_empty());
        b.iterations = 500;
        b.label = Some("x".into());
        b.dial.as_mut().unwrap().learning_rate = 0.5;
        assert_ne!(a.hash(), b.hash());
        assert_eq!(
            a.differences(&b),
            vec![
                "dial.learning_rate: 0.001 vs 0.5",
                "iterations: 5000 vs 500",
                "label: (absent) vs \"x\""
            ]
        );
    }

    #[test]
    fn budgets_are_named_from_the_iterations() {
        let mut c = RunConfig::preset("simple-matrix").unwrap();
        assert_eq!(Budget::name_of(&c), "full");
        c.iterations = Budget::Quick.iterations(&c);
        assert_eq!((c.iterations, Budget::name_of(&c).as_str()), (500, "quick"));
        c.iterations = 123;
        assert_eq!(Budget::name_of(&c), "custom");
        assert!(
            "fast"
                .parse::<Budget>()
                .unwrap_err()
                .to_string()
                .contains("fast")
        );
    }

    #[test]
    fn every_preset_parses_and_validates() {
        for (name, _, _) in PRESETS {
            let c = RunConfig::preset(name).unwrap();
            assert_eq!(c.experiment, name);
            let again = RunConfig::from_toml(&c.to_toml(), &[], "round trip").unwrap();
            assert_eq!(again, c, "{name}: resolved TOML round-trips");
        }
    }

    #[test]
    fn overrides_change_values_and_unknown_keys_are_refused() {
        let text = PRESETS[0].2;
        let sets = [
            "dial.learning_rate=0.01".to_string(),
            "dial.optimizer=rmsprop".to_string(),
            "method=ste".to_string(),
            "dial.anet_hidden=[32]".to_string(),
        ];
        let c = RunConfig::from_toml(text, &sets, "t").unwrap();
        let d = c.dial.as_ref().unwrap();
        assert_eq!(d.learning_rate, 0.01);
        assert_eq!(d.optimizer, OptimizerKind::Rmsprop);
        assert_eq!(c.method, Method::Ste);
        assert_eq!(d.anet_hidden, vec![32]);
        let err = |s: &str| {
            RunConfig::from_toml(text, &[s.to_string()], "t")
                .unwrap_err()
                .to_string()
        };
        assert_eq!(
            err("dial.lerning_rate=1"),
            "--set dial.lerning_rate=1: unknown key `dial.lerning_rate` (did you mean \
             `dial.learning_rate`?)"
        );
        assert_eq!(
            err("learning_rate=1"),
            "--set learning_rate=1: unknown key `learning_rate` (did you mean \
             `dial.learning_rate`?)"
        );
        assert_eq!(
            err("zzz=1"),
            "--set zzz=1: unknown key `zzz`",
            "nothing close: no suggestion"
        );
        assert_eq!(err("seed"), "--set seed: expected KEY=VALUE");
        assert_eq!(
            err("dial.epsilon=1.5"),
            "dial.epsilon must be in [0, 1], got 1.5"
        );
        assert_eq!(
            err("env.n_agents=1"),
            "n_agents (N) must be at least 2, got 1"
        );
        assert_eq!(
            err("env.bits=1"),
            "bits = 1 cannot encode n_values = 4 (needs at least 2)"
        );
        assert!(err("method=foo").contains("foo"), "{}", err("method=foo"));
    }

    #[test]
    fn symbol_messages_are_configured_in_env_and_bad_ones_name_the_key() {
        let c = RunConfig::preset("complex-matrix-symbols").unwrap();
        assert_eq!(
            c.message(),
            Message::Symbols {
                length: 1,
                vocab: 256
            }
        );
        assert_eq!(c.bits(), 256);
        // The binary presets serialize as before: no new keys (their config hashes hold).
        let binary = RunConfig::preset("complex-matrix").unwrap();
        assert_eq!(binary.message(), Message::Bits(8));
        assert!(!binary.to_toml().contains("vocab_size"));
        let text = PRESETS[0].2;
        let err = |sets: &[&str]| {
            let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
            RunConfig::from_toml(text, &sets, "t")
                .unwrap_err()
                .to_string()
        };
        assert_eq!(
            err(&["env.vocab_size=4"]),
            "env.bits must be absent (or 0) with env.vocab_size: a message is bits or symbols, got 2"
        );
        assert_eq!(
            err(&["env.bits=0", "env.vocab_size=1"]),
            "env.vocab_size must be at least 2, got 1"
        );
        assert_eq!(
            err(&["env.bits=0", "env.vocab_size=3"]),
            "env.vocab_size must be K^message_length ≥ n_values = 4, got 3^1"
        );
        assert_eq!(
            err(&["env.message_length=2"]),
            "env.message_length must be absent without env.vocab_size, got 2"
        );
        assert_eq!(
            err(&["env.bits=0"]),
            "env.bits must be at least 1 (or env.vocab_size), got 0"
        );
        let two = ["env.bits=0", "env.vocab_size=2", "env.message_length=2"];
        let sets: Vec<String> = two.iter().map(|s| s.to_string()).collect();
        let c = RunConfig::from_toml(text, &sets, "t").unwrap();
        assert_eq!((c.message().vocab(), c.bits()), (Some(2), 4));
        let ec = PRESETS
            .iter()
            .find(|p| p.0 == "error-correction")
            .unwrap()
            .2;
        let sets = ["env.bits=0", "env.vocab_size=2", "channel.flips=2"].map(String::from);
        let e = RunConfig::from_toml(ec, &sets, "t")
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "channel.flips must be at most env.message_length = 1 (symbols replaced), got 2"
        );
        let sets = ["env.bits=0", "env.vocab_size=2"].map(String::from);
        assert!(RunConfig::from_toml(ec, &sets, "t").is_ok());
    }

    #[test]
    fn a_users_unit_name_is_checked() {
        let mut c = RunConfig::preset("simple-matrix").unwrap();
        c.unit.custom = Some("slope-ste".into());
        assert!(c.validate().is_ok());
        assert_eq!(c.unit_name(), "slope-ste");
        for bad in ["", "st-dru", "a/b"] {
            c.unit.custom = Some(bad.into());
            let e = c.validate().unwrap_err().to_string();
            assert!(e.starts_with("unit.custom must be"), "{bad}: {e}");
        }
    }

    #[test]
    fn the_error_correction_readings_are_absent_when_off_and_settable() {
        let preset = RunConfig::preset("error-correction").unwrap();
        let text = preset.to_toml();
        assert!(!text.contains("per_bit") && !text.contains("eval_only"));
        let sets = ["channel.per_bit=true", "channel.eval_only=true"].map(String::from);
        let c = RunConfig::from_toml(&text, &sets, "t").unwrap();
        let ch = c.channel.as_ref().unwrap();
        assert!(ch.per_bit && ch.eval_only);
        assert!(c.channel_config().unwrap().per_bit);
        assert_ne!(c.hash(), preset.hash());
        // Per bit, k is not checked against the message size.
        let c = RunConfig::from_toml(&text, &["dial.recurrent_anet=true".into()], "t").unwrap();
        assert!(c.dial.as_ref().unwrap().recurrent_anet);
        assert!(!text.contains("recurrent_anet"));
        let sl = RunConfig::preset("speaker-listener-dial")
            .unwrap()
            .to_toml();
        let e = RunConfig::from_toml(&sl, &["dial.recurrent_anet=true".into()], "t")
            .unwrap_err()
            .to_string();
        assert!(e.contains("dial.recurrent_anet"), "{e}");
        let sets = ["channel.per_bit=true", "channel.flips=9"].map(String::from);
        assert!(RunConfig::from_toml(&text, &sets, "t").is_ok());
        assert!(RunConfig::from_toml(&text, &["channel.flips=9".into()], "t").is_err());
    }

    #[test]
    fn the_coma_dial_options_are_absent_when_off_settable_and_checked() {
        // The three COMA-DIAL presets turn the critic's time feature on (issue #13).
        for (name, on) in [
            ("speaker-listener-coma", true),
            ("simple-reference-coma", true),
            ("parallel-speaker-listener-coma", true),
        ] {
            let c = RunConfig::preset(name).unwrap();
            assert_eq!(
                c.coma_dial.as_ref().unwrap().critic_time_feature,
                on,
                "{name}"
            );
        }
        let mut preset = RunConfig::preset("simple-reference-coma").unwrap();
        preset.coma_dial.as_mut().unwrap().critic_time_feature = false;
        let text = preset.to_toml();
        for key in [
            "critic_time_feature",
            "entropy_coefficient",
            "behaviour_weight_floor",
        ] {
            assert!(
                !text.contains(key),
                "off, {key} is not written (older files' hashes hold)"
            );
        }
        let sets = [
            "coma_dial.critic_time_feature=true",
            "coma_dial.entropy_coefficient=0.01",
            "coma_dial.behaviour_weight_floor=0.1",
        ]
        .map(String::from);
        let c = RunConfig::from_toml(&text, &sets, "t").unwrap();
        let hp = c.coma_dial.as_ref().unwrap();
        assert!(hp.critic_time_feature);
        assert_eq!(
            (hp.entropy_coefficient, hp.behaviour_weight_floor),
            (0.01, 0.1)
        );
        assert_ne!(c.hash(), preset.hash());
        let err = |set: &str| {
            RunConfig::from_toml(&text, &[set.to_string()], "t")
                .unwrap_err()
                .to_string()
        };
        assert!(err("coma_dial.entropy_coefficient=-1").contains("coma_dial.entropy_coefficient"));
        assert!(err("coma_dial.behaviour_weight_floor=2").contains("in [0, 1]"));
        // COMA-DIAL's options only: DIAL has no critic and no policy gradient.
        let dial = RunConfig::preset("speaker-listener-dial")
            .unwrap()
            .to_toml();
        assert!(
            RunConfig::from_toml(&dial, &["dial.entropy_coefficient=0.01".into()], "t").is_err()
        );
    }
}
