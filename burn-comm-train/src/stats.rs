//! What a trainer measures: one training iteration ([`IterationStats`]), one evaluation
//! ([`EvalResult`]) and a matrix game's learned code ([`Protocol`]).

/// What one training iteration did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IterationStats {
    /// The loss that trains the agents: DIAL's TD loss, COMA-DIAL's actor loss.
    pub loss: f32,
    /// Mean team return of the batch (exploring, training-mode unit).
    pub team_return: f32,
    /// Mean |x| of the units' inputs, the paper's communication amplitude.
    pub comm_amplitude: f32,
    /// COMA-DIAL: the critic's TD loss.
    pub critic_loss: Option<f32>,
    /// COMA-DIAL: the scaled actor learning rate α used this iteration.
    pub actor_lr: Option<f32>,
    /// COMA-DIAL: the critic's TD loss over the first ⌊T/2⌋ steps of the episodes.
    pub critic_loss_early: Option<f32>,
    /// COMA-DIAL: the critic's TD loss over the remaining steps (t ≥ ⌊T/2⌋).
    pub critic_loss_late: Option<f32>,
    /// COMA-DIAL: the mean over the batch's rows of max_u Q(s, (u, u⁻ᵃ)) − min_u Q(s, (u, u⁻ᵃ)),
    /// the spread of the critic's counterfactual values over an agent's actions (mean over the
    /// acting roles): how much the critic tells the actions apart, before the advantage's
    /// normalisation.
    pub q_spread: Option<f32>,
}

/// What an evaluation measured (greedy, units in evaluation mode).
#[derive(Clone, Debug, PartialEq)]
pub struct EvalResult {
    /// Mean over episodes of the team return: the mean over agents of their returns (with a
    /// shared reward, as in all DIAL experiments, the team reward counted once).
    pub team_mean: f32,
    /// Standard deviation over episodes of the team return.
    pub team_std: f32,
    /// Mean over episodes of the sum over agents of their returns.
    pub sum_mean: f32,
    /// Each agent's mean return.
    pub per_agent: Vec<f32>,
    /// Communication amplitude of the units' inputs.
    pub comm_amplitude: f32,
    /// COMA-DIAL: the mean entropy −Σ π ln π (nats) of the actors' policies over the
    /// evaluation's rows and steps (the policy the greedy action is taken from).
    pub policy_entropy: Option<f32>,
    /// COMA-DIAL: per acting role, the fraction of the evaluation's greedy actions that were
    /// each action (empty where not measured).
    pub greedy_actions: Vec<Vec<f32>>,
    /// The team return normalised by the oracle's, where the environment has one
    /// ([`burn_comm_envs::Environment::oracle_return`]): the mean team return over the mean
    /// oracle return of the same episodes, 1 where they are equal and 0 where the oracle's is
    /// 0, as the DIAL code normalises.
    pub normalised_return: Option<f32>,
}

impl EvalResult {
    /// These statistics with the return normalised by the episodes' `oracle` returns (one per
    /// episode; see [`EvalResult::normalised_return`]).
    pub fn with_oracle(self, oracle: &[f32]) -> Self {
        let best = oracle.iter().map(|&o| o as f64).sum::<f64>() / oracle.len() as f64;
        let mean = self.team_mean as f64;
        let normalised = match best {
            b if b == mean => 1.0,
            0.0 => 0.0,
            b => mean / b,
        };
        Self {
            normalised_return: Some(normalised as f32),
            ..self
        }
    }

    /// The statistics of `[E, N]` returns (`n` agents) and the batch's amplitude.
    pub fn from_returns(returns: &[f32], n: usize, comm_amplitude: f32) -> Self {
        let e = returns.len() / n;
        let team: Vec<f64> = returns
            .chunks(n)
            .map(|ep| ep.iter().map(|&r| r as f64).sum::<f64>() / n as f64)
            .collect();
        let mean = team.iter().sum::<f64>() / e as f64;
        let var = team.iter().map(|t| (t - mean).powi(2)).sum::<f64>() / e as f64;
        let per_agent: Vec<f32> = (0..n)
            .map(|a| {
                (returns
                    .iter()
                    .skip(a)
                    .step_by(n)
                    .map(|&r| r as f64)
                    .sum::<f64>()
                    / e as f64) as f32
            })
            .collect();
        Self {
            team_mean: mean as f32,
            team_std: var.sqrt() as f32,
            sum_mean: per_agent.iter().sum(),
            per_agent,
            comm_amplitude,
            policy_entropy: None,
            normalised_return: None,
            greedy_actions: Vec::new(),
        }
    }

    /// This result with the actors' mean policy entropy and greedy-action fractions.
    pub fn with_policy(mut self, entropy: f32, greedy_actions: Vec<Vec<f32>>) -> Self {
        self.policy_entropy = Some(entropy);
        self.greedy_actions = greedy_actions;
        self
    }

    /// The greedy-action fractions as one CSV field: per role the fractions joined by `;`,
    /// roles joined by `|` (empty where not measured).
    pub fn greedy_actions_field(&self) -> String {
        self.greedy_actions
            .iter()
            .map(|h| h.iter().map(f32::to_string).collect::<Vec<_>>().join(";"))
            .collect::<Vec<_>>()
            .join("|")
    }
}

/// Mean over episodes of the mean over agents of the `[E, N]` returns.
pub(crate) fn team_mean(returns: &[f32], n: usize) -> f32 {
    let e = returns.len() / n;
    returns.iter().sum::<f32>() / (e * n) as f32
}

/// A learned matrix-game protocol: `sent[v][code]`, `received[v][code]` counts (bit i of the
/// code = bit i of the message).
#[derive(Clone, Debug, PartialEq)]
pub struct Protocol {
    /// Message bits.
    pub bits: usize,
    /// Per input value, how often each message code was sent.
    pub sent: Vec<Vec<usize>>,
    /// Per input value, how often each code arrived after the channel.
    pub received: Vec<Vec<usize>>,
}

impl Protocol {
    /// `input,stage,message,count,fraction` rows (`protocol.csv`); the message is written bit 0
    /// first.
    pub fn to_csv(&self) -> String {
        let mut out = String::from("input,stage,message,count,fraction\n");
        for (stage, table) in [("sent", &self.sent), ("received", &self.received)] {
            for (v, counts) in table.iter().enumerate() {
                let total: usize = counts.iter().sum();
                for (code, &c) in counts.iter().enumerate() {
                    let bits: String = (0..self.bits)
                        .map(|i| if code >> i & 1 == 1 { '1' } else { '0' })
                        .collect();
                    out.push_str(&format!(
                        "{v},{stage},{bits},{c},{}\n",
                        c as f64 / total.max(1) as f64
                    ));
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_team_return_is_the_mean_over_agents_and_episodes() {
        // Two episodes, three agents with a shared reward: the team reward counted once.
        let r = EvalResult::from_returns(&[3.0, 3.0, 3.0, 1.0, 1.0, 1.0], 3, 0.5);
        assert_eq!(r.team_mean, 2.0);
        assert_eq!(r.team_std, 1.0);
        assert_eq!(r.per_agent, vec![2.0, 2.0, 2.0]);
        assert_eq!(r.sum_mean, 6.0);
        assert_eq!(team_mean(&[3.0, 3.0, 1.0, 1.0], 2), 2.0);
    }

    /// The DIAL code's normalisation: the mean return over the mean oracle return of the same
    /// episodes, 1 where they are equal (a perfect protocol, also where both are 0), 0 where
    /// no episode could be won but some was lost.
    #[test]
    fn the_normalised_return_is_the_mean_over_the_oracles_mean() {
        let of = |returns: &[f32], oracle: &[f32]| {
            let r = EvalResult::from_returns(returns, 1, 0.0).with_oracle(oracle);
            r.normalised_return.unwrap()
        };
        assert_eq!(
            of(&[1.0, 0.0, -1.0, 1.0], &[1.0, 1.0, 0.0, 1.0]),
            0.25 / 0.75
        );
        assert_eq!(of(&[1.0, 0.0, 0.0, 1.0], &[1.0, 0.0, 0.0, 1.0]), 1.0);
        assert_eq!(of(&[0.0, 0.0], &[0.0, 0.0]), 1.0);
        assert_eq!(of(&[-1.0, 0.0], &[0.0, 0.0]), 0.0);
        assert_eq!(
            EvalResult::from_returns(&[1.0], 1, 0.0).normalised_return,
            None
        );
    }

    #[test]
    fn the_protocol_csv_lists_every_code_for_every_input() {
        let p = Protocol {
            bits: 2,
            sent: vec![vec![4, 0, 0, 0], vec![0, 0, 0, 4]],
            received: vec![vec![2, 1, 1, 0], vec![0, 1, 1, 2]],
        };
        let csv = p.to_csv();
        assert_eq!(csv.lines().count(), 1 + 2 * 2 * 4);
        assert!(csv.contains("1,sent,11,4,1\n"));
        assert!(csv.contains("0,received,10,1,0.25\n"));
    }
}
