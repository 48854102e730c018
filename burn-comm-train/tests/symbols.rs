//! Symbol messages through the trainers: the channel corrupts symbols, the runs train.

use burn_comm::device::rng_lock;
use burn_comm_train::RunConfig;
use burn_comm_train::dial::Dial;
use burn_comm_train::trainer::PopulationTrainer;

#[test]
fn error_correction_trains_with_symbol_messages_through_the_channel() {
    let _turn = rng_lock();
    let text = RunConfig::preset("error-correction").unwrap().to_toml();
    let sets = ["env.bits=0", "env.vocab_size=2", "env.message_length=3"].map(String::from);
    let mut config = RunConfig::from_toml(&text, &sets, "test").unwrap();
    config.eval_episodes = 16;
    config.set_episodes_per_iteration(16);
    assert_eq!(config.bits(), 6, "3 one-hots of 2");
    let device = burn_comm::device::default_cpu_device().autodiff();
    let mut dial = Dial::new(config, &device).unwrap();
    let first = dial.evaluate()[0].team_mean;
    for _ in 0..20 {
        assert!(dial.train_iteration()[0].loss.is_finite());
    }
    let r = dial.evaluate().remove(0);
    assert!(first.is_finite() && r.team_mean.is_finite() && r.comm_amplitude > 0.0);
}
