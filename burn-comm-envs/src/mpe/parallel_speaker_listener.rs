//! The parallel speaker listener (our definition, `shared/notes/mpe-spec.md` §4): one speaker,
//! K listeners, one shared goal; every agent gets −Σₖ ‖listenerₖ − goal‖².

use super::speaker_listener::COLORS;
use super::{EPISODE_LENGTH, Particle, Scenario, World, squared_distance, write_vel_and_landmarks};
use crate::error::EnvError;
use crate::rng::EnvRng;
use crate::spec::{CommSpec, Delivery, EnvSpec, Link};

/// The scenario; agent 0 is `speaker_0`, agents 1..=K are `listener_0..listener_{K−1}`.
#[derive(Clone, Debug)]
pub struct ParallelSpeakerListener {
    spec: EnvSpec,
    goal: usize,
}

impl ParallelSpeakerListener {
    /// With `num_listeners` listeners (the paper: 2) and `bits` message bits.
    pub fn new(num_listeners: usize, bits: usize) -> Result<Self, EnvError> {
        if num_listeners == 0 {
            return Err(EnvError::NoListeners);
        }
        let mut agents = vec!["speaker_0".to_string()];
        agents.extend((0..num_listeners).map(|k| format!("listener_{k}")));
        let n = agents.len();
        let spec = EnvSpec {
            name: "parallel-speaker-listener-v0".into(),
            agents,
            obs_sizes: std::iter::once(3)
                .chain(std::iter::repeat_n(8, num_listeners))
                .collect(),
            action_counts: std::iter::once(1)
                .chain(std::iter::repeat_n(5, num_listeners))
                .collect(),
            episode_length: EPISODE_LENGTH,
            comm: CommSpec {
                bits: std::iter::once(bits)
                    .chain(std::iter::repeat_n(0, num_listeners))
                    .collect(),
                links: (1..n)
                    .map(|r| Link {
                        sender: 0,
                        receiver: r,
                    })
                    .collect(),
                delivery: Delivery::NextStep,
            },
        };
        Ok(Self { spec, goal: 0 })
    }

    /// The shared goal landmark.
    pub fn goal(&self) -> usize {
        self.goal
    }
}

impl Default for ParallelSpeakerListener {
    fn default() -> Self {
        Self::new(2, super::bits_for_words(3)).expect("two listeners")
    }
}

impl Scenario for ParallelSpeakerListener {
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
