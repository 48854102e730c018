//! The speaker listener scenarios: a speaker that sees the goal landmark's colour talks to K
//! listeners that must reach it; every agent gets −Σₖ ‖listenerₖ − goal‖² (squared distances).
//!
//! - K = 1 is mpe2's `simple_speaker_listener_v4` ([`SpeakerListener::new`]);
//! - K ≥ 1 is the parallel speaker listener ([`SpeakerListener::parallel`]; not in any package:
//!   `docs/mpe.md` in this crate defines it on the unmodified mpe2 core, changing speaker
//!   listener as little as possible — one shared goal, the reward summed over listeners).
//!
//! With one listener the sum is 0.0 + d², bit-identical to mpe2's −d².

use super::{EPISODE_LENGTH, Particle, Scenario, World, squared_distance, write_vel_and_landmarks};
use crate::error::EnvError;
use crate::rng::EnvRng;
use crate::spec::{CommSpec, Delivery, EnvSpec, Link};

/// Landmark colours of speaker listener.
const COLORS: [[f64; 3]; 3] = [[0.65, 0.15, 0.15], [0.15, 0.65, 0.15], [0.15, 0.15, 0.65]];

/// The scenario; agent 0 is `speaker_0` (immovable; action count 1: it only talks), agents
/// 1..=K are `listener_0..listener_{K−1}` (5 moves, silent).
#[derive(Clone, Debug)]
pub struct SpeakerListener {
    spec: EnvSpec,
    goal: usize,
}

impl SpeakerListener {
    /// mpe2's `simple_speaker_listener_v4`, with `bits` message bits from the speaker.
    pub fn new(bits: usize) -> Self {
        Self::build("speaker-listener-v0", 1, bits)
    }

    /// The parallel speaker listener with `num_listeners` listeners (the paper: 2).
    pub fn parallel(num_listeners: usize, bits: usize) -> Result<Self, EnvError> {
        if num_listeners == 0 {
            return Err(EnvError::NoListeners);
        }
        Ok(Self::build(
            "parallel-speaker-listener-v0",
            num_listeners,
            bits,
        ))
    }

    fn build(name: &str, listeners: usize, bits: usize) -> Self {
        let mut agents = vec!["speaker_0".to_string()];
        agents.extend((0..listeners).map(|k| format!("listener_{k}")));
        let spec = EnvSpec {
            name: name.into(),
            obs_sizes: std::iter::once(3)
                .chain(std::iter::repeat_n(8, listeners))
                .collect(),
            action_counts: std::iter::once(1)
                .chain(std::iter::repeat_n(5, listeners))
                .collect(),
            episode_length: EPISODE_LENGTH,
            comm: CommSpec {
                bits: std::iter::once(bits)
                    .chain(std::iter::repeat_n(0, listeners))
                    .collect(),
                links: (1..=listeners)
                    .map(|r| Link {
                        sender: 0,
                        receiver: r,
                    })
                    .collect(),
                delivery: Delivery::NextStep,
                inbox: Default::default(),
            },
            agents,
        };
        Self { spec, goal: 0 }
    }

    /// The number of listeners, K.
    pub fn num_listeners(&self) -> usize {
        self.spec.n_agents() - 1
    }

    /// The (shared) goal landmark.
    pub fn goal(&self) -> usize {
        self.goal
    }
}

impl Default for SpeakerListener {
    /// mpe2's speaker listener with 2 bits (enough for its 3 words).
    fn default() -> Self {
        Self::new(super::bits_for_words(3))
    }
}

impl Scenario for SpeakerListener {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn make_world(&self) -> World {
        let mut agents = vec![Particle::new("speaker_0", false)];
        agents.extend(
            self.spec.agents[1..]
                .iter()
                .map(|n| Particle::new(n.clone(), true)),
        );
        World {
            agents,
            landmarks: vec![[0.0; 2]; 3],
        }
    }

    fn reset_world(&mut self, world: &mut World, rng: &mut EnvRng) {
        self.goal = rng.below(3);
        world.reset_positions(rng);
    }

    fn goals(&self) -> Vec<usize> {
        vec![self.goal]
    }

    fn set_goals(&mut self, goals: &[usize]) {
        self.goal = goals[0];
    }

    fn rewards(&self, world: &World, out: &mut [f64]) {
        let goal = world.landmarks[self.goal];
        let mut total = 0.0;
        for listener in &world.agents[1..] {
            total += squared_distance(listener.pos, goal);
        }
        out.fill(-total);
    }

    fn observe(&self, world: &World, agent: usize, out: &mut [f64]) {
        if agent == 0 {
            out.copy_from_slice(&COLORS[self.goal]);
        } else {
            write_vel_and_landmarks(world, &world.agents[agent], out);
        }
    }
}
