//! A network with a member axis of your own: [`MemberNet`], and the two operations that make a
//! population of any such network — its members stacked ([`stack_members`]) and one member
//! taken out ([`member_of`]), parameter by parameter along the first axis.

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use burn::tensor::{Int, Tensor};

/// A network of P members side by side: every parameter `[P, …]`, member p's parameters
/// applied to member p's rows only, so that member p's output (and its gradient) is its own
/// network's. [`super::PopulationMlp`] and [`super::PopulationANet`] are two; a convolution over
/// a grid observation or a deeper MLP of [`super::PopulationLinear`] layers is yours.
///
/// One member is the network with P = 1: [`stack_members`] makes a population of such members,
/// [`member_of`] takes member p back out.
pub trait MemberNet: Module + burn::module::ModuleDisplay + 'static {
    /// Every member's outputs from its own rows.
    ///
    /// # Shapes
    /// - `x`: `[P, rows, d_input]`; output: `[P, rows, d_output]`
    fn forward(&self, x: Tensor<3>) -> Tensor<3>;

    /// The same from one-hot observations: `index` of each row's 1 among the first
    /// `n_one_hot` input columns, `rest` the columns after them. The default builds the dense
    /// rows and calls [`MemberNet::forward`]; the MLPs look the first layer's rows up instead.
    ///
    /// # Shapes
    /// - `index`: `[P, rows]`; `rest`: `[P, rows, d_input − n_one_hot]`; output as `forward`
    fn forward_one_hot(
        &self,
        index: Tensor<2, Int>,
        n_one_hot: usize,
        rest: Option<Tensor<3>>,
    ) -> Tensor<3> {
        let [p, rows] = index.dims();
        let device = index.device();
        let one_hot: Tensor<3> = index
            .reshape([p * rows])
            .one_hot::<2>(n_one_hot)
            .float()
            .reshape([p, rows, n_one_hot])
            .to_device(&device);
        let x = match rest {
            Some(r) if r.dims()[2] > 0 => Tensor::cat(vec![one_hot, r], 2),
            _ => one_hot,
        };
        self.forward(x)
    }
}

impl MemberNet for super::PopulationMlp {
    fn forward(&self, x: Tensor<3>) -> Tensor<3> {
        super::PopulationMlp::forward(self, x)
    }

    fn forward_one_hot(
        &self,
        index: Tensor<2, Int>,
        n_one_hot: usize,
        rest: Option<Tensor<3>>,
    ) -> Tensor<3> {
        super::PopulationMlp::forward_one_hot(self, index, n_one_hot, rest)
    }
}

/// Every float parameter of `module`, in visiting order (detached).
fn float_params<M: Module>(module: &M) -> Vec<Tensor<1>> {
    struct All(Vec<Tensor<1>>);
    impl ModuleVisitor for All {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            let t = param.val().detach();
            let n = t.shape().num_elements();
            self.0.push(t.reshape([n]));
        }
    }
    let mut all = All(Vec::new());
    module.visit(&mut all);
    all.0
}

/// Replaces every float parameter of a module, in visiting order, by `f(index, parameter)`
/// (a fresh parameter of the same autodiff tracking).
struct Replace<F: FnMut(usize, Tensor<1>, &[usize]) -> (Tensor<1>, Vec<usize>)> {
    f: F,
    index: usize,
}

impl<F: FnMut(usize, Tensor<1>, &[usize]) -> (Tensor<1>, Vec<usize>)> ModuleMapper for Replace<F> {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let t = param.val();
        let (require_grad, dims) = (t.is_require_grad(), t.dims());
        let n = t.shape().num_elements();
        let (value, new_dims) = (self.f)(self.index, t.detach().reshape([n]), &dims);
        self.index += 1;
        let mut shape = [0usize; D];
        shape.copy_from_slice(&new_dims);
        let value = value.reshape(shape).detach();
        Param::from_tensor(if require_grad {
            value.require_grad()
        } else {
            value
        })
    }
}

/// The members' networks (each with P = 1, equal in structure) as one network of
/// `members.len()` members: each parameter the members' stacked along the first axis (copies,
/// fresh parameters).
///
/// # Panics
/// If `members` is empty or their parameters' shapes differ.
pub fn stack_members<M: Module>(members: &[M]) -> M {
    assert!(
        !members.is_empty(),
        "a population needs at least one member"
    );
    let params: Vec<Vec<Tensor<1>>> = members.iter().map(float_params).collect();
    let stack = |i: usize, _: Tensor<1>, dims: &[usize]| {
        let mut dims = dims.to_vec();
        assert_eq!(dims[0], 1, "a member has one member (its first axis is 1)");
        dims[0] = members.len();
        let rows: Vec<Tensor<1>> = params.iter().map(|p| p[i].clone()).collect();
        (Tensor::cat(rows, 0), dims)
    };
    members[0].clone().map(&mut Replace { f: stack, index: 0 })
}

/// Member `p` of a network of several members: each parameter's row `p` of the first axis
/// (copies, fresh parameters), a network with P = 1.
///
/// # Panics
/// If `p` is not a member.
pub fn member_of<M: Module>(population: &M, p: usize) -> M {
    let take = |_: usize, flat: Tensor<1>, dims: &[usize]| {
        let n = dims[0];
        assert!(p < n, "member {p} out of range for a population of {n}");
        let per_member = flat.dims()[0] / n;
        let mut one = dims.to_vec();
        one[0] = 1;
        (flat.narrow(0, p * per_member, per_member), one)
    };
    population.clone().map(&mut Replace { f: take, index: 0 })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::agents::MlpConfig;
    use crate::population::PopulationMlp;
    use crate::population::test_util::{device, values};

    #[test]
    fn stacked_members_come_back_out_and_compute_as_the_population_of_their_mlps() {
        let d = device();
        let mlps: Vec<_> = (0..3)
            .map(|p| {
                d.seed(7 + p);
                MlpConfig::new(4, vec![5], 2).init(&d)
            })
            .collect();
        let singles: Vec<PopulationMlp> = mlps
            .iter()
            .map(|m| PopulationMlp::from_members(std::slice::from_ref(m)))
            .collect();
        let stacked = stack_members(&singles);
        let reference = PopulationMlp::from_members(&mlps);
        let x = Tensor::<3>::random([3, 6, 4], burn::tensor::Distribution::Default, &d);
        assert_eq!(
            values(MemberNet::forward(&stacked, x.clone())),
            values(reference.forward(x))
        );
        for (p, single) in singles.iter().enumerate() {
            let back = member_of(&stacked, p);
            assert_eq!(
                float_params(&back)
                    .into_iter()
                    .map(values)
                    .collect::<Vec<_>>(),
                float_params(single)
                    .into_iter()
                    .map(values)
                    .collect::<Vec<_>>()
            );
        }
    }

    #[test]
    fn the_one_hot_default_equals_the_dense_rows_it_stands_for() {
        // A network that does not look the rows up: the default one-hot path.
        #[derive(Module, Debug)]
        struct Dense {
            mlp: PopulationMlp,
        }
        impl MemberNet for Dense {
            fn forward(&self, x: Tensor<3>) -> Tensor<3> {
                self.mlp.forward(x)
            }
        }
        let d = device();
        let net = Dense {
            mlp: PopulationMlp::from_members(&[
                MlpConfig::new(5, vec![4], 2).init(&d),
                MlpConfig::new(5, vec![4], 2).init(&d),
            ]),
        };
        let index = Tensor::<2, Int>::from_ints([[0, 2], [1, 1]], &d);
        let rest =
            Tensor::<3>::from_floats([[[0.5, 1.0], [2.0, 0.0]], [[1.0, 1.0], [0.0, 3.0]]], &d);
        let dense = Tensor::<3>::from_floats(
            [
                [[1.0, 0.0, 0.0, 0.5, 1.0], [0.0, 0.0, 1.0, 2.0, 0.0]],
                [[0.0, 1.0, 0.0, 1.0, 1.0], [0.0, 1.0, 0.0, 0.0, 3.0]],
            ],
            &d,
        );
        let a = values(net.forward_one_hot(index, 3, Some(rest)));
        assert_eq!(a, values(net.forward(dense)));
    }
}
