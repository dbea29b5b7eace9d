//! Dense generalised eigen-solve for small meshes (or k close to N), with faer: the floor
//! every iterative solver hands such requests to, and when it does.

use super::columns::sorted_pairs;
use super::residual::rayleigh_quotients_and_residuals;
use crate::eigen::pairs::{Eigenpairs, SolveStats};
use crate::error::{Error, Result};
use crate::operator::{LaplaceBeltrami, Mass};
use faer::linalg::triangular_solve::{
    solve_lower_triangular_in_place, solve_upper_triangular_in_place,
};
use faer::{Mat, Par, Side};

/// Meshes up to this size go to a dense solver (no factorisation is made for them).
pub(crate) const DENSE_MAX_VERTICES: usize = 400;

/// Meshes this small, or requests this close to N, go to a dense solver: a Krylov basis
/// would be a large fraction of the space anyway.
pub(crate) fn use_dense(n: usize, basis: usize) -> bool {
    n <= DENSE_MAX_VERTICES || 2 * basis > n
}

/// All eigenpairs of `L φ = λ M φ` by reduction to a standard symmetric problem, the first k
/// returned. O(N³): only for small N.
pub(crate) fn solve(op: &LaplaceBeltrami, k: usize) -> Result<Eigenpairs> {
    let n = op.n();
    let l = Mat::from_fn(n, n, |i, j| op.stiffness.get(i, j));
    let vectors_of = |b: Mat<f64>| -> Result<Mat<f64>> {
        let b = Mat::from_fn(n, n, |i, j| 0.5 * (b[(i, j)] + b[(j, i)]));
        let eig = b
            .self_adjoint_eigen(Side::Lower)
            .map_err(|e| Error::Numerical(format!("dense eigen-solve failed: {e:?}")))?;
        // faer returns ascending eigenvalues.
        Ok(eig.U().subcols(0, k).to_owned())
    };
    let vectors = match &op.mass {
        Mass::Lumped(d) => {
            let s: Vec<f64> = d.iter().map(|x| 1.0 / x.sqrt()).collect();
            let u = vectors_of(Mat::from_fn(n, n, |i, j| s[i] * l[(i, j)] * s[j]))?;
            Mat::from_fn(n, k, |i, j| s[i] * u[(i, j)])
        }
        Mass::Fem(m) => {
            let md = Mat::from_fn(n, n, |i, j| m.get(i, j));
            let c = md.llt(Side::Lower).map_err(|_| {
                Error::Numerical("the FEM mass matrix is not positive definite".into())
            })?;
            let lo = c.L();
            // B = C⁻¹ L C⁻ᵀ (L symmetric), eigenvectors φ = C⁻ᵀ u.
            let mut x = l.clone();
            solve_lower_triangular_in_place(lo, x.as_mut(), Par::Seq);
            let mut b = x.transpose().to_owned();
            solve_lower_triangular_in_place(lo, b.as_mut(), Par::Seq);
            let mut u = vectors_of(b)?;
            solve_upper_triangular_in_place(lo.transpose(), u.as_mut(), Par::Seq);
            u
        }
    };
    // Rayleigh quotients in f64 (L in edge-difference form), as for the iterative path.
    let (values, residuals) = rayleigh_quotients_and_residuals(op, vectors.as_ref());
    let (values, vectors, residuals) = sorted_pairs(values, vectors, residuals);
    Ok(Eigenpairs {
        values,
        vectors,
        residuals,
        stats: SolveStats {
            backend: "cpu".into(),
            method: "dense (small mesh)".into(),
            ..Default::default()
        },
    })
}
