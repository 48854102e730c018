//! The environment table (`[env]`): which of the paper's environments, and what a sender sends.

use serde::{Deserialize, Serialize};

use super::bad;
use crate::error::TrainError;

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
    pub(super) fn validate_message(&self) -> Result<(), TrainError> {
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
