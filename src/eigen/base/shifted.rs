//! The sparse factorisation of `L + σM` at any shift σ (Cholesky, or `LDLᵀ` with its
//! inertia for σ < 0) and its block solves: what every shift-invert solve applies.

use super::trisolve::ColumnFactor;
use crate::error::{Error, Result};
use crate::operator::{LaplaceBeltrami, Mass};
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::linalg::cholesky::{SymbolicCholesky, factorize_symbolic_cholesky};
use faer::sparse::{SparseColMat, Triplet};
use faer::{MatMut, Par, Side};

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
    pub(crate) fn solve_in_place_ordered(&self, out: MatMut<'_, f64>, threads: usize) {
        self.column.solve_in_place(out, threads, true);
    }

    /// `ordering()[i]`: the mesh's vertex that is row i of the factor.
    pub(crate) fn ordering(&self) -> &[u32] {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::operator::MassKind;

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
}
