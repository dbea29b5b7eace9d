//! The refining step of a band solve: one step of inverse iteration with iterative
//! refinement of the solves on the pairs whose f64 residual the factor's rounding left above
//! the tolerance, then Rayleigh–Ritz over all pairs, in the basis' own free columns.

use super::ShiftInvertLanczos;
use crate::eigen::base::columns::{mass_apply, restart_in_place};
use crate::eigen::base::machine::par_columns_mut;
use crate::eigen::base::residual::{
    rayleigh_quotients_and_residuals_in, residual_scratch_columns, stiffness_apply,
};
use crate::eigen::base::small_eigen::sym_eig_desc;
use faer::prelude::*;
use faer::{Mat, MatMut, MatRef};

/// A pair whose residual is above this share of the tolerance takes the polish step: the
/// margin keeps one just below it from being left just above it by the Rayleigh–Ritz over
/// all pairs, which mixes it with the refined ones in a cluster.
pub(super) const POLISH_ABOVE: f64 = 0.5;

/// `xᵀ A x` for the operator `apply(x_c, out) : out = A x_c`, a chunk of `scratch`'s width
/// of columns at a time.
fn chunked_gram(
    x: MatRef<'_, f64>,
    mut scratch: MatMut<'_, f64>,
    apply: impl Fn(MatRef<'_, f64>, MatMut<'_, f64>),
) -> Mat<f64> {
    let k = x.ncols();
    let width = scratch.ncols().min(k);
    let mut g = Mat::<f64>::zeros(k, k);
    for c0 in (0..k).step_by(width) {
        let c = width.min(k - c0);
        let mut out = scratch.rb_mut().subcols_mut(0, c);
        apply(x.subcols(c0, c), out.rb_mut());
        let block = x.transpose() * out.rb();
        g.as_mut().subcols_mut(c0, c).copy_from(&block);
    }
    // Symmetric up to rounding: its mean with its transpose.
    Mat::from_fn(k, k, |i, j| 0.5 * (g[(i, j)] + g[(j, i)]))
}

impl ShiftInvertLanczos<'_> {
    /// One step of inverse iteration with iterative refinement of the solves on the columns
    /// `rough` of the first k of `v`, then Rayleigh–Ritz over all k, in place. The refined
    /// vectors take the next `rough.len()` columns and the rest of `v` is scratch for
    /// products taken a chunk of columns at a time, so a basis of 2k + b columns (a large
    /// mesh's) needs no memory beside it.
    pub(super) fn polish(
        &self,
        v: MatMut<'_, f64>,
        k: usize,
        rough: &[usize],
    ) -> (Vec<f64>, Vec<f64>) {
        let (y, rest) = v.split_at_col_mut(k);
        let need = rough.len() + self.block_size().min(k).max(residual_scratch_columns(k));
        if rest.ncols() >= need {
            self.polish_with(y, rough, rest)
        } else {
            // A slice's smaller basis: scratch of its own.
            let mut own = Mat::<f64>::zeros(y.nrows(), need);
            self.polish_with(y, rough, own.as_mut())
        }
    }

    fn polish_with(
        &self,
        mut y: MatMut<'_, f64>,
        rough: &[usize],
        mut scratch: MatMut<'_, f64>,
    ) -> (Vec<f64>, Vec<f64>) {
        let k = y.ncols();
        let sigma = self.sigma;
        let op = self.op;
        {
            let (mut x, mut work) = scratch.rb_mut().split_at_col_mut(rough.len());
            for (c, &j) in rough.iter().enumerate() {
                x.rb_mut().col_mut(c).copy_from(y.rb().col(j));
            }
            // Solves a block's width at a time: the factor's solve buffers are the
            // iteration's (a wider chunk would add one N×8 buffer per group of 8).
            let width = work.ncols().min(self.block_size()).min(rough.len().max(1));
            for c0 in (0..rough.len()).step_by(width) {
                let c = width.min(rough.len() - c0);
                let mut r = work.rb_mut().subcols_mut(0, c);
                let mut xc = x.rb_mut().subcols_mut(c0, c);
                mass_apply(&op.mass, xc.rb(), r.rb_mut());
                xc.copy_from(r.rb());
                self.solve_in_place(xc.rb_mut());
                // r ← My − (L + σM)x, then x ← x + K⁻¹r.
                par_columns_mut(xc.rb(), r.rb_mut(), |xv, rv| {
                    let mut lx = vec![0.0; xv.len()];
                    op.apply_stiffness(xv, &mut lx);
                    let mut mx = vec![0.0; xv.len()];
                    op.mass.apply(xv, &mut mx);
                    for i in 0..xv.len() {
                        rv[i] -= lx[i] + sigma * mx[i];
                    }
                });
                self.solve_in_place(r.rb_mut());
                xc += r.rb();
                // Unit M-norm: the refined columns are the rough ones times θ = 1/(λ + σ),
                // and unscaled they would make the Gram matrix below as ill-conditioned as
                // the θ are spread.
                mass_apply(&op.mass, xc.rb(), r.rb_mut());
                for j in 0..c {
                    let norm = (xc.rb().col(j).transpose() * r.rb().col(j)).sqrt();
                    xc.rb_mut().col_mut(j).iter_mut().for_each(|v| *v /= norm);
                }
            }
            for (c, &j) in rough.iter().enumerate() {
                y.rb_mut().col_mut(j).copy_from(x.rb().col(c));
            }
        }
        // Rayleigh–Ritz for L φ = λ M φ in the span of the k columns: with G = YᵀMY = U S Uᵀ
        // and T = U S^{-1/2}, the eigenvectors W of Tᵀ(YᵀLY)T give Y ← Y T W, applied once in
        // place by row chunks; both Gram matrices are taken a chunk of the scratch's width at
        // a time.
        let g = chunked_gram(y.rb(), scratch.rb_mut(), |c, out| {
            mass_apply(&op.mass, c, out)
        });
        let a = chunked_gram(y.rb(), scratch.rb_mut(), |c, out| {
            stiffness_apply(op, c, out)
        });
        let (s, u) = sym_eig_desc(g.as_ref());
        let t = Mat::from_fn(k, k, |i, j| u[(i, j)] / s[j].max(f64::MIN_POSITIVE).sqrt());
        let projected = t.transpose() * &a * &t;
        let projected = Mat::from_fn(k, k, |i, j| 0.5 * (projected[(i, j)] + projected[(j, i)]));
        let (_, w) = sym_eig_desc(projected.as_ref());
        // Ascending eigenvalues: reverse the descending order.
        let w = Mat::from_fn(k, k, |i, j| w[(i, k - 1 - j)]);
        let transform = &t * &w;
        restart_in_place(y.rb_mut(), transform.as_ref(), k, self.par());
        rayleigh_quotients_and_residuals_in(op, y.rb(), self.lambda1(), Some(scratch))
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::{
        assert_same_values, default_solver, orthonormality_error, sphere_10k,
    };
    use super::*;
    use crate::eigen::base::random::SplitMix64;
    use crate::progress::Progress;

    /// The polish step on some columns only: pairs made rough on purpose (noise of 1e-9 at
    /// every vertex: residuals of 8e-8 to 2e-6, the range the factor's rounding leaves on
    /// 2.62M vertices) come back within the tolerance, with the
    /// eigenvalues of the converged solve and the whole M-orthonormal; with scratch of
    /// exactly the minimum beside the columns, and with none (the step then takes its own).
    /// The residual check in the scratch gives the same figures as the one with its own.
    #[test]
    fn polishing_the_rough_pairs_alone_restores_them() {
        let op = sphere_10k();
        let k = 40;
        let hidden = Progress::hidden();
        let mut solver = default_solver(&op);
        let pairs = solver.solve_band(k, &hidden).unwrap();
        let rough = [3usize, 17, 18, 39];
        for extra in [solver.block_size().max(residual_scratch_columns(k)), 0] {
            let mut v = Mat::<f64>::zeros(op.n(), k + rough.len() + extra);
            v.as_mut().subcols_mut(0, k).copy_from(&pairs.vectors);
            let mut rng = SplitMix64(7);
            for &j in &rough {
                for i in 0..op.n() {
                    v[(i, j)] += 1e-9 * (rng.next_f64() - 0.5);
                }
            }
            let (_, before) =
                rayleigh_quotients_and_residuals_in(&op, v.as_ref().subcols(0, k), None, None);
            for &j in &rough {
                assert!(before[j] > 1e-8, "pair {j} not rough: {:e}", before[j]);
            }
            let (values, residuals) = solver.polish(v.as_mut(), k, &rough);
            let (y, free) = v.as_mut().split_at_col_mut(k);
            let in_scratch = rayleigh_quotients_and_residuals_in(&op, y.rb(), None, Some(free));
            let own = rayleigh_quotients_and_residuals_in(&op, y.rb(), None, None);
            assert_eq!(in_scratch, own);
            let worst = residuals.iter().cloned().fold(0.0, f64::max);
            assert!(worst <= 1e-8, "residual {worst:e} after polishing");
            assert_same_values(&values, &pairs.values);
            let e = orthonormality_error(&op, v.as_ref().subcols(0, k));
            assert!(e <= 1e-10, "ΦᵀMΦ − I up to {e:e}");
        }
    }
}
