//! A role's observations for one step (or all steps), per member, as the networks read them.

use burn::tensor::{Int, Tensor};
use burn_comm::population::{MemberNet, PopulationMlp};

use crate::roles::Input;

/// A role's observations for one step, per member: the role's rows (dense, or one-hot indices), split `[P, E · k]`.
#[allow(clippy::large_enum_variant)] // a handful per step, as `Input`
pub enum MemberInput {
    /// Dense rows, `[P, rows, columns]`.
    Dense(Tensor<3>),
    /// One-hot observations: each row's 1 among the first `width` columns, and any columns
    /// after them.
    OneHot {
        /// `[P, rows]`.
        index: Tensor<2, Int>,
        /// The one-hot block's width.
        width: usize,
        /// `[P, rows, columns]` after the one-hot block.
        rest: Option<Tensor<3>>,
    },
}

impl MemberInput {
    /// `input`'s `P · R` rows as P members' R rows each.
    pub(crate) fn split(input: Input, n_members: usize) -> Self {
        match input {
            Input::Dense(x) => {
                let [rows, cols] = x.dims();
                MemberInput::Dense(x.reshape([n_members, rows / n_members, cols]))
            }
            Input::OneHot {
                index,
                width,
                rest,
                rows,
            } => MemberInput::OneHot {
                index: index.reshape([n_members, rows / n_members]),
                width,
                rest: rest.map(|r| {
                    let cols = r.dims()[1];
                    r.reshape([n_members, rows / n_members, cols])
                }),
            },
        }
    }

    /// The steps' inputs side by side: per member, step after step (`[P, T · rows, ..]`).
    pub(crate) fn cat_steps(steps: Vec<MemberInput>) -> Self {
        let mut dense = Vec::new();
        let (mut index, mut rest, mut one_hot_width) = (Vec::new(), Vec::new(), 0);
        for step in steps {
            match step {
                MemberInput::Dense(x) => dense.push(x),
                MemberInput::OneHot {
                    index: i,
                    width,
                    rest: r,
                } => {
                    index.push(i);
                    rest.extend(r);
                    one_hot_width = width;
                }
            }
        }
        if !dense.is_empty() {
            return MemberInput::Dense(Tensor::cat(dense, 1));
        }
        MemberInput::OneHot {
            index: Tensor::cat(index, 1),
            width: one_hot_width,
            rest: (!rest.is_empty()).then(|| Tensor::cat(rest, 1)),
        }
    }

    /// Rows per member.
    pub(crate) fn rows(&self) -> usize {
        match self {
            MemberInput::Dense(x) => x.dims()[1],
            MemberInput::OneHot { index, .. } => index.dims()[1],
        }
    }

    /// `net`'s outputs of these rows (a C-Net's logits).
    ///
    /// # Shapes
    /// - output: `[P, rows, d_output]`
    pub(crate) fn forward<N: MemberNet>(&self, net: &N) -> Tensor<3> {
        match self {
            MemberInput::Dense(x) => net.forward(x.clone()),
            MemberInput::OneHot { index, width, rest } => {
                net.forward_one_hot(index.clone(), *width, rest.clone())
            }
        }
    }

    /// `net`'s outputs of these rows with what each row `received` after the observation's
    /// columns (an A-Net's).
    ///
    /// # Shapes
    /// - `received`: `[P, rows, n_in · bits]`; output: `[P, rows, d_output]`
    pub(crate) fn forward_with<N: MemberNet>(&self, net: &N, received: Tensor<3>) -> Tensor<3> {
        match self.with_received(received) {
            WithReceived::Dense(x) => net.forward(x),
            WithReceived::OneHot { index, width, rest } => {
                net.forward_one_hot(index, width, Some(rest))
            }
        }
    }

    /// The first layer of `mlp` (a recurrent A-Net's embedding) on these rows with what each
    /// row `received` after the observation's columns.
    ///
    /// # Shapes
    /// - `received`: `[P, rows, columns]`; output: `[P, rows, d_hidden_1]`
    pub(crate) fn first_with(&self, mlp: &PopulationMlp, received: Tensor<3>) -> Tensor<3> {
        match self.with_received(received) {
            WithReceived::Dense(x) => mlp.first(x),
            WithReceived::OneHot { index, width, rest } => {
                mlp.first_one_hot(index, width, Some(rest))
            }
        }
    }

    /// These rows with `received`'s columns after the observation's.
    fn with_received(&self, received: Tensor<3>) -> WithReceived {
        let after = |x: Tensor<3>| {
            if received.dims()[2] == 0 {
                x
            } else {
                Tensor::cat(vec![x, received.clone()], 2)
            }
        };
        match self {
            MemberInput::Dense(x) => WithReceived::Dense(after(x.clone())),
            MemberInput::OneHot { index, width, rest } => WithReceived::OneHot {
                index: index.clone(),
                width: *width,
                rest: match rest {
                    Some(r) => after(r.clone()),
                    None => received.clone(),
                },
            },
        }
    }

    /// Step `t`'s rows of these inputs of `steps` steps (`[P, T · rows, ..]`, member-major,
    /// then step-major: [`MemberInput::cat_steps`]).
    pub(crate) fn step(&self, t: usize, steps: usize) -> Self {
        let per_step = self.rows() / steps;
        match self {
            MemberInput::Dense(x) => {
                MemberInput::Dense(x.clone().narrow(1, t * per_step, per_step))
            }
            MemberInput::OneHot { index, width, rest } => MemberInput::OneHot {
                index: index.clone().narrow(1, t * per_step, per_step),
                width: *width,
                rest: rest
                    .as_ref()
                    .map(|r| r.clone().narrow(1, t * per_step, per_step)),
            },
        }
    }
}

/// A role's rows with the columns they received after the observation's.
#[allow(clippy::large_enum_variant)] // one per call, never stored
enum WithReceived {
    Dense(Tensor<3>),
    OneHot {
        index: Tensor<2, Int>,
        width: usize,
        rest: Tensor<3>,
    },
}
