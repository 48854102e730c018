//! The resolved configuration of a training run: one TOML file, every hyperparameter visible.
//!
//! Presets (`presets/*.toml`, compiled into the binary) give one file per experiment of the
//! paper; `--set key=value` overrides any key of it (dotted for tables: `dial.learning_rate`),
//! and an unknown key is an error, not a silent no-op. The run directory keeps the resolved file
//! as `config.toml`, from which `--resume` and `eval` rebuild the run.
//!
//! One table per file here: [`EnvConfig`] (`env.rs`), [`UnitConfig`] and [`ChannelConfig`]
//! (`unit.rs`), [`DialConfig`] (`dial.rs`), [`ComaDialConfig`] (`coma_dial.rs`), each with the
//! checks of its values; the presets and budgets (`presets.rs`); `--set` and its suggestions
//! (`overrides.rs`). The trainer is [`Algorithm`]: a file holds a `[dial]` or a `[coma_dial]`
//! table, never both.

mod coma_dial;
mod dial;
mod env;
pub(crate) mod origin;
mod overrides;
mod presets;
#[cfg(test)]
mod tests;
mod unit;

use std::path::Path;

use burn_comm::Method;
use burn_comm_envs::matrix::MatrixConfig;
use serde::{Deserialize, Serialize};

pub use self::coma_dial::ComaDialConfig;
pub use self::dial::{DialConfig, OptimizerKind};
pub use self::env::{CustomEnv, EnvConfig, Message, PAPER_KINDS, PaperEnv};
pub(crate) use self::origin::Origins;
pub use self::origin::{Override, Source};
pub use self::presets::{Budget, PRESETS};
pub use self::unit::{ChannelConfig, UnitConfig};
use crate::error::TrainError;
pub use crate::experiment::schedule::Schedule;
use crate::roles::Recurrence;
use overrides::apply_set;

/// Everything a run needs; `config.toml` in the run directory.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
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
    /// The name of the user's own networks the run trained (a
    /// [`crate::networks::NetFactory`]'s, recorded by the trainer; such a run is resumed
    /// through the library with the same factory). None: the paper's networks.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub networks: Option<String>,
    /// The environment.
    pub env: EnvConfig,
    /// The unit.
    pub unit: UnitConfig,
    /// The bit-flip channel, where the experiment has one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub channel: Option<ChannelConfig>,
    /// The trainer and its hyperparameters: the file's `[dial]` or `[coma_dial]` table.
    #[serde(flatten)]
    pub algorithm: Algorithm,
}

/// The trainer a configuration names, with its hyperparameters.
#[derive(Clone, Debug, PartialEq)]
pub enum Algorithm {
    /// DIAL with deep Q-learning (`[dial]`).
    Dial(DialConfig),
    /// COMA-DIAL (`[coma_dial]`).
    ComaDial(ComaDialConfig),
}

impl Algorithm {
    /// The trainer's name: `dial` or `coma-dial`.
    pub fn name(&self) -> &'static str {
        match self {
            Algorithm::Dial(_) => "dial",
            Algorithm::ComaDial(_) => "coma-dial",
        }
    }
}

// `[dial]` or `[coma_dial]`, the table a file has always had (its config hash holds). Flattened
// into `RunConfig`, the trainer's table is the only key left for it, so any other key left over
// is unknown: refused as `deny_unknown_fields` would (which does not combine with `flatten`).
impl Serialize for Algorithm {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut map = s.serialize_map(Some(1))?;
        match self {
            Algorithm::Dial(d) => map.serialize_entry("dial", d)?,
            Algorithm::ComaDial(c) => map.serialize_entry("coma_dial", c)?,
        }
        map.end()
    }
}

impl<'de> Deserialize<'de> for Algorithm {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Tables;
        impl<'de> serde::de::Visitor<'de> for Tables {
            type Value = Algorithm;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("exactly one of the tables [dial] and [coma_dial]")
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(
                self,
                mut map: A,
            ) -> Result<Algorithm, A::Error> {
                let mut found: Option<Algorithm> = None;
                while let Some(key) = map.next_key::<String>()? {
                    let table = match key.as_str() {
                        "dial" => Algorithm::Dial(map.next_value()?),
                        "coma_dial" => Algorithm::ComaDial(map.next_value()?),
                        other => {
                            return Err(serde::de::Error::unknown_field(other, RUN_CONFIG_KEYS));
                        }
                    };
                    if found.replace(table).is_some() {
                        return Err(serde::de::Error::custom(TABLES_BOTH));
                    }
                }
                found.ok_or_else(|| serde::de::Error::custom(TABLES_NEITHER))
            }
        }
        d.deserialize_map(Tables)
    }
}

/// The keys of a run's file, as an unknown key's message lists them.
const RUN_CONFIG_KEYS: &[&str] = &[
    "experiment",
    "method",
    "seed",
    "iterations",
    "eval_every",
    "eval_episodes",
    "checkpoint_every",
    "label",
    "networks",
    "env",
    "unit",
    "channel",
    "dial",
    "coma_dial",
];
const TABLES_BOTH: &str =
    "dial / coma_dial must be exactly one of the tables [dial] and [coma_dial], got both";
const TABLES_NEITHER: &str =
    "dial / coma_dial must be exactly one of the tables [dial] and [coma_dial], got neither";

fn bad(field: &str, expected: &str, value: impl ToString) -> TrainError {
    TrainError::Value {
        field: field.to_string(),
        expected: expected.to_string(),
        value: value.to_string(),
    }
}

fn check_hidden(field: &str, layers: &[usize]) -> Result<(), TrainError> {
    if layers.contains(&0) {
        return Err(bad(field, "layer sizes ≥ 1", format!("{layers:?}")));
    }
    Ok(())
}

fn is_false(v: &bool) -> bool {
    !*v
}

fn is_zero_f64(v: &f64) -> bool {
    *v == 0.0
}

/// A configuration read from its text and overrides, with where each of its values came from
/// (for the errors of the checks that follow, such as an unregistered environment).
pub(crate) struct Resolved {
    /// The validated configuration.
    pub(crate) config: RunConfig,
    /// Where its values came from.
    pub(crate) origins: Origins,
}

impl RunConfig {
    /// Parses `text` (the file `source`, as messages name it), applies the `key=value`
    /// overrides of `--set`, and validates.
    pub fn from_toml(text: &str, sets: &[String], source: &str) -> Result<Self, TrainError> {
        let sets: Vec<Override> = sets.iter().map(Override::set).collect();
        Self::read(text, Source::File(source.to_string()), &sets)
    }

    /// Parses `text`, applies `overrides`, and validates. An error names the key, its value as
    /// written, where it came from (the override, `FILE:LINE:COLUMN`, or the preset's line) and
    /// what is expected.
    pub fn read(text: &str, source: Source, overrides: &[Override]) -> Result<Self, TrainError> {
        Self::resolve(text, source, overrides).map(|r| r.config)
    }

    pub(crate) fn resolve(
        text: &str,
        source: Source,
        overrides: &[Override],
    ) -> Result<Resolved, TrainError> {
        let origins = Origins::new(source, text, overrides);
        // The parser's report: line, column and the offending line.
        let mut table: toml::Table = text
            .parse()
            .map_err(|e: toml::de::Error| TrainError::Malformed(origins.name(), e.to_string()))?;
        for over in overrides {
            apply_set(&mut table, over)?;
        }
        let config: RunConfig = toml::Value::Table(table.clone())
            .try_into()
            .map_err(|e: toml::de::Error| origins.unreadable(&table, e.message()))?;
        config.validate().map_err(|e| origins.locate(e))?;
        Ok(Resolved { config, origins })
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

    /// DIAL's hyperparameters, in a DIAL run.
    pub fn dial(&self) -> Option<&DialConfig> {
        match &self.algorithm {
            Algorithm::Dial(d) => Some(d),
            Algorithm::ComaDial(_) => None,
        }
    }

    /// COMA-DIAL's hyperparameters, in a COMA-DIAL run.
    pub fn coma_dial(&self) -> Option<&ComaDialConfig> {
        match &self.algorithm {
            Algorithm::Dial(_) => None,
            Algorithm::ComaDial(c) => Some(c),
        }
    }

    /// DIAL's hyperparameters to edit, in a DIAL run.
    pub fn dial_mut(&mut self) -> Option<&mut DialConfig> {
        match &mut self.algorithm {
            Algorithm::Dial(d) => Some(d),
            Algorithm::ComaDial(_) => None,
        }
    }

    /// COMA-DIAL's hyperparameters to edit, in a COMA-DIAL run.
    pub fn coma_dial_mut(&mut self) -> Option<&mut ComaDialConfig> {
        match &mut self.algorithm {
            Algorithm::Dial(_) => None,
            Algorithm::ComaDial(c) => Some(c),
        }
    }

    /// E, whichever the trainer.
    pub fn episodes_per_iteration(&self) -> usize {
        match &self.algorithm {
            Algorithm::Dial(d) => d.episodes_per_iteration,
            Algorithm::ComaDial(c) => c.episodes_per_iteration,
        }
    }

    /// Sets E, whichever the trainer.
    pub fn set_episodes_per_iteration(&mut self, e: usize) {
        match &mut self.algorithm {
            Algorithm::Dial(d) => d.episodes_per_iteration = e,
            Algorithm::ComaDial(c) => c.episodes_per_iteration = e,
        }
    }

    /// The matrix game's configuration, if the environment is one.
    pub fn matrix(&self) -> Option<MatrixConfig> {
        match self.env {
            EnvConfig::Paper(PaperEnv::Matrix {
                n_agents, n_values, ..
            }) => Some(MatrixConfig::new(n_agents, n_values).with_bits(self.env.message().width())),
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
        self.validate_unit()?;
        self.validate_matrix_message()?;
        self.validate_channel()?;
        self.validate_schedule()?;
        match &self.algorithm {
            Algorithm::Dial(d) => {
                d.validate()?;
                // A registered environment's episode length is its own: checked when built.
                let custom = matches!(self.env, EnvConfig::Custom(_));
                if d.recurrence() == Recurrence::OneStep && self.matrix().is_none() && !custom {
                    // Each call is one step from the zero state: no hidden state is carried.
                    return Err(bad(
                        "dial.recurrent_anet",
                        "false outside the one-step matrix games",
                        true,
                    ));
                }
                Ok(())
            }
            Algorithm::ComaDial(c) => c.validate(),
        }
    }

    /// A matrix game's symbols must tell its M values apart.
    fn validate_matrix_message(&self) -> Result<(), TrainError> {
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
        Ok(())
    }

    /// The iterations, evaluations and checkpoints.
    fn validate_schedule(&self) -> Result<(), TrainError> {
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
        Ok(())
    }
}
