//! Block M-orthogonalisation for Krylov bases: the kernel that dominates large solves.
//!
//! A new block `w` is made M-orthogonal to the basis `v` by block classical Gram–Schmidt
//! and M-orthonormalised inside itself by SVQB (Stathopoulos–Wu). The passes are fused: one
//! sweep over `v` in cache-sized row chunks subtracts the previous coefficients and, from the
//! same chunk still in cache, accumulates the next coefficients `vᵀMw` and the block's Gram
//! matrix `wᵀMw`. A verification pass on the normalised block ("twice is enough") thus costs
//! one read of `v` instead of two. Chunks are split over threads.

use super::columns::mass_apply;
use super::machine::{available_cores, parallelism, split_rows};
use super::random::SplitMix64;
use super::small_eigen::sym_eig_desc;
use crate::operator::Mass;
use faer::linalg::matmul::matmul;
use faer::prelude::*;
use faer::{Accum, Mat, MatMut, MatRef, Par};

/// Orthogonalisation against a basis, in the M-inner product.
pub(crate) struct BlockOrtho<'m> {
    mass: &'m Mass,
    threads: usize,
    /// Parallelism for whole-matrix products outside the fused sweep.
    pub par: Par,
}

/// Rows per chunk so that a chunk of the basis (`rows × j` f64) stays near 256 KiB (in L2;
/// measured faster than 1 MiB and 4 MiB chunks), and so that the chunk's scratch
/// (`rows × b` f64) stays under glibc's mmap threshold, which this crate fixes at 128 KiB
/// ([`crate::eigen::limit_heap_retention`]): above it the scratch was mapped, faulted in and
/// unmapped at every sweep.
fn chunk_rows(j: usize, b: usize) -> usize {
    let target: usize = 32_768;
    (target / j.max(1)).min(120 * 1024 / (8 * b.max(1))).max(64)
}

/// Largest projection of a normalised block on the basis, after the local pass, that one
/// unconfirmed subtraction removes to rounding: the block's norm changes by about its
/// square, far from the cancellation that makes classical Gram–Schmidt need a second pass.
const ROUNDING_ONLY: f64 = 1e-6;

/// Condition number of a block's Gram matrix up to which one SVQB leaves it orthonormal to
/// about 1e-13 (the error is about ε·cond).
const WELL_CONDITIONED: f64 = 1e3;

/// Loss of orthogonality (largest projection of a normalised block column on a basis
/// column) at which a block counts as orthogonal to the basis and Gram–Schmidt stops.
const ORTHOGONAL: f64 = 1e-13;

impl<'m> BlockOrtho<'m> {
    pub fn new(mass: &'m Mass, threads: usize) -> Self {
        BlockOrtho {
            mass,
            threads: if threads == 0 {
                available_cores()
            } else {
                threads
            },
            par: parallelism(threads),
        }
    }

    /// `w ← w − v·sub` (when given), then returns `(vᵀMw, wᵀMw)`, in one sweep over `v`
    /// (`vᵀMw` only with `project`; zero otherwise).
    pub fn sweep(
        &self,
        v: MatRef<'_, f64>,
        mut w: MatMut<'_, f64>,
        sub: Option<MatRef<'_, f64>>,
        project: bool,
    ) -> (Mat<f64>, Mat<f64>) {
        let (n, j, b) = (w.nrows(), v.ncols(), w.ncols());
        // Without `project`, only the subtraction and the Gram matrix (c is returned zero).
        let j_c = if project { j } else { 0 };
        let Mass::Lumped(diag) = self.mass else {
            // The consistent mass couples rows, so its sweep is done on whole matrices.
            if let (Some(sub), true) = (sub, j > 0) {
                matmul(w.rb_mut(), Accum::Add, v, sub, -1.0, self.par);
            }
            let mut z = Mat::<f64>::zeros(n, b);
            mass_apply(self.mass, w.rb(), z.as_mut());
            let mut c = Mat::<f64>::zeros(j, b);
            if j_c > 0 {
                matmul(
                    c.as_mut(),
                    Accum::Replace,
                    v.transpose(),
                    z.as_ref(),
                    1.0,
                    self.par,
                );
            }
            let g = w.rb().transpose() * &z;
            return (c, g);
        };
        let threads = self.threads.min(n.div_ceil(4096)).max(1);
        let pieces = split_rows(w, threads);
        let partial: Vec<(Mat<f64>, Mat<f64>)> = super::team::map(pieces, |(r0, mut wp)| {
            let mut c = Mat::<f64>::zeros(j, b);
            let mut g = Mat::<f64>::zeros(b, b);
            let rows = wp.nrows();
            let chunk = chunk_rows(j, b);
            let mut z = Mat::<f64>::zeros(chunk, b);
            let mut i0 = 0;
            while i0 < rows {
                let len = chunk.min(rows - i0);
                let vr = v.submatrix(r0 + i0, 0, len, j);
                let mut wr = wp.rb_mut().submatrix_mut(i0, 0, len, b);
                if let (Some(sub), true) = (sub, j > 0) {
                    matmul(wr.rb_mut(), Accum::Add, vr, sub, -1.0, Par::Seq);
                }
                let mut zr = z.as_mut().subrows_mut(0, len);
                for col in 0..b {
                    for i in 0..len {
                        zr[(i, col)] = diag[r0 + i0 + i] * wr[(i, col)];
                    }
                }
                if j_c > 0 {
                    matmul(
                        c.as_mut(),
                        Accum::Add,
                        vr.transpose(),
                        zr.rb(),
                        1.0,
                        Par::Seq,
                    );
                }
                matmul(
                    g.as_mut(),
                    Accum::Add,
                    wr.rb().transpose(),
                    zr.rb(),
                    1.0,
                    Par::Seq,
                );
                i0 += len;
            }
            (c, g)
        });
        let mut c = Mat::<f64>::zeros(j, b);
        let mut g = Mat::<f64>::zeros(b, b);
        for (pc, pg) in partial {
            c += &pc;
            g += &pg;
        }
        (c, g)
    }

    /// `w ← w·t` (t is b×b) by row pieces on the team, with `z` as scratch: a product this
    /// small is over before a sleeping thread pool would wake.
    fn times_small(&self, w: MatMut<'_, f64>, z: MatMut<'_, f64>, t: MatRef<'_, f64>) {
        let threads = self.threads.min(w.nrows().div_ceil(4096)).max(1);
        let pieces: Vec<_> = split_rows(w, threads)
            .into_iter()
            .zip(split_rows(z, threads))
            .map(|((_, w), (_, z))| (w, z))
            .collect();
        super::team::for_each(pieces, |(mut w, mut z)| {
            matmul(z.rb_mut(), Accum::Replace, w.rb(), t, 1.0, Par::Seq);
            w.copy_from(z.rb());
        });
    }

    /// SVQB from the Gram matrix `g = wᵀMw`: returns `t` (normalise with `w ← w·t`), `r` with
    /// `w_before = w_after·r`, the numerically dependent directions (rows of `r` zeroed), and
    /// the condition number of the (scaled) Gram matrix over the directions kept.
    fn svqb(g: &Mat<f64>) -> (Mat<f64>, Mat<f64>, Vec<usize>, f64) {
        let b = g.nrows();
        let dinv: Vec<f64> = (0..b)
            .map(|i| {
                if g[(i, i)] > 0.0 {
                    1.0 / g[(i, i)].sqrt()
                } else {
                    0.0
                }
            })
            .collect();
        let gs = Mat::from_fn(b, b, |i, j| dinv[i] * g[(i, j)] * dinv[j]);
        let (s, u) = sym_eig_desc(gs.as_ref());
        let smax = s.first().copied().unwrap_or(0.0).max(f64::MIN_POSITIVE);
        let tau = 1e-14 * smax;
        let bad: Vec<usize> = (0..b).filter(|&i| s[i] < tau).collect();
        let smallest_kept = s.iter().copied().filter(|&v| v >= tau).fold(smax, f64::min);
        let condition = smax / smallest_kept.max(f64::MIN_POSITIVE);
        let t = Mat::from_fn(b, b, |i, j| dinv[i] * u[(i, j)] / s[j].max(tau).sqrt());
        let r = Mat::from_fn(b, b, |i, j| {
            if s[i] < tau || dinv[j] == 0.0 {
                0.0
            } else {
                s[i].sqrt() * u[(j, i)] / dinv[j]
            }
        });
        (t, r, bad, condition)
    }

    /// Orthonormalises a freshly computed block against `v` and within itself, replacing
    /// dependent directions by random ones. Returns `(coef, r)` with
    /// `w_before = v·coef + w_after·r`; `z` is N×b scratch.
    ///
    /// `local_from`: the first column of `v` that the Lanczos recurrence couples to the new
    /// block (its last two blocks; after a thick restart, the kept Ritz vectors too). Those
    /// coefficients are removed first, by sweeps over those columns only; what is left of the
    /// block's projection on all of `v` is then rounding (~1e-14), so one projection and one
    /// subtraction over `v` leave the block orthogonal without the confirming projection
    /// that classical Gram–Schmidt from scratch needs (DGKS: nothing cancels). And where that
    /// projection is already below [`ORTHOGONAL`], the subtraction is skipped, so the block
    /// costs one read of `v`, not two; the basis then stays orthogonal to 1e-13 per column
    /// pair, the bar the confirmed passes stop at. The projection is measured afresh for
    /// every block, so a loss that grows is caught and removed: a block after a subtracted
    /// one leaks only rounding (1e-14..1e-13), the next inherits that leak amplified by the
    /// converging directions (1e-12..1e-11) and is subtracted — 31% of the blocks skip on a
    /// 14k-vertex mesh at k = 128, 44% on 41k at k = 300 (measured). A wrong `local_from` costs
    /// passes, not accuracy: a large remainder gets confirmed passes until the loss of
    /// orthogonality is below [`ORTHOGONAL`].
    ///
    /// The block is normalised between Gram–Schmidt passes: once the iteration converges, the
    /// new direction is tiny next to its projection on `v`, and normalising only at the end
    /// would blow rounding errors up into a loss of orthogonality (ghost Ritz values).
    pub fn extend(
        &self,
        v: MatRef<'_, f64>,
        mut w: MatMut<'_, f64>,
        mut z: MatMut<'_, f64>,
        rng: &mut SplitMix64,
        local_from: usize,
    ) -> (Mat<f64>, Mat<f64>) {
        let (j, b) = (v.ncols(), w.ncols());
        let mut from = local_from.min(j);
        let (mut sub, _) = self.sweep(v.subcols(from, j - from), w.rb_mut(), None, true);
        let mut coef = Mat::<f64>::zeros(j, b);
        let mut r = Mat::<f64>::identity(b, b);
        // Whether the pass about to run removes only rounding (the local pass took the
        // recurrence's coefficients): then nothing cancels, and one subtraction leaves the
        // block orthogonal to rounding without a confirming projection (DGKS).
        let mut rounding_only = false;
        for _pass in 0..6 {
            // w_before = v·coef + w·r holds throughout; subtracting v·sub keeps it.
            let mut rows = coef.as_mut().subrows_mut(from, j - from);
            rows += &sub * &r;
            let vf = v.subcols(from, j - from);
            let confirm = !rounding_only;
            let (c_raw, g) = self.sweep(vf, w.rb_mut(), Some(sub.as_ref()), confirm);
            let (t, rp, bad, mut condition) = Self::svqb(&g);
            self.times_small(w.rb_mut(), z.rb_mut(), t.as_ref());
            r = &rp * &r;
            // One SVQB leaves the block orthonormal only to about ε·cond(wᵀMw): a block that
            // was nearly dependent (a slice's smooth start, C² of a random block, whose
            // columns lean towards the few eigenvalues next to the shift; a converging
            // iteration's next block) is normalised again, from its own Gram matrix, before
            // anything else is built on it. Once, a slice on a 14k-vertex mesh carried a
            // loss of 1e-8 from its start block into all its pairs.
            for _ in 0..3 {
                if condition <= WELL_CONDITIONED || !bad.is_empty() {
                    break;
                }
                let (_, g) = self.sweep(v.subcols(0, 0), w.rb_mut(), None, false);
                let (t, rp, again, c) = Self::svqb(&g);
                self.times_small(w.rb_mut(), z.rb_mut(), t.as_ref());
                r = &rp * &r;
                condition = c;
                if !again.is_empty() {
                    break;
                }
            }
            // Krylov breakdown: fresh random directions, which carry no coupling (their rows
            // of r are zero); their projections are computed by the next full sweep.
            for &col in &bad {
                for i in 0..w.nrows() {
                    w[(i, col)] = rng.next_f64();
                }
            }
            if from > 0 || !bad.is_empty() {
                // After the local pass (or a breakdown): the projections on all of v.
                let local = from > 0 && bad.is_empty();
                from = 0;
                sub = self.sweep(v, w.rb_mut(), None, true).0;
                let size = largest(sub.as_ref());
                if local && size < ORTHOGONAL {
                    // Already orthogonal to the tolerance the confirmed passes stop at: the
                    // subtraction (a second read of v) would change nothing that matters.
                    break;
                }
                rounding_only = local && size < ROUNDING_ONLY;
                continue;
            }
            if !confirm {
                break;
            }
            let c = &c_raw * &t;
            // On normalised columns c is the remaining loss of orthogonality.
            if largest(c.as_ref()) < ORTHOGONAL {
                break;
            }
            sub = c;
        }
        (coef, r)
    }
}

/// The largest entry of `m` in absolute value.
fn largest(m: MatRef<'_, f64>) -> f64 {
    (0..m.ncols())
        .map(|j| m.col(j).norm_max())
        .fold(0.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An M-orthonormal basis of `cols` columns on `n` rows (lumped mass) and the mass.
    fn basis(n: usize, cols: usize, rng: &mut SplitMix64) -> (Mass, Mat<f64>) {
        let mass = Mass::Lumped((0..n).map(|i| 0.5 + (i % 7) as f64 * 0.25).collect());
        let ortho = BlockOrtho::new(&mass, 1);
        let mut v = Mat::<f64>::from_fn(n, cols, |_, _| rng.next_f64());
        let mut z = Mat::<f64>::zeros(n, 16);
        for start in (0..cols).step_by(16) {
            let (done, mut rest) = v.as_mut().split_at_col_mut(start);
            ortho.extend(
                done.rb(),
                rest.rb_mut().subcols_mut(0, 16),
                z.as_mut(),
                rng,
                0,
            );
        }
        (mass, v)
    }

    /// Largest |vᵀMw| entry and largest |wᵀMw − I| entry.
    fn defects(mass: &Mass, v: MatRef<'_, f64>, w: MatRef<'_, f64>) -> (f64, f64) {
        let mut mw = Mat::<f64>::zeros(w.nrows(), w.ncols());
        mass_apply(mass, w, mw.as_mut());
        let c = v.transpose() * &mw;
        let g = w.transpose() * &mw - Mat::<f64>::identity(w.ncols(), w.ncols());
        (largest(c.as_ref()), largest(g.as_ref()))
    }

    /// A nearly dependent block (columns leaning towards a few directions, Gram condition
    /// ~1e12, as a slice's smooth start is) comes out orthonormal within itself to 1e-13,
    /// alone and against a basis.
    #[test]
    fn a_nearly_dependent_block_comes_out_orthonormal() {
        let mut rng = SplitMix64(11);
        let (n, j, b) = (3000, 48, 16);
        let (mass, v) = basis(n, j, &mut rng);
        let ortho = BlockOrtho::new(&mass, 1);
        let common = Mat::<f64>::from_fn(n, 2, |_, _| rng.next_f64());
        for against in [0, j] {
            let mut w = Mat::<f64>::from_fn(n, b, |i, c| {
                common[(i, c % 2)] + 1e-6 * (c as f64 + 1.0) * rng.next_f64()
            });
            let mut z = Mat::<f64>::zeros(n, b);
            ortho.extend(v.subcols(0, against), w.as_mut(), z.as_mut(), &mut rng, 0);
            let (overlap, gram) = defects(&mass, v.subcols(0, against), w.as_ref());
            assert!(gram < 1e-13, "against {against}: wᵀMw − I {gram:e}");
            assert!(overlap < 1e-13, "against {against}: overlap {overlap:e}");
        }
    }

    /// A block coupled to the last two blocks of the basis (what the Lanczos recurrence
    /// leaves) plus a leak of `leak` onto every basis column: the local pass removes the
    /// coupling, and the leak is either below the bar (left, one read of the basis) or
    /// above it (removed); either way the block is orthogonal to 1e-13 and
    /// `w_before = v·coef + w_after·r` holds.
    #[test]
    fn a_block_leaking_onto_the_basis_comes_out_orthogonal_with_or_without_the_subtraction() {
        let mut rng = SplitMix64(7);
        let (n, j, b) = (3000, 96, 16);
        let (mass, v) = basis(n, j, &mut rng);
        let ortho = BlockOrtho::new(&mass, 1);
        for leak in [1e-15, 1e-11, 1e-6] {
            // An orthonormal block orthogonal to v, then coupled and leaked.
            let mut w = Mat::<f64>::from_fn(n, b, |_, _| rng.next_f64());
            let mut z = Mat::<f64>::zeros(n, b);
            ortho.extend(v.as_ref(), w.as_mut(), z.as_mut(), &mut rng, 0);
            let coupling = Mat::<f64>::from_fn(2 * b, b, |_, _| rng.next_f64());
            let leak_coef = Mat::<f64>::from_fn(j, b, |_, _| leak * rng.next_f64().signum());
            let mut before = w.clone();
            before += v.subcols(j - 2 * b, 2 * b) * &coupling;
            before += v.as_ref() * &leak_coef;
            let mut after = before.clone();
            let (coef, r) =
                ortho.extend(v.as_ref(), after.as_mut(), z.as_mut(), &mut rng, j - 2 * b);
            let (overlap, gram) = defects(&mass, v.as_ref(), after.as_ref());
            assert!(overlap < 1e-13, "leak {leak:e}: overlap {overlap:e}");
            assert!(gram < 1e-13, "leak {leak:e}: wᵀMw − I {gram:e}");
            let rebuilt = v.as_ref() * &coef + &after * &r;
            let err = largest((rebuilt - &before).as_ref());
            // The skipped leak is the only part coef does not hold.
            assert!(
                err < 1e-12 + j as f64 * leak.min(ORTHOGONAL),
                "leak {leak:e}: {err:e}"
            );
        }
    }
}
