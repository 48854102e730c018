//! The networks' training step of a population against the same members trained one by one:
//! how much of the speed of population training batching the networks alone
//! buys, before any trainer uses it.
//!
//! ```text
//! cargo bench -p burn-comm-train --bench population_step            # P = 1, 5, 25; E = 32, 256
//! cargo bench -p burn-comm-train --bench population_step -- --quick
//! cargo bench -p burn-comm-train --bench population_step -- --episodes 32 --population 25
//! cargo bench -p burn-comm-train --features wgpu --bench population_step -- --devices wgpu,flex --episodes 256
//! ```
//!
//! One step, per member: a C-Net (obs → 64 → bits) → ST-DRU at fixed noise → an A-Net
//! (obs + bits → 128 → 128 → actions) → mean squared error to fixed targets → backward → Adam.
//! "one by one": P separate `Mlp`s, each with Burn's Adam, stepped in a loop; "population": one
//! `PopulationMlp` pair with `PopulationOptimizer`, every member in the same batched ops. Shapes are
//! speaker listener's listener (11 observation values, 3 bits, 5 actions). Inputs and noise are
//! drawn once: the step, not the sampling, is timed.

use std::hint::black_box;

use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Distribution, Tensor};
use burn_comm::agents::{Mlp, MlpConfig};
use burn_comm::bench::{median_seconds, settle_allocator};
use burn_comm::device::BackendKind;
use burn_comm::population::PopulationMlp;
use burn_comm::{Discretizer, DiscretizerConfig, Method, Mode};
use burn_comm_train::optim::{PopulationAdamConfig, PopulationOptimizer};

const OBS: usize = 11;
const BITS: usize = 3;
const ACTIONS: usize = 5;

struct Member {
    cnet: Mlp,
    anet: Mlp,
    optim_c: ModuleOptimizer,
    optim_a: ModuleOptimizer,
}

fn nets(device: &Device, seed: u64) -> (Mlp, Mlp) {
    device.seed(seed);
    (
        MlpConfig::new(OBS, vec![64], BITS).init(device),
        MlpConfig::new(OBS + BITS, vec![128, 128], ACTIONS).init(device),
    )
}

fn single_step(m: &mut Member, unit: &Discretizer, x: &Tensor<2>, n: &Tensor<2>, y: &Tensor<2>) {
    let bits = unit.forward_with_noise(m.cnet.forward(x.clone()), n.clone(), Mode::Train);
    let q = m.anet.forward(Tensor::cat(vec![x.clone(), bits], 1));
    let mut grads = (q - y.clone()).square().mean().backward();
    let gc = GradientsParams::from_module(&mut grads, &m.cnet);
    let ga = GradientsParams::from_grads(grads, &m.anet);
    m.cnet = m.optim_c.step(1e-3, m.cnet.clone(), gc);
    m.anet = m.optim_a.step(1e-3, m.anet.clone(), ga);
}

struct Population {
    cnet: PopulationMlp,
    anet: PopulationMlp,
    optim_c: PopulationOptimizer,
    optim_a: PopulationOptimizer,
    lrs: Vec<f64>,
}

fn population_step(
    p: &mut Population,
    unit: &Discretizer,
    x: &Tensor<3>,
    n: &Tensor<3>,
    y: &Tensor<3>,
) {
    let bits = unit.forward_with_noise(p.cnet.forward(x.clone()), n.clone(), Mode::Train);
    let q = p.anet.forward(Tensor::cat(vec![x.clone(), bits], 2));
    // Σ_p (member p's mean): each member's gradient is its own loss's.
    let mut grads = (q - y.clone())
        .square()
        .mean_dim(2)
        .mean_dim(1)
        .sum()
        .backward();
    let gc = GradientsParams::from_module(&mut grads, &p.cnet);
    let ga = GradientsParams::from_grads(grads, &p.anet);
    p.cnet = p.optim_c.step(&p.lrs, p.cnet.clone(), gc);
    p.anet = p.optim_a.step(&p.lrs, p.anet.clone(), ga);
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let quick = args.iter().any(|a| a == "--quick");
    let value = |flag: &str| {
        args.iter()
            .position(|a| a == flag)
            .and_then(|i| args.get(i + 1).cloned())
    };
    // `--episodes 32,256` / `--population 1,5,25`: the rows (e.g. one, to profile it).
    let list = |flag: &str, default: &[usize]| -> Vec<usize> {
        value(flag).map_or(default.to_vec(), |v| {
            v.split(',')
                .map(|x| {
                    x.parse().ok().filter(|&n| n > 0).unwrap_or_else(|| {
                        eprintln!("{flag} needs positive counts, not `{x}`");
                        std::process::exit(2)
                    })
                })
                .collect()
        })
    };
    let (sizes, populations) = (
        list("--episodes", &[32, 256]),
        list("--population", &[1, 5, 25]),
    );
    // `--devices flex,wgpu` (wgpu: build with `--features wgpu`).
    let devices: Vec<BackendKind> = value("--devices")
        .unwrap_or_else(|| "flex".into())
        .split(',')
        .map(|d| {
            d.parse().unwrap_or_else(|e| {
                eprintln!("--devices: {e}");
                std::process::exit(2)
            })
        })
        .collect();
    settle_allocator();
    let unit = DiscretizerConfig::new(Method::StDru).init();
    println!(
        "| device | E | P | one by one, ms/step | population, ms/step | member-steps/s, one by one | member-steps/s, population | speed-up |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for backend in devices {
        let device = backend
            .device()
            .unwrap_or_else(|e| {
                eprintln!("--devices: {e}");
                std::process::exit(2)
            })
            .autodiff();
        for &e in &sizes {
            for &p in &populations {
                bench_row(backend, &device, &unit, e, p, quick);
            }
        }
    }
}

fn bench_row(
    backend: BackendKind,
    device: &Device,
    unit: &Discretizer,
    e: usize,
    p: usize,
    quick: bool,
) {
    let reps = if quick { 5 } else { (400 / p).clamp(10, 100) };
    device.seed(1);
    let x: Tensor<3> = Tensor::random([p, e, OBS], Distribution::Normal(0.0, 1.0), device);
    let n: Tensor<3> = Tensor::random([p, e, BITS], Distribution::Normal(0.0, 0.5), device);
    let y: Tensor<3> = Tensor::random([p, e, ACTIONS], Distribution::Normal(0.0, 1.0), device);
    let member = |t: &Tensor<3>, k: usize| t.clone().slice(k..k + 1).squeeze_dim::<2>(0);
    let xs: Vec<_> = (0..p).map(|k| member(&x, k)).collect();
    let ns: Vec<_> = (0..p).map(|k| member(&n, k)).collect();
    let ys: Vec<_> = (0..p).map(|k| member(&y, k)).collect();
    let mut members: Vec<Member> = (0..p)
        .map(|k| {
            let (cnet, anet) = nets(device, k as u64);
            Member {
                cnet,
                anet,
                optim_c: AdamConfig::new().init(),
                optim_a: AdamConfig::new().init(),
            }
        })
        .collect();
    let (cs, anets): (Vec<_>, Vec<_>) = (0..p).map(|k| nets(device, k as u64)).unzip();
    let mut pop = Population {
        cnet: PopulationMlp::from_members(&cs),
        anet: PopulationMlp::from_members(&anets),
        optim_c: PopulationAdamConfig::new().init(),
        optim_a: PopulationAdamConfig::new().init(),
        lrs: vec![1e-3; p],
    };
    // Each timed call ends with `device.sync()`: an asynchronous backend (wgpu) is timed to the
    // end of its work.
    let sync = || device.sync().expect("the device runs");
    let one_by_one = median_seconds(reps, || {
        for (k, m) in members.iter_mut().enumerate() {
            single_step(m, unit, &xs[k], &ns[k], &ys[k]);
        }
        black_box(&members);
        sync();
    });
    let population = median_seconds(reps, || {
        population_step(&mut pop, unit, &x, &n, &y);
        black_box(&pop.cnet);
        sync();
    });
    println!(
        "| {} | {e} | {p} | {:.3} | {:.3} | {:.0} | {:.0} | {:.2}× |",
        backend.name(),
        one_by_one * 1e3,
        population * 1e3,
        p as f64 / one_by_one,
        p as f64 / population,
        one_by_one / population
    );
}
