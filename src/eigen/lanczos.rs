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
use faer::sparse::linalg::cholesky::{SymbolicCholesky, factorize_symbolic_cholesky};
use faer::sparse::{SparseColMat, Triplet};
use faer::{Accum, Mat, MatMut, MatRef, Par, Side};
use std::borrow::Cow;
use std::sync::Arc;
use std::time::Instant;

/// The CPU backend: factorise once, then solve for any k.
pub struct ShiftInvertLanczos<'a> {
    op: &'a LaplaceBeltrami,
    options: EigenOptions,
    sigma: f64,
    factor: Option<ShiftedFactor>,
    /// The ordering and symbolic factor, shared by the factorisations at every shift (and
    /// with a sliced solve's slices and inertia counts).
    symbolic: Option<Arc<SymbolicCholesky<usize>>>,
    factor_seconds: f64,
    /// The Chebyshev filter of the band solve under way (None: plain shift-invert).
    filter: Option<Filter>,
    /// Solving a slice of a sliced solve ([`Self::into_slice`]): a smooth start block.
    slice: bool,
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
    /// Factorises `L + σM` (`LDLᵀ` for σ < 0), with `par` for the numeric factorisation and
    /// the elimination tree split for `split_for` threads' solves ([`ColumnFactor::new`]).
    #[cfg(test)]
    pub(crate) fn new(
        op: &LaplaceBeltrami,
        sigma: f64,
        par: Par,
        split_for: usize,
    ) -> Result<Self> {
        let k = Self::assemble(op, sigma)?;
        let symbolic = Self::symbolic_of(&k)?;
        Self::numeric(k, &symbolic, sigma, par, split_for)
    }

    /// `L + σM` (lower triangle); its pattern is L's whatever σ is.
    fn assemble(op: &LaplaceBeltrami, sigma: f64) -> Result<SparseColMat<usize, f64>> {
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
        SparseColMat::<usize, f64>::try_new_from_triplets(n, n, &triplets)
            .map_err(|e| Error::Numerical(format!("cannot assemble L + σM: {e:?}")))
    }

    /// The fill-reducing ordering and symbolic factor of `L + σM`, shared by every σ.
    pub(crate) fn analyse(op: &LaplaceBeltrami) -> Result<SymbolicCholesky<usize>> {
        Self::symbolic_of(&Self::assemble(op, 1.0)?)
    }

    fn symbolic_of(k: &SparseColMat<usize, f64>) -> Result<SymbolicCholesky<usize>> {
        factorize_symbolic_cholesky(
            k.symbolic(),
            Side::Lower,
            Default::default(),
            Default::default(),
        )
        .map_err(|e| {
            Error::Numerical(format!(
                "the symbolic Cholesky factorisation of L + σM failed ({e:?})"
            ))
        })
    }

    /// [`Self::new`] with the symbolic factor of [`Self::analyse`].
    pub(crate) fn with_symbolic(
        op: &LaplaceBeltrami,
        symbolic: &SymbolicCholesky<usize>,
        sigma: f64,
        par: Par,
        split_for: usize,
    ) -> Result<Self> {
        Self::numeric(Self::assemble(op, sigma)?, symbolic, sigma, par, split_for)
    }

    /// The number of eigenvalues of `L φ = λ M φ` below −σ (σ < 0): the negative pivots of
    /// `L + σM = LDLᵀ` (Sylvester's law of inertia; M is positive definite), read from the
    /// factor without the solves' copy of it (a sliced solve counts at every boundary).
    pub(crate) fn count_below_shift(
        op: &LaplaceBeltrami,
        symbolic: &SymbolicCholesky<usize>,
        sigma: f64,
        par: Par,
    ) -> Result<usize> {
        let values = Self::factor_values(Self::assemble(op, sigma)?, symbolic, sigma, par)?;
        let pivots = super::trisolve::factor_diagonal(symbolic, &values);
        check_pivots(&pivots, sigma)?;
        Ok(pivots.iter().filter(|&&d| d < 0.0).count())
    }

    /// The numeric factorisation of the assembled `k = L + σM`.
    fn numeric(
        k: SparseColMat<usize, f64>,
        symbolic: &SymbolicCholesky<usize>,
        sigma: f64,
        par: Par,
        split_for: usize,
    ) -> Result<Self> {
        let values = Self::factor_values(k, symbolic, sigma, par)?;
        let indefinite = sigma < 0.0;
        let column = ColumnFactor::new(symbolic, &values, indefinite, split_for);
        drop(values);
        let f = ShiftedFactor { column, indefinite };
        if indefinite {
            check_pivots(f.pivots(), sigma)?;
        }
        Ok(f)
    }

    /// The factor's values in faer's layout: `LDLᵀ` for σ < 0, else Cholesky.
    fn factor_values(
        k: SparseColMat<usize, f64>,
        symbolic: &SymbolicCholesky<usize>,
        sigma: f64,
        par: Par,
    ) -> Result<Vec<f64>> {
        let numerical = |e: String| {
            Error::Numerical(format!(
                "the Cholesky factorisation of L + σM failed ({e}); the mesh may have degenerate or inverted triangles"
            ))
        };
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
        Ok(values)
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

    /// Subtrees of the factor's elimination tree swept concurrently (1: not split).
    #[cfg(test)]
    pub(crate) fn subtrees(&self) -> usize {
        self.column.subtrees()
    }

    #[cfg(test)]
    pub(crate) fn check_structure(&self) {
        self.column.check_structure()
    }

    /// `x ← K⁻¹x`, columns split over `threads` (the factor is shared read-only).
    pub(crate) fn solve_in_place(&self, out: MatMut<'_, f64>, threads: usize) {
        self.column.solve_in_place(out, threads, false);
    }

    /// [`Self::solve_in_place`] for x's rows in the factor's order ([`Self::ordering`]).
    fn solve_in_place_ordered(&self, out: MatMut<'_, f64>, threads: usize) {
        self.column.solve_in_place(out, threads, true);
    }

    /// `ordering()[i]`: the mesh's vertex that is row i of the factor.
    fn ordering(&self) -> &[u32] {
        self.column.ordering()
    }
}

/// An `LDLᵀ` whose pivots are all finite and non-zero (a zero pivot: σ is an eigenvalue).
fn check_pivots(pivots: &[f64], sigma: f64) -> Result<()> {
    if pivots.iter().any(|d| !d.is_finite() || *d == 0.0) {
        return Err(Error::Numerical(format!(
            "LDLᵀ of L + σM at σ = {sigma:e} has a zero pivot (σ is an eigenvalue)"
        )));
    }
    Ok(())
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
        };
        this.ensure_factor_shown(progress)?;
        Ok(this)
    }

    /// [`Self::ensure_factor`], shown as a stage when it has work to do.
    fn ensure_factor_shown(&mut self, progress: &Progress) -> Result<()> {
        if self.factor.is_none() && !self.solved_densely() {
            progress.stage("factorise", 1);
        }
        self.ensure_factor()
    }

    /// Moves the solver to shift σ (the factor is made again when next needed).
    fn set_shift(&mut self, sigma: f64) {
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

    /// Factorises `L + σM` — when first needed, and again after [`Self::release_factor`] or a
    /// change of shift (no-op when the factor is there or a tiny mesh is solved densely).
    pub(crate) fn ensure_factor(&mut self) -> Result<()> {
        if self.factor.is_none() && !self.solved_densely() {
            let (op, sigma, par) = (self.op, self.sigma, self.par());
            self.symbolic()?;
            // Blocks too narrow for 8 columns on every thread are swept subtree by subtree.
            let threads = self.solve_threads();
            let split_for = if self.block_size().div_ceil(8) < threads {
                threads
            } else {
                1
            };
            let t0 = Instant::now();
            let symbolic = self.symbolic.as_ref().expect("made above");
            self.factor = Some(ShiftedFactor::with_symbolic(
                op, symbolic, sigma, par, split_for,
            )?);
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
        let pieces: Vec<_> = super::split_columns(y, parts)
            .into_iter()
            .map(|(_, p)| p)
            .collect();
        super::team::for_each(pieces, |mut piece| {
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
        super::rayleigh_quotients_and_residuals_above(op, y.rb(), self.lambda1())
    }

    /// λ₁ for the relative residuals (`None`: the band's own second value). An interior
    /// slice (shifted into the spectrum) holds eigenvalues above the first positive slice
    /// boundary, all at least the mesh's λ₁: scaled by λ itself, its residuals are those
    /// of the whole sliced result, which can then reuse them.
    fn lambda1(&self) -> Option<f64> {
        (self.slice && self.sigma < 0.0).then_some(0.0)
    }

    /// The Krylov block size: the option's, at most [`FILTER_BLOCK`] in a filtered solve with
    /// a small factor (by the symbolic factor's size, so it is known before factorising).
    fn block_size(&self) -> usize {
        let b = self.options.block_size.clamp(1, 256);
        match (&self.filter, &self.symbolic) {
            (Some(_), Some(s)) if s.len_val() <= FILTER_SMALL_BLOCK_FACTOR => b.min(FILTER_BLOCK),
            _ => b,
        }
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

/// A Chebyshev filter of the shift-invert operator: the Krylov space is built with
/// `p(C) = T_d(2C/a − I)` instead of `C = K⁻¹M`. Eigenvalues `θ = 1/(λ + σ)` of C below
/// `a` (λ above the window's edge `λ_a`) map into [−1, 1], those above grow like `T_d`, so
/// the relative gap at λ_k widens about d²-fold and the basis needs far fewer columns for
/// d applications of C each. Where orthogonalising and Rayleigh–Ritz cost more than solves
/// (small meshes, many pairs) that is a net gain. The eigenvectors are C's; the eigenvalues
/// are the vectors' Rayleigh quotients, as always.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Filter {
    degree: usize,
    /// `1/(λ_a + σ)`: C's eigenvalue at the window's edge.
    a: f64,
    /// λ_a: the pairs wanted must lie below it.
    edge: f64,
}

/// The filter's degree: 3 measured best against 2 and 4 (k = 128 on 14k vertices: 0.64–0.70
/// s for 3, 0.68–0.95 s for 4, whose solves grow faster than its basis shrinks).
const FILTER_DEGREE: usize = 3;

/// A filtered solve's block with a small factor: its basis is small, so a smaller block's
/// faster convergence per column pays while solving 4 columns per thread stays cheap
/// (k = 128 on 14k vertices, 0.6 M entries: 256 columns with blocks of 8, 352 with 16;
/// 0.60–0.73 against 0.61–0.82 s). With larger factors, which each 4-column group must
/// stream from memory again, 16 is faster (k = 300 on 41k vertices, 2.6 M entries: 4.6
/// against 4.9–5.3 s; on 163k, 13 M entries: 18.7 against 21.6–22.1 s).
const FILTER_BLOCK: usize = 8;

/// The factor size (entries) up to which a filtered solve uses [`FILTER_BLOCK`].
const FILTER_SMALL_BLOCK_FACTOR: usize = 1_000_000;

/// The window's edge over Weyl's estimate of λ_k (`k·4π/area`, which the cotangent spectra
/// met within a few percent on the test shapes: 360 against 357.5 at k = 128 on PSB 161).
const FILTER_EDGE: f64 = 1.3;

/// The shift of a filtered solve over Weyl's λ_k. `T_d` at λ = 0 is
/// `T_d(2(λ_a + σ)/σ − 1)` times its value at the edge; at the natural shift (4π/area)
/// that is ~(2.6k)^d, and rounding at that scale broke the 1e-8 residuals (d = 4: 4.9e-7).
/// σ = λ_k/8 keeps it at T_3(21.8) ≈ 4e4 and costs the plain part of the gap little.
const FILTER_SHIFT: f64 = 0.125;

/// A filtered solve is chosen when `N·k ≥ FILTER_WORK_RATIO · nnz(factor)`: the work of
/// orthogonalising a column against a basis of ~3k grows with N·k, that of a solve with
/// the factor's size.
const FILTER_WORK_RATIO: f64 = 2.5;

impl Filter {
    /// The filter for the lowest k pairs on `op`, or None where plain shift-invert is the
    /// faster (few pairs for the factor's size) or Weyl's estimate is not to be trusted
    /// (k a large fraction of N, where the discrete spectrum leaves the continuous one).
    fn for_band(op: &LaplaceBeltrami, k: usize, factor_nnz: usize) -> Option<(Filter, f64)> {
        let n = op.n();
        if k < 16 || 40 * k > n || ((n * k) as f64) < FILTER_WORK_RATIO * factor_nnz as f64 {
            return None;
        }
        Some(Self::with_edge(op, k, FILTER_EDGE))
    }

    /// The filter with its edge at `edge_over_weyl` × Weyl's λ_k, and its shift.
    fn with_edge(op: &LaplaceBeltrami, k: usize, edge_over_weyl: f64) -> (Filter, f64) {
        let weyl = k as f64 * op.natural_shift();
        let sigma = FILTER_SHIFT * weyl;
        let edge = edge_over_weyl * weyl;
        let filter = Filter {
            degree: FILTER_DEGREE,
            a: 1.0 / (edge + sigma),
            edge,
        };
        (filter, sigma)
    }

    /// A bound on the relative residual of C's Ritz pair from that of the filtered pair
    /// (value p, residual norm `r`): with θ* the C-eigenvalue where p(θ*) = p, each
    /// component's |θ_j − θ*| is at most |p(θ_j) − p|/(p − 1)·θ* for θ_j in the damped range
    /// [0, a] and |p(θ_j) − p|·a/(2d²) above it (p′ ≥ 2d²/a there), and a < θ*. Infinite
    /// for p ≤ 1, inside the damped range: such a pair is not a wanted one.
    fn relative_residual_bound(&self, p: f64, r: f64) -> f64 {
        if p <= 1.0 {
            return f64::INFINITY;
        }
        let d2 = (self.degree * self.degree) as f64;
        r * (1.0 / (p - 1.0)).max(1.0 / (2.0 * d2))
    }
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
                self.set_shift(self.op.natural_shift());
                let (op, options) = (self.op, self.options.clone());
                if let Some(pairs) = super::slicing::solve(self, op, k, &options, progress)? {
                    return Ok(pairs);
                }
                // An inconsistency (a count not met): one band, which needs no counts.
            }
            if self.sigma > 0.0 && !self.solved_densely() {
                let nnz = self.symbolic()?.len_val();
                if let Some((filter, sigma)) = Filter::for_band(self.op, k, nnz) {
                    self.set_shift(sigma);
                    // The filter first: the factor is made for its block size.
                    self.filter = Some(filter);
                    let filtered = self
                        .ensure_factor_shown(progress)
                        .and_then(|_| self.solve_band_try(k, k, progress));
                    self.filter = None;
                    match filtered {
                        Ok(Some(pairs)) => return Ok(pairs),
                        // Ctrl-C, or no memory for the basis: plain would meet the same.
                        Err(e @ (Error::Interrupted | Error::OutOfMemory(_))) => return Err(e),
                        // Fewer than k eigenvalues below the window's edge, or a filtered
                        // solve that did not reach the tolerance: plain shift-invert.
                        Ok(None) | Err(_) => {}
                    }
                }
                self.set_shift(self.op.natural_shift());
            }
            self.ensure_factor_shown(progress)?;
            self.solve_band(k, progress)
        })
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
        self.solve_band_try(k, sized_for, progress)?
            .ok_or_else(filter_without_window)
    }

    /// [`Self::solve_band_sized`]; None when a filtered solve finds fewer than k eigenvalues
    /// below its window's edge.
    fn solve_band_try(
        &mut self,
        k: usize,
        sized_for: usize,
        progress: &Progress,
    ) -> Result<Option<Eigenpairs>> {
        check_k(self.op, k)?;
        let n = self.op.n();
        // The factor first: the block size depends on it.
        self.ensure_factor()?;
        let columns = Self::workspace_columns(k, sized_for, self.block_size());
        let dense = self.factor.is_none() || use_dense(n, columns);
        // Iterative: the Krylov basis and its blocks (and a filter's two).
        super::check_solve_memory(n, k, dense, columns + 4 * self.block_size())?;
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
        self.solve_band_into_try(k, sized_for, progress, workspace)?
            .ok_or_else(filter_without_window)
    }

    /// [`Self::solve_band_into`]; None when a filtered solve finds fewer than k
    /// eigenvalues below its window's edge (its caller then solves without the filter).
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
                    let ritz = Ritz::new(h.as_ref(), start, b, k, krylov_tol, self.filter);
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
                None => Ritz::new(h.as_ref(), m_used, b, k, krylov_tol, self.filter),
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
                self.to_mesh_order(&frame, v.as_mut().subcols_mut(0, k));
                let y = v.as_ref().subcols(0, k);
                let (mut values, mut residuals) =
                    super::rayleigh_quotients_and_residuals_above(self.op, y, self.lambda1());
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

/// `v[:, :p] ← v[:, :m] · s` (s is m×p) in row chunks, so no second N×p matrix is needed.
pub(crate) fn restart_in_place(mut v: MatMut<'_, f64>, s: MatRef<'_, f64>, m: usize, par: Par) {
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
/// place: row pieces on the team, each cycle by cycle with one spare column piece (a sliced
/// k = 1000 on 163k vertices moves 1.3 GB).
pub(crate) fn permute_columns(y: MatMut<'_, f64>, order: &[usize]) {
    if order.iter().enumerate().all(|(d, &s)| d == s) {
        return;
    }
    let threads = super::available_cores()
        .min(y.nrows().div_ceil(4096))
        .max(1);
    super::team::for_each(super::split_rows(y, threads), |(_, piece)| {
        permute_columns_seq(piece, order)
    });
}

fn permute_columns_seq(mut y: MatMut<'_, f64>, order: &[usize]) {
    let n = y.nrows();
    let mut placed = vec![false; order.len()];
    let mut spare = vec![0.0; n];
    let column = |y: &MatMut<'_, f64>, j: usize, out: &mut [f64]| {
        for (i, o) in out.iter_mut().enumerate() {
            *o = y[(i, j)];
        }
    };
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
            // Column src straight into column dst (two disjoint column ranges).
            if dst < src {
                let (left, right) = y.rb_mut().split_at_col_mut(src);
                left.col_mut(dst).copy_from(right.col(0));
            } else {
                let (left, right) = y.rb_mut().split_at_col_mut(dst);
                right.col_mut(0).copy_from(left.col(src));
            }
            dst = src;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::operator::MassKind;

    /// The 10,242-vertex icosphere's operator (lumped mass).
    fn sphere_10k() -> LaplaceBeltrami {
        LaplaceBeltrami::new(&crate::mesh::icosphere(5), MassKind::Lumped).unwrap()
    }

    /// Inertia counts on the sphere, whose eigenvalues cluster at l(l+1) with multiplicity
    /// 2l+1: between clusters l and l+1, at β = (l+1)², lie (l+1)² eigenvalues; for the
    /// supernodal factor of 10k vertices and the simplicial one of 162.
    #[test]
    fn negative_pivots_count_the_eigenvalues_below_the_shift() {
        for (level, top) in [(5, 12), (2, 4)] {
            let op =
                LaplaceBeltrami::new(&crate::mesh::icosphere(level), MassKind::Lumped).unwrap();
            let symbolic = ShiftedFactor::analyse(&op).unwrap();
            let supernodal = matches!(
                symbolic.raw(),
                faer::sparse::linalg::cholesky::SymbolicCholeskyRaw::Supernodal(_)
            );
            assert_eq!(supernodal, level == 5, "level {level}");
            for l in 0..top {
                let beta = ((l + 1) * (l + 1)) as f64;
                let count =
                    ShiftedFactor::count_below_shift(&op, &symbolic, -beta, Par::Seq).unwrap();
                assert_eq!(count, (l + 1) * (l + 1), "level {level}, β = {beta}");
            }
        }
    }

    /// Columns permuted in place (row pieces on the team, cycles of every length, fixed
    /// points) end where a copy puts them.
    #[test]
    fn permuted_columns_equal_a_permuted_copy() {
        let (n, k) = (9000, 40);
        let y = Mat::<f64>::from_fn(n, k, |i, j| (i * k + j) as f64);
        let mut rng = SplitMix64(3);
        let mut order: Vec<usize> = (0..k).collect();
        for i in (1..k).rev() {
            let j = (rng.next_f64().abs() * 1e6) as usize % (i + 1);
            order.swap(i, j);
        }
        order[..5].sort();
        let mut z = y.clone();
        permute_columns(z.as_mut(), &order);
        for (d, &src) in order.iter().enumerate() {
            assert_eq!(z.col(d), y.col(src), "column {d}");
        }
    }

    fn default_solver(op: &LaplaceBeltrami) -> ShiftInvertLanczos<'_> {
        ShiftInvertLanczos::new(op, EigenOptions::default(), &Progress::hidden()).unwrap()
    }

    /// The 10,242-vertex sphere at k = 200 takes the filtered path, and agrees with plain
    /// shift-invert: eigenvalues to 1e-10 (relative to max(λ, λ₁)), residuals ≤ 1e-8, the
    /// clusters l ≤ 13 complete with multiplicity 2l + 1 (196 pairs).
    #[test]
    fn a_filtered_band_solve_matches_plain_shift_invert() {
        let op = sphere_10k();
        let k = 200;
        let hidden = Progress::hidden();
        let mut solver = default_solver(&op);
        let filtered = solver.solve(k, &hidden).unwrap();
        assert!(
            filtered.stats.method.contains("Chebyshev"),
            "not filtered: {}",
            filtered.stats.method
        );
        solver.set_shift(op.natural_shift());
        let plain = solver.solve_band(k, &hidden).unwrap();
        assert!(!plain.stats.method.contains("Chebyshev"));
        assert!(
            filtered.max_residual() <= 1e-8,
            "{:e}",
            filtered.max_residual()
        );
        assert!(plain.max_residual() <= 1e-8);
        let scale = plain.values[1];
        for (a, b) in filtered.values.iter().zip(&plain.values) {
            assert!(
                (a - b).abs() <= 1e-10 * a.abs().max(scale),
                "{a} against {b}"
            );
        }
        // Clusters: a gap of more than 10% of λ separates l from l + 1 (l(l+1) grows by 2l+2).
        let mut sizes = vec![1];
        for w in filtered.values.windows(2) {
            if w[1] - w[0] > 0.1 * w[1] {
                sizes.push(1);
            } else {
                *sizes.last_mut().unwrap() += 1;
            }
        }
        for (l, &size) in sizes.iter().enumerate().take(14) {
            assert_eq!(size, 2 * l + 1, "cluster l = {l}: {sizes:?}");
        }
        // Fewer Krylov columns built (each filtered one took 3 applications of C, after the
        // 2 of the start block): the point of the filter.
        let filtered_columns = (filtered.stats.operator_applications - 2 * FILTER_BLOCK) / 3;
        assert!(
            filtered_columns < plain.stats.operator_applications,
            "{filtered_columns} filtered columns against {} plain",
            plain.stats.operator_applications
        );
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
