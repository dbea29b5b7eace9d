//! Small dense symmetric eigenproblems: the projected (Rayleigh–Ritz) problems of every
//! solver.

use faer::{Mat, MatRef, Side};

/// Dense symmetric eigen-decomposition, eigenvalues descending (f64). faer's solver: 5× faster
/// than nalgebra's at the 900×900 Rayleigh–Ritz problems of k = 300.
pub(crate) fn sym_eig_desc(h: MatRef<'_, f64>) -> (Vec<f64>, Mat<f64>) {
    let m = h.nrows();
    let a = Mat::from_fn(m, m, |i, j| 0.5 * (h[(i, j)] + h[(j, i)]));
    let eig = a
        .self_adjoint_eigen(Side::Lower)
        .expect("symmetric eigen-decomposition of a finite matrix");
    let (s, u) = (eig.S(), eig.U());
    // faer returns ascending order.
    let values = (0..m).map(|j| s[m - 1 - j]).collect();
    let vectors = Mat::from_fn(m, m, |i, j| u[(i, m - 1 - j)]);
    (values, vectors)
}
