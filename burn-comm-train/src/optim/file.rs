//! A member's optimizer state in Burn's optimizer record (`optimizer.bpk`, burnpack): the file
//! Burn's `ModuleOptimizer` writes for one network, so that any member's checkpoint resumes as
//! a member of any population, a population of one included, and so do the checkpoints that
//! Burn's optimizers wrote.
//!
//! Burn keys the record by parameter id (the ids the module file holds): per parameter `ID`, the
//! scalar `ID.__rank`, metadata `ID` → the parameter's path, and, in the parameter's shape,
//! Adam's tensors `ID.momentum.moment_1` and `ID.momentum.moment_2` (and the scalar
//! `ID.momentum.time`), or RMSprop's `ID.square_avg.square_avg`, `ID.centered.avg` (the same
//! values when not centered) and, with momentum, `ID.momentum.buf` (no step count: a state
//! read from it counts as one step taken, which RMSprop never reads). Burn's
//! `OptimizerRecord` cannot be built through its API (its fields are crate-private), so this
//! writes and reads the burnpack file itself; a test checks both directions against Burn's own
//! `ModuleOptimizer::save` / `load`, so a change of Burn's layout fails there.

use std::collections::HashMap;
use std::path::Path;

use burn::module::{Module, ModuleVisitor, Param, ParamId};
use burn::tensor::{DType, Device, Tensor, TensorData};
use burn_pack::{Reader, Scalar, Writer};

use super::{PopulationOptimizer, Rule};
use crate::error::{TrainError, io_err};

/// Every float parameter of `module`: its id, its dims and its (inner) device, in visiting order.
fn params<M: Module>(module: &M) -> Vec<(ParamId, Vec<usize>, Device)> {
    struct All(Vec<(ParamId, Vec<usize>, Device)>);
    impl ModuleVisitor for All {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            let t = param.val();
            self.0
                .push((param.id, t.dims().to_vec(), t.inner().device()));
        }
    }
    let mut all = All(Vec::new());
    module.visit(&mut all);
    all.0
}

/// The parameter paths of a module file, by id.
fn paths_of(module_file: &Path) -> Result<HashMap<u64, String>, TrainError> {
    let reader = Reader::from_file(module_file).map_err(|e| corrupt(module_file, &e))?;
    let tensors = reader
        .into_tensors()
        .map_err(|e| corrupt(module_file, &e))?;
    let mut paths = HashMap::new();
    for t in tensors {
        let (name, _, _, id, _) = t.into_parts().map_err(|e| corrupt(module_file, &e))?;
        if let Some(id) = id {
            paths.insert(id, name);
        }
    }
    Ok(paths)
}

/// Writes member `p`'s state of `optim` (which steps `population`) as its single run's optimizer
/// file `dir/name`, keyed by the ids of `member` — member p's networks as written to
/// `module_file` (the paths are read from there).
pub(crate) fn save_member_optim<P: Module, M: Module>(
    optim: &PopulationOptimizer,
    population: &P,
    member: &M,
    p: usize,
    module_file: &Path,
    dir: &Path,
    name: &str,
) -> Result<(), TrainError> {
    let (pop, mine) = (params(population), params(member));
    assert_eq!(
        pop.len(),
        mine.len(),
        "a member has its population's parameters"
    );
    let paths = paths_of(module_file)?;
    let mut tensors = Vec::new();
    let mut scalars = Vec::new();
    let mut metadata = Vec::new();
    for ((pop_id, _, _), (id, dims, _)) in pop.iter().zip(&mine) {
        let Some((times, m1, m2)) = optim.moments(*pop_id) else {
            continue;
        };
        // A member that has not stepped yet has no state, as in Burn's record.
        let time = times[p.min(times.len() - 1)];
        if time == 0 {
            continue;
        }
        let key = id.val().to_string();
        let leaves: Vec<(&str, &Tensor<2>)> = match optim.rule() {
            Rule::Adam { .. } => vec![("momentum.moment_1", &m1), ("momentum.moment_2", &m2)],
            Rule::RmsProp { momentum, .. } => {
                let mut leaves = vec![("square_avg.square_avg", &m2), ("centered.avg", &m2)];
                if momentum > 0.0 {
                    leaves.push(("momentum.buf", &m1));
                }
                leaves
            }
        };
        for (leaf, m) in leaves {
            let n = m.dims()[1];
            let row = m.clone().slice(p..p + 1).reshape([n]).into_data();
            let row = row.convert::<f32>();
            let (bytes, _, _) = row.into_parts();
            tensors.push(burn_pack::Tensor::new(
                format!("{key}.{leaf}"),
                DType::F32,
                dims.clone(),
                Some(id.val()),
                bytes,
            ));
        }
        scalars.push((format!("{key}.__rank"), Scalar::from(dims.len())));
        if let Rule::Adam { .. } = optim.rule() {
            scalars.push((format!("{key}.momentum.time"), Scalar::from(time)));
        }
        if let Some(path) = paths.get(&id.val()) {
            metadata.push((key, path.clone()));
        }
    }
    let mut writer = Writer::new(tensors);
    for (k, v) in &scalars {
        writer = writer.with_scalar(k, *v);
    }
    for (k, v) in &metadata {
        writer = writer.with_metadata(k, v);
    }
    let path = dir.join(name);
    writer.write_to_file(&path).map_err(|e| io_err(&path, e))
}

/// One parameter's state: t, and the two state tensors flattened (Adam: m, v; RMSprop: b, s).
pub(crate) type AdamState = (usize, Vec<f32>, Vec<f32>);

/// One member's Adam state read from its optimizer file, per parameter in visiting order (None
/// where the file has no state for it).
pub(crate) type MemberMoments = Vec<Option<AdamState>>;

/// Reads the optimizer file `dir/name` of a single run (or a member) whose networks are
/// `member` (loaded from that checkpoint, so with the file's parameter ids), stepped by `rule`.
pub(crate) fn load_member_optim<M: Module>(
    member: &M,
    rule: Rule,
    dir: &Path,
    name: &str,
) -> Result<MemberMoments, TrainError> {
    let path = dir.join(name);
    let reader = Reader::from_file(&path).map_err(|e| corrupt(&path, &e))?;
    let scalars = reader.scalars().clone();
    let mut moments: HashMap<String, Vec<f32>> = HashMap::new();
    for t in reader.into_tensors().map_err(|e| corrupt(&path, &e))? {
        let (tensor_name, dtype, shape, _, bytes) =
            t.into_parts().map_err(|e| corrupt(&path, &e))?;
        let data = TensorData::from_bytes(bytes, shape, dtype);
        let values = data
            .convert::<f32>()
            .try_into_vec::<f32>()
            .map_err(|e| corrupt(&path, &format!("{e:?}")))?;
        moments.insert(tensor_name, values);
    }
    params(member)
        .into_iter()
        .map(|(id, dims, _)| {
            let key = id.val().to_string();
            let n: usize = dims.iter().product();
            let incomplete = || {
                corrupt(
                    &path,
                    &format!(
                        "the optimizer state of parameter {key} is incomplete or of another shape"
                    ),
                )
            };
            let mut take = |leaf: &str| moments.remove(&format!("{key}.{leaf}"));
            match rule {
                Rule::Adam { .. } => {
                    let Some(m1) = take("momentum.moment_1") else {
                        return Ok(None);
                    };
                    let m2 = take("momentum.moment_2");
                    let time = scalars
                        .get(&format!("{key}.momentum.time"))
                        .and_then(|s| usize::try_from(*s).ok());
                    match (m2, time) {
                        (Some(m2), Some(time)) if m1.len() == n && m2.len() == n => {
                            Ok(Some((time, m1, m2)))
                        }
                        _ => Err(incomplete()),
                    }
                }
                Rule::RmsProp { momentum, .. } => {
                    let Some(s) = take("square_avg.square_avg") else {
                        return Ok(None);
                    };
                    let b = if momentum > 0.0 {
                        take("momentum.buf")
                    } else {
                        Some(vec![0.0; n])
                    };
                    match b {
                        Some(b) if b.len() == n && s.len() == n => Ok(Some((1, b, s))),
                        _ => Err(incomplete()),
                    }
                }
            }
        })
        .collect()
}

/// Sets `optim`'s state for `population` from its members' states (`members[p]` as
/// [`load_member_optim`] reads member p's file; a member without a state for a parameter has not
/// stepped it yet: t = 0, zero moments).
pub(crate) fn set_population_optim<P: Module>(
    optim: &mut PopulationOptimizer,
    population: &P,
    members: &[MemberMoments],
) {
    for (i, (id, dims, device)) in params(population).into_iter().enumerate() {
        let states: Vec<Option<&AdamState>> = members.iter().map(|m| m[i].as_ref()).collect();
        if states.iter().all(Option::is_none) {
            continue;
        }
        let n = dims.iter().product::<usize>() / members.len();
        let times: Vec<usize> = states.iter().map(|s| s.map_or(0, |s| s.0)).collect();
        let stack = |pick: fn(&AdamState) -> &Vec<f32>| {
            let mut values = Vec::with_capacity(n * states.len());
            for s in &states {
                match s {
                    Some(s) => values.extend_from_slice(pick(s)),
                    None => values.extend(std::iter::repeat_n(0.0, n)),
                }
            }
            Tensor::<2>::from_data(TensorData::new(values, [states.len(), n]), &device)
        };
        optim.set_moments(id, &times, stack(|s| &s.1), stack(|s| &s.2));
    }
}

fn corrupt(path: &Path, e: &dyn std::fmt::Display) -> TrainError {
    TrainError::Checkpoint(path.display().to_string(), format!("cannot load: {e}"))
}
