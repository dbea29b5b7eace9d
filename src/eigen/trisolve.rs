//! Block triangular solves with a sparse Cholesky (`LLᵀ`) or `LDLᵀ` factor, the kernel of
//! every shift-invert application.
//!
//! faer factorises (supernodal, fill-reducing ordering); its solve then works supernode by
//! supernode with small dense products, which on mesh Laplacians (supernodes of a few
//! columns) spends most of its time planning and copying: 0.4 ms per right-hand side on a
//! 14k-vertex mesh. Here the factor is copied once into compressed columns and the
//! right-hand sides are interleaved by rows (`W` values per row, one SIMD register for
//! `W = 8`), so each factor entry costs one fused multiply-add on a whole row of the block:
//! the solve streams the factor once per sweep, at memory speed.

use faer::MatMut;
use faer::prelude::*;
use faer::sparse::linalg::cholesky::{SymbolicCholesky, SymbolicCholeskyRaw};

/// A triangular factor in compressed columns (strictly lower part) with its diagonal.
pub(crate) struct ColumnFactor {
    /// `fwd[i]`: the original row of permuted row i (the fill-reducing ordering).
    fwd: Vec<u32>,
    col_ptr: Vec<usize>,
    rows: Vec<u32>,
    vals: Vec<f64>,
    /// `L_jj` for a Cholesky factor, the pivots `D_j` for `LDLᵀ` (whose L has a unit diagonal).
    diag: Vec<f64>,
    unit: bool,
}

impl ColumnFactor {
    /// Copies faer's factor (`values` of `symbolic`; `unit`: an `LDLᵀ` factor).
    pub(crate) fn new(symbolic: &SymbolicCholesky<usize>, values: &[f64], unit: bool) -> Self {
        let n = symbolic.nrows();
        let fwd: Vec<u32> = match symbolic.perm() {
            Some(p) => p.arrays().0.iter().map(|&i| i as u32).collect(),
            None => (0..n as u32).collect(),
        };
        let mut col_ptr = Vec::with_capacity(n + 1);
        let mut rows = Vec::new();
        let mut vals = Vec::new();
        let mut diag = Vec::with_capacity(n);
        col_ptr.push(0);
        match symbolic.raw() {
            SymbolicCholeskyRaw::Simplicial(s) => {
                // Each column starts with its diagonal entry.
                let (cp, ri) = (s.col_ptr(), s.row_idx());
                rows.reserve(values.len().saturating_sub(n));
                vals.reserve(values.len().saturating_sub(n));
                for j in 0..n {
                    diag.push(values[cp[j]]);
                    for p in cp[j] + 1..cp[j + 1] {
                        rows.push(ri[p] as u32);
                        vals.push(values[p]);
                    }
                    col_ptr.push(rows.len());
                }
            }
            SymbolicCholeskyRaw::Supernodal(s) => {
                // A supernode is a dense column-major block: its own columns' rows first
                // (lower triangle valid), then the rows of its pattern.
                let (begin, end, val_ptr) =
                    (s.supernode_begin(), s.supernode_end(), s.col_ptr_for_val());
                for q in 0..s.n_supernodes() {
                    let cols = end[q] - begin[q];
                    let pattern = s.supernode(q).pattern();
                    let height = cols + pattern.len();
                    for j in 0..cols {
                        let col = &values[val_ptr[q] + j * height..val_ptr[q] + (j + 1) * height];
                        diag.push(col[j]);
                        for (i, &v) in col.iter().enumerate().take(cols).skip(j + 1) {
                            rows.push((begin[q] + i) as u32);
                            vals.push(v);
                        }
                        for (&r, &v) in pattern.iter().zip(&col[cols..]) {
                            rows.push(r as u32);
                            vals.push(v);
                        }
                        col_ptr.push(rows.len());
                    }
                }
            }
        }
        ColumnFactor {
            fwd,
            col_ptr,
            rows,
            vals,
            diag,
            unit,
        }
    }

    pub(crate) fn nrows(&self) -> usize {
        self.diag.len()
    }

    /// Entries of the factor (diagonal included).
    pub(crate) fn nnz(&self) -> usize {
        self.vals.len() + self.diag.len()
    }

    /// The pivots `D` (an `LDLᵀ` factor) or the diagonal of L (Cholesky).
    pub(crate) fn diagonal(&self) -> &[f64] {
        &self.diag
    }

    /// `x ← K⁻¹x` for every column of `x`, the columns split into groups of at most 8 over
    /// `threads` threads (the factor is shared read-only).
    pub(crate) fn solve_in_place(&self, x: MatMut<'_, f64>, threads: usize) {
        let k = x.ncols();
        if k == 0 {
            return;
        }
        let groups = k.div_ceil(8).max(threads.min(k)).min(k);
        let parts = super::split_columns(x, groups);
        let threads = threads.clamp(1, parts.len());
        if threads == 1 {
            for (_, part) in parts {
                self.solve_group(part);
            }
            return;
        }
        // Round-robin the groups over the threads.
        let mut per_thread: Vec<Vec<MatMut<'_, f64>>> = (0..threads).map(|_| Vec::new()).collect();
        for (g, (_, part)) in parts.into_iter().enumerate() {
            per_thread[g % threads].push(part);
        }
        std::thread::scope(|scope| {
            for group in per_thread {
                scope.spawn(move || {
                    for part in group {
                        self.solve_group(part);
                    }
                });
            }
        });
    }

    /// One group of at most 8 columns, interleaved into a row-major buffer of a fixed width.
    fn solve_group(&self, x: MatMut<'_, f64>) {
        match x.ncols() {
            0 => {}
            1 => self.solve_width::<1>(x),
            2 => self.solve_width::<2>(x),
            3 | 4 => self.solve_width::<4>(x),
            _ => self.solve_width::<8>(x),
        }
    }

    fn solve_width<const W: usize>(&self, mut x: MatMut<'_, f64>) {
        let n = self.nrows();
        let k = x.ncols();
        debug_assert!(k <= W && x.nrows() == n);
        let mut y = vec![[0.0f64; W]; n];
        for c in 0..k {
            let col = x.rb().col(c);
            for (yi, &f) in y.iter_mut().zip(&self.fwd) {
                yi[c] = col[f as usize];
            }
        }
        self.sweeps(&mut y);
        for c in 0..k {
            let mut col = x.rb_mut().col_mut(c);
            for (yi, &f) in y.iter().zip(&self.fwd) {
                col[f as usize] = yi[c];
            }
        }
    }

    /// Both sweeps, compiled for AVX-512 or AVX2 + FMA where the CPU has them (the crate is
    /// built for baseline x86-64, whose SSE2 does 2 of a row's 8 multiply-adds at a time).
    fn sweeps<const W: usize>(&self, y: &mut [[f64; W]]) {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f")
                && std::arch::is_x86_feature_detected!("fma")
            {
                // SAFETY: the CPU has AVX-512F and FMA (checked above).
                unsafe { self.sweeps_avx512(y) };
                return;
            }
            if std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma")
            {
                // SAFETY: the CPU has AVX2 and FMA (checked above).
                unsafe { self.sweeps_avx2(y) };
                return;
            }
        }
        // Fused multiply-adds where the target has them in hardware (aarch64 does); a
        // baseline x86-64 build would call libm's software fma instead.
        const HARDWARE_FMA: bool = !cfg!(target_arch = "x86_64");
        self.forward::<W, HARDWARE_FMA>(y);
        self.backward::<W, HARDWARE_FMA>(y);
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,fma")]
    fn sweeps_avx512<const W: usize>(&self, y: &mut [[f64; W]]) {
        self.forward::<W, true>(y);
        self.backward::<W, true>(y);
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn sweeps_avx2<const W: usize>(&self, y: &mut [[f64; W]]) {
        self.forward::<W, true>(y);
        self.backward::<W, true>(y);
    }

    /// `y ← L⁻¹y` (and `D⁻¹` for `LDLᵀ`), column-oriented: each solved row is scattered
    /// into the rows below it.
    #[inline(always)]
    fn forward<const W: usize, const FUSED: bool>(&self, y: &mut [[f64; W]]) {
        for j in 0..y.len() {
            let mut yj = y[j];
            if !self.unit {
                let d = 1.0 / self.diag[j];
                yj.iter_mut().for_each(|v| *v *= d);
                y[j] = yj;
            }
            let (lo, hi) = (self.col_ptr[j], self.col_ptr[j + 1]);
            for (&i, &l) in self.rows[lo..hi].iter().zip(&self.vals[lo..hi]) {
                let yi = &mut y[i as usize];
                for c in 0..W {
                    yi[c] = fnmadd::<FUSED>(l, yj[c], yi[c]);
                }
            }
        }
        if self.unit {
            for (yj, &d) in y.iter_mut().zip(&self.diag) {
                let d = 1.0 / d;
                yj.iter_mut().for_each(|v| *v *= d);
            }
        }
    }

    /// `y ← L⁻ᵀy`, row-oriented on Lᵀ: each row gathers the solved rows below it.
    #[inline(always)]
    fn backward<const W: usize, const FUSED: bool>(&self, y: &mut [[f64; W]]) {
        for j in (0..y.len()).rev() {
            // Two partial sums: one chain of dependent multiply-adds would wait on each
            // one's latency.
            let (mut s, mut t) = (y[j], [0.0f64; W]);
            let (lo, hi) = (self.col_ptr[j], self.col_ptr[j + 1]);
            let (rows, vals) = (&self.rows[lo..hi], &self.vals[lo..hi]);
            let pairs = rows.len() / 2;
            for q in 0..pairs {
                let (ya, yb) = (&y[rows[2 * q] as usize], &y[rows[2 * q + 1] as usize]);
                let (la, lb) = (vals[2 * q], vals[2 * q + 1]);
                for c in 0..W {
                    s[c] = fnmadd::<FUSED>(la, ya[c], s[c]);
                    t[c] = fnmadd::<FUSED>(lb, yb[c], t[c]);
                }
            }
            if rows.len() % 2 == 1 {
                let (yi, l) = (&y[rows[rows.len() - 1] as usize], vals[rows.len() - 1]);
                for c in 0..W {
                    s[c] = fnmadd::<FUSED>(l, yi[c], s[c]);
                }
            }
            for c in 0..W {
                s[c] += t[c];
            }
            if !self.unit {
                let d = 1.0 / self.diag[j];
                s.iter_mut().for_each(|v| *v *= d);
            }
            y[j] = s;
        }
    }
}

/// `c − a·b`, fused where `FUSED`.
#[inline(always)]
fn fnmadd<const FUSED: bool>(a: f64, b: f64, c: f64) -> f64 {
    if FUSED { (-a).mul_add(b, c) } else { c - a * b }
}

#[cfg(test)]
mod tests {
    use super::super::lanczos::{ShiftedFactor, SplitMix64};
    use crate::operator::{LaplaceBeltrami, MassKind};
    use faer::{Mat, MatRef, Par};

    /// `‖K x − b‖ / ‖b‖` column by column: `k_apply` gives `K x`.
    fn relative_solve_errors(
        x: MatRef<'_, f64>,
        b: MatRef<'_, f64>,
        k_apply: impl Fn(&[f64], &mut [f64]),
    ) -> Vec<f64> {
        (0..x.ncols())
            .map(|c| {
                let xc: Vec<f64> = x.col(c).iter().copied().collect();
                let mut kx = vec![0.0; xc.len()];
                k_apply(&xc, &mut kx);
                let (mut num, mut den) = (0.0f64, 0.0f64);
                for (i, v) in kx.iter().enumerate() {
                    num += (v - b[(i, c)]).powi(2);
                    den += b[(i, c)].powi(2);
                }
                (num / den).sqrt()
            })
            .collect()
    }

    /// `K = L + σM` solved for 11 columns (groups of 8 and 3, two threads) at a positive
    /// shift (Cholesky) and inside the spectrum (`LDLᵀ`): every residual `‖Kx − b‖/‖b‖` is
    /// at rounding level, for both a lumped and a consistent mass.
    #[test]
    fn block_solves_leave_rounding_residuals_for_cholesky_and_ldlt_factors() {
        for mass in [MassKind::Lumped, MassKind::Fem] {
            let op = LaplaceBeltrami::new(&crate::mesh::icosphere(4), mass).unwrap();
            let n = op.n();
            let mut rng = SplitMix64(5);
            // σ = 0.5 (definite) and −7.3 (between l = 2's 6 and l = 3's 12: indefinite).
            for sigma in [0.5, -7.3] {
                let f = ShiftedFactor::new(&op, sigma, Par::Seq).unwrap();
                let b = Mat::<f64>::from_fn(n, 11, |_, _| rng.next_f64());
                for threads in [1, 2] {
                    let mut x = b.clone();
                    f.solve_in_place(x.as_mut(), threads);
                    let errors = relative_solve_errors(x.as_ref(), b.as_ref(), |x, y| {
                        op.apply_stiffness(x, y);
                        let mut mx = vec![0.0; x.len()];
                        op.mass.apply(x, &mut mx);
                        for (yi, mi) in y.iter_mut().zip(&mx) {
                            *yi += sigma * mi;
                        }
                    });
                    let worst = errors.iter().cloned().fold(0.0, f64::max);
                    assert!(worst < 1e-11, "{mass:?} σ = {sigma}: {worst:e}");
                }
            }
        }
    }
}
