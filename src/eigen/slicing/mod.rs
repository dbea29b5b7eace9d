//! Spectrum slicing: many eigenpairs in bands, each with its own shift and a small basis.
//!
//! One Krylov basis of 3k vectors costs O(N·k²) to orthogonalise and O(k³) per Rayleigh–Ritz
//! step; past a few hundred pairs that is most of a solve (k = 1000 on 163k vertices: 69%).
//! Slicing splits `[0, λ_k]` into intervals and solves each by shift-invert block Lanczos
//! around its own midpoint `c` (the factor of the indefinite `L − cM` is a sparse `LDLᵀ`), so
//! each basis holds about 3× the pairs of one slice, as in Vallet & Lévy's band-by-band
//! manifold harmonics and SLEPc's Krylov–Schur slicing.
//!
//! Completeness is proven, not hoped for: the number of eigenvalues below every interval
//! boundary β is the number of negative pivots of `L − βM = LDLᵀ` (Sylvester's law of
//! inertia), so every slice knows how many pairs it owns, and the pairs it returns are
//! checked against that count. A boundary with an eigenvalue next to it (a cluster of
//! (near-)equal eigenvalues on it, which two slices would each resolve in a basis of their
//! own) is removed and its two slices are solved again as one, so clusters stay whole. Pairs
//! near a boundary come from two different Krylov bases; they are M-orthonormalised together
//! and re-solved by Rayleigh–Ritz, which makes them orthogonal to rounding. Any other
//! inconsistency (a count not met) falls back to the single band.
//!
//! Boundaries come from Weyl's law (`count(λ) ≈ Aλ/4π` on a closed surface), about
//! [`EigenOptions::slice_pairs`] pairs apart; the lowest interval is the ordinary solve at
//! the positive definite shift. Slices are independent and run side by side on threads, as
//! many at a time as memory allows (their bases are the working set); on separate machines
//! each slice is one job given its interval.

use super::base::columns::{mass_apply, permute_columns, restart_in_place, sorted_pairs};
use super::base::machine::{available_cores, check_solve_memory, parallelism};
use super::base::residual::{residual_parts, scaled_residual, second_value, stiffness_apply};
use super::base::small_eigen::sym_eig_desc;
use super::lanczos::ShiftInvertLanczos;
pub use super::pairs::{DEFAULT_SLICE_PAIRS, SliceStats, Slicing};
use super::pairs::{EigenOptions, Eigenpairs, SliceRepair, SlicingReport};
use crate::error::{Error, Result};
use crate::operator::LaplaceBeltrami;
use crate::progress::Progress;
use faer::Mat;
use faer::prelude::*;
use faer::sparse::linalg::cholesky::SymbolicCholesky;
use std::sync::Arc;
use std::time::Instant;

mod jobs;
use jobs::{count_below, par_counts, plan_jobs, run_jobs};

/// Slices converge to this fraction of the requested tolerance: pairs of different slices
/// are M-orthogonal only to about residual × λ / gap, and 1e-9 keeps that below 1e-10 where
/// 1e-8 measured 2e-10 (k = 1000 on a 10k sphere, slices 2 and 4).
const SLICE_TOLERANCE_FACTOR: f64 = 0.1;

/// Whether a request of `k` pairs on `n` vertices is sliced.
pub(crate) fn wanted(n: usize, k: usize, options: &EigenOptions) -> bool {
    let s = slice_pairs(options);
    let big_enough = n >= 8 * 3 * (s + guard(s)) && k + guard(s) < n / 4;
    match options.slicing {
        Slicing::Off => false,
        Slicing::On => big_enough && k > s,
        // Below ~5 slices the extra factorisations, guards and interior convergence cost
        // more than the smaller bases save (measured: k = 300 on 41k vertices 6.1 s sliced
        // against 5.9 s in one band; k = 1000, 16.9 s against 48 s).
        Slicing::Auto => big_enough && k >= 5 * s,
    }
}

fn slice_pairs(options: &EigenOptions) -> usize {
    if options.slice_pairs == 0 {
        DEFAULT_SLICE_PAIRS
    } else {
        options.slice_pairs.max(8)
    }
}

/// Extra pairs a slice's Krylov basis is sized for beyond the pairs it owns: they speed the
/// convergence of the owned pairs nearest the interval's ends (and need not converge).
fn guard(pairs: usize) -> usize {
    (pairs / 4).max(12)
}

/// Columns of n values a slice of `pairs` pairs takes: its basis of three times its pairs
/// and guard, and its blocks.
fn slice_columns(pairs: usize) -> usize {
    3 * (pairs + guard(pairs)) + 64
}

/// What a slice's run found: all its values, and whether its pairs matched its count (and
/// were written into the result).
struct Solved {
    values: Vec<f64>,
    /// The relative residuals of its pairs, as the whole result's are scaled.
    residuals: Vec<f64>,
    /// Its pairs matched its count and are in the result.
    placed: bool,
    /// Why its solve ended without pairs (an error other than Ctrl-C or memory).
    failure: Option<String>,
    stats: super::SolveStats,
    seconds: f64,
}

impl Solved {
    /// What went wrong with a slice of `(lo, hi]` owning `count` pairs that was not placed.
    fn problem(&self, (lo, hi, count): (f64, f64, usize)) -> String {
        match &self.failure {
            Some(why) => format!("its solve failed: {why}"),
            None => {
                let inside = self.values.iter().filter(|&&v| v > lo && v <= hi).count();
                format!(
                    "found {inside} of its {count} pairs in ({lo:.6e}, {hi:.6e}] ({} values in all)",
                    self.values.len()
                )
            }
        }
    }
}

/// Flips a repair's seed: another random start block than the first try's.
const REPAIR_SEED: u64 = 0x9e37_79b9_7f4a_7c15;

/// How a slice is solved: the first try, or a repair with a larger basis and a fresh start.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Attempt {
    First,
    Repair,
}

/// What a sliced solve gave.
pub(crate) enum Sliced {
    /// The k pairs, from slices (some perhaps repaired: see `stats.slicing`).
    Pairs(Box<Eigenpairs>),
    /// Slicing could not deliver them; the report says why, and the caller solves in one
    /// band instead.
    Fallback(SlicingReport),
}

/// The lowest k pairs by slicing; `band` is the single-band solver at the natural positive
/// shift (its factor serves the first slice).
pub(crate) fn solve(
    band: &mut ShiftInvertLanczos<'_>,
    op: &LaplaceBeltrami,
    k: usize,
    options: &EigenOptions,
    progress: &Progress,
) -> Result<Sliced> {
    let mut report = SlicingReport::default();
    let give_up = |mut report: SlicingReport, why: String| {
        report.fallback = Some(why);
        Ok(Sliced::Fallback(report))
    };
    let s = slice_pairs(options);
    let n = op.n();
    // The result and one slice's basis, before any factorisation is made.
    check_solve_memory(n, k, false, k + slice_columns(s))?;
    // One fill-reducing ordering for every count and slice (0.22-0.3 s of each 0.7 s
    // factorisation on 163k vertices, ~20 of them at k = 1000).
    let symbolic = band.symbolic()?.clone();
    let cores = available_cores();
    let total_threads = if options.threads == 0 {
        cores
    } else {
        options.threads
    };
    // 1. Boundaries: Weyl's law, count(λ) ≈ Aλ/4π on a closed surface (or the given ones),
    //    every `s` pairs below k, and the last where k and a quarter of a guard are: the
    //    last slice need only reach k, and its boundary is counted with the others, in
    //    parallel, instead of being moved down after them (at k = 1000 on 163k vertices
    //    that saved two of twelve factorisations). Exact counts from the inertia at each.
    let g = guard(s);
    let mut boundaries: Vec<f64> = if options.slice_boundaries.is_empty() {
        let per_pair = 4.0 * std::f64::consts::PI / op.area;
        let top = k + g / 4;
        let mut pairs: Vec<usize> = (1..)
            .map(|j| j * s)
            .take_while(|&c| c + s / 2 <= top)
            .collect();
        if pairs.is_empty() {
            pairs.push(top / 2);
        }
        pairs.push(top);
        pairs.into_iter().map(|c| per_pair * c as f64).collect()
    } else {
        let mut b: Vec<f64> = options
            .slice_boundaries
            .iter()
            .copied()
            .filter(|b| *b > 0.0)
            .collect();
        b.sort_by(f64::total_cmp);
        b
    };
    // Counts at a time: as many as the memory holds beside a solve of slices of s pairs.
    let entries = symbolic.len_val();
    let count_jobs = plan_jobs(
        n,
        k,
        entries,
        slice_columns(s),
        total_threads.min(boundaries.len()),
    );
    let mut counts = par_counts(
        op,
        &symbolic,
        &boundaries,
        total_threads,
        count_jobs,
        options,
        progress,
    )?;
    for _ in 0..40 {
        let (b, c) = (*boundaries.last().unwrap(), *counts.last().unwrap());
        if c >= k {
            break;
        }
        let density = (c.max(1) as f64) / b;
        let next = b + (s as f64 / density).max(0.05 * b);
        boundaries.push(next);
        counts.push(count_below(op, &symbolic, next, options)?);
    }
    let Some(last) = counts.iter().position(|&c| c >= k) else {
        let (b, c) = (boundaries.last().unwrap(), counts.last().unwrap());
        return give_up(
            report,
            format!("only {c} eigenvalues below λ = {b:.4e} after 40 extensions of the range"),
        );
    };
    boundaries.truncate(last + 1);
    counts.truncate(last + 1);
    // The last slice need only reach k: where Weyl's law placed its upper boundary well
    // above that, move it down by the counts to about k plus a few.
    if last > 0 && counts[last] > k + g / 2 {
        let (b0, c0, b1, c1) = (
            boundaries[last - 1],
            counts[last - 1],
            boundaries[last],
            counts[last],
        );
        let target = (k + g / 4).max(c0 + 1);
        let beta = b0 + (b1 - b0) * (target - c0) as f64 / (c1 - c0) as f64;
        let c = count_below(op, &symbolic, beta, options)?;
        if c >= k {
            boundaries[last] = beta;
            counts[last] = c;
        }
    }
    // An interval holding far more than `s` pairs (Weyl's law is only asymptotic: a shape
    // whose spectrum is denser somewhere) is bisected, so no slice's basis grows unbounded.
    if options.slice_boundaries.is_empty() {
        for _ in 0..4 * boundaries.len() {
            let Some(j) = (0..boundaries.len()).find(|&j| {
                let below = if j == 0 { 0 } else { counts[j - 1] };
                counts[j] - below > 2 * s
            }) else {
                break;
            };
            let lower = if j == 0 { 0.0 } else { boundaries[j - 1] };
            let mid = 0.5 * (lower + boundaries[j]);
            boundaries.insert(j, mid);
            counts.insert(j, count_below(op, &symbolic, mid, options)?);
        }
    }
    // Slices with no eigenvalue are merged into the next.
    let mut bounds = vec![f64::NEG_INFINITY];
    let mut below = vec![0usize];
    for (&b, &c) in boundaries.iter().zip(&counts) {
        if c > *below.last().unwrap() {
            bounds.push(b);
            below.push(c);
        }
    }
    let slices = bounds.len() - 1;

    // 2. Solve the slices, as many at a time as memory allows; each writes the pairs it owns
    //    straight into its columns of the result (one at a time: it is solved in them).
    let biggest = (1..=slices)
        .map(|j| below[j] - below[j - 1])
        .max()
        .unwrap_or(0);
    let biggest_columns = slice_columns(biggest);
    let slice_bytes = 8.0 * n as f64 * biggest_columns as f64;
    let output_bytes = 8.0 * n as f64 * k as f64;
    let budget = (0.5 * output_bytes).max(1e9);
    let wanted = ((budget / slice_bytes) as usize)
        .clamp(1, total_threads.max(1))
        .min(slices);
    let jobs = plan_jobs(n, k, entries, biggest_columns, wanted);
    let threads = (total_threads / jobs).max(1);
    let first_shift = band.shift();
    let band = std::sync::Mutex::new(band);
    let outcome = if jobs == 1 {
        solve_in_place(
            op,
            &symbolic,
            &bounds,
            &below,
            k,
            &band,
            total_threads,
            options,
            progress,
        )
    } else {
        let mut vectors = Mat::<f64>::zeros(n, k);
        let solved = {
            let mut ranges: Vec<std::sync::Mutex<Option<faer::MatMut<'_, f64>>>> = Vec::new();
            let mut rest = vectors.as_mut();
            for j in 1..=slices {
                let width = below[j].min(k) - below[j - 1].min(k);
                let (mine, tail) = rest.split_at_col_mut(width);
                ranges.push(std::sync::Mutex::new(Some(mine)));
                rest = tail;
            }
            let work = |j: usize| -> Result<Solved> {
                let (lo, hi, count) = (bounds[j - 1], bounds[j], below[j] - below[j - 1]);
                let first = if j == 1 { Some(&band) } else { None };
                let mut range = ranges[j - 1]
                    .lock()
                    .unwrap()
                    .take()
                    .expect("one job per slice");
                solve_interval(
                    op,
                    &symbolic,
                    (lo, hi, count),
                    first,
                    Placement::Copy(&mut range),
                    threads,
                    options,
                    Attempt::First,
                    progress,
                )
            };
            run_jobs(slices, jobs, threads, progress, work)
        };
        solved.map(|solved| (vectors, solved))
    };
    let (mut vectors, solved) = match outcome {
        Ok(x) => x,
        Err(e @ (Error::Interrupted | Error::OutOfMemory(_))) => return Err(e),
        // A slice's own failure comes back as an unplaced slice (repaired below); what is
        // left is the whole solve's (a workspace that cannot be made).
        Err(e) => return give_up(report, format!("the slices could not be run: {e}")),
    };

    // 3. Slices that did not deliver their counted pairs are repaired where they failed.
    //    A slice with an eigenvalue next to a boundary (a cluster on it, whose computed
    //    eigenvalues fall on either side by rounding) is merged with its neighbour across
    //    it, so the cluster is inside one interval. Any other slice is solved again with a
    //    larger basis from another start; if that too misses, it is merged with a neighbour.
    //    One band is the last resort, and the report says why it ran.
    let mut solved = solved;
    let mut keep: Vec<bool> = vec![true; bounds.len()]; // boundary j survives
    let mut why_merged: Vec<String> = vec![String::new(); bounds.len()];
    let near = |x: &Solved, b: f64| x.values.iter().any(|&v| (v - b).abs() <= 1e-6 * b.abs());
    for j in 1..slices {
        // An eigenvalue this close to a boundary may be a cluster split across it, even when
        // the counts happen to match: two bases of one eigenspace.
        if near(&solved[j - 1], bounds[j]) || near(&solved[j], bounds[j]) {
            keep[j] = false;
            why_merged[j] = format!(
                "an eigenvalue within 1e-6 of the boundary λ = {:.6e}",
                bounds[j]
            );
        }
    }
    for j in 1..=slices {
        if solved[j - 1].placed || !keep[j - 1] || !keep[j] {
            continue;
        }
        let interval = (bounds[j - 1], bounds[j], below[j] - below[j - 1]);
        let first_problem = solved[j - 1].problem(interval);
        let (start, end) = (below[j - 1].min(k), below[j].min(k));
        let mut columns = vectors.as_mut().subcols_mut(start, end - start);
        let again = solve_interval(
            op,
            &symbolic,
            interval,
            (j == 1).then_some(&band),
            Placement::Copy(&mut columns),
            total_threads,
            options,
            Attempt::Repair,
            progress,
        )?;
        let mut repair = SliceRepair {
            interval: [interval.0, interval.1],
            count: interval.2,
            problem: first_problem,
            action: format!(
                "solved again with a basis sized for {} pairs, from another start",
                interval.2 + 4 * guard(interval.2.max(8))
            ),
            repaired: again.placed,
        };
        if again.placed {
            solved[j - 1] = again;
        } else if slices > 1 {
            // Merged with the slice above (the last one: below).
            let boundary = if j < slices { j } else { j - 1 };
            keep[boundary] = false;
            why_merged[boundary] = format!(
                "slice {j} missed its pairs twice ({}; then {})",
                repair.problem,
                again.problem(interval)
            );
            repair.action += "; it missed again, so it is merged with its neighbour (below)";
        } else {
            report.repairs.push(repair);
            return give_up(
                report,
                format!(
                    "the only slice missed its pairs twice ({})",
                    again.problem(interval)
                ),
            );
        }
        report.repairs.push(repair);
    }
    if keep.iter().any(|&x| !x) {
        let merged_bounds: Vec<usize> = (0..bounds.len()).filter(|&j| keep[j]).collect();
        // Output columns of each merged interval = the union of its slices' columns.
        let mut rest = vectors.as_mut();
        let mut col = 0usize;
        for w in merged_bounds.windows(2) {
            let (a, b) = (w[0], w[1]);
            let (start, end) = (below[a].min(k), below[b].min(k));
            let (_, tail) = rest.split_at_col_mut(start - col);
            let (mine, tail) = tail.split_at_col_mut(end - start);
            rest = tail;
            col = end;
            if b == a + 1 {
                continue; // an untouched slice
            }
            let mut mine = mine;
            let again = solve_interval(
                op,
                &symbolic,
                (bounds[a], bounds[b], below[b] - below[a]),
                if a == 0 { Some(&band) } else { None },
                Placement::Copy(&mut mine),
                total_threads,
                options,
                Attempt::First,
                progress,
            )?;
            let interval = (bounds[a], bounds[b], below[b] - below[a]);
            let reasons: Vec<&str> = (a + 1..b).map(|j| why_merged[j].as_str()).collect();
            report.repairs.push(SliceRepair {
                interval: [interval.0, interval.1],
                count: interval.2,
                problem: reasons.join("; "),
                action: format!(
                    "slices {}–{} merged into one interval and solved again",
                    a + 1,
                    b
                ),
                repaired: again.placed,
            });
            if !again.placed {
                let problem = again.problem(interval);
                return give_up(
                    report,
                    format!("slices merged into one interval still missed its pairs: {problem}"),
                );
            }
            solved[a] = again;
            for x in &mut solved[a + 1..b] {
                x.placed = true;
                x.values.clear();
            }
        }
        let old = (bounds.clone(), below.clone());
        bounds = merged_bounds.iter().map(|&j| old.0[j]).collect();
        below = merged_bounds.iter().map(|&j| old.1[j]).collect();
        let mut kept = Vec::new();
        for (j, x) in solved.into_iter().enumerate() {
            if keep[j] {
                kept.push(x);
            }
        }
        solved = kept;
    }
    let slices = bounds.len() - 1;

    // 4. Neighbouring slices come from two Krylov bases: each is projected off the one
    //    below, and the pairs next to each boundary, whose gap across it is smallest, are
    //    M-orthonormalised together by a joint Rayleigh–Ritz. The projected pairs are
    //    checked again (the lowest slice's are as it checked them in f64).
    let mut values = Vec::with_capacity(k);
    let mut residuals = Vec::with_capacity(k);
    for (j, part) in solved.iter().enumerate() {
        let width = below[j + 1].min(k) - below[j].min(k);
        values.extend_from_slice(&part.values[..width]);
        residuals.extend_from_slice(&part.residuals[..width]);
    }
    let mut changed = vec![false; k];
    let mut scratch = Mat::<f64>::zeros(0, 0);
    // Pairs of neighbouring slices are M-orthogonal only to about residual × λ / gap, and
    // a slice whose pairs sit at λ/gap ≈ 14 from the next cluster left 1.5e-10 at a
    // residual of 8e-11 (k = 1500 on a jittered 10k sphere): each slice is projected off
    // the two below, which costs ~8·N·s² per boundary against the joint Rayleigh–Ritz of
    // two whole slices' ~24·N·s². With one below, slices two apart measured 3e-11 there.
    for j in 1..slices {
        let lo = below[j.saturating_sub(2)].min(k);
        let (mid, hi) = (below[j].min(k), below[j + 1].min(k));
        if lo < mid && mid < hi {
            project_off_below(op, &mut vectors, lo, mid, hi, &mut scratch);
            changed[mid..hi].fill(true);
        }
    }
    for &b in &below[1..slices] {
        if b == 0 || b >= k {
            continue;
        }
        let w = g.min(b).min(k - b);
        joint_rayleigh_ritz(op, &mut vectors, b - w, b + w, &mut scratch)?;
        changed[b - w..b + w].fill(true);
    }
    let mut fresh: Vec<(usize, [f64; 3])> = Vec::new();
    let mut j = 0;
    while j < k {
        if !changed[j] {
            j += 1;
            continue;
        }
        let end = (j..k).find(|&i| !changed[i]).unwrap_or(k);
        let parts = residual_parts(op, vectors.as_ref().subcols(j, end - j));
        for (i, p) in parts.into_iter().enumerate() {
            values[j + i] = p[0];
            fresh.push((j + i, p));
        }
        j = end;
    }
    let lambda1 = second_value(&values);
    for (i, p) in fresh {
        residuals[i] = scaled_residual(p, lambda1);
    }
    let worst = residuals.iter().cloned().fold(0.0, f64::max);
    if worst > options.tolerance {
        return give_up(
            report,
            format!(
                "pairs at slice boundaries reached residual {worst:.2e} after their joint Rayleigh–Ritz, not {:.1e}",
                options.tolerance
            ),
        );
    }
    let (values, vectors, residuals) = sorted_pairs(values, vectors, residuals);

    // 5. Report.
    let mut stats = solved[0].stats.clone();
    stats.method = "spectrum slicing: shift-invert block Lanczos per slice, inertia counts".into();
    for part in &solved[1..] {
        let x = &part.stats;
        stats.factor_seconds += x.factor_seconds;
        stats.apply_seconds += x.apply_seconds;
        stats.orthogonalise_seconds += x.orthogonalise_seconds;
        stats.rayleigh_ritz_seconds += x.rayleigh_ritz_seconds;
        stats.residual_seconds += x.residual_seconds;
        stats.factor_nnz = stats.factor_nnz.max(x.factor_nnz);
        stats.polished |= x.polished;
        stats.polished_pairs += x.polished_pairs;
    }
    stats.slices = solved
        .iter()
        .enumerate()
        .map(|(j, part)| SliceStats {
            shift: if j == 0 {
                -first_shift
            } else {
                0.5 * (bounds[j] + bounds[j + 1])
            },
            interval: [bounds[j], bounds[j + 1]],
            count_below: [below[j], below[j + 1]],
            pairs: below[j + 1].min(k) - below[j].min(k),
            operator_applications: part.stats.operator_applications,
            basis_size: part.stats.basis_size,
            polished: part.stats.polished,
            polished_pairs: part.stats.polished_pairs,
            seconds: part.seconds,
        })
        .collect();
    stats.slices_at_once = jobs;
    stats.operator_applications = stats.slices.iter().map(|x| x.operator_applications).sum();
    stats.basis_size = stats.slices.iter().map(|x| x.basis_size).max().unwrap_or(0);
    stats.iterations = solved.iter().map(|p| p.stats.iterations).sum();
    for (j, part) in solved.iter().enumerate() {
        let extra = part.stats.interval_restarts;
        if extra > 0 {
            report.repairs.push(SliceRepair {
                interval: [bounds[j], bounds[j + 1]],
                count: below[j + 1] - below[j],
                problem: "its converged Ritz values included one beyond the interval's end \
                          (one of its own had not yet emerged)"
                    .into(),
                action: format!("iterated on for {extra} more restart(s) until it had"),
                repaired: true,
            });
        }
    }
    stats.interval_restarts = solved.iter().map(|p| p.stats.interval_restarts).sum();
    stats.slicing = Some(report);
    Ok(Sliced::Pairs(Box::new(Eigenpairs {
        values,
        vectors,
        residuals,
        stats,
    })))
}

/// Where a slice's pairs go.
enum Placement<'w, 'a> {
    /// Copied into these columns from a basis of the slice's own.
    Copy(&'w mut faer::MatMut<'a, f64>),
    /// Solved in these columns (at least the slice's workspace): its pairs end in the first.
    InPlace(faer::MatMut<'a, f64>),
}

/// Krylov basis of a slice owning `count` pairs: sized for a guard more, which speeds their
/// convergence without waiting for the guard's. The lowest slice too: sized as a band of its
/// pairs alone (no guard, 304 columns instead of 384 for the 100 pairs of the 163k sphere),
/// it missed its f64 check at the slices' tenth of the tolerance and paid a refining step.
fn sized_for(count: usize) -> usize {
    count + guard(count.max(8))
}

/// Solves the interval `(lo, hi]` holding `count` eigenvalues (with `first`, the band solver
/// at the positive shift, for the lowest interval) and places its pairs when they match the
/// count (only the first columns' worth, when the target is narrower than the count).
#[allow(clippy::too_many_arguments)]
fn solve_interval(
    op: &LaplaceBeltrami,
    symbolic: &Arc<SymbolicCholesky<usize>>,
    (lo, hi, count): (f64, f64, usize),
    first: Option<&std::sync::Mutex<&mut ShiftInvertLanczos<'_>>>,
    placement: Placement<'_, '_>,
    threads: usize,
    options: &EigenOptions,
    attempt: Attempt,
    progress: &Progress,
) -> Result<Solved> {
    let t = Instant::now();
    let silent = progress.silent();
    // The `count` pairs nearest the midpoint are exactly the interval's. A repair sizes the
    // basis for three guards more (the pairs at the interval's ends converge faster the
    // larger it is) and starts from another random block.
    let sized = match attempt {
        Attempt::First => sized_for(count),
        Attempt::Repair => count + 4 * guard(count.max(8)),
    };
    let options = &match attempt {
        Attempt::First => options.clone(),
        Attempt::Repair => EigenOptions {
            seed: options.seed ^ REPAIR_SEED,
            max_restarts: 2 * options.max_restarts,
            ..options.clone()
        },
    };
    let mut placement = placement;
    let mut run = |solver: &mut ShiftInvertLanczos<'_>| {
        solver.owning(Some((lo, hi)));
        let r = match &mut placement {
            Placement::InPlace(work) => solver
                .solve_band_into(count, sized, &silent, work.rb_mut())
                .map(|(values, residuals, stats)| (values, residuals, None, stats)),
            Placement::Copy(_) => solver
                .solve_band_sized(count, sized, &silent)
                .map(|p| (p.values, p.residuals, Some(p.vectors), p.stats)),
        };
        solver.owning(None);
        r
    };
    let outcome = match first {
        Some(band) => {
            let mut band = band.lock().unwrap();
            let saved = band.options.clone();
            band.options.seed = options.seed;
            band.options.max_restarts = options.max_restarts;
            let r = band.tuned(threads, SLICE_TOLERANCE_FACTOR, &mut run);
            band.options = saved;
            // The other slices have factors of their own: the band's is not needed again
            // (and is made anew if it is: a merged re-solve or a fallback to one band).
            band.release_factor();
            r
        }
        None => {
            let opts = EigenOptions {
                threads,
                tolerance: SLICE_TOLERANCE_FACTOR * options.tolerance,
                ..options.clone()
            };
            ShiftInvertLanczos::with_shift(
                op,
                opts,
                -0.5 * (lo + hi),
                Some(symbolic.clone()),
                &silent,
            )
            .and_then(|solver| run(&mut solver.into_slice()))
        }
    };
    let (values, residuals, vectors, stats) = match outcome {
        Ok(x) => x,
        Err(e @ (Error::Interrupted | Error::OutOfMemory(_))) => return Err(e),
        // Any other failure is the slice's to be repaired, not the whole solve's.
        Err(e) => {
            return Ok(Solved {
                values: Vec::new(),
                residuals: Vec::new(),
                placed: false,
                failure: Some(e.to_string()),
                stats: Default::default(),
                seconds: t.elapsed().as_secs_f64(),
            });
        }
    };
    // Exactly `count` pairs were asked for: they are the interval's when all lie in it.
    #[cfg(test)]
    let values = tests::injected_miss(options.seed, attempt, (lo, hi), values);
    let placed = values.len() == count && values.iter().all(|&x| x > lo && x <= hi);
    if let (true, Placement::Copy(out), Some(vectors)) = (placed, &mut placement, &vectors) {
        let width = out.ncols().min(count);
        (**out)
            .rb_mut()
            .subcols_mut(0, width)
            .copy_from(vectors.subcols(0, width));
    }
    Ok(Solved {
        values,
        residuals,
        placed,
        failure: None,
        stats,
        seconds: t.elapsed().as_secs_f64(),
    })
}

/// The slices one after the other, each solved in the result's own columns not yet filled:
/// the working set is the result, the running slice's basis beyond what is left of it, and
/// one factor. The lowest slice goes first (its factor is the band's, then freed), the
/// others from the widest basis down, so the last ones, whose bases reach past the result's
/// end, are the smallest (k = 1000 on 163k vertices: 197 columns past k, where the largest
/// slice's 544-column workspace used to sit beside the result). Returns the result in
/// ascending order of slices.
#[allow(clippy::too_many_arguments)]
fn solve_in_place(
    op: &LaplaceBeltrami,
    symbolic: &Arc<SymbolicCholesky<usize>>,
    bounds: &[f64],
    below: &[usize],
    k: usize,
    band: &std::sync::Mutex<&mut ShiftInvertLanczos<'_>>,
    threads: usize,
    options: &EigenOptions,
    progress: &Progress,
) -> Result<(Mat<f64>, Vec<Solved>)> {
    let n = op.n();
    let slices = bounds.len() - 1;
    let count = |j: usize| below[j] - below[j - 1];
    let width = |j: usize| below[j].min(k) - below[j - 1].min(k);
    let columns = |j: usize| {
        ShiftInvertLanczos::workspace_columns(count(j), sized_for(count(j)), options.block_size)
    };
    let mut order: Vec<usize> = (2..=slices).collect();
    order.sort_by_key(|&j| std::cmp::Reverse(columns(j)));
    order.insert(0, 1);
    let mut offsets = vec![0usize; slices + 1];
    let (mut filled, mut total) = (0usize, k);
    for &j in &order {
        offsets[j] = filled;
        total = total.max(filled + columns(j));
        filled += width(j);
    }
    check_solve_memory(n, k, false, total + 2 * options.block_size)?;
    let mut work = Mat::<f64>::zeros(n, total);
    let mut solved: Vec<Option<Solved>> = (0..slices).map(|_| None).collect();
    for &j in &order {
        progress.check()?;
        let start = offsets[j];
        let part = solve_interval(
            op,
            symbolic,
            (bounds[j - 1], bounds[j], count(j)),
            (j == 1).then_some(band),
            Placement::InPlace(work.as_mut().subcols_mut(start, total - start)),
            threads,
            options,
            Attempt::First,
            progress,
        )?;
        solved[j - 1] = Some(part);
    }
    // Slice by slice into ascending order: column d of the result is column
    // `offsets[j] + c` of the work for the c-th pair of slice j.
    let from: Vec<usize> = (1..=slices)
        .flat_map(|j| offsets[j]..offsets[j] + width(j))
        .collect();
    permute_columns(work.as_mut().subcols_mut(0, k), &from);
    work.truncate(n, k);
    release_spare_columns(&mut work, total);
    let solved = solved
        .into_iter()
        .map(|s| s.expect("every slice solved"))
        .collect();
    Ok((work, solved))
}

/// Gives the pages of a matrix's columns past its width (up to `allocated`) back to the
/// system: after a sliced solve they held the last slices' bases and are never read again.
fn release_spare_columns(m: &mut Mat<f64>, allocated: usize) {
    #[cfg(target_os = "linux")]
    {
        let stride = m.col_stride().max(0) as usize;
        if allocated <= m.ncols() || stride == 0 {
            return;
        }
        // SAFETY: sysconf only reads a system constant.
        let page = match unsafe { libc::sysconf(libc::_SC_PAGESIZE) } {
            p if p > 0 => p as usize,
            _ => return,
        };
        let base = m.as_ptr_mut() as usize;
        let start = (base + 8 * stride * m.ncols()).next_multiple_of(page);
        let end = (base + 8 * stride * allocated) / page * page;
        if end > start {
            // SAFETY: [start, end) lies inside the matrix's own allocation, past the columns
            // it still uses (nothing reads or writes there until it is freed); MADV_DONTNEED
            // on private anonymous memory only drops its pages (they would read as zeros).
            unsafe {
                libc::madvise(start as *mut libc::c_void, end - start, libc::MADV_DONTNEED);
            }
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = (m, allocated);
}

/// Columns `mid..hi` of `x` (a slice's pairs) made M-orthogonal to columns `lo..mid` (the
/// slices below's): `X₂ ← X₂ − X₁ (X₁ᵀ M X₂)`. The corrections are ~1e-10, so the norms move
/// by ~1e-20 and need no new normalisation; `scratch` holds `M X₂`.
fn project_off_below(
    op: &LaplaceBeltrami,
    x: &mut Mat<f64>,
    lo: usize,
    mid: usize,
    hi: usize,
    scratch: &mut Mat<f64>,
) {
    let n = op.n();
    let m = hi - mid;
    if scratch.ncols() < m {
        *scratch = Mat::<f64>::zeros(n, m);
    }
    let mut mass_high = scratch.as_mut().subcols_mut(0, m);
    let (low, high) = x
        .as_mut()
        .subcols_mut(lo, hi - lo)
        .split_at_col_mut(mid - lo);
    mass_apply(&op.mass, high.rb(), mass_high.rb_mut());
    let par = parallelism(0);
    let mut overlap = Mat::<f64>::zeros(mid - lo, m);
    faer::linalg::matmul::matmul(
        overlap.as_mut(),
        faer::Accum::Replace,
        low.rb().transpose(),
        mass_high.rb(),
        1.0,
        par,
    );
    faer::linalg::matmul::matmul(
        high,
        faer::Accum::Add,
        low.rb(),
        overlap.as_ref(),
        -1.0,
        par,
    );
}

/// Columns `lo..hi` of `x` (pairs from two neighbouring slices) M-orthonormalised together
/// and replaced by the Ritz vectors of L on their span; `scratch` (N × 2m at least, kept
/// between boundaries) holds `[M·B, L·B]`, so one product with B gives both projections.
fn joint_rayleigh_ritz(
    op: &LaplaceBeltrami,
    x: &mut Mat<f64>,
    lo: usize,
    hi: usize,
    scratch: &mut Mat<f64>,
) -> Result<()> {
    let n = op.n();
    let m = hi - lo;
    if scratch.ncols() < 2 * m {
        *scratch = Mat::<f64>::zeros(n, 2 * m);
    }
    let mut products = scratch.as_mut().subcols_mut(0, 2 * m);
    let block = x.as_mut().subcols_mut(lo, m);
    {
        let (mass_part, stiffness_part) = products.rb_mut().split_at_col_mut(m);
        mass_apply(&op.mass, block.rb(), mass_part);
        stiffness_apply(op, block.rb(), stiffness_part);
    }
    // [BᵀMB, BᵀLB] in one pass over B.
    let both = block.rb().transpose() * products.rb();
    let g = both.as_ref().subcols(0, m);
    let (s, u) = sym_eig_desc(g);
    if s.last().is_none_or(|&v| !(v > 1e-8)) {
        return Err(Error::Numerical(
            "spectrum slicing: pairs of neighbouring slices are not independent".into(),
        ));
    }
    // G = U S Uᵀ: B·T with T = U S^{-1/2} is M-orthonormal; Rayleigh–Ritz of L on it is
    // the eigen-decomposition of Tᵀ (BᵀLB) T.
    let t = Mat::from_fn(m, m, |i, j| u[(i, j)] / s[j].sqrt());
    let a = t.transpose() * both.as_ref().subcols(m, m) * &t;
    let (_, w) = sym_eig_desc(a.as_ref());
    let w = Mat::from_fn(m, m, |i, j| w[(i, m - 1 - j)]);
    let transform = &t * &w;
    restart_in_place(block, transform.as_ref(), m, parallelism(0));
    Ok(())
}

#[cfg(test)]
mod tests;
