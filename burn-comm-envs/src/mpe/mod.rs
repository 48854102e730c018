//! The multi-agent particle environments (MPE) of the paper, bit-exact to `mpe2` 1.1.1:
//! `simple_speaker_listener_v4`, `simple_reference_v3` (local_ratio 0.5), and the parallel
//! speaker listener (one speaker, K listeners; not in any package — defined in
//! `docs/mpe.md` in this crate, on the unmodified mpe2 core), the last two in
//! [`SpeakerListener`].
//!
//! Each scenario is a world builder + reset + reward + observation ([`Scenario`]) over the shared
//! particle world ([`World`]); [`MpeEnv`] runs one episode of 25 steps (truncation only).
//! Observations are the physical part only (velocity, landmark offsets, goal colour): messages
//! are the trainer's, delivered at the next step as in mpe2.
//!
//! The physics, rewards and observations, written down in `docs/mpe.md` in this crate, are
//! mpe2's to the bit (the golden traces replay with deviation 0). Resets draw in mpe2's order
//! (goals, agents, landmarks; uniform in [−1, 1)) but from this crate's [`EnvRng`], not numpy's
//! PCG64: a seed does not give mpe2's episode for that seed. To reproduce an mpe2 episode, set
//! its state with [`MpeEnv::set_state`].

mod core;
mod simple_reference;
mod speaker_listener;

pub use self::core::{DAMPING, DT, MASS, Particle, SENSITIVITY, World, move_force};
pub use simple_reference::SimpleReference;
pub use speaker_listener::SpeakerListener;

use crate::env::Environment;
use crate::rng::EnvRng;
use crate::spec::EnvSpec;

/// Steps per episode (mpe2's `max_cycles`).
pub const EPISODE_LENGTH: usize = 25;

/// One MPE scenario: builds its world, resets it, rewards and observes it.
pub trait Scenario: Clone + Send {
    /// The static description (agents, observation sizes, actions, communication).
    fn spec(&self) -> &EnvSpec;
    /// The world with its agents and landmarks (positions are set by `reset_world`).
    fn make_world(&self) -> World;
    /// Draws the goal(s), then agent positions, then landmark positions, in mpe2's order.
    fn reset_world(&mut self, world: &mut World, rng: &mut EnvRng);
    /// The landmark index of each agent's `goal_b`, for agents that have one (agent order).
    fn goals(&self) -> Vec<usize>;
    /// Sets the goals, in the order of [`Scenario::goals`].
    fn set_goals(&mut self, goals: &[usize]);
    /// Each agent's reward on the current (post-integration) state.
    fn rewards(&self, world: &World, out: &mut [f64]);
    /// Agent `agent`'s physical observation.
    fn observe(&self, world: &World, agent: usize, out: &mut [f64]);
}

/// An MPE scenario as an [`Environment`].
#[derive(Clone, Debug)]
pub struct MpeEnv<S: Scenario> {
    scenario: S,
    world: World,
    t: usize,
}

impl<S: Scenario> MpeEnv<S> {
    /// The scenario's environment (call `reset` before stepping).
    pub fn new(scenario: S) -> Self {
        let world = scenario.make_world();
        Self {
            scenario,
            world,
            t: 0,
        }
    }

    /// The particle world.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The scenario.
    pub fn scenario(&self) -> &S {
        &self.scenario
    }

    /// Sets the exact state (positions, velocities, goals), as after a reset.
    ///
    /// # Panics
    /// If the counts do not match the scenario.
    pub fn set_state(
        &mut self,
        agents: &[([f64; 2], [f64; 2])],
        landmarks: &[[f64; 2]],
        goals: &[usize],
    ) {
        assert_eq!(agents.len(), self.world.agents.len(), "agent count");
        assert_eq!(
            landmarks.len(),
            self.world.landmarks.len(),
            "landmark count"
        );
        for (p, &(pos, vel)) in self.world.agents.iter_mut().zip(agents) {
            p.pos = pos;
            p.vel = vel;
        }
        self.world.landmarks.copy_from_slice(landmarks);
        self.scenario.set_goals(goals);
        self.t = 0;
    }
}

impl<S: Scenario> Environment for MpeEnv<S> {
    fn spec(&self) -> &EnvSpec {
        self.scenario.spec()
    }

    fn reset(&mut self, rng: &mut EnvRng) {
        self.world = self.scenario.make_world();
        self.scenario.reset_world(&mut self.world, rng);
        self.t = 0;
    }

    fn step(&mut self, actions: &[usize], _rng: &mut EnvRng, rewards: &mut [f64]) {
        let counts = &self.scenario.spec().action_counts;
        for (a, (&act, &n)) in actions.iter().zip(counts).enumerate() {
            assert!(act < n, "agent {a}: action {act} out of range 0..{n}");
        }
        self.world.step(actions);
        self.scenario.rewards(&self.world, rewards);
        self.t += 1;
    }

    fn observe(&self, agent: usize, out: &mut [f64]) {
        self.scenario.observe(&self.world, agent, out);
    }

    fn t(&self) -> usize {
        self.t
    }
}

/// ⌈log₂ n⌉ bits, at least 1: the message size that can name one of n words.
pub(crate) fn bits_for_words(n: usize) -> usize {
    crate::matrix::bits_for(n)
}

/// Writes `[self_vel(2), L0 − pos, L1 − pos, L2 − pos]` (8 values) for particle `p`.
pub(crate) fn write_vel_and_landmarks(world: &World, p: &Particle, out: &mut [f64]) {
    out[0] = p.vel[0];
    out[1] = p.vel[1];
    for (i, lm) in world.landmarks.iter().enumerate() {
        out[2 + 2 * i] = lm[0] - p.pos[0];
        out[3 + 2 * i] = lm[1] - p.pos[1];
    }
}

/// ‖a − b‖² as numpy's `np.sum(np.square(a - b))` computes it for two elements.
pub(crate) fn squared_distance(a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (a[0] - b[0], a[1] - b[1]);
    dx * dx + dy * dy
}
