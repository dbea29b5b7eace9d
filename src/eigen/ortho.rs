//! Block M-orthogonalisation for Krylov bases: the kernel that dominates large solves.
//!
//! A new block `w` is made M-orthogonal to the basis `v` by block classical Gram–Schmidt
//! and M-orthonormalised inside itself by SVQB (Stathopoulos–Wu). The passes are fused: one
//! sweep over `v` in cache-sized row chunks subtracts the previous coefficients and, from the
//! same chunk still in cache, accumulates the next coefficients `vᵀMw` and the block's Gram
//! matrix `wᵀMw`. A verification pass on the normalised block ("twice is enough") thus costs
//! one read of `v` instead of two. Chunks are split over threads.

use super::lanczos::{SplitMix64, mass_apply, sym_eig_desc};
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
/// measured faster than 1 MiB and 4 MiB chunks).
fn chunk_rows(j: usize) -> usize {
    let target: usize = 32_768;
    (target / j.max(1)).clamp(64, 8192)
}

impl<'m> BlockOrtho<'m> {
    pub fn new(mass: &'m Mass, threads: usize) -> Self {
        BlockOrtho {
            mass,
            threads: if threads == 0 {
                super::available_cores()
            } else {
                threads
            },
            par: super::parallelism(threads),
        }
    }

    /// `w ← w − v·sub` (when given), then returns `(vᵀMw, wᵀMw)`, in one sweep over `v`.
    pub fn sweep(
        &self,
        v: MatRef<'_, f64>,
        mut w: MatMut<'_, f64>,
        sub: Option<MatRef<'_, f64>>,
    ) -> (Mat<f64>, Mat<f64>) {
        let (n, j, b) = (w.nrows(), v.ncols(), w.ncols());
        let Mass::Lumped(diag) = self.mass else {
            // The consistent mass couples rows, so its sweep is done on whole matrices.
            if let (Some(sub), true) = (sub, j > 0) {
                matmul(w.rb_mut(), Accum::Add, v, sub, -1.0, self.par);
            }
            let mut z = Mat::<f64>::zeros(n, b);
            mass_apply(self.mass, w.rb(), z.as_mut());
            let mut c = Mat::<f64>::zeros(j, b);
            if j > 0 {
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
        // Row pieces: the column split of the transpose.
        let pieces: Vec<_> = super::split_columns(w.transpose_mut(), threads)
            .into_iter()
            .map(|(start, piece)| (start, piece.transpose_mut()))
            .collect();
        let partial: Vec<(Mat<f64>, Mat<f64>)> = std::thread::scope(|scope| {
            let handles: Vec<_> = pieces
                .into_iter()
                .map(|(r0, mut wp)| {
                    scope.spawn(move || {
                        let mut c = Mat::<f64>::zeros(j, b);
                        let mut g = Mat::<f64>::zeros(b, b);
                        let chunk = chunk_rows(j);
                        let mut z = Mat::<f64>::zeros(chunk, b);
                        let rows = wp.nrows();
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
                            if j > 0 {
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
                    })
                })
                .collect();
            handles
                .into_iter()
                .map(|h| h.join().expect("orthogonalisation thread"))
                .collect()
        });
        let mut c = Mat::<f64>::zeros(j, b);
        let mut g = Mat::<f64>::zeros(b, b);
        for (pc, pg) in partial {
            c += &pc;
            g += &pg;
        }
        (c, g)
    }

    /// SVQB from the Gram matrix `g = wᵀMw`: returns `t` (normalise with `w ← w·t`), `r` with
    /// `w_before = w_after·r`, and the numerically dependent directions (rows of `r` zeroed).
    fn svqb(g: &Mat<f64>) -> (Mat<f64>, Mat<f64>, Vec<usize>) {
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
        let t = Mat::from_fn(b, b, |i, j| dinv[i] * u[(i, j)] / s[j].max(tau).sqrt());
        let r = Mat::from_fn(b, b, |i, j| {
            if s[i] < tau || dinv[j] == 0.0 {
                0.0
            } else {
                s[i].sqrt() * u[(j, i)] / dinv[j]
            }
        });
        (t, r, bad)
    }

    /// Orthonormalises a freshly computed block against `v` and within itself, replacing
    /// dependent directions by random ones. Returns `(coef, r)` with
    /// `w_before = v·coef + w_after·r`; `z` is N×b scratch.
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
    ) -> (Mat<f64>, Mat<f64>) {
        let b = w.ncols();
        let (c0, _) = self.sweep(v, w.rb_mut(), None);
        let mut coef = Mat::<f64>::zeros(v.ncols(), b);
        let mut r = Mat::<f64>::identity(b, b);
        let mut sub = c0;
        for _pass in 0..4 {
            // w_before = v·coef + w·r holds throughout; subtracting v·sub keeps it.
            coef += &sub * &r;
            let (c_raw, g) = self.sweep(v, w.rb_mut(), Some(sub.as_ref()));
            let (t, rp, bad) = Self::svqb(&g);
            matmul(
                z.rb_mut(),
                Accum::Replace,
                w.rb(),
                t.as_ref(),
                1.0,
                self.par,
            );
            w.copy_from(z.rb());
            r = &rp * &r;
            let mut c = &c_raw * &t;
            if !bad.is_empty() {
                // Krylov breakdown: fresh random directions, which carry no coupling (their rows
                // of r are zero); their projections are recomputed for the next pass.
                for &j in &bad {
                    for i in 0..w.nrows() {
                        w[(i, j)] = rng.next_f64();
                    }
                }
                c = self.sweep(v, w.rb_mut(), None).0;
            } else {
                // On normalised columns c is the remaining loss of orthogonality.
                let loss = (0..c.ncols())
                    .map(|j| c.col(j).norm_max())
                    .fold(0.0, f64::max);
                if loss < 1e-13 {
                    break;
                }
            }
            sub = c;
        }
        (coef, r)
    }
}
