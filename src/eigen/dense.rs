//! Dense generalised eigen-solve for tiny meshes (N ≤ a few hundred), with nalgebra.

use super::{Eigenpairs, SolveStats, relative_residuals};
use crate::error::{Error, Result};
use crate::operator::{LaplaceBeltrami, Mass};
use faer::Mat;
use nalgebra::DMatrix;

/// All eigenpairs of `L φ = λ M φ` by reduction to a standard symmetric problem, the first k
/// returned. O(N³): only for small N.
pub(crate) fn solve(op: &LaplaceBeltrami, k: usize) -> Result<Eigenpairs> {
    let n = op.n();
    let l = DMatrix::from_fn(n, n, |i, j| op.stiffness.get(i, j));
    type BackTransform = Box<dyn Fn(&DMatrix<f64>) -> DMatrix<f64>>;
    let (b, back): (DMatrix<f64>, BackTransform) = match &op.mass {
        Mass::Lumped(d) => {
            let s: Vec<f64> = d.iter().map(|x| 1.0 / x.sqrt()).collect();
            let b = DMatrix::from_fn(n, n, |i, j| s[i] * l[(i, j)] * s[j]);
            (
                b,
                Box::new(move |u: &DMatrix<f64>| {
                    DMatrix::from_fn(n, u.ncols(), |i, j| s[i] * u[(i, j)])
                }),
            )
        }
        Mass::Fem(m) => {
            let md = DMatrix::from_fn(n, n, |i, j| m.get(i, j));
            let c = nalgebra::Cholesky::new(md).ok_or_else(|| {
                Error::Numerical("the FEM mass matrix is not positive definite".into())
            })?;
            let lo = c.l();
            // B = C⁻¹ L C⁻ᵀ, using L = Lᵀ.
            let x = lo.solve_lower_triangular(&l).unwrap();
            let b = lo.solve_lower_triangular(&x.transpose()).unwrap();
            let lt = lo.transpose();
            (
                b,
                Box::new(move |u: &DMatrix<f64>| lt.solve_upper_triangular(u).unwrap()),
            )
        }
    };
    let b = (&b + b.transpose()) * 0.5;
    let eig = nalgebra::SymmetricEigen::new(b);
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &c| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[c]));
    let u = DMatrix::from_fn(n, k, |i, j| eig.eigenvectors[(i, order[j])]);
    let phi = back(&u);
    let values: Vec<f64> = order[..k].iter().map(|&i| eig.eigenvalues[i]).collect();
    let vectors = Mat::from_fn(n, k, |i, j| phi[(i, j)]);
    let residuals = relative_residuals(op, &values, vectors.as_ref());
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
