//! Golden traces (schema version 1, specified in `docs/trace-schema.md` in this crate): replay a
//! recorded episode from its initial state and actions, and compare two traces.

use serde_json::{Map, Value, json};
use thiserror::Error;

use crate::EnvSpec;
use crate::env::Environment;
use crate::mpe::{MpeEnv, Scenario, SimpleReference, SpeakerListener};
use crate::rng::EnvRng;

/// Why a trace could not be replayed; the message names the problem.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum TraceError {
    /// A scenario this crate does not have.
    #[error(
        "unknown scenario `{0}` (expected simple_speaker_listener_v4, simple_reference_v3 or parallel_speaker_listener)"
    )]
    UnknownScenario(String),
    /// A field missing or of the wrong type.
    #[error("malformed trace: {0}")]
    Malformed(String),
    /// A step with the wrong number of actions.
    #[error("step {step}: expected {expected} actions, got {got}")]
    ActionCount {
        /// The step's `t`.
        step: u64,
        /// Agents in the scenario.
        expected: usize,
        /// Actions in the trace.
        got: usize,
    },
}

fn field<'a>(v: &'a Value, key: &str, ctx: &str) -> Result<&'a Value, TraceError> {
    v.get(key)
        .ok_or_else(|| TraceError::Malformed(format!("{ctx}: missing `{key}`")))
}

fn vec2(v: &Value, ctx: &str) -> Result<[f64; 2], TraceError> {
    match v
        .as_array()
        .map(|a| a.iter().map(Value::as_f64).collect::<Option<Vec<_>>>())
    {
        Some(Some(x)) if x.len() == 2 => Ok([x[0], x[1]]),
        _ => Err(TraceError::Malformed(format!(
            "{ctx}: expected two numbers"
        ))),
    }
}

fn index(v: &Value, ctx: &str) -> Result<usize, TraceError> {
    v.as_u64()
        .map(|i| i as usize)
        .ok_or_else(|| TraceError::Malformed(format!("{ctx}: expected a non-negative integer")))
}

/// Replays `trace` and returns a trace in the same schema with `initial_state`, `initial_obs`
/// and per step `actions`, `obs` (physical part), `rewards`, `terminations`, `truncations` and
/// `state` filled in by this crate's environments.
pub fn replay(trace: &Value) -> Result<Value, TraceError> {
    let scenario = field(trace, "scenario", "trace")?
        .as_str()
        .ok_or_else(|| TraceError::Malformed("`scenario` is not a string".into()))?;
    match scenario {
        "simple_speaker_listener_v4" => replay_with(MpeEnv::new(SpeakerListener::default()), trace),
        "simple_reference_v3" => replay_with(MpeEnv::new(SimpleReference::default()), trace),
        "parallel_speaker_listener" => {
            let agents = field(
                field(trace, "initial_state", "trace")?,
                "agents",
                "initial_state",
            )?
            .as_array()
            .map_or(0, Vec::len);
            let listeners = agents.saturating_sub(1);
            let scen = SpeakerListener::parallel(listeners, 2)
                .map_err(|e| TraceError::Malformed(e.to_string()))?;
            replay_with(MpeEnv::new(scen), trace)
        }
        other => Err(TraceError::UnknownScenario(other.to_string())),
    }
}

fn replay_with<S: Scenario>(mut env: MpeEnv<S>, trace: &Value) -> Result<Value, TraceError> {
    let spec = env.spec().clone();
    let n = spec.n_agents();
    let init = field(trace, "initial_state", "trace")?;
    let goals = set_initial_state(&mut env, init)?;
    let goal_map: Map<String, Value> = goal_holders(&spec.agents, goals.len())
        .into_iter()
        .zip(&goals)
        .map(|(name, &g)| (name, json!({"goal_b_landmark_index": g})))
        .collect();
    let mut initial_state = state_of(&env);
    initial_state["goals"] = Value::Object(goal_map);
    let initial_obs = observe_all(&env);

    let steps_in = field(trace, "steps", "trace")?
        .as_array()
        .ok_or_else(|| TraceError::Malformed("`steps` is not a list".into()))?;
    let mut rng = EnvRng::new(0);
    let mut rewards = vec![0.0; n];
    let mut steps = Vec::with_capacity(steps_in.len());
    for (k, step) in steps_in.iter().enumerate() {
        let t = step
            .get("t")
            .and_then(Value::as_u64)
            .unwrap_or(k as u64 + 1);
        let (actions, moves) = step_actions(&spec, step, t)?;
        env.step(&moves, &mut rng, &mut rewards);
        let truncated = env.truncated();
        let per_agent = |f: &dyn Fn(usize) -> Value| -> Value {
            Value::Object(
                spec.agents
                    .iter()
                    .enumerate()
                    .map(|(a, n)| (n.clone(), f(a)))
                    .collect(),
            )
        };
        steps.push(json!({
            "t": t,
            "actions": Value::Object(actions.clone()),
            "obs": observe_all(&env),
            "rewards": per_agent(&|a| json!(rewards[a])),
            "terminations": per_agent(&|_| json!(false)),
            "truncations": per_agent(&|_| json!(truncated)),
            "state": state_of(&env),
        }));
    }
    let mut out = json!({
        "schema_version": 1,
        "scenario": trace["scenario"],
        "agent_order": spec.agents,
        "initial_state": initial_state,
        "initial_obs": initial_obs,
        "steps": steps,
        "generator": {"burn-comm-envs": env!("CARGO_PKG_VERSION")},
    });
    for key in ["seed", "upstream", "action_seed"] {
        if let Some(v) = trace.get(key) {
            out[key] = v.clone();
        }
    }
    Ok(out)
}

/// Sets the agents' positions and velocities, the landmarks and the goals from the trace's
/// `initial_state`; returns the goals.
fn set_initial_state<S: Scenario>(
    env: &mut MpeEnv<S>,
    init: &Value,
) -> Result<Vec<usize>, TraceError> {
    let spec = env.spec().clone();
    let n = spec.n_agents();
    let agents = field(init, "agents", "initial_state")?
        .as_array()
        .ok_or_else(|| TraceError::Malformed("initial_state.agents is not a list".into()))?;
    if agents.len() != n {
        return Err(TraceError::Malformed(format!(
            "initial_state has {} agents, the scenario {n}",
            agents.len()
        )));
    }
    let mut states = Vec::with_capacity(n);
    for (i, a) in agents.iter().enumerate() {
        let ctx = format!("initial_state.agents[{i}]");
        states.push((
            vec2(field(a, "pos", &ctx)?, &ctx)?,
            vec2(field(a, "vel", &ctx)?, &ctx)?,
        ));
    }
    let landmarks = field(init, "landmarks", "initial_state")?
        .as_array()
        .ok_or_else(|| TraceError::Malformed("initial_state.landmarks is not a list".into()))?
        .iter()
        .enumerate()
        .map(|(i, l)| {
            let ctx = format!("initial_state.landmarks[{i}]");
            vec2(field(l, "pos", &ctx)?, &ctx)
        })
        .collect::<Result<Vec<_>, _>>()?;
    if landmarks.len() != 3 {
        return Err(TraceError::Malformed(format!(
            "expected 3 landmarks, got {}",
            landmarks.len()
        )));
    }
    let goals = read_goals(init, &spec.agents, env.scenario().goals().len())?;
    env.set_state(&states, &landmarks, &goals);
    Ok(goals)
}

/// Step `t`'s actions as the trace gives them, and the agents' moves (0..5; 0 for an agent
/// that does not move).
fn step_actions<'a>(
    spec: &EnvSpec,
    step: &'a Value,
    t: u64,
) -> Result<(&'a Map<String, Value>, Vec<usize>), TraceError> {
    let n = spec.n_agents();
    let actions = field(step, "actions", &format!("step {t}"))?
        .as_object()
        .ok_or_else(|| TraceError::Malformed(format!("step {t}: `actions` is not an object")))?;
    if actions.len() != n {
        return Err(TraceError::ActionCount {
            step: t,
            expected: n,
            got: actions.len(),
        });
    }
    let mut moves = vec![0usize; n];
    for (a, name) in spec.agents.iter().enumerate() {
        let act = actions
            .get(name)
            .ok_or_else(|| TraceError::Malformed(format!("step {t}: no action for `{name}`")))?;
        if spec.action_counts[a] > 1 {
            let ctx = format!("step {t}, {name}");
            let m = match act.get("move") {
                Some(Value::Null) | None => index(field(act, "discrete", &ctx)?, &ctx)? % 5,
                Some(m) => index(m, &ctx)?,
            };
            if m >= 5 {
                return Err(TraceError::Malformed(format!(
                    "{ctx}: move {m} is not in 0..5"
                )));
            }
            moves[a] = m;
        }
    }
    Ok((actions, moves))
}

/// Every agent's observation, by name.
fn observe_all<S: Scenario>(env: &MpeEnv<S>) -> Value {
    let spec = env.spec();
    let mut obs = Map::new();
    for (a, name) in spec.agents.iter().enumerate() {
        let mut o = vec![0.0; spec.obs_sizes[a]];
        env.observe(a, &mut o);
        obs.insert(name.clone(), json!(o));
    }
    Value::Object(obs)
}

/// The world's state in the trace's schema.
fn state_of<S: Scenario>(env: &MpeEnv<S>) -> Value {
    let w = env.world();
    json!({
        "agents": w.agents.iter().map(|p| json!({"name": p.name, "pos": p.pos, "vel": p.vel})).collect::<Vec<_>>(),
        "landmarks": w.landmarks.iter().enumerate()
            .map(|(i, p)| json!({"name": format!("landmark {i}"), "pos": p, "vel": [0.0, 0.0]}))
            .collect::<Vec<_>>(),
    })
}

/// The agents that hold a goal, in order: the speaker, or both simple-reference agents.
fn goal_holders(agents: &[String], n_goals: usize) -> Vec<String> {
    agents.iter().take(n_goals).cloned().collect()
}

fn read_goals(init: &Value, agents: &[String], n_goals: usize) -> Result<Vec<usize>, TraceError> {
    let holders = goal_holders(agents, n_goals);
    if let Some(goals) = init.get("goals") {
        return holders
            .iter()
            .map(|name| {
                let ctx = format!("initial_state.goals.{name}");
                index(
                    field(
                        field(goals, name, "initial_state.goals")?,
                        "goal_b_landmark_index",
                        &ctx,
                    )?,
                    &ctx,
                )
            })
            .collect();
    }
    // Without `goals`: target_landmark[j] is goals[i] for the agent i whose goal_a is j.
    let targets = field(init, "target_landmark", "initial_state (no `goals`)")?;
    let target = |name: &str| index(field(targets, name, "target_landmark")?, "target_landmark");
    if n_goals == 2 {
        Ok(vec![target(&agents[1])?, target(&agents[0])?])
    } else {
        Ok(vec![target(&agents[1])?])
    }
}

/// The largest absolute difference between the `reference` trace and the `replayed` one over
/// positions, velocities (agents), landmark positions, physical observations (the replayed
/// length: a prefix of the reference's) and rewards, initial state included.
pub fn max_deviation(reference: &Value, replayed: &Value) -> Result<f64, TraceError> {
    let mut d = Deviation(0.0);
    d.states(
        field(reference, "initial_state", "reference")?,
        field(replayed, "initial_state", "replayed")?,
        "initial_state",
    )?;
    if let Some(io) = reference.get("initial_obs") {
        d.per_agent(
            io,
            field(replayed, "initial_obs", "replayed")?,
            "initial_obs",
        )?;
    }
    let (rs, ss) = (
        field(reference, "steps", "reference")?,
        field(replayed, "steps", "replayed")?,
    );
    let (rs, ss) = (
        rs.as_array().cloned().unwrap_or_default(),
        ss.as_array().cloned().unwrap_or_default(),
    );
    if rs.len() != ss.len() {
        return Err(TraceError::Malformed(format!(
            "step counts differ: {} and {}",
            rs.len(),
            ss.len()
        )));
    }
    for (k, (r, s)) in rs.iter().zip(&ss).enumerate() {
        let ctx = format!("steps[{k}]");
        d.states(field(r, "state", &ctx)?, field(s, "state", &ctx)?, &ctx)?;
        for part in ["obs", "rewards"] {
            d.per_agent(
                field(r, part, &ctx)?,
                field(s, part, &ctx)?,
                &format!("{ctx}.{part}"),
            )?;
        }
        if r.get("truncations") != s.get("truncations") {
            return Err(TraceError::Malformed(format!("{ctx}: truncations differ")));
        }
    }
    Ok(d.0)
}

/// The largest absolute difference seen so far.
struct Deviation(f64);

impl Deviation {
    /// Numbers (or lists of them) against each other; the replayed list may be a prefix.
    fn cmp(&mut self, a: &Value, b: &Value, ctx: &str) -> Result<(), TraceError> {
        let (a, b) = (nums(a, ctx)?, nums(b, ctx)?);
        if b.len() > a.len() {
            return Err(TraceError::Malformed(format!(
                "{ctx}: lengths {} and {}",
                a.len(),
                b.len()
            )));
        }
        for (x, y) in a.iter().zip(&b) {
            self.0 = self.0.max((x - y).abs());
        }
        Ok(())
    }

    /// Two states: every agent's position and velocity, every landmark's position.
    fn states(&mut self, r: &Value, s: &Value, ctx: &str) -> Result<(), TraceError> {
        for kind in ["agents", "landmarks"] {
            let (ra, sa) = (field(r, kind, ctx)?, field(s, kind, ctx)?);
            let (ra, sa) = (
                ra.as_array().cloned().unwrap_or_default(),
                sa.as_array().cloned().unwrap_or_default(),
            );
            if ra.len() != sa.len() {
                return Err(TraceError::Malformed(format!(
                    "{ctx}.{kind}: counts differ"
                )));
            }
            for (i, (x, y)) in ra.iter().zip(&sa).enumerate() {
                let at = format!("{ctx}.{kind}[{i}]");
                self.cmp(
                    field(x, "pos", ctx)?,
                    field(y, "pos", ctx)?,
                    &format!("{at}.pos"),
                )?;
                if kind == "agents" {
                    self.cmp(
                        field(x, "vel", ctx)?,
                        field(y, "vel", ctx)?,
                        &format!("{at}.vel"),
                    )?;
                }
            }
        }
        Ok(())
    }

    /// Per-agent values (observations, rewards) by the replayed trace's names.
    fn per_agent(&mut self, r: &Value, s: &Value, ctx: &str) -> Result<(), TraceError> {
        let so = s
            .as_object()
            .ok_or_else(|| TraceError::Malformed(format!("{ctx}: not an object")))?;
        for (name, v) in so {
            self.cmp(field(r, name, ctx)?, v, &format!("{ctx}.{name}"))?;
        }
        Ok(())
    }
}

fn nums(v: &Value, ctx: &str) -> Result<Vec<f64>, TraceError> {
    match v {
        Value::Number(n) => Ok(vec![n.as_f64().unwrap_or(f64::NAN)]),
        Value::Array(a) => a
            .iter()
            .map(|x| {
                x.as_f64()
                    .ok_or_else(|| TraceError::Malformed(format!("{ctx}: not a number")))
            })
            .collect(),
        _ => Err(TraceError::Malformed(format!(
            "{ctx}: not a number or list"
        ))),
    }
}
