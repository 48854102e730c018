//! Topographic similarity: the Spearman correlation between meaning distances and message
//! distances over pairs of items (Brighton and Kirby, 2006; EGG's `TopographicSimilarity`).

use super::{LanguageError, check_counts, check_lengths};

/// The distance between two meanings.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MeaningDistance {
    /// The fraction of entries that differ (scipy's `hamming`): for attribute vectors.
    Hamming,
    /// 1 − u·v / (‖u‖ ‖v‖) (scipy's `cosine`): for feature vectors.
    Cosine,
}

/// The distance between two messages.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MessageDistance {
    /// The fraction of positions that differ (messages of one length).
    Hamming,
    /// The Levenshtein distance over the mean of the two lengths (EGG's `edit`): for messages
    /// of any length; two empty messages are at distance 0.
    Edit,
}

/// How [`topographic_similarity`] measures and how many pairs it reads.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TopSimConfig {
    /// The distance between meanings (default Hamming).
    pub meaning_distance: MeaningDistance,
    /// The distance between messages (default edit).
    pub message_distance: MessageDistance,
    /// The most pairs read: with more pairs of items than that, this many pairs are drawn
    /// (uniformly, with replacement, two distinct items each, from a SplitMix64 stream)
    /// instead of all (default 500 000: all pairs of up to 1 000 items).
    pub max_pairs: usize,
    /// The seed of that draw (default 0).
    pub seed: u64,
}

impl Default for TopSimConfig {
    fn default() -> Self {
        Self {
            meaning_distance: MeaningDistance::Hamming,
            message_distance: MessageDistance::Edit,
            max_pairs: 500_000,
            seed: 0,
        }
    }
}

/// A topographic similarity and the pairs it was measured on.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TopSim {
    /// Spearman's ρ between the pairs' meaning and message distances, in [−1, 1]; NaN where
    /// either set of distances is constant (every message alike, say), as scipy gives.
    pub value: f64,
    /// The pairs read.
    pub pairs: usize,
    /// All pairs of the items, n (n − 1) / 2.
    pub all_pairs: usize,
    /// The seed the pairs were drawn with, where they are a sample (None: all pairs).
    pub seed: Option<u64>,
}

impl std::fmt::Display for TopSim {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.seed {
            None => write!(f, "{:.4} (all {} pairs)", self.value, self.all_pairs),
            Some(seed) => write!(
                f,
                "{:.4} ({} of {} pairs, drawn with seed {seed})",
                self.value, self.pairs, self.all_pairs
            ),
        }
    }
}

/// The topographic similarity of `messages` for `meanings`: Spearman's ρ (ties at their mean
/// rank) between d_meaning(i, j) and d_message(i, j) over the pairs i < j of items, all of
/// them up to `config.max_pairs`, a sample of that many drawn with `config.seed` above.
///
/// # Errors
/// Not one message per meaning, fewer than 2 items, meanings of different lengths or not
/// finite, messages of different lengths under the Hamming distance, a zero meaning under the
/// cosine distance, or `max_pairs` 0.
///
/// ```
/// use burn_comm::language::{topographic_similarity, TopSimConfig};
/// // Each attribute has its own symbol at its own place: a perfectly topographic language.
/// let meanings = vec![vec![0.0, 0.0], vec![0.0, 1.0], vec![1.0, 0.0], vec![1.0, 1.0]];
/// let messages = vec![vec![1, 3], vec![1, 4], vec![2, 3], vec![2, 4]];
/// let topsim = topographic_similarity(&meanings, &messages, &TopSimConfig::default())?;
/// assert!((topsim.value - 1.0).abs() < 1e-12 && topsim.pairs == 6);
/// # Ok::<(), burn_comm::language::LanguageError>(())
/// ```
pub fn topographic_similarity(
    meanings: &[Vec<f64>],
    messages: &[Vec<usize>],
    config: &TopSimConfig,
) -> Result<TopSim, LanguageError> {
    check_counts(meanings.len(), messages.len())?;
    let n = meanings.len();
    if n < 2 {
        return Err(LanguageError::TooFewItems(n));
    }
    check_lengths(meanings, "meaning", "meanings are vectors of one length")?;
    for (index, m) in meanings.iter().enumerate() {
        if let Some(entry) = m.iter().position(|v| !v.is_finite()) {
            let value = m[entry];
            return Err(LanguageError::NotFinite {
                index,
                entry,
                value,
            });
        }
        if config.meaning_distance == MeaningDistance::Cosine && m.iter().all(|&v| v == 0.0) {
            return Err(LanguageError::ZeroMeaning(index));
        }
    }
    if config.message_distance == MessageDistance::Hamming {
        let why = "the Hamming distance compares messages of one length (use Edit)";
        check_lengths(messages, "message", why)?;
    }
    if config.max_pairs == 0 {
        return Err(LanguageError::TooFewItems(0));
    }
    let all_pairs = n * (n - 1) / 2;
    let pairs: Vec<(usize, usize)> = if all_pairs <= config.max_pairs {
        (0..n)
            .flat_map(|i| (i + 1..n).map(move |j| (i, j)))
            .collect()
    } else {
        let mut state = config.seed;
        (0..config.max_pairs)
            .map(|_| {
                let i = below(&mut state, n);
                let j = (i + 1 + below(&mut state, n - 1)) % n;
                (i.min(j), i.max(j))
            })
            .collect()
    };
    let meaning: Vec<f64> = (pairs.iter())
        .map(|&(i, j)| meaning_distance(config.meaning_distance, &meanings[i], &meanings[j]))
        .collect();
    let message: Vec<f64> = (pairs.iter())
        .map(|&(i, j)| message_distance(config.message_distance, &messages[i], &messages[j]))
        .collect();
    Ok(TopSim {
        value: spearman(&meaning, &message),
        pairs: pairs.len(),
        all_pairs,
        seed: (all_pairs > config.max_pairs).then_some(config.seed),
    })
}

/// A draw in `0..n` from the SplitMix64 stream at `state` (Steele et al., 2014): the same
/// pairs for the same seed on every machine.
fn below(state: &mut u64, n: usize) -> usize {
    *state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^= z >> 31;
    ((u128::from(z) * n as u128) >> 64) as usize
}

fn meaning_distance(kind: MeaningDistance, u: &[f64], v: &[f64]) -> f64 {
    match kind {
        MeaningDistance::Hamming => hamming(u, v),
        // As scipy computes it (1 − u·v / √(u·u v·v), clipped to [0, 2]), so that pairs at
        // equal distances tie here as there.
        MeaningDistance::Cosine => {
            let dot = |x: &[f64], y: &[f64]| x.iter().zip(y).map(|(a, b)| a * b).sum::<f64>();
            let distance = 1.0 - dot(u, v) / (dot(u, u) * dot(v, v)).sqrt();
            distance.clamp(0.0, 2.0)
        }
    }
}

fn message_distance(kind: MessageDistance, x: &[usize], y: &[usize]) -> f64 {
    match kind {
        MessageDistance::Hamming => hamming(x, y),
        MessageDistance::Edit if x.is_empty() && y.is_empty() => 0.0,
        MessageDistance::Edit => levenshtein(x, y) as f64 / ((x.len() + y.len()) as f64 / 2.0),
    }
}

/// The fraction of positions where `x` and `y` differ (0 for empty vectors).
fn hamming<T: PartialEq>(x: &[T], y: &[T]) -> f64 {
    if x.is_empty() {
        return 0.0;
    }
    x.iter().zip(y).filter(|(a, b)| a != b).count() as f64 / x.len() as f64
}

/// The fewest insertions, deletions and substitutions that turn `x` into `y`.
fn levenshtein(x: &[usize], y: &[usize]) -> usize {
    let mut row: Vec<usize> = (0..=y.len()).collect();
    for (i, a) in x.iter().enumerate() {
        let mut diagonal = row[0];
        row[0] = i + 1;
        for (j, b) in y.iter().enumerate() {
            let substitute = diagonal + usize::from(a != b);
            diagonal = row[j + 1];
            row[j + 1] = substitute.min(row[j] + 1).min(diagonal + 1);
        }
    }
    row[y.len()]
}

/// Spearman's ρ: Pearson's correlation of the ranks, ties at their mean rank; NaN where either
/// side is constant.
fn spearman(x: &[f64], y: &[f64]) -> f64 {
    pearson(&ranks(x), &ranks(y))
}

/// Each value's rank from 1, ties at their mean rank.
fn ranks(values: &[f64]) -> Vec<f64> {
    let mut order: Vec<usize> = (0..values.len()).collect();
    order.sort_by(|&a, &b| values[a].total_cmp(&values[b]));
    let mut ranks = vec![0.0; values.len()];
    let mut start = 0;
    while start < order.len() {
        let mut end = start + 1;
        while end < order.len() && values[order[end]] == values[order[start]] {
            end += 1;
        }
        let mean = (start + end + 1) as f64 / 2.0; // ranks start + 1 ..= end
        for &i in &order[start..end] {
            ranks[i] = mean;
        }
        start = end;
    }
    ranks
}

fn pearson(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len() as f64;
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (a, b) in x.iter().zip(y) {
        let (da, db) = (a - mx, b - my);
        sxy += da * db;
        sxx += da * da;
        syy += db * db;
    }
    if sxx == 0.0 || syy == 0.0 {
        return f64::NAN;
    }
    sxy / (sxx * syy).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn levenshtein_counts_insertions_deletions_and_substitutions() {
        assert_eq!(levenshtein(&[1, 2, 3], &[1, 2, 3]), 0);
        assert_eq!(levenshtein(&[1, 2, 3], &[1, 3]), 1);
        assert_eq!(levenshtein(&[1, 2, 3], &[3, 2, 1]), 2);
        assert_eq!(levenshtein(&[], &[4, 4]), 2);
        // kitten → sitting: 3.
        let word = |s: &str| s.bytes().map(usize::from).collect::<Vec<_>>();
        assert_eq!(levenshtein(&word("kitten"), &word("sitting")), 3);
    }

    #[test]
    fn ties_take_their_mean_rank() {
        assert_eq!(ranks(&[3.0, 1.0, 3.0, 2.0]), [3.5, 1.0, 3.5, 2.0]);
        assert!((spearman(&[1.0, 2.0, 3.0], &[10.0, 20.0, 30.0]) - 1.0).abs() < 1e-15);
        assert!((spearman(&[1.0, 2.0, 3.0], &[3.0, 2.0, 1.0]) + 1.0).abs() < 1e-15);
        assert!(spearman(&[1.0, 1.0, 1.0], &[1.0, 2.0, 3.0]).is_nan());
    }

    #[test]
    fn above_max_pairs_a_seeded_sample_of_distinct_pairs_is_read_and_said() {
        let meanings: Vec<Vec<f64>> = (0..40)
            .map(|i| vec![(i % 5) as f64, (i / 5) as f64])
            .collect();
        let messages: Vec<Vec<usize>> = (0..40).map(|i| vec![i % 5, 5 + i / 5]).collect();
        let config = TopSimConfig {
            max_pairs: 300,
            seed: 7,
            ..TopSimConfig::default()
        };
        let sampled = topographic_similarity(&meanings, &messages, &config).unwrap();
        assert_eq!(
            (sampled.pairs, sampled.all_pairs, sampled.seed),
            (300, 780, Some(7))
        );
        assert_eq!(
            sampled,
            topographic_similarity(&meanings, &messages, &config).unwrap()
        );
        assert!(
            (sampled.value - 1.0).abs() < 1e-12,
            "a perfect language on any pairs"
        );
        assert_eq!(
            sampled.to_string(),
            "1.0000 (300 of 780 pairs, drawn with seed 7)"
        );
        let all = topographic_similarity(&meanings, &messages, &TopSimConfig::default()).unwrap();
        assert_eq!((all.pairs, all.seed), (780, None));
        assert_eq!(all.to_string(), "1.0000 (all 780 pairs)");
    }

    #[test]
    fn bad_sets_are_refused_with_the_value_named() {
        let config = TopSimConfig::default();
        let e = topographic_similarity(&[vec![0.0], vec![1.0]], &[vec![1]], &config);
        assert_eq!(
            e.unwrap_err().to_string(),
            "2 meanings but 1 messages: one message per meaning"
        );
        let e = topographic_similarity(&[], &[], &config).unwrap_err();
        assert_eq!(e, LanguageError::Empty);
        let e = topographic_similarity(&[vec![0.0]], &[vec![1]], &config).unwrap_err();
        assert_eq!(e, LanguageError::TooFewItems(1));
        let hamming = TopSimConfig {
            message_distance: MessageDistance::Hamming,
            ..config
        };
        let e = topographic_similarity(&[vec![0.0], vec![1.0]], &[vec![1], vec![1, 0]], &hamming);
        assert_eq!(
            e.unwrap_err().to_string(),
            "message 1 has 2 entries, message 0 has 1: the Hamming distance compares messages \
             of one length (use Edit)"
        );
        let cosine = TopSimConfig {
            meaning_distance: MeaningDistance::Cosine,
            ..config
        };
        let e = topographic_similarity(&[vec![1.0], vec![0.0]], &[vec![1], vec![2]], &cosine);
        assert_eq!(e.unwrap_err(), LanguageError::ZeroMeaning(1));
        let e = topographic_similarity(&[vec![1.0], vec![f64::NAN]], &[vec![1], vec![2]], &config);
        assert!(matches!(
            e.unwrap_err(),
            LanguageError::NotFinite { index: 1, .. }
        ));
    }
}
