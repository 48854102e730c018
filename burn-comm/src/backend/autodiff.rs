//! Custom backward passes of the units on `Autodiff<B>`: one autodiff node per call.

use burn::backend::autodiff::{
    Autodiff,
    checkpoint::{base::Checkpointer, strategy::CheckpointStrategy},
    grads::Gradients,
    ops::{Backward, Ops, OpsKind, unary},
};
use burn::backend::{AutodiffBackend, tensor::FloatTensor};

use super::DiscretizeBackend;

/// STE: the gradient passes through unchanged.
#[derive(Debug)]
struct SteBackward;

impl<B: DiscretizeBackend> Backward<B, 1> for SteBackward {
    type State = ();

    fn backward(self, ops: Ops<(), 1>, grads: &mut Gradients, _: &mut Checkpointer) {
        unary::<B, _>(ops.parents, ops.node, grads, |grad| grad);
    }
}

/// DRU / GS: grad · s(1 − s)/τ from the saved output s.
#[derive(Debug)]
struct RelaxedBackward;

impl<B: DiscretizeBackend> Backward<B, 1> for RelaxedBackward {
    type State = (FloatTensor<B>, f32);

    fn backward(self, ops: Ops<Self::State, 1>, grads: &mut Gradients, _: &mut Checkpointer) {
        let (output, temperature) = ops.state;
        unary::<B, _>(ops.parents, ops.node, grads, |grad| {
            B::relaxed_backward(output, grad, temperature)
        });
    }
}

/// ST-DRU / ST-GS: grad · d with the surrogate derivative d saved by the forward.
#[derive(Debug)]
struct StraightThroughBackward;

impl<B: DiscretizeBackend> Backward<B, 1> for StraightThroughBackward {
    type State = FloatTensor<B>;

    fn backward(self, ops: Ops<Self::State, 1>, grads: &mut Gradients, _: &mut Checkpointer) {
        let derivative = ops.state;
        unary::<B, _>(ops.parents, ops.node, grads, |grad| {
            B::float_mul(grad, derivative)
        });
    }
}

/// Categorical DRU / GS and ST-DRU / ST-GS: the softmax Jacobian from the saved s,
/// s ⊙ (grad − Σ_k grad_k s_k)/τ.
#[derive(Debug)]
struct SoftmaxBackward;

impl<B: DiscretizeBackend> Backward<B, 1> for SoftmaxBackward {
    type State = (FloatTensor<B>, f32);

    fn backward(self, ops: Ops<Self::State, 1>, grads: &mut Gradients, _: &mut Checkpointer) {
        let (s, temperature) = ops.state;
        unary::<B, _>(ops.parents, ops.node, grads, |grad| {
            B::categorical_relaxed_backward(s, grad, temperature)
        });
    }
}

impl<B: DiscretizeBackend, C: CheckpointStrategy> DiscretizeBackend for Autodiff<B, C> {
    fn heaviside(x: FloatTensor<Self>) -> FloatTensor<Self> {
        <Self as AutodiffBackend>::from_inner(B::heaviside(x.into_primitive()))
    }

    fn heaviside_shifted(x: FloatTensor<Self>, noise: FloatTensor<Self>) -> FloatTensor<Self> {
        <Self as AutodiffBackend>::from_inner(B::heaviside_shifted(
            x.into_primitive(),
            noise.into_primitive(),
        ))
    }

    fn gaussian_noise(like: FloatTensor<Self>, std: f32) -> FloatTensor<Self> {
        <Self as AutodiffBackend>::from_inner(B::gaussian_noise(like.into_primitive(), std))
    }

    fn logistic_noise(like: FloatTensor<Self>) -> FloatTensor<Self> {
        <Self as AutodiffBackend>::from_inner(B::logistic_noise(like.into_primitive()))
    }

    fn ste(x: FloatTensor<Self>) -> FloatTensor<Self> {
        let (x, guard) = x.into_parts();
        SteBackward
            .prepare::<C>([guard])
            .compute_bound()
            .stateless(B::heaviside(x))
    }

    fn relaxed(
        x: FloatTensor<Self>,
        noise: FloatTensor<Self>,
        temperature: f32,
    ) -> FloatTensor<Self> {
        let (x, guard) = x.into_parts();
        // The noise is a constant: its graph node, if any, is dropped here.
        let noise = noise.into_primitive();
        let out = B::relaxed(x, noise, temperature);
        match RelaxedBackward
            .prepare::<C>([guard])
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => prep.finish((out.clone(), temperature), out),
            OpsKind::UnTracked(prep) => prep.finish(out),
        }
    }

    fn straight_through(
        x: FloatTensor<Self>,
        noise: FloatTensor<Self>,
        temperature: f32,
    ) -> FloatTensor<Self> {
        let (x, guard) = x.into_parts();
        let noise = noise.into_primitive();
        match StraightThroughBackward
            .prepare::<C>([guard])
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => {
                let (out, derivative) = B::straight_through_forward(x, noise, temperature);
                prep.finish(derivative, out)
            }
            OpsKind::UnTracked(prep) => prep.finish(B::heaviside_shifted(x, noise)),
        }
    }

    fn gumbel_noise(like: FloatTensor<Self>) -> FloatTensor<Self> {
        <Self as AutodiffBackend>::from_inner(B::gumbel_noise(like.into_primitive()))
    }

    fn one_hot_argmax(x: FloatTensor<Self>) -> FloatTensor<Self> {
        <Self as AutodiffBackend>::from_inner(B::one_hot_argmax(x.into_primitive()))
    }

    fn one_hot_argmax_shifted(x: FloatTensor<Self>, noise: FloatTensor<Self>) -> FloatTensor<Self> {
        <Self as AutodiffBackend>::from_inner(B::one_hot_argmax_shifted(
            x.into_primitive(),
            noise.into_primitive(),
        ))
    }

    fn categorical_ste(x: FloatTensor<Self>) -> FloatTensor<Self> {
        let (x, guard) = x.into_parts();
        SteBackward
            .prepare::<C>([guard])
            .compute_bound()
            .stateless(B::one_hot_argmax(x))
    }

    fn categorical_relaxed(
        x: FloatTensor<Self>,
        noise: FloatTensor<Self>,
        temperature: f32,
    ) -> FloatTensor<Self> {
        let (x, guard) = x.into_parts();
        let out = B::categorical_relaxed(x, noise.into_primitive(), temperature);
        match SoftmaxBackward
            .prepare::<C>([guard])
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => prep.finish((out.clone(), temperature), out),
            OpsKind::UnTracked(prep) => prep.finish(out),
        }
    }

    fn categorical_straight_through(
        x: FloatTensor<Self>,
        noise: FloatTensor<Self>,
        temperature: f32,
    ) -> FloatTensor<Self> {
        let (x, guard) = x.into_parts();
        let noise = noise.into_primitive();
        match SoftmaxBackward
            .prepare::<C>([guard])
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => {
                let (out, s) = B::categorical_straight_through_forward(x, noise, temperature);
                prep.finish((s, temperature), out)
            }
            OpsKind::UnTracked(prep) => prep.finish(B::one_hot_argmax_shifted(x, noise)),
        }
    }
}
