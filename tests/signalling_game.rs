//! `examples/signalling_game.rs` learns through burn-train's `Learner`: a brief run on flex
//! names the held-out objects' attributes far above chance.
#![cfg(feature = "flex")]

#[allow(dead_code)]
#[path = "../examples/signalling_game.rs"]
mod game;

use burn_comm::Method;

/// 4 attributes of 4 values (256 objects, 51 held out), 4 symbols of K = 8 through ST-GS, 60
/// epochs. Chance is 0.25 per attribute; the bound asks for more than twice that on objects
/// never seen in training (full runs of every unit: README's signalling-game section).
#[test]
fn the_game_generalises_to_held_out_objects_through_burn_trains_learner() {
    let config = config(game::Estimator::Unit(Method::StGs), None, 60);
    let device = burn_comm::device::default_cpu_device().autodiff();
    let (model, train, held_out) = game::train(&config, &device);
    assert_eq!((train.len(), held_out.len()), (205, 51));
    assert!(held_out.iter().all(|o| !train.contains(o)));
    let device = device.without_autodiff();
    assert_held_out_above(&model, &held_out, &device, 0.5);
    // The protocol that generalises is compositional in part: similar objects get similar
    // messages (topographic similarity 0.570 here, a random language's ≈ 0), and positions and
    // symbols carry one attribute more than the others (PosDis 0.262, BosDis 0.094).
    let all: Vec<game::Object> = train.iter().chain(&held_out).cloned().collect();
    let language = game::language(&model, &all, &device).unwrap();
    assert_eq!(language.topsim.pairs, 256 * 255 / 2);
    println!(
        "topsim {}, posdis {:.3}, bosdis {:.3}",
        language.topsim, language.posdis, language.bosdis
    );
    assert!(language.topsim.value > 0.4, "{}", language.topsim);
    assert!(language.posdis > 0.0 && language.bosdis > 0.0);
}

/// The same game with messages of up to 4 symbols of K = 8 from a recurrent sender, symbol 0
/// ending a message (`--max-len 4`), ST-GS, 60 epochs: the held-out attributes far above
/// chance again (measured 0.657 per attribute), every message read up to its first end symbol.
#[test]
fn the_game_with_messages_of_up_to_four_symbols_generalises_and_ends_them_at_the_end_symbol() {
    let config = config(game::Estimator::Unit(Method::StGs), Some(4), 60);
    let device = burn_comm::device::default_cpu_device().autodiff();
    let (model, train, held_out) = game::train(&config, &device);
    let device = device.without_autodiff();
    assert_held_out_above(&model, &held_out, &device, 0.5);
    let all: Vec<game::Object> = train.iter().chain(&held_out).cloned().collect();
    for message in model.messages(&all, &device) {
        let end = message.iter().position(|&s| s == 0);
        assert!(
            message.len() <= 4 && end.is_none_or(|p| p + 1 == message.len()),
            "{message:?}"
        );
    }
    let language = game::language(&model, &all, &device).unwrap();
    assert!(language.topsim.value > 0.2, "{}", language.topsim);
}

/// The game of these tests with `unit`, `max_len` and `epochs`: 4 attributes of 4 values (256
/// objects, 51 held out), K = 8, 4 symbols (or up to `max_len`), hidden 128, Adam at 2e-3, seed 0.
fn config(unit: game::Estimator, max_len: Option<usize>, epochs: usize) -> game::GameConfig {
    game::GameConfig {
        unit,
        entropy: 0.1,
        vocab: 8,
        length: 4,
        binary: false,
        max_len,
        attributes: 4,
        values: 4,
        holdout: 0.2,
        hidden: 128,
        noise_std: 2.0,
        temperature: 1.0,
        epochs,
        batch_size: 32,
        learning_rate: 2e-3,
        seed: 0,
        artifacts: None,
        dashboard: false,
    }
}

/// Two epochs of each of the six estimators, with 4 symbols and with up to 4: every one trains
/// through the Learner and speaks a language the measures read.
#[test]
fn every_estimator_plays_two_epochs_with_fixed_and_variable_length_messages() {
    let device = burn_comm::device::default_cpu_device().autodiff();
    let estimators =
        (Method::ALL.iter().map(|&m| game::Estimator::Unit(m))).chain([game::Estimator::Reinforce]);
    for unit in estimators {
        for max_len in [None, Some(4)] {
            let (model, train, held_out) = game::train(&config(unit, max_len, 2), &device);
            let eval = device.clone().without_autodiff();
            let (attributes, object) = game::accuracy(&model, &held_out, &eval);
            let all: Vec<game::Object> = train.iter().chain(&held_out).cloned().collect();
            let language = game::language(&model, &all, &eval).unwrap();
            assert!(
                attributes
                    .iter()
                    .chain([&object])
                    .all(|a| (0.0..=1.0).contains(a))
                    && (1.0..=4.0).contains(&language.mean_length),
                "{unit:?} {max_len:?}: {attributes:?} {object} {}",
                language.mean_length
            );
        }
    }
}

/// REINFORCE (a mean baseline, entropy 0.1) with 4 symbols of K = 8, 60 epochs: held out above
/// 0.4 per attribute (measured 0.559; chance 0.25).
#[test]
fn reinforce_learns_the_game_well_above_chance() {
    let device = burn_comm::device::default_cpu_device().autodiff();
    let (model, _, held_out) = game::train(&config(game::Estimator::Reinforce, None, 60), &device);
    assert_held_out_above(&model, &held_out, &device.without_autodiff(), 0.4);
}

/// Asserts the mean held-out accuracy per attribute above `bound` (units in evaluation mode).
fn assert_held_out_above(
    model: &game::Signalling,
    held_out: &[game::Object],
    device: &burn::tensor::Device,
    bound: f64,
) {
    let (attributes, _) = game::accuracy(model, held_out, device);
    let mean = attributes.iter().sum::<f64>() / attributes.len() as f64;
    assert!(
        mean > bound,
        "held-out accuracy per attribute {attributes:?} (chance 0.25)"
    );
}

/// The Learner's language metric accumulates an epoch's batches and measures them as one set at
/// the epoch's end: "N/A" per batch, then `language::measures` of all the items; cleared for the
/// next epoch; undefined (N/A) where every message is alike.
#[test]
fn the_language_metric_measures_the_whole_epoch_at_its_end() {
    use burn::data::dataloader::Progress;
    use burn::train::metric::{Metric, MetricMetadata, Numeric};
    use burn_comm::language::{MessageDistance, measures};
    use burn_comm::learner::{LanguageInput, LanguageMeasure, LanguageMetric};
    let metadata = || MetricMetadata {
        progress: Progress {
            items_processed: 1,
            items_total: 1,
            unit: None,
        },
        iteration: Some(0),
        lr: None,
    };
    let meanings: Vec<Vec<usize>> = (0..9).map(|i| vec![i / 3, i % 3]).collect();
    // A compositional language but for two items.
    let mut messages: Vec<Vec<usize>> = meanings.iter().map(|m| vec![m[0] + 1, m[1] + 1]).collect();
    messages[4] = vec![3, 1];
    messages[7] = vec![1, 1];
    let whole = measures(&meanings, &messages, 4, MessageDistance::Hamming).unwrap();
    let measure_of = |measure: LanguageMeasure| match measure {
        LanguageMeasure::TopSim => whole.topsim.value,
        LanguageMeasure::PosDis => whole.posdis,
        LanguageMeasure::BosDis => whole.bosdis,
        LanguageMeasure::MeanLength => whole.mean_length,
    };
    let measures_all = [
        LanguageMeasure::TopSim,
        LanguageMeasure::PosDis,
        LanguageMeasure::BosDis,
        LanguageMeasure::MeanLength,
    ];
    for measure in measures_all {
        let mut metric = LanguageMetric::new(measure, 4, MessageDistance::Hamming);
        for (m, s) in meanings.chunks(4).zip(messages.chunks(4)) {
            let batch = LanguageInput {
                meanings: m.to_vec(),
                messages: s.to_vec(),
            };
            let entry = metric.update(&batch, &metadata()).unwrap();
            assert!(entry.is_not_available(), "{measure:?} per batch");
        }
        let entry = metric.compute().unwrap();
        let want = measure_of(measure);
        assert_eq!(metric.final_value().current(), want, "{measure:?}");
        assert_eq!(entry.serialized, want.to_string(), "{measure:?}");
        metric.clear();
        let alike = LanguageInput {
            meanings: meanings.clone(),
            messages: vec![vec![1, 1]; 9],
        };
        metric.update(&alike, &metadata()).unwrap();
        let entry = metric.compute().unwrap();
        if measure == LanguageMeasure::TopSim {
            assert!(entry.is_not_available(), "every message alike");
        }
    }
    // Neither a random language nor a perfect one: the test reads the accumulation.
    assert!(
        whole.topsim.value > 0.3 && whole.topsim.value < 1.0,
        "{}",
        whole.topsim
    );
}
