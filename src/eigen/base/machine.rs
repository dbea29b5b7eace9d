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
    check_memory(bytes, &format!("k = {k} on {n} vertices"), FEWER_PAIRS)
}

/// What to do when the pairs' own memory is what does not fit.
const FEWER_PAIRS: &str = "ask for fewer eigenpairs (for the ADF: a larger t)";

/// Bytes per factor entry (faer's count, `len_val`) while factorising: faer's values (8),
/// the assembled `L + σM`, the solver's row lists and faer's workspace
/// ([`super::trisolve::ColumnFactor::new`] compacts the values in their own memory).
const FACTORISING_BYTES_PER_ENTRY: f64 = 10.5;

/// Bytes per factor entry once factorised: the solver's values (8 per entry it keeps, 86%
/// of faer's on spheres: the upper triangles of supernodes go), its shared rows (0.2), its
/// per-column arrays and faer's symbolic factor (kept for later shifts).
const FACTOR_BYTES_PER_ENTRY: f64 = 8.5;

/// Bytes per factor entry of the factor's renumbered copy for narrow blocks, made beside it
/// ([`super::trisolve::ColumnFactor::split_for`]).
const SPLIT_COPY_BYTES_PER_ENTRY: f64 = 8.5;

/// How a band solve fits the memory here ([`plan_band_memory`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct BandPlan {
    /// Columns of n values for the basis and its scratch.
    pub columns: usize,
    /// Whether the factor's renumbered copy for narrow blocks fits beside it.
    pub split: bool,
}

/// Sizes a band solve from `available` bytes (None: unknown, no limit) and the symbolic
/// factor's `factor_entries` (None: the factor is made, its memory no longer available):
/// the factorisation's peak, then the factor beside `wanted` columns of n values (the basis
/// and its blocks), or as many as fit down to `least`. A request past the memory here is
/// refused in seconds, not killed during the factorisation.
pub(crate) fn plan_band_memory(
    available: Option<f64>,
    n: usize,
    k: usize,
    factor_entries: Option<usize>,
    wanted: usize,
    least: usize,
) -> Result<BandPlan> {
    let factor = factor_entries.unwrap_or(0) as f64;
    let column = 8.0 * n as f64;
    let factorising = FACTORISING_BYTES_PER_ENTRY * factor;
    let factorised = FACTOR_BYTES_PER_ENTRY * factor;
    let split_copy = SPLIT_COPY_BYTES_PER_ENTRY * factor;
    let Some(available) = available else {
        return Ok(BandPlan {
            columns: wanted,
            split: true,
        });
    };
    let what = format!("k = {k} on {n} vertices (its factor included)");
    if factorising > available {
        let hint = format!(
            "the factorisation alone needs about {} ({:.0} M factor entries): \
             use a machine with more memory or a coarser mesh",
            gigabytes(factorising),
            factor / 1e6
        );
        return Err(out_of_memory(factorising, &what, available, &hint));
    }
    let fit = ((available - factorised) / column).floor().max(0.0) as usize;
    if fit < least {
        let least_bytes = factorised + column * least as f64;
        return Err(out_of_memory(least_bytes, &what, available, FEWER_PAIRS));
    }
    Ok(BandPlan {
        columns: wanted.min(fit),
        split: factor_entries.is_some() && factorised + split_copy <= available,
    })
}

/// The peak a band solve planned by [`plan_band_memory`] reaches beyond what the process
/// held: its factorisation, the factor beside its split copy (where made) or beside the
/// plan's columns.
pub(crate) fn band_peak_bytes(n: usize, factor_entries: usize, plan: BandPlan) -> f64 {
    let factor = factor_entries as f64;
    let split = if plan.split {
        SPLIT_COPY_BYTES_PER_ENTRY * factor
    } else {
        0.0
    };
    let beside = split.max(8.0 * n as f64 * plan.columns as f64);
    (FACTORISING_BYTES_PER_ENTRY * factor).max(FACTOR_BYTES_PER_ENTRY * factor + beside)
}

/// The peak a sliced solve reaches beyond what the process held with `jobs` slices at a
/// time: the result's k columns of n values and, per slice being solved, its basis of
/// `basis_columns` and its factor while it is made (the factorisation's peak, the larger
/// of the two stages; the counts before the solves factorise as many at a time, without
/// the result or the bases).
pub(crate) fn sliced_peak_bytes(
    n: usize,
    k: usize,
    factor_entries: usize,
    basis_columns: usize,
    jobs: usize,
) -> f64 {
    let column = 8.0 * n as f64;
    let factor = FACTORISING_BYTES_PER_ENTRY * factor_entries as f64;
    column * k as f64 + jobs as f64 * (column * basis_columns as f64 + factor)
}

/// The memory this process may still take, in bytes: Linux's `MemAvailable`, or less where
/// the process's control group (a Slurm job's `--mem`, a container's limit) leaves less
/// (None off Linux). `MemAvailable` counts the whole machine, so a job on a shared node
/// sized by it alone would be killed by its group's limit instead of refused.
///
/// Under a cap set by [`set_memory_limit`], also no more than the cap less what the process
/// holds now (its resident set): the cap is on the process's peak, whatever it holds
/// already (a mesh, earlier results). And for a job of a [`super::ledger::MemoryLedger`], no
/// more than its room less what the other jobs planned for.
pub(crate) fn available_bytes() -> Option<f64> {
    let machine = read_kib_field("/proc/meminfo", "MemAvailable:").map(|kib| kib * 1024.0);
    let machine = machine.map(|m| cgroup_headroom().map_or(m, |group| m.min(group)));
    let capped = memory_limit().map(|limit| {
        let held = read_kib_field("/proc/self/status", "VmRSS:").map_or(0.0, |kib| kib * 1024.0);
        (limit as f64 - held).max(0.0)
    });
    let room = match (machine, capped) {
        (Some(m), Some(c)) => Some(m.min(c)),
        (m, c) => m.or(c),
    };
    // Under a ledger, also no more than what the other jobs' plans leave.
    match super::ledger::ledger_room() {
        Some(left) => Some(room.map_or(left, |r| r.min(left))),
        None => room,
    }
}

/// A `Name:   value kB` line's value from a /proc file.
fn read_kib_field(file: &str, name: &str) -> Option<f64> {
    let s = std::fs::read_to_string(file).ok()?;
    let line = s.lines().find(|l| l.starts_with(name))?;
    line.split_whitespace().nth(1)?.parse::<f64>().ok()
}

/// The cap [`set_memory_limit`] set, in bytes (0: none).
static MEMORY_LIMIT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

/// Caps the memory this process's solves plan for, in bytes, or lifts the cap (None). A
/// band solve then sizes its basis to what fits under the cap (down to the least it can
/// converge with) and any solve that cannot fit is refused before it allocates, as it is
/// against the machine's or the control group's memory. For a node shared with other
/// work, where `MemAvailable` would let one solve take everything; the cap is the whole
/// process's (the CLI's `--memory-limit`, Python's `adf.set_memory_limit`).
pub fn set_memory_limit(bytes: Option<u64>) {
    MEMORY_LIMIT.store(bytes.unwrap_or(0), std::sync::atomic::Ordering::SeqCst);
}

/// The cap set by [`set_memory_limit`], if any.
pub fn memory_limit() -> Option<u64> {
    match MEMORY_LIMIT.load(std::sync::atomic::Ordering::SeqCst) {
        0 => None,
        bytes => Some(bytes),
    }
}

/// A size in bytes from text: a number with an optional unit, decimal (`k`, `M`, `G`, `T`,
/// with or without `B`) or binary (`KiB`, `MiB`, `GiB`, `TiB`): "20G", "1.5e10", "16 GiB".
pub fn parse_bytes(text: &str) -> std::result::Result<u64, String> {
    let t = text.trim();
    let split = t
        .find(|c: char| c.is_ascii_alphabetic() && c != 'e' && c != 'E')
        .unwrap_or(t.len());
    let (number, unit) = (t[..split].trim(), t[split..].trim());
    let scale = match unit.to_ascii_lowercase().as_str() {
        "" | "b" => 1.0,
        "k" | "kb" => 1e3,
        "m" | "mb" => 1e6,
        "g" | "gb" => 1e9,
        "t" | "tb" => 1e12,
        "kib" => 1024.0,
        "mib" => 1024f64.powi(2),
        "gib" => 1024f64.powi(3),
        "tib" => 1024f64.powi(4),
        _ => {
            return Err(format!(
                "unknown unit {unit:?} in {text:?} (use e.g. 20G, 16GiB or bytes)"
            ));
        }
    };
    match number.parse::<f64>() {
        Ok(v) if v.is_finite() && v * scale >= 1.0 && v * scale < 2f64.powi(63) => {
            Ok((v * scale) as u64)
        }
        _ => Err(format!(
            "expected a positive size such as 20G or 16GiB, got {text:?}"
        )),
    }
}

/// The least room left under the memory limits of this process's control group and the
/// groups above it (cgroup v2, else v1), counting reclaimable file cache as free, as
/// `MemAvailable` does; None where no limit is set or none can be read.
fn cgroup_headroom() -> Option<f64> {
    let groups = std::fs::read_to_string("/proc/self/cgroup").ok()?;
    let (root, path, files) = cgroup_memory_dir(&groups)?;
    let read = |dir: &std::path::Path, name: &str| std::fs::read_to_string(dir.join(name)).ok();
    let mut dir = std::path::Path::new(root).join(path.trim_start_matches('/'));
    let mut least: Option<f64> = None;
    loop {
        if let (Some(limit), Some(usage)) = (read(&dir, files.limit), read(&dir, files.usage)) {
            let stat = read(&dir, "memory.stat").unwrap_or_default();
            if let Some(room) = headroom(&limit, &usage, &stat, files.inactive_file) {
                least = Some(least.map_or(room, |l| l.min(room)));
            }
        }
        if dir == std::path::Path::new(root) || !dir.pop() {
            return least;
        }
    }
}

/// The names of a cgroup version's memory files.
struct CgroupFiles {
    limit: &'static str,
    usage: &'static str,
    inactive_file: &'static str,
}

/// From `/proc/self/cgroup`: the memory controller's mount, the group's path under it and
/// the file names (v1's `memory` line where there is one, else v2's unified `0::` line).
fn cgroup_memory_dir(groups: &str) -> Option<(&'static str, &str, CgroupFiles)> {
    for line in groups.lines() {
        let mut parts = line.splitn(3, ':');
        let (_, controllers, path) = (parts.next()?, parts.next()?, parts.next()?);
        if controllers.split(',').any(|c| c == "memory") {
            let files = CgroupFiles {
                limit: "memory.limit_in_bytes",
                usage: "memory.usage_in_bytes",
                inactive_file: "total_inactive_file",
            };
            return Some(("/sys/fs/cgroup/memory", path, files));
        }
    }
    let path = groups.lines().find_map(|l| l.strip_prefix("0::"))?;
    let files = CgroupFiles {
        limit: "memory.max",
        usage: "memory.current",
        inactive_file: "inactive_file",
    };
    Some(("/sys/fs/cgroup", path, files))
}

/// The room under one group's `limit` given its `usage` and its `memory.stat` (whose
/// `inactive_file` line is reclaimable cache); None for no limit (`max`, or v1's
/// near-2⁶³ "unlimited").
fn headroom(limit: &str, usage: &str, stat: &str, inactive_file: &str) -> Option<f64> {
    let limit: f64 = limit.trim().parse().ok()?;
    if limit >= 2f64.powi(62) {
        return None;
    }
    let usage: f64 = usage.trim().parse().ok()?;
    let reclaimable: f64 = stat
        .lines()
        .find_map(|l| l.strip_prefix(inactive_file)?.strip_prefix(' '))
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or(0.0);
    Some((limit - usage + reclaimable).max(0.0))
}

/// Refuses a solve whose working set (`bytes`, estimated) exceeds the memory this machine
/// has available (Linux `MemAvailable`; unchecked elsewhere), before anything is allocated:
/// an allocation that large would abort the process instead of giving an error. `hint`
/// says what to do instead.
fn check_memory(bytes: f64, what: &str, hint: &str) -> Result<()> {
    match available_bytes() {
        Some(available) if bytes > available => Err(out_of_memory(bytes, what, available, hint)),
        _ => Ok(()),
    }
}

/// Bytes as GB, with two decimals below 10 GB (a small cap's figures would round alike).
fn gigabytes(bytes: f64) -> String {
    let gb = bytes / 1e9;
    if gb < 10.0 {
        format!("{gb:.2} GB")
    } else {
        format!("{gb:.1} GB")
    }
}

fn out_of_memory(bytes: f64, what: &str, available: f64, hint: &str) -> Error {
    let cap = memory_limit().map_or(String::new(), |limit| {
        format!(" under the memory limit of {}", gigabytes(limit as f64))
    });
    Error::OutOfMemory(format!(
        "{what} needs about {} of memory but {} are available{cap}; {hint}",
        gigabytes(bytes),
        gigabytes(available),
    ))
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

/// Fixes glibc's mmap threshold at its initial 128 KiB ([`crate::heap::DIRECT_BYTES`], where the
/// Python extension's allocator maps blocks too). glibc otherwise raises it each time a
/// large block is freed, after which freed factor and basis memory stays in the process's
/// heap: about 0.3 GB of a sliced k = 1000 solve's peak on 163k vertices (measured with
/// `MALLOC_MMAP_THRESHOLD_`). Process-wide, so the `adf` binary calls it at start; a library user may too (or
/// set `MALLOC_MMAP_THRESHOLD_=131072`). No-op off glibc.
pub fn limit_heap_retention() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only changes allocator parameters; called before any other thread
    // allocates in the binary, and harmless later.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, crate::heap::DIRECT_BYTES as i32);
        libc::mallopt(libc::M_TRIM_THRESHOLD, crate::heap::DIRECT_BYTES as i32);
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
        let here = available_bytes();
        let err = plan_band_memory(here, 1000, 10, Some(1_000_000_000_000), 40, 40).unwrap_err();
        let msg = err.to_string();
        let gb = FACTORISING_BYTES_PER_ENTRY * 1e12 / 1e9;
        assert!(
            matches!(err, Error::OutOfMemory(_))
                && msg.contains("its factor included")
                && msg.contains(&format!("the factorisation alone needs about {gb:.1} GB")),
            "{msg}"
        );
        // Where the factor fits but the basis does not, fewer pairs is the advice.
        let err = plan_band_memory(here, 1_000_000_000, 10, Some(1000), 1000, 1000).unwrap_err();
        assert!(err.to_string().contains(FEWER_PAIRS), "{err}");
        let plan = plan_band_memory(here, 1000, 10, Some(10_000), 40, 40).unwrap();
        assert_eq!(plan.columns, 40);
    }

    /// A factor of 500 M entries on 10⁶ vertices, with the memory to factorise it and room
    /// for 400 columns beside it but not for the split copy: a basis wanting more gets those
    /// 400 (and no split), one whose least does not fit is refused, one that fits whole gets
    /// all it wants and the split where that fits too; once the factor is made (its memory
    /// gone from what is available) the columns are what is left.
    #[test]
    fn a_band_basis_shrinks_to_the_memory_beside_its_factor() {
        let (n, entries) = (1_000_000usize, 500_000_000usize);
        let (column, e) = (8.0 * n as f64, entries as f64);
        let factorised = FACTOR_BYTES_PER_ENTRY * e;
        let bytes = factorised + 400.0 * column;
        assert!(FACTORISING_BYTES_PER_ENTRY * e < bytes);
        let room = Some(bytes);
        assert!(400.0 * column < SPLIT_COPY_BYTES_PER_ENTRY * e);
        let plan = plan_band_memory(room, n, 100, Some(entries), 1000, 200).unwrap();
        assert_eq!(
            plan,
            BandPlan {
                columns: 400,
                split: false
            }
        );
        let err = plan_band_memory(room, n, 100, Some(entries), 1000, 401).unwrap_err();
        assert!(err.to_string().contains(FEWER_PAIRS), "{err}");
        let plan = plan_band_memory(room, n, 100, Some(entries / 100), 300, 200).unwrap();
        assert_eq!(
            plan,
            BandPlan {
                columns: 300,
                split: true
            }
        );
        let err = plan_band_memory(Some(factorised), n, 100, Some(entries), 300, 200).unwrap_err();
        assert!(err.to_string().contains("the factorisation alone"), "{err}");
        let plan = plan_band_memory(Some(400.0 * column), n, 100, None, 1000, 200).unwrap();
        assert_eq!(plan.columns, 400);
        let plan = plan_band_memory(None, n, 100, Some(entries * 100), 300, 200).unwrap();
        assert_eq!(
            plan,
            BandPlan {
                columns: 300,
                split: true
            }
        );
    }

    /// A control group's limit caps the memory a solve plans with: v1's and v2's files are
    /// found from `/proc/self/cgroup`, "no limit" in either spelling is no cap, and the
    /// inactive file cache counts as free.
    #[test]
    fn a_control_groups_limit_is_the_memory_available() {
        let v1 = "4:memory:/slurm/uid_0/job_7\n0::/\n";
        let (root, path, files) = cgroup_memory_dir(v1).unwrap();
        assert_eq!(
            (root, path, files.limit),
            (
                "/sys/fs/cgroup/memory",
                "/slurm/uid_0/job_7",
                "memory.limit_in_bytes"
            )
        );
        let v2 = "0::/system.slice/job.scope\n";
        let (root, path, files) = cgroup_memory_dir(v2).unwrap();
        assert_eq!(
            (root, path, files.limit),
            ("/sys/fs/cgroup", "/system.slice/job.scope", "memory.max")
        );
        let stat = "anon 100\ninactive_file 300\nactive_file 50\n";
        assert_eq!(
            headroom("1000\n", "600\n", stat, "inactive_file"),
            Some(700.0)
        );
        assert_eq!(headroom("1000", "1200", "", "inactive_file"), Some(0.0));
        assert_eq!(headroom("max\n", "600", stat, "inactive_file"), None);
        assert_eq!(
            headroom("9223372036854771712", "600", stat, "total_inactive_file"),
            None
        );
        // `total_inactive_file` is not read as `inactive_file`'s line, nor the reverse.
        let v1_stat = "inactive_file 5\ntotal_inactive_file 300\n";
        assert_eq!(
            headroom("1000", "600", v1_stat, "total_inactive_file"),
            Some(700.0)
        );
    }

    /// Sizes as `--memory-limit` takes them: decimal and binary units, a bare number of
    /// bytes; nonsense refused with the text named.
    #[test]
    fn sizes_parse_in_decimal_and_binary_units() {
        assert_eq!(parse_bytes("20G"), Ok(20_000_000_000));
        assert_eq!(parse_bytes("20 GB"), Ok(20_000_000_000));
        assert_eq!(parse_bytes("16GiB"), Ok(16 << 30));
        assert_eq!(parse_bytes("1.5e10"), Ok(15_000_000_000));
        assert_eq!(parse_bytes("512MiB"), Ok(512 << 20));
        assert_eq!(parse_bytes("300k"), Ok(300_000));
        for bad in ["", "20X", "-1G", "0", "G", "1e400"] {
            let err = parse_bytes(bad).unwrap_err();
            assert!(err.contains(&format!("{bad:?}")), "{bad}: {err}");
        }
    }
}
