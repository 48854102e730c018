//! The environment table (`[env]`): which environment, by its registered name (`kind`), and
//! what a sender sends. The paper's four kinds have their fields here ([`PaperEnv`]); any
//! other kind is an environment registered by a user ([`crate::experiment::registry`]), whose
//! table goes to its constructor ([`CustomEnv`]).

use serde::{Deserialize, Serialize};

use super::bad;
use crate::error::TrainError;

/// The environment of a run.
#[derive(Clone, Debug, PartialEq)]
pub enum EnvConfig {
    /// One of the paper's environments.
    Paper(PaperEnv),
    /// An environment registered by name ([`crate::experiment::registry::Registry::env`]).
    Custom(CustomEnv),
}

/// The paper's environments, each with its own fields.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum PaperEnv {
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

/// The kinds of [`PaperEnv`], as `[env] kind` names them.
pub const PAPER_KINDS: [&str; 4] = [
    "matrix",
    "speaker-listener",
    "simple-reference",
    "parallel-speaker-listener",
];

/// An environment of your own: `[env] kind = "NAME"` names its registered constructor, the
/// message fields say what a sender sends (as for the paper's), and every other key of the
/// table is the constructor's ([`crate::experiment::registry::EnvTable`]).
#[derive(Clone, Debug, PartialEq)]
pub struct CustomEnv {
    /// The registered name.
    pub kind: String,
    /// Message bits per sender.
    pub bits: usize,
    /// Symbols per message, with `vocab_size` (default 1).
    pub message_length: Option<usize>,
    /// K: messages of `message_length` symbols from a vocabulary of K, in place of `bits`.
    pub vocab_size: Option<usize>,
    /// The rest of the table, for the constructor.
    pub table: toml::Table,
}

impl CustomEnv {
    /// `[env] kind = "KIND"` with `bits` message bits and nothing else.
    pub fn new(kind: &str, bits: usize) -> Self {
        Self {
            kind: kind.to_string(),
            bits,
            message_length: None,
            vocab_size: None,
            table: toml::Table::new(),
        }
    }

    /// This table with `key = value` for the constructor.
    pub fn with(mut self, key: &str, value: impl Into<toml::Value>) -> Self {
        self.table.insert(key.to_string(), value.into());
        self
    }
}

fn is_zero(v: &usize) -> bool {
    *v == 0
}

impl Serialize for EnvConfig {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        match self {
            EnvConfig::Paper(p) => p.serialize(s),
            EnvConfig::Custom(c) => {
                let mut map = s.serialize_map(None)?;
                map.serialize_entry("kind", &c.kind)?;
                if c.bits != 0 {
                    map.serialize_entry("bits", &c.bits)?;
                }
                if let Some(l) = c.message_length {
                    map.serialize_entry("message_length", &l)?;
                }
                if let Some(k) = c.vocab_size {
                    map.serialize_entry("vocab_size", &k)?;
                }
                for (k, v) in &c.table {
                    map.serialize_entry(k, v)?;
                }
                map.end()
            }
        }
    }
}

impl<'de> Deserialize<'de> for EnvConfig {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        let mut table = toml::Table::deserialize(d)?;
        let kind = match table.get("kind") {
            Some(toml::Value::String(k)) => k.clone(),
            Some(other) => {
                return Err(D::Error::custom(format!(
                    "env.kind must be an environment's name, got {other}"
                )));
            }
            None => return Err(D::Error::missing_field("kind")),
        };
        if PAPER_KINDS.contains(&kind.as_str()) {
            return PaperEnv::deserialize(toml::Value::Table(table))
                .map(EnvConfig::Paper)
                .map_err(|e| D::Error::custom(e.message()));
        }
        table.remove("kind");
        let mut count = |key: &str| -> Result<Option<usize>, D::Error> {
            match table.remove(key) {
                None => Ok(None),
                Some(toml::Value::Integer(v)) if v >= 0 => Ok(Some(v as usize)),
                Some(other) => Err(D::Error::custom(format!(
                    "env.{key} must be a whole number ≥ 0, got {other}"
                ))),
            }
        };
        Ok(EnvConfig::Custom(CustomEnv {
            bits: count("bits")?.unwrap_or(0),
            message_length: count("message_length")?,
            vocab_size: count("vocab_size")?,
            kind,
            table,
        }))
    }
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
    /// The registered name: `[env] kind`.
    pub fn kind(&self) -> &str {
        match self {
            EnvConfig::Paper(PaperEnv::Matrix { .. }) => PAPER_KINDS[0],
            EnvConfig::Paper(PaperEnv::SpeakerListener { .. }) => PAPER_KINDS[1],
            EnvConfig::Paper(PaperEnv::SimpleReference { .. }) => PAPER_KINDS[2],
            EnvConfig::Paper(PaperEnv::ParallelSpeakerListener { .. }) => PAPER_KINDS[3],
            EnvConfig::Custom(c) => &c.kind,
        }
    }

    /// The message fields: (bits, message_length, vocab_size).
    fn message_fields(&self) -> (usize, Option<usize>, Option<usize>) {
        match self {
            EnvConfig::Paper(
                PaperEnv::Matrix {
                    bits,
                    message_length,
                    vocab_size,
                    ..
                }
                | PaperEnv::SpeakerListener {
                    bits,
                    message_length,
                    vocab_size,
                }
                | PaperEnv::SimpleReference {
                    bits,
                    message_length,
                    vocab_size,
                }
                | PaperEnv::ParallelSpeakerListener {
                    bits,
                    message_length,
                    vocab_size,
                    ..
                },
            ) => (*bits, *message_length, *vocab_size),
            EnvConfig::Custom(c) => (c.bits, c.message_length, c.vocab_size),
        }
    }

    /// The message each sender sends: `vocab_size` (with `message_length`, default 1) makes
    /// symbol messages, otherwise `bits` bits.
    pub fn message(&self) -> Message {
        let (bits, length, vocab) = self.message_fields();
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
    pub(super) fn validate_message(&self) -> Result<(), TrainError> {
        let (bits, length, _) = self.message_fields();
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
