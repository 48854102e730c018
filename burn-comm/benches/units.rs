//! Forward + backward of each unit, the backend extension vs the composite reference, on the
//! CPU backends; plus the memory-traffic floor of one pass.
//!
//! ```text
//! cargo bench -p burn-comm --bench units            # all sizes, both CPU backends
//! cargo bench -p burn-comm --bench units -- --quick # fewer repetitions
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

fn bench_backend(name: &str, device: Device, quick: bool, floor_1m: f64) {
    let device = device.autodiff();
    device.seed(0);
    println!("\n### {name}\n");
    println!(
        "| unit | [32, 8] ext | [32, 8] ref | [1M] ext | [1M] ref | ext speed-up at 1M | ext / traffic floor |"
    );
    println!("|---|---|---|---|---|---|---|");
    for method in Method::ALL {
        let unit = DiscretizerConfig::new(method).init();
        let mut cells = Vec::new();
        let mut at_1m = (0.0, 0.0);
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
            let refr = time(reps, || {
                black_box(fwd_bwd(&unit, &x, &noise, true));
            });
            let fmt = |s: f64| {
                if s < 1e-3 {
                    format!("{:.1} µs", s * 1e6)
                } else {
                    format!("{:.2} ms", s * 1e3)
                }
            };
            cells.push(fmt(ext));
            cells.push(fmt(refr));
            at_1m = (ext, refr);
        }
        println!(
            "| {method} | {} | {} | {} | {} | {:.1}× | {:.1}× |",
            cells[0],
            cells[1],
            cells[2],
            cells[3],
            at_1m.1 / at_1m.0,
            at_1m.0 / floor_1m
        );
    }
}

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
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
        bench_backend(kind.name(), kind.device().unwrap(), quick, floor_1m);
    }
}
