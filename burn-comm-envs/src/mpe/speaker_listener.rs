//! `simple_speaker_listener_v4`: a speaker that sees the goal landmark's colour talks to a
//! listener that must reach it; both get −‖listener − goal‖² (squared distance).

use super::{EPISODE_LENGTH, Particle, Scenario, World, squared_distance, write_vel_and_landmarks};
use crate::rng::EnvRng;
use crate::spec::{CommSpec, Delivery, EnvSpec, Link};

/// Landmark colours of speaker listener (also the parallel variant).
pub(crate) const COLORS: [[f64; 3]; 3] =
    [[0.65, 0.15, 0.15], [0.15, 0.65, 0.15], [0.15, 0.15, 0.65]];

/// The scenario; agent 0 is `speaker_0` (immovable; action count 1, it only talks), agent 1 is
/// `listener_0` (5 moves, silent).
#[derive(Clone, Debug)]
pub struct SpeakerListener {
    spec: EnvSpec,
    goal: usize,
}

impl SpeakerListener {
    /// With `bits` message bits from the speaker (mpe2's 3 words need 2).
    pub fn new(bits: usize) -> Self {
        let spec = EnvSpec {
            name: "speaker-listener-v0".into(),
            agents: vec!["speaker_0".into(), "listener_0".into()],
            obs_sizes: vec![3, 8],
            action_counts: vec![1, 5],
            episode_length: EPISODE_LENGTH,
            comm: CommSpec {
                bits: vec![bits, 0],
                links: vec![Link {
                    sender: 0,
                    receiver: 1,
                }],
                delivery: Delivery::NextStep,
            },
        };
        Self { spec, goal: 0 }
    }

    /// The goal landmark.
    pub fn goal(&self) -> usize {
        self.goal
    }
}

impl Default for SpeakerListener {
    fn default() -> Self {
        Self::new(super::bits_for_words(3))
    }
}

impl Scenario for SpeakerListener {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn make_world(&self) -> World {
        World {
            agents: vec![
                Particle::new("speaker_0", false),
                Particle::new("listener_0", true),
            ],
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
        let r = -squared_distance(world.agents[1].pos, world.landmarks[self.goal]);
        out.fill(r);
    }

    fn observe(&self, world: &World, agent: usize, out: &mut [f64]) {
        if agent == 0 {
            out.copy_from_slice(&COLORS[self.goal]);
        } else {
            write_vel_and_landmarks(world, &world.agents[1], out);
        }
    }
}
