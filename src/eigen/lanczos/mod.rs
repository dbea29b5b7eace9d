//! Shift-invert block Lanczos with thick restarts (the CPU backend).
//!
//! With `K = L + σM = RᵀR` (sparse Cholesky), the operator `C = K⁻¹M` is self-adjoint in
//! the M-inner product and has eigenvalues `θ = 1/(λ + σ)`: the lowest λ become the largest,
//! best separated θ, so a Krylov method finds them in few steps and never misses a member of
//! a cluster the block can see. The basis is kept M-orthonormal with two passes of block
//! classical Gram–Schmidt (BLAS-3) and SVQB inside each block; when it is full, the best
//! Ritz vectors are kept (thick restart, Krylov–Schur style) and the iteration goes on. Final
//! eigenvalues are Rayleigh quotients and every residual is checked explicitly in f64.

pub(crate) mod filter;
mod plan;
use plan::MEMORY_BOUND_BASIS_BYTES;
mod polish;
use super::base::columns::{mass_apply, restart_in_place, sort_pairs_in_place};
use super::base::dense::{self, DENSE_MAX_VERTICES, use_dense};
use super::base::machine::{available_cores, check_solve_memory, parallelism, split_columns};
use super::base::ortho::BlockOrtho;
use super::base::random::SplitMix64;
use super::base::residual::rayleigh_quotients_and_residuals_in;
use super::base::shifted::ShiftedFactor;
use super::base::small_eigen::sym_eig_desc;
use super::base::team;
use super::pairs::{EigenOptions, Eigenpairs, SolveStats, check_k};
use crate::error::{Error, Result};
use crate::operator::{LaplaceBeltrami, Mass};
use crate::progress::Progress;
use faer::prelude::*;
use faer::sparse::linalg::cholesky::SymbolicCholesky;
use faer::{Mat, MatMut, MatRef, Par};
pub(crate) use filter::Filter;
use polish::POLISH_ABOVE;
use std::borrow::Cow;
use std::sync::Arc;
use std::time::Instant;

/// The CPU backend: factorise once, then solve for any k.
pub struct ShiftInvertLanczos<'a> {
    pub(super) op: &'a LaplaceBeltrami,
    pub(super) options: EigenOptions,
    pub(super) sigma: f64,
    factor: Option<ShiftedFactor>,
    /// The ordering and symbolic factor, shared by the factorisations at every shift (and
    /// with a sliced solve's slices and inertia counts).
    symbolic: Option<Arc<SymbolicCholesky<usize>>>,
    factor_seconds: f64,
    /// The Chebyshev filter of the band solve under way (None: plain shift-invert).
    pub(super) filter: Option<Filter>,
    /// Solving a slice of a sliced solve ([`Self::into_slice`]): a smooth start block.
    slice: bool,
    /// The eigenvalue interval `(lo, hi]` a slice owns (see [`Self::owning`]).
    interval: Option<(f64, f64)>,
    /// The band solve under way is memory-bound ([`Self::memory_bound_for`]): a basis of 2k
    /// (or as many columns as the memory here holds, down to k and two blocks) in blocks of
    /// at most [`plan::MEMORY_BOUND_BLOCK`].
    memory_bound: bool,
    /// The basis size past which a band solve is memory-bound (tests lower it).
    memory_bound_bytes: f64,
    /// The threads the factor's elimination tree was split for (its solves of narrow blocks
    /// need the split to use every thread).
    factor_split: usize,
    /// The factor's renumbered copy for a split fits beside it (else a memory-bound solve
    /// takes the usual blocks on an unsplit factor).
    split_fits: bool,
    /// The most workspace columns the memory here holds beside the factor (None: no cap),
    /// for a memory-bound solve's basis ([`Self::plan_band`]).
    basis_cap: Option<usize>,
    /// The bytes of memory available, where a test sets them (None: the machine's).
    memory_for_tests: Option<f64>,
}

impl<'a> ShiftInvertLanczos<'a> {
    /// The band solver at σ = [`LaplaceBeltrami::natural_shift`]. It factorises when first
    /// asked for pairs, at the shift that request wants (a filtered solve wants its own).
    pub fn new(
        op: &'a LaplaceBeltrami,
        options: EigenOptions,
        _progress: &Progress,
    ) -> Result<Self> {
        Ok(ShiftInvertLanczos {
            op,
            options,
            sigma: op.natural_shift(),
            factor: None,
            symbolic: None,
            factor_seconds: 0.0,
            filter: None,
            slice: false,
            interval: None,
            memory_bound: false,
            memory_bound_bytes: MEMORY_BOUND_BASIS_BYTES,
            factor_split: 0,
            split_fits: true,
            basis_cap: None,
            memory_for_tests: None,
        })
    }

    /// Factorises `L + σM` for any σ: σ > 0 gives the lowest pairs, σ = −c the pairs
    /// nearest c (`solve` then returns the k eigenvalues nearest c, ascending).
    ///
    /// `symbolic`: the symbolic factor of another solver on the same operator (its ordering
    /// serves every shift), or None to make one.
    pub(crate) fn with_shift(
        op: &'a LaplaceBeltrami,
        options: EigenOptions,
        sigma: f64,
        symbolic: Option<Arc<SymbolicCholesky<usize>>>,
        progress: &Progress,
    ) -> Result<Self> {
        let mut this = ShiftInvertLanczos {
            op,
            options,
            sigma,
            factor: None,
            symbolic,
            factor_seconds: 0.0,
            filter: None,
            slice: false,
            interval: None,
            memory_bound: false,
            memory_bound_bytes: MEMORY_BOUND_BASIS_BYTES,
            factor_split: 0,
            split_fits: true,
            basis_cap: None,
            memory_for_tests: None,
        };
        this.ensure_factor_shown(progress)?;
        Ok(this)
    }

    /// [`Self::ensure_factor`], shown as a stage when it has work to do.
    pub(super) fn ensure_factor_shown(&mut self, progress: &Progress) -> Result<()> {
        if self.factor.is_none() && !self.solved_densely() {
            progress.stage("factorise", 1);
        }
        self.ensure_factor()
    }

    /// Moves the solver to shift σ (the factor is made again when next needed).
    pub(super) fn set_shift(&mut self, sigma: f64) {
        if sigma != self.sigma {
            self.sigma = sigma;
            self.factor = None;
        }
    }

    /// The symbolic factor (made on first use), shareable with other solvers on the same
    /// operator.
    pub(crate) fn symbolic(&mut self) -> Result<&Arc<SymbolicCholesky<usize>>> {
        if self.symbolic.is_none() {
            let t0 = Instant::now();
            self.symbolic = Some(Arc::new(ShiftedFactor::analyse(self.op)?));
            self.factor_seconds += t0.elapsed().as_secs_f64();
        }
        Ok(self.symbolic.as_ref().expect("made above"))
    }

    /// A tiny mesh at a positive shift is solved densely, without a factor.
    pub(super) fn solved_densely(&self) -> bool {
        self.op.n() <= DENSE_MAX_VERTICES && self.sigma > 0.0
    }

    fn par(&self) -> Par {
        parallelism(self.options.threads)
    }

    /// Frees the factor (a sliced solve no longer needs the band's once its lowest slice is
    /// done: on 163k vertices that is 0.2 GB of the peak); [`Self::ensure_factor`] makes it
    /// again when a later solve needs it.
    pub(crate) fn release_factor(&mut self) {
        self.factor = None;
    }

    /// Factorises `L + σM` — when first needed, and again after [`Self::release_factor`] or a
    /// change of shift (no-op when the factor is there or a tiny mesh is solved densely).
    pub(crate) fn ensure_factor(&mut self) -> Result<()> {
        if self.factor.is_none() && !self.solved_densely() {
            let (op, sigma, par) = (self.op, self.sigma, self.par());
            self.symbolic()?;
            // Blocks too narrow for 8 columns on every thread are swept subtree by subtree.
            let threads = self.solve_threads();
            let split_for = if self.block_size().div_ceil(8) < threads && self.split_fits {
                threads
            } else {
                1
            };
            let t0 = Instant::now();
            let symbolic = self.symbolic.as_ref().expect("made above");
            self.factor = Some(ShiftedFactor::with_symbolic(
                op, symbolic, sigma, par, split_for,
            )?);
            self.factor_split = split_for;
            self.factor_seconds += t0.elapsed().as_secs_f64();
        }
        Ok(())
    }

    /// `out = C x = K⁻¹ M x`, in the basis' coordinates.
    fn apply(&self, frame: &Frame, x: MatRef<'_, f64>, mut out: MatMut<'_, f64>) {
        mass_apply(&frame.mass, x, out.rb_mut());
        let factor = self.factor.as_ref().expect("iterative path has a factor");
        if frame.ordered {
            factor.solve_in_place_ordered(out, self.solve_threads());
        } else {
            factor.solve_in_place(out, self.solve_threads());
        }
    }

    /// The coordinates of a band solve's basis: the factor's row order where the mass is
    /// lumped (a diagonal is simply reordered), which spares every solve the gather and
    /// scatter through the ordering; the mesh's otherwise.
    fn frame(&self) -> Frame<'a> {
        match (&self.op.mass, &self.factor) {
            (Mass::Lumped(d), Some(f)) => Frame {
                mass: Cow::Owned(Mass::Lumped(
                    f.ordering().iter().map(|&i| d[i as usize]).collect(),
                )),
                ordered: true,
            },
            _ => Frame {
                mass: Cow::Borrowed(&self.op.mass),
                ordered: false,
            },
        }
    }

    /// Vectors of a basis in `frame`'s coordinates → the mesh's (in place, column by column).
    fn to_mesh_order(&self, frame: &Frame, y: MatMut<'_, f64>) {
        if !frame.ordered {
            return;
        }
        let order = self
            .factor
            .as_ref()
            .expect("an ordered frame has a factor")
            .ordering();
        let parts = self.solve_threads().min(y.ncols());
        let pieces: Vec<_> = split_columns(y, parts)
            .into_iter()
            .map(|(_, p)| p)
            .collect();
        team::for_each(pieces, |mut piece| {
            let mut row = vec![0.0; piece.nrows()];
            for c in 0..piece.ncols() {
                let mut col = piece.rb_mut().col_mut(c);
                for (i, &o) in order.iter().enumerate() {
                    row[o as usize] = col[i];
                }
                for (i, &v) in row.iter().enumerate() {
                    col[i] = v;
                }
            }
        });
    }

    /// `out = T_d(2C/a − I) x` by the three-term recurrence `T_{j+1} = 2(2C/a − I)T_j −
    /// T_{j−1}`: one application of C per degree; `prev` and `cur` are N×b scratch.
    fn apply_filtered(
        &self,
        frame: &Frame,
        f: Filter,
        x: MatRef<'_, f64>,
        mut out: MatMut<'_, f64>,
        prev: &mut Mat<f64>,
        cur: &mut Mat<f64>,
    ) {
        let s = 2.0 / f.a;
        prev.copy_from(x);
        // T_1 x = (2C/a − I) x.
        self.apply(frame, x, cur.as_mut());
        for j in 0..x.ncols() {
            let xc = x.col(j);
            let mut cc = cur.col_mut(j);
            for i in 0..xc.nrows() {
                cc[i] = s * cc[i] - xc[i];
            }
        }
        for _ in 1..f.degree {
            self.apply(frame, cur.as_ref(), out.rb_mut());
            // prev ← T_{j+1} = 2(s·C T_j − T_j) − T_{j−1}, then swap: cur holds T_{j+1}.
            for j in 0..x.ncols() {
                let (oc, cc) = (out.rb().col(j), cur.col(j));
                let mut pc = prev.col_mut(j);
                for i in 0..oc.nrows() {
                    pc[i] = 2.0 * (s * oc[i] - cc[i]) - pc[i];
                }
            }
            std::mem::swap(prev, cur);
        }
        out.copy_from(cur.as_ref());
    }

    /// `x ← K⁻¹x`: groups of up to 8 columns on separate threads share the read-only factor
    /// ([`crate::eigen::base::trisolve::ColumnFactor::solve_in_place`]).
    fn solve_in_place(&self, out: MatMut<'_, f64>) {
        let factor = self.factor.as_ref().expect("iterative path has a factor");
        factor.solve_in_place(out, self.solve_threads());
    }

    /// λ₁ for the relative residuals (`None`: the band's own second value). An interior
    /// slice (shifted into the spectrum) holds eigenvalues above the first positive slice
    /// boundary, all at least the mesh's λ₁: scaled by λ itself, its residuals are those
    /// of the whole sliced result, which can then reuse them.
    fn lambda1(&self) -> Option<f64> {
        (self.slice && self.sigma < 0.0).then_some(0.0)
    }

    fn solve_threads(&self) -> usize {
        match self.options.threads {
            0 => available_cores(),
            t => t,
        }
    }
}

impl ShiftInvertLanczos<'_> {
    /// The shift σ of `L + σM`.
    pub(crate) fn shift(&self) -> f64 {
        self.sigma
    }

    /// Runs `f` with `threads` helper threads and the tolerance scaled by `tolerance_factor`,
    /// as a slice ([`Self::into_slice`]).
    pub(crate) fn tuned<R>(
        &mut self,
        threads: usize,
        tolerance_factor: f64,
        f: impl FnOnce(&mut Self) -> R,
    ) -> R {
        let saved = (self.options.clone(), self.slice);
        self.options.threads = threads;
        self.options.tolerance *= tolerance_factor;
        self.slice = true;
        let r = f(self);
        (self.options, self.slice) = saved;
        r
    }

    /// Marks this solver as a slice's: its band solves start from a smooth block. Slices
    /// converge to a tenth of the tolerance, and there a random start block's
    /// high-frequency part, which L amplifies, left 4 of 10 slices' residuals above it for
    /// a refining step (k = 1000 on the 163k sphere: 82 s with the smooth start, 99–102 s
    /// without). At the plain band's own tolerance the random start is the faster
    /// (k = 100 on 163k: 6.7–7.5 s against 7.8 s, whose first f64 check then missed).
    pub(crate) fn into_slice(mut self) -> Self {
        self.slice = true;
        self
    }

    /// Makes a band solve own the interval `(lo, hi]` (its k pairs are the inertia count
    /// of it): it stops only when the k converged Ritz values nearest the shift all lie
    /// inside. Without this, k converged values with one beyond the interval's edge end the
    /// iteration while an eigenvalue of the interval's own has not yet emerged in the
    /// basis, and the slice's count is not met.
    pub(crate) fn owning(&mut self, interval: Option<(f64, f64)>) {
        self.interval = interval;
    }

    /// How many of the leading (nearest the shift) Ritz values lie in the owned interval,
    /// with a relative slack of [`OWNED_SLACK`] at its ends (a value that close is left to
    /// the slicer, which merges slices across a boundary in a cluster).
    fn leading_owned(&self, theta: &[f64]) -> usize {
        let Some((lo, hi)) = self.interval else {
            return theta.len();
        };
        let scale = if lo.is_finite() {
            lo.abs().max(hi.abs())
        } else {
            hi.abs()
        };
        let slack = OWNED_SLACK * scale;
        theta
            .iter()
            .take_while(|&&t| {
                let lambda = 1.0 / t - self.sigma;
                lambda > lo - slack && lambda <= hi + slack
            })
            .count()
    }

    /// The k eigenpairs nearest −σ (for σ > 0: the lowest k) in one Krylov basis.
    pub(crate) fn solve_band(&mut self, k: usize, progress: &Progress) -> Result<Eigenpairs> {
        self.solve_band_sized(k, k, progress)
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
        self.solve_band_try(k, sized_for, progress)?
            .ok_or_else(filter_without_window)
    }

    /// [`Self::solve_band_sized`]; None when a filtered solve finds fewer than k eigenvalues
    /// below its window's edge.
    pub(super) fn solve_band_try(
        &mut self,
        k: usize,
        sized_for: usize,
        progress: &Progress,
    ) -> Result<Option<Eigenpairs>> {
        check_k(self.op, k)?;
        let n = self.op.n();
        self.plan_band_sized(k, sized_for)?;
        // The factor first: the block size depends on it.
        self.ensure_factor()?;
        let columns = self.band_workspace_columns(k, sized_for);
        let dense = self.factor.is_none() || use_dense(n, columns);
        // Iterative: the Krylov basis and its blocks (and a filter's two).
        check_solve_memory(n, k, dense, columns + self.scratch_columns())?;
        if dense {
            return self.solve_densely(k).map(Some);
        }
        let mut v = Mat::<f64>::zeros(n, columns);
        let Some((values, residuals, stats)) =
            self.solve_band_into_try(k, sized_for, progress, v.as_mut())?
        else {
            return Ok(None);
        };
        v.truncate(n, k);
        Ok(Some(Eigenpairs {
            values,
            vectors: v,
            residuals,
            stats,
        }))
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
    ) -> Result<BandPairs> {
        // A caller's workspace is sized for the usual basis (a sliced solve's result).
        self.memory_bound = false;
        self.solve_band_into_try(k, sized_for, progress, workspace)?
            .ok_or_else(filter_without_window)
    }

    /// [`Self::solve_band_into`]; None when a filtered solve finds fewer than k
    /// eigenvalues below its window's edge (its caller then solves without the filter).
    /// The workspace is [`Self::band_workspace_columns`] wide at least.
    fn solve_band_into_try(
        &mut self,
        k: usize,
        sized_for: usize,
        progress: &Progress,
        workspace: MatMut<'_, f64>,
    ) -> Result<Option<BandPairs>> {
        check_k(self.op, k)?;
        self.ensure_factor()?;
        let n = self.op.n();
        let b = self.block_size();
        let columns = self.band_workspace_columns(k, sized_for);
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
            return Ok(Some((pairs.values, pairs.residuals, pairs.stats)));
        }
        let m = columns - b;
        let mut v = workspace.subcols_mut(0, columns);
        // Kept Ritz vectors after a restart; m − keep must be whole blocks.
        let keep = m - ((m - k) / 2).div_ceil(b).max(1) * b;
        let frame = self.frame();
        let ortho = BlockOrtho::new(&frame.mass, self.options.threads);
        let mut stats = SolveStats {
            backend: "cpu".into(),
            method: match self.filter {
                None => "shift-invert block Lanczos (thick restart)".into(),
                Some(f) => format!(
                    "shift-invert block Lanczos (thick restart), Chebyshev filter of degree {} below λ = {:.4e}",
                    f.degree, f.edge
                ),
            },
            shift: self.sigma,
            basis_size: m,
            basis_wanted: self
                .uncapped_basis(k, sized_for)
                .filter(|&w| w > m)
                .unwrap_or(0),
            factor_seconds: self.factor_seconds,
            factor_nnz: self.factor.as_ref().map_or(0, ShiftedFactor::nnz),
            ..Default::default()
        };
        let mut rng = SplitMix64(self.options.seed);
        let mut h = Mat::<f64>::zeros(m + b, m + b);
        let mut z = Mat::<f64>::zeros(n, b);
        // A filter's two previous Chebyshev terms.
        let mut terms = self
            .filter
            .map(|_| (Mat::<f64>::zeros(n, b), Mat::<f64>::zeros(n, b)));
        // The first Rayleigh–Ritz check: a filtered basis holds the answer far earlier.
        let first_check = if self.filter.is_some() {
            k + k / 4
        } else {
            2 * k
        };
        for j in 0..b {
            for i in 0..n {
                v[(i, j)] = rng.next_f64();
            }
        }
        if self.filter.is_some() || self.slice {
            // A smooth start block, C² of a random one. The filter neither damps nor grows
            // the high-frequency bulk (|p| ≤ 1 there), so whatever of it the start block
            // holds stays in the Ritz vectors at the level of their filtered residual, and
            // L multiplies it by λ up to the mesh's largest: a random start left residuals
            // of ~1e-8 for a polish step to remove (k = 300 on 41k vertices). Slices: see
            // [`Self::into_slice`].
            for _ in 0..2 {
                self.apply(&frame, v.rb().subcols(0, b), z.as_mut());
                v.as_mut().subcols_mut(0, b).copy_from(z.rb());
            }
            stats.operator_applications += 2 * b;
        }
        {
            let (none, first) = v.as_mut().split_at_col_mut(0);
            ortho.extend(none.rb(), first.subcols_mut(0, b), z.as_mut(), &mut rng, 0);
        }
        // Convergence is judged on the Krylov estimate first, then confirmed in f64.
        // A filtered solve's estimate bounds C's residual, not L's, as loosely (k = 300 on
        // the 163k sphere: a 0.1 margin let a 6 s polish step run, 0.01 needed 96 more
        // solves and none).
        let margin = if self.filter.is_some() { 0.01 } else { 0.1 };
        let krylov_tol = margin * self.options.tolerance;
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
                match (self.filter, terms.as_mut()) {
                    (Some(f), Some((prev, cur))) => {
                        self.apply_filtered(&frame, f, x, w, prev, cur);
                        stats.operator_applications += b * f.degree;
                    }
                    _ => {
                        self.apply(&frame, x, w);
                        stats.operator_applications += b;
                    }
                }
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
                if start < m && start >= first_check && since_check >= 4 {
                    since_check = 0;
                    let t = Instant::now();
                    let mut ritz = Ritz::new(h.as_ref(), start, b, k, krylov_tol, self.filter);
                    ritz.converged = ritz.converged.min(self.leading_owned(&ritz.theta));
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
                None => {
                    let mut ritz = Ritz::new(h.as_ref(), m_used, b, k, krylov_tol, self.filter);
                    let owned = self.leading_owned(&ritz.theta);
                    if ritz.converged >= k && owned < k {
                        stats.interval_restarts += 1;
                    }
                    ritz.converged = ritz.converged.min(owned);
                    ritz
                }
            };
            // A full basis whose filtered Ritz values include fewer than k above the damped
            // range [−1, 1]: fewer than k eigenvalues lie below the window's edge.
            if self.filter.is_some() && theta.iter().filter(|&&p| p > 1.0).count() < k {
                return Ok(None);
            }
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
            // The residual block moves down beside the kept vectors (kept + b ≤ m_used: the
            // two ranges are disjoint, so no copy of it is needed).
            {
                let (head, tail) = v.as_mut().split_at_col_mut(m_used);
                head.subcols_mut(kept, b).copy_from(tail.rb().subcols(0, b));
            }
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
                // The block scratch is not needed again: the f64 check, and a polish step,
                // allocate theirs in its place.
                drop(std::mem::replace(&mut z, Mat::new()));
                drop(terms.take());
                let t = Instant::now();
                self.to_mesh_order(&frame, v.as_mut().subcols_mut(0, k));
                let (mut values, mut residuals) = {
                    // The basis' free columns hold the check's products.
                    let (y, free) = v.as_mut().split_at_col_mut(k);
                    rayleigh_quotients_and_residuals_in(self.op, y.rb(), self.lambda1(), Some(free))
                };
                let mut worst = residuals.iter().cloned().fold(0.0, f64::max);
                if worst > self.options.tolerance {
                    // Rounding in the factor (about ε·cond(L + σM)) can leave residuals above
                    // the target on fine, irregular meshes whatever the Krylov estimate says
                    // (the 435k dragon: 2e-7): one step of refined inverse iteration with
                    // Rayleigh–Ritz removes it (dragon: 1.9e-9). Only the rough pairs take
                    // the step (19 of 100 on the 2.62M sphere), made M-orthogonal to the
                    // others, which keep their columns and the residuals just checked; where
                    // that is not enough, every pair takes it.
                    let rough: Vec<usize> = (0..k)
                        .filter(|&j| residuals[j] > POLISH_ABOVE * self.options.tolerance)
                        .collect();
                    (values, residuals) = self.polish(v.as_mut(), k, &rough, values, residuals);
                    worst = residuals.iter().cloned().fold(0.0, f64::max);
                    stats.polished_pairs = rough.len();
                    if worst > self.options.tolerance && rough.len() < k {
                        let all: Vec<usize> = (0..k).collect();
                        (values, residuals) = self.polish(v.as_mut(), k, &all, values, residuals);
                        worst = residuals.iter().cloned().fold(0.0, f64::max);
                        stats.polished_pairs = k;
                    }
                    stats.polished = true;
                }
                stats.residual_seconds += t.elapsed().as_secs_f64();
                if worst <= self.options.tolerance {
                    progress.finish();
                    let (values, residuals) =
                        sort_pairs_in_place(values, v.subcols_mut(0, k), residuals);
                    if let Some(f) = self.filter
                        && values.last().is_some_and(|&l| l >= f.edge)
                    {
                        // Converged pairs beyond the edge: the window held too few.
                        return Ok(None);
                    }
                    return Ok(Some((values, residuals, stats)));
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

/// The coordinates a band solve's basis is kept in ([`ShiftInvertLanczos::frame`]).
struct Frame<'m> {
    /// The mass in those coordinates (the operator's own in the mesh's).
    mass: Cow<'m, Mass>,
    /// Rows in the factor's order (else the mesh's).
    ordered: bool,
}

/// A band solve's values, residuals and statistics (its vectors are in its workspace).
type BandPairs = (Vec<f64>, Vec<f64>, SolveStats);

/// Only a filtered solve (never a slice's) can end without its pairs.
/// Relative distance from an owned interval's end within which a Ritz value counts as
/// inside (the slicer's own test for a cluster on a boundary is 1e-6).
const OWNED_SLACK: f64 = 1e-6;

fn filter_without_window() -> Error {
    Error::Numerical("a filtered solve ended without its pairs outside the filtered path".into())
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
    fn new(
        h: MatRef<'_, f64>,
        m: usize,
        b: usize,
        k: usize,
        tol: f64,
        filter: Option<Filter>,
    ) -> Self {
        let (theta, s) = sym_eig_desc(h.submatrix(0, 0, m, m));
        // Largest |θ| first: the eigenvalues nearest the shift (all θ > 0 for a positive
        // definite L + σM, where this is the descending order already). A filter's values
        // are wanted largest first, whatever their sign.
        let (theta, s) = if filter.is_none() && theta.last().is_some_and(|&t| t < 0.0) {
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
        let estimate = |i: usize| {
            let r = coupling.col(i).norm_l2();
            match filter {
                Some(f) => f.relative_residual_bound(theta[i], r),
                None => r / theta[i].abs().max(f64::MIN_POSITIVE),
            }
        };
        let converged = (0..k.min(m)).take_while(|&i| estimate(i) <= tol).count();
        Ritz {
            theta,
            vectors: s,
            coupling,
            converged,
        }
    }
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;
    use crate::operator::MassKind;

    /// The 10,242-vertex icosphere's operator (lumped mass).
    pub(in crate::eigen) fn sphere_10k() -> LaplaceBeltrami {
        LaplaceBeltrami::new(&crate::mesh::icosphere(5), MassKind::Lumped).unwrap()
    }

    /// The band solver with default options.
    pub(in crate::eigen) fn default_solver(op: &LaplaceBeltrami) -> ShiftInvertLanczos<'_> {
        ShiftInvertLanczos::new(op, EigenOptions::default(), &Progress::hidden()).unwrap()
    }

    /// Eigenvalues equal to 1e-10 relative to max(λ, λ₁), λ₁ the second of `want`.
    pub(in crate::eigen) fn assert_same_values(got: &[f64], want: &[f64]) {
        assert_eq!(got.len(), want.len());
        let scale = want[1];
        for (a, b) in got.iter().zip(want) {
            assert!(
                (a - b).abs() <= 1e-10 * a.abs().max(scale),
                "{a} against {b}"
            );
        }
    }

    /// The largest |ΦᵀMΦ − I| entry.
    pub(super) fn orthonormality_error(op: &LaplaceBeltrami, y: MatRef<'_, f64>) -> f64 {
        let mut my = Mat::<f64>::zeros(y.nrows(), y.ncols());
        mass_apply(&op.mass, y, my.as_mut());
        let g = y.transpose() * &my;
        let mut worst = 0.0f64;
        for j in 0..g.ncols() {
            for i in 0..g.nrows() {
                let target = if i == j { 1.0 } else { 0.0 };
                worst = worst.max((g[(i, j)] - target).abs());
            }
        }
        worst
    }

    /// A window whose edge lies below λ_k holds fewer than k eigenvalues: the filtered solve
    /// says so (None, on which `solve` goes on plainly) instead of returning pairs from
    /// beyond it.
    #[test]
    fn a_filter_window_below_the_wanted_pairs_is_detected() {
        let op = sphere_10k();
        let k = 128;
        let hidden = Progress::hidden();
        let mut solver = default_solver(&op);
        // λ_128 ≈ 132 (l = 11) on the unit sphere, Weyl's estimate 128: an edge at 0.6×.
        let (filter, sigma) = Filter::with_edge(&op, k, 0.6);
        solver.set_shift(sigma);
        solver.filter = Some(filter);
        let r = solver.solve_band_try(k, k, &hidden).unwrap();
        solver.filter = None;
        assert!(
            r.is_none(),
            "a filter window of λ < {:.1} returned pairs",
            filter.edge
        );
    }
}
