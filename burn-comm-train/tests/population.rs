//! Population training: member k of a population of P > 1 writes the run directory of its seed
//! trained alone (`Run`, a population of one), row for row.
//!
//! The tests that train run each in a process of its own (`in_own_process!`): Burn's CPU
//! RNG, which the networks are drawn from, is one generator per process, so in one process
//! they would take turns on `rng_lock`; in their own processes they run side by side.

#[macro_use]
#[path = "common/own_process.rs"]
mod own_process;

mod common;
use common::{SlopeSte, tempdir};

use std::path::{Path, PathBuf};
use std::sync::Arc;

use burn::tensor::Device;
use burn_comm::device::BackendKind;
use burn_comm::unit::ReferenceUnit;
use burn_comm::{Method, Unit};
use burn_comm_train::RunConfig;
use burn_comm_train::Setup;
use burn_comm_train::run::Run;

fn config(experiment: &str, seed: u64, iterations: usize) -> RunConfig {
    config_with(experiment, &[], seed, iterations)
}

/// The preset of `experiment` with `sets` (`key=value`) applied.
fn config_with(experiment: &str, sets: &[&str], seed: u64, iterations: usize) -> RunConfig {
    let text = RunConfig::preset(experiment).unwrap().to_toml();
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let mut c = RunConfig::from_toml(&text, &sets, experiment).unwrap();
    c.seed = seed;
    c.iterations = iterations;
    c.eval_every = 10;
    c.eval_episodes = 8;
    c.checkpoint_every = 20;
    c.set_episodes_per_iteration(8);
    c
}

/// `metrics.csv`'s rows without the wall-time column (the only one that may differ).
fn metrics(dir: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    text.lines()
        .map(|l| {
            let mut f: Vec<&str> = l.split(',').collect();
            f.remove(2);
            f.join(",")
        })
        .collect()
}

fn single(c: RunConfig, dir: &Path, device: &Device) -> Vec<String> {
    single_with(c, dir, device, None)
}

/// A single run (with a user's own `unit` where given) trained to the end: its metrics.
fn single_with(
    c: RunConfig,
    dir: &Path,
    device: &Device,
    unit: Option<Arc<dyn Unit>>,
) -> Vec<String> {
    let mut run = Run::create_with_unit(c, dir, true, device, unit).unwrap();
    run.train(None, |_, _| {}).unwrap().unwrap();
    metrics(dir)
}

fn population(configs: Vec<RunConfig>, root: &Path, device: &Device) -> Vec<Vec<String>> {
    population_with(configs, root, device, None)
}

/// The members' directories `root/seed-S`.
fn member_dirs(configs: &[RunConfig], root: &Path) -> Vec<PathBuf> {
    configs
        .iter()
        .map(|c| root.join(format!("seed-{}", c.seed)))
        .collect()
}

/// A population (with a user's own `unit` where given) trained to the end: each member's
/// metrics.
fn population_with(
    configs: Vec<RunConfig>,
    root: &Path,
    device: &Device,
    unit: Option<Arc<dyn Unit>>,
) -> Vec<Vec<String>> {
    let dirs = member_dirs(&configs, root);
    let mut run =
        Run::create_members(configs, &dirs, true, device, &Setup::with_unit(unit)).unwrap();
    run.train(None, |_, _| {}).unwrap().unwrap();
    dirs.iter().map(|d| metrics(d)).collect()
}

/// The columns (wall time removed) that are means over a member's rows of the batch: a
/// population reduces a row of `[P, n]` where the single run reduces a whole `[n]` tensor, so
/// they may round differently (eval_comm_amplitude, train_loss, train_comm_amplitude).
const REDUCED: [usize; 3] = [5, 6, 8];

/// Row for row, every field equal — bit for bit (as printed: the shortest string that reads
/// back as the same f32), except the reduced columns, within 1e-6 relative.
fn assert_same_rows(got: &[String], want: &[String], what: &str) {
    assert_eq!(got.len(), want.len(), "{what}: rows");
    assert!(want.len() > 2, "{what}: evaluated rows");
    for (g, w) in got.iter().zip(want) {
        for (i, (a, b)) in g.split(',').zip(w.split(',')).enumerate() {
            if a == b {
                continue;
            }
            let (x, y): (f64, f64) = (a.parse().unwrap(), b.parse().unwrap());
            assert!(
                REDUCED.contains(&i) && (x - y).abs() <= 1e-6 * y.abs().max(1.0),
                "{what}: column {i} differs: {g} vs {w}"
            );
        }
    }
}

fn devices() -> Vec<(BackendKind, Device)> {
    BackendKind::compiled()
        .into_iter()
        .filter(|b| *b != BackendKind::Wgpu)
        .map(|b| (b, b.device().unwrap().autodiff()))
        .collect()
}

/// The equivalence on `kind`: a population of 1 is the single run, and member k of a
/// population of 3 writes the single run of seed k, row for row, for 50 iterations.
fn members_write_the_metrics_of_their_single_runs_on(kind: BackendKind) {
    let tmp = tempdir(&format!("population-members-{kind:?}"));
    let device = kind.device().unwrap().autodiff();
    let cases = [
        ("simple-matrix", vec![3u64]),
        ("simple-matrix", vec![3, 4, 5]),
        ("error-correction", vec![3, 4, 5]),
        ("speaker-listener-dial", vec![3, 4, 5]),
        ("speaker-listener-coma", vec![3]),
        ("speaker-listener-coma", vec![3, 4, 5]),
    ];
    for (experiment, seeds) in cases {
        let configs: Vec<_> = seeds.iter().map(|&s| config(experiment, s, 50)).collect();
        let members = population(configs.clone(), &tmp.join("pop"), &device);
        for (c, got) in configs.into_iter().zip(&members) {
            let want = single(c, &tmp.join("single"), &device);
            assert_same_rows(got, &want, &format!("{kind:?} {experiment}"));
        }
    }
    std::fs::remove_dir_all(tmp).unwrap();
}

#[cfg(feature = "flex")]
#[test]
fn populations_of_one_and_three_write_the_metrics_of_their_single_runs_on_flex() {
    in_own_process!({
        members_write_the_metrics_of_their_single_runs_on(BackendKind::Flex);
    });
}

#[cfg(feature = "ndarray")]
#[test]
fn populations_of_one_and_three_write_the_metrics_of_their_single_runs_on_ndarray() {
    in_own_process!({
        members_write_the_metrics_of_their_single_runs_on(BackendKind::NdArray);
    });
}

/// Symbol messages: the categorical units' noise and the symbol channel's replacements per
/// member (error correction: 2 symbols of K = 4 through the channel; K = 256 on the complex
/// matrix; speaker listener COMA-DIAL with 2 symbols of K = 3).
#[test]
fn members_with_symbol_messages_write_the_metrics_of_their_single_runs() {
    in_own_process!({
        let tmp = tempdir("population-symbols");
        let symbols = ["env.bits=0", "env.vocab_size=4", "env.message_length=2"];
        let sl_symbols = ["env.bits=0", "env.vocab_size=3", "env.message_length=2"];
        // Flex only: the member streams are the same on ndarray (its categorical draws are tested
        // against its device RNG in burn-comm's tests/population.rs, its population path by the
        // tests above), and CI's time is better spent elsewhere.
        for (kind, device) in devices()
            .into_iter()
            .filter(|(k, _)| *k == BackendKind::Flex)
        {
            let cases: [(&str, &[&str]); 3] = [
                ("error-correction", &symbols),
                ("complex-matrix-symbols", &[]),
                ("speaker-listener-coma", &sl_symbols),
            ];
            for (experiment, sets) in cases {
                for method in ["st-gs", "dru"] {
                    let mut with_method = sets.to_vec();
                    let m = format!("method=\"{method}\"");
                    with_method.push(&m);
                    let configs: Vec<_> = [3u64, 4, 5]
                        .iter()
                        .map(|&s| config_with(experiment, &with_method, s, 30))
                        .collect();
                    assert!(
                        configs[0].message().vocab().is_some(),
                        "{experiment}: symbols"
                    );
                    let members = population(configs.clone(), &tmp.join("pop"), &device);
                    for (c, got) in configs.into_iter().zip(&members) {
                        let want = single(c, &tmp.join("single"), &device);
                        assert_same_rows(got, &want, &format!("{kind:?} {experiment} {method}"));
                    }
                }
            }
        }
        std::fs::remove_dir_all(tmp).unwrap();
    });
}

/// RMSprop (Burn's defaults, as the single run's): each member's squared average and momentum
/// buffer; with gradient clipping on too (complex matrix, c = 10; flex only, for CI's time).
#[test]
fn members_trained_with_rmsprop_write_the_metrics_of_their_single_runs() {
    in_own_process!({
        let tmp = tempdir("population-rmsprop");
        let cases: [(&str, &[&str]); 2] = [
            ("simple-matrix", &["dial.optimizer=rmsprop"]),
            (
                "complex-matrix",
                &["dial.optimizer=rmsprop", "dial.grad_clip_norm=10.0"],
            ),
        ];
        for (kind, device) in devices() {
            for (experiment, sets) in cases {
                if experiment == "complex-matrix" && kind != BackendKind::Flex {
                    continue;
                }
                let configs: Vec<_> = [3u64, 4, 5]
                    .iter()
                    .map(|&s| config_with(experiment, sets, s, 30))
                    .collect();
                let members = population(configs.clone(), &tmp.join("pop"), &device);
                for (c, got) in configs.into_iter().zip(&members) {
                    let want = single(c, &tmp.join("single"), &device);
                    assert_same_rows(got, &want, &format!("{kind:?} {experiment} rmsprop"));
                }
            }
        }
        std::fs::remove_dir_all(tmp).unwrap();
    });
}

/// The original DIAL's recurrent A-Net (embedding, GRU, output): each member's GRU layers
/// step as its single run's Burn `Gru`, and its evaluation streams start past its GRU's
/// Xavier-normal draws (error correction: the channel's flips draw right after them).
#[test]
fn members_with_recurrent_anets_write_the_metrics_of_their_single_runs() {
    in_own_process!({
        let tmp = tempdir("population-recurrent");
        let recurrent = ["dial.recurrent_anet=true"];
        for (kind, device) in devices() {
            for experiment in ["error-correction"] {
                let configs: Vec<_> = [3u64, 4, 5]
                    .iter()
                    .map(|&s| config_with(experiment, &recurrent, s, 30))
                    .collect();
                assert!(configs[0].dial().unwrap().recurrent_anet);
                let members = population(configs.clone(), &tmp.join("pop"), &device);
                for (c, got) in configs.into_iter().zip(&members) {
                    let want = single(c, &tmp.join("single"), &device);
                    assert_same_rows(got, &want, &format!("{kind:?} {experiment} recurrent"));
                }
            }
        }
        std::fs::remove_dir_all(tmp).unwrap();
    });
}

/// A user's own unit that takes its noise (`ReferenceUnit`: one of the five in plain tensor
/// ops, in place of another method): each member's noise drawn from its own stream as its
/// single run with the unit draws it from the device — bits through the channel (error
/// correction), symbols (categorical noise), COMA-DIAL (speaker listener); and resumed.
#[test]
fn members_with_a_users_unit_write_the_metrics_of_their_single_runs_with_it() {
    in_own_process!({
        let tmp = tempdir("population-users-unit");
        let symbols = ["env.bits=0", "env.vocab_size=4", "env.message_length=2"];
        let cases: [(&str, &[&str], Method); 3] = [
            ("error-correction", &[], Method::StDru),
            ("error-correction", &symbols, Method::StGs),
            ("speaker-listener-coma", &[], Method::Gs),
        ];
        for (kind, device) in devices() {
            for (experiment, sets, method) in cases {
                // ndarray: the bits case (its streams are those of flex; see the symbols test).
                if kind != BackendKind::Flex && experiment != "error-correction" {
                    continue;
                }
                let unit: Arc<dyn Unit> = Arc::new(ReferenceUnit::new(method));
                let mut sets = sets.to_vec();
                sets.push("method=\"ste\"");
                let configs: Vec<_> = [3u64, 4, 5]
                    .iter()
                    .map(|&s| config_with(experiment, &sets, s, 30))
                    .collect();
                let what = format!("{kind:?} {experiment} {}", unit.name());
                let members = population_with(
                    configs.clone(),
                    &tmp.join("pop"),
                    &device,
                    Some(unit.clone()),
                );
                for (c, got) in configs.into_iter().zip(&members) {
                    let want = single_with(c, &tmp.join("single"), &device, Some(unit.clone()));
                    assert_same_rows(got, &want, &what);
                }
            }
        }
        // Stopped at its checkpoint and resumed with the unit: the rows of the whole run; without
        // it, refused.
        let unit: Arc<dyn Unit> = Arc::new(ReferenceUnit::new(Method::StDru));
        let device = burn_comm::device::default_cpu_device().autodiff();
        let configs: Vec<_> = [3u64, 4]
            .iter()
            .map(|&s| config_with("error-correction", &["method=\"ste\""], s, 40))
            .collect();
        let whole = population_with(
            configs.clone(),
            &tmp.join("whole"),
            &device,
            Some(unit.clone()),
        );
        let dirs = member_dirs(&configs, &tmp.join("resumed"));
        let mut run = Run::create_members(
            configs,
            &dirs,
            true,
            &device,
            &Setup::with_unit(Some(unit.clone())),
        )
        .unwrap();
        assert!(run.train(Some(20), |_, _| {}).unwrap().is_none());
        drop(run);
        let err = Run::resume_members(&dirs, &device, &Setup::default())
            .err()
            .unwrap()
            .to_string();
        assert!(err.contains("`reference-st-dru`"), "{err}");
        let mut run = Run::resume_members(&dirs, &device, &Setup::with_unit(Some(unit))).unwrap();
        run.train(None, |_, _| {}).unwrap().unwrap();
        for (d, want) in dirs.iter().zip(&whole) {
            assert_eq!(&metrics(d), want, "{}", d.display());
        }
        std::fs::remove_dir_all(tmp).unwrap();
    });
}

#[test]
fn a_unit_drawing_its_own_noise_is_refused_before_anything_is_written() {
    let tmp = tempdir("population-own-noise");
    let device = burn_comm::device::default_cpu_device().autodiff();
    let configs: Vec<_> = [3u64, 4]
        .iter()
        .map(|&s| config("simple-matrix", s, 10))
        .collect();
    let dirs = member_dirs(&configs, &tmp);
    for d in &dirs {
        std::fs::create_dir_all(d).unwrap();
        std::fs::write(d.join("notes.txt"), "mine").unwrap();
    }
    let unit: Arc<dyn Unit> = Arc::new(SlopeSte);
    let err = Run::create_members(configs, &dirs, true, &device, &Setup::with_unit(Some(unit)))
        .err()
        .unwrap()
        .to_string();
    assert!(
        err.contains("unit `slope-ste` draws its own noise (Unit::noise_kind is None)"),
        "{err}"
    );
    for d in &dirs {
        let kept = std::fs::read_dir(d).unwrap().count();
        assert_eq!(kept, 1, "{}: only the file that was there", d.display());
    }
    std::fs::remove_dir_all(tmp).unwrap();
}

#[test]
fn members_never_influence_each_other() {
    in_own_process!({
        let tmp = tempdir("population-apart");
        let device = burn_comm::device::default_cpu_device().autodiff();
        for experiment in ["speaker-listener-dial", "speaker-listener-coma"] {
            let configs = |seeds: [u64; 3]| -> Vec<RunConfig> {
                seeds.iter().map(|&s| config(experiment, s, 30)).collect()
            };
            let a = population(configs([3, 4, 5]), &tmp.join("a"), &device);
            let b = population(configs([3, 9, 5]), &tmp.join("b"), &device);
            assert_eq!(a[0], b[0], "{experiment}: member 0, bit for bit");
            assert_eq!(a[2], b[2], "{experiment}: member 2, bit for bit");
            assert_ne!(a[1], b[1], "{experiment}: member 1 changed its seed");
        }
        std::fs::remove_dir_all(tmp).unwrap();
    });
}

/// Trains `dirs` as one population to the end, from their checkpoints where `resume`.
fn train_population(configs: Vec<RunConfig>, dirs: &[PathBuf], resume: bool, stop: Option<usize>) {
    let device = burn_comm::device::default_cpu_device().autodiff();
    let mut run = if resume {
        Run::resume_members(dirs, &device, &Setup::default()).unwrap()
    } else {
        Run::create_members(configs, dirs, true, &device, &Setup::default()).unwrap()
    };
    run.train(stop, |_, _| {}).unwrap();
}

#[test]
fn checkpoints_resume_a_population_as_its_single_runs_and_single_runs_as_a_population() {
    in_own_process!({
        for experiment in ["speaker-listener-dial", "speaker-listener-coma"] {
            resume_both_ways(experiment, &[]);
        }
        // The recurrent A-Net's GRU parameters in the optimizer files, both ways.
        resume_both_ways("error-correction", &["dial.recurrent_anet=true"]);
        // RMSprop's record (squared average, momentum buffer; no step count), both ways.
        resume_both_ways("simple-matrix", &["dial.optimizer=rmsprop"]);
    });
}

fn resume_both_ways(experiment: &str, sets: &[&str]) {
    let tmp = tempdir(&format!("population-resume-{experiment}-{}", sets.len()));
    let device = burn_comm::device::default_cpu_device().autodiff();
    let configs: Vec<_> = [3u64, 4]
        .iter()
        .map(|&s| config_with(experiment, sets, s, 40))
        .collect();
    let dirs = |name: &str| -> Vec<PathBuf> {
        [3, 4]
            .iter()
            .map(|s| tmp.join(name).join(format!("seed-{s}")))
            .collect()
    };
    // Uninterrupted: the population and each single run.
    let whole = dirs("whole");
    train_population(configs.clone(), &whole, false, None);
    let singles: Vec<Vec<String>> = configs
        .iter()
        .zip(dirs("single"))
        .map(|(c, d)| single(c.clone(), &d, &device))
        .collect();
    // A population stopped at its checkpoint (iteration 20) and resumed: the same rows.
    let resumed = dirs("resumed");
    train_population(configs.clone(), &resumed, false, Some(20));
    assert_eq!(metrics(&resumed[0]).len(), 4, "the header, rows 0, 10, 20");
    train_population(configs.clone(), &resumed, true, None);
    for (r, w) in resumed.iter().zip(&whole) {
        assert_eq!(metrics(r), metrics(w), "{}", r.display());
    }
    // A member's checkpoint, resumed as a single run (Burn's own optimizer file reader).
    let as_single = dirs("as-single");
    train_population(configs.clone(), &as_single, false, Some(20));
    for (d, want) in as_single.iter().zip(&singles) {
        let mut run = Run::resume(d, &device).unwrap();
        run.train(None, |_, _| {}).unwrap().unwrap();
        assert_same_rows(&metrics(d), want, "member resumed as a single run");
    }
    // Single runs' checkpoints (Burn's optimizer files), resumed as one population.
    let as_population = dirs("as-population");
    for (c, d) in configs.iter().zip(&as_population) {
        let mut run = Run::create(c.clone(), d, true, &device).unwrap();
        assert!(run.train(Some(20), |_, _| {}).unwrap().is_none());
    }
    train_population(Vec::new(), &as_population, true, None);
    for (d, want) in as_population.iter().zip(&singles) {
        assert_same_rows(&metrics(d), want, "single runs resumed as a population");
    }
    std::fs::remove_dir_all(tmp).unwrap();
}
