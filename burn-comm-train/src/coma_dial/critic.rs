//! COMA-DIAL's centralized critic: Q(s, u) per acting role, its inputs, the TD targets and its
//! loss (Eq. action_critic_loss), every member's at once.

use burn::module::Module;
use burn::tensor::{Device, Int, Tensor, TensorData};
use burn_comm::agents::{Mlp, MlpConfig};
use burn_comm::population::PopulationMlp;
use burn_comm_envs::EnvSpec;

use super::ComaDialConfig;
use crate::host::read_host;
use crate::members::{RowMask, masked_member_means};
use crate::play::{Played, RolePlay};
use crate::roles::Role;

/// The critics, one per acting role (shared by its members).
#[derive(Module, Debug)]
pub struct Critics {
    /// Per acting role, in role order: input → one Q-value per action.
    pub nets: Vec<Mlp>,
}

/// The critics of every member, one stacked MLP per acting role.
#[derive(Module, Debug)]
pub struct PopulationCritics {
    /// Per acting role, in role order.
    pub nets: Vec<PopulationMlp>,
}

impl PopulationCritics {
    /// The members' critics stacked (copies).
    pub(crate) fn from_members(members: &[Critics]) -> Self {
        let nets = (0..members[0].nets.len())
            .map(|r| {
                let m: Vec<Mlp> = members.iter().map(|c| c.nets[r].clone()).collect();
                PopulationMlp::from_members(&m)
            })
            .collect();
        Self { nets }
    }

    /// Member `p`'s critics.
    pub(crate) fn member(&self, p: usize) -> Critics {
        Critics {
            nets: self.nets.iter().map(|n| n.member(p)).collect(),
        }
    }
}

/// TD targets per step: y_t = r_t + γ((1 − λ) q_{t+1} + λ y_{t+1}), y_{T−1} = r_{T−1}.
/// `rewards` and `target_q` are `[T][rows]`; `target_q[t]` is Q⁻(s_t, u_t) at the taken action.
pub fn td_targets(
    rewards: &[Vec<f32>],
    target_q: &[Vec<f32>],
    gamma: f64,
    lambda: f64,
) -> Vec<Vec<f32>> {
    td_targets_ending(rewards, target_q, None, gamma, lambda)
}

/// [`td_targets`] where episodes may end early: `last[t][row]` says that step t was the row's
/// episode's last, whose target is r_t (the rows of later steps are masked by the loss).
pub fn td_targets_ending(
    rewards: &[Vec<f32>],
    target_q: &[Vec<f32>],
    last: Option<&[Vec<bool>]>,
    gamma: f64,
    lambda: f64,
) -> Vec<Vec<f32>> {
    let t_len = rewards.len();
    let mut y = vec![Vec::new(); t_len];
    for t in (0..t_len).rev() {
        y[t] = if t + 1 == t_len {
            rewards[t].clone()
        } else {
            let ends = last.map(|l| &l[t]);
            rewards[t]
                .iter()
                .zip(&target_q[t + 1])
                .zip(&y[t + 1])
                .enumerate()
                .map(|(row, ((&r, &q), &g))| match ends.is_some_and(|e| e[row]) {
                    true => r,
                    false => {
                        (r as f64 + gamma * ((1.0 - lambda) * q as f64 + lambda * g as f64)) as f32
                    }
                })
                .collect()
        };
    }
    y
}

/// The critic of acting role `r`: input = the global state (`state_size`: by default every
/// agent's physical observation), a one-hot index among the role's members (when shared) and
/// the other acting agents' actions (one-hot); output = one Q-value per action of `r`.
pub(crate) fn critic_config(
    spec: &EnvSpec,
    state_size: usize,
    r: &Role,
    hp: &ComaDialConfig,
) -> MlpConfig {
    let others: usize = (0..spec.n_agents())
        .filter(|&b| spec.action_counts[b] > 1 && b != r.members[0])
        .map(|b| spec.action_counts[b])
        .sum();
    let index = if r.members.len() > 1 {
        r.members.len()
    } else {
        0
    };
    let time = usize::from(hp.critic_time_feature);
    MlpConfig::new(
        state_size + index + others + time,
        hp.critic_hidden.clone(),
        r.n_actions,
    )
}

/// What the critic of role `r` learns per step and row: with `team_reward`, its episode's team
/// reward (the mean over agents of the `[E, N]` `rewards`), otherwise each row's own reward
/// (`own`, per step in the role's row order).
pub(crate) fn critic_rewards(
    rewards: &[Vec<f32>],
    own: &[Vec<f32>],
    r: &Role,
    n: usize,
    team_reward: bool,
) -> Vec<Vec<f32>> {
    if !team_reward {
        return own.to_vec();
    }
    let k = r.members.len();
    rewards
        .iter()
        .map(|step| {
            step.chunks(n)
                .map(|ep| ep.iter().sum::<f32>() / n as f32)
                .flat_map(|team| std::iter::repeat_n(team, k))
                .collect()
        })
        .collect()
}

/// The critic inputs of acting role `r` for every step of `e` episodes with global states
/// `states` (per step `[E, S]`) and joint actions `joint` (per step `[E, N]`): `[T·E·k, C]`
/// rows (step-major, then episode, then member; returned flat with C) of the global state, the
/// member index and the other acting agents' actions.
pub(crate) fn critic_rows(
    spec: &EnvSpec,
    r: &Role,
    (states, joint): (&[Vec<f32>], &[Vec<usize>]),
    e: usize,
    time_feature: bool,
) -> (Vec<f32>, usize) {
    let n = spec.n_agents();
    let horizon = spec.episode_length as f32;
    let k = r.members.len();
    let one_hot = |i: usize, len: usize| (0..len).map(move |j| if i == j { 1.0 } else { 0.0 });
    let mut rows = Vec::new();
    let mut cols = 0;
    for (t, (state, joint)) in states.iter().zip(joint).enumerate() {
        let size = state.len() / e.max(1);
        for ep in 0..e {
            for (j, &a) in r.members.iter().enumerate() {
                let start = rows.len();
                rows.extend_from_slice(&state[ep * size..(ep + 1) * size]);
                if k > 1 {
                    rows.extend(one_hot(j, k));
                }
                for b in (0..n).filter(|&b| spec.action_counts[b] > 1 && b != a) {
                    rows.extend(one_hot(joint[ep * n + b], spec.action_counts[b]));
                }
                if time_feature {
                    rows.push((horizon - t as f32) / horizon);
                }
                cols = rows.len() - start;
            }
        }
    }
    (rows, cols.max(1))
}

/// A role's host data for every member over a played batch.
pub(crate) struct MemberBatch {
    /// The critic's input rows, `[P, rows, cols]`.
    pub(crate) x: Tensor<3>,
    /// The action each row took, `[P, rows, 1]`.
    pub(crate) taken: Tensor<3, Int>,
    /// Per member, per step, per row: the reward its critic learns from.
    pub(crate) rewards: Vec<Vec<Vec<f32>>>,
    /// Per member, per step, per row: whether the step was its episode's last one before the
    /// others' (None where every episode ran every step).
    pub(crate) last: Option<Vec<Vec<Vec<bool>>>>,
    /// The behaviour weights π/π_b (floored where configured), member-major, `P · rows`.
    pub(crate) ratio: Vec<f32>,
    /// Whether each row's episode was still running, `[P, rows]` (None: all).
    pub(crate) alive: Option<RowMask>,
    /// T · E · (the role's agents).
    pub(crate) rows: usize,
    /// T.
    pub(crate) steps: usize,
}

/// What the critic and actor of one acting role read of a played batch.
pub(crate) struct BatchOf<'a> {
    pub(crate) spec: &'a EnvSpec,
    pub(crate) role: &'a Role,
    pub(crate) played: &'a Played,
    pub(crate) trace: &'a RolePlay,
    pub(crate) n_members: usize,
    pub(crate) n_agents: usize,
}

impl BatchOf<'_> {
    /// Each member's host data for the role's critic and actor: critic inputs, rewards, taken
    /// actions and behaviour weights, member-major.
    pub(crate) fn member_batch(&self, hp: &ComaDialConfig, device: &Device) -> MemberBatch {
        let (played, trace, role) = (self.played, self.trace, self.role);
        let (n_members, n) = (self.n_members, self.n_agents);
        let e = played.returns.len() / n / n_members;
        let k = role.members.len();
        let steps = played.steps;
        let rows = steps * e * k;
        let (mut x, mut rewards, mut taken, mut ratio) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let mut last = played.alive.as_ref().map(|_| Vec::new());
        let mut cols = 1;
        let floor = hp.behaviour_weight_floor as f32;
        let state_span = played.states.first().map_or(0, |s| s.len() / n_members);
        let (joint_span, row_span) = (e * n, e * k);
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
            let states = part(&played.states, p, state_span);
            let (rows_p, c) = critic_rows(
                self.spec,
                role,
                (&states, &joint),
                e,
                hp.critic_time_feature,
            );
            x.extend(rows_p);
            cols = c;
            let team = part(&played.rewards, p, joint_span);
            let own = part(&trace.rewards, p, row_span);
            rewards.push(critic_rewards(&team, &own, role, n, hp.team_reward));
            if let (Some(last), Some(alive)) = (last.as_mut(), played.alive.as_ref()) {
                last.push(last_steps(alive, p * e..(p + 1) * e, k));
            }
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
        MemberBatch {
            x: Tensor::<3>::from_data(TensorData::new(x, [n_members, rows, cols]), device),
            taken: Tensor::<3, Int>::from_data(
                TensorData::new(taken, [n_members, rows, 1]),
                device,
            ),
            rewards,
            last,
            ratio,
            alive: played.alive_rows(role, n_members, device),
            rows,
            steps,
        }
    }
}

/// Per step, per row of the episodes `episodes` (each with `k` rows): whether the step was the
/// episode's last while later steps were played.
fn last_steps(alive: &[Vec<bool>], episodes: std::ops::Range<usize>, k: usize) -> Vec<Vec<bool>> {
    (0..alive.len())
        .map(|t| {
            episodes
                .clone()
                .flat_map(|ep| {
                    let ends = alive[t][ep] && alive.get(t + 1).is_some_and(|next| !next[ep]);
                    std::iter::repeat_n(ends, k)
                })
                .collect()
        })
        .collect()
}

/// What the critic of one role gives: Q(s, ·) of every row, its TD loss, and the loss over
/// the first and the second half of the steps.
pub(crate) struct CriticLosses {
    /// `[P, rows, A]`.
    pub(crate) q: Tensor<3>,
    /// `[P]`.
    pub(crate) loss: Tensor<1>,
    /// `[P]` each (episodes of more than one step).
    pub(crate) halves: Option<(Tensor<1>, Tensor<1>)>,
}

/// Each member's Q(s, ·), its critic's TD loss mean (y − Q(s, u))² with y from its target
/// critic over the rows of running episodes, and the loss over the first and second half of
/// the steps.
pub(crate) fn critic_losses(
    (critic, target): (&PopulationMlp, &PopulationMlp),
    batch: &MemberBatch,
    hp: &ComaDialConfig,
    device: &Device,
) -> CriticLosses {
    let (rows, steps) = (batch.rows, batch.steps);
    let n_members = batch.rewards.len();
    let taken = &batch.taken;
    let q = critic.forward(batch.x.clone());
    let q_target = read_host(target.forward(batch.x.clone()).gather(2, taken.clone()));
    let mut y = Vec::with_capacity(n_members * rows);
    for (p, rewards) in batch.rewards.iter().enumerate() {
        let target_q: Vec<Vec<f32>> = q_target[p * rows..(p + 1) * rows]
            .chunks(rewards[0].len())
            .map(<[f32]>::to_vec)
            .collect();
        let last = batch.last.as_ref().map(|l| l[p].as_slice());
        let y_p = td_targets_ending(rewards, &target_q, last, hp.gamma, hp.td_lambda);
        y.extend(y_p.into_iter().flatten());
    }
    let y = Tensor::<3>::from_data(TensorData::new(y, [n_members, rows, 1]), device);
    let squared = (q.clone().gather(2, taken.clone()) - y)
        .powi_scalar(2)
        .reshape([n_members, rows]);
    let halves = (steps >= 2).then(|| {
        let split = steps / 2 * (rows / steps);
        let d = squared.clone().detach();
        let alive = |range: std::ops::Range<usize>| batch.alive.as_ref().map(|a| a.columns(range));
        let (early, late) = (alive(0..split), alive(split..rows));
        (
            masked_member_means(d.clone().slice([0..n_members, 0..split]), early.as_ref()),
            masked_member_means(d.slice([0..n_members, split..rows]), late.as_ref()),
        )
    });
    CriticLosses {
        q,
        loss: masked_member_means(squared, batch.alive.as_ref()),
        halves,
    }
}
