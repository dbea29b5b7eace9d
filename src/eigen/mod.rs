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

pub mod block;
mod chfsi;
mod dense;
mod lanczos;
mod ortho;
pub mod slicing;
mod team;
mod trisolve;

pub use block::AdapterInfo;
pub use chfsi::{FilteredSubspace, ITERATIVE_TOLERANCE_FLOOR, spectral_upper_bound};
pub use lanczos::ShiftInvertLanczos;

use crate::error::{Error, Result};
use crate::operator::{LaplaceBeltrami, Mass, STIFFNESS_COLUMNS};
use crate::progress::Progress;
use faer::prelude::*;
use faer::{Mat, MatMut, MatRef};
use serde::Serialize;

/// Which implementation computes the eigenpairs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Backend {
    /// Shift-invert block Lanczos on a sparse Cholesky factorisation (CPU, f64).
    #[default]
    Cpu,
    /// Chebyshev-filtered subspace iteration, block kernels in WGSL on wgpu (f32).
    Gpu,
    /// The GPU's algorithm with the CPU twins of its kernels.
    CpuIterative,
}

impl Backend {
    /// The name used on the command line and in JSON.
    pub fn name(self) -> &'static str {
        match self {
            Backend::Cpu => "cpu",
            Backend::Gpu => "gpu",
            Backend::CpuIterative => "cpu-iterative",
        }
    }
}

/// Solver settings shared by all backends.
#[derive(Clone, Debug, Serialize)]
pub struct EigenOptions {
    /// Target relative residual for every returned pair.
    pub tolerance: f64,
    /// Block size of the Krylov method.
    pub block_size: usize,
    /// Seed of the random start block (results are reproducible for a given seed).
    pub seed: u64,
    /// Upper bound on restarts before giving up.
    pub max_restarts: usize,
    /// Threads for dense block products (0: all cores). Triangular solves run on one thread,
    /// which measured faster here.
    pub threads: usize,
    /// GPU adapter to use: the first whose name contains this (else `ADF_ADAPTER`, else the
    /// default high-performance adapter).
    pub adapter: Option<String>,
    /// Spectrum slicing on the CPU backend (see [`slicing`]).
    pub slicing: slicing::Slicing,
    /// Target pairs per slice (0: [`slicing::DEFAULT_SLICE_PAIRS`]).
    pub slice_pairs: usize,
    /// Slice boundaries above the first band, instead of Weyl's law (for tests).
    pub slice_boundaries: Vec<f64>,
}

impl Default for EigenOptions {
    fn default() -> Self {
        EigenOptions {
            tolerance: 1e-8,
            block_size: 16,
            seed: 0x05ee_dadf,
            max_restarts: 200,
            threads: 0,
            adapter: None,
            slicing: slicing::Slicing::Auto,
            slice_pairs: 0,
            slice_boundaries: Vec::new(),
        }
    }
}

/// Where time went and how much work a solve took.
#[derive(Clone, Debug, Default, Serialize)]
pub struct SolveStats {
    /// The backend that ran.
    pub backend: String,
    /// The algorithm, e.g. "shift-invert block Lanczos" or "dense" for tiny meshes.
    pub method: String,
    /// The shift σ of `L + σM`.
    pub shift: f64,
    /// Restart cycles (outer iterations).
    pub iterations: usize,
    /// Applications of the (shifted inverse) operator to single vectors.
    pub operator_applications: usize,
    /// Largest Krylov basis used.
    pub basis_size: usize,
    /// Seconds in the factorisation of `L + σM`.
    pub factor_seconds: f64,
    /// Seconds applying the operator (solves and mass products).
    pub apply_seconds: f64,
    /// Seconds orthogonalising.
    pub orthogonalise_seconds: f64,
    /// Seconds in the small dense Rayleigh–Ritz problems and restarts.
    pub rayleigh_ritz_seconds: f64,
    /// Seconds checking residuals in f64.
    pub residual_seconds: f64,
    /// Non-zeros of the Cholesky factor.
    pub factor_nnz: usize,
    /// Whether a final refined inverse-iteration step was needed to meet the tolerance.
    pub polished: bool,
    /// Slices solved side by side in a sliced solve (0 for one band); at 1 each is solved in
    /// the result's own free columns.
    #[serde(skip_serializing_if = "is_zero")]
    pub slices_at_once: usize,
    /// The slices of a sliced solve (empty for one band).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub slices: Vec<slicing::SliceStats>,
    /// Details of the iterative (gpu / cpu-iterative) backends.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub iterative: Option<IterativeStats>,
}

fn is_zero(x: &usize) -> bool {
    *x == 0
}

/// What the iterative backends add to [`SolveStats`].
#[derive(Clone, Debug, Default, Serialize)]
pub struct IterativeStats {
    /// What ran the kernels.
    pub adapter: AdapterInfo,
    /// Seconds creating the device and uploading the operator.
    pub upload_seconds: f64,
    /// Seconds in the filtered iterations (filters, orthonormalisation, Rayleigh–Ritz).
    pub iterate_seconds: f64,
    /// Seconds in the mixed-precision refinement (readback included).
    pub refine_seconds: f64,
    /// Seconds copying eigenvectors back to the host.
    pub readback_seconds: f64,
    /// Upper bound of the spectrum used by the filters.
    pub spectral_upper_bound: f64,
    /// Columns per panel (one storage binding each).
    pub panel_width: usize,
    /// Device memory held, bytes.
    pub device_bytes: u64,
    /// Residual target actually used (the request, raised to the f32 floor).
    pub target_residual: f64,
    /// Polynomial degree of the refinement per panel.
    pub refine_degrees: Vec<usize>,
}

/// The lowest k eigenpairs of `L φ = λ M φ`.
#[derive(Clone, Debug)]
pub struct Eigenpairs {
    /// Eigenvalues, ascending.
    pub values: Vec<f64>,
    /// N×k, column j is φ_j, M-orthonormal.
    pub vectors: Mat<f64>,
    /// Relative residual of each pair (see the module docs).
    pub residuals: Vec<f64>,
    /// How the solve went.
    pub stats: SolveStats,
}

impl Eigenpairs {
    /// Number of pairs.
    pub fn len(&self) -> usize {
        self.values.len()
    }

    /// True when no pair was computed.
    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }

    /// The largest relative residual.
    pub fn max_residual(&self) -> f64 {
        self.residuals.iter().cloned().fold(0.0, f64::max)
    }

    /// λ₁, the first non-zero eigenvalue (the ADF's time scale).
    pub fn lambda1(&self) -> Option<f64> {
        self.values.get(1).copied()
    }
}

/// A solver that can be asked repeatedly for more pairs, reusing its set-up (factorisation).
pub trait EigenSolver {
    /// The lowest `k` eigenpairs.
    fn solve(&mut self, k: usize, progress: &Progress) -> Result<Eigenpairs>;
}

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

pub(crate) fn check_k(op: &LaplaceBeltrami, k: usize) -> Result<()> {
    if k == 0 {
        return Err(Error::InvalidRequest("k must be at least 1".into()));
    }
    if k > op.n() {
        return Err(Error::TooSmall(format!(
            "asked for {k} eigenpairs but the mesh has only {} vertices (at most {} are possible)",
            op.n(),
            op.n()
        )));
    }
    Ok(())
}

/// faer's parallelism for a thread count (0: all cores).
pub(crate) fn parallelism(threads: usize) -> faer::Par {
    match threads {
        1 => faer::Par::Seq,
        0 => faer::Par::rayon(available_cores()),
        t => faer::Par::rayon(t),
    }
}

/// The cores available to this process: the default thread count (`--threads 0`).
/// Refuses a solve whose working set (`bytes`, estimated) exceeds the memory this machine
/// has available (Linux `MemAvailable`; unchecked elsewhere), before anything is allocated:
/// an allocation that large would abort the process instead of giving an error.
/// [`check_memory`] for a solve of `k` pairs on `n` vertices: dense (the matrix, its
/// eigenvectors and workspace, 24·n² bytes) or iterative with `columns` f64 vectors of n.
pub(crate) fn check_solve_memory(n: usize, k: usize, dense: bool, columns: usize) -> Result<()> {
    let bytes = if dense {
        3.0 * 8.0 * (n as f64).powi(2)
    } else {
        8.0 * n as f64 * columns as f64
    };
    check_memory(bytes, &format!("k = {k} on {n} vertices"))
}

fn check_memory(bytes: f64, what: &str) -> Result<()> {
    let available = std::fs::read_to_string("/proc/meminfo").ok().and_then(|s| {
        let line = s.lines().find(|l| l.starts_with("MemAvailable:"))?;
        line.split_whitespace().nth(1)?.parse::<f64>().ok()
    });
    match available {
        Some(kb) if bytes > kb * 1024.0 => Err(Error::OutOfMemory(format!(
            "{what} needs about {:.1} GB of memory but {:.1} GB are available; ask for fewer \
             eigenpairs (for the ADF: a larger t)",
            bytes / 1e9,
            kb * 1024.0 / 1e9
        ))),
        _ => Ok(()),
    }
}

pub(crate) fn available_cores() -> usize {
    let cores = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    match THREAD_LIMIT.with(|l| l.get()) {
        0 => cores,
        limit => limit.min(cores),
    }
}

thread_local! {
    /// Threads the column-parallel helpers may use on this thread (0: all cores).
    static THREAD_LIMIT: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
}

/// Runs `f` with the solver's own helper threads capped at `threads` (0: all cores), so that
/// `threads = 1` means one core (dataset pipelines run one solve per core). Every solver's
/// `solve` applies its options' cap this way.
pub(crate) fn with_threads<T>(threads: usize, f: impl FnOnce() -> T) -> T {
    let old = THREAD_LIMIT.with(|l| l.replace(threads));
    let out = f();
    THREAD_LIMIT.with(|l| l.set(old));
    out
}

/// Splits the columns of `m` into `parts` contiguous groups of near-equal size, each with
/// the index of its first column.
pub(crate) fn split_columns(m: MatMut<'_, f64>, parts: usize) -> Vec<(usize, MatMut<'_, f64>)> {
    let (k, parts) = (m.ncols(), parts.max(1));
    let mut out = Vec::with_capacity(parts);
    let (mut rest, mut start) = (m, 0);
    for t in 0..parts {
        let cols = (k - start) / (parts - t);
        let (part, tail) = rest.split_at_col_mut(cols);
        out.push((start, part));
        rest = tail;
        start += cols;
    }
    out
}

/// Splits the rows of `m` into `parts` contiguous pieces of near-equal height, each with the
/// index of its first row (the column split of the transpose).
pub(crate) fn split_rows(m: MatMut<'_, f64>, parts: usize) -> Vec<(usize, MatMut<'_, f64>)> {
    split_columns(m.transpose_mut(), parts)
        .into_iter()
        .map(|(start, piece)| (start, piece.transpose_mut()))
        .collect()
}

/// `f(item)` for every item of a slice, items split over the available cores, in order.
pub(crate) fn par_map<I: Sync, T: Send>(items: &[I], f: impl Fn(&I) -> T + Sync) -> Vec<T> {
    let k = items.len();
    let per = k.div_ceil(available_cores().min(k).max(1)).max(1);
    std::thread::scope(|scope| {
        let handles: Vec<_> = items
            .chunks(per)
            .map(|chunk| {
                let f = &f;
                scope.spawn(move || chunk.iter().map(f).collect::<Vec<T>>())
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().expect("worker"))
            .collect()
    })
}

/// `f(x_j, out_j)` for every column pair, split over the available cores.
pub(crate) fn par_columns_mut(
    x: MatRef<'_, f64>,
    out: MatMut<'_, f64>,
    f: impl Fn(&[f64], &mut [f64]) + Sync,
) {
    let parts = split_columns(out, available_cores().min(x.ncols()));
    std::thread::scope(|scope| {
        for (start, mut part) in parts {
            let f = &f;
            scope.spawn(move || {
                for j in 0..part.ncols() {
                    let xc = x.col(start + j).try_as_col_major().unwrap().as_slice();
                    f(
                        xc,
                        part.rb_mut()
                            .col_mut(j)
                            .try_as_col_major_mut()
                            .unwrap()
                            .as_slice_mut(),
                    );
                }
            });
        }
    });
}

/// `out = L x` for a block of columns (edge-difference form): groups of
/// [`STIFFNESS_COLUMNS`] share one pass over L, groups in parallel.
pub(crate) fn stiffness_apply(op: &LaplaceBeltrami, x: MatRef<'_, f64>, out: MatMut<'_, f64>) {
    let k = x.ncols();
    let groups = k.div_ceil(STIFFNESS_COLUMNS);
    let threads = available_cores().min(groups).max(1);
    // Whole groups per thread.
    let per = groups.div_ceil(threads) * STIFFNESS_COLUMNS;
    let mut parts = Vec::new();
    let mut rest = out;
    let mut start = 0;
    while start < k {
        let width = per.min(k - start);
        let (part, tail) = rest.split_at_col_mut(width);
        parts.push((start, part));
        rest = tail;
        start += width;
    }
    std::thread::scope(|scope| {
        for (start, part) in parts {
            scope.spawn(move || stiffness_apply_seq(op, x.subcols(start, part.ncols()), part));
        }
    });
}

/// [`stiffness_apply`] on the calling thread.
fn stiffness_apply_seq(op: &LaplaceBeltrami, x: MatRef<'_, f64>, mut out: MatMut<'_, f64>) {
    let k = x.ncols();
    for g in (0..k).step_by(STIFFNESS_COLUMNS) {
        let w = STIFFNESS_COLUMNS.min(k - g);
        let xs: Vec<&[f64]> = (g..g + w).map(|j| column(x, j)).collect();
        let group = out.rb_mut().subcols_mut(g, w);
        let mut ys: Vec<&mut [f64]> = split_columns(group, w)
            .into_iter()
            .map(|(_, c)| c.col_mut(0).try_as_col_major_mut().unwrap().as_slice_mut())
            .collect();
        op.apply_stiffness_columns(&xs, &mut ys);
    }
}

/// A column of a column-major matrix as a slice.
fn column<'a>(x: MatRef<'a, f64>, j: usize) -> &'a [f64] {
    x.col(j).try_as_col_major().unwrap().as_slice()
}

/// Fixes glibc's mmap threshold at its initial 128 KiB. glibc otherwise raises it each time a
/// large block is freed, after which freed factor and basis memory stays in the process's
/// heap: about 0.3 GB of a sliced k = 1000 solve's peak on 163k vertices (measured with
/// `MALLOC_MMAP_THRESHOLD_`). Process-wide, so the `adf` binary calls it at start; a library user may too (or
/// set `MALLOC_MMAP_THRESHOLD_=131072`). No-op off glibc.
pub fn limit_heap_retention() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only changes allocator parameters; called before any other thread
    // allocates in the binary, and harmless later.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 128 * 1024);
        libc::mallopt(libc::M_TRIM_THRESHOLD, 128 * 1024);
    }
}

/// Rayleigh quotients `λ_j = φ_jᵀLφ_j / φ_jᵀMφ_j` and [`relative_residuals`] at them, in
/// f64, from one product with L and M per column (the two separately take two).
pub(crate) fn rayleigh_quotients_and_residuals(
    op: &LaplaceBeltrami,
    vectors: MatRef<'_, f64>,
) -> (Vec<f64>, Vec<f64>) {
    rayleigh_quotients_and_residuals_above(op, vectors, None)
}

/// [`rayleigh_quotients_and_residuals`] with the residuals' floor λ₁ given (`None`: the
/// second value, as there): columns that are part of a larger set of pairs, whose λ₁ is
/// not among them, are scaled as the whole set's are.
pub(crate) fn rayleigh_quotients_and_residuals_above(
    op: &LaplaceBeltrami,
    vectors: MatRef<'_, f64>,
    lambda1: Option<f64>,
) -> (Vec<f64>, Vec<f64>) {
    let parts = residual_parts(op, vectors);
    let values: Vec<f64> = parts.iter().map(|p| p[0]).collect();
    let floor = lambda1.unwrap_or_else(|| second_value(&values));
    let residuals = parts.iter().map(|&p| scaled_residual(p, floor)).collect();
    (values, residuals)
}

/// `[λ, ‖Lx − λMx‖₂, ‖Mx‖₂]` for every column, at its Rayleigh quotient λ: groups of
/// [`STIFFNESS_COLUMNS`] columns share one pass over L (a residual check of 1000 columns on
/// 163k vertices read L 1000 times, 2 s), groups in parallel.
pub(crate) fn residual_parts(op: &LaplaceBeltrami, vectors: MatRef<'_, f64>) -> Vec<[f64; 3]> {
    residual_parts_at(op, vectors, None)
}

/// [`residual_parts`] at the given values (`None`: at the Rayleigh quotients). Each thread
/// takes a contiguous run of groups with one `Lx` buffer of its own; a lumped mass is
/// applied on the fly.
fn residual_parts_at(
    op: &LaplaceBeltrami,
    vectors: MatRef<'_, f64>,
    values: Option<&[f64]>,
) -> Vec<[f64; 3]> {
    let (n, k) = (vectors.nrows(), vectors.ncols());
    let groups = k.div_ceil(STIFFNESS_COLUMNS);
    let threads = available_cores().min(groups).max(1);
    let runs: Vec<std::ops::Range<usize>> = (0..threads)
        .map(|t| groups * t / threads..groups * (t + 1) / threads)
        .collect();
    let per_run = par_map(&runs, |run| {
        let mut lx = Mat::<f64>::zeros(n, STIFFNESS_COLUMNS);
        let mut mx = match op.mass {
            Mass::Lumped(_) => Vec::new(),
            Mass::Fem(_) => vec![0.0; n],
        };
        let mut parts = Vec::new();
        for group in run.clone() {
            let g = group * STIFFNESS_COLUMNS;
            let w = STIFFNESS_COLUMNS.min(k - g);
            let x = vectors.subcols(g, w);
            stiffness_apply_seq(op, x, lx.as_mut().subcols_mut(0, w));
            for c in 0..w {
                let (xc, lxc) = (column(x, c), column(lx.as_ref(), c));
                let lambda = values.map(|v| v[g + c]);
                parts.push(match &op.mass {
                    Mass::Lumped(d) => residual_norms_lumped(xc, lxc, d, lambda),
                    Mass::Fem(_) => {
                        op.mass.apply(xc, &mut mx);
                        match lambda {
                            Some(lambda) => residual_norms_at(lambda, lxc, &mx),
                            None => residual_norms_from(xc, lxc, &mx),
                        }
                    }
                });
            }
        }
        parts
    });
    per_run.into_iter().flatten().collect()
}

/// `[λ, ‖Lx − λMx‖₂, ‖Mx‖₂]` with a diagonal mass `d`, `Mx` formed on the fly (as
/// [`Mass::apply`] forms it), at λ or the Rayleigh quotient.
fn residual_norms_lumped(x: &[f64], lx: &[f64], d: &[f64], lambda: Option<f64>) -> [f64; 3] {
    let lambda = lambda.unwrap_or_else(|| {
        let (mut xlx, mut xmx) = (0.0, 0.0);
        for i in 0..x.len() {
            xlx += x[i] * lx[i];
            xmx += x[i] * (d[i] * x[i]);
        }
        xlx / xmx
    });
    let (mut r2, mut m2) = (0.0, 0.0);
    for i in 0..x.len() {
        let mx = d[i] * x[i];
        let r = lx[i] - lambda * mx;
        r2 += r * r;
        m2 += mx * mx;
    }
    [lambda, r2.sqrt(), m2.sqrt()]
}

/// `[λ, ‖Lx − λMx‖₂, ‖Mx‖₂]` from the products `Lx` and `Mx`, at the Rayleigh quotient.
fn residual_norms_from(x: &[f64], lx: &[f64], mx: &[f64]) -> [f64; 3] {
    let xlx: f64 = x.iter().zip(lx).map(|(a, b)| a * b).sum();
    let xmx: f64 = x.iter().zip(mx).map(|(a, b)| a * b).sum();
    residual_norms_at(xlx / xmx, lx, mx)
}

/// `[λ, ‖Lx − λMx‖₂, ‖Mx‖₂]` from the products `Lx` and `Mx`, at λ.
fn residual_norms_at(lambda: f64, lx: &[f64], mx: &[f64]) -> [f64; 3] {
    let n = lx.len();
    let (mut r2, mut m2) = (0.0, 0.0);
    for i in 0..n {
        let r = lx[i] - lambda * mx[i];
        r2 += r * r;
        m2 += mx[i] * mx[i];
    }
    [lambda, r2.sqrt(), m2.sqrt()]
}

/// `[λ, ‖r‖, ‖Mx‖] ↦ ‖r‖ / (max(λ, λ₁)·‖Mx‖)`, with λ₁ the second of `values` (or the first
/// when there is one); the max keeps λ₀ ≈ 0 from dividing by zero.
fn residual_scale(values: &[f64]) -> impl Fn([f64; 3]) -> f64 + use<> {
    let lambda1 = second_value(values);
    move |p| scaled_residual(p, lambda1)
}

/// |λ₁| as [`residual_scale`] takes it: the second value, or the first when there is one.
pub(crate) fn second_value(values: &[f64]) -> f64 {
    values
        .get(1)
        .or(values.first())
        .copied()
        .unwrap_or(0.0)
        .abs()
}

pub(crate) fn scaled_residual([lambda, r, m]: [f64; 3], lambda1: f64) -> f64 {
    r / (lambda.abs().max(lambda1).max(f64::MIN_POSITIVE) * m)
}

/// `‖Lφ_j − λ_j Mφ_j‖₂ / (max(λ_j, λ₁)·‖Mφ_j‖₂)` for every column, in f64. λ₁ is taken as
/// the second value (or the first when k = 1); the max keeps λ₀ ≈ 0 from dividing by zero.
pub fn relative_residuals(
    op: &LaplaceBeltrami,
    values: &[f64],
    vectors: MatRef<'_, f64>,
) -> Vec<f64> {
    let scale = residual_scale(values);
    residual_parts_at(op, vectors.subcols(0, values.len()), Some(values))
        .into_iter()
        .map(scale)
        .collect()
}
