//! P GRU layers evaluated as batched matmuls: the recurrent A-Net's layers for a population.

use burn::module::Module;
use burn::nn::GateController;
use burn::nn::Linear;
use burn::nn::activation::Activation;
use burn::nn::gru::Gru;
use burn::tensor::Tensor;

use super::PopulationLinear;

/// One gate of a [`PopulationGru`]: the members' input and hidden transforms.
#[derive(Module, Debug)]
pub struct PopulationGate {
    /// W_x, b_x of every member: `[P, d_input, d_hidden]`.
    pub input_transform: PopulationLinear,
    /// W_h, b_h of every member: `[P, d_hidden, d_hidden]`.
    pub hidden_transform: PopulationLinear,
}

impl PopulationGate {
    fn from_members(members: &[&GateController]) -> Self {
        let stack = |pick: fn(&GateController) -> &Linear| {
            let layers: Vec<Linear> = members.iter().map(|g| pick(g).clone()).collect();
            PopulationLinear::from_members(&layers)
        };
        Self {
            input_transform: stack(|g| &g.input_transform),
            hidden_transform: stack(|g| &g.hidden_transform),
        }
    }

    fn member(&self, p: usize) -> GateController {
        GateController {
            input_transform: self.input_transform.member(p),
            hidden_transform: self.hidden_transform.member(p),
        }
    }

    /// Burn's `gate_product`: (x W_x + b_x) + r ⊙ (h W_h + b_h), r = 1 where `reset` is None.
    fn product(&self, x: &Tensor<3>, h: &Tensor<3>, reset: Option<&Tensor<3>>) -> Tensor<3> {
        let input_part = self.input_transform.forward(x.clone());
        let hidden_part = self.hidden_transform.forward(h.clone());
        match reset {
            Some(r) => input_part + r.clone().mul(hidden_part),
            None => input_part + hidden_part,
        }
    }
}

/// Burn's [`Gru`] for every member p of a population, one step at a time:
///
/// z = σ(x W_z + b_z + h W_hz + b_hz), r = σ(x W_r + b_r + h W_hr + b_hr),
/// n = tanh(x W_n + b_n + r ⊙ (h W_hn + b_hn)) (`reset_after`; else tanh(x W_n + b_n +
/// (r ⊙ h) W_hn + b_hn)), h' = (1 − z) ⊙ n + z ⊙ h,
///
/// each member with its own weights, in Burn's order of operations (so that member p's step is
/// its single run's `Gru::forward` of one time step, within f32 rounding of the batched
/// matmul; tested). σ and tanh are the members' configured gate and hidden activations.
///
/// # Shapes
/// - `step`: `x` `[P, batch, d_input]`, `h` `[P, batch, d_hidden]` → `[P, batch, d_hidden]`
#[derive(Module, Debug)]
pub struct PopulationGru {
    /// The update gate z.
    pub update_gate: PopulationGate,
    /// The reset gate r.
    pub reset_gate: PopulationGate,
    /// The new (candidate) gate n.
    pub new_gate: PopulationGate,
    d_hidden: usize,
    reset_after: bool,
    gate_activation: Activation,
    hidden_activation: Activation,
    clip: Option<f64>,
}

impl PopulationGru {
    /// Stacks the members' parameters (copies).
    ///
    /// # Panics
    /// If `members` is empty or their shapes or settings differ.
    pub fn from_members(members: &[Gru]) -> Self {
        assert!(
            !members.is_empty(),
            "a population needs at least one member"
        );
        let first = &members[0];
        assert!(
            members.iter().all(|g| g.d_hidden == first.d_hidden
                && g.reset_after == first.reset_after
                && g.clip == first.clip),
            "every member of a population has the same GRU settings"
        );
        let gates = |pick: fn(&Gru) -> &GateController| {
            let gates: Vec<&GateController> = members.iter().map(pick).collect();
            PopulationGate::from_members(&gates)
        };
        Self {
            update_gate: gates(|g| &g.update_gate),
            reset_gate: gates(|g| &g.reset_gate),
            new_gate: gates(|g| &g.new_gate),
            d_hidden: first.d_hidden,
            reset_after: first.reset_after,
            gate_activation: first.gate_activation.clone(),
            hidden_activation: first.hidden_activation.clone(),
            clip: first.clip,
        }
    }

    /// P, the number of members.
    pub fn n_members(&self) -> usize {
        self.update_gate.input_transform.n_members()
    }

    /// Member `p` as a [`Gru`] of its own (a copy, with fresh parameter ids).
    ///
    /// # Panics
    /// If `p >= self.n_members()`.
    pub fn member(&self, p: usize) -> Gru {
        Gru {
            update_gate: self.update_gate.member(p),
            reset_gate: self.reset_gate.member(p),
            new_gate: self.new_gate.member(p),
            d_hidden: self.d_hidden,
            reset_after: self.reset_after,
            gate_activation: self.gate_activation.clone(),
            hidden_activation: self.hidden_activation.clone(),
            clip: self.clip,
        }
    }

    /// One time step of every member from state `h` (Burn's h₀ = 0 where `None`).
    ///
    /// # Shapes
    /// - `x`: `[P, batch, d_input]`; `h`: `[P, batch, d_hidden]`; output: `[P, batch, d_hidden]`
    pub fn step(&self, x: Tensor<3>, h: Option<Tensor<3>>) -> Tensor<3> {
        let [p, batch, _] = x.dims();
        let h = h.unwrap_or_else(|| Tensor::zeros([p, batch, self.d_hidden], &x.device()));
        let z = self
            .gate_activation
            .forward(self.update_gate.product(&x, &h, None));
        let r = self
            .gate_activation
            .forward(self.reset_gate.product(&x, &h, None));
        let n = if self.reset_after {
            self.new_gate.product(&x, &h, Some(&r))
        } else {
            self.new_gate.product(&x, &h.clone().mul(r), None)
        };
        let n = self.hidden_activation.forward(n);
        let one_minus_z = z.clone().neg().add_scalar(1.0);
        let h = n.mul(one_minus_z) + z.mul(h);
        match self.clip {
            Some(c) => h.clamp(-c, c),
            None => h,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::population::test_util::{assert_close, device, grads_of, values};
    use burn::nn::gru::GruConfig;
    use burn::tensor::{Device, Distribution};

    fn members(d: &Device, n: usize, reset_after: bool) -> Vec<Gru> {
        (0..n)
            .map(|p| {
                d.seed(200 + p as u64);
                GruConfig::new(5, 7, true)
                    .with_reset_after(reset_after)
                    .init(d)
            })
            .collect()
    }

    #[test]
    fn members_round_trip_bit_for_bit() {
        let d = device();
        let ms = members(&d, 3, true);
        let pop = PopulationGru::from_members(&ms);
        assert_eq!(pop.n_members(), 3);
        for (p, m) in ms.iter().enumerate() {
            let back = pop.member(p);
            let flat = |g: &Gru| -> Vec<Vec<f32>> {
                use burn::module::{ModuleVisitor, Param};
                struct V(Vec<Vec<f32>>);
                impl ModuleVisitor for V {
                    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
                        self.0.push(values(param.val()));
                    }
                }
                let mut v = V(Vec::new());
                g.visit(&mut v);
                v.0
            };
            assert_eq!(flat(&back), flat(m), "member {p}");
            assert_eq!(back.d_hidden, 7);
        }
    }

    /// Member p's step and every parameter's gradient are its own `Gru::forward` of one time
    /// step's: from h₀ = 0 (the recurrent A-Net's use) and from a given state, both forms of
    /// the reset gate.
    #[test]
    fn each_member_steps_as_burns_gru_and_gets_its_own_gradient() {
        let d = device();
        for reset_after in [true, false] {
            for with_state in [false, true] {
                let ms = members(&d, 3, reset_after);
                let pop = PopulationGru::from_members(&ms);
                d.seed(7);
                let x: Tensor<3> = Tensor::random([3, 4, 5], Distribution::Normal(0.0, 1.0), &d);
                let h: Tensor<3> = Tensor::random([3, 4, 7], Distribution::Normal(0.0, 1.0), &d);
                let y = pop.step(x.clone(), with_state.then(|| h.clone()));
                let grads = y.clone().square().sum().backward();
                let pop_grads = grads_of(&pop, &grads);
                for (p, m) in ms.iter().enumerate() {
                    let what = format!("reset_after {reset_after}, state {with_state}, member {p}");
                    let xp = x.clone().slice(p..p + 1).squeeze_dim::<2>(0);
                    let hp = h.clone().slice(p..p + 1).squeeze_dim::<2>(0);
                    let yp = m
                        .forward(xp.unsqueeze_dim(1), with_state.then_some(hp))
                        .squeeze_dim::<2>(1);
                    assert_close(
                        &values(y.clone().slice(p..p + 1).squeeze_dim::<2>(0)),
                        &values(yp.clone()),
                        &format!("{what}: output"),
                    );
                    let single = grads_of(m, &yp.square().sum().backward());
                    assert_eq!(pop_grads.len(), single.len(), "{what}: parameters");
                    for (i, (gp, gm)) in pop_grads.iter().zip(&single).enumerate() {
                        let n = gm.len();
                        assert_close(
                            &gp[p * n..(p + 1) * n],
                            gm,
                            &format!("{what}: parameter {i}'s gradient"),
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn a_member_is_unaffected_by_the_others_parameters() {
        let d = device();
        let mut ms = members(&d, 3, true);
        d.seed(9);
        let x: Tensor<3> = Tensor::random([3, 4, 5], Distribution::Normal(0.0, 1.0), &d);
        let before = values(PopulationGru::from_members(&ms).step(x.clone(), None));
        ms[1] = GruConfig::new(5, 7, true).init(&d);
        let after = values(PopulationGru::from_members(&ms).step(x, None));
        let member = |v: &[f32], p: usize| v[p * 28..(p + 1) * 28].to_vec();
        assert_eq!(member(&before, 0), member(&after, 0));
        assert_eq!(member(&before, 2), member(&after, 2));
        assert_ne!(member(&before, 1), member(&after, 1));
    }
}
