//! The CPU direct backend's choice for a request of k pairs: spectrum slices, a
//! Chebyshev-filtered band, or the plain shift-invert band (dense for small meshes inside
//! the band solver). Above both the band solver and the sliced solve, so neither imports the
//! other's caller.

use super::base::machine::with_threads;
use super::lanczos::{Filter, ShiftInvertLanczos};
use super::pairs::{EigenSolver, Eigenpairs};
use super::slicing;
use crate::error::{Error, Result};
use crate::progress::Progress;

impl EigenSolver for ShiftInvertLanczos<'_> {
    fn solve(&mut self, k: usize, progress: &Progress) -> Result<Eigenpairs> {
        with_threads(self.options.threads, || {
            let mut slicing_report = None;
            // Slicing asks for k ≥ 5 slices of pairs and k < n/4: k is valid there, and
            // `solve_band` checks it otherwise.
            // (Its lowest slice factorises again if an earlier solve released the factor.)
            if self.sigma > 0.0
                && !self.solved_densely()
                && slicing::wanted(self.op.n(), k, &self.options)
            {
                self.set_shift(self.op.natural_shift());
                let (op, options) = (self.op, self.options.clone());
                match slicing::solve(self, op, k, &options, progress)? {
                    slicing::Sliced::Pairs(pairs) => return Ok(*pairs),
                    // An inconsistency (a count not met): one band, which needs no counts.
                    slicing::Sliced::Fallback(report) => slicing_report = Some(report),
                }
            }
            // A memory-bound band takes its smaller basis unfiltered: the filtered solve's
            // basis of 3k is what does not fit (k = 300 on 2.62M vertices: 20.8 GB of basis
            // against 13.4 GB for the memory-bound one).
            if self.sigma > 0.0 && !self.solved_densely() && !self.memory_bound_for(k, k) {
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
                        Ok(Some(mut pairs)) => {
                            pairs.stats.slicing = slicing_report;
                            return Ok(pairs);
                        }
                        // Ctrl-C, or no memory for the basis: plain would meet the same.
                        Err(e @ (Error::Interrupted | Error::OutOfMemory(_))) => return Err(e),
                        // Fewer than k eigenvalues below the window's edge, or a filtered
                        // solve that did not reach the tolerance: plain shift-invert.
                        Ok(None) | Err(_) => {}
                    }
                }
                self.set_shift(self.op.natural_shift());
            }
            // The band's basis and block size first: the factor is made for that block (and
            // a solve the memory cannot hold is refused before it).
            self.plan_band(k)?;
            self.ensure_factor_shown(progress)?;
            let mut pairs = self.solve_band(k, progress)?;
            pairs.stats.slicing = slicing_report;
            Ok(pairs)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eigen::lanczos::filter::FILTER_BLOCK;
    use crate::eigen::lanczos::tests::{assert_same_values, default_solver, sphere_10k};

    /// Where the band is memory-bound (its threshold lowered), the request the filter would
    /// take (k = 200 on the 10k sphere, see the next test) is solved plainly in the smaller
    /// basis, with the filtered solve's eigenvalues to 1e-10.
    #[test]
    fn a_memory_bound_band_is_not_filtered() {
        let op = sphere_10k();
        let k = 200;
        let hidden = Progress::hidden();
        let filtered = default_solver(&op).solve(k, &hidden).unwrap();
        assert!(filtered.stats.method.contains("Chebyshev"));
        let mut solver = default_solver(&op);
        solver.lower_memory_bound_for_tests();
        let bound = solver.solve(k, &hidden).unwrap();
        assert!(
            !bound.stats.method.contains("Chebyshev") && bound.stats.basis_size <= 2 * k + 8,
            "{} with a basis of {}",
            bound.stats.method,
            bound.stats.basis_size
        );
        assert!(bound.max_residual() <= 1e-8, "{:e}", bound.max_residual());
        assert_same_values(&bound.values, &filtered.values);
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
        assert_same_values(&filtered.values, &plain.values);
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
}
