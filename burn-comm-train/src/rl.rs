//! burn-rl interop (feature `burn-rl`): any burn-comm-envs environment as a
//! [`burn::rl::Environment`], so that burn-rl's policies, transition buffers and burn-train's RL
//! loop can drive it.
//!
//! burn-rl's environment is single-agent with one scalar reward and no message channel, so the
//! adapter gives the joint view: the state is every agent's physical observation (agent order,
//! concatenated), the action one discrete action per agent, the reward the team reward (the mean
//! over agents, as burn-comm reports it). What burn-rl cannot express is the differentiable
//! message path between agents — the point of DIAL — which is why the trainers here do not use
//! its loop; this adapter is for baselines and tooling built on burn-rl (a no-communication
//! centralized learner, replay-buffer tooling, burn-train's RL metrics).

use burn::rl::{Environment as RlEnvironment, StepResult};
use burn_comm_envs::{Environment, ParallelEnv};

/// `env` as a burn-rl environment whose episodes last `MAX_STEPS` steps (burn-rl fixes the
/// length at compile time: it must be the environment's `episode_length`, 1 for the matrix
/// games and 25 for MPE). Each `reset` starts the next episode of one seeded stream.
#[derive(Clone, Debug)]
pub struct RlEnv<E: Environment, const MAX_STEPS: usize> {
    env: ParallelEnv<E>,
    state: Vec<f32>,
}

impl<E: Environment, const MAX_STEPS: usize> RlEnv<E, MAX_STEPS> {
    /// Wraps `env`, its episodes drawn from `seed`'s stream.
    ///
    /// # Panics
    /// If `MAX_STEPS` is not the environment's episode length.
    pub fn new(env: E, seed: u64) -> Self {
        assert_eq!(
            MAX_STEPS,
            env.spec().episode_length,
            "RlEnv: MAX_STEPS must be the environment's episode length"
        );
        let mut env = ParallelEnv::new(env);
        let obs = env.reset(Some(seed));
        Self {
            env,
            state: flatten(&obs),
        }
    }

    /// The wrapped environment.
    pub fn env(&self) -> &E {
        self.env.env()
    }
}

fn flatten(obs: &[Vec<f64>]) -> Vec<f32> {
    obs.iter().flatten().map(|&v| v as f32).collect()
}

impl<E: Environment, const MAX_STEPS: usize> RlEnvironment for RlEnv<E, MAX_STEPS> {
    /// Every agent's physical observation, in agent order.
    type State = Vec<f32>;
    /// One discrete action per agent, in agent order.
    type Action = Vec<usize>;

    const MAX_STEPS: usize = MAX_STEPS;

    fn state(&self) -> Vec<f32> {
        self.state.clone()
    }

    fn step(&mut self, action: Vec<usize>) -> StepResult<Vec<f32>> {
        let step = self.env.step(&action);
        self.state = flatten(&step.observations);
        StepResult {
            next_state: self.state.clone(),
            reward: step.rewards.iter().sum::<f64>() / step.rewards.len() as f64,
            done: step.terminations.iter().any(|&t| t),
            truncated: step.truncations.iter().all(|&t| t),
        }
    }

    fn reset(&mut self) {
        self.state = flatten(&self.env.reset(None));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn_comm_envs::matrix::MatrixConfig;
    use burn_comm_envs::mpe::{MpeEnv, SpeakerListener};

    #[test]
    fn a_matrix_game_episode_is_one_step_with_the_team_reward() {
        let game = MatrixConfig::simple().build().unwrap();
        let mut env = RlEnv::<_, 1>::new(game, 3);
        assert_eq!(env.state().len(), 3 * 4, "three one-hot numbers");
        let correct = env.env().correct_action();
        let step = env.step(vec![correct; 3]);
        assert_eq!(step.reward, 3.0, "everyone right: the team reward is 3");
        assert!(step.truncated && !step.done);
        env.reset();
        let wrong = 1 - env.env().correct_action();
        assert_eq!(env.step(vec![wrong; 3]).reward, 0.0);
    }

    #[test]
    fn speaker_listener_runs_25_steps_and_rewards_as_the_environment() {
        let sl = MpeEnv::new(SpeakerListener::default());
        let mut env = RlEnv::<_, 25>::new(sl.clone(), 7);
        let mut reference = ParallelEnv::new(sl);
        reference.reset(Some(7));
        for t in 1..=25 {
            let step = env.step(vec![0, t % 5]);
            let want = reference.step(&[0, t % 5]);
            assert_eq!(step.reward, want.rewards[0], "the shared reward");
            assert_eq!(step.truncated, t == 25);
        }
    }
}
