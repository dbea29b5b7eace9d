//! Shift-invert block Lanczos with thick restarts (the CPU backend).
//!
//! With `K = L + σM = RᵀR` (sparse Cholesky), the operator `C = K⁻¹M` is self-adjoint in
//! the M-inner product and has eigenvalues `θ = 1/(λ + σ)`: the lowest λ become the largest,
//! best separated θ, so a Krylov method finds them in few steps and never misses a member of
//! a cluster the block can see. The basis is kept M-orthonormal with two passes of block
//! classical Gram–Schmidt (BLAS-3) and SVQB inside each block; when it is full, the best
//! Ritz vectors are kept (thick restart, Krylov–Schur style) and the iteration goes on. Final
//! eigenvalues are Rayleigh quotients and every residual is checked explicitly in f64.

use super::ortho::BlockOrtho;
use super::trisolve::ColumnFactor;
use super::{EigenOptions, EigenSolver, Eigenpairs, SolveStats, check_k, dense};
use crate::error::{Error, Result};
use crate::operator::{LaplaceBeltrami, Mass};
use crate::progress::Progress;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::matmul::matmul;
use faer::prelude::*;
use faer::sparse::linalg::cholesky::factorize_symbolic_cholesky;
use faer::sparse::{SparseColMat, Triplet};
use faer::{Accum, Mat, MatMut, MatRef, Par, Side};
use std::time::Instant;

/// The CPU backend: factorise once, then solve for any k.
pub struct ShiftInvertLanczos<'a> {
    op: &'a LaplaceBeltrami,
    options: EigenOptions,
    sigma: f64,
    factor: Option<ShiftedFactor>,
    factor_seconds: f64,
}

/// Meshes up to this size go to a dense solver (no factorisation is made for them).
pub(crate) const DENSE_MAX_VERTICES: usize = 400;

/// Meshes this small, or requests this close to N, go to a dense solver: a Krylov basis
/// would be a large fraction of the space anyway.
fn use_dense(n: usize, basis: usize) -> bool {
    n <= DENSE_MAX_VERTICES || 2 * basis > n
}

/// A sparse factorisation of `K = L + σM`: Cholesky (`LLᵀ`) when K is positive definite
/// (σ > 0), `LDLᵀ` without pivoting when it may be indefinite (σ < 0, the shifts of spectrum
/// slices), whose pivots give K's inertia.
pub(crate) struct ShiftedFactor {
    /// The factor in compressed columns, for the block solves (faer's own copy is dropped).
    column: ColumnFactor,
    indefinite: bool,
}

impl ShiftedFactor {
    /// Factorises `L + σM` (`LDLᵀ` for σ < 0), with `par` for the numeric factorisation.
    pub(crate) fn new(op: &LaplaceBeltrami, sigma: f64, par: Par) -> Result<Self> {
        let n = op.n();
        let l = &op.stiffness;
        let mut triplets = Vec::with_capacity(l.nnz() / 2 + n);
        for i in 0..n {
            for p in l.row_ptr[i]..l.row_ptr[i + 1] {
                let j = l.cols[p] as usize;
                if j <= i {
                    let mut v = l.vals[p];
                    match &op.mass {
                        Mass::Fem(m) => v += sigma * m.get(i, j),
                        Mass::Lumped(d) if i == j => v += sigma * d[i],
                        Mass::Lumped(_) => {}
                    }
                    triplets.push(Triplet::new(i, j, v));
                }
            }
        }
        let k = SparseColMat::<usize, f64>::try_new_from_triplets(n, n, &triplets)
            .map_err(|e| Error::Numerical(format!("cannot assemble L + σM: {e:?}")))?;
        let numerical = |e: String| {
            Error::Numerical(format!(
                "the Cholesky factorisation of L + σM failed ({e}); the mesh may have degenerate or inverted triangles"
            ))
        };
        let symbolic = factorize_symbolic_cholesky(
            k.symbolic(),
            Side::Lower,
            Default::default(),
            Default::default(),
        )
        .map_err(|e| numerical(format!("{e:?}")))?;
        let mut values = vec![0.0; symbolic.len_val()];
        let indefinite = sigma < 0.0;
        let scratch = if indefinite {
            symbolic.factorize_numeric_ldlt_scratch::<f64>(par, Default::default())
        } else {
            symbolic.factorize_numeric_llt_scratch::<f64>(par, Default::default())
        };
        let mut buffer =
            MemBuffer::try_new(scratch).map_err(|_| numerical("out of memory".into()))?;
        let stack = MemStack::new(&mut buffer);
        let (a, lower) = (k.as_ref(), Side::Lower);
        let factorised = if indefinite {
            symbolic
                .factorize_numeric_ldlt::<f64>(
                    &mut values,
                    a,
                    lower,
                    Default::default(),
                    par,
                    stack,
                    Default::default(),
                )
                .map(|_| ())
                .map_err(|e| format!("LDLᵀ at σ = {sigma:e}: {e:?}"))
        } else {
            symbolic
                .factorize_numeric_llt::<f64>(
                    &mut values,
                    a,
                    lower,
                    Default::default(),
                    par,
                    stack,
                    Default::default(),
                )
                .map(|_| ())
                .map_err(|e| format!("{e:?}"))
        };
        factorised.map_err(numerical)?;
        let column = ColumnFactor::new(&symbolic, &values, indefinite);
        drop(values);
        let f = ShiftedFactor { column, indefinite };
        if indefinite && f.pivots().iter().any(|d| !d.is_finite() || *d == 0.0) {
            return Err(Error::Numerical(format!(
                "LDLᵀ of L + σM at σ = {sigma:e} has a zero pivot (σ is an eigenvalue)"
            )));
        }
        Ok(f)
    }

    /// Non-zeros of the factor.
    pub(crate) fn nnz(&self) -> usize {
        self.column.nnz()
    }

    /// The pivots `D` of an `LDLᵀ` factorisation (empty for a Cholesky factor).
    fn pivots(&self) -> &[f64] {
        if self.indefinite {
            self.column.diagonal()
        } else {
            &[]
        }
    }

    /// Eigenvalues of `L φ = λ M φ` below −σ: the negative pivots of `L + σM = LDLᵀ`
    /// (Sylvester's law of inertia; M is positive definite). For a Cholesky factor, 0.
    pub(crate) fn count_below(&self) -> usize {
        self.pivots().iter().filter(|&&d| d < 0.0).count()
    }

    /// `x ← K⁻¹x`, columns split over `threads` (the factor is shared read-only).
    pub(crate) fn solve_in_place(&self, out: MatMut<'_, f64>, threads: usize) {
        self.column.solve_in_place(out, threads);
    }
}

impl<'a> ShiftInvertLanczos<'a> {
    /// Factorises `L + σM` with σ = [`LaplaceBeltrami::natural_shift`].
    pub fn new(
        op: &'a LaplaceBeltrami,
        options: EigenOptions,
        progress: &Progress,
    ) -> Result<Self> {
        Self::with_shift(op, options, op.natural_shift(), progress)
    }

    /// Factorises `L + σM` for any σ: σ > 0 gives the lowest pairs, σ = −c the pairs
    /// nearest c (`solve` then returns the k eigenvalues nearest c, ascending).
    pub(crate) fn with_shift(
        op: &'a LaplaceBeltrami,
        options: EigenOptions,
        sigma: f64,
        progress: &Progress,
    ) -> Result<Self> {
        let mut this = ShiftInvertLanczos {
            op,
            options,
            sigma,
            factor: None,
            factor_seconds: 0.0,
        };
        if !this.solved_densely() {
            progress.stage("factorise", 1);
        }
        this.ensure_factor()?;
        Ok(this)
    }

    /// A tiny mesh at a positive shift is solved densely, without a factor.
    fn solved_densely(&self) -> bool {
        self.op.n() <= DENSE_MAX_VERTICES && self.sigma > 0.0
    }

    fn par(&self) -> Par {
        super::parallelism(self.options.threads)
    }

    /// Frees the factor (a sliced solve no longer needs the band's once its lowest slice is
    /// done: on 163k vertices that is 0.2 GB of the peak); [`Self::ensure_factor`] makes it
    /// again when a later solve needs it.
    pub(crate) fn release_factor(&mut self) {
        self.factor = None;
    }

    /// Factorises `L + σM` — at construction, and again after [`Self::release_factor`]
    /// (no-op when the factor is there or a tiny mesh is solved densely).
    pub(crate) fn ensure_factor(&mut self) -> Result<()> {
        if self.factor.is_none() && !self.solved_densely() {
            let t0 = Instant::now();
            self.factor = Some(ShiftedFactor::new(self.op, self.sigma, self.par())?);
            self.factor_seconds += t0.elapsed().as_secs_f64();
        }
        Ok(())
    }

    /// `out = C x = K⁻¹ M x`.
    fn apply(&self, x: MatRef<'_, f64>, mut out: MatMut<'_, f64>) {
        mass_apply(&self.op.mass, x, out.rb_mut());
        self.solve_in_place(out);
    }

    /// `x ← K⁻¹x`: groups of up to 8 columns on separate threads share the read-only factor
    /// ([`ColumnFactor::solve_in_place`]).
    fn solve_in_place(&self, out: MatMut<'_, f64>) {
        let factor = self.factor.as_ref().expect("iterative path has a factor");
        factor.solve_in_place(out, self.solve_threads());
    }

    /// One step of inverse iteration with iterative refinement of the solves, then
    /// Rayleigh–Ritz, on the first k columns of `v`, in place: columns k..3k are its scratch
    /// (the basis holds at least 3k columns), so it costs no memory but ends the iteration.
    fn polish(&self, v: MatMut<'_, f64>, k: usize) -> (Vec<f64>, Vec<f64>) {
        let (y, rest) = v.split_at_col_mut(k);
        if rest.ncols() >= 2 * k {
            let (x, r) = rest.subcols_mut(0, 2 * k).split_at_col_mut(k);
            self.polish_with(y, x, r)
        } else {
            // A slice's smaller basis: scratch of its own.
            let mut scratch = Mat::<f64>::zeros(y.nrows(), 2 * k);
            let (x, r) = scratch.as_mut().split_at_col_mut(k);
            self.polish_with(y, x, r)
        }
    }

    fn polish_with(
        &self,
        mut y: MatMut<'_, f64>,
        mut x: MatMut<'_, f64>,
        mut r: MatMut<'_, f64>,
    ) -> (Vec<f64>, Vec<f64>) {
        let k = y.ncols();
        let sigma = self.sigma;
        let op = self.op;
        mass_apply(&op.mass, y.rb(), r.rb_mut());
        x.copy_from(r.rb());
        self.solve_in_place(x.rb_mut());
        // r ← My − (L + σM)x, then x ← x + K⁻¹r.
        super::par_columns_mut(x.rb(), r.rb_mut(), |xc, rc| {
            let mut lx = vec![0.0; xc.len()];
            op.apply_stiffness(xc, &mut lx);
            let mut mx = vec![0.0; xc.len()];
            op.mass.apply(xc, &mut mx);
            for i in 0..xc.len() {
                rc[i] -= lx[i] + sigma * mx[i];
            }
        });
        self.solve_in_place(r.rb_mut());
        x += r.rb();
        // M-orthonormalise x (its columns are close to y·diag(θ): well conditioned), then
        // Rayleigh–Ritz with L; both transforms are applied in place by row chunks.
        mass_apply(&op.mass, x.rb(), r.rb_mut());
        let g = x.rb().transpose() * r.rb();
        let (s, u) = sym_eig_desc(g.as_ref());
        let t = Mat::from_fn(k, k, |i, j| u[(i, j)] / s[j].max(f64::MIN_POSITIVE).sqrt());
        restart_in_place(x.rb_mut(), t.as_ref(), k, self.par());
        super::stiffness_apply(op, x.rb(), r.rb_mut());
        let a = x.rb().transpose() * r.rb();
        let (_, w) = sym_eig_desc(a.as_ref());
        // Ascending eigenvalues of A: reverse the descending order.
        let w = Mat::from_fn(k, k, |i, j| w[(i, k - 1 - j)]);
        restart_in_place(x.rb_mut(), w.as_ref(), k, self.par());
        y.copy_from(x.rb());
        super::rayleigh_quotients_and_residuals(op, y.rb())
    }

    fn solve_threads(&self) -> usize {
        match self.options.threads {
            0 => super::available_cores(),
            t => t,
        }
    }
}

/// `out = M x` for a block of columns.
pub(crate) fn mass_apply(mass: &Mass, x: MatRef<'_, f64>, mut out: MatMut<'_, f64>) {
    for j in 0..x.ncols() {
        let xc = x.col(j);
        let mut oc = out.rb_mut().col_mut(j);
        match mass {
            Mass::Lumped(d) => {
                for i in 0..d.len() {
                    oc[i] = d[i] * xc[i];
                }
            }
            Mass::Fem(m) => {
                for i in 0..m.n {
                    let mut s = 0.0;
                    for p in m.row_ptr[i]..m.row_ptr[i + 1] {
                        s += m.vals[p] * xc[m.cols[p] as usize];
                    }
                    oc[i] = s;
                }
            }
        }
    }
}

/// A small seeded generator (SplitMix64) for start blocks: reproducible, no dependency.
pub(crate) struct SplitMix64(pub u64);

impl SplitMix64 {
    pub(crate) fn next_f64(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    }
}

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

impl EigenSolver for ShiftInvertLanczos<'_> {
    fn solve(&mut self, k: usize, progress: &Progress) -> Result<Eigenpairs> {
        super::with_threads(self.options.threads, || {
            // Slicing asks for k ≥ 5 slices of pairs and k < n/4: k is valid there, and
            // `solve_band` checks it otherwise.
            // (Its lowest slice factorises again if an earlier solve released the factor.)
            if self.sigma > 0.0
                && !self.solved_densely()
                && super::slicing::wanted(self.op.n(), k, &self.options)
            {
                let (op, options) = (self.op, self.options.clone());
                if let Some(pairs) = super::slicing::solve(self, op, k, &options, progress)? {
                    return Ok(pairs);
                }
                // An inconsistency (a count not met): one band, which needs no counts.
            }
            self.solve_band(k, progress)
        })
    }
}

impl ShiftInvertLanczos<'_> {
    /// The shift σ of `L + σM`.
    pub(crate) fn shift(&self) -> f64 {
        self.sigma
    }

    /// Runs `f` with `threads` helper threads and the tolerance scaled by `tolerance_factor`.
    pub(crate) fn tuned<R>(
        &mut self,
        threads: usize,
        tolerance_factor: f64,
        f: impl FnOnce(&mut Self) -> R,
    ) -> R {
        let saved = self.options.clone();
        self.options.threads = threads;
        self.options.tolerance *= tolerance_factor;
        let r = f(self);
        self.options = saved;
        r
    }

    /// The k eigenpairs nearest −σ (for σ > 0: the lowest k) in one Krylov basis.
    pub(crate) fn solve_band(&mut self, k: usize, progress: &Progress) -> Result<Eigenpairs> {
        self.solve_band_sized(k, k, progress)
    }

    /// Columns of the workspace a solve of `k` pairs with its basis sized for `sized_for`
    /// takes: the Krylov basis of 3× `sized_for` (measured best against 2× and 4× on
    /// spheres: fewer restarts, and the extra orthogonalisation costs less than the solves it
    /// saves; slices, whose wanted pairs lie on both sides of the shift, converged far slower
    /// with 2×) and the next block.
    pub(crate) fn workspace_columns(k: usize, sized_for: usize, block_size: usize) -> usize {
        let b = block_size.clamp(1, 256);
        (3 * sized_for.max(k)).max(k + 3 * b).div_ceil(b) * b + b
    }

    /// [`Self::solve_band`] with the basis sized for `sized_for ≥ k` pairs: a slice asks for
    /// exactly the pairs it owns and gets a guard's worth of extra basis to converge them,
    /// without waiting for the guard pairs themselves.
    pub(crate) fn solve_band_sized(
        &mut self,
        k: usize,
        sized_for: usize,
        progress: &Progress,
    ) -> Result<Eigenpairs> {
        check_k(self.op, k)?;
        let n = self.op.n();
        let columns = Self::workspace_columns(k, sized_for, self.options.block_size);
        self.ensure_factor()?;
        let dense = self.factor.is_none() || use_dense(n, columns);
        // Iterative: the Krylov basis and its blocks.
        super::check_solve_memory(n, k, dense, columns + 2 * self.options.block_size)?;
        if dense {
            return self.solve_densely(k);
        }
        let mut v = Mat::<f64>::zeros(n, columns);
        let (values, residuals, stats) =
            self.solve_band_into(k, sized_for, progress, v.as_mut())?;
        v.truncate(n, k);
        Ok(Eigenpairs {
            values,
            vectors: v,
            residuals,
            stats,
        })
    }

    fn solve_densely(&self, k: usize) -> Result<Eigenpairs> {
        let n = self.op.n();
        if self.sigma < 0.0 {
            return Err(Error::Numerical(format!(
                "a shifted solve of {k} pairs is too large for a mesh of {n} vertices"
            )));
        }
        let mut pairs = dense::solve(self.op, k)?;
        pairs.stats.shift = self.sigma;
        Ok(pairs)
    }

    /// The iterative band solve in a workspace of the caller's (at least
    /// [`Self::workspace_columns`] columns): the k pairs end in its first k columns, in
    /// ascending order, and their values and residuals are returned. A sliced solve lends
    /// each slice the not yet filled columns of the result, so no slice has a basis of its
    /// own beside it.
    pub(crate) fn solve_band_into(
        &mut self,
        k: usize,
        sized_for: usize,
        progress: &Progress,
        workspace: MatMut<'_, f64>,
    ) -> Result<(Vec<f64>, Vec<f64>, SolveStats)> {
        check_k(self.op, k)?;
        self.ensure_factor()?;
        let n = self.op.n();
        let b = self.options.block_size.clamp(1, 256);
        let columns = Self::workspace_columns(k, sized_for, b);
        if workspace.nrows() != n || workspace.ncols() < columns {
            return Err(Error::Numerical(format!(
                "eigensolver workspace of {} columns, {columns} needed",
                workspace.ncols()
            )));
        }
        if self.factor.is_none() || use_dense(n, columns) {
            let pairs = self.solve_densely(k)?;
            let mut workspace = workspace;
            workspace
                .rb_mut()
                .subcols_mut(0, k)
                .copy_from(&pairs.vectors);
            return Ok((pairs.values, pairs.residuals, pairs.stats));
        }
        let m = columns - b;
        let mut v = workspace.subcols_mut(0, columns);
        // Kept Ritz vectors after a restart; m − keep must be whole blocks.
        let keep = m - ((m - k) / 2).div_ceil(b).max(1) * b;
        let ortho = BlockOrtho::new(&self.op.mass, self.options.threads);
        let mut stats = SolveStats {
            backend: "cpu".into(),
            method: "shift-invert block Lanczos (thick restart)".into(),
            shift: self.sigma,
            basis_size: m,
            factor_seconds: self.factor_seconds,
            factor_nnz: self.factor.as_ref().map_or(0, ShiftedFactor::nnz),
            ..Default::default()
        };
        let mut rng = SplitMix64(self.options.seed);
        let mut h = Mat::<f64>::zeros(m + b, m + b);
        let mut z = Mat::<f64>::zeros(n, b);
        for j in 0..b {
            for i in 0..n {
                v[(i, j)] = rng.next_f64();
            }
        }
        {
            let (none, first) = v.as_mut().split_at_col_mut(0);
            ortho.extend(none.rb(), first.subcols_mut(0, b), z.as_mut(), &mut rng, 0);
        }
        // Convergence is judged on the Krylov estimate first, then confirmed in f64.
        let krylov_tol = 0.1 * self.options.tolerance;
        let mut start = 0; // first column of the block to expand next
        progress.stage("eigen", k as u64);
        for restart in 0..self.options.max_restarts {
            stats.iterations = restart + 1;
            let mut since_check = 0;
            let mut early: Option<Ritz> = None;
            // The block expanded first after a restart couples to every kept Ritz vector;
            // later ones, by the three-term recurrence, only to the last two blocks.
            let cycle_start = start;
            while start + b <= m {
                let t = Instant::now();
                let (done, mut rest) = v.as_mut().split_at_col_mut(start + b);
                let x = done.rb().subcols(start, b);
                let w = rest.rb_mut().subcols_mut(0, b);
                self.apply(x, w);
                stats.operator_applications += b;
                stats.apply_seconds += t.elapsed().as_secs_f64();
                let t = Instant::now();
                let local_from = if start == cycle_start { 0 } else { start - b };
                let (coef, r) = ortho.extend(
                    done.rb(),
                    rest.subcols_mut(0, b),
                    z.as_mut(),
                    &mut rng,
                    local_from,
                );
                h.as_mut()
                    .submatrix_mut(0, start, start + b, b)
                    .copy_from(&coef);
                h.as_mut()
                    .submatrix_mut(start + b, start, b, b)
                    .copy_from(&r);
                stats.orthogonalise_seconds += t.elapsed().as_secs_f64();
                start += b;
                since_check += 1;
                progress.check()?;
                // A Rayleigh–Ritz check every few blocks once the basis could hold the answer:
                // it costs one small eigenproblem and saves the rest of the cycle.
                if start < m && start >= 2 * k && since_check >= 4 {
                    since_check = 0;
                    let t = Instant::now();
                    let ritz = Ritz::new(h.as_ref(), start, b, k, krylov_tol);
                    stats.rayleigh_ritz_seconds += t.elapsed().as_secs_f64();
                    if ritz.converged >= k {
                        early = Some(ritz);
                        break;
                    }
                }
            }
            let t = Instant::now();
            let m_used = start;
            let Ritz {
                theta,
                vectors: s,
                coupling,
                converged,
            } = match early {
                Some(r) => r,
                None => Ritz::new(h.as_ref(), m_used, b, k, krylov_tol),
            };
            progress.set(
                converged as u64,
                format!("restart {restart}, basis {m_used}"),
            );
            stats.rayleigh_ritz_seconds += t.elapsed().as_secs_f64();
            // Thick restart: keep the best Ritz vectors and the residual block. Once k have
            // converged, keep just (about) k: they are then the answer, in the basis' own first
            // columns (no second N×k matrix), and if the f64 check disagrees with the Krylov
            // estimate the iteration simply goes on from this restart.
            let done = converged >= k;
            let kept = if done {
                m_used - ((m_used - k) / b) * b
            } else {
                keep
            };
            let t = Instant::now();
            restart_in_place(v.as_mut(), s.as_ref().subcols(0, kept), m_used, ortho.par);
            let residual_block = v.as_ref().subcols(m_used, b).to_owned();
            v.as_mut().subcols_mut(kept, b).copy_from(&residual_block);
            h.fill(0.0);
            for i in 0..kept {
                h[(i, i)] = theta[i];
            }
            let c = coupling.as_ref().subcols(0, kept);
            h.as_mut().submatrix_mut(kept, 0, b, kept).copy_from(c);
            h.as_mut()
                .submatrix_mut(0, kept, kept, b)
                .copy_from(c.transpose());
            start = kept;
            stats.rayleigh_ritz_seconds += t.elapsed().as_secs_f64();
            if done {
                let t = Instant::now();
                let y = v.as_ref().subcols(0, k);
                let (mut values, mut residuals) =
                    super::rayleigh_quotients_and_residuals(self.op, y);
                let mut worst = residuals.iter().cloned().fold(0.0, f64::max);
                if worst > self.options.tolerance {
                    // Rounding in the factor (about ε·cond(L + σM)) can leave residuals above
                    // the target on fine, irregular meshes whatever the Krylov estimate says
                    // (the 435k dragon: 2e-7): one step of refined inverse iteration with
                    // Rayleigh–Ritz removes it (dragon: 1.9e-9).
                    (values, residuals) = self.polish(v.as_mut(), k);
                    worst = residuals.iter().cloned().fold(0.0, f64::max);
                    stats.polished = true;
                }
                stats.residual_seconds += t.elapsed().as_secs_f64();
                if worst <= self.options.tolerance {
                    progress.finish();
                    let (values, residuals) =
                        sort_pairs_in_place(values, v.subcols_mut(0, k), residuals);
                    return Ok((values, residuals, stats));
                }
                let mut order: Vec<usize> = (0..k).collect();
                order.sort_by(|&a, &b| residuals[b].total_cmp(&residuals[a]));
                let worst_pairs: Vec<String> = order
                    .iter()
                    .take(3)
                    .map(|&i| format!("λ = {:.4e}: {:.1e}", values[i], residuals[i]))
                    .collect();
                return Err(Error::Numerical(format!(
                    "eigensolver reached relative residual {worst:.2e}, not the target {:.1e} (worst pairs {}): \
                     rounding in L + σM limits the accuracy on this mesh (slivers?); use --tolerance {:.0e}",
                    self.options.tolerance,
                    worst_pairs.join(", "),
                    (worst * 2.0).max(1e-12),
                )));
            }
        }
        Err(Error::Numerical(format!(
            "eigensolver did not converge in {} restarts",
            self.options.max_restarts
        )))
    }
}

/// Ritz values and vectors of the leading `m×m` projected matrix, with each pair's coupling
/// to the residual block and how many of the first k pass the Krylov estimate.
struct Ritz {
    theta: Vec<f64>,
    vectors: Mat<f64>,
    /// b×m: residual block coefficients of each Ritz pair.
    coupling: Mat<f64>,
    converged: usize,
}

impl Ritz {
    fn new(h: MatRef<'_, f64>, m: usize, b: usize, k: usize, tol: f64) -> Self {
        let (theta, s) = sym_eig_desc(h.submatrix(0, 0, m, m));
        // Largest |θ| first: the eigenvalues nearest the shift (all θ > 0 for a positive
        // definite L + σM, where this is the descending order already).
        let (theta, s) = if theta.last().is_some_and(|&t| t < 0.0) {
            let mut order: Vec<usize> = (0..m).collect();
            order.sort_by(|&a, &b| theta[b].abs().total_cmp(&theta[a].abs()));
            let s = Mat::from_fn(m, m, |i, j| s[(i, order[j])]);
            (order.iter().map(|&j| theta[j]).collect::<Vec<_>>(), s)
        } else {
            (theta, s)
        };
        let r_last = h.submatrix(m, m - b, b, b).to_owned();
        let s_last = s.as_ref().submatrix(m - b, 0, b, m).to_owned();
        let coupling = &r_last * &s_last;
        let estimate = |i: usize| coupling.col(i).norm_l2() / theta[i].abs().max(f64::MIN_POSITIVE);
        let converged = (0..k.min(m)).take_while(|&i| estimate(i) <= tol).count();
        Ritz {
            theta,
            vectors: s,
            coupling,
            converged,
        }
    }
}

/// `v[:, :p] ← v[:, :m] · s` (s is m×p) in row chunks, so no second N×p matrix is needed.
fn restart_in_place(mut v: MatMut<'_, f64>, s: MatRef<'_, f64>, m: usize, par: Par) {
    let (n, p) = (v.nrows(), s.ncols());
    let chunk = 2048;
    let mut tmp = Mat::<f64>::zeros(chunk, p);
    let mut r0 = 0;
    while r0 < n {
        let rows = chunk.min(n - r0);
        let mut t = tmp.as_mut().subrows_mut(0, rows);
        matmul(
            t.rb_mut(),
            Accum::Replace,
            v.rb().submatrix(r0, 0, rows, m),
            s,
            1.0,
            par,
        );
        v.rb_mut().submatrix_mut(r0, 0, rows, p).copy_from(t.rb());
        r0 += rows;
    }
}

/// Orders pairs by ascending eigenvalue (Rayleigh quotients can swap near-equal Ritz values),
/// permuting the columns in place.
pub(crate) fn sorted_pairs(
    values: Vec<f64>,
    mut y: Mat<f64>,
    residuals: Vec<f64>,
) -> (Vec<f64>, Mat<f64>, Vec<f64>) {
    let (values, residuals) = sort_pairs_in_place(values, y.as_mut(), residuals);
    (values, y, residuals)
}

/// [`sorted_pairs`] on borrowed columns.
pub(crate) fn sort_pairs_in_place(
    values: Vec<f64>,
    y: MatMut<'_, f64>,
    residuals: Vec<f64>,
) -> (Vec<f64>, Vec<f64>) {
    let mut order: Vec<usize> = (0..values.len()).collect();
    order.sort_by(|&a, &b| values[a].total_cmp(&values[b]));
    permute_columns(y, &order);
    let sorted = order.iter().map(|&j| values[j]).collect();
    let res = order.iter().map(|&j| residuals[j]).collect();
    (sorted, res)
}

/// `y[:, d] ← y[:, order[d]]` for every d (`order` a permutation of the first columns), in
/// place, cycle by cycle with one spare column.
pub(crate) fn permute_columns(mut y: MatMut<'_, f64>, order: &[usize]) {
    let n = y.nrows();
    let mut placed = vec![false; order.len()];
    let mut spare = vec![0.0; n];
    let column = |y: &MatMut<'_, f64>, j: usize, out: &mut [f64]| {
        for (i, o) in out.iter_mut().enumerate() {
            *o = y[(i, j)];
        }
    };
    let mut moving = vec![0.0; n];
    for first in 0..order.len() {
        if placed[first] || order[first] == first {
            placed[first] = true;
            continue;
        }
        column(&y, first, &mut spare);
        let mut dst = first;
        loop {
            let src = order[dst];
            placed[dst] = true;
            if src == first {
                y.rb_mut()
                    .col_mut(dst)
                    .copy_from(faer::ColRef::from_slice(&spare));
                break;
            }
            column(&y, src, &mut moving);
            y.rb_mut()
                .col_mut(dst)
                .copy_from(faer::ColRef::from_slice(&moving));
            dst = src;
        }
    }
}

/// `λ_j = φ_jᵀLφ_j / φ_jᵀMφ_j` in f64 (L in edge-difference form).
pub(crate) fn rayleigh_quotients(op: &LaplaceBeltrami, y: MatRef<'_, f64>) -> Vec<f64> {
    let n = op.n();
    super::par_columns(y, |_, x| {
        let mut lx = vec![0.0; n];
        let mut mx = vec![0.0; n];
        op.apply_stiffness(x, &mut lx);
        op.mass.apply(x, &mut mx);
        let num: f64 = x.iter().zip(&lx).map(|(a, b)| a * b).sum();
        let den: f64 = x.iter().zip(&mx).map(|(a, b)| a * b).sum();
        num / den
    })
}
