//! Target networks: the soft update θ⁻ ← τθ + (1 − τ)θ⁻ (the paper's Eq.
//! target_network_update), once per training iteration, for DIAL's target Q-network and
//! COMA-DIAL's target critic.

use std::collections::HashMap;

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param, ParamId};
use burn::tensor::Tensor;

/// θ⁻ ← τθ + (1 − τ)θ⁻, parameter by parameter (matched by id: the target is a clone).
pub(crate) fn soft_update<M: Module>(target: M, online: &M, tau: f64) -> M {
    struct Collect(HashMap<ParamId, Tensor<1>>);
    impl ModuleVisitor for Collect {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            let t = param.val().detach();
            let len = t.shape().num_elements();
            self.0.insert(param.id, t.reshape([len]));
        }
    }
    struct Blend(HashMap<ParamId, Tensor<1>>, f64);
    impl ModuleMapper for Blend {
        fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
            let online = self
                .0
                .remove(&param.id)
                .expect("target and online share ids");
            let tau = self.1;
            param.map(|t| {
                let dims = t.dims();
                (t * (1.0 - tau) + online.reshape(dims) * tau).detach()
            })
        }
    }
    let mut collect = Collect(HashMap::new());
    online.visit(&mut collect);
    target.map(&mut Blend(collect.0, tau))
}

/// `ids`'s module with the parameter values of `values` (matched in visiting order; the same
/// structure): a target network loaded or given back apart from its online network keeps
/// sharing the online network's parameter ids, as a clone does (the soft update matches by id).
pub(crate) fn with_values_of<M: Module>(ids: M, values: &M) -> M {
    struct Collect(Vec<Tensor<1>>);
    impl ModuleVisitor for Collect {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            let t = param.val().detach();
            let len = t.shape().num_elements();
            self.0.push(t.reshape([len]));
        }
    }
    struct Put(std::vec::IntoIter<Tensor<1>>);
    impl ModuleMapper for Put {
        fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
            let value = self.0.next().expect("the same structure");
            param.map(|t| {
                let dims = t.dims();
                let require_grad = t.is_require_grad();
                let v = value.reshape(dims).detach();
                if require_grad { v.require_grad() } else { v }
            })
        }
    }
    let mut collect = Collect(Vec::new());
    values.visit(&mut collect);
    ids.map(&mut Put(collect.0.into_iter()))
}
