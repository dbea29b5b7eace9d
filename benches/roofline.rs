//! `cargo bench --bench roofline [-- --level L] [-- --k K…]`
//!
//! Where the CPU eigensolver stands against this machine's limits, phase by phase. It
//! measures the machine (STREAM-triad bandwidth and a dense f64 GEMM rate, all cores), then
//! times each of the band solver's kernels on the shapes of a real solve (the icosphere of
//! level L, default 7 = 163,842 vertices; basis 3k+16 columns, blocks of 16):
//!
//! - **factor solves** (`(L + σM)⁻¹` on a block of 16 columns): they stream the factor's
//!   12 bytes per entry (f64 value, u32 row) twice, forward and back, once per 8
//!   interleaved columns; bound by bandwidth;
//! - **Gram–Schmidt products** `Vᵀ(MZ)` and `V·C` with V the basis (N × m) and Z a block:
//!   2·N·m·16 flops over 8·N·m bytes, 4 flops per byte;
//! - **restart** `V·S` (N × m by m × m): a GEMM with N·m·8 bytes for 2·N·m² flops.
//!
//! and prints, per kernel, the attained rate and its share of the limit (bandwidth or GEMM
//! rate). Then it runs the whole solve for each k and splits its seconds by phase, with the
//! time each phase would take at its kernel's measured rate and at the machine's limit,
//! so it says how far each phase is from its roof and how much of that is the kernel.
//! The phase models are coarse (Gram–Schmidt as two full-width products per block, one
//! restart product per restart); the kernel lines are measured exactly.
//!
//! Read the factor-solve line with the kernel's design in mind: every factor entry also
//! gathers one 64-byte row of the interleaved block at a scattered row index, so a solve
//! whose block (N × 8 × 8 bytes) outgrows the caches waits on latency, not bandwidth.

use adf::eigen::{self, Backend, EigenOptions, ShiftedSystem};
use adf::operator::{LaplaceBeltrami, MassKind};
use adf::progress::Progress;
use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, Par};
use std::time::Instant;

mod common;

/// Best of `reps` runs of `f`, seconds.
fn best(reps: usize, mut f: impl FnMut()) -> f64 {
    (0..reps)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min)
}

/// STREAM triad `a = b + s·c` over all cores, GB/s counting 24 bytes per element (as
/// STREAM does; the write-allocate of `a` makes the real traffic 32).
fn triad_bandwidth(cores: usize) -> f64 {
    let n = 1usize << 26; // 3 × 512 MiB: far beyond any cache
    let b = vec![1.0f64; n];
    let c = vec![2.0f64; n];
    let mut a = vec![0.0f64; n];
    let chunk = n.div_ceil(cores);
    let seconds = best(5, || {
        std::thread::scope(|s| {
            for ((a, b), c) in a
                .chunks_mut(chunk)
                .zip(b.chunks(chunk))
                .zip(c.chunks(chunk))
            {
                s.spawn(move || {
                    for i in 0..a.len() {
                        a[i] = b[i] + 3.0 * c[i];
                    }
                });
            }
        })
    });
    std::hint::black_box(&a);
    24.0 * n as f64 / seconds / 1e9
}

/// Dense f64 GEMM rate (faer, all cores), GFLOP/s.
fn gemm_rate() -> f64 {
    let n = 3072;
    let a = Mat::<f64>::from_fn(n, n, |i, j| ((i * 7 + j * 3) % 13) as f64);
    let b = a.clone();
    let mut c = Mat::<f64>::zeros(n, n);
    let seconds = best(4, || {
        matmul(
            c.as_mut(),
            Accum::Replace,
            a.as_ref(),
            b.as_ref(),
            1.0,
            Par::rayon(0),
        )
    });
    2.0 * (n as f64).powi(3) / seconds / 1e9
}

struct Roof {
    bandwidth: f64,
    gemm: f64,
}

/// One kernel's line: attained rate and share of its limit.
fn kernel_line(name: &str, seconds: f64, bytes: f64, flops: f64, roof: &Roof) -> (f64, f64) {
    let memory_bound = flops / bytes < roof.gemm / roof.bandwidth;
    let limit = (bytes / 1e9 / roof.bandwidth).max(flops / 1e9 / roof.gemm);
    println!(
        "  {name:<34} {:>9.2} ms {:>8.1} GB/s {:>8.1} GFLOP/s  {:>5.0}% of the {} roof",
        1e3 * seconds,
        bytes / seconds / 1e9,
        flops / seconds / 1e9,
        100.0 * limit / seconds,
        if memory_bound { "bandwidth" } else { "GEMM" }
    );
    (seconds, limit)
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let value = |flag: &str| {
        args.iter()
            .position(|a| a == flag)
            .and_then(|i| args.get(i + 1))
            .cloned()
    };
    let level: u32 = value("--level").map_or(7, |v| v.parse().expect("--level L"));
    let ks: Vec<usize> = {
        let given: Vec<usize> = args
            .windows(2)
            .filter(|w| w[0] == "--k")
            .map(|w| w[1].parse().expect("--k K"))
            .collect();
        if given.is_empty() {
            vec![100, 300]
        } else {
            given
        }
    };
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    println!("machine: {}", common::machine());
    let roof = Roof {
        bandwidth: triad_bandwidth(cores),
        gemm: gemm_rate(),
    };
    println!(
        "limits: STREAM triad {:.1} GB/s, dense GEMM {:.1} GFLOP/s (balance {:.1} flop/byte)",
        roof.bandwidth,
        roof.gemm,
        roof.gemm / roof.bandwidth
    );

    let op = LaplaceBeltrami::new(&adf::mesh::icosphere(level), MassKind::Lumped).unwrap();
    let n = op.n();
    let system = ShiftedSystem::factorise(&op, &[op.natural_shift()])
        .unwrap()
        .remove(0);
    let nnz = system.factor_nnz() as f64;
    println!(
        "\nicosphere level {level}: {n} vertices, factor {:.1} M entries ({:.0} per vertex)",
        nnz / 1e6,
        nnz / n as f64
    );
    for &k in &ks {
        let m = 3 * k + 16;
        println!("\nkernels at k = {k} (basis m = {m} columns, blocks of 16):");
        let mut x = Mat::<f64>::from_fn(n, 16, |i, j| ((i + 31 * j) % 17) as f64 - 8.0);
        let solve_s = best(3, || system.solve_in_place(x.as_mut()));
        // Two sweeps over the factor per group of 8 interleaved columns, plus the rows of
        // the block read and written in each.
        let solve_bytes = 2.0 * 12.0 * nnz * 2.0 + 2.0 * 2.0 * 8.0 * n as f64 * 16.0;
        let solve_flops = 2.0 * 2.0 * nnz * 16.0;
        let solve = kernel_line(
            "factor solves, 16 columns",
            solve_s,
            solve_bytes,
            solve_flops,
            &roof,
        );
        let v = Mat::<f64>::from_fn(n, m, |i, j| ((i * 5 + j) % 11) as f64);
        let z = Mat::<f64>::from_fn(n, 16, |i, j| ((i + j) % 7) as f64);
        let mut c = Mat::<f64>::zeros(m, 16);
        let project_s = best(3, || {
            matmul(
                c.as_mut(),
                Accum::Replace,
                v.transpose(),
                z.as_ref(),
                1.0,
                Par::rayon(0),
            )
        });
        let gs_bytes = 8.0 * n as f64 * (m + 16) as f64;
        let gs_flops = 2.0 * n as f64 * m as f64 * 16.0;
        let project = kernel_line("Gram–Schmidt Vᵀ(MZ)", project_s, gs_bytes, gs_flops, &roof);
        let kept = 2 * k;
        let s = Mat::<f64>::from_fn(m, kept, |i, j| if i == j { 1.0 } else { 0.0 });
        let mut out = Mat::<f64>::zeros(n, kept);
        let restart_s = best(2, || {
            matmul(
                out.as_mut(),
                Accum::Replace,
                v.as_ref(),
                s.as_ref(),
                1.0,
                Par::rayon(0),
            )
        });
        let restart = kernel_line(
            "restart V·S",
            restart_s,
            8.0 * n as f64 * (m + kept) as f64,
            2.0 * n as f64 * m as f64 * kept as f64,
            &roof,
        );
        drop((v, out));

        let t = Instant::now();
        let pairs = eigen::solve(
            &op,
            k,
            Backend::Cpu,
            &EigenOptions::default(),
            &Progress::hidden(),
        )
        .unwrap();
        let total = t.elapsed().as_secs_f64();
        let st = &pairs.stats;
        println!(
            "whole solve at k = {k}: {total:.2} s ({}; {} restarts, {} solves)",
            st.method, st.iterations, st.operator_applications
        );
        // Each phase: its seconds, the time its work takes at the kernel's measured rate,
        // and at the machine's limit. Factor solves: by count. Gram–Schmidt: its seconds
        // over the product probe's gives the work in probe units.
        let solves = st.operator_applications as f64 / 16.0;
        println!(
            "  {:<22} {:>8} {:>14} {:>14}",
            "phase", "seconds", "at kernel rate", "at the roof"
        );
        println!(
            "  {:<22} {:>8.2} {:>14.2} {:>14.2}",
            "factorisation",
            st.factor_seconds,
            f64::NAN,
            f64::NAN
        );
        println!(
            "  {:<22} {:>8.2} {:>14.2} {:>14.2}",
            "factor solves",
            st.apply_seconds,
            solves * solve.0,
            solves * solve.1
        );
        // Block CGS, twice, over a basis of average width ~m/2: per block of 16, about
        // four products of the probe's shape at half width (two passes × project and
        // subtract), i.e. two full-width probes. A filtered solve applies the operator
        // `degree` times per block it adds.
        let degree: f64 = st
            .method
            .split("degree ")
            .nth(1)
            .and_then(|r| r.split_whitespace().next())
            .and_then(|d| d.parse().ok())
            .unwrap_or(1.0);
        let blocks = st.operator_applications as f64 / 16.0 / degree;
        println!(
            "  {:<22} {:>8.2} {:>14.2} {:>14.2}",
            "orthogonalisation",
            st.orthogonalise_seconds,
            2.0 * blocks * project.0,
            2.0 * blocks * project.1
        );
        println!(
            "  {:<22} {:>8.2} {:>14.2} {:>14.2}",
            "Rayleigh–Ritz, restarts",
            st.rayleigh_ritz_seconds,
            st.iterations as f64 * restart.0,
            st.iterations as f64 * restart.1
        );
        println!(
            "  {:<22} {:>8.2} {:>14} {:>14}",
            "residual checks", st.residual_seconds, "-", "-"
        );
    }
}
