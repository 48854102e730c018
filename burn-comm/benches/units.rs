//! Forward + backward of each unit, the backend extension vs the composite reference, per
//! backend; plus the memory-traffic floor of one pass on the CPU.
//!
//! ```text
//! cargo bench -p burn-comm --bench units            # [32, 8] and [1M], both CPU backends
//! cargo bench -p burn-comm --bench units -- --quick # fewer repetitions
//! cargo bench -p burn-comm --bench units -- --only st-dru --ext-only   # one unit, extension only
//! cargo bench -p burn-comm --features wgpu --bench units -- --backends wgpu,flex --elements 10000000
//! cargo bench -p burn-comm --bench units -- --only st-gs --categorical 131072x8   # K-symbol units
//! ```
//!
//! Every timed call ends with `device.sync()`, so asynchronous backends (wgpu) are timed to the
//! end of their work.
//!
//! One forward+backward of a unit moves, per element: read x and the noise, write the output
//! and the saved state (forward); read the upstream gradient and the saved state, write the
//! input gradient (backward) — 7 × 4 bytes in f32 (the upstream gradient of ones is written by
//! autodiff too: one more). The floor is that traffic at the measured memcpy bandwidth.

use std::hint::black_box;
use std::time::Instant;

use burn_comm::bench::{
    forward_backward as fwd_bwd, forward_backward_categorical as cat_fwd_bwd,
    forward_backward_categorical_sampling as cat_fwd_bwd_sampling,
    forward_backward_sampling as fwd_bwd_sampling, median_seconds as time, settle_allocator,
};

use burn::tensor::{Device, Distribution, Tensor};
use burn_comm::device::BackendKind;
use burn_comm::{DiscretizerConfig, Method, Mode};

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

fn bench_backend(name: &str, device: Device, opts: &Opts, floor: Option<f64>) {
    let quick = opts.quick;
    let device = device.autodiff();
    device.seed(0);
    let big = opts.elements;
    let label = if big.is_multiple_of(1_000_000) {
        format!("{}M", big / 1_000_000)
    } else {
        big.to_string()
    };
    println!("\n### {name}\n");
    println!(
        "| unit | [32, 8] ext | [32, 8] ref | [{label}] ext | [{label}] ref | ext speed-up at {label} | ext / traffic floor | [{label}] ext incl. noise sampling |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for method in Method::ALL
        .into_iter()
        .filter(|m| opts.only.is_none_or(|o| o == *m))
    {
        let unit = DiscretizerConfig::new(method).init();
        let mut cells = Vec::new();
        let mut at_big = (0.0, 0.0);
        let mut sampling = 0.0;
        // Repetitions of the big size scale down so that it takes about as long as 40 of 1M.
        let big_reps = (40_000_000 / big.max(1)).clamp(5, 40);
        for (shape, reps) in [(vec![32, 8], 2000), (vec![big, 1], big_reps)] {
            let reps = if quick { (reps / 4).max(3) } else { reps };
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
            at_big = (ext, refr);
            sampling = time(reps, || {
                black_box(fwd_bwd_sampling(&unit, &x));
            });
        }
        println!(
            "| {method} | {} | {} | {} | {} | {} | {} | {:.2} ms |",
            cells[0],
            cells[1],
            cells[2],
            cells[3],
            if opts.ext_only {
                "—".to_string()
            } else {
                format!("{:.1}×", at_big.1 / at_big.0)
            },
            floor.map_or("—".to_string(), |f| format!("{:.1}×", at_big.0 / f)),
            sampling * 1e3
        );
    }
}

/// The categorical units on `[rows, K]` logits (default [131 072, 8], about 1M elements):
/// forward + backward at fixed noise, extension vs reference, and with the unit's own noise
/// sampling (what PyTorch's `F.gumbel_softmax(logits, tau, hard)` does).
fn bench_categorical(name: &str, device: Device, opts: &Opts) {
    let device = device.autodiff();
    device.seed(0);
    let (rows, k) = opts.categorical;
    println!("\n### {name}, categorical [{rows}, {k}]\n");
    println!("| unit | ext | ref | ext speed-up | ext incl. noise sampling |");
    println!("|---|---|---|---|---|");
    let reps = if opts.quick { 5 } else { 30 };
    let x: Tensor<2> = Tensor::random([rows, k], Distribution::Normal(0.0, 2.0), &device);
    for method in Method::ALL
        .into_iter()
        .filter(|m| opts.only.is_none_or(|o| o == *m))
    {
        let unit = DiscretizerConfig::new(method).init();
        let noise = unit
            .sample_categorical_noise(&x, Mode::Train)
            .unwrap_or_else(|| x.zeros_like());
        let ext = time(reps, || {
            black_box(cat_fwd_bwd(&unit, &x, &noise, false));
        });
        let refr = if opts.ext_only {
            f64::NAN
        } else {
            time(reps, || {
                black_box(cat_fwd_bwd(&unit, &x, &noise, true));
            })
        };
        let sampling = time(reps, || {
            black_box(cat_fwd_bwd_sampling(&unit, &x));
        });
        let ms = |s: f64| {
            if s.is_nan() {
                "—".to_string()
            } else {
                format!("{:.2} ms", s * 1e3)
            }
        };
        println!(
            "| {method} | {} | {} | {} | {} |",
            ms(ext),
            ms(refr),
            if refr.is_nan() {
                "—".to_string()
            } else {
                format!("{:.1}×", refr / ext)
            },
            ms(sampling)
        );
    }
}

/// Command-line options: `--quick` (fewer repetitions), `--only UNIT`, `--ext-only`,
/// `--elements N` (the big size, default 1 000 000), `--categorical ROWSxK` (the categorical
/// shape, default 131072x8), `--backends a,b` (default: the CPU backends compiled in).
struct Opts {
    quick: bool,
    only: Option<Method>,
    ext_only: bool,
    elements: usize,
    categorical: (usize, usize),
}

fn fail(message: &str) -> ! {
    eprintln!("error: {message}");
    std::process::exit(2)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let only = args.iter().position(|a| a == "--only").map(|i| {
        args.get(i + 1)
            .and_then(|m| m.parse::<Method>().ok())
            .unwrap_or_else(|| fail("--only needs a unit: dru, ste, gs, st-dru or st-gs"))
    });
    let value_of = |flag: &str| {
        args.iter()
            .position(|a| a == flag)
            .map(|i| args.get(i + 1).map(String::as_str).unwrap_or(""))
    };
    let elements = value_of("--elements").map_or(1_000_000, |v| {
        v.parse::<usize>()
            .ok()
            .filter(|&n| n > 0)
            .unwrap_or_else(|| fail(&format!("--elements needs a positive count, not `{v}`")))
    });
    let backends: Vec<BackendKind> = match value_of("--backends") {
        None => BackendKind::compiled()
            .into_iter()
            .filter(|&b| b != BackendKind::Wgpu)
            .collect(),
        Some(list) => list
            .split(',')
            .map(|b| {
                b.parse()
                    .unwrap_or_else(|e| fail(&format!("--backends: {e}")))
            })
            .collect(),
    };
    let categorical = value_of("--categorical").map_or((131_072, 8), |v| {
        v.split_once('x')
            .and_then(|(r, k)| Some((r.parse().ok()?, k.parse().ok()?)))
            .filter(|&(r, k): &(usize, usize)| r > 0 && k >= 2)
            .unwrap_or_else(|| fail(&format!("--categorical needs ROWSxK with K ≥ 2, not `{v}`")))
    });
    let opts = Opts {
        quick: args.iter().any(|a| a == "--quick"),
        only,
        ext_only: args.iter().any(|a| a == "--ext-only"),
        elements,
        categorical,
    };
    // The allocator's steady state, as in `burn-comm bench` (see `settle_allocator`).
    settle_allocator();
    let per_byte = memcpy_seconds_per_byte();
    // 8 f32 streams of the big size (see the module docs).
    let floor = 8.0 * 4.0 * elements as f64 * per_byte;
    println!(
        "memcpy bandwidth {:.1} GB/s (read + write); traffic floor of one unit forward+backward on {elements} f32 on the CPU: {:.2} ms",
        1e-9 / per_byte,
        floor * 1e3
    );
    for kind in backends {
        let device = kind.device().unwrap_or_else(|e| fail(&e.to_string()));
        // The floor is the CPU's memory bandwidth: not a bound for a GPU.
        let cpu_floor = (kind != BackendKind::Wgpu).then_some(floor);
        bench_backend(kind.name(), device.clone(), &opts, cpu_floor);
        bench_categorical(kind.name(), device, &opts);
    }
}
