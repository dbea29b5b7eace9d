//! What every eigensolver takes and returns: the options, the pairs with their statistics
//! and the [`EigenSolver`] trait. Imports no solver, so every solver can stand on it.

use super::block::AdapterInfo;
use crate::error::{Error, Result};
use crate::operator::LaplaceBeltrami;
use crate::progress::Progress;
use faer::Mat;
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
    /// Spectrum slicing on the CPU backend (see [`crate::eigen::slicing`]).
    pub slicing: Slicing,
    /// Target pairs per slice (0: [`DEFAULT_SLICE_PAIRS`]).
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
            slicing: Slicing::Auto,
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
    /// The basis the solve would have taken where the memory here held fewer columns
    /// (`basis_size` is then what fitted; 0: not capped).
    #[serde(skip_serializing_if = "is_zero")]
    pub basis_wanted: usize,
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
    /// How many pairs took that step (the others were already within the tolerance).
    #[serde(skip_serializing_if = "is_zero")]
    pub polished_pairs: usize,
    /// Restarts a slice's band solve went on with k converged Ritz values because some lay
    /// outside its interval: an eigenvalue of its own had not yet emerged in the basis.
    #[serde(skip_serializing_if = "is_zero")]
    pub interval_restarts: usize,
    /// Slices solved side by side in a sliced solve (0 for one band); at 1 each is solved in
    /// the result's own free columns.
    #[serde(skip_serializing_if = "is_zero")]
    pub slices_at_once: usize,
    /// The slices of a sliced solve (empty for one band).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub slices: Vec<SliceStats>,
    /// What slicing did beyond the plan: slices repaired, or why it gave up for one band
    /// (absent when slicing was not tried).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub slicing: Option<SlicingReport>,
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

/// When to slice.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Slicing {
    /// Slice when k is large enough for it to pay (see [`crate::eigen::slicing`]).
    #[default]
    Auto,
    /// Always one band.
    Off,
    /// Slice whenever the mesh is large enough to hold two slices.
    On,
}

/// One slice of a sliced solve, for the JSON output.
#[derive(Clone, Debug, Default, Serialize)]
pub struct SliceStats {
    /// The centre c of the slice's shift-invert solve, `(L − cM)⁻¹M` (the first slice's is
    /// −σ: it is solved with the positive definite `L + σM`).
    pub shift: f64,
    /// The eigenvalues this slice owns: `(lo, hi]`.
    pub interval: [f64; 2],
    /// Eigenvalues below `lo` and below `hi`, from the inertia of `L − βM`.
    pub count_below: [usize; 2],
    /// Pairs returned by this slice (= the counts' difference, up to k).
    pub pairs: usize,
    /// Operator applications.
    pub operator_applications: usize,
    /// Columns of its Krylov basis.
    pub basis_size: usize,
    /// Whether its converged pairs needed the refining step (a step of inverse iteration)
    /// to reach the tolerance in f64.
    pub polished: bool,
    /// How many pairs took that step (the others were already within the tolerance).
    #[serde(skip_serializing_if = "is_zero")]
    pub polished_pairs: usize,
    /// Seconds: factorisation and solve.
    pub seconds: f64,
}

/// What a sliced solve had to do beyond its plan of slices, for the JSON output: a slice
/// that fails is repaired where it failed, and one band is the last resort.
#[derive(Clone, Debug, Default, Serialize)]
pub struct SlicingReport {
    /// Slices that did not deliver their counted pairs at first, and what mended them.
    pub repairs: Vec<SliceRepair>,
    /// Why the pairs came from one band instead of slices (None: they came from slices).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fallback: Option<String>,
}

/// One slice's repair.
#[derive(Clone, Debug, Default, Serialize)]
pub struct SliceRepair {
    /// The eigenvalue interval `(lo, hi]` that was repaired.
    pub interval: [f64; 2],
    /// Eigenvalues the inertia counts put in it.
    pub count: usize,
    /// What went wrong, e.g. "found 118 of 120 pairs in the interval".
    pub problem: String,
    /// What was done, e.g. "solved again with a basis sized for 180 pairs".
    pub action: String,
    /// Whether the repair delivered the interval's pairs.
    pub repaired: bool,
}

/// Pairs per slice when none is given: a basis of 3× this stays cheap to orthogonalise.
pub const DEFAULT_SLICE_PAIRS: usize = 100;
