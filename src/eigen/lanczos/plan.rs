//! How a band solve is sized: its block, its basis and scratch, and what the memory here
//! holds ([`super::super::base::machine::plan_band_memory`]): the usual basis of 3k, 2k
//! where that is memory-bound, and as many columns as fit down to k and two blocks where
//! not even 2k does (k = 100 on 10.5M vertices in 24 GB: 144 columns).

use super::ShiftInvertLanczos;
use super::filter::{FILTER_BLOCK, FILTER_SMALL_BLOCK_FACTOR};
use crate::eigen::base::ledger::{changes_seen, reserve, turn_to_plan, wait_for_change};
use crate::eigen::base::machine::{available_bytes, band_peak_bytes, plan_band_memory};
use crate::error::{Error, Result};

/// A plain band solve whose basis of 3k columns would take more than this is memory-bound:
/// it takes a basis of 2k in blocks of [`MEMORY_BOUND_BLOCK`]. On the 655k sphere at
/// k = 100 (a 3k basis of 1.6 GB) both cost the same time (33.4 s against 33.5–40.2 s;
/// 424 operator applications against 528) with 30% less memory; past a few GB the memory
/// is what decides which meshes a machine can take (2.62M vertices: 11.0 → 7.66 GB).
pub(super) const MEMORY_BOUND_BASIS_BYTES: f64 = 2.0 * (1u64 << 30) as f64;

/// The widest block of a memory-bound solve.
pub(super) const MEMORY_BOUND_BLOCK: usize = 8;

/// Blocks of scratch a band solve's plan counts beside its basis: the block being
/// orthogonalised, the solves' interleaved buffers (one block's worth), and a block's worth
/// for the checks' per-thread vectors.
pub(super) const SCRATCH_BLOCKS: usize = 3;

impl ShiftInvertLanczos<'_> {
    /// The Krylov block size: the option's, at most [`FILTER_BLOCK`] in a filtered solve with
    /// a small factor (by the symbolic factor's size, so it is known before factorising).
    /// A memory-bound solve's blocks are at most [`MEMORY_BOUND_BLOCK`] wide, where the
    /// factor was split for them (it is when made for this solve).
    pub(super) fn block_size(&self) -> usize {
        let b = self.options.block_size.clamp(1, 256);
        let threads = self.solve_threads();
        let split = match self.factor {
            None => self.split_fits,
            Some(_) => self.factor_split >= threads,
        };
        let narrow_split = split || MEMORY_BOUND_BLOCK.div_ceil(8) >= threads;
        match (&self.filter, &self.symbolic) {
            (Some(_), Some(s)) if s.len_val() <= FILTER_SMALL_BLOCK_FACTOR => b.min(FILTER_BLOCK),
            _ if self.memory_bound && narrow_split => b.min(MEMORY_BOUND_BLOCK),
            _ => b,
        }
    }

    /// Whether a plain band solve of `k` pairs (not a slice's, not filtered) on this mesh is
    /// memory-bound: its usual basis of 3k columns would pass [`MEMORY_BOUND_BASIS_BYTES`],
    /// or half the memory available here (a small machine, or a `--memory-limit`: there a
    /// smaller basis that fits beats a refusal).
    pub(crate) fn memory_bound_for(&self, k: usize, sized_for: usize) -> bool {
        let columns = 3.0 * sized_for.max(k) as f64;
        let half_available = self.available_memory().map_or(f64::INFINITY, |a| a / 2.0);
        !self.slice
            && self.filter.is_none()
            && 8.0 * self.op.n() as f64 * columns > self.memory_bound_bytes.min(half_available)
    }

    /// Sizes a plain band solve of k pairs before its factor is made (the factor is split
    /// for a memory-bound solve's narrow blocks), and refuses one the memory here cannot
    /// hold.
    pub(crate) fn plan_band(&mut self, k: usize) -> Result<()> {
        self.plan_band_sized(k, k)
    }

    pub(super) fn plan_band_sized(&mut self, k: usize, sized_for: usize) -> Result<()> {
        loop {
            let turn = turn_to_plan();
            let seen = changes_seen();
            let planned = self.plan_band_now(k, sized_for);
            if let Ok(Some(peak)) = planned {
                reserve(peak);
            }
            drop(turn);
            match planned {
                Ok(_) => return Ok(()),
                // Beside other jobs (a ledger's): wait for one to free memory, then plan
                // again; refused only where that cannot help.
                Err(e @ Error::OutOfMemory(_)) => {
                    if self.memory_for_tests.is_some() || !wait_for_change(seen) {
                        return Err(e);
                    }
                }
                Err(e) => return Err(e),
            }
        }
    }

    /// [`Self::plan_band_sized`] against the memory here now; the peak planned for where
    /// the factor is yet to be made (None otherwise, and for a dense solve).
    fn plan_band_now(&mut self, k: usize, sized_for: usize) -> Result<Option<f64>> {
        self.memory_bound = self.memory_bound_for(k, sized_for);
        self.basis_cap = None;
        if self.solved_densely() {
            return Ok(None);
        }
        // Before the factorisation, its peak and the factor itself count; after it, what
        // is left is for the basis.
        let entries = match self.factor {
            None => Some(self.symbolic()?.len_val()),
            Some(_) => None,
        };
        let (n, available) = (self.op.n(), self.available_memory());
        if entries.is_some() {
            // The split first: the block size depends on it, the columns on the block.
            self.split_fits = plan_band_memory(available, n, k, entries, 0, 0)?.split;
        }
        let extra = self.scratch_columns();
        let wanted = self.band_workspace_columns(k, sized_for) + extra;
        // A memory-bound basis shrinks to what fits, down to k and two blocks.
        let least = if self.memory_bound {
            Self::least_columns(k, sized_for, self.block_size()) + extra
        } else {
            wanted
        };
        let plan = plan_band_memory(available, n, k, entries, wanted, least)?;
        if plan.columns < wanted {
            self.basis_cap = Some(plan.columns - extra);
        }
        Ok(entries.map(|e| band_peak_bytes(n, e, plan)))
    }

    /// The memory a solve may take: what this machine has available (tests set less).
    pub(super) fn available_memory(&self) -> Option<f64> {
        self.memory_for_tests.or_else(available_bytes)
    }

    /// Makes every band solve memory-bound (for tests on small meshes).
    #[cfg(test)]
    pub(crate) fn lower_memory_bound_for_tests(&mut self) {
        self.memory_bound_bytes = 0.0;
    }

    /// [`Self::workspace_columns`] for this solver: a basis of 2k where memory-bound.
    /// A memory-bound basis is at most what [`Self::plan_band`] found room for.
    pub(super) fn band_workspace_columns(&self, k: usize, sized_for: usize) -> usize {
        let ratio = if self.memory_bound { 2 } else { 3 };
        let b = self.block_size();
        let columns = Self::workspace_columns_at(ratio, k, sized_for, b);
        match self.basis_cap {
            Some(cap) if self.memory_bound => columns
                .min(cap / b * b)
                .max(Self::least_columns(k, sized_for, b)),
            _ => columns,
        }
    }

    /// A memory-capped basis' size without the cap (None: not capped).
    pub(super) fn uncapped_basis(&self, k: usize, sized_for: usize) -> Option<usize> {
        let b = self.block_size();
        (self.memory_bound && self.basis_cap.is_some())
            .then(|| Self::workspace_columns_at(2, k, sized_for, b) - b)
    }

    /// Columns of n values a band solve takes beside its workspace: [`SCRATCH_BLOCKS`]
    /// blocks, and a filter's two previous terms.
    pub(super) fn scratch_columns(&self) -> usize {
        let filter_terms = if self.filter.is_some() { 2 } else { 0 };
        (SCRATCH_BLOCKS + filter_terms) * self.block_size()
    }

    /// The smallest workspace of a memory-bound solve: a basis of k and two blocks (each
    /// restart then keeps k and a few more and adds two blocks) and the next block.
    pub(super) fn least_columns(k: usize, sized_for: usize, b: usize) -> usize {
        (sized_for.max(k) + 2 * b).div_ceil(b) * b + b
    }

    /// Columns of the workspace a solve of `k` pairs with its basis sized for `sized_for`
    /// takes: the Krylov basis of 3× `sized_for` (measured best against 2× and 4× on
    /// spheres: fewer restarts, and the extra orthogonalisation costs less than the solves it
    /// saves; slices, whose wanted pairs lie on both sides of the shift, converged far slower
    /// with 2×) and the next block.
    pub(crate) fn workspace_columns(k: usize, sized_for: usize, block_size: usize) -> usize {
        Self::workspace_columns_at(3, k, sized_for, block_size)
    }

    /// [`Self::workspace_columns`] with a basis of `ratio` × `sized_for`.
    pub(super) fn workspace_columns_at(
        ratio: usize,
        k: usize,
        sized_for: usize,
        block_size: usize,
    ) -> usize {
        let b = block_size.clamp(1, 256);
        (ratio * sized_for.max(k)).max(k + 3 * b).div_ceil(b) * b + b
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::{
        assert_same_values, default_solver, orthonormality_error, sphere_10k,
    };
    use super::*;
    use crate::error::Error;
    use crate::progress::Progress;

    /// A memory-bound band solve (its threshold lowered to make the 10k sphere one) takes
    /// a basis of 2k in blocks of 8 and returns the usual solve's pairs: eigenvalues to
    /// 1e-10, residuals within the tolerance, M-orthonormal to 1e-10; with the memory for
    /// only k + 2 blocks it takes that basis and finds the same pairs, with less it refuses.
    #[test]
    fn a_memory_bound_band_solve_matches_the_usual_one() {
        let op = sphere_10k();
        let k = 100;
        let hidden = Progress::hidden();
        let usual = default_solver(&op).solve_band(k, &hidden).unwrap();
        let mut solver = default_solver(&op);
        solver.lower_memory_bound_for_tests();
        solver.plan_band(k).unwrap();
        let bound = solver.solve_band(k, &hidden).unwrap();
        assert!(
            bound.stats.basis_size <= 2 * k + MEMORY_BOUND_BLOCK && usual.stats.basis_size >= 3 * k,
            "bases {} (memory-bound) and {} (usual)",
            bound.stats.basis_size,
            usual.stats.basis_size
        );
        assert!(bound.max_residual() <= 1e-8, "{:e}", bound.max_residual());
        assert_same_values(&bound.values, &usual.values);
        let e = orthonormality_error(&op, bound.vectors.as_ref());
        assert!(e <= 1e-10, "ΦᵀMΦ − I up to {e:e}");
        // The memory for only the least basis (k and two blocks, as on 10M vertices in
        // 24 GB): the same pairs, in more restarts.
        let b = solver.block_size();
        let least = ShiftInvertLanczos::least_columns(k, k, b) + solver.scratch_columns();
        solver.memory_for_tests = Some(8.0 * op.n() as f64 * least as f64);
        let least_bound = solver.solve_band(k, &hidden).unwrap();
        assert_eq!(least_bound.stats.basis_size, (k + 2 * b).div_ceil(b) * b);
        assert_eq!(least_bound.stats.basis_wanted, bound.stats.basis_size);
        assert_eq!(bound.stats.basis_wanted, 0);
        assert!(least_bound.stats.iterations > bound.stats.iterations);
        assert!(least_bound.max_residual() <= 1e-8);
        assert_same_values(&least_bound.values, &usual.values);
        let e = orthonormality_error(&op, least_bound.vectors.as_ref());
        assert!(e <= 1e-10, "ΦᵀMΦ − I up to {e:e} (least basis)");
        // Less than that is refused, with the advice to ask for fewer pairs.
        solver.memory_for_tests = Some(8.0 * op.n() as f64 * (least - 1) as f64);
        let err = solver.solve_band(k, &hidden).unwrap_err();
        assert!(matches!(err, Error::OutOfMemory(_)), "{err}");
    }
}
