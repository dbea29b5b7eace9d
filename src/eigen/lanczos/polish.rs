//! The refining step of a band solve: one step of inverse iteration with iterative
//! refinement of the solves on the pairs whose f64 residual the factor's rounding left above
//! the tolerance. The refined vectors are made M-orthogonal to the pairs that met it, which
//! stay as they are, and Rayleigh–Ritz runs among the refined alone, in the basis' own free
//! columns: the step costs products with the refined columns only, not with all k (on the
//! 2.62M sphere 19 of 100 pairs: a Rayleigh–Ritz and check over all 100 took 11 s of it).

use super::ShiftInvertLanczos;
use crate::eigen::base::columns::{mass_apply, restart_in_place};
use crate::eigen::base::machine::par_columns_mut;
use crate::eigen::base::ortho::BlockOrtho;
use crate::eigen::base::residual::{
    residual_parts_in, residual_scratch_columns, scaled_residual, second_value, stiffness_apply,
};
use crate::eigen::base::small_eigen::sym_eig_desc;
use faer::prelude::*;
use faer::{Mat, MatMut, MatRef};

/// A pair whose residual is above this share of the tolerance takes the polish step. The
/// pairs it keeps are not touched, so the margin is headroom, not safety: on the 2.62M
/// sphere it refines 19 pairs instead of the 18 above the tolerance, and the largest
/// residual left is 1.5e-9 instead of 8.4e-9 of the 1e-8 asked.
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
    /// `rough` of the first k of `v`, made M-orthogonal to the other columns, then
    /// Rayleigh–Ritz among them, in place; `values` and `residuals` (those of the f64 check
    /// of all k, in column order) are updated for the rough columns, the others keep theirs
    /// and their columns are not touched. The refined vectors take the next `rough.len()`
    /// columns and the rest of `v` is scratch for products taken a chunk of columns at a
    /// time, so a basis of 2k + b columns (a large mesh's) needs no memory beside it.
    pub(super) fn polish(
        &self,
        v: MatMut<'_, f64>,
        k: usize,
        rough: &[usize],
        mut values: Vec<f64>,
        mut residuals: Vec<f64>,
    ) -> (Vec<f64>, Vec<f64>) {
        let (mut y, mut rest) = v.split_at_col_mut(k);
        let scratch = self.block_size().min(k).max(residual_scratch_columns(k));
        if rest.ncols() > scratch {
            // The rough pairs a chunk of the free columns' width at a time (one chunk unless
            // the basis was sized to the memory left, as on 10M vertices), each made
            // M-orthogonal to the pairs refined before it as to the good ones (never to the
            // rough ones still to come).
            let chunk = rest.ncols() - scratch;
            for c0 in (0..rough.len()).step_by(chunk) {
                let part = &rough[c0..(c0 + chunk).min(rough.len())];
                (values, residuals) = self.polish_with(
                    y.rb_mut(),
                    part,
                    &rough[c0..],
                    rest.rb_mut(),
                    values,
                    residuals,
                );
            }
            (values, residuals)
        } else {
            // A slice's smaller basis: scratch of its own.
            let mut own = Mat::<f64>::zeros(y.nrows(), rough.len() + scratch);
            self.polish_with(y, rough, rough, own.as_mut(), values, residuals)
        }
    }

    /// [`Self::polish`] of the columns `rough` in `scratch`, made M-orthogonal to every
    /// column of y but those of `unrefined` (`rough` and the rough ones still to come).
    fn polish_with(
        &self,
        mut y: MatMut<'_, f64>,
        rough: &[usize],
        unrefined: &[usize],
        scratch: MatMut<'_, f64>,
        mut values: Vec<f64>,
        mut residuals: Vec<f64>,
    ) -> (Vec<f64>, Vec<f64>) {
        let k = y.ncols();
        let r = rough.len();
        let sigma = self.sigma;
        let op = self.op;
        let (mut x, mut work) = scratch.split_at_col_mut(r);
        for (c, &j) in rough.iter().enumerate() {
            x.rb_mut().col_mut(c).copy_from(y.rb().col(j));
        }
        // Solves a block's width at a time: the factor's solve buffers are the iteration's (a
        // wider chunk would add one N×8 buffer per group of 8).
        let width = work.ncols().min(self.block_size()).min(r.max(1));
        for c0 in (0..r).step_by(width) {
            let c = width.min(r - c0);
            let mut res = work.rb_mut().subcols_mut(0, c);
            let mut xc = x.rb_mut().subcols_mut(c0, c);
            mass_apply(&op.mass, xc.rb(), res.rb_mut());
            xc.copy_from(res.rb());
            self.solve_in_place(xc.rb_mut());
            // res ← My − (L + σM)x, then x ← x + K⁻¹res.
            par_columns_mut(xc.rb(), res.rb_mut(), |xv, rv| {
                let mut lx = vec![0.0; xv.len()];
                op.apply_stiffness(xv, &mut lx);
                let mut mx = vec![0.0; xv.len()];
                op.mass.apply(xv, &mut mx);
                for i in 0..xv.len() {
                    rv[i] -= lx[i] + sigma * mx[i];
                }
            });
            self.solve_in_place(res.rb_mut());
            xc += res.rb();
            // Unit M-norm: the refined columns are the rough ones times θ = 1/(λ + σ), and
            // unscaled they would make the Gram matrix below as ill-conditioned as the θ are
            // spread.
            mass_apply(&op.mass, xc.rb(), res.rb_mut());
            for j in 0..c {
                let norm = (xc.rb().col(j).transpose() * res.rb().col(j)).sqrt();
                xc.rb_mut().col_mut(j).iter_mut().for_each(|v| *v /= norm);
            }
        }
        if unrefined.len() < k {
            // x ← x − Y_kept (Y_keptᵀ M x), twice: one pass leaves the overlap at about ε
            // times its size before. The unrefined columns' rows of the coefficients are
            // zeroed, so the fused sweeps run over all of Y without gathering the kept ones.
            let ortho = BlockOrtho::new(&op.mass, self.options.threads);
            let off_rough = |mut c: Mat<f64>| {
                for &j in unrefined {
                    c.as_mut().row_mut(j).fill(0.0);
                }
                c
            };
            let (c, _) = ortho.sweep(y.rb(), x.rb_mut(), None, true);
            let (c, _) = ortho.sweep(y.rb(), x.rb_mut(), Some(off_rough(c).as_ref()), true);
            ortho.sweep(y.rb(), x.rb_mut(), Some(off_rough(c).as_ref()), false);
        }
        // Rayleigh–Ritz for L φ = λ M φ in the span of the refined columns: with
        // G = XᵀMX = U S Uᵀ and T = U S^{-1/2}, the eigenvectors W of Tᵀ(XᵀLX)T give
        // X ← X T W, applied once in place by row chunks.
        let g = chunked_gram(x.rb(), work.rb_mut(), |c, out| mass_apply(&op.mass, c, out));
        let a = chunked_gram(x.rb(), work.rb_mut(), |c, out| stiffness_apply(op, c, out));
        let (s, u) = sym_eig_desc(g.as_ref());
        let t = Mat::from_fn(r, r, |i, j| u[(i, j)] / s[j].max(f64::MIN_POSITIVE).sqrt());
        let projected = t.transpose() * &a * &t;
        let projected = Mat::from_fn(r, r, |i, j| 0.5 * (projected[(i, j)] + projected[(j, i)]));
        let (_, w) = sym_eig_desc(projected.as_ref());
        // Ascending eigenvalues: reverse the descending order.
        let w = Mat::from_fn(r, r, |i, j| w[(i, r - 1 - j)]);
        let transform = &t * &w;
        restart_in_place(x.rb_mut(), transform.as_ref(), r, self.par());
        // The refined pairs' residuals, scaled as the check of all k scaled the others'.
        let floor = self.lambda1().unwrap_or_else(|| second_value(&values));
        let parts = residual_parts_in(op, x.rb(), work);
        for (c, &j) in rough.iter().enumerate() {
            y.rb_mut().col_mut(j).copy_from(x.rb().col(c));
            values[j] = parts[c][0];
            residuals[j] = scaled_residual(parts[c], floor);
        }
        (values, residuals)
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::{
        assert_same_values, default_solver, orthonormality_error, sphere_10k,
    };
    use super::*;
    use crate::eigen::base::random::SplitMix64;
    use crate::eigen::base::residual::rayleigh_quotients_and_residuals_in;
    use crate::progress::Progress;

    /// The polish step on some columns only: pairs made rough on purpose (noise of 1e-9 at
    /// every vertex: residuals of 8e-8 to 2e-6, the range the factor's rounding leaves on
    /// 2.62M vertices) come back within the tolerance, with the eigenvalues of the
    /// converged solve and the whole M-orthonormal, the other columns untouched and the
    /// reported residuals those of a fresh check; with scratch of exactly the minimum beside
    /// the columns, with room for two rough pairs at a time (the step then refines them in
    /// two rounds), and with none (the step then takes its own). The residual check in the
    /// scratch gives the same figures as the one with its own.
    #[test]
    fn polishing_the_rough_pairs_alone_restores_them() {
        let op = sphere_10k();
        let k = 40;
        let hidden = Progress::hidden();
        let mut solver = default_solver(&op);
        let pairs = solver.solve_band(k, &hidden).unwrap();
        let rough = [3usize, 17, 18, 39];
        let scratch = solver.block_size().max(residual_scratch_columns(k));
        // Room for all the rough pairs, for two at a time, and for none.
        for free in [rough.len() + scratch, scratch + 2, rough.len()] {
            let mut v = Mat::<f64>::zeros(op.n(), k + free);
            v.as_mut().subcols_mut(0, k).copy_from(&pairs.vectors);
            let mut rng = SplitMix64(7);
            for &j in &rough {
                for i in 0..op.n() {
                    v[(i, j)] += 1e-9 * (rng.next_f64() - 0.5);
                }
            }
            let kept = v.as_ref().subcols(0, k).to_owned();
            let (values, before) =
                rayleigh_quotients_and_residuals_in(&op, v.as_ref().subcols(0, k), None, None);
            for &j in &rough {
                assert!(before[j] > 1e-8, "pair {j} not rough: {:e}", before[j]);
            }
            let (values, residuals) = solver.polish(v.as_mut(), k, &rough, values, before);
            for j in (0..k).filter(|j| !rough.contains(j)) {
                assert!(v.as_ref().col(j) == kept.col(j), "column {j} moved");
            }
            let (y, free) = v.as_mut().split_at_col_mut(k);
            let in_scratch = rayleigh_quotients_and_residuals_in(&op, y.rb(), None, Some(free));
            let own = rayleigh_quotients_and_residuals_in(&op, y.rb(), None, None);
            assert_eq!(in_scratch, own);
            assert_eq!((values.clone(), residuals.clone()), own);
            let worst = residuals.iter().cloned().fold(0.0, f64::max);
            assert!(worst <= 1e-8, "residual {worst:e} after polishing");
            assert_same_values(&values, &pairs.values);
            let e = orthonormality_error(&op, v.as_ref().subcols(0, k));
            assert!(e <= 1e-10, "ΦᵀMΦ − I up to {e:e}");
        }
    }
}
