//! The language measures against EGG's own code (`tools/egg_language_golden.py`,
//! `tests/golden/language.json`): topographic similarity under each pair of distances, PosDis
//! and BosDis, on a compositional language with noise, a random one and a holistic one (64
//! meanings of 3 attributes, messages of 4 symbols from 6).

use burn_comm::language::{
    MeaningDistance, MessageDistance, TopSimConfig, bosdis, posdis, topographic_similarity,
};
use serde_json::Value;

fn rows<T>(v: &Value, cell: impl Fn(&Value) -> T) -> Vec<Vec<T>> {
    (v.as_array().unwrap().iter())
        .map(|r| r.as_array().unwrap().iter().map(&cell).collect())
        .collect()
}

#[test]
fn every_measure_matches_eggs_on_its_golden_languages() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/golden/language.json");
    let golden: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let cases = golden["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 3);
    let mut compared = 0;
    for case in cases {
        let name = case["name"].as_str().unwrap();
        let attributes = rows(&case["attributes"], |x| x.as_u64().unwrap() as usize);
        let messages = rows(&case["messages"], |x| x.as_u64().unwrap() as usize);
        let as_f64 = |r: &Vec<usize>| r.iter().map(|&a| a as f64).collect::<Vec<f64>>();
        let hamming_meanings: Vec<Vec<f64>> = attributes.iter().map(as_f64).collect();
        let cosine_meanings = rows(&case["cosine_meanings"], |x| x.as_f64().unwrap());
        for (key, want) in case["topsim"].as_object().unwrap() {
            let (meaning, message) = key.split_once('/').unwrap();
            let (meanings, meaning_distance) = match meaning {
                "hamming" => (&hamming_meanings, MeaningDistance::Hamming),
                _ => (&cosine_meanings, MeaningDistance::Cosine),
            };
            let message_distance = match message {
                "hamming" => MessageDistance::Hamming,
                _ => MessageDistance::Edit,
            };
            let config = TopSimConfig {
                meaning_distance,
                message_distance,
                ..TopSimConfig::default()
            };
            let got = topographic_similarity(meanings, &messages, &config).unwrap();
            assert_eq!(
                (got.pairs, got.seed),
                (64 * 63 / 2, None),
                "{name}: all pairs"
            );
            let want = want.as_f64().unwrap();
            assert!(
                (got.value - want).abs() <= 1e-12,
                "{name} {key}: {} vs EGG's {want}",
                got.value
            );
            compared += 1;
        }
        // EGG computes the entropies in float32 (torch): agreement to its precision.
        let vocab = case["vocab_size"].as_u64().unwrap() as usize;
        for (measure, got, want) in [
            (
                "posdis",
                posdis(&attributes, &messages).unwrap(),
                &case["posdis"],
            ),
            (
                "bosdis",
                bosdis(&attributes, &messages, vocab).unwrap(),
                &case["bosdis"],
            ),
        ] {
            let want = want.as_f64().unwrap();
            assert!(
                (got - want).abs() <= 1e-5,
                "{name} {measure}: {got} vs EGG's {want}"
            );
            compared += 1;
        }
    }
    assert_eq!(compared, 3 * (4 + 2));
}
