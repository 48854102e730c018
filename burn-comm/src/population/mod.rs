//! Populations: P independent copies of a network held as one module, so that P training runs
//! (seeds) evaluate as one batched computation instead of P small ones.
//!
//! Every parameter carries a leading population dimension: a [`PopulationLinear`] holds P weight
//! matrices `[P, d_input, d_output]` and computes y_p = x_p W_p + b_p for all members in one
//! batched matmul. Members share nothing: member p's output depends on member p's input and
//! parameters only, so the gradient of a sum of per-member losses, Σ_p L_p, with respect to
//! member p's slice is ∂L_p/∂θ_p — the single run's gradient (tested).
//!
//! The recurrent A-Net's GRU layers have their population form too ([`PopulationGru`], one
//! time step of Burn's `Gru` per call), and so has the A-Net ([`PopulationANet`]).
//!
//! A network of your own with a member axis is a [`MemberNet`]: built for one member (P = 1),
//! stacked into a population by [`stack_members`] and taken back out by [`member_of`].
//!
//! A population is built from its members ([`PopulationMlp::from_members`]) — so that each
//! member starts from exactly the initialization its single run would draw — and gives them
//! back ([`PopulationMlp::member`]), e.g. to write each member's checkpoint as its single run
//! would.
//!
//! Each member keeps its own random streams: a [`MemberRng`] replays, on the host, the CPU
//! backends' device RNG as the member's single run would have seeded it, and [`member_noise`]
//! ([`member_categorical_noise`] for symbol messages) draws the unit's noise for all members
//! from them.
//!
//! # Shapes
//! Inputs and outputs are `[P, batch, features]`: member p's rows are `[p, .., ..]`.

mod anet;
mod gru;
mod linear;
mod member;
mod mlp;
mod streams;

pub use anet::PopulationANet;
pub use gru::{PopulationGate, PopulationGru};
pub use linear::PopulationLinear;
pub use member::{MemberNet, member_of, stack_members};
pub use mlp::PopulationMlp;
pub use streams::{MemberRng, member_categorical_noise, member_noise};

/// What the population modules' unit tests share.
#[cfg(test)]
pub(crate) mod test_util {
    use burn::tensor::{Device, Tensor};

    pub(crate) fn device() -> Device {
        crate::device::default_cpu_device().autodiff()
    }

    pub(crate) fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
        t.into_data().try_into_vec_as::<f32>().unwrap()
    }

    /// Every float parameter's gradient of `m` in `grads`, in visiting order.
    pub(crate) fn grads_of<M: burn::module::Module>(
        m: &M,
        grads: &burn::tensor::Gradients,
    ) -> Vec<Vec<f32>> {
        use burn::module::{ModuleVisitor, Param};
        struct G<'a>(&'a burn::tensor::Gradients, Vec<Vec<f32>>);
        impl ModuleVisitor for G<'_> {
            fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
                let g = param.val().grad(self.0).expect("a gradient");
                self.1.push(values(g));
            }
        }
        let mut v = G(grads, Vec::new());
        m.visit(&mut v);
        v.1
    }

    /// Equal within 1e-6 relative (f32 rounding of a batched product or a reordered sum).
    pub(crate) fn assert_close(a: &[f32], b: &[f32], what: &str) {
        assert_eq!(a.len(), b.len(), "{what}: lengths");
        for (i, (x, y)) in a.iter().zip(b).enumerate() {
            assert!(
                (x - y).abs() <= 1e-6 * (1.0 + y.abs()),
                "{what}[{i}]: {x} vs {y}"
            );
        }
    }
}
