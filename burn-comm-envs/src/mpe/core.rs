//! The particle world of mpe2's `core.py`, as used by these scenarios: no collisions, no noise,
//! no speed limit, unit mass.

use crate::rng::EnvRng;

/// Integration step (`World.dt`).
pub const DT: f64 = 0.1;
/// Velocity damping per step (`World.damping`).
pub const DAMPING: f64 = 0.25;
/// Force per unit direction (`sensitivity`, used since `agent.accel` is None).
pub const SENSITIVITY: f64 = 5.0;
/// Entity mass (`initial_mass`).
pub const MASS: f64 = 1.0;

/// An agent's physical state.
#[derive(Clone, Debug, PartialEq)]
pub struct Particle {
    /// Name in mpe2 (`"speaker_0"`, `"agent_1"`, …).
    pub name: String,
    /// Position.
    pub pos: [f64; 2],
    /// Velocity.
    pub vel: [f64; 2],
    /// Whether actions move it (speakers are immovable).
    pub movable: bool,
}

impl Particle {
    /// A particle at rest at the origin.
    pub fn new(name: impl Into<String>, movable: bool) -> Self {
        Self {
            name: name.into(),
            pos: [0.0; 2],
            vel: [0.0; 2],
            movable,
        }
    }
}

/// Agents and (immovable) landmarks.
#[derive(Clone, Debug, PartialEq)]
pub struct World {
    /// Agents in `agent_order`.
    pub agents: Vec<Particle>,
    /// Landmark positions, L0..L2.
    pub landmarks: Vec<[f64; 2]>,
}

/// The force of discrete move `m`: 0 no-op, 1 left, 2 right, 3 down, 4 up, times the
/// sensitivity (mpe2 sets ±1.0 on an axis, then multiplies the vector by 5.0).
pub fn move_force(m: usize) -> [f64; 2] {
    let e = match m {
        1 => [-1.0, 0.0],
        2 => [1.0, 0.0],
        3 => [0.0, -1.0],
        4 => [0.0, 1.0],
        _ => [0.0, 0.0],
    };
    [e[0] * SENSITIVITY, e[1] * SENSITIVITY]
}

impl World {
    /// Draws agent positions, then landmark positions, uniform in [−1, 1)², velocities zero
    /// (the order of mpe2's `reset_world`, after its goal draws).
    pub fn reset_positions(&mut self, rng: &mut EnvRng) {
        for a in &mut self.agents {
            a.pos = [rng.uniform_range(-1.0, 1.0), rng.uniform_range(-1.0, 1.0)];
            a.vel = [0.0; 2];
        }
        for lm in &mut self.landmarks {
            *lm = [rng.uniform_range(-1.0, 1.0), rng.uniform_range(-1.0, 1.0)];
        }
    }

    /// One `world.step()` with one discrete move per agent (ignored for immovable agents), in
    /// mpe2's order per movable entity: `pos += vel·dt`, then `vel = vel·(1 − damping)`, then
    /// `vel += (force/mass)·dt`. Landmarks never move.
    pub fn step(&mut self, moves: &[usize]) {
        let keep = 1.0 - DAMPING;
        for (agent, &m) in self.agents.iter_mut().zip(moves) {
            if !agent.movable {
                continue;
            }
            let force = move_force(m);
            for ((pos, vel), f) in agent.pos.iter_mut().zip(&mut agent.vel).zip(force) {
                *pos += *vel * DT;
                *vel *= keep;
                *vel += (f / MASS) * DT;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_action_moves_the_position_only_from_the_next_step() {
        let mut w = World {
            agents: vec![Particle::new("a", true)],
            landmarks: vec![],
        };
        w.step(&[2]);
        assert_eq!((w.agents[0].pos, w.agents[0].vel), ([0.0, 0.0], [0.5, 0.0]));
        w.step(&[2]);
        assert_eq!(w.agents[0].pos, [0.05, 0.0]);
        assert_eq!(w.agents[0].vel, [0.875, 0.0]);
    }

    #[test]
    fn velocity_is_bounded_by_the_fixed_point_two() {
        let mut w = World {
            agents: vec![Particle::new("a", true)],
            landmarks: vec![],
        };
        for _ in 0..200 {
            w.step(&[4]);
        }
        assert!((w.agents[0].vel[1] - 2.0).abs() < 1e-12);
    }
}
