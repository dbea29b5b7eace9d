//! The sparse factorisation of `L + σM` at any shift σ (Cholesky, or `LDLᵀ` with its
//! inertia for σ < 0) and its block solves: what every shift-invert solve applies.

use super::ordering::{Pattern, inverse_permutation, nested_dissection};
use super::trisolve::ColumnFactor;
use crate::error::{Error, Result};
use crate::operator::{LaplaceBeltrami, Mass};
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::perm::PermRef;
use faer::sparse::linalg::cholesky::{
    SymbolicCholesky, SymmetricOrdering, factorize_symbolic_cholesky,
};
use faer::sparse::{SparseColMat, Triplet};
use faer::{MatMut, Par, Side};

/// A sparse factorisation of `K = L + σM`: Cholesky (`LLᵀ`) when K is positive definite
/// (σ > 0), `LDLᵀ` without pivoting when it may be indefinite (σ < 0, the shifts of spectrum
/// slices), whose pivots give K's inertia.
pub(crate) struct ShiftedFactor {
    /// The factor in compressed columns, for the block solves (made in faer's values' memory).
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
        let symbolic = Self::analyse(op)?;
        Self::numeric(Self::assemble(op, sigma)?, &symbolic, sigma, par, split_for)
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

    /// The fill-reducing ordering and symbolic factor of `L + σM`, shared by every σ: of
    /// nested dissection ([`super::ordering`]) and faer's minimum degree, the one whose
    /// factor has fewer entries (the first wins on evenly meshed closed surfaces, the second
    /// on shapes with thin parts; ordering 655k vertices by nested dissection takes ~0.7 s).
    pub(crate) fn analyse(op: &LaplaceBeltrami) -> Result<SymbolicCholesky<usize>> {
        let k = Self::assemble(op, 1.0)?;
        // The two analyses are independent: run them side by side.
        let (dissected, minimum_degree) = std::thread::scope(|scope| {
            let dissected = scope.spawn(|| Self::dissected(op, &k));
            let minimum_degree = Self::symbolic_of(&k, SymmetricOrdering::Amd);
            let dissected = dissected.join().unwrap_or_else(|_| {
                Err(Error::Numerical(
                    "the nested-dissection ordering failed".into(),
                ))
            });
            (dissected, minimum_degree)
        });
        let (dissected, minimum_degree) = (dissected?, minimum_degree?);
        Ok(if dissected.len_val() < minimum_degree.len_val() {
            dissected
        } else {
            minimum_degree
        })
    }

    /// The symbolic factor of the assembled `k` under the nested dissection of L's pattern.
    fn dissected(
        op: &LaplaceBeltrami,
        k: &SparseColMat<usize, f64>,
    ) -> Result<SymbolicCholesky<usize>> {
        let l = &op.stiffness;
        let forward = nested_dissection(&Pattern {
            row_ptr: &l.row_ptr,
            cols: &l.cols,
        });
        let inverse = inverse_permutation(&forward);
        let ordering =
            SymmetricOrdering::Custom(PermRef::new_checked(&forward, &inverse, forward.len()));
        Self::symbolic_of(k, ordering)
    }

    fn symbolic_of(
        k: &SparseColMat<usize, f64>,
        ordering: SymmetricOrdering<'_, usize>,
    ) -> Result<SymbolicCholesky<usize>> {
        factorize_symbolic_cholesky(k.symbolic(), Side::Lower, ordering, Default::default())
            .map_err(|e| {
                Error::Numerical(format!(
                    "the symbolic Cholesky factorisation of L + σM failed ({e:?})"
                ))
            })
    }

    /// `new` (a test-only constructor) with the symbolic factor of [`Self::analyse`].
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
        let column = ColumnFactor::new(symbolic, values, indefinite);
        let column = column.split_for(split_for);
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

    /// Columns that continue a supernode (see the trisolve's chunked sweeps).
    #[cfg(test)]
    pub(crate) fn columns_continuing_a_supernode(&self) -> usize {
        self.column.columns_continuing_a_supernode()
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

#[cfg(test)]
mod ordering_choice {
    use super::{Pattern, ShiftedFactor, SymmetricOrdering, nested_dissection};
    use crate::mesh::icosphere;
    use crate::operator::{LaplaceBeltrami, MassKind};

    fn minimum_degree_len(op: &LaplaceBeltrami) -> usize {
        let k = ShiftedFactor::assemble(op, 1.0).unwrap();
        ShiftedFactor::symbolic_of(&k, SymmetricOrdering::Amd)
            .unwrap()
            .len_val()
    }

    #[test]
    fn a_sphere_is_dissected_and_fills_a_fifth_less_than_under_minimum_degree() {
        let op = LaplaceBeltrami::new(&icosphere(6), MassKind::Lumped).unwrap();
        let chosen = ShiftedFactor::analyse(&op).unwrap().len_val();
        let amd = minimum_degree_len(&op);
        assert!(
            (chosen as f64) < 0.8 * amd as f64,
            "41k-vertex sphere: {chosen} factor entries against {amd} under AMD"
        );
    }

    #[test]
    fn a_shape_with_thin_parts_keeps_minimum_degree() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/psb/off/381.off");
        let op = LaplaceBeltrami::new(&crate::mesh::load(path).unwrap(), MassKind::Lumped).unwrap();
        let chosen = ShiftedFactor::analyse(&op).unwrap().len_val();
        assert_eq!(
            chosen,
            minimum_degree_len(&op),
            "PSB 381 fills least under AMD"
        );
    }

    #[test]
    #[ignore = "measurement: cargo test --release --lib ordering_choice -- --ignored --nocapture"]
    fn nested_dissection_against_minimum_degree() {
        let shared = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/");
        let mut meshes: Vec<(String, crate::mesh::TriMesh)> = [5, 6, 7, 8]
            .iter()
            .map(|&l| (format!("icosphere {l}"), icosphere(l)))
            .collect();
        for name in [
            "meshes/large/dragon_435k.obj",
            "psb/off/1.off",
            "psb/off/21.off",
            "psb/off/161.off",
            "psb/off/381.off",
        ] {
            if let Ok(m) = crate::mesh::load(format!("{shared}{name}")) {
                meshes.push((name.to_string(), m));
            }
        }
        for (name, mesh) in meshes {
            let op = LaplaceBeltrami::new(&mesh, MassKind::Lumped).unwrap();
            let l = &op.stiffness;
            let t = std::time::Instant::now();
            nested_dissection(&Pattern {
                row_ptr: &l.row_ptr,
                cols: &l.cols,
            });
            let t_order = t.elapsed().as_secs_f64();
            let k = ShiftedFactor::assemble(&op, 1.0).unwrap();
            let nd = ShiftedFactor::dissected(&op, &k).unwrap().len_val();
            let amd = minimum_degree_len(&op);
            let n = op.n() as f64;
            eprintln!(
                "{name} ({} vertices): nested dissection {:.1} entries/vertex (ordered in {t_order:.2} s), AMD {:.1}",
                op.n(),
                nd as f64 / n,
                amd as f64 / n
            );
        }
    }
}
