//! A user's own unit, defined outside burn-comm: trained by DIAL and COMA-DIAL through the
//! library's API, recorded by name, shown by `report`, and refused (exit code 2) where a
//! binary would have to rebuild it.

mod common;
use common::{SlopeSte, tempdir};

use std::sync::Arc;

use burn_comm::Unit;
use burn_comm::device::rng_lock;
use burn_comm_train::RunConfig;
use burn_comm_train::coma_dial::ComaDial;
use burn_comm_train::run::Run;
use burn_comm_train::tools::report::write_report;
use burn_comm_train::trainer::PopulationTrainer;

fn unit() -> Option<Arc<dyn Unit>> {
    Some(Arc::new(SlopeSte))
}

#[test]
fn a_users_unit_is_recorded_reported_by_name_and_resumed_only_with_the_unit() {
    let _turn = rng_lock();
    let root = tempdir("custom-unit");
    let dir = root.join("slope");
    let mut config = RunConfig::preset("simple-matrix").unwrap();
    (
        config.iterations,
        config.eval_every,
        config.checkpoint_every,
    ) = (200, 100, 100);
    let device = burn_comm::device::default_cpu_device().autodiff();
    let mut run = Run::create_with_unit(config, &dir, true, &device, unit()).unwrap();
    let summary = run.train(None, |_, _| {}).unwrap().unwrap().remove(0);
    assert_eq!(summary.method, "slope-ste");
    let toml = std::fs::read_to_string(dir.join("config.toml")).unwrap();
    assert!(toml.contains("custom = \"slope-ste\""), "{toml}");

    let out = root.join("report");
    write_report(&root, &out, 50).unwrap();
    let table = std::fs::read_to_string(out.join("TABLE.md")).unwrap();
    assert!(
        table.contains("| simple-matrix | slope-ste | — | 1 |"),
        "{table}"
    );

    // Without the unit (as `burn-comm train --resume` or `eval` would): a clear refusal.
    let err = Run::resume(&dir, &device)
        .err()
        .expect("refused without the unit");
    assert!(err.to_string().contains("`slope-ste`"), "{err}");
    assert_eq!(err.exit_code(), 2);
    // With it: resumed at the final checkpoint.
    let run = Run::resume_with_unit(&dir, &device, unit()).unwrap();
    assert_eq!(run.iteration(), 200);
    std::fs::remove_dir_all(root).unwrap();
}

#[test]
fn coma_dial_trains_a_users_unit() {
    let _turn = rng_lock();
    let mut config = RunConfig::preset("speaker-listener-coma").unwrap();
    config.eval_episodes = 4;
    config.set_episodes_per_iteration(4);
    let device = burn_comm::device::default_cpu_device().autodiff();
    let mut coma = ComaDial::with_unit(config, Arc::new(SlopeSte), &device).unwrap();
    assert_eq!(coma.member_agents(0).disc.name(), "slope-ste");
    assert_eq!(coma.configs()[0].unit.custom.as_deref(), Some("slope-ste"));
    for _ in 0..3 {
        let stats = coma.train_iteration()[0];
        assert!(stats.loss.is_finite(), "{stats:?}");
    }
    assert!(coma.evaluate()[0].team_mean.is_finite());
}

#[test]
fn a_unit_without_a_categorical_form_is_refused_for_symbol_messages() {
    let text = RunConfig::preset("simple-matrix").unwrap().to_toml();
    let sets = ["env.bits=0".to_string(), "env.vocab_size=4".to_string()];
    let config = RunConfig::from_toml(&text, &sets, "test").unwrap();
    let device = burn_comm::device::default_cpu_device().autodiff();
    let err = burn_comm_train::dial::Dial::with_unit(config, Arc::new(SlopeSte), &device)
        .err()
        .expect("refused");
    assert!(err.to_string().contains("no categorical form"), "{err}");
    assert_eq!(err.exit_code(), 2);
}
