//! DIAL for a population: P runs of one configuration, differing only in their seeds, trained
//! as one computation — every member exactly its single run ([`crate::dial::Dial`]).
//!
//! One iteration is [`crate::dial`]'s, top to bottom, on P · E episodes: member p plays its
//! single run's episodes (`VecEnv::seed_members`), explores from its own stream, draws its unit
//! noise and channel flips from its own [`MemberRng`] (in its single run's order: online send,
//! online act, target send, target act, step by step), and its loss is its single run's mean
//! (y − Q)² over its own rows. The optimizer minimizes Σ_p L_p: member p's parameters get
//! ∂L_p/∂θ_p, its single run's gradient, and [`PopulationOptimizer`] steps each member as Burn's Adam
//! steps the single run (per-member clipping), then each member's target follows by the soft
//! update.
//!
//! The networks start where the single runs start in a run directory: a single run draws its
//! networks lazily at their first use, the evaluation before iteration 0, right after seeding the
//! device with `stream(seed, EVAL_DEVICE, 0)` ([`crate::seeding`]). So each member's networks
//! are drawn on the device with that seed at construction, and the population's first evaluation
//! skips them in each member's stream ([`MemberRng::skip`]).
//!
//! Equal to the single runs within rounding (tested): the same ops on the same values, except
//! the reductions over a member's rows (a loss's mean, the communication amplitude) which sum a
//! row of `[P, n]` instead of a whole `[n]` tensor and may round differently.

use std::path::Path;
use std::sync::Arc;

use burn::module::Module;
use burn::optim::GradientsParams;
use burn::tensor::{Device, Int, Tensor, TensorData};
use burn_comm::population::MemberRng;
use burn_comm::{Discretizer, Mode, Unit};
use burn_comm_envs::EnvRng;

use super::comm::{MemberInput, PopulationAgents, act_members, send_members, with_values_of};
use super::optim_file::{load_member_optim, save_member_optim, set_population_optim};
use crate::checkpoint::{load_module, save_module};
use crate::comm::{Comm, adopt_population_unit, no_custom_unit, put_unit, unit_at, wire_agents};
use crate::dial::learned_protocol;
use crate::error::TrainError;
use crate::experiment::config::{DialConfig, OptimizerKind, RunConfig};
use crate::experiment::env::TrainEnv;
use crate::host::{read_host, read_scalars};
use crate::population_optim::{PopulationAdamConfig, PopulationOptimizer, PopulationRmsPropConfig};
use crate::roles::{Agents, Roles, argmax};
use crate::seeding::{
    EVAL_DEVICE, EVAL_EPISODES, TRAIN_DEVICE, TRAIN_EPISODES, TRAIN_EXPLORE, stream,
};
use crate::stats::{EvalResult, IterationStats, Protocol, team_mean};
use crate::target::soft_update;
use crate::trainer::PopulationTrainer;

/// P DIAL runs trained as one: the members' networks stacked, their targets, one optimizer.
pub struct PopulationDial {
    /// The members' configurations, equal but for the seed.
    configs: Vec<RunConfig>,
    hp: DialConfig,
    roles: Roles,
    comm: Comm,
    /// The members' own single-run networks at the start: the structure their checkpoints
    /// are written in.
    templates: Vec<Agents>,
    agents: PopulationAgents,
    disc: Discretizer,
    /// θ⁻ of every member (multi-step episodes only).
    target: Option<PopulationAgents>,
    optim: PopulationOptimizer,
    train_env: TrainEnv,
    eval_env: TrainEnv,
    device: Device,
    iteration: usize,
    /// The networks were drawn from the members' first evaluation streams and nothing has
    /// been played yet: that evaluation skips them.
    fresh: bool,
}

impl PopulationDial {
    /// Builds a population of `configs.len()` members on an autodiff `device`. The configs must
    /// be equal but for their seeds.
    pub fn new(configs: Vec<RunConfig>, device: &Device) -> Result<Self, TrainError> {
        Self::build(configs, device, None)
    }

    /// [`PopulationDial::new`] with a user's own unit in place of the method (recorded as each
    /// member's `unit.custom`), as [`crate::dial::Dial::with_unit`] trains one run. The unit
    /// must take its noise ([`burn_comm::Unit::noise_kind`]): each member's is drawn from the
    /// member's own stream.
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
        // ---- seeding: each member's networks drawn as its single run draws them in a run
        // directory (at the first evaluation, from stream(seed, EVAL_DEVICE, 0)) ----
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
            device.seed(stream(c.seed, EVAL_DEVICE, 0));
            let _drawn = agents.valid();
            templates.push(agents);
            wired.get_or_insert((roles, comm));
        }
        let (roles, comm) = wired.expect("at least one member");
        put_unit(&mut templates, unit.as_ref());
        let agents = PopulationAgents::from_members(&templates)?;
        let target = (train_env.spec().episode_length > 1).then(|| agents.clone());
        Ok(Self {
            disc: templates[0].disc.clone(),
            configs,
            roles,
            comm,
            templates,
            agents,
            target,
            optim: fresh_optim(&hp),
            hp,
            train_env,
            eval_env,
            device: device.clone(),
            iteration: 0,
            fresh: true,
        })
    }

    /// Whether a population can train `config`'s runs (else the reason): DIAL (Adam or RMSprop,
    /// MLP or recurrent A-Nets) with a built-in unit (bit or symbol messages); a user's own
    /// unit through [`PopulationDial::with_unit`].
    pub fn check(config: &RunConfig) -> Result<(), TrainError> {
        Self::check_tables(config)?;
        no_custom_unit(config)
    }

    fn check_tables(config: &RunConfig) -> Result<&DialConfig, TrainError> {
        config.dial().ok_or_else(|| {
            TrainError::Unsupported("a DIAL population needs a [dial] table".to_string())
        })
    }

    /// Member `p`'s networks now, as its single run holds them.
    pub fn member_agents(&self, p: usize) -> Agents {
        self.agents.member(p, &self.templates[p])
    }
}

impl PopulationTrainer for PopulationDial {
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

    /// One training iteration of every member: [`crate::dial::Dial`]'s, on P · E episodes.
    fn train_iteration(&mut self) -> Vec<IterationStats> {
        // ---- seeding: each member's streams of this iteration ----
        let it = self.iteration;
        let (mut rngs, mut explore) = train_streams(&self.configs, it);
        self.fresh = false;
        // ---- the unit at this iteration ----
        self.disc = unit_at(&self.configs[0], &self.disc, it);
        // ---- play ----
        let target = self.target.as_ref().map(Module::valid);
        let episode_seeds = member_streams(&self.configs, TRAIN_EPISODES, it);
        let played = play_members(
            Nets {
                roles: &self.roles,
                comm: &self.comm,
                agents: &self.agents,
                disc: &self.disc,
                target: target.as_ref(),
            },
            &mut self.train_env,
            &episode_seeds,
            Mode::Train,
            Some((self.hp.epsilon, &mut explore)),
            &mut rngs,
        );
        // ---- loss: Σ_p of each member's mean (y − Q)² ----
        let losses = td_loss_members(
            played.q_taken,
            &played.target_max,
            played.rewards,
            self.hp.gamma,
        );
        let n = self.configs.len();
        let stats = vec![
            losses.clone().detach(),
            amplitude_members(played.logits, n, &self.device),
        ];
        // ---- step: each member's gradient, each member's Adam ----
        let grads = GradientsParams::from_grads(losses.sum().backward(), &self.agents);
        let agents = self.agents.clone();
        let lrs = vec![self.hp.learning_rate; n];
        self.agents = self.optim.step(&lrs, agents, grads);
        // ---- target update: θ⁻ ← τθ + (1 − τ)θ⁻, member by member (elementwise) ----
        if let Some(target) = self.target.take() {
            self.target = Some(soft_update(target, &self.agents, self.hp.target_update));
        }
        let stats = read_scalars(stats);
        self.iteration += 1;
        member_stats(&stats, &played.returns, self.roles.n_agents)
    }

    /// Every member's evaluation: [`crate::dial::Dial`]'s, member p's from its own streams.
    fn evaluate(&mut self) -> Vec<EvalResult> {
        let it = self.iteration;
        let fresh = std::mem::take(&mut self.fresh).then_some(self.templates.as_slice());
        let mut rngs = eval_streams(&self.configs, it, fresh);
        let agents = self.agents.valid();
        let episode_seeds = member_streams(&self.configs, EVAL_EPISODES, it);
        let played = play_members(
            Nets {
                roles: &self.roles,
                comm: &self.comm,
                agents: &agents,
                disc: &self.disc,
                target: None,
            },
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
                let returns = &played.returns[p * per_member..(p + 1) * per_member];
                EvalResult::from_returns(returns, self.roles.n_agents, amplitudes[p])
            })
            .collect()
    }

    fn protocol(&mut self, member: usize, samples: usize) -> Option<Protocol> {
        let agents = self.member_agents(member);
        learned_protocol(
            &self.configs[member],
            &self.comm,
            &agents,
            samples,
            &self.device,
        )
    }

    /// Member `member`'s networks, target and Adam state in its single run's files
    /// (`agents.bpk`, `target.bpk`, `optimizer.bpk`, Burn's formats).
    fn save(&self, member: usize, dir: &Path) -> Result<(), TrainError> {
        let agents = self.member_agents(member);
        save_module(&agents, dir, "agents.bpk")?;
        if let Some(t) = &self.target {
            // The target shares the online network's ids, as a single run's clone does.
            let target = with_values_of(agents.clone(), &t.member(member, &self.templates[member]));
            save_module(&target, dir, "target.bpk")?;
        }
        let module_file = dir.join("agents.bpk");
        save_member_optim(
            &self.optim,
            &self.agents,
            &agents,
            member,
            &module_file,
            dir,
            "optimizer.bpk",
        )
    }

    /// Restores what [`PopulationTrainer::save`] wrote for every member, at `iteration`.
    fn load(&mut self, dirs: &[&Path], iteration: usize) -> Result<(), TrainError> {
        let mut online = Vec::with_capacity(dirs.len());
        let mut targets = Vec::with_capacity(dirs.len());
        let mut moments = Vec::with_capacity(dirs.len());
        for (t, dir) in self.templates.iter().zip(dirs) {
            let agents = load_module(t.clone(), dir, "agents.bpk")?;
            let rule = self.optim.rule();
            moments.push(load_member_optim(&agents, rule, dir, "optimizer.bpk")?);
            online.push(agents);
            if self.target.is_some() {
                targets.push(load_module(t.clone(), dir, "target.bpk")?);
            }
        }
        self.agents = PopulationAgents::from_members(&online)?;
        self.optim = fresh_optim(&self.hp);
        set_population_optim(&mut self.optim, &self.agents, &moments);
        if self.target.is_some() {
            let target = PopulationAgents::from_members(&targets)?;
            self.target = Some(with_values_of(self.agents.clone(), &target));
        }
        self.iteration = iteration;
        self.fresh = false;
        Ok(())
    }
}

/// Each member's stream `purpose` of iteration `it` ([`crate::seeding`]).
pub(crate) fn member_streams(configs: &[RunConfig], purpose: u64, it: usize) -> Vec<u64> {
    configs
        .iter()
        .map(|c| stream(c.seed, purpose, it))
        .collect()
}

/// Each member's device RNG replica and exploration stream of training iteration `it`.
pub(crate) fn train_streams(configs: &[RunConfig], it: usize) -> (Vec<MemberRng>, Vec<EnvRng>) {
    let rngs = member_streams(configs, TRAIN_DEVICE, it);
    let explore = member_streams(configs, TRAIN_EXPLORE, it);
    (
        rngs.into_iter().map(MemberRng::seeded).collect(),
        explore.into_iter().map(EnvRng::new).collect(),
    )
}

/// Each member's device RNG replica of the evaluation at `it`; with `fresh` (the members'
/// networks, drawn from this stream just before, as a single run draws them at its first
/// evaluation), past their draws.
pub(crate) fn eval_streams(
    configs: &[RunConfig],
    it: usize,
    fresh: Option<&[Agents]>,
) -> Vec<MemberRng> {
    let mut rngs: Vec<MemberRng> = member_streams(configs, EVAL_DEVICE, it)
        .into_iter()
        .map(MemberRng::seeded)
        .collect();
    for (rng, nets) in rngs.iter_mut().zip(fresh.unwrap_or_default()) {
        skip_network_draws(rng, nets);
    }
    rngs
}

/// Advances `rng` past the draws of `agents`' lazy initialization, in the order a single run's
/// `valid()` visits (and so draws) them: per role the C-Net, then the A-Net — its linear
/// layers Kaiming-uniform (one word per parameter), a recurrent A-Net's GRU layers after them
/// Xavier-normal (Burn's GRU default: a variable number of words each).
fn skip_network_draws(rng: &mut MemberRng, agents: &Agents) {
    for role in &agents.roles {
        if let Some(cnet) = &role.cnet {
            rng.skip(cnet.num_params());
        }
        if let Some(anet) = &role.anet {
            rng.skip(anet.mlp().num_params());
            for layer in anet.gru().unwrap_or_default() {
                rng.skip_normal(layer.num_params());
            }
        }
    }
}

/// The first of `configs`, once checked that they are equal but for their seeds (and valid).
pub(crate) fn same_but_seeds(configs: &[RunConfig]) -> Result<&RunConfig, TrainError> {
    let first = configs
        .first()
        .ok_or_else(|| TrainError::Unsupported("a population needs at least one member".into()))?;
    for c in configs {
        c.validate()?;
        let mut same = c.clone();
        same.seed = first.seed;
        if same.to_toml() != first.to_toml() {
            return Err(TrainError::Unsupported(format!(
                "the members of a population differ only in their seeds; seed {} differs from \
                 seed {} in more",
                c.seed, first.seed
            )));
        }
    }
    Ok(first)
}

/// Adam with the run's clipping, no state yet.
fn fresh_optim(hp: &DialConfig) -> PopulationOptimizer {
    let clip = (hp.grad_clip_norm > 0.0).then_some(hp.grad_clip_norm as f32);
    // The single run's `AdamConfig::new()` / `RmsPropConfig::new()` defaults (dial.rs).
    match hp.optimizer {
        OptimizerKind::Adam => PopulationAdamConfig::new().with_grad_clip_norm(clip).init(),
        OptimizerKind::Rmsprop => PopulationRmsPropConfig::new()
            .with_grad_clip_norm(clip)
            .init(),
    }
}

/// ε and each member's exploration stream, while training (None: greedy).
type Explore<'a> = Option<(f64, &'a mut [EnvRng])>;

/// What one population step reads: the roles, the message path, the networks and the unit.
struct Nets<'a> {
    roles: &'a Roles,
    comm: &'a Comm,
    agents: &'a PopulationAgents,
    disc: &'a Discretizer,
    target: Option<&'a PopulationAgents>,
}

/// One played batch of every member, per step, `[P, rows]` (rows: every acting role's, in
/// role order, as the single run concatenates them).
struct Played {
    q_taken: Vec<Tensor<2>>,
    target_max: Vec<Tensor<2>>,
    rewards: Vec<Tensor<2>>,
    /// `[P · E, N]` returns, member-major.
    returns: Vec<f32>,
    /// Per step and sending role: the unit inputs, `[P, E · k, bits]`.
    logits: Vec<Tensor<3>>,
}

/// [`crate::dial`]'s `play` for a population: `episode_seeds[p]` starts member p's block of
/// episodes; member p draws from `rngs[p]` (device draws) and its exploration stream.
fn play_members(
    nets: Nets<'_>,
    env: &mut TrainEnv,
    episode_seeds: &[u64],
    mode: Mode,
    mut explore: Explore<'_>,
    rngs: &mut [MemberRng],
) -> Played {
    let Nets {
        roles,
        comm,
        agents,
        disc,
        target,
    } = nets;
    let (pe, n, width) = (env.n_episodes(), roles.n_agents, env.obs_width());
    let p = episode_seeds.len();
    let mut obs = env.reset_members(episode_seeds).to_vec();
    let (mut in_flight, mut in_flight_target) = (comm.in_flight(pe), comm.in_flight(pe));
    let mut played = Played {
        q_taken: Vec::new(),
        target_max: Vec::new(),
        rewards: Vec::new(),
        returns: vec![0.0; pe * n],
        logits: Vec::new(),
    };
    for _t in 0..env.spec().episode_length {
        let inputs: Vec<MemberInput> = roles
            .observe(&obs, pe, width)
            .into_iter()
            .map(|x| MemberInput::split(x, p))
            .collect();
        let (sent, logits) = send_members(comm, agents, disc, &inputs, mode, rngs);
        played.logits.extend(logits);
        let q = act_members(comm, agents, &inputs, in_flight.exchange(sent), mode, rngs);
        if let Some(target) = target {
            let (sent, _) = send_members(comm, target, disc, &inputs, mode, rngs);
            let heard = in_flight_target.exchange(sent);
            let q_target = act_members(comm, target, &inputs, heard, mode, rngs);
            if let Some(max) = max_q(q_target) {
                played.target_max.push(max);
            }
        }
        let (actions, taken) = epsilon_greedy_members(roles, &q, &mut explore, comm.device());
        let step = env.step(&actions);
        let rewards = role_rewards(roles, step.rewards, p, comm.device());
        for (ret, &rew) in played.returns.iter_mut().zip(step.rewards) {
            *ret += rew;
        }
        obs.copy_from_slice(step.observations);
        if !taken.is_empty() {
            played.q_taken.push(Tensor::cat(taken, 1));
            played.rewards.push(Tensor::cat(rewards, 1));
        }
    }
    played
}

/// Each member's statistics of an iteration from the read `[loss; amplitude]` (P each) and the
/// `[P · E, N]` returns.
fn member_stats(stats: &[f32], returns: &[f32], n_agents: usize) -> Vec<IterationStats> {
    let n = stats.len() / 2;
    let per_member = returns.len() / n;
    (0..n)
        .map(|p| IterationStats {
            loss: stats[p],
            team_return: team_mean(&returns[p * per_member..(p + 1) * per_member], n_agents),
            comm_amplitude: stats[n + p],
            critic_loss: None,
            actor_lr: None,
            critic_loss_early: None,
            critic_loss_late: None,
            q_spread: None,
        })
        .collect()
}

/// max_u Q⁻ of every acting role's rows, side by side, `[P, rows]` (detached); none without an
/// acting role.
fn max_q(q_target: Vec<Option<Tensor<3>>>) -> Option<Tensor<2>> {
    let maxes: Vec<Tensor<2>> = q_target
        .into_iter()
        .flatten()
        .map(|q| {
            let [p, rows, _] = q.dims();
            q.max_dim(2).reshape([p, rows])
        })
        .collect();
    (!maxes.is_empty()).then(|| Tensor::cat(maxes, 1).detach())
}

/// Each acting role's rewards of a step, `[P, rows]`, from the `[P · E, N]` rewards.
fn role_rewards(roles: &Roles, rewards: &[f32], p: usize, device: &Device) -> Vec<Tensor<2>> {
    roles
        .acting()
        .map(|(_, r)| {
            let rows = r.rows_of(rewards, roles.n_agents);
            let len = rows.len();
            Tensor::from_data(TensorData::new(rows, [p, len / p]), device)
        })
        .collect()
}

/// [`crate::dial`]'s ε-greedy for a population: the `[P · E, N]` joint actions (member p's
/// random draws from its own stream, in its single run's order: role by role, row by row) and
/// Q of the taken actions per acting role, `[P, rows]`.
///
/// # Shapes
/// - `q`: per role, `[P, E·k, actions]` (`None`: a role that does not act)
/// - output: `[P·E·N]` actions; per acting role, `[P, E·k]`
fn epsilon_greedy_members(
    roles: &Roles,
    q: &[Option<Tensor<3>>],
    explore: &mut Explore<'_>,
    device: &Device,
) -> (Vec<usize>, Vec<Tensor<2>>) {
    let n = roles.n_agents;
    let mut actions = Vec::new();
    let mut taken = Vec::new();
    for (r, q) in roles.all.iter().zip(q) {
        let Some(q) = q else { continue };
        let [p, rows, n_actions] = q.dims();
        if actions.is_empty() {
            let episodes = p * rows / r.members.len();
            actions = vec![0usize; episodes * n];
        }
        let values = read_host(q.clone().detach());
        let mut idx = Vec::with_capacity(p * rows);
        for (row, qa) in values.chunks(n_actions).enumerate() {
            let random = match explore.as_mut() {
                Some((eps, rngs)) if *eps > 0.0 => {
                    let rng = &mut rngs[row / rows];
                    rng.bernoulli(*eps).then(|| rng.below(n_actions))
                }
                _ => None,
            };
            let a = random.unwrap_or_else(|| argmax(qa));
            actions[r.slot_of_row(row, n)] = a;
            idx.push(a as i64);
        }
        let idx = Tensor::<3, Int>::from_data(TensorData::new(idx, [p, rows, 1]), device);
        taken.push(q.clone().gather(2, idx).reshape([p, rows]));
    }
    (actions, taken)
}

/// [`crate::dial`]'s TD loss for every member: member p's mean over its steps and rows of
/// (y_t − Q)², y_t = r_t + γ max Q⁻ at t + 1 (r_t at the last step), `[P]`.
///
/// # Shapes
/// - `q_taken`, `target_max`, `rewards`: per step, `[P, rows]`
/// - output: `[P]`
fn td_loss_members(
    q_taken: Vec<Tensor<2>>,
    target_max: &[Tensor<2>],
    rewards: Vec<Tensor<2>>,
    gamma: f64,
) -> Tensor<1> {
    let targets: Vec<Tensor<2>> = rewards
        .into_iter()
        .enumerate()
        .map(|(t, r)| match target_max.get(t + 1) {
            Some(next) => r + next.clone() * gamma,
            None => r,
        })
        .collect();
    let q = Tensor::cat(q_taken, 1);
    let y = Tensor::cat(targets, 1);
    member_means((q - y).powi_scalar(2))
}

/// Each member's mean over its row of `x` (`[P, n]` → `[P]`), each reduced as the single run
/// reduces its whole `[n]` tensor (a `mean` of member p's slice), so that it rounds the same.
///
/// # Shapes
/// - `x`: `[P, n]`; output: `[P]`
pub(crate) fn member_means(x: Tensor<2>) -> Tensor<1> {
    let [p, n] = x.dims();
    let means = (0..p)
        .map(|m| x.clone().slice(m..m + 1).reshape([n, 1]).mean())
        .collect();
    Tensor::cat(means, 0)
}

/// Each member's mean |x| over its unit inputs, `[P]` (zeros without messages).
///
/// # Shapes
/// - `logits`: any number of `[P, rows, bits]`; output: `[P]`
pub(crate) fn amplitude_members(logits: Vec<Tensor<3>>, p: usize, device: &Device) -> Tensor<1> {
    if logits.is_empty() {
        return Tensor::zeros([p], device);
    }
    let flat: Vec<Tensor<2>> = logits
        .into_iter()
        .map(|l| {
            let len = l.shape().num_elements();
            l.detach().reshape([p, len / p])
        })
        .collect();
    member_means(Tensor::cat(flat, 1).abs())
}
