//! Forward + backward of each unit, the backend extension vs the composite reference, on the
//! CPU backends; plus the memory-traffic floor of one pass.
//!
//! ```text
//! cargo bench -p burn-comm --bench units            # all sizes, both CPU backends
//! cargo bench -p burn-comm --bench units -- --quick # fewer repetitions
//! cargo bench -p burn-comm --bench units -- --only st-dru --ext-only   # one unit, extension only
//! ```
//!
//! One forward+backward of a unit moves, per element: read x and the noise, write the output
//! and the saved state (forward); read the upstream gradient and the saved state, write the
//! input gradient (backward) — 7 × 4 bytes in f32 (the upstream gradient of ones is written by
//! autodiff too: one more). The floor is that traffic at the measured memcpy bandwidth.

use std::hint::black_box;
use std::time::Instant;

use burn::tensor::{Device, Distribution, Tensor};
use burn_comm::{Discretizer, DiscretizerConfig, Method, Mode, reference};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[v.len() / 2]
}

fn time<F: FnMut()>(reps: usize, mut f: F) -> f64 {
    for _ in 0..reps.div_ceil(10) {
        f();
    }
    median(
        (0..reps)
            .map(|_| {
                let t = Instant::now();
                f();
                t.elapsed().as_secs_f64()
            })
            .collect(),
    )
}

fn fwd_bwd<const D: usize>(
    unit: &Discretizer,
    x: &Tensor<D>,
    noise: &Tensor<D>,
    use_reference: bool,
) -> Tensor<D> {
    let xt = x.clone().require_grad();
    let out = if use_reference {
        reference::forward_with_noise(unit, xt.clone(), noise.clone(), Mode::Train)
    } else {
        unit.forward_with_noise(xt.clone(), noise.clone(), Mode::Train)
    };
    let grads = out.backward();
    xt.grad(&grads).unwrap()
}

/// Forward with the unit's own noise sampling (as PyTorch's reference does), then backward.
fn fwd_bwd_sampling<const D: usize>(unit: &Discretizer, x: &Tensor<D>) -> Tensor<D> {
    let xt = x.clone().require_grad();
    let grads = unit.forward(xt.clone(), Mode::Train).backward();
    xt.grad(&grads).unwrap()
}

/// Seconds to copy `bytes` once (read + write), the best of several runs.
fn memcpy_seconds_per_byte() -> f64 {
    let n = 16 << 20;
    let src = vec![1u8; n];
    let mut dst = vec![0u8; n];
    let s = (0..20)
        .map(|_| {
            let t = Instant::now();
            dst.copy_from_slice(black_box(&src));
            black_box(&dst);
            t.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min);
    s / (2 * n) as f64
}

fn bench_backend(name: &str, device: Device, opts: &Opts, floor_1m: f64) {
    let quick = opts.quick;
    let device = device.autodiff();
    device.seed(0);
    println!("\n### {name}\n");
    println!(
        "| unit | [32, 8] ext | [32, 8] ref | [1M] ext | [1M] ref | ext speed-up at 1M | ext / traffic floor | [1M] ext incl. noise sampling |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for method in Method::ALL
        .into_iter()
        .filter(|m| opts.only.is_none_or(|o| o == *m))
    {
        let unit = DiscretizerConfig::new(method).init();
        let mut cells = Vec::new();
        let mut at_1m = (0.0, 0.0);
        let mut sampling = 0.0;
        for (shape, reps) in [(vec![32, 8], 2000), (vec![1_000_000, 1], 40)] {
            let reps = if quick { reps / 4 } else { reps };
            let x: Tensor<2> = Tensor::random(
                [shape[0], shape[1]],
                Distribution::Normal(0.0, 2.0),
                &device,
            );
            let noise = unit
                .sample_noise(&x, Mode::Train)
                .unwrap_or_else(|| x.zeros_like());
            let ext = time(reps, || {
                black_box(fwd_bwd(&unit, &x, &noise, false));
            });
            let refr = if opts.ext_only {
                f64::NAN
            } else {
                time(reps, || {
                    black_box(fwd_bwd(&unit, &x, &noise, true));
                })
            };
            let fmt = |s: f64| {
                if s.is_nan() {
                    "—".to_string() // not measured (--ext-only)
                } else if s < 1e-3 {
                    format!("{:.1} µs", s * 1e6)
                } else {
                    format!("{:.2} ms", s * 1e3)
                }
            };
            cells.push(fmt(ext));
            cells.push(fmt(refr));
            at_1m = (ext, refr);
            sampling = time(reps, || {
                black_box(fwd_bwd_sampling(&unit, &x));
            });
        }
        println!(
            "| {method} | {} | {} | {} | {} | {} | {:.1}× | {:.2} ms |",
            cells[0],
            cells[1],
            cells[2],
            cells[3],
            if opts.ext_only {
                "—".to_string()
            } else {
                format!("{:.1}×", at_1m.1 / at_1m.0)
            },
            at_1m.0 / floor_1m,
            sampling * 1e3
        );
    }
}

/// Command-line options: `--quick` (fewer repetitions), `--only UNIT`, `--ext-only`.
struct Opts {
    quick: bool,
    only: Option<Method>,
    ext_only: bool,
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let only = args.iter().position(|a| a == "--only").map(|i| {
        args.get(i + 1)
            .and_then(|m| m.parse::<Method>().ok())
            .unwrap_or_else(|| {
                eprintln!("--only needs a unit: dru, ste, gs, st-dru or st-gs");
                std::process::exit(2)
            })
    });
    let opts = Opts {
        quick: args.iter().any(|a| a == "--quick"),
        only,
        ext_only: args.iter().any(|a| a == "--ext-only"),
    };
    let per_byte = memcpy_seconds_per_byte();
    // 8 f32 streams of 1M elements (see the module docs).
    let floor_1m = 8.0 * 4.0 * 1e6 * per_byte;
    println!(
        "memcpy bandwidth {:.1} GB/s (read + write); traffic floor of one unit forward+backward on 1M f32: {:.2} ms",
        1e-9 / per_byte,
        floor_1m * 1e3
    );
    for kind in burn_comm::device::BackendKind::compiled() {
        if kind == burn_comm::device::BackendKind::Wgpu {
            continue; // GPU figures come from scripts/gpu-bench.sh
        }
        bench_backend(kind.name(), kind.device().unwrap(), &opts, floor_1m);
    }
}
