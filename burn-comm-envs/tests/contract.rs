//! The parts of the environment contract beyond reset / step / observe: an early end, actions
//! that are not always available, links that change from step to step, a global state of its
//! own, explicit role groups; how `VecEnv` batches them, and what `check_env` refuses.

use burn_comm_envs::{
    BatchEnv, CommSpec, Delivery, EnvRng, EnvSpec, Environment, Inbox, Link, ParallelEnv, VecEnv,
    check_env,
};

/// Two agents over at most 4 steps: agent 0 may "stop" (action 2) from t = 1 on, which ends
/// the episode with reward 10; agent 1's actions count down from 2 to 1 available. Agent 0
/// hears agent 1 at even steps only. The state is (t, the value drawn at reset).
#[derive(Clone, Debug)]
struct Stopper {
    spec: EnvSpec,
    t: usize,
    value: f64,
    stopped: bool,
}

impl Stopper {
    fn new() -> Self {
        Self {
            spec: EnvSpec {
                name: "stopper".into(),
                agents: vec!["a".into(), "b".into()],
                obs_sizes: vec![1, 1],
                action_counts: vec![3, 2],
                episode_length: 4,
                comm: CommSpec {
                    bits: vec![1, 1],
                    links: vec![
                        Link {
                            sender: 1,
                            receiver: 0,
                        },
                        Link {
                            sender: 0,
                            receiver: 1,
                        },
                    ],
                    delivery: Delivery::NextStep,
                    inbox: Default::default(),
                },
            },
            t: 0,
            value: 0.0,
            stopped: false,
        }
    }
}

impl Environment for Stopper {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }
    fn reset(&mut self, rng: &mut EnvRng) {
        (self.t, self.stopped) = (0, false);
        self.value = rng.uniform();
    }
    fn step(&mut self, actions: &[usize], _rng: &mut EnvRng, rewards: &mut [f64]) {
        assert!(
            actions[0] != 2 || self.t >= 1,
            "stop is not available at t = 0"
        );
        self.stopped = actions[0] == 2;
        rewards.fill(if self.stopped { 10.0 } else { 1.0 });
        self.t += 1;
    }
    fn observe(&self, agent: usize, out: &mut [f64]) {
        out[0] = self.value + agent as f64;
    }
    fn t(&self) -> usize {
        self.t
    }
    fn terminated(&self) -> bool {
        self.stopped
    }
    fn available_actions(&self, agent: usize, mask: &mut [bool]) {
        mask.fill(true);
        if agent == 0 && self.t == 0 {
            mask[2] = false;
        }
        if agent == 1 && self.t >= 2 {
            mask[1] = false;
        }
    }
    fn hears(&self, link: usize) -> bool {
        link == 1 || self.t.is_multiple_of(2)
    }
    fn state_size(&self) -> usize {
        2
    }
    fn state(&self, out: &mut [f64]) {
        out.copy_from_slice(&[self.t as f64, self.value]);
    }
    fn role_groups(&self) -> Option<Vec<usize>> {
        Some(vec![0, 1])
    }
}

#[test]
fn an_environment_with_every_optional_part_passes_the_checker() {
    check_env(&Stopper::new()).unwrap();
}

#[test]
fn a_terminated_episode_reports_it_apart_from_truncation_and_takes_no_further_step() {
    let mut p = ParallelEnv::new(Stopper::new());
    p.reset(Some(3));
    assert_eq!(p.available_actions(0), [true, true, false]);
    let r = p.step(&[0, 0]);
    assert_eq!(
        (r.terminations, r.truncations),
        (vec![false; 2], vec![false; 2])
    );
    assert_eq!(p.available_actions(0), [true; 3]);
    let r = p.step(&[2, 0]);
    assert_eq!(r.rewards, [10.0, 10.0]);
    assert_eq!(
        (r.terminations, r.truncations),
        (vec![true; 2], vec![false; 2])
    );
    assert_eq!(p.state()[0], 2.0);
    let again = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| p.step(&[0, 0])));
    let message = *again.unwrap_err().downcast::<String>().unwrap();
    assert!(message.contains("ended at t = 2 (terminated)"), "{message}");
}

#[test]
fn a_batch_freezes_its_ended_episodes_and_reports_masks_links_and_states() {
    let mut batch = VecEnv::new(Stopper::new(), 2).unwrap();
    let obs = batch.reset(Some(7)).to_vec();
    assert_eq!(batch.action_width(), 3);
    // [E, N, A]: agent 1's third slot is past its 2 actions.
    assert_eq!(
        batch.available_actions(),
        [true, true, false, true, true, false].repeat(2)
    );
    assert_eq!(batch.links(), [true, true, true, true], "t = 0 is even");
    // Episode 0 stops at t = 2; episode 1 runs to its length.
    batch.step(&[0, 0, 0, 0]);
    assert_eq!(
        batch.links(),
        [false, true, false, true],
        "t = 1: agent 0 hears nobody"
    );
    let step = batch.step(&[2, 0, 1, 1]);
    assert_eq!(step.rewards, [10.0, 10.0, 1.0, 1.0]);
    assert_eq!(step.terminations, [true, true, false, false]);
    assert_eq!(batch.ended(), [true, false]);
    assert_eq!(
        &batch.available_actions()[9..12],
        [true, false, false],
        "t = 2: agent 1 of episode 1 has one action"
    );
    assert_eq!(
        &batch.available_actions()[3..6],
        [true, true, false],
        "episode 0 keeps the masks of its last step"
    );
    let states = batch.states().to_vec();
    assert_eq!(states[0], 2.0);
    for t in 3..=4 {
        let step = batch.step(&[1, 1, 0, 0]);
        assert_eq!(
            &step.rewards[..2],
            [0.0, 0.0],
            "an ended episode earns nothing"
        );
        assert_eq!(&step.observations[..2], &obs[..2], "nor moves (t = {t})");
    }
    assert_eq!(batch.ended(), [true, true]);
    assert_eq!(batch.states()[0], 2.0, "episode 0 stopped at t = 2");
    assert_eq!(batch.states()[2], 4.0);
    assert_eq!(BatchEnv::role_groups(&batch), Some(vec![0, 1]));
}

/// `Stopper` with one part of its contract broken.
#[derive(Clone, Debug)]
struct Broken {
    inner: Stopper,
    break_: &'static str,
}

impl Environment for Broken {
    fn spec(&self) -> &EnvSpec {
        &self.inner.spec
    }
    fn reset(&mut self, rng: &mut EnvRng) {
        self.inner.reset(rng);
        if self.break_ == "unseeded" {
            self.inner.value = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .unwrap()
                .subsec_nanos() as f64;
        }
    }
    fn step(&mut self, actions: &[usize], rng: &mut EnvRng, rewards: &mut [f64]) {
        self.inner.step(actions, rng, rewards);
        if self.break_ == "grows" && self.inner.t == 2 {
            self.inner.spec.obs_sizes[1] = 2;
        }
    }
    fn observe(&self, agent: usize, out: &mut [f64]) {
        out[0] = self.inner.value + agent as f64;
    }
    fn t(&self) -> usize {
        self.inner.t
    }
    fn terminated(&self) -> bool {
        self.inner.terminated() || (self.break_ == "ends at reset" && self.inner.t == 0)
    }
    fn available_actions(&self, agent: usize, mask: &mut [bool]) {
        self.inner.available_actions(agent, mask);
        if self.break_ == "no action" && agent == 1 {
            mask.fill(false);
        }
    }
    fn state_size(&self) -> usize {
        2
    }
    fn state(&self, out: &mut [f64]) {
        if self.break_ != "state" {
            self.inner.state(out);
        }
    }
    fn role_groups(&self) -> Option<Vec<usize>> {
        match self.break_ {
            "groups" => Some(vec![0, 0]),
            "group order" => Some(vec![1, 0]),
            _ => None,
        }
    }
    fn one_hot_observations(&self) -> bool {
        self.break_ == "one-hot"
    }
}

#[test]
fn the_checker_names_each_broken_part_of_the_contract() {
    for (break_, expected) in [
        ("unseeded", "seed: the same seed gave different rollouts"),
        ("grows", "sizes: at step 2 the spec"),
        ("ends at reset", "after reset: the episode is terminated"),
        ("no action", "after reset: agent 1 has no available action"),
        ("state", "after reset: state [0] is NaN"),
        (
            "groups",
            "spec: role_groups: agents 0 and 1 share group 0 but differ",
        ),
        (
            "group order",
            "spec: role_groups [1, 0]: agent 0's group 1 before group 0",
        ),
        ("one-hot", "after reset: agent 0 observation"),
    ] {
        let env = Broken {
            inner: Stopper::new(),
            break_,
        };
        let problems = check_env(&env).expect_err(break_);
        assert!(
            problems.iter().any(|p| p.starts_with(expected)),
            "{break_}: {problems:#?}"
        );
    }
}

#[test]
fn the_checker_refuses_a_link_to_an_agent_that_does_not_exist() {
    let mut env = Stopper::new();
    env.spec.comm.links[0].receiver = 2;
    let problems = check_env(&env).unwrap_err();
    assert_eq!(problems, ["spec: invalid link 1 → 2 (2 agents)"]);
    let mut env = Stopper::new();
    env.spec.comm.bits[1] = 0;
    let problems = check_env(&env).unwrap_err();
    assert_eq!(
        problems,
        ["spec: link 1 → 0: agent 1 sends no bits (comm.bits)"]
    );
}

#[test]
fn an_agent_may_hear_itself_at_the_next_step_but_not_in_the_same_round() {
    let mut env = Stopper::new();
    env.spec.comm.links.push(Link {
        sender: 1,
        receiver: 1,
    });
    assert_eq!(
        check_env(&env),
        Ok(()),
        "next-step delivery: its own last message"
    );
    env.spec.comm.delivery = Delivery::SameRound;
    let problems = check_env(&env).unwrap_err();
    assert_eq!(
        problems,
        [
            "spec: link 1 → 1: an agent hears itself only at the next step (comm.delivery is \
          SameRound)"
        ]
    );
}

#[test]
fn a_summed_inbox_reads_one_slot_from_senders_that_send_alike() {
    let mut env = Stopper::new();
    env.spec.comm.links.push(Link {
        sender: 1,
        receiver: 1,
    });
    env.spec.comm.inbox = Inbox::Summed;
    assert_eq!(check_env(&env), Ok(()));
    let comm = &env.spec.comm;
    assert_eq!((comm.slots_of(1), comm.incoming_bits(1)), (1, 1));
    assert_eq!((comm.slots_of(0), comm.incoming_bits(0)), (1, 1));
    env.spec.comm.bits[0] = 2;
    let problems = check_env(&env).unwrap_err();
    assert_eq!(
        problems,
        [
            "spec: agent 1 sums its incoming links (comm.inbox is Summed) from senders of {1, 2} \
          bits: they must send alike"
        ]
    );
}
