//! Stage 3: the lowest eigenpairs of `L φ = λ M φ`.
//!
//! Every backend returns the same [`Eigenpairs`]: ascending eigenvalues with λ₀ ≈ 0 at
//! index 0, M-orthonormal eigenvectors (φᵀMφ = I) as the columns of an N×k matrix, and for
//! each pair its relative residual `‖Lφ − λMφ‖ / (max(λ, λ₁)·‖Mφ‖)` evaluated in f64
//! ([`relative_residuals`]). Nothing downstream knows which backend ran.
//!
//! Backends:
//! - [`Backend::Cpu`]: shift-invert block Lanczos with thick restarts on a sparse Cholesky
//!   factor of `L + σM` (faer, fill-reducing ordering) — the fastest CPU path.
//! - [`Backend::Gpu`]: Chebyshev-filtered subspace iteration with its block kernels in WGSL
//!   on wgpu (f32), the Rayleigh–Ritz step on the CPU in f64, and a mixed-precision
//!   refinement that takes f32 vectors to residuals of about 1e-5–1e-6.
//! - [`Backend::CpuIterative`]: the same iteration with the CPU twins of the kernels — the
//!   like-for-like comparison for the GPU.
//!
//! Which to choose: `cpu` for anything that fits in memory and needs residuals below 1e-5
//! (it reaches 1e-8 and more); `gpu` where a GPU is at hand and its f32 accuracy (residual
//! ≈ 1e-5, eigenvalues to ≈ 1e-7 relative) is enough — the ADF and everything after it are.
//!
//! ```
//! use adf::eigen::{self, Backend};
//! use adf::operator::{LaplaceBeltrami, MassKind};
//! let op = LaplaceBeltrami::new(&adf::mesh::icosphere(4), MassKind::Lumped).unwrap();
//! let pairs = eigen::solve(&op, 9, Backend::Cpu, &Default::default(), &adf::progress::Progress::hidden()).unwrap();
//! // l = 0, 1, 2 on the unit sphere: 0, 2 (×3), 6 (×5).
//! assert!((pairs.values[3] - 2.0).abs() < 0.01 && (pairs.values[8] - 6.0).abs() < 0.02);
//! assert!(pairs.max_residual() <= 1e-8);
//! ```

//!
//! Layers, each importing only those below it: [`pairs`] (options, results, the
//! [`EigenSolver`] trait) and `base` (small dense helpers, the shifted factorisation and its
//! solves, block utilities, residual checks, threads and memory; dense solves of small
//! meshes); the band solvers `lanczos` (shift-invert block Lanczos, with its Chebyshev
//! filter) and `chfsi` (filtered subspace iteration on a [`block`] device); [`slicing`], which
//! runs band solves per slice of the spectrum; `direct`, the CPU backend's choice among
//! them; and this module, which makes a backend's solver. [`ShiftedSystem`] lends the
//! shifted factorisation to stages that solve with it (geodesics).

mod base;
pub mod block;
mod chfsi;
mod direct;
mod lanczos;
pub mod pairs;
pub mod slicing;
mod system;

pub use base::ledger::{MemoryLedger, with_memory_ledger};
pub use base::machine::{
    MachineInfo, limit_heap_retention, machine_info, memory_limit, parse_bytes, set_memory_limit,
};
pub(crate) use base::machine::{available_cores, par_map, with_threads};
pub use base::residual::relative_residuals;
pub use block::AdapterInfo;
pub use chfsi::{FilteredSubspace, ITERATIVE_TOLERANCE_FLOOR, spectral_upper_bound};
pub use lanczos::ShiftInvertLanczos;
pub use pairs::{
    Backend, EigenOptions, EigenSolver, Eigenpairs, IterativeStats, SliceRepair, SlicingReport,
    SolveStats,
};
pub use system::ShiftedSystem;

use crate::error::Result;
use crate::operator::LaplaceBeltrami;
use crate::progress::Progress;

/// Creates the solver of a backend for an operator.
pub fn solver<'a>(
    op: &'a LaplaceBeltrami,
    backend: Backend,
    options: &EigenOptions,
    progress: &Progress,
) -> Result<Box<dyn EigenSolver + 'a>> {
    match backend {
        Backend::Cpu => Ok(Box::new(ShiftInvertLanczos::new(
            op,
            options.clone(),
            progress,
        )?)),
        Backend::Gpu => {
            let tic = std::time::Instant::now();
            let config = block::gpu::GpuConfig {
                adapter: options.adapter.clone(),
                ..Default::default()
            }
            .with_fault_from_env()?;
            let dev = block::gpu::GpuDevice::new(&block::DeviceOperator::new(op)?, &config)?;
            Ok(iterative(op, dev, options, backend, tic))
        }
        Backend::CpuIterative => {
            let tic = std::time::Instant::now();
            let dop = block::DeviceOperator::new(op)?;
            let dev = block::cpu::CpuDevice::new(dop, block::MAX_PANEL, options.threads);
            Ok(iterative(op, dev, options, backend, tic))
        }
    }
}

/// The filtered subspace iteration on a device; `tic` started before the device was made.
fn iterative<'a, D: block::BlockDevice + 'a>(
    op: &'a LaplaceBeltrami,
    dev: D,
    options: &EigenOptions,
    backend: Backend,
    tic: std::time::Instant,
) -> Box<dyn EigenSolver + 'a> {
    let setup = tic.elapsed().as_secs_f64();
    Box::new(FilteredSubspace::new(
        op,
        dev,
        options.clone(),
        backend,
        setup,
    ))
}

/// The lowest `k` eigenpairs of `op` with the given backend.
pub fn solve(
    op: &LaplaceBeltrami,
    k: usize,
    backend: Backend,
    options: &EigenOptions,
    progress: &Progress,
) -> Result<Eigenpairs> {
    solver(op, backend, options, progress)?.solve(k, progress)
}
