//! The environment checker on every environment, and the batched form against the single one.

use burn_comm_envs::mpe::{MpeEnv, SimpleReference, SpeakerListener};
use burn_comm_envs::{
    Environment, ParallelEnv, VecEnv, check_env, episode_seed, matrix::MatrixConfig,
};

#[test]
fn every_environment_passes_the_checker() {
    let report = |r: Result<(), Vec<String>>, name: &str| {
        if let Err(p) = r {
            panic!("{name}: {p:#?}");
        }
    };
    for (name, cfg) in [
        ("simple", MatrixConfig::simple()),
        ("complex", MatrixConfig::complex()),
        ("error-correction", MatrixConfig::error_correction()),
    ] {
        report(check_env(&cfg.build().unwrap()), name);
    }
    report(
        check_env(&MpeEnv::new(SpeakerListener::default())),
        "speaker listener",
    );
    report(
        check_env(&MpeEnv::new(SimpleReference::default())),
        "simple reference",
    );
    report(
        check_env(&MpeEnv::new(SpeakerListener::parallel(2, 2).unwrap())),
        "parallel speaker listener",
    );
    report(
        check_env(&MpeEnv::new(SpeakerListener::parallel(4, 2).unwrap())),
        "parallel speaker listener, 4 listeners",
    );
}

#[test]
fn the_checker_catches_a_broken_environment() {
    // An environment that forgets to write one observation entry must be reported.
    #[derive(Clone)]
    struct Broken(MpeEnv<SpeakerListener>);
    impl Environment for Broken {
        fn spec(&self) -> &burn_comm_envs::EnvSpec {
            self.0.spec()
        }
        fn reset(&mut self, rng: &mut burn_comm_envs::EnvRng) {
            self.0.reset(rng)
        }
        fn step(&mut self, a: &[usize], rng: &mut burn_comm_envs::EnvRng, r: &mut [f64]) {
            self.0.step(a, rng, r)
        }
        fn observe(&self, agent: usize, out: &mut [f64]) {
            let mut full = vec![0.0; out.len()];
            self.0.observe(agent, &mut full);
            let n = out.len();
            out[..n - 1].copy_from_slice(&full[..n - 1]); // the last entry is never written
        }
        fn t(&self) -> usize {
            self.0.t()
        }
    }
    let problems = check_env(&Broken(MpeEnv::new(SpeakerListener::default()))).unwrap_err();
    assert!(
        problems[0].starts_with("after reset: agent 0 observation [2] is NaN"),
        "{problems:?}"
    );
}

#[test]
fn the_batched_env_matches_single_episodes_and_is_seeded() {
    let env = MpeEnv::new(SimpleReference::default());
    let mut batch = VecEnv::new(env.clone(), 3).unwrap();
    let w = batch.obs_width();
    let obs0 = batch.reset(Some(5)).to_vec();
    let mut singles: Vec<ParallelEnv<_>> = (0..3).map(|_| ParallelEnv::new(env.clone())).collect();
    for (e, s) in singles.iter_mut().enumerate() {
        let o = s.reset(Some(episode_seed(5, e)));
        for (a, oa) in o.iter().enumerate() {
            let row = &obs0[(e * 2 + a) * w..(e * 2 + a) * w + oa.len()];
            assert_eq!(
                row,
                oa.iter().map(|&v| v as f32).collect::<Vec<_>>().as_slice()
            );
        }
    }
    let actions = [1, 4, 0, 2, 3, 3];
    let step = batch.step(&actions);
    for (e, s) in singles.iter_mut().enumerate() {
        let r = s.step(&actions[e * 2..e * 2 + 2]);
        assert_eq!(
            &step.rewards[e * 2..e * 2 + 2],
            &[r.rewards[0] as f32, r.rewards[1] as f32]
        );
    }
    // Same seed, same batch; another seed, another batch.
    let mut again = VecEnv::new(env.clone(), 3).unwrap();
    assert_eq!(again.reset(Some(5)), obs0.as_slice());
    assert_ne!(again.reset(Some(6)), obs0.as_slice());
}

#[test]
fn mpe_episodes_are_truncated_at_25_steps_and_speakers_talk_next_step() {
    let mut p = ParallelEnv::new(MpeEnv::new(SpeakerListener::parallel(2, 2).unwrap()));
    p.reset(Some(0));
    for t in 1..=25 {
        let r = p.step(&[0, 1, 2]);
        assert_eq!(r.truncations, vec![t == 25; 3]);
        assert_eq!(r.terminations, vec![false; 3]);
    }
    let comm = &p.spec().comm;
    assert_eq!(comm.delivery, burn_comm_envs::Delivery::NextStep);
    assert_eq!(comm.senders_of(2), [0]);
}
