//! P linear maps evaluated as one batched matmul.

use burn::module::{Module, Param};
use burn::nn::Linear;
use burn::tensor::Tensor;

/// y_p = x_p W_p + b_p for every member p of a population, one batched matmul.
///
/// # Shapes
/// - `weight`: `[P, d_input, d_output]`; `bias`: `[P, 1, d_output]`
/// - `forward`: `[P, batch, d_input]` → `[P, batch, d_output]`
#[derive(Module, Debug)]
pub struct PopulationLinear {
    /// The members' weights W_p, stacked.
    pub weight: Param<Tensor<3>>,
    /// The members' biases b_p, stacked (a singleton row dimension, so that it broadcasts).
    pub bias: Option<Param<Tensor<3>>>,
}

impl PopulationLinear {
    /// Stacks the members' parameters (copies: the members are left as they are). The stacked
    /// tensors are detached leaves, so the members' autodiff graphs stay apart from it.
    ///
    /// # Panics
    /// If `members` is empty, or their shapes differ, or some have a bias and others not.
    pub fn from_members(members: &[Linear]) -> Self {
        assert!(
            !members.is_empty(),
            "a population needs at least one member"
        );
        let has_bias = members[0].bias.is_some();
        assert!(
            members.iter().all(|m| m.bias.is_some() == has_bias),
            "every member of a population has a bias or none has"
        );
        let weight =
            Tensor::stack::<3>(members.iter().map(|m| m.weight.val().detach()).collect(), 0);
        let bias = has_bias.then(|| {
            let biases = members
                .iter()
                .map(|m| {
                    let b = m.bias.as_ref().expect("checked above").val().detach();
                    b.unsqueeze_dim::<2>(0)
                })
                .collect();
            Param::from_tensor(Tensor::stack::<3>(biases, 0).detach())
        });
        Self {
            weight: Param::from_tensor(weight.detach()),
            bias,
        }
    }

    /// P, the number of members.
    pub fn n_members(&self) -> usize {
        self.weight.dims()[0]
    }

    /// Member `p` as a [`Linear`] of its own (a copy, with fresh parameter ids).
    ///
    /// # Panics
    /// If `p >= self.n_members()`.
    pub fn member(&self, p: usize) -> Linear {
        let n = self.n_members();
        assert!(p < n, "member {p} out of range for a population of {n}");
        let weight = self
            .weight
            .val()
            .slice(p..p + 1)
            .squeeze_dim::<2>(0)
            .detach();
        let bias = self.bias.as_ref().map(|b| {
            let b = b.val().slice(p..p + 1);
            let [_, _, d_output] = b.dims();
            Param::from_tensor(b.reshape([d_output]).detach())
        });
        Linear {
            weight: Param::from_tensor(weight),
            bias,
        }
    }

    /// # Shapes
    /// - `x`: `[P, batch, d_input]`; output: `[P, batch, d_output]`
    pub fn forward(&self, x: Tensor<3>) -> Tensor<3> {
        let w = self.weight.val();
        crate::flops::count(&x, &w);
        match &self.bias {
            Some(b) => crate::backend::linear(x, w, b.val()),
            None => x.matmul(w),
        }
    }
}
