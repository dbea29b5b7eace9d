//! Slices and counts side by side: how many at a time the memory holds (recorded with the
//! memory ledger, where jobs share the room), the inertia counts, and the runner that
//! spreads either over threads.

use crate::eigen::base::ledger::{changes_seen, reserve, turn_to_plan, wait_for_change};
use crate::eigen::base::machine::{available_bytes, parallelism, sliced_peak_bytes, with_threads};
use crate::eigen::base::shifted::ShiftedFactor;
use crate::eigen::pairs::EigenOptions;
use crate::error::{Error, Result};
use crate::operator::LaplaceBeltrami;
use crate::progress::Progress;
use faer::sparse::linalg::cholesky::SymbolicCholesky;

/// Slices to solve at a time, at most `wanted`: as many as the memory here holds, each with
/// a basis of `basis_columns` and its factor, beside the result ([`sliced_peak_bytes`]). Under
/// a [`crate::eigen::MemoryLedger`] (solves side by side) the room is what the other jobs'
/// plans leave, the peak planned for is recorded, and a solve for which not even one slice
/// fits beside the others' records waits for one of them to end — unless its job already
/// holds a record of its own (an earlier solve of its mesh), as a job holding memory never
/// waits (so no two wait on each other). One where one does not fit at all: the solves' own
/// checks then refuse what cannot be held.
pub(super) fn plan_jobs(
    n: usize,
    k: usize,
    entries: usize,
    basis_columns: usize,
    wanted: usize,
) -> usize {
    let peak = |jobs: usize| sliced_peak_bytes(n, k, entries, basis_columns, jobs);
    loop {
        let turn = turn_to_plan();
        let seen = changes_seen();
        let available = available_bytes();
        let fitting = (1..=wanted.max(1))
            .rev()
            .find(|&jobs| available.is_none_or(|a| peak(jobs) <= a));
        if let Some(jobs) = fitting {
            reserve(peak(jobs));
            return jobs;
        }
        drop(turn);
        if !wait_for_change(seen) {
            reserve(peak(1));
            return 1;
        }
    }
}

/// Eigenvalues below β (inertia of `L − βM`).
pub(super) fn count_below(
    op: &LaplaceBeltrami,
    symbolic: &SymbolicCholesky<usize>,
    beta: f64,
    options: &EigenOptions,
) -> Result<usize> {
    // A boundary exactly on an eigenvalue gives a zero pivot: nudge it.
    let mut b = beta;
    for _ in 0..4 {
        let par = parallelism(options.threads);
        match ShiftedFactor::count_below_shift(op, symbolic, -b, par) {
            Ok(count) => return Ok(count),
            Err(_) => b *= 1.0 + 1e-9,
        }
    }
    Err(Error::Numerical(format!(
        "cannot factorise L − βM at β = {beta:e}"
    )))
}

/// Counts below every boundary, factorisations spread over the threads, at most `most_jobs`
/// at a time.
pub(super) fn par_counts(
    op: &LaplaceBeltrami,
    symbolic: &SymbolicCholesky<usize>,
    boundaries: &[f64],
    threads: usize,
    most_jobs: usize,
    options: &EigenOptions,
    progress: &Progress,
) -> Result<Vec<usize>> {
    let jobs = threads.min(boundaries.len()).min(most_jobs).max(1);
    let per = (threads / jobs).max(1);
    let opts = EigenOptions {
        threads: per,
        ..options.clone()
    };
    run_jobs(boundaries.len(), jobs, per, progress, |j| {
        count_below(op, symbolic, boundaries[j - 1], &opts)
    })
}

/// Runs `work(1..=count)` on `jobs` threads (each capped at `threads` helper threads),
/// results in order; stops at the first error.
pub(super) fn run_jobs<T: Send>(
    count: usize,
    jobs: usize,
    threads: usize,
    progress: &Progress,
    work: impl Fn(usize) -> Result<T> + Sync,
) -> Result<Vec<T>> {
    let next = std::sync::atomic::AtomicUsize::new(1);
    let failed = std::sync::atomic::AtomicBool::new(false);
    let results: Vec<std::sync::Mutex<Option<Result<T>>>> =
        (0..count).map(|_| std::sync::Mutex::new(None)).collect();
    std::thread::scope(|scope| {
        for _ in 0..jobs.max(1) {
            scope.spawn(|| {
                with_threads(threads, || {
                    loop {
                        if failed.load(std::sync::atomic::Ordering::SeqCst) {
                            break;
                        }
                        let j = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                        if j > count {
                            break;
                        }
                        let r = progress.check().and_then(|_| work(j));
                        if r.is_err() {
                            failed.store(true, std::sync::atomic::Ordering::SeqCst);
                        }
                        *results[j - 1].lock().unwrap() = Some(r);
                    }
                })
            });
        }
    });
    let mut out = Vec::with_capacity(count);
    let mut first_error = None;
    for m in results {
        match m.into_inner().unwrap() {
            Some(Ok(v)) => out.push(v),
            Some(Err(e)) => {
                first_error.get_or_insert(e);
            }
            None => {
                first_error.get_or_insert(Error::Interrupted);
            }
        }
    }
    match first_error {
        // An interruption anywhere wins over the errors it caused.
        Some(e) => Err(e),
        None => Ok(out),
    }
}
