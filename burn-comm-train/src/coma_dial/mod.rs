//! COMA-DIAL: a centralized counterfactual critic (COMA, Foerster et al., 2018) trains the
//! agents' policies, and the policy loss flows back through the discrete channel into the
//! senders' C-Nets, as in DIAL.
//!
//! One training iteration plays E parallel episodes (of up to T = 25 steps in MPE) on-policy
//! and takes one optimizer step for the critic and one for the agents:
//!
//! - messages as in DIAL ([`crate::comm`]): C-Net → unit (training mode) → the receivers'
//!   A-Nets at the next step (zeros at t = 0); the A-Net gives action logits, π = softmax
//!   (over the available actions);
//! - acting: the behaviour policy π_b = (1 − ε)π + ε/|U| (Eq. behaviour_policy); greedy argmax π
//!   in evaluation;
//! - the reward the critic learns: with `team_reward` (the presets) the team reward, the mean
//!   over agents of their rewards, as COMA assumes one global reward; otherwise each agent's own
//!   (they differ only in simple reference, where an agent's local reward is the other agent's
//!   distance to the landmark it sees, so its own moves would get no credit for it);
//! - the critic Q(s, u) in COMA's form ([`critic`]): for acting agent a, input = the global
//!   state (the environment's [`burn_comm_envs::Environment::state`]; by default the
//!   concatenation of every agent's physical observation: it holds what each agent does not
//!   see, e.g. the speaker's goal colour), a one-hot index among agents that share the critic,
//!   and the other acting agents' current actions (one-hot); output = one Q-value per action of
//!   a. Loss (Eq. action_critic_loss): mean (y_t − Q(s_t, u_t))² with y_t = r_t + γ Q⁻(s_{t+1},
//!   u_{t+1}) — the next joint action actually taken, Q⁻ the target critic — and y_t = r_t at
//!   an episode's last step; with `td_lambda` = λ > 0 the TD(λ) return
//!   G_t = r_t + γ((1 − λ) Q⁻_{t+1} + λ G_{t+1}) instead. The target follows by the soft update
//!   θ⁻ ← τθ + (1 − τ)θ⁻ after every iteration;
//! - the counterfactual advantage (Eqs. action_advantage, action_advantage_v;
//!   [`counterfactual_advantage`]), from the critic before its update:
//!   A^a = Q(s, u) − Σ_{u'} π^a(u' | o^a) Q(s, (u'^a, u^{−a})), divided by its batch standard
//!   deviation when `normalize_advantage` (not in the paper; on by default);
//! - the actor loss (Eq. actor_loss; `actor.rs`): mean −A · (π/π_b) · ln π(u), the importance
//!   ratio π/π_b a constant weight (off-policy actor-critic), plus `l1_coefficient` · Σ|θ` over
//!   the A-Nets' weights — our reading of the paper's "+|θ|" (default 0: off);
//! - the actor learning-rate scaling (Eq. lr_scaling) on L̄, an exponential moving average of
//!   the critic loss (factor `critic_loss_smoothing`, initialized with the first loss):
//!   α = 0 when L̄ > η_max, α_max(1 − (L̄ − η_min)/(η_max − η_min)) in between, and α_max below
//!   η_min (the paper prints 1 there, a typo for α_max). The C-Nets share the actors' optimizer
//!   and α; with α = 0 the agents' step is skipped.
//!
//! Steps after an episode's end (an environment that terminates episodes early) count in no
//! mean. Read top to bottom: [`ComaDial`], its `train_iteration` (seeding → play → learning
//! pass, `play.rs` as in DIAL → per acting role the critic's TD loss and the actor's
//! loss → critic step → actor step at the scaled learning rate → target update), then what it
//! calls in order.
//!
//! # Members
//!
//! A [`ComaDial`] trains P ≥ 1 runs of one configuration, seeds apart, as one computation
//! (a single run is P = 1; the streams and the message path as in [`crate::dial`]): per
//! acting role, each member's critic inputs, TD targets (from its target critic),
//! counterfactual advantages (normalized over its own rows) and actor loss. Σ_p of the
//! members' critic losses takes one critic step; then each member's actor steps at its own
//! scaled learning rate α_p (from its own smoothed critic loss L̄_p), and a member at α_p = 0
//! does not step at all: its networks, its Adam moments and its step count stay
//! ([`PopulationOptimizer::step_members`]). Member p is, within rounding, the run of its seed
//! alone (tested).
//!
//! Where the networks start: the agents as DIAL's; each member's critic (and the target
//! critic, a copy) is drawn at the first iteration, on the device, after seeding it with the
//! member's `stream(seed, TRAIN_DEVICE, 0)` and drawing as many words as the member's
//! [`MemberRng`] has drawn in that iteration's play ([`MemberRng::drawn`]).

mod actor;
pub mod critic;

use std::path::Path;
use std::sync::Arc;

use burn::module::Module;
use burn::optim::GradientsParams;
use burn::tensor::{Device, Distribution, Tensor};
use burn_comm::Unit;
use burn_comm::population::MemberRng;
use burn_comm_envs::Delivery;
use serde::{Deserialize, Serialize};

use crate::checkpoint::{load_json, load_module, save_json, save_module};
use crate::comm::LearningPass;
use crate::core::{Core, TrainingPlay, build_with, core_accessors};
use crate::error::TrainError;
pub use crate::experiment::config::ComaDialConfig;
use crate::experiment::config::RunConfig;
use crate::host::read_scalars;
use crate::members::{
    Setup, amplitude_members, masked_member_means, member_constructors, member_streams,
    no_custom_unit, same_but_seeds,
};
use crate::networks::{AgentNets, PaperNets};
use crate::optim::{PopulationAdamConfig, PopulationOptimizer};
use crate::optim::{load_member_optim, save_member_optim, set_population_optim};
use crate::play::{Exploration, Played, Policy};
use crate::roles::Role;
use crate::seeding::TRAIN_DEVICE;
use crate::stats::{EvalResult, IterationStats, team_mean};
use crate::target::{soft_update, with_values_of};
use crate::trainer::PopulationTrainer;

pub use crate::play::{behaviour_policy, behaviour_policy_among};
use actor::{actor_losses, l1_members};
pub use actor::{counterfactual_advantage, scaled_actor_lr};
use critic::{BatchOf, CriticLosses, critic_config, critic_losses};
pub use critic::{Critics, PopulationCritics, td_targets, td_targets_ending};

/// COMA-DIAL for P ≥ 1 runs of one configuration trained as one.
///
/// ```no_run
/// use burn_comm_train::{RunConfig, coma_dial::ComaDial, trainer::PopulationTrainer};
///
/// let device = burn_comm::device::default_cpu_device().autodiff();
/// let mut coma = ComaDial::new(RunConfig::preset("speaker-listener-coma")?, &device)?;
/// let stats = coma.train_iteration();
/// println!("critic loss {:?}", stats[0].critic_loss);
/// # Ok::<(), burn_comm_train::TrainError>(())
/// ```
pub struct ComaDial<N: AgentNets = PaperNets> {
    /// The members: configurations, environments, message path, networks, unit.
    core: Core<N>,
    hp: ComaDialConfig,
    /// The critics and target critics, once drawn (iteration 0) or loaded.
    critics: Option<(PopulationCritics, PopulationCritics)>,
    actor_optim: PopulationOptimizer,
    critic_optim: PopulationOptimizer,
    /// Each member's L̄, the moving average of its critic loss.
    smoothed_critic_loss: Vec<Option<f64>>,
}

impl<N: AgentNets> PopulationTrainer for ComaDial<N> {
    core_accessors!();

    fn train_iteration(&mut self) -> Vec<IterationStats> {
        // ---- the unit at this iteration, its learning pass ----
        let pass = self.core.start_iteration();
        // ---- play: without a graph where the learning pass replays it ----
        let TrainingPlay { played, rngs } = self.play_to_learn(pass);
        if self.critics.is_none() {
            self.draw_critics(&rngs);
        }
        let (critics, target) = self.critics.take().expect("drawn above");
        let target_valid = target.valid();
        // ---- losses, each member's summed over the acting roles ----
        let losses = self.summed_losses(&played, &critics, &target_valid);
        let n = self.core.configs.len();
        // ---- critic step ----
        let grads = GradientsParams::from_grads(losses.critic.sum().backward(), &critics);
        let lrs = vec![self.hp.critic_lr; n];
        let critics = self.critic_optim.step(&lrs, critics, grads);
        let stats = read_scalars(losses.stats);
        // ---- actor step: member p at its own α_p, not at all at α_p = 0 ----
        let alphas: Vec<f64> = (0..n).map(|p| self.scaled_lr(p, stats[p])).collect();
        let agents = self.core.agents.clone();
        let grads = GradientsParams::from_grads(losses.actor.sum().backward(), &agents);
        let lrs: Vec<Option<f64>> = alphas.iter().map(|&a| (a > 0.0).then_some(a)).collect();
        self.core.agents = self.actor_optim.step_members(&lrs, agents, grads);
        // ---- target update ----
        let target = soft_update(target, &critics, self.hp.target_update);
        self.critics = Some((critics, target));
        self.core.iteration += 1;
        member_stats(&stats, &alphas, &played.returns, self.core.roles.n_agents)
    }

    /// Every member's evaluation: greedy on π, the unit in evaluation mode, with π's entropy
    /// and the share of each greedy action.
    fn evaluate(&mut self) -> Vec<EvalResult> {
        let played = self.core.evaluation_play(Policy::GreedyPi);
        let results = self.core.evaluation_results(&played);
        (results.into_iter().enumerate())
            .map(|(p, r)| {
                let (entropy, rows) = played.roles.iter().fold((0.0, 0), |(h, r), t| {
                    (h + t.entropy_sum[p], r + t.entropy_rows[p])
                });
                let greedy = self.greedy_actions(&played, p);
                r.with_policy((entropy / rows.max(1) as f64) as f32, greedy)
            })
            .collect()
    }

    /// Member `member`'s files as one run's (`agents.bpk`, `critic.bpk`,
    /// `target_critic.bpk`, `actor_optimizer.bpk`, `critic_optimizer.bpk`, `coma_state.json`).
    fn save(&self, member: usize, dir: &Path) -> Result<(), TrainError> {
        (self.core).save_agents(member, dir, (&self.actor_optim, "actor_optimizer.bpk"))?;
        let (online, target) = self.critics.as_ref().ok_or_else(|| {
            TrainError::Unsupported("a checkpoint before the first iteration".into())
        })?;
        let critics = online.member(member);
        save_module(&critics, dir, "critic.bpk")?;
        // The target shares the critic's ids, as a clone does.
        let target = with_values_of(critics.clone(), &target.member(member));
        save_module(&target, dir, "target_critic.bpk")?;
        let critic_file = dir.join("critic.bpk");
        save_member_optim(
            &self.critic_optim,
            online,
            &critics,
            member,
            &critic_file,
            dir,
            "critic_optimizer.bpk",
        )?;
        let state = ComaState {
            smoothed_critic_loss: self.smoothed_critic_loss[member],
        };
        save_json(&state, dir, "coma_state.json")
    }

    fn load(&mut self, dirs: &[&Path], iteration: usize) -> Result<(), TrainError> {
        let file = (&self.actor_optim, "actor_optimizer.bpk");
        let actor_moments = self.core.load_agents(dirs, file, iteration)?;
        let (mut critics, mut targets, mut critic_moments) = (Vec::new(), Vec::new(), Vec::new());
        for (p, dir) in dirs.iter().enumerate() {
            let c = load_module(self.fresh_critics(), dir, "critic.bpk")?;
            targets.push(load_module(self.fresh_critics(), dir, "target_critic.bpk")?);
            let rule = self.critic_optim.rule();
            critic_moments.push(load_member_optim(&c, rule, dir, "critic_optimizer.bpk")?);
            let state: ComaState = load_json(dir, "coma_state.json")?;
            self.smoothed_critic_loss[p] = state.smoothed_critic_loss;
            critics.push(c);
        }
        let online = PopulationCritics::from_members(&critics);
        let target = with_values_of(online.clone(), &PopulationCritics::from_members(&targets));
        self.actor_optim = fresh_optim(&self.hp);
        self.critic_optim = fresh_optim(&self.hp);
        set_population_optim(&mut self.actor_optim, &self.core.agents, &actor_moments);
        set_population_optim(&mut self.critic_optim, &online, &critic_moments);
        self.critics = Some((online, target));
        Ok(())
    }
}

/// Every member's losses of an iteration, summed over the acting roles, and the statistics to
/// read.
struct Losses {
    /// The critics' TD losses, `[P]`.
    critic: Tensor<1>,
    /// The actors' losses (with the L1 penalty), `[P]`.
    actor: Tensor<1>,
    /// `[P]` each: both losses, the communication amplitude, the Q spread and, for episodes of
    /// more than one step, the critic loss of the first and the second half of the steps.
    stats: Vec<Tensor<1>>,
}

impl<N: AgentNets> ComaDial<N> {
    /// This iteration's training play, its A-Net logits in the graph through `pass`.
    fn play_to_learn(&mut self, pass: LearningPass) -> TrainingPlay {
        let (it, epsilon) = (self.core.iteration, self.hp.epsilon);
        let exploring = Exploration::Behaviour(epsilon);
        self.core.training_play(it, Some(pass), exploring, true)
    }

    /// Each member's critics drawn at its first iteration: on the device, seeded
    /// with the member's `stream(seed, TRAIN_DEVICE, it)` and advanced past the `rngs[p]`'s
    /// draws of this iteration's play.
    fn draw_critics(&mut self, rngs: &[MemberRng]) {
        let it = self.core.iteration;
        let seeds = member_streams(&self.core.configs, TRAIN_DEVICE, it);
        let members: Vec<Critics> = seeds
            .iter()
            .zip(rngs)
            .map(|(&seed, rng)| {
                self.core.device.seed(seed);
                if rng.drawn() > 0 {
                    let past: Tensor<1> =
                        Tensor::random([rng.drawn()], Distribution::Default, &self.core.device);
                    drop(past);
                }
                let critics = self.fresh_critics();
                let _drawn = critics.valid();
                critics
            })
            .collect();
        let online = PopulationCritics::from_members(&members);
        let target = online.clone();
        self.critics = Some((online, target));
    }

    /// Fresh (lazy) critics of one member.
    fn fresh_critics(&self) -> Critics {
        let (spec, state) = (self.core.train_env.spec(), self.core.train_env.state_size());
        Critics {
            nets: self
                .core
                .roles
                .acting()
                .map(|(_, r)| critic_config(spec, state, r, &self.hp).init(&self.core.device))
                .collect(),
        }
    }

    /// The critics' and the actors' losses of every member summed over the acting roles (the
    /// actors' with the L1 penalty), `[P]` each, and the statistics to read.
    fn summed_losses(
        &self,
        played: &Played,
        critics: &PopulationCritics,
        target_valid: &PopulationCritics,
    ) -> Losses {
        let losses: Vec<RoleLosses> = self
            .core
            .roles
            .acting()
            .enumerate()
            .map(|(slot, (_, role))| {
                let nets = (&critics.nets[slot], &target_valid.nets[slot]);
                self.role_losses(slot, role, played, nets)
            })
            .collect();
        let halves: Option<Vec<(Tensor<1>, Tensor<1>)>> =
            losses.iter().map(|l| l.critic_halves.clone()).collect();
        let n_roles = losses.len();
        let q_spread = sum(losses.iter().map(|l| l.q_spread.clone()).collect()) / n_roles as f32;
        let (critic_losses, actor_losses): (Vec<_>, Vec<_>) =
            losses.into_iter().map(|l| (l.critic, l.actor)).unzip();
        let critic = sum(critic_losses);
        let mut actor = sum(actor_losses);
        if self.hp.l1_coefficient > 0.0 {
            actor = actor + l1_members::<N>(&self.core.agents) * self.hp.l1_coefficient;
        }
        let n = self.core.configs.len();
        let alive = played.alive.as_deref();
        let mut stats = vec![
            critic.clone().detach(),
            actor.clone().detach(),
            amplitude_members(played.logits.clone(), alive, n, &self.core.device),
            q_spread,
        ];
        if let Some(halves) = halves {
            let (early, late): (Vec<_>, Vec<_>) = halves.into_iter().unzip();
            stats.push(sum(early));
            stats.push(sum(late));
        }
        Losses {
            critic,
            actor,
            stats,
        }
    }

    /// The critic's and the actor's losses of acting role `role` (`slot`-th) for every
    /// member, `[P]` each, with its critic and target critic `nets`.
    fn role_losses(
        &self,
        slot: usize,
        role: &Role,
        played: &Played,
        nets: (
            &burn_comm::population::PopulationMlp,
            &burn_comm::population::PopulationMlp,
        ),
    ) -> RoleLosses {
        let trace = &played.roles[slot];
        let (n_members, n_agents) = (self.core.configs.len(), self.core.roles.n_agents);
        let of = BatchOf {
            spec: self.core.train_env.spec(),
            role,
            played,
            trace,
            n_members,
            n_agents,
        };
        let batch = of.member_batch(&self.hp, &self.core.device);
        let CriticLosses { q, loss, halves } =
            critic_losses(nets, &batch, &self.hp, &self.core.device);
        let q = q.detach();
        let spread = (q.clone().max_dim(2) - q.clone().min_dim(2)).reshape([n_members, batch.rows]);
        let q_spread = masked_member_means(spread, batch.alive.as_ref());
        let unavailable = played.unavailable_rows(role, n_agents, n_members, &self.core.device);
        let logits = (trace.outputs.clone(), unavailable);
        let actor = actor_losses(logits, q, batch, &self.hp, &self.core.device);
        RoleLosses {
            critic: loss,
            actor,
            critic_halves: halves,
            q_spread,
        }
    }

    /// Member p's smoothed critic loss and α of Eq. lr_scaling after this iteration's loss.
    fn scaled_lr(&mut self, p: usize, critic_loss: f32) -> f64 {
        let hp = &self.hp;
        let smoothed = match self.smoothed_critic_loss[p] {
            Some(s) => {
                hp.critic_loss_smoothing * s + (1.0 - hp.critic_loss_smoothing) * critic_loss as f64
            }
            None => critic_loss as f64,
        };
        self.smoothed_critic_loss[p] = Some(smoothed);
        scaled_actor_lr(smoothed, hp.actor_lr_max, hp.eta_min, hp.eta_max)
    }

    /// Per acting role, member `p`'s fraction of the evaluation's greedy actions that were each
    /// action (over the rows of running episodes).
    fn greedy_actions(&self, played: &Played, p: usize) -> Vec<Vec<f32>> {
        let n = self.core.configs.len();
        played
            .roles
            .iter()
            .zip(self.core.roles.acting())
            .map(|(t, (_, r))| {
                let mut counts = vec![0usize; r.n_actions];
                let k = r.members.len();
                for (step, actions) in t.actions.iter().enumerate() {
                    let span = actions.len() / n;
                    let alive = played.alive.as_ref().map(|a| &a[step]);
                    let e = span / k;
                    for (i, &a) in actions[p * span..(p + 1) * span].iter().enumerate() {
                        if alive.is_none_or(|alive| alive[p * e + i / k]) {
                            counts[a] += 1;
                        }
                    }
                }
                let total = counts.iter().sum::<usize>().max(1) as f32;
                counts.into_iter().map(|c| c as f32 / total).collect()
            })
            .collect()
    }

    fn check_tables(config: &RunConfig) -> Result<&ComaDialConfig, TrainError> {
        config.coma_dial().ok_or_else(|| {
            TrainError::Unsupported("a COMA-DIAL population needs a [coma_dial] table".into())
        })
    }

    build_with!();

    /// This trainer of the members on `core` with COMA-DIAL's table `hp` (next-step delivery).
    fn from_core(core: Core<N>, hp: ComaDialConfig) -> Result<Self, TrainError> {
        if core.comm.delivery != Delivery::NextStep {
            return Err(TrainError::Unsupported(
                "COMA-DIAL is for multi-step environments with next-step delivery (MPE); use \
                 DIAL for the matrix games"
                    .to_string(),
            ));
        }
        Ok(Self {
            actor_optim: fresh_optim(&hp),
            critic_optim: fresh_optim(&hp),
            smoothed_critic_loss: vec![None; core.configs.len()],
            critics: None,
            core,
            hp,
        })
    }

    /// Member `p`'s networks, as one run's networks.
    pub fn member_agents(&self, p: usize) -> N::Member {
        self.core.member_agents(p)
    }
}

impl ComaDial {
    member_constructors!(ComaDial);
}

/// One acting role's losses, `[P]` each.
struct RoleLosses {
    critic: Tensor<1>,
    actor: Tensor<1>,
    critic_halves: Option<(Tensor<1>, Tensor<1>)>,
    q_spread: Tensor<1>,
}

/// Learned state beyond the modules and optimizers (`coma_state.json` in a checkpoint).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub(crate) struct ComaState {
    pub(crate) smoothed_critic_loss: Option<f64>,
}

/// Each member's statistics of an iteration from the read `[critic loss; actor loss; amplitude;
/// Q spread; (critic loss early; late)]` (P each), the members' α and the `[P · E, N]` returns.
fn member_stats(
    stats: &[f32],
    alphas: &[f64],
    returns: &[f32],
    n_agents: usize,
) -> Vec<IterationStats> {
    let n = alphas.len();
    let per_member = returns.len() / n;
    let field = |i: usize, p: usize| stats.get(i * n + p).copied();
    (0..n)
        .map(|p| IterationStats {
            loss: stats[n + p],
            team_return: team_mean(&returns[p * per_member..(p + 1) * per_member], n_agents),
            comm_amplitude: stats[2 * n + p],
            critic_loss: Some(stats[p]),
            actor_lr: Some(alphas[p] as f32),
            critic_loss_early: field(4, p),
            critic_loss_late: field(5, p),
            q_spread: Some(stats[3 * n + p]),
        })
        .collect()
}

fn fresh_optim(hp: &ComaDialConfig) -> PopulationOptimizer {
    let clip = (hp.grad_clip_norm > 0.0).then_some(hp.grad_clip_norm as f32);
    PopulationAdamConfig::new().with_grad_clip_norm(clip).init()
}

fn sum(losses: Vec<Tensor<1>>) -> Tensor<1> {
    losses
        .into_iter()
        .reduce(|a, b| a + b)
        .expect("at least one acting role")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::host::read_host;
    use crate::play::sample;
    use crate::test_support::*;
    use burn::tensor::{Int, TensorData};
    use burn_comm_envs::EnvRng;

    #[test]
    fn the_actor_learning_rate_follows_the_three_regimes() {
        let lr = |l| scaled_actor_lr(l, 1e-3, 1.0, 10.0);
        assert_eq!(lr(10.5), 0.0, "above η_max: frozen");
        assert_eq!(
            lr(0.5),
            1e-3,
            "below η_min: α_max (the paper's '1' is a typo)"
        );
        assert!((lr(5.5) - 0.5e-3).abs() < 1e-12, "half way: half of α_max");
        assert!(
            (lr(10.0) - 0.0).abs() < 1e-12 && (lr(1.0) - 1e-3).abs() < 1e-12,
            "boundaries"
        );
    }

    #[test]
    fn the_behaviour_policy_sums_to_one_and_mixes_in_epsilon() {
        let pb = behaviour_policy(&[0.7, 0.2, 0.1, 0.0, 0.0], 0.1);
        assert!((pb.iter().sum::<f32>() - 1.0).abs() < 1e-6);
        assert!((pb[0] - (0.9 * 0.7 + 0.02)).abs() < 1e-6);
        assert!((pb[4] - 0.02).abs() < 1e-7, "every action keeps ε/|U|");
        assert_eq!(sample(&pb, 0.0), 0);
        assert_eq!(sample(&pb, 0.999_999), 4);
    }

    #[test]
    fn the_advantage_matches_a_hand_computed_example_and_a_naive_loop() {
        let d = device();
        // Q = [1, 2, 4], π = [0.5, 0.25, 0.25], taken 2: A = 4 − (0.5 + 0.5 + 1) = 2.
        let q = Tensor::<3>::from_floats([[[1.0, 2.0, 4.0]]], &d);
        let pi = Tensor::<3>::from_floats([[[0.5, 0.25, 0.25]]], &d);
        let taken = Tensor::<3, Int>::from_data(TensorData::new(vec![2i64], [1, 1, 1]), &d);
        let a = counterfactual_advantage(q, pi, taken).into_scalar::<f32>();
        assert_eq!(a, 2.0);
        let mut rng = EnvRng::new(9);
        let (rows, actions) = (7, 5);
        let qv: Vec<f32> = (0..rows * actions)
            .map(|_| rng.uniform_range(-3.0, 3.0) as f32)
            .collect();
        let mut pv: Vec<f32> = (0..rows * actions).map(|_| rng.uniform() as f32).collect();
        for row in pv.chunks_mut(actions) {
            let s: f32 = row.iter().sum();
            row.iter_mut().for_each(|p| *p /= s);
        }
        let tv: Vec<i64> = (0..rows).map(|_| rng.below(actions) as i64).collect();
        let got = counterfactual_advantage(
            Tensor::from_data(TensorData::new(qv.clone(), [1, rows, actions]), &d),
            Tensor::from_data(TensorData::new(pv.clone(), [1, rows, actions]), &d),
            Tensor::from_data(TensorData::new(tv.clone(), [1, rows, 1]), &d),
        )
        .into_data()
        .try_into_vec_as::<f32>()
        .unwrap();
        for r in 0..rows {
            let mut baseline = 0.0;
            for u in 0..actions {
                baseline += pv[r * actions + u] * qv[r * actions + u];
            }
            let want = qv[r * actions + tv[r] as usize] - baseline;
            assert!(
                (got[r] - want).abs() < 1e-5,
                "row {r}: {} vs {want}",
                got[r]
            );
        }
    }

    #[test]
    fn td_targets_bootstrap_from_the_next_taken_action_and_stop_at_the_end() {
        let rewards = vec![vec![1.0, 0.0], vec![2.0, 1.0], vec![3.0, -1.0]];
        let q = vec![vec![9.0, 9.0], vec![10.0, 20.0], vec![30.0, 40.0]];
        let y = td_targets(&rewards, &q, 0.5, 0.0);
        assert_eq!(y[2], vec![3.0, -1.0], "terminal: the reward alone");
        assert_eq!(y[1], vec![2.0 + 0.5 * 30.0, 1.0 + 0.5 * 40.0]);
        assert_eq!(y[0], vec![1.0 + 0.5 * 10.0, 0.5 * 20.0]);
        // λ = 1: the discounted Monte-Carlo return.
        let mc = td_targets(&rewards, &q, 0.5, 1.0);
        assert_eq!(
            mc[0],
            vec![1.0 + 0.5 * (2.0 + 0.5 * 3.0), 0.5 * (1.0 - 0.5 * 1.0)]
        );
    }

    /// A speaker-listener COMA-DIAL trainer at E = 4 with `edit` applied to its
    /// hyperparameters.
    fn speaker_listener(edit: impl Fn(&mut ComaDialConfig)) -> ComaDial {
        let mut config = RunConfig::preset("speaker-listener-coma").unwrap();
        config.set_episodes_per_iteration(4);
        edit(config.coma_dial_mut().unwrap());
        ComaDial::new(config, &device()).unwrap()
    }

    /// One iteration's statistics of a population of one.
    fn step(coma: &mut ComaDial) -> IterationStats {
        coma.train_iteration()[0]
    }

    #[test]
    fn the_time_feature_widens_the_critic_input_by_one_and_trains() {
        let _turn = burn_comm::device::rng_lock();
        let mut coma = speaker_listener(|hp| hp.critic_time_feature = true);
        let (_, role) = coma.core.roles.acting().next().unwrap();
        let (spec, state) = (coma.core.train_env.spec(), coma.core.train_env.state_size());
        let mut off = coma.hp.clone();
        off.critic_time_feature = false;
        assert_eq!(
            critic_config(spec, state, role, &coma.hp).d_input,
            critic_config(spec, state, role, &off).d_input + 1
        );
        assert!(step(&mut coma).critic_loss.unwrap().is_finite());
    }

    #[test]
    fn the_entropy_bonus_lowers_the_actor_loss_by_beta_times_the_policy_entropy() {
        let _turn = burn_comm::device::rng_lock();
        // The same seed plays the same batch: the losses differ by β · mean H(π) of the one
        // acting role (the listener, 5 actions), so 0 < H ≤ ln 5.
        let beta = 0.1;
        let plain = step(&mut speaker_listener(|_| {})).loss;
        let bonus = step(&mut speaker_listener(|hp| hp.entropy_coefficient = beta)).loss;
        let entropy = (plain - bonus) as f64 / beta;
        assert!(
            entropy > 0.0 && entropy <= 5f64.ln() + 1e-4,
            "H = {entropy}"
        );
    }

    #[test]
    fn a_behaviour_weight_floor_changes_the_actor_loss_and_off_it_does_not() {
        let _turn = burn_comm::device::rng_lock();
        let plain = step(&mut speaker_listener(|_| {})).loss;
        let zero = step(&mut speaker_listener(|hp| hp.behaviour_weight_floor = 0.0)).loss;
        assert_eq!(plain, zero);
        let floored = step(&mut speaker_listener(|hp| hp.behaviour_weight_floor = 1.0)).loss;
        assert!(floored.is_finite() && floored != plain);
    }

    #[test]
    fn the_listeners_actor_loss_reaches_the_speakers_c_net() {
        let _turn = burn_comm::device::rng_lock();
        let d = device();
        let mut config = RunConfig::preset("speaker-listener-coma").unwrap();
        config.set_episodes_per_iteration(4);
        let mut coma = ComaDial::new(config, &d).unwrap();
        let before = coma.member_agents(0).roles[0].cnet.clone().unwrap();
        // α > 0 needs a small critic loss; one step at α_max shows the C-Net moving.
        coma.smoothed_critic_loss = vec![Some(0.0)];
        coma.hp.critic_loss_smoothing = 1.0;
        let s = step(&mut coma);
        assert_eq!(s.actor_lr, Some(1e-3));
        let after = coma.member_agents(0).roles[0].cnet.clone().unwrap();
        assert_ne!(
            flat_params(&before),
            flat_params(&after),
            "the speaker's C-Net learns from the listener's actor loss"
        );
    }

    #[test]
    fn the_actor_unfreezes_within_100_iterations_with_the_defaults() {
        let _turn = burn_comm::device::rng_lock();
        let d = device();
        let mut coma =
            ComaDial::new(RunConfig::preset("speaker-listener-coma").unwrap(), &d).unwrap();
        let alpha = (0..100)
            .map(|_| step(&mut coma).actor_lr.unwrap())
            .fold(0.0f32, f32::max);
        assert!(
            alpha > 0.0,
            "α stayed 0 (critic loss {:?})",
            coma.smoothed_critic_loss[0]
        );
    }

    /// The learning pass over all steps against the step-by-step graph, on each CPU backend:
    /// simple reference (two agents sharing their networks, talking both ways, 25 steps) with
    /// GS's noise, a per-bit channel and the entropy bonus, three members.
    #[test]
    fn the_pass_over_all_steps_gives_the_plays_policies_and_the_step_by_step_gradients() {
        let _turn = burn_comm::device::rng_lock();
        let mut base = RunConfig::preset("simple-reference-coma").unwrap();
        base.set_episodes_per_iteration(4);
        base.coma_dial_mut().unwrap().entropy_coefficient = 0.01;
        let text = base.to_toml();
        let base = RunConfig::from_toml(&text, &["method=\"gs\"".to_string()], "t").unwrap();
        let configs = seeds_with_a_channel(&base, 3);
        pass_against_step_by_step(configs, &Setup::default(), 25);
    }

    /// The same on the relay task (episodes that end early, silent links, actions unavailable
    /// at the first step, a global state of its own) with the entropy bonus.
    #[test]
    fn the_pass_over_all_steps_masks_the_relay_tasks_links_episodes_and_actions() {
        let _turn = burn_comm::device::rng_lock();
        let entropy = |c: &mut RunConfig| c.coma_dial_mut().unwrap().entropy_coefficient = 0.01;
        let configs = Relay::noisy_members("speaker-listener-coma", entropy);
        pass_against_step_by_step(configs, &Relay::setup(), 4);
    }

    /// The learning pass over all `steps` steps against the step-by-step graph on each CPU
    /// backend: policies, losses and gradients.
    fn pass_against_step_by_step(configs: Vec<RunConfig>, setup: &Setup, steps: usize) {
        let make = |d: &Device| ComaDial::build(configs.clone(), d, setup).unwrap();
        let over_steps = |c: &ComaDial, steps| c.core.comm.learning_pass(&c.core.disc, steps);
        for (kind, mut coma) in over_steps_on_each_cpu(make, over_steps, steps) {
            let mut losses = |pass| {
                let TrainingPlay { played, rngs } = coma.play_to_learn(pass);
                if coma.critics.is_none() {
                    coma.draw_critics(&rngs);
                }
                let (critics, target) = coma.critics.as_ref().unwrap();
                let losses = coma.summed_losses(&played, critics, &target.valid());
                (losses.critic, losses.actor, played)
            };
            let (critic_a, actor_a, step_by_step) = losses(LearningPass::StepByStep);
            let (critic_b, actor_b, over_steps) = losses(LearningPass::OverSteps);
            for (a, b) in step_by_step.roles.iter().zip(&over_steps.roles) {
                let a = read_host(a.outputs.clone().detach());
                let b = read_host(b.outputs.clone().detach());
                let worst = largest_difference(&a, &b);
                assert!(worst <= 1e-5, "{kind:?}: logits of play and pass: {worst}");
            }
            let read = |t: &Tensor<1>| read_host(t.clone().detach());
            for (x, y) in read(&critic_b).iter().zip(read(&critic_a)) {
                assert_eq!(*x, y, "{kind:?}: the critic reads no message");
            }
            for (x, y) in read(&actor_b).iter().zip(read(&actor_a)) {
                assert!(
                    (x - y).abs() <= 1e-5 * y.abs().max(1.0),
                    "{kind:?}: {x} vs {y}"
                );
            }
            let (a, b) = (
                gradients_of(actor_b, &coma.core.agents),
                gradients_of(actor_a, &coma.core.agents),
            );
            assert!(b.iter().flatten().any(|&g| g != 0.0), "{kind:?}: gradients");
            assert_gradients_close(&a, &b, 1e-5, &format!("{kind:?}"));
        }
    }

    #[test]
    fn td_targets_end_at_an_episodes_last_step() {
        let rewards = vec![vec![1.0, 0.0], vec![2.0, 1.0], vec![3.0, -1.0]];
        let q = vec![vec![9.0, 9.0], vec![10.0, 20.0], vec![30.0, 40.0]];
        // Row 1's episode ends at t = 1, row 0's runs on.
        let last = vec![vec![false, false], vec![false, true], vec![false, false]];
        let y = td_targets_ending(&rewards, &q, Some(&last), 0.5, 0.0);
        assert_eq!(
            y[1],
            vec![2.0 + 0.5 * 30.0, 1.0],
            "its last step: the reward alone"
        );
        assert_eq!(y[0], vec![1.0 + 0.5 * 10.0, 0.5 * 20.0]);
        assert_eq!(td_targets(&rewards, &q, 0.5, 0.0)[1][1], 1.0 + 0.5 * 40.0);
    }

    #[test]
    fn the_critic_reads_the_environments_state_and_the_actors_take_available_actions() {
        let _turn = burn_comm::device::rng_lock();
        let setup = Relay::setup();
        let mut coma = ComaDial::build(
            vec![Relay::exploring("speaker-listener-coma")],
            &device(),
            &setup,
        )
        .unwrap();
        // The state (2), the other listener's action (3), the time left (1).
        let (_, role) = coma.core.roles.acting().next().unwrap();
        let (spec, state) = (coma.core.train_env.spec(), coma.core.train_env.state_size());
        assert_eq!(
            critic_config(spec, state, role, &coma.hp).d_input,
            2 + 3 + 1
        );
        let played = coma.play_to_learn(LearningPass::OverSteps).played;
        assert_eq!(played.states[0].len(), 8 * 2, "E · S");
        for trace in &played.roles {
            assert!(
                !trace.actions[0].contains(&2),
                "pass is not available at t = 0"
            );
            let ratio: Vec<f32> = trace.ratio.iter().flatten().copied().collect();
            assert!(
                ratio.iter().all(|w| w.is_finite() && *w >= 0.0),
                "{ratio:?}"
            );
        }
        let stats = coma.train_iteration()[0];
        assert!(stats.loss.is_finite() && stats.critic_loss.unwrap().is_finite());
        let eval = coma.evaluate();
        assert!(eval[0].team_mean.is_finite() && eval[0].policy_entropy.unwrap() > 0.0);
    }

    #[test]
    fn a_member_whose_episodes_end_at_other_steps_than_the_others_trains_as_its_run_alone() {
        let _turn = burn_comm::device::rng_lock();
        member_trains_as_its_single_run("speaker-listener-coma", |configs| {
            Box::new(ComaDial::build(configs, &device(), &Relay::setup()).unwrap())
        });
    }
}
