//! The machine a solve runs on: its cores and the solvers' thread cap, splitting blocks of
//! columns or rows over threads, memory checks before large allocations, and the heap's
//! retention of freed memory.

use crate::error::{Error, Result};
use faer::prelude::*;
use faer::{MatMut, MatRef};

/// faer's parallelism for a thread count (0: all cores).
pub(crate) fn parallelism(threads: usize) -> faer::Par {
    match threads {
        1 => faer::Par::Seq,
        0 => faer::Par::rayon(available_cores()),
        t => faer::Par::rayon(t),
    }
}

/// [`check_memory`] for a solve of `k` pairs on `n` vertices: dense (the matrix, its
/// eigenvectors and workspace, 24·n² bytes) or iterative with `columns` f64 vectors of n.
pub(crate) fn check_solve_memory(n: usize, k: usize, dense: bool, columns: usize) -> Result<()> {
    let bytes = if dense {
        3.0 * 8.0 * (n as f64).powi(2)
    } else {
        8.0 * n as f64 * columns as f64
    };
    check_memory(bytes, &format!("k = {k} on {n} vertices"), |_| {
        FEWER_PAIRS.into()
    })
}

/// What to do when the pairs' own memory is what does not fit.
const FEWER_PAIRS: &str = "ask for fewer eigenpairs (for the ADF: a larger t)";

/// [`check_memory`] for a band solve before its factor is made, from the symbolic factor's
/// `factor_entries`: the factorisation holds faer's values beside the solver's copy of them
/// and then the copy beside its subtree-split renumbering (25 bytes an entry, measured), the
/// Lanczos phase the copy and the symbolic factor (14) beside `columns` vectors of n (the
/// 2.62M sphere: 4.7 and 7.6 GB estimated beside the mesh, 4.7 and 7.2 GB measured). A
/// request past the memory there is then refused in seconds, not killed during the
/// factorisation.
pub(crate) fn check_band_memory(
    n: usize,
    k: usize,
    factor_entries: usize,
    columns: usize,
) -> Result<()> {
    let factor = factor_entries as f64;
    let factorising = 25.0 * factor;
    let bytes = factorising.max(14.0 * factor + 8.0 * n as f64 * columns as f64);
    check_memory(
        bytes,
        &format!("k = {k} on {n} vertices (its factor included)"),
        |available| {
            if factorising > available {
                format!(
                    "the factorisation alone needs about {:.1} GB ({:.0} M factor entries): \
                     use a machine with more memory or a coarser mesh",
                    factorising / 1e9,
                    factor / 1e6
                )
            } else {
                FEWER_PAIRS.into()
            }
        },
    )
}

/// Linux's `MemAvailable` in bytes (None elsewhere).
fn available_bytes() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = s.lines().find(|l| l.starts_with("MemAvailable:"))?;
    Some(line.split_whitespace().nth(1)?.parse::<f64>().ok()? * 1024.0)
}

/// Refuses a solve whose working set (`bytes`, estimated) exceeds the memory this machine
/// has available (Linux `MemAvailable`; unchecked elsewhere), before anything is allocated:
/// an allocation that large would abort the process instead of giving an error. `hint`
/// says what to do instead, given the bytes available.
fn check_memory(bytes: f64, what: &str, hint: impl FnOnce(f64) -> String) -> Result<()> {
    match available_bytes() {
        Some(available) if bytes > available => Err(Error::OutOfMemory(format!(
            "{what} needs about {:.1} GB of memory but {:.1} GB are available; {}",
            bytes / 1e9,
            available / 1e9,
            hint(available)
        ))),
        _ => Ok(()),
    }
}

/// The cores available to this process: the default thread count (`--threads 0`), or the
/// cap [`with_threads`] set on this thread.
pub(crate) fn available_cores() -> usize {
    let cores = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    match THREAD_LIMIT.with(|l| l.get()) {
        0 => cores,
        limit => limit.min(cores),
    }
}

thread_local! {
    /// Threads the column-parallel helpers may use on this thread (0: all cores).
    static THREAD_LIMIT: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
}

/// Runs `f` with the solver's own helper threads capped at `threads` (0: all cores), so that
/// `threads = 1` means one core (dataset pipelines run one solve per core). Every solver's
/// `solve` applies its options' cap this way.
pub(crate) fn with_threads<T>(threads: usize, f: impl FnOnce() -> T) -> T {
    let old = THREAD_LIMIT.with(|l| l.replace(threads));
    let out = f();
    THREAD_LIMIT.with(|l| l.set(old));
    out
}

/// Splits the columns of `m` into `parts` contiguous groups of near-equal size, each with
/// the index of its first column.
pub(crate) fn split_columns(m: MatMut<'_, f64>, parts: usize) -> Vec<(usize, MatMut<'_, f64>)> {
    let (k, parts) = (m.ncols(), parts.max(1));
    let mut out = Vec::with_capacity(parts);
    let (mut rest, mut start) = (m, 0);
    for t in 0..parts {
        let cols = (k - start) / (parts - t);
        let (part, tail) = rest.split_at_col_mut(cols);
        out.push((start, part));
        rest = tail;
        start += cols;
    }
    out
}

/// Splits the rows of `m` into `parts` contiguous pieces of near-equal height, each with the
/// index of its first row (the column split of the transpose).
pub(crate) fn split_rows(m: MatMut<'_, f64>, parts: usize) -> Vec<(usize, MatMut<'_, f64>)> {
    split_columns(m.transpose_mut(), parts)
        .into_iter()
        .map(|(start, piece)| (start, piece.transpose_mut()))
        .collect()
}

/// `f(item)` for every item of a slice, items split over the available cores, in order.
pub(crate) fn par_map<I: Sync, T: Send>(items: &[I], f: impl Fn(&I) -> T + Sync) -> Vec<T> {
    let k = items.len();
    let per = k.div_ceil(available_cores().min(k).max(1)).max(1);
    std::thread::scope(|scope| {
        let handles: Vec<_> = items
            .chunks(per)
            .map(|chunk| {
                let f = &f;
                scope.spawn(move || chunk.iter().map(f).collect::<Vec<T>>())
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().expect("worker"))
            .collect()
    })
}

/// `f(x_j, out_j)` for every column pair, split over the available cores.
pub(crate) fn par_columns_mut(
    x: MatRef<'_, f64>,
    out: MatMut<'_, f64>,
    f: impl Fn(&[f64], &mut [f64]) + Sync,
) {
    let parts = split_columns(out, available_cores().min(x.ncols()));
    std::thread::scope(|scope| {
        for (start, mut part) in parts {
            let f = &f;
            scope.spawn(move || {
                for j in 0..part.ncols() {
                    let xc = x.col(start + j).try_as_col_major().unwrap().as_slice();
                    f(
                        xc,
                        part.rb_mut()
                            .col_mut(j)
                            .try_as_col_major_mut()
                            .unwrap()
                            .as_slice_mut(),
                    );
                }
            });
        }
    });
}

/// Fixes glibc's mmap threshold at its initial 128 KiB. glibc otherwise raises it each time a
/// large block is freed, after which freed factor and basis memory stays in the process's
/// heap: about 0.3 GB of a sliced k = 1000 solve's peak on 163k vertices (measured with
/// `MALLOC_MMAP_THRESHOLD_`). Process-wide, so the `adf` binary calls it at start; a library user may too (or
/// set `MALLOC_MMAP_THRESHOLD_=131072`). No-op off glibc.
pub fn limit_heap_retention() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only changes allocator parameters; called before any other thread
    // allocates in the binary, and harmless later.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 128 * 1024);
        libc::mallopt(libc::M_TRIM_THRESHOLD, 128 * 1024);
    }
}

/// The machine a figure came from: CPU model, the widest SIMD the solver's kernels use on
/// it, and cores (AVX2 and AVX-512 machines differ by about 2× in the triangular solves).
#[derive(Clone, Debug, serde::Serialize)]
pub struct MachineInfo {
    /// `model name` of /proc/cpuinfo ("unknown CPU" elsewhere).
    pub cpu: String,
    /// "AVX-512", "AVX2" (both with FMA) or "baseline".
    pub simd: &'static str,
    /// Cores available to this process.
    pub cores: usize,
}

/// This machine, as [`MachineInfo`].
pub fn machine_info() -> MachineInfo {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    MachineInfo {
        cpu,
        simd: crate::simd::name(),
        cores: std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A band whose factor alone no machine holds (10¹² entries by its symbolic analysis) is
    /// refused, the factor named, before anything is allocated; a small one passes (Linux:
    /// elsewhere memory is not checked).
    #[test]
    #[cfg(target_os = "linux")]
    fn a_band_solve_is_refused_for_its_factor_before_factorising() {
        let err = check_band_memory(1000, 10, 1_000_000_000_000, 40).unwrap_err();
        let msg = err.to_string();
        assert!(
            matches!(err, Error::OutOfMemory(_))
                && msg.contains("its factor included")
                && msg.contains("the factorisation alone needs about 25000.0 GB"),
            "{msg}"
        );
        // Where the factor fits but the basis does not, fewer pairs is the advice.
        let err = check_band_memory(1_000_000_000, 10, 1000, 1000).unwrap_err();
        assert!(err.to_string().contains(FEWER_PAIRS), "{err}");
        check_band_memory(1000, 10, 10_000, 40).unwrap();
    }
}
