//! Positional and bag-of-symbols disentanglement (Chaabouni et al., 2020, *Compositionality and
//! Generalization in Emergent Languages*; EGG's `Disent`).
//!
//! Both score a set of "message features" — each message position (PosDis), or how often each
//! symbol occurs in the message (BosDis) — by how much more one attribute explains a feature
//! than the next best does:
//!
//! ```text
//! score = 1/|J| · Σ_{j ∈ J} (I(a_(1); f_j) − I(a_(2); f_j)) / H(f_j)
//! ```
//!
//! with a_(1), a_(2) the attributes of the largest and second largest mutual information with
//! feature f_j, H and I in bits over the items' empirical distribution, and J the features that
//! are not constant (H(f_j) > 0). 1: every varying feature encodes one attribute alone.

use std::collections::HashMap;
use std::hash::Hash;

use super::{LanguageError, check_counts, check_lengths};

/// Positional disentanglement of `messages` for the `attributes` of their meanings: each
/// position of the messages (all of one length: pad them as the receiver reads them, e.g. with
/// the end-of-sequence symbol) as a feature. NaN where every position is constant, as EGG gives.
///
/// # Errors
/// Not one message per meaning, an empty set, fewer than 2 attributes, attributes or messages
/// of different lengths.
///
/// ```
/// use burn_comm::language::posdis;
/// // Position 0 names attribute 0, position 1 attribute 1: PosDis 1.
/// let attributes = vec![vec![0, 0], vec![0, 1], vec![1, 0], vec![1, 1]];
/// let messages = vec![vec![3, 5], vec![3, 6], vec![4, 5], vec![4, 6]];
/// assert!((posdis(&attributes, &messages)? - 1.0).abs() < 1e-12);
/// # Ok::<(), burn_comm::language::LanguageError>(())
/// ```
pub fn posdis(attributes: &[Vec<usize>], messages: &[Vec<usize>]) -> Result<f64, LanguageError> {
    check_attributes(attributes, messages)?;
    let why = "PosDis reads each position as a feature (pad the messages to one length)";
    let positions = check_lengths(messages, "message", why)?;
    let features: Vec<Vec<usize>> = (0..positions)
        .map(|j| messages.iter().map(|m| m[j]).collect())
        .collect();
    Ok(gap_over_features(attributes, &features))
}

/// Bag-of-symbols disentanglement of `messages` (symbols below `vocab_size`, any lengths) for
/// the `attributes` of their meanings: the count of each symbol 1..K in a message as a
/// feature (symbol 0, the end-of-sequence symbol, left out). NaN where every count is constant.
///
/// # Errors
/// Not one message per meaning, an empty set, fewer than 2 attributes, attributes of different
/// lengths, a vocabulary under 2, a symbol ≥ `vocab_size`.
pub fn bosdis(
    attributes: &[Vec<usize>],
    messages: &[Vec<usize>],
    vocab_size: usize,
) -> Result<f64, LanguageError> {
    check_attributes(attributes, messages)?;
    if vocab_size < 2 {
        return Err(LanguageError::VocabSize(vocab_size));
    }
    for (index, m) in messages.iter().enumerate() {
        if let Some(&symbol) = m.iter().find(|&&s| s >= vocab_size) {
            return Err(LanguageError::SymbolOutOfRange {
                index,
                symbol,
                vocab_size,
            });
        }
    }
    let features: Vec<Vec<usize>> = (1..vocab_size)
        .map(|v| {
            (messages.iter())
                .map(|m| m.iter().filter(|&&s| s == v).count())
                .collect()
        })
        .collect();
    Ok(gap_over_features(attributes, &features))
}

fn check_attributes(
    attributes: &[Vec<usize>],
    messages: &[Vec<usize>],
) -> Result<(), LanguageError> {
    check_counts(attributes.len(), messages.len())?;
    let why = "meanings are vectors of one length";
    let n_attributes = check_lengths(attributes, "meaning", why)?;
    if n_attributes < 2 {
        return Err(LanguageError::TooFewAttributes(n_attributes));
    }
    Ok(())
}

/// The mean over non-constant features of (largest − second largest mutual information with
/// an attribute) / the feature's entropy.
fn gap_over_features(attributes: &[Vec<usize>], features: &[Vec<usize>]) -> f64 {
    let columns: Vec<Vec<usize>> = (0..attributes[0].len())
        .map(|i| attributes.iter().map(|a| a[i]).collect())
        .collect();
    let (mut sum, mut varying) = (0.0, 0usize);
    for feature in features {
        let entropy_f = entropy(feature);
        if entropy_f <= 0.0 {
            continue;
        }
        let mut information: Vec<f64> = (columns.iter())
            .map(|a| mutual_information(a, feature))
            .collect();
        information.sort_by(|x, y| y.total_cmp(x));
        sum += (information[0] - information[1]) / entropy_f;
        varying += 1;
    }
    sum / varying as f64
}

/// H in bits of the empirical distribution of `values`.
fn entropy<T: Eq + Hash>(values: &[T]) -> f64 {
    let mut counts: HashMap<&T, usize> = HashMap::new();
    for v in values {
        *counts.entry(v).or_default() += 1;
    }
    let n = values.len() as f64;
    // Summed in sorted order: the same bits on every run (a HashMap iterates in any order).
    let mut counts: Vec<usize> = counts.into_values().collect();
    counts.sort_unstable();
    -counts
        .iter()
        .map(|&c| {
            let p = c as f64 / n;
            p * p.log2()
        })
        .sum::<f64>()
}

/// I(x; y) = H(x) + H(y) − H(x, y), in bits.
fn mutual_information(x: &[usize], y: &[usize]) -> f64 {
    let joint: Vec<(usize, usize)> = x.iter().copied().zip(y.iter().copied()).collect();
    entropy(x) + entropy(y) - entropy(&joint)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn entropy_and_mutual_information_are_in_bits() {
        assert_eq!(entropy(&[1, 2, 3, 4]), 2.0);
        assert_eq!(entropy(&[5, 5, 5]), 0.0);
        let x = [0, 0, 1, 1];
        assert_eq!(mutual_information(&x, &[7, 7, 8, 8]), 1.0, "a copy");
        assert_eq!(mutual_information(&x, &[0, 1, 0, 1]), 0.0, "independent");
    }

    /// Chaabouni et al. (2020), appendix 8.2: a miniature language with BosDis 1 (EGG's
    /// doctest).
    #[test]
    fn the_papers_miniature_language_has_bosdis_one() {
        let attributes: Vec<Vec<usize>> = (0..16).map(|i| vec![i / 4, i % 4]).collect();
        let messages = [
            [0, 0, 4],
            [0, 0, 5],
            [0, 0, 6],
            [0, 0, 7],
            [1, 4, 1],
            [1, 5, 1],
            [1, 6, 1],
            [1, 7, 1],
            [2, 4, 2],
            [2, 5, 2],
            [2, 6, 2],
            [2, 7, 2],
            [3, 4, 3],
            [3, 3, 5],
            [3, 3, 6],
            [3, 3, 7],
        ]
        .map(|m| m.to_vec())
        .to_vec();
        // EGG's doctest passes vocab_size = 3 and counts symbols 1 and 2 only, ignoring 3–7;
        // here every symbol is in the vocabulary, and EGG gives 1 on all 8 too (and PosDis
        // 0.429163: the language is not positional).
        assert!((bosdis(&attributes, &messages, 8).unwrap() - 1.0).abs() < 1e-12);
        assert!((posdis(&attributes, &messages).unwrap() - 0.429_163).abs() < 1e-6);
    }

    #[test]
    fn a_constant_language_has_no_varying_feature() {
        let attributes = vec![vec![0, 0], vec![0, 1], vec![1, 0]];
        assert!(
            posdis(&attributes, &[vec![1, 2], vec![1, 2], vec![1, 2]])
                .unwrap()
                .is_nan()
        );
    }

    #[test]
    fn bad_sets_are_refused_with_the_value_named() {
        let two = vec![vec![0, 1], vec![1, 0]];
        let e = posdis(&[vec![0], vec![1]], &[vec![1], vec![2]]).unwrap_err();
        assert_eq!(
            e.to_string(),
            "meanings of 1 attribute: disentanglement needs at least 2"
        );
        let e = posdis(&two, &[vec![1], vec![2, 3]]).unwrap_err();
        assert!(
            e.to_string()
                .starts_with("message 1 has 2 entries, message 0 has 1"),
            "{e}"
        );
        let e = bosdis(&two, &[vec![1], vec![4]], 4).unwrap_err();
        assert_eq!(
            e.to_string(),
            "message 1 holds symbol 4, outside the vocabulary of 4"
        );
        assert_eq!(
            bosdis(&two, &[vec![1], vec![0]], 1),
            Err(LanguageError::VocabSize(1))
        );
        assert_eq!(posdis(&[], &[]), Err(LanguageError::Empty));
        assert_eq!(
            posdis(&two, &[vec![1]]),
            Err(LanguageError::CountMismatch {
                meanings: 2,
                messages: 1
            })
        );
    }
}
