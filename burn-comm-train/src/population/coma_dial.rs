//! COMA-DIAL for a population: P runs of one configuration, seeds apart, trained as one
//! computation, member k exactly its single run ([`crate::coma_dial::ComaDial`]) within rounding.
//!
//! One iteration is [`crate::coma_dial`]'s on P · E episodes, member-major (see
//! [`crate::population::dial`] for the streams and the message path): per acting role, each
//! member's critic inputs, TD targets (from its target critic), counterfactual advantages
//! (normalized over its own rows) and actor loss; Σ_p of the members' critic losses takes one
//! critic step, then each member's actor steps at its own scaled learning rate α_p (from its own
//! smoothed critic loss L̄_p), and a member at α_p = 0 does not step at all — its networks, its
//! Adam moments and its step count stay, as its single run skips the step
//! ([`PopulationOptimizer::step_members`]).
//!
//! Where the networks start: a single run's agents are drawn lazily at the evaluation before
//! iteration 0, as DIAL's; its critic (and the target critic, a clone sharing its lazy state) at
//! the first iteration, after that iteration's play has drawn from `stream(seed, TRAIN_DEVICE,
//! 0)`. The population draws each member's critic then, on the device, after seeding it with
//! that stream and drawing as many words as the member's [`MemberRng`] has drawn in the play
//! ([`MemberRng::drawn`]): the device is then where the single run's is.

use std::path::Path;
use std::sync::Arc;

use burn::module::Module;
use burn::optim::GradientsParams;
use burn::tensor::activation::{log_softmax, softmax};
use burn::tensor::{Device, Distribution, Int, Tensor, TensorData};
use burn_comm::agents::Mlp;
use burn_comm::population::{MemberRng, PopulationMlp};
use burn_comm::{Mode, Unit};
use burn_comm_envs::{Delivery, EnvRng};

use super::comm::{MemberInput, PopulationAgents, act_members, send_members, with_values_of};
use super::dial::{
    amplitude_members, eval_streams, member_means, member_streams, same_but_seeds, train_streams,
};
use super::optim_file::{load_member_optim, save_member_optim, set_population_optim};
use crate::checkpoint::{load_json, load_module, save_json, save_module};
use crate::coma_dial::{
    ComaState, Critics, behaviour_policy, critic_config, critic_rewards, critic_rows, sample,
    scaled_actor_lr, td_targets,
};
use crate::comm::{Comm, adopt_population_unit, no_custom_unit, put_unit, unit_at, wire_agents};
use crate::error::TrainError;
use crate::experiment::config::{ComaDialConfig, RunConfig};
use crate::experiment::env::TrainEnv;
use crate::host::{read_host, read_scalars};
use crate::population_optim::{PopulationAdamConfig, PopulationOptimizer};
use crate::roles::{Agents, Role, Roles, argmax};
use crate::seeding::{EVAL_DEVICE, EVAL_EPISODES, TRAIN_DEVICE, TRAIN_EPISODES, stream};
use crate::stats::{EvalResult, IterationStats, team_mean};
use crate::target::soft_update;
use crate::trainer::PopulationTrainer;

/// The critics of every member, one stacked MLP per acting role.
#[derive(Module, Debug)]
pub struct PopulationCritics {
    /// Per acting role, in role order.
    pub nets: Vec<PopulationMlp>,
}

impl PopulationCritics {
    fn from_members(members: &[Critics]) -> Self {
        let nets = (0..members[0].nets.len())
            .map(|r| {
                let m: Vec<Mlp> = members.iter().map(|c| c.nets[r].clone()).collect();
                PopulationMlp::from_members(&m)
            })
            .collect();
        Self { nets }
    }

    fn member(&self, p: usize) -> Critics {
        Critics {
            nets: self.nets.iter().map(|n| n.member(p)).collect(),
        }
    }
}

/// P COMA-DIAL runs trained as one.
pub struct PopulationComaDial {
    configs: Vec<RunConfig>,
    hp: ComaDialConfig,
    roles: Roles,
    comm: Comm,
    templates: Vec<Agents>,
    agents: PopulationAgents,
    disc: burn_comm::Discretizer,
    /// The critics and target critics, once drawn (iteration 0) or loaded.
    critics: Option<(PopulationCritics, PopulationCritics)>,
    actor_optim: PopulationOptimizer,
    critic_optim: PopulationOptimizer,
    train_env: TrainEnv,
    eval_env: TrainEnv,
    smoothed_critic_loss: Vec<Option<f64>>,
    device: Device,
    iteration: usize,
    fresh: bool,
}

impl PopulationComaDial {
    /// Whether a population can train `config`'s runs (else the reason).
    pub fn check(config: &RunConfig) -> Result<(), TrainError> {
        Self::check_tables(config)?;
        no_custom_unit(config)
    }

    fn check_tables(config: &RunConfig) -> Result<&ComaDialConfig, TrainError> {
        config.coma_dial().ok_or_else(|| {
            TrainError::Unsupported("a COMA-DIAL population needs a [coma_dial] table".into())
        })
    }

    /// Builds a population of `configs.len()` members (equal but for their seeds) on an
    /// autodiff `device`.
    pub fn new(configs: Vec<RunConfig>, device: &Device) -> Result<Self, TrainError> {
        Self::build(configs, device, None)
    }

    /// [`PopulationComaDial::new`] with a user's own unit in place of the method, as
    /// [`crate::coma_dial::ComaDial::with_unit`] trains one run; the unit must take its noise
    /// ([`burn_comm::Unit::noise_kind`]).
    pub fn with_unit(
        configs: Vec<RunConfig>,
        unit: Arc<dyn Unit>,
        device: &Device,
    ) -> Result<Self, TrainError> {
        Self::build(configs, device, Some(unit))
    }

    fn build(
        mut configs: Vec<RunConfig>,
        device: &Device,
        unit: Option<Arc<dyn Unit>>,
    ) -> Result<Self, TrainError> {
        adopt_population_unit(&mut configs, unit.as_ref())?;
        let first = same_but_seeds(&configs)?;
        let hp = Self::check_tables(first)?.clone();
        let n = configs.len();
        let train_env = TrainEnv::new(&first.env, n * hp.episodes_per_iteration)?;
        let eval_env = TrainEnv::new(&first.env, n * first.eval_episodes)?;
        let mut wired = None;
        let mut templates = Vec::with_capacity(n);
        for c in &configs {
            let (roles, comm, agents) = wire_agents(
                c,
                train_env.spec(),
                hp.agent_index,
                &hp.cnet_hidden,
                &hp.anet_hidden,
                device,
            )?;
            if comm.delivery != Delivery::NextStep {
                return Err(TrainError::Unsupported(
                    "COMA-DIAL is for the multi-step MPE experiments (next-step delivery); use \
                     DIAL for the matrix games"
                        .to_string(),
                ));
            }
            // Drawn as the single run draws them in a run directory (see crate::population).
            device.seed(stream(c.seed, EVAL_DEVICE, 0));
            let _drawn = agents.valid();
            templates.push(agents);
            wired.get_or_insert((roles, comm));
        }
        let (roles, comm) = wired.expect("at least one member");
        put_unit(&mut templates, unit.as_ref());
        let agents = PopulationAgents::from_members(&templates)?;
        Ok(Self {
            disc: templates[0].disc.clone(),
            actor_optim: fresh_optim(&hp),
            critic_optim: fresh_optim(&hp),
            smoothed_critic_loss: vec![None; n],
            configs,
            hp,
            roles,
            comm,
            templates,
            agents,
            critics: None,
            train_env,
            eval_env,
            device: device.clone(),
            iteration: 0,
            fresh: true,
        })
    }

    /// Fresh (lazy) critics of one member, as its single run builds them.
    fn fresh_critics(&self) -> Critics {
        let spec = self.train_env.spec();
        Critics {
            nets: self
                .roles
                .acting()
                .map(|(_, r)| critic_config(spec, r, &self.hp).init(&self.device))
                .collect(),
        }
    }

    /// Each member's critics drawn where its single run draws them: on the device, seeded
    /// with the member's `stream(seed, TRAIN_DEVICE, it)` and advanced past the `rngs[p]`'s
    /// draws of this iteration's play.
    fn draw_critics(&mut self, rngs: &[MemberRng], it: usize) {
        let seeds = member_streams(&self.configs, TRAIN_DEVICE, it);
        let members: Vec<Critics> = seeds
            .iter()
            .zip(rngs)
            .map(|(&seed, rng)| {
                self.device.seed(seed);
                if rng.drawn() > 0 {
                    let past: Tensor<1> =
                        Tensor::random([rng.drawn()], Distribution::Default, &self.device);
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

    /// Member `p`'s networks as its single run holds them.
    pub fn member_agents(&self, p: usize) -> Agents {
        self.agents.member(p, &self.templates[p])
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

    /// [`crate::coma_dial`]'s losses of acting role `role` (`slot`-th) for every member, `[P]`
    /// each.
    fn role_losses(
        &self,
        slot: usize,
        role: &Role,
        played: &Played,
        critics: &PopulationCritics,
        target: &PopulationCritics,
    ) -> RoleLosses {
        let trace = &played.roles[slot];
        let batch = self.member_batch(role, played, trace);
        let (q, critic, critic_halves) = self.critic_losses(slot, &batch, critics, target);
        let (n_members, rows) = (self.configs.len(), batch.rows);
        let q = q.detach();
        let spread = (q.clone().max_dim(2) - q.clone().min_dim(2)).reshape([n_members, rows]);
        let q_spread = member_means(spread);
        let actor = self.actor_losses(trace, q, batch);
        RoleLosses {
            critic,
            actor,
            critic_halves,
            q_spread,
        }
    }

    /// Each member's host data for `role`'s critic and actor: critic inputs, rewards, taken
    /// actions and behaviour weights, member-major.
    fn member_batch(&self, role: &Role, played: &Played, trace: &RoleTrace) -> MemberBatch {
        let n_members = self.configs.len();
        let (n, width) = (self.roles.n_agents, self.train_env.obs_width());
        let e = played.returns.len() / n / n_members;
        let k = role.members.len();
        let steps = played.obs.len();
        let rows = steps * e * k;
        let (mut x, mut rewards, mut taken, mut ratio) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let mut cols = 1;
        let floor = self.hp.behaviour_weight_floor as f32;
        let (obs_span, joint_span, row_span) = (e * n * width, e * n, e * k);
        let part = |v: &[Vec<f32>], p: usize, span: usize| -> Vec<Vec<f32>> {
            v.iter()
                .map(|o| o[p * span..(p + 1) * span].to_vec())
                .collect()
        };
        for p in 0..n_members {
            let joint: Vec<Vec<usize>> = played
                .joint
                .iter()
                .map(|j| j[p * joint_span..(p + 1) * joint_span].to_vec())
                .collect();
            let (rows_p, c) = critic_rows(
                self.train_env.spec(),
                role,
                &part(&played.obs, p, obs_span),
                &joint,
                e,
                width,
                self.hp.critic_time_feature,
            );
            x.extend(rows_p);
            cols = c;
            let team = part(&played.rewards, p, joint_span);
            let own = part(&trace.rewards, p, row_span);
            rewards.push(critic_rewards(&team, &own, role, n, self.hp.team_reward));
            for t in 0..steps {
                let span = p * row_span..(p + 1) * row_span;
                taken.extend(trace.actions[t][span.clone()].iter().map(|&a| a as i64));
                ratio.extend(
                    trace.ratio[t][span]
                        .iter()
                        .map(|&w| if floor > 0.0 { w.max(floor) } else { w }),
                );
            }
        }
        let d = &self.device;
        MemberBatch {
            x: Tensor::<3>::from_data(TensorData::new(x, [n_members, rows, cols]), d),
            taken: Tensor::<3, Int>::from_data(TensorData::new(taken, [n_members, rows, 1]), d),
            rewards,
            ratio,
            rows,
            steps,
        }
    }

    /// Each member's Q(s, ·), its critic's TD loss mean (y − Q(s, u))² with y from its target
    /// critic, and the loss over the first and second half of the steps.
    ///
    /// # Shapes
    /// - Q: `[P, rows, A]`; the losses: `[P]`.
    fn critic_losses(
        &self,
        slot: usize,
        batch: &MemberBatch,
        critics: &PopulationCritics,
        target: &PopulationCritics,
    ) -> (Tensor<3>, Tensor<1>, Option<(Tensor<1>, Tensor<1>)>) {
        let (n_members, rows, steps) = (self.configs.len(), batch.rows, batch.steps);
        let taken = &batch.taken;
        let q = critics.nets[slot].forward(batch.x.clone());
        let q_target = read_host(
            target.nets[slot]
                .forward(batch.x.clone())
                .gather(2, taken.clone()),
        );
        let mut y = Vec::with_capacity(n_members * rows);
        for (p, rewards) in batch.rewards.iter().enumerate() {
            let target_q: Vec<Vec<f32>> = q_target[p * rows..(p + 1) * rows]
                .chunks(rewards[0].len())
                .map(<[f32]>::to_vec)
                .collect();
            let y_p = td_targets(rewards, &target_q, self.hp.gamma, self.hp.td_lambda);
            y.extend(y_p.into_iter().flatten());
        }
        let y = Tensor::<3>::from_data(TensorData::new(y, [n_members, rows, 1]), &self.device);
        let squared = (q.clone().gather(2, taken.clone()) - y)
            .powi_scalar(2)
            .reshape([n_members, rows]);
        let halves = (steps >= 2).then(|| {
            let split = steps / 2 * (rows / steps);
            let d = squared.clone().detach();
            (
                member_means(d.clone().slice([0..n_members, 0..split])),
                member_means(d.slice([0..n_members, split..rows])),
            )
        });
        (q, member_means(squared), halves)
    }

    /// Each member's actor loss mean −A · (π/π_b) · ln π(u), A normalized over its rows, minus
    /// β · H(π) with an entropy bonus.
    ///
    /// # Shapes
    /// - `q`: `[P, rows, A]` (detached); output: `[P]`.
    fn actor_losses(&self, trace: &RoleTrace, q: Tensor<3>, batch: MemberBatch) -> Tensor<1> {
        let (n_members, rows) = (self.configs.len(), batch.rows);
        let pi = Tensor::cat(trace.pi.clone(), 1);
        let baseline = (pi * q.clone()).sum_dim(2);
        let mut advantage = (q.gather(2, batch.taken) - baseline).reshape([n_members, rows]);
        if self.hp.normalize_advantage {
            let mean = member_means(advantage.clone()).reshape([n_members, 1]);
            let centered = advantage.clone() - mean;
            let std = member_means(centered.powi_scalar(2))
                .sqrt()
                .add_scalar(1e-8)
                .reshape([n_members, 1]);
            advantage = advantage / std;
        }
        let ratio = Tensor::<2>::from_data(
            TensorData::new(batch.ratio, [n_members, rows]),
            &self.device,
        );
        let log_pi = Tensor::cat(trace.log_pi_taken.clone(), 1).reshape([n_members, rows]);
        let mut actor = member_means(advantage * ratio * log_pi).neg();
        if self.hp.entropy_coefficient > 0.0 {
            let entropy = Tensor::cat(trace.entropy.clone(), 1).reshape([n_members, rows]);
            actor = actor - member_means(entropy) * self.hp.entropy_coefficient;
        }
        actor
    }

    /// The critics' and the actors' losses of every member summed over the acting roles (the
    /// actors' with the L1 penalty), `[P]` each, and the statistics to read (`[P]` each): both
    /// losses, the communication amplitude, the Q spread and, for episodes of more than one
    /// step, the critic loss of the first and the second half of the steps.
    fn summed_losses(
        &self,
        played: &Played,
        critics: &PopulationCritics,
        target_valid: &PopulationCritics,
    ) -> (Tensor<1>, Tensor<1>, Vec<Tensor<1>>) {
        let losses: Vec<RoleLosses> = self
            .roles
            .acting()
            .enumerate()
            .map(|(slot, (_, role))| self.role_losses(slot, role, played, critics, target_valid))
            .collect();
        let halves: Option<Vec<(Tensor<1>, Tensor<1>)>> =
            losses.iter().map(|l| l.critic_halves.clone()).collect();
        let n_roles = losses.len();
        let q_spread = sum(losses.iter().map(|l| l.q_spread.clone()).collect()) / n_roles as f32;
        let (critic_losses, actor_losses): (Vec<_>, Vec<_>) =
            losses.into_iter().map(|l| (l.critic, l.actor)).unzip();
        let critic_loss = sum(critic_losses);
        let mut actor_loss = sum(actor_losses);
        if self.hp.l1_coefficient > 0.0 {
            actor_loss = actor_loss + l1_members(&self.agents) * self.hp.l1_coefficient;
        }
        let n = self.configs.len();
        let mut stats = vec![
            critic_loss.clone().detach(),
            actor_loss.clone().detach(),
            amplitude_members(played.logits.clone(), n, &self.device),
            q_spread,
        ];
        if let Some(halves) = halves {
            let (early, late): (Vec<_>, Vec<_>) = halves.into_iter().unzip();
            stats.push(sum(early));
            stats.push(sum(late));
        }
        (critic_loss, actor_loss, stats)
    }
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

/// A role's host data for every member over a played batch.
struct MemberBatch {
    /// The critic's input rows, `[P, rows, cols]`.
    x: Tensor<3>,
    /// The action each row took, `[P, rows, 1]`.
    taken: Tensor<3, Int>,
    /// Per member, per step, per episode: the reward its critic learns from.
    rewards: Vec<Vec<Vec<f32>>>,
    /// The behaviour weights π/π_b (floored where configured), member-major, `P · rows`.
    ratio: Vec<f32>,
    /// T · E · (the role's agents).
    rows: usize,
    /// T.
    steps: usize,
}

impl PopulationTrainer for PopulationComaDial {
    fn configs(&self) -> &[RunConfig] {
        &self.configs
    }

    fn iteration(&self) -> usize {
        self.iteration
    }

    fn n_agents(&self) -> usize {
        self.roles.n_agents
    }

    fn env_steps_per_iteration(&self) -> usize {
        self.hp.episodes_per_iteration * self.train_env.spec().episode_length
    }

    fn train_iteration(&mut self) -> Vec<IterationStats> {
        // ---- seeding: each member's streams of this iteration ----
        let it = self.iteration;
        let (mut rngs, mut explore) = train_streams(&self.configs, it);
        self.fresh = false;
        self.disc = unit_at(&self.configs[0], &self.disc, it);
        // ---- play ----
        let episode_seeds = member_streams(&self.configs, TRAIN_EPISODES, it);
        let entropy = self.hp.entropy_coefficient > 0.0;
        let played = play_members(
            &self.roles,
            &self.comm,
            &self.agents,
            &self.disc,
            &mut self.train_env,
            &episode_seeds,
            Mode::Train,
            Some((self.hp.epsilon, &mut explore, entropy)),
            &mut rngs,
        );
        if self.critics.is_none() {
            self.draw_critics(&rngs, it);
        }
        let (critics, target) = self.critics.take().expect("drawn above");
        let target_valid = target.valid();
        // ---- losses, each member's summed over the acting roles ----
        let (critic_loss, actor_loss, stats) = self.summed_losses(&played, &critics, &target_valid);
        let n = self.configs.len();
        // ---- critic step ----
        let grads = GradientsParams::from_grads(critic_loss.sum().backward(), &critics);
        let lrs = vec![self.hp.critic_lr; n];
        let critics = self.critic_optim.step(&lrs, critics, grads);
        let stats = read_scalars(stats);
        // ---- actor step: member p at its own α_p, not at all at α_p = 0 ----
        let alphas: Vec<f64> = (0..n).map(|p| self.scaled_lr(p, stats[p])).collect();
        let grads = GradientsParams::from_grads(actor_loss.sum().backward(), &self.agents);
        let lrs: Vec<Option<f64>> = alphas.iter().map(|&a| (a > 0.0).then_some(a)).collect();
        let agents = self.agents.clone();
        self.agents = self.actor_optim.step_members(&lrs, agents, grads);
        // ---- target update ----
        let target = soft_update(target, &critics, self.hp.target_update);
        self.critics = Some((critics, target));
        self.iteration += 1;
        member_stats(&stats, &alphas, &played.returns, self.roles.n_agents)
    }

    fn evaluate(&mut self) -> Vec<EvalResult> {
        let it = self.iteration;
        let fresh = std::mem::take(&mut self.fresh).then_some(self.templates.as_slice());
        let mut rngs = eval_streams(&self.configs, it, fresh);
        let agents = self.agents.valid();
        let episode_seeds = member_streams(&self.configs, EVAL_EPISODES, it);
        let played = play_members(
            &self.roles,
            &self.comm,
            &agents,
            &self.disc,
            &mut self.eval_env,
            &episode_seeds,
            Mode::Eval,
            None,
            &mut rngs,
        );
        let n = self.configs.len();
        let amplitudes = read_host(amplitude_members(played.logits, n, &self.device));
        let per_member = played.returns.len() / n;
        (0..n)
            .map(|p| {
                let (entropy, rows) = played.roles.iter().fold((0.0, 0), |(h, r), t| {
                    let rows_p = t.actions.iter().map(|a| a.len() / n).sum::<usize>();
                    (h + t.entropy_sum[p], r + rows_p)
                });
                let greedy = played
                    .roles
                    .iter()
                    .zip(self.roles.acting())
                    .map(|(t, (_, r))| {
                        let mut counts = vec![0usize; r.n_actions];
                        for step in &t.actions {
                            let span = step.len() / n;
                            step[p * span..(p + 1) * span]
                                .iter()
                                .for_each(|&a| counts[a] += 1);
                        }
                        let total = counts.iter().sum::<usize>().max(1) as f32;
                        counts.into_iter().map(|c| c as f32 / total).collect()
                    })
                    .collect();
                let returns = &played.returns[p * per_member..(p + 1) * per_member];
                EvalResult::from_returns(returns, self.roles.n_agents, amplitudes[p])
                    .with_policy((entropy / rows.max(1) as f64) as f32, greedy)
            })
            .collect()
    }

    /// Member `member`'s files as its single run writes them (`agents.bpk`, `critic.bpk`,
    /// `target_critic.bpk`, `actor_optimizer.bpk`, `critic_optimizer.bpk`, `coma_state.json`).
    fn save(&self, member: usize, dir: &Path) -> Result<(), TrainError> {
        let agents = self.member_agents(member);
        save_module(&agents, dir, "agents.bpk")?;
        let (online, target) = self.critics.as_ref().ok_or_else(|| {
            TrainError::Unsupported("a checkpoint before the first iteration".into())
        })?;
        let critics = online.member(member);
        save_module(&critics, dir, "critic.bpk")?;
        // The target shares the critic's ids, as a single run's clone does.
        let target = with_values_of(critics.clone(), &target.member(member));
        save_module(&target, dir, "target_critic.bpk")?;
        let (agents_file, critic_file) = (dir.join("agents.bpk"), dir.join("critic.bpk"));
        save_member_optim(
            &self.actor_optim,
            &self.agents,
            &agents,
            member,
            &agents_file,
            dir,
            "actor_optimizer.bpk",
        )?;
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
        let (mut agents, mut critics, mut targets) = (Vec::new(), Vec::new(), Vec::new());
        let (mut actor_moments, mut critic_moments) = (Vec::new(), Vec::new());
        for (p, dir) in dirs.iter().enumerate() {
            let a = load_module(self.templates[p].clone(), dir, "agents.bpk")?;
            let c = load_module(self.fresh_critics(), dir, "critic.bpk")?;
            targets.push(load_module(self.fresh_critics(), dir, "target_critic.bpk")?);
            let rule = self.actor_optim.rule();
            actor_moments.push(load_member_optim(&a, rule, dir, "actor_optimizer.bpk")?);
            critic_moments.push(load_member_optim(&c, rule, dir, "critic_optimizer.bpk")?);
            let state: ComaState = load_json(dir, "coma_state.json")?;
            self.smoothed_critic_loss[p] = state.smoothed_critic_loss;
            agents.push(a);
            critics.push(c);
        }
        self.agents = PopulationAgents::from_members(&agents)?;
        let online = PopulationCritics::from_members(&critics);
        let target = with_values_of(online.clone(), &PopulationCritics::from_members(&targets));
        self.actor_optim = fresh_optim(&self.hp);
        self.critic_optim = fresh_optim(&self.hp);
        set_population_optim(&mut self.actor_optim, &self.agents, &actor_moments);
        set_population_optim(&mut self.critic_optim, &online, &critic_moments);
        self.critics = Some((online, target));
        self.iteration = iteration;
        self.fresh = false;
        Ok(())
    }
}

fn fresh_optim(hp: &ComaDialConfig) -> PopulationOptimizer {
    let clip = (hp.grad_clip_norm > 0.0).then_some(hp.grad_clip_norm as f32);
    PopulationAdamConfig::new().with_grad_clip_norm(clip).init()
}

/// One acting role's record of a played batch, every member's rows (member-major).
struct RoleTrace {
    /// Per step: ln π(u), `[P, rows, 1]` (in the graph).
    log_pi_taken: Vec<Tensor<3>>,
    /// Per step: π, `[P, rows, A]` (detached).
    pi: Vec<Tensor<3>>,
    /// Per step: the taken action of every row.
    actions: Vec<Vec<usize>>,
    /// Per step: π(u)/π_b(u) of every row.
    ratio: Vec<Vec<f32>>,
    /// Per step: every row's reward.
    rewards: Vec<Vec<f32>>,
    /// Per member: Σ of the policy's entropy over its steps and rows (greedy plays only).
    entropy_sum: Vec<f64>,
    /// Per step: H(π), `[P, rows, 1]` (with an entropy bonus only).
    entropy: Vec<Tensor<3>>,
}

struct RoleLosses {
    critic: Tensor<1>,
    actor: Tensor<1>,
    critic_halves: Option<(Tensor<1>, Tensor<1>)>,
    q_spread: Tensor<1>,
}

struct Played {
    roles: Vec<RoleTrace>,
    /// Per step: the `[P · E, N, W]` observations acted on.
    obs: Vec<Vec<f32>>,
    /// Per step: `[P · E, N]` actions.
    joint: Vec<Vec<usize>>,
    /// Per step: `[P · E, N]` rewards.
    rewards: Vec<Vec<f32>>,
    /// `[P · E, N]` returns.
    returns: Vec<f32>,
    /// Per step and sending role: `[P, E · k, bits]` unit inputs.
    logits: Vec<Tensor<3>>,
}

/// ε, each member's exploration stream, whether H(π) stays in the graph (None: greedy).
type Explore<'a> = Option<(f64, &'a mut [EnvRng], bool)>;

/// [`crate::coma_dial`]'s `play` for a population (member p's draws from `rngs[p]` and its
/// exploration stream, in its single run's order).
#[allow(clippy::too_many_arguments)] // the parts of one COMA-DIAL batch, named at the call
fn play_members(
    roles: &Roles,
    comm: &Comm,
    agents: &PopulationAgents,
    disc: &burn_comm::Discretizer,
    env: &mut TrainEnv,
    episode_seeds: &[u64],
    mode: Mode,
    mut explore: Explore<'_>,
    rngs: &mut [MemberRng],
) -> Played {
    let (pe, n, width) = (env.n_episodes(), roles.n_agents, env.obs_width());
    let p = episode_seeds.len();
    let mut obs = env.reset_members(episode_seeds).to_vec();
    let mut in_flight = comm.in_flight(pe);
    let mut played = Played::new(roles, p, pe * n);
    for _t in 0..env.spec().episode_length {
        let inputs: Vec<MemberInput> = roles
            .observe(&obs, pe, width)
            .into_iter()
            .map(|x| MemberInput::split(x, p))
            .collect();
        let (sent, logits) = send_members(comm, agents, disc, &inputs, mode, rngs);
        played.logits.extend(logits);
        let heard = in_flight.exchange(sent);
        let mut outputs = act_members(comm, agents, &inputs, heard, mode, rngs);
        let mut joint = vec![0usize; pe * n];
        for (trace, (g, r)) in played.roles.iter_mut().zip(roles.acting()) {
            let logits = outputs[g].take().expect("acting roles have an A-Net");
            sample_actions(r, logits, &mut joint, n, &mut explore, trace);
        }
        let step = env.step(&joint);
        for (trace, (_, r)) in played.roles.iter_mut().zip(roles.acting()) {
            trace.rewards.push(r.rows_of(step.rewards, n));
        }
        played.rewards.push(step.rewards.to_vec());
        for (ret, &rew) in played.returns.iter_mut().zip(step.rewards) {
            *ret += rew;
        }
        played
            .obs
            .push(std::mem::replace(&mut obs, step.observations.to_vec()));
        played.joint.push(joint);
    }
    played
}

impl Played {
    /// An empty record of `p` members' play, with `returns` (P · E · N) zeroed returns.
    fn new(roles: &Roles, p: usize, returns: usize) -> Self {
        Played {
            roles: roles
                .acting()
                .map(|_| RoleTrace {
                    log_pi_taken: Vec::new(),
                    pi: Vec::new(),
                    actions: Vec::new(),
                    ratio: Vec::new(),
                    rewards: Vec::new(),
                    entropy_sum: vec![0.0; p],
                    entropy: Vec::new(),
                })
                .collect(),
            obs: Vec::new(),
            joint: Vec::new(),
            rewards: Vec::new(),
            returns: vec![0.0; returns],
            logits: Vec::new(),
        }
    }
}

/// [`crate::coma_dial`]'s `sample_actions` for every member's rows of role `r` (`[P, rows, A]`
/// logits; member p samples from its own stream).
///
/// # Shapes
/// - `logits`: `[P, E·k, actions]`; `joint`: `[P·E·N]`
fn sample_actions(
    r: &Role,
    logits: Tensor<3>,
    joint: &mut [usize],
    n: usize,
    explore: &mut Explore<'_>,
    trace: &mut RoleTrace,
) {
    let device = &logits.device();
    let [p, rows, n_actions] = logits.dims();
    let entropy_in_graph = matches!(explore, Some((_, _, true)));
    let pi = softmax(logits.clone(), 2);
    let pi_host = read_host(pi.clone());
    let (mut actions, mut ratio) = (Vec::with_capacity(p * rows), Vec::new());
    for (row, probs) in pi_host.chunks(n_actions).enumerate() {
        let member = row / rows;
        if explore.is_none() {
            trace.entropy_sum[member] -= probs
                .iter()
                .filter(|&&q| q > 0.0)
                .map(|&q| q as f64 * (q as f64).ln())
                .sum::<f64>();
        }
        let a = match explore.as_mut() {
            Some((eps, rngs, _)) => {
                let pb = behaviour_policy(probs, *eps);
                let a = sample(&pb, rngs[member].uniform());
                ratio.push(probs[a] / pb[a]);
                a
            }
            None => argmax(probs),
        };
        joint[r.slot_of_row(row, n)] = a;
        actions.push(a);
    }
    if explore.is_some() {
        let idx: Vec<i64> = actions.iter().map(|&a| a as i64).collect();
        let idx = Tensor::<3, Int>::from_data(TensorData::new(idx, [p, rows, 1]), device);
        let log_pi = log_softmax(logits, 2);
        if entropy_in_graph {
            let h = (log_pi.clone().exp() * log_pi.clone()).sum_dim(2).neg();
            trace.entropy.push(h);
        }
        trace.log_pi_taken.push(log_pi.gather(2, idx));
        trace.pi.push(pi.detach());
        trace.ratio.push(ratio);
    }
    trace.actions.push(actions);
}

fn sum(losses: Vec<Tensor<1>>) -> Tensor<1> {
    losses
        .into_iter()
        .reduce(|a, b| a + b)
        .expect("at least one acting role")
}

/// Each member's Σ|θ| over its A-Nets' parameters, `[P]`.
fn l1_members(agents: &PopulationAgents) -> Tensor<1> {
    use burn::module::{ModuleVisitor, Param};
    struct Abs(Option<Tensor<1>>);
    impl ModuleVisitor for Abs {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            let v = param.val();
            let p = v.dims()[0];
            let n = v.shape().num_elements() / p;
            let flat: Tensor<2> = v.abs().reshape([p, n]);
            let s = (0..p)
                .map(|m| flat.clone().slice(m..m + 1).reshape([n]).sum())
                .collect();
            let s = Tensor::cat(s, 0);
            self.0 = Some(match self.0.take() {
                Some(acc) => acc + s,
                None => s,
            });
        }
    }
    let mut abs = Abs(None);
    for role in &agents.roles {
        if let Some(anet) = &role.anet {
            anet.visit(&mut abs);
        }
    }
    abs.0.expect("acting roles have parameters")
}
