//! Measures of the language agents form: how its messages relate to what they are about.
//!
//! Each function reads a set of items, the meaning of each (what the sender saw: a vector of
//! attribute values) and its message (the symbols the receiver reads, up to and including the
//! first end-of-sequence symbol where the messages have one), and gives one number, as EGG's
//! `egg/core/language_analysis.py` does (its golden values are in the tests):
//!
//! - [`topographic_similarity`]: the Spearman correlation between the distances of every pair
//!   of meanings and those of their messages (1: similar meanings get similar messages);
//! - [`posdis`]: positional disentanglement, how far each message position encodes one
//!   attribute alone (Chaabouni et al., 2020);
//! - [`bosdis`]: bag-of-symbols disentanglement, the same for how often each symbol occurs.
//!
//! They are plain functions on slices: any model's messages, from any unit.

mod disent;
mod topsim;

pub use disent::{bosdis, posdis};
pub use topsim::{MeaningDistance, MessageDistance, TopSim, TopSimConfig, topographic_similarity};

/// Every measure of a language at once ([`measures`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Measures {
    /// Topographic similarity, Hamming distances between meanings.
    pub topsim: TopSim,
    /// Positional disentanglement.
    pub posdis: f64,
    /// Bag-of-symbols disentanglement.
    pub bosdis: f64,
    /// Symbols per message, the end symbol included.
    pub mean_length: f64,
}

/// The measures of `messages` (symbols of a vocabulary of `vocab_size`; a bit is a symbol of 2)
/// about `meanings` (attribute vectors): topographic similarity with Hamming distances between
/// meanings and `message_distance` between messages ([`TopSimConfig`]'s defaults otherwise),
/// PosDis over the messages padded with end symbols (0) to the longest, as EGG's padded
/// messages are (it reads positions), BosDis (symbol 0 left out, as EGG's), and the mean
/// length.
pub fn measures(
    meanings: &[Vec<usize>],
    messages: &[Vec<usize>],
    vocab_size: usize,
    message_distance: MessageDistance,
) -> Result<Measures, LanguageError> {
    let longest = messages.iter().map(Vec::len).max().unwrap_or(0);
    let padded: Vec<Vec<usize>> = (messages.iter())
        .map(|m| {
            let end = std::iter::repeat(0);
            m.iter().copied().chain(end).take(longest).collect()
        })
        .collect();
    let as_numbers: Vec<Vec<f64>> = (meanings.iter())
        .map(|m| m.iter().map(|&v| v as f64).collect())
        .collect();
    let config = TopSimConfig {
        message_distance,
        ..TopSimConfig::default()
    };
    Ok(Measures {
        topsim: topographic_similarity(&as_numbers, messages, &config)?,
        posdis: posdis(meanings, &padded)?,
        bosdis: bosdis(meanings, messages, vocab_size)?,
        mean_length: messages.iter().map(Vec::len).sum::<usize>() as f64 / messages.len() as f64,
    })
}

/// Input that no measure of a language is defined on; the message names the value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LanguageError {
    /// No items.
    #[error("the set of items is empty")]
    Empty,
    /// Fewer items than pairs need.
    #[error("{0} item: a distance between pairs needs at least 2")]
    TooFewItems(usize),
    /// Not one message per meaning.
    #[error("{meanings} meanings but {messages} messages: one message per meaning")]
    CountMismatch {
        /// Meanings given.
        meanings: usize,
        /// Messages given.
        messages: usize,
    },
    /// An item whose vector is not as long as the first's.
    #[error("{what} {index} has {len} entries, {what} 0 has {expected}: {why}")]
    LengthMismatch {
        /// `meaning` or `message`.
        what: &'static str,
        /// Its index.
        index: usize,
        /// Its length.
        len: usize,
        /// The first item's.
        expected: usize,
        /// Why they must agree.
        why: &'static str,
    },
    /// A symbol outside the vocabulary.
    #[error("message {index} holds symbol {symbol}, outside the vocabulary of {vocab_size}")]
    SymbolOutOfRange {
        /// The message.
        index: usize,
        /// The symbol.
        symbol: usize,
        /// K.
        vocab_size: usize,
    },
    /// Disentanglement compares attributes: it needs two at least.
    #[error("meanings of {0} attribute: disentanglement needs at least 2")]
    TooFewAttributes(usize),
    /// A vocabulary of one symbol (the end-of-sequence symbol alone).
    #[error("vocab_size = {0}: bag-of-symbols disentanglement needs at least 2 symbols")]
    VocabSize(usize),
    /// A meaning of zero norm under the cosine distance.
    #[error("meaning {0} is all zeros: its cosine distance is undefined")]
    ZeroMeaning(usize),
    /// A meaning entry that is not a finite number.
    #[error("meaning {index} entry {entry} is {value}: meanings must be finite")]
    NotFinite {
        /// The meaning.
        index: usize,
        /// The entry.
        entry: usize,
        /// Its value.
        value: f64,
    },
}

/// Checks one message per meaning and a non-empty set.
fn check_counts(meanings: usize, messages: usize) -> Result<(), LanguageError> {
    if meanings != messages {
        return Err(LanguageError::CountMismatch { meanings, messages });
    }
    if meanings == 0 {
        return Err(LanguageError::Empty);
    }
    Ok(())
}

/// Checks that every row is as long as the first.
fn check_lengths<T>(
    rows: &[Vec<T>],
    what: &'static str,
    why: &'static str,
) -> Result<usize, LanguageError> {
    let expected = rows.first().map_or(0, Vec::len);
    match rows.iter().position(|r| r.len() != expected) {
        Some(index) => Err(LanguageError::LengthMismatch {
            what,
            index,
            len: rows[index].len(),
            expected,
            why,
        }),
        None => Ok(expected),
    }
}
