//! The Chebyshev filter of the shift-invert operator that a band solve may build its
//! Krylov space with, and when it pays.

use crate::operator::LaplaceBeltrami;

/// A Chebyshev filter of the shift-invert operator: the Krylov space is built with
/// `p(C) = T_d(2C/a − I)` instead of `C = K⁻¹M`. Eigenvalues `θ = 1/(λ + σ)` of C below
/// `a` (λ above the window's edge `λ_a`) map into [−1, 1], those above grow like `T_d`, so
/// the relative gap at λ_k widens about d²-fold and the basis needs far fewer columns for
/// d applications of C each. Where orthogonalising and Rayleigh–Ritz cost more than solves
/// (small meshes, many pairs) that is a net gain. The eigenvectors are C's; the eigenvalues
/// are the vectors' Rayleigh quotients, as always.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Filter {
    pub(super) degree: usize,
    /// `1/(λ_a + σ)`: C's eigenvalue at the window's edge.
    pub(super) a: f64,
    /// λ_a: the pairs wanted must lie below it.
    pub(super) edge: f64,
}

/// The filter's degree: 3 measured best against 2 and 4 (k = 128 on 14k vertices: 0.64–0.70
/// s for 3, 0.68–0.95 s for 4, whose solves grow faster than its basis shrinks).
pub(super) const FILTER_DEGREE: usize = 3;

/// A filtered solve's block with a small factor: its basis is small, so a smaller block's
/// faster convergence per column pays while solving 4 columns per thread stays cheap
/// (k = 128 on 14k vertices, 0.6 M entries: 256 columns with blocks of 8, 352 with 16;
/// 0.60–0.73 against 0.61–0.82 s). With larger factors, which each 4-column group must
/// stream from memory again, 16 is faster (k = 300 on 41k vertices, 2.6 M entries: 4.6
/// against 4.9–5.3 s; on 163k, 13 M entries: 18.7 against 21.6–22.1 s).
pub(crate) const FILTER_BLOCK: usize = 8;

/// The factor size (entries) up to which a filtered solve uses [`FILTER_BLOCK`].
pub(super) const FILTER_SMALL_BLOCK_FACTOR: usize = 1_000_000;

/// The window's edge over Weyl's estimate of λ_k (`k·4π/area`, which the cotangent spectra
/// met within a few percent on the test shapes: 360 against 357.5 at k = 128 on PSB 161).
const FILTER_EDGE: f64 = 1.3;

/// The shift of a filtered solve over Weyl's λ_k. `T_d` at λ = 0 is
/// `T_d(2(λ_a + σ)/σ − 1)` times its value at the edge; at the natural shift (4π/area)
/// that is ~(2.6k)^d, and rounding at that scale broke the 1e-8 residuals (d = 4: 4.9e-7).
/// σ = λ_k/8 keeps it at T_3(21.8) ≈ 4e4 and costs the plain part of the gap little.
const FILTER_SHIFT: f64 = 0.125;

/// A filtered solve is chosen when `N·k ≥ FILTER_WORK_RATIO · nnz(factor)`: the work of
/// orthogonalising a column against a basis of ~3k grows with N·k, that of a solve with
/// the factor's size.
const FILTER_WORK_RATIO: f64 = 2.5;

impl Filter {
    /// The filter for the lowest k pairs on `op`, or None where plain shift-invert is the
    /// faster (few pairs for the factor's size) or Weyl's estimate is not to be trusted
    /// (k a large fraction of N, where the discrete spectrum leaves the continuous one).
    pub(crate) fn for_band(
        op: &LaplaceBeltrami,
        k: usize,
        factor_nnz: usize,
    ) -> Option<(Filter, f64)> {
        let n = op.n();
        if k < 16 || 40 * k > n || ((n * k) as f64) < FILTER_WORK_RATIO * factor_nnz as f64 {
            return None;
        }
        Some(Self::with_edge(op, k, FILTER_EDGE))
    }

    /// The filter with its edge at `edge_over_weyl` × Weyl's λ_k, and its shift.
    pub(crate) fn with_edge(op: &LaplaceBeltrami, k: usize, edge_over_weyl: f64) -> (Filter, f64) {
        let weyl = k as f64 * op.natural_shift();
        let sigma = FILTER_SHIFT * weyl;
        let edge = edge_over_weyl * weyl;
        let filter = Filter {
            degree: FILTER_DEGREE,
            a: 1.0 / (edge + sigma),
            edge,
        };
        (filter, sigma)
    }

    /// A bound on the relative residual of C's Ritz pair from that of the filtered pair
    /// (value p, residual norm `r`): with θ* the C-eigenvalue where p(θ*) = p, each
    /// component's |θ_j − θ*| is at most |p(θ_j) − p|/(p − 1)·θ* for θ_j in the damped range
    /// [0, a] and |p(θ_j) − p|·a/(2d²) above it (p′ ≥ 2d²/a there), and a < θ*. Infinite
    /// for p ≤ 1, inside the damped range: such a pair is not a wanted one.
    pub(super) fn relative_residual_bound(&self, p: f64, r: f64) -> f64 {
        if p <= 1.0 {
            return f64::INFINITY;
        }
        let d2 = (self.degree * self.degree) as f64;
        r * (1.0 / (p - 1.0)).max(1.0 / (2.0 * d2))
    }
}
