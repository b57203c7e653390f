//! Per-stage benchmark on generated meshes: `cargo bench --bench stages [-- RUNS...]`.
//!
//! A run is `torus:N` (a jittered torus of N vertices, 2:1 grid), `sphere:S` (a jittered
//! icosphere of subdivision S: 5 -> 10k, 6 -> 41k, 7 -> 164k vertices), either with
//! `:sampled` for DKW-sampled pairs (eps = alpha = 1e-3; `WDD_BENCH_RANGE=sample` bins them on
//! the sample's extremes alone, without the probes) or `:f32` for the single-precision
//! exact pass, then optionally `:area` for area pair weights (exact: the portable vertex pass
//! for the bracket and one weighted pass, so its GFLOP/s count one of its two passes), and
//! `@KERNEL` to force a build of the exact pass (`@portable`, `@avx2`,
//! `@avx512`, `@amx`; default `auto`); fixed seeds. The default runs include the 51.2k torus
//! once per build this processor has, in both precisions, each with its ratio to its own
//! precision's floor. Meshes below 10k vertices run 5 times, below 100k 3 times, and
//! the fastest run is reported (`WDD_BENCH_REPS` overrides). Each run is a child
//! process so that its peak RSS (VmHWM) is its own. Prints one Markdown table: seconds per
//! stage, peak memory, pairs per second, the histogram's effective GFLOP/s (`N^2/2 * 2 * dim`
//! flops: one pass over all pairs, the cost floor; a second pass, when the provisional bracket
//! misses, shows as half the rate), the histogram's time over that floor at the rate faer's
//! tile products reach on this machine in the same precision (measured right after the run;
//! for an `avx2` run, faer's x86 kernels held to 256 bits, so that the ratio is the one an
//! AVX2-only processor would show), the same over the single-precision floor (the certified
//! `f64` builds' aim), and for the tori the speed-up over the SciPy/NumPy reference timings
//! of the speed issue (ARPACK shift-invert with CHOLMOD, 2 threads, same machine kind):
//! eigenpairs and end to end.

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, Par};
use rayon::prelude::*;
use std::process::Command;
use std::time::Instant;
use wdd::config::Config;
use wdd::histogram::{Kernel, KernelChoice};
use wdd::mesh::synth;
use wdd::pipeline::{self, Timings};

fn peak_rss_mib() -> f64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find(|l| l.starts_with("VmHWM:"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|kb| kb.parse::<f64>().ok())
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

/// How a floor's tile products are done: by faer, which picks AVX-512 where the processor
/// has it, or by faer's x86 product kernels held to 256-bit AVX2 + FMA, the width the `avx2`
/// build runs at, so that an `avx2` run on an AVX-512 machine is measured against the floor
/// an AVX2-only machine would have.
#[derive(Clone, Copy, PartialEq)]
enum Width {
    Faer,
    Avx2,
}

/// `dst = lhs * rhs^T` by faer's x86 product kernel at 256 bits (what faer itself calls on
/// an AVX2 + FMA processor), one thread. `T` is `f32` or `f64`.
#[cfg(target_arch = "x86_64")]
fn avx2_product<T: 'static + Copy>(
    dst: faer::MatMut<'_, T>,
    lhs: faer::MatRef<'_, T>,
    rhs: faer::MatRef<'_, T>,
    one: T,
) {
    use private_gemm_x86::{Accum, DType, DstKind, IType, InstrSet};
    use std::any::TypeId;
    let dtype = if TypeId::of::<T>() == TypeId::of::<f32>() {
        DType::F32
    } else {
        assert!(TypeId::of::<T>() == TypeId::of::<f64>(), "f32 or f64");
        DType::F64
    };
    assert!(
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
    );
    let rhs = rhs.transpose();
    let (m, n, k) = (dst.nrows(), dst.ncols(), lhs.ncols());
    assert!(lhs.nrows() == m && rhs.ncols() == n && rhs.nrows() == k);
    // SAFETY: the three views are valid for their shapes and strides (checked above), `dst`
    // is borrowed mutably and does not alias them, `dtype` is `T`'s, and the processor has
    // AVX2 and FMA (asserted); the arguments are those faer's own `matmul` passes.
    unsafe {
        private_gemm_x86::gemm(
            dtype,
            IType::U64,
            InstrSet::Avx256,
            m,
            n,
            k,
            dst.as_ptr_mut() as *mut (),
            dst.row_stride(),
            dst.col_stride(),
            std::ptr::null(),
            std::ptr::null(),
            DstKind::Full,
            Accum::Replace,
            lhs.as_ptr() as *const (),
            lhs.row_stride(),
            lhs.col_stride(),
            false,
            std::ptr::null(),
            0,
            rhs.as_ptr() as *const (),
            rhs.row_stride(),
            rhs.col_stride(),
            false,
            &raw const one as *const (),
            1,
        );
    }
}

/// This machine's rate (GFLOP/s) for the histogram's products done the plain way: tile
/// products (512 x 512, inner dimension `dim`) at `width`, one per task on all cores, the
/// best of four quarter-second windows. `N^2/2 * 2 * dim` flops at this rate is the
/// histogram's one-pass floor.
fn matmul_rate<T: faer::traits::ComplexField + Copy + Send + Sync + Into<f64> + 'static>(
    dim: usize,
    of: impl Fn(f64) -> T,
    width: Width,
) -> f64 {
    let t = 512;
    let one = of(1.0);
    let x = Mat::<T>::from_fn(2 * t, dim, |i, j| {
        of(((i * 31 + j * 17) % 101) as f64 / 101.0)
    });
    let tiles = 8 * rayon::current_num_threads();
    let round = || {
        (0..tiles).into_par_iter().for_each_init(
            || Mat::<T>::zeros(t, t),
            |g, i| {
                let (a, b) = (i % 2 * t, (i + 1) % 2 * t);
                let (lhs, rhs) = (x.as_ref().subrows(a, t), x.as_ref().subrows(b, t));
                match width {
                    #[cfg(target_arch = "x86_64")]
                    Width::Avx2 => avx2_product(g.as_mut(), lhs, rhs, one),
                    _ => matmul(
                        g.as_mut(),
                        Accum::Replace,
                        lhs,
                        rhs.transpose(),
                        one,
                        Par::Seq,
                    ),
                }
            },
        )
    };
    // The AVX2 product is checked against faer's before it is timed.
    if width == Width::Avx2 {
        #[cfg(target_arch = "x86_64")]
        {
            let (lhs, rhs) = (x.as_ref().subrows(0, t), x.as_ref().subrows(t, t));
            let mut ours = Mat::<T>::zeros(t, t);
            avx2_product(ours.as_mut(), lhs, rhs, one);
            let faers = lhs * rhs.transpose();
            let worst = (0..t * t)
                .map(|e| (ours[(e / t, e % t)].into() - faers[(e / t, e % t)].into()).abs())
                .fold(0.0, f64::max);
            assert!(
                worst <= 1e-4 * dim as f64,
                "the AVX2 product is off by {worst}"
            );
        }
    }
    round();
    // The best of four quarter-second windows: a slow spell of the VM in one window would
    // otherwise lower the floor's rate and flatter the ratio to it.
    (0..4)
        .map(|_| {
            let clock = Instant::now();
            let mut rounds = 0;
            while clock.elapsed().as_secs_f64() < 0.25 {
                round();
                rounds += 1;
            }
            (rounds * tiles) as f64 * (t * t * dim * 2) as f64 / clock.elapsed().as_secs_f64() / 1e9
        })
        .fold(0.0, f64::max)
}

/// SciPy reference (vertices, eigen s, end-to-end s) from the speed issue.
const SCIPY: [(usize, f64, f64); 3] = [
    (5_000, 0.29, 1.2),
    (20_000, 1.29, 5.4),
    (51_200, 3.59, 23.6),
];

fn mesh_for(spec: &str) -> wdd::mesh::Mesh {
    synth::benchmark_mesh(spec).unwrap_or_else(|| panic!("unknown mesh {spec:?}"))
}

/// Runs per mesh (the fastest is reported): `WDD_BENCH_REPS`, else 5 below 10k vertices (a
/// run takes a fifth of a second, so one stall of the shared VM is a large part of it), 3
/// below 100k (its speed wanders by 20-30 % from one second to the next) and 1 above.
fn reps(n: usize) -> usize {
    std::env::var("WDD_BENCH_REPS")
        .ok()
        .and_then(|r| r.parse().ok())
        .unwrap_or(match n {
            0..10_000 => 5,
            10_000..100_000 => 3,
            _ => 1,
        })
        .max(1)
}

/// Runs one mesh in this process and prints one table row.
fn one(spec: &str, sampled: bool, f32: bool, area: bool, kernel: KernelChoice) {
    let mesh = mesh_for(spec);
    let mut cfg = Config::default();
    cfg.histogram.kernel = kernel;
    if area {
        cfg.histogram.weights = wdd::histogram::PairWeights::Area;
    }
    if let Some(t) = std::env::var("WDD_BENCH_TILE")
        .ok()
        .and_then(|t| t.parse().ok())
    {
        cfg.histogram.tile = t;
    }
    if f32 {
        cfg.histogram.precision = wdd::histogram::Precision::F32;
    }
    if sampled {
        cfg.histogram.pairs = wdd::histogram::PairMode::Sampled {
            eps: 1e-3,
            alpha: 1e-3,
            seed: 0,
            // WDD_BENCH_RANGE=sample: the bins on the sample's extremes alone (no probes).
            range: match std::env::var("WDD_BENCH_RANGE").as_deref() {
                Ok("sample") => wdd::histogram::SampleRange::Sample,
                _ => wdd::histogram::SampleRange::Probes,
            },
        };
    }
    // Peak memory is the first run's (later runs start with what the allocator kept).
    let mut peak = f64::NAN;
    let mut ran = "-";
    let (tm, total, n_vertices, dims, sampled_pairs) = (0..reps(mesh.vertices.len()))
        .map(|r| {
            let t = Instant::now();
            let c = pipeline::compute(&mesh, &cfg, Timings::default()).expect("pipeline");
            let total = t.elapsed().as_secs_f64();
            ran = c.kernel.map_or("-", |k| k.name());
            let pairs = c.curve.stats.n_pairs as f64;
            if r == 0 {
                peak = peak_rss_mib();
            }
            (c.timings, total, c.n_vertices, c.weights.len(), pairs)
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .expect("at least one run");
    let n = n_vertices as f64;
    let dim = dims as f64;
    let pairs = if sampled {
        sampled_pairs
    } else {
        n * (n - 1.0) / 2.0
    };
    let tm = &tm;
    // The histogram's time over its own precision's floor, and over the single-precision
    // floor (what the certified f64 builds aim at).
    let (gflops, floor, floor32) = if sampled {
        ("-".to_string(), "-".to_string(), "-".to_string())
    } else {
        // An `avx2` run's floor is at AVX2's width even where faer would use AVX-512.
        let width = if ran == "avx2" {
            Width::Avx2
        } else {
            Width::Faer
        };
        let rate32 = matmul_rate(dims, |v| v as f32, width);
        let rate = if f32 {
            rate32
        } else {
            matmul_rate(dims, |v| v, width)
        };
        let over = |rate: f64| format!("{:.2}x", tm.histogram * rate * 1e9 / (pairs * 2.0 * dim));
        (
            format!("{:.1}", pairs * 2.0 * dim / tm.histogram / 1e9),
            over(rate),
            over(rate32),
        )
    };
    let reference = SCIPY
        .iter()
        .find(|(n, _, _)| spec.starts_with("torus") && *n == n_vertices && !sampled);
    let (re, rt) = reference.map_or(("-".to_string(), "-".to_string()), |(_, e, t)| {
        (
            format!("{:.2}x", e / tm.eigen),
            format!("{:.2}x", t / total),
        )
    });
    println!(
        "| {} {} | {} | {ran} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.0} | {:.2e} | {} | {floor} | {floor32} | {re} | {rt} |",
        spec.split(':').next().unwrap(),
        n_vertices,
        match (sampled, f32, area) {
            (true, _, false) => "sampled",
            (true, _, true) => "sampled area",
            // The exact area-weighted pass is f64 whatever the precision.
            (false, _, true) => "exact area",
            (false, true, false) => "exact f32",
            (false, false, false) => "exact",
        },
        tm.operators,
        tm.eigen,
        tm.embedding,
        tm.histogram,
        total,
        peak,
        pairs / tm.histogram,
        gflops
    );
}

fn main() {
    if let Ok(filter) = tracing_subscriber::EnvFilter::try_from_env("WDD_LOG") {
        tracing_subscriber::fmt()
            .with_env_filter(filter)
            .with_writer(std::io::stderr)
            .init();
    }
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with("--"))
        .collect();
    if let Ok(spec) = std::env::var("WDD_BENCH_ONE") {
        let (spec, kernel) = match spec.split_once('@') {
            Some((s, k)) => (s.to_string(), k.parse().expect("kernel")),
            None => (spec.clone(), KernelChoice::Auto),
        };
        let area = spec.ends_with(":area");
        let spec = spec.trim_end_matches(":area");
        let sampled = spec.ends_with(":sampled");
        let f32 = spec.ends_with(":f32");
        one(
            spec.trim_end_matches(":sampled").trim_end_matches(":f32"),
            sampled,
            f32,
            area,
            kernel,
        );
        return;
    }
    let runs: Vec<String> = if args.is_empty() {
        let builds: Vec<&str> = Kernel::ALL
            .into_iter()
            .filter(|k| k.available())
            .map(|k| k.name())
            .collect();
        let per_build = builds
            .iter()
            .flat_map(|k| [format!("torus:51200@{k}"), format!("torus:51200:f32@{k}")]);
        ["torus:5000", "torus:20000"]
            .into_iter()
            .map(String::from)
            .chain(per_build)
            .chain(
                [
                    "torus:51200:area",
                    "torus:200000",
                    "torus:200000:f32",
                    "torus:200000:sampled",
                    "sphere:5",
                    "sphere:6",
                ]
                .map(String::from),
            )
            .collect()
    } else {
        args
    };
    println!(
        "machine: {} cores, {}; k = 100, {} filter, f64 unless marked f32; fastest of 5 runs below 10k vertices, of 3 below 100k (WDD_BENCH_REPS)",
        std::thread::available_parallelism().map_or(0, |n| n.get()),
        std::fs::read_to_string("/proc/cpuinfo")
            .ok()
            .and_then(
                |s| s.lines().find(|l| l.starts_with("model name")).map(|l| l
                    .split(':')
                    .nth(1)
                    .unwrap_or("")
                    .trim()
                    .to_string())
            )
            .unwrap_or_default(),
        Config::default().embedding.filter.name()
    );
    println!("| mesh | pairs | kernel | operators s | eigen s | embed s | histogram s | total s | peak MiB | pairs/s | hist GFLOP/s | hist / floor | hist / f32 floor | eigen vs SciPy | total vs SciPy |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    let exe = std::env::current_exe().unwrap();
    for spec in runs {
        let status = Command::new(&exe)
            .env("WDD_BENCH_ONE", &spec)
            .status()
            .expect("spawn");
        assert!(status.success(), "{spec}");
    }
}
