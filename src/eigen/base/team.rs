//! The solver's helper threads: kept alive, and waiting for work by spinning for a moment
//! before they sleep.
//!
//! A solve's parallel steps are short and many: on a 14k-vertex mesh each block
//! triangular solve or orthogonalisation sweep takes 0.1–1 ms, and a solve makes hundreds
//! of them. Starting a thread for each costs more than the step gains on a VM (measured
//! here: an empty `std::thread::scope` with one spawned thread 0.13 ms, an empty
//! `rayon::join`, which wakes a sleeping worker, 0.04 ms). A helper that is still spinning
//! starts within a microsecond; one that has slept longer than [`SPIN`] is woken as usual.
//!
//! One caller at a time has the team; a second (another slice's solver, or a step nested in
//! a step) runs its parts itself, in order, so nothing waits on a busy team.

use std::panic::{AssertUnwindSafe, catch_unwind, resume_unwind};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Condvar, Mutex, MutexGuard, OnceLock};
use std::time::{Duration, Instant};

/// How long an idle helper spins before it sleeps: longer than the gaps between a solve's
/// parallel steps, short enough that an idle process stops using the cores at once.
const SPIN: Duration = Duration::from_millis(1);

/// `f(item)` for every item, the items dealt over the team (the caller takes a share).
pub(crate) fn for_each<T: Send>(items: Vec<T>, f: impl Fn(T) + Sync) {
    map(items, f);
}

/// `f(item)` for every item, in order, the items dealt over the team.
pub(crate) fn map<T: Send, R: Send>(items: Vec<T>, f: impl Fn(T) -> R + Sync) -> Vec<R> {
    if items.len() <= 1 {
        return items.into_iter().map(f).collect();
    }
    let slots: Vec<Mutex<Option<T>>> = items.into_iter().map(|t| Mutex::new(Some(t))).collect();
    let outs: Vec<Mutex<Option<R>>> = slots.iter().map(|_| Mutex::new(None)).collect();
    team().run(slots.len(), &|p| {
        let item = lock(&slots[p]).take().expect("each part runs once");
        *lock(&outs[p]) = Some(f(item));
    });
    outs.into_iter()
        .map(|o| {
            o.into_inner()
                .unwrap_or_else(|e| e.into_inner())
                .expect("every part ran")
        })
        .collect()
}

/// A mutex whose data stays usable after a panic elsewhere (the panic is re-raised anyway).
fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

fn team() -> &'static Team {
    static TEAM: OnceLock<&'static Team> = OnceLock::new();
    TEAM.get_or_init(|| {
        let helpers = std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
            - 1;
        let team: &'static Team = Box::leak(Box::new(Team {
            helpers,
            busy: AtomicBool::new(false),
            epoch: AtomicU64::new(0),
            job: Mutex::new(None),
            pending: AtomicUsize::new(0),
            sleeping: AtomicUsize::new(0),
            wake: (Mutex::new(()), Condvar::new()),
            panic: Mutex::new(None),
        }));
        for index in 0..helpers {
            let spawned = std::thread::Builder::new()
                .name(format!("adf-helper-{index}"))
                .spawn(move || team.helper(index + 1));
            if spawned.is_err() {
                // Without its helpers the team still runs every part, on the caller.
                team.busy.store(true, Ordering::SeqCst);
            }
        }
        team
    })
}

/// The work of one [`Team::run`]: part p of `parts` runs on participant `p % participants`
/// (the caller is participant 0).
#[derive(Clone, Copy)]
struct Job {
    f: *const (dyn Fn(usize) + Sync + 'static),
    parts: usize,
    participants: usize,
    epoch: u64,
}

// SAFETY: `f` points to a `Sync` closure that `Team::run` keeps alive until every helper
// taking part has finished with it.
unsafe impl Send for Job {}

struct Team {
    helpers: usize,
    /// Held by the caller whose job the team runs.
    busy: AtomicBool,
    /// The latest job's number; a helper looks for work when it changes.
    epoch: AtomicU64,
    job: Mutex<Option<Job>>,
    /// Helpers taking part in the current job that have not finished it.
    pending: AtomicUsize,
    sleeping: AtomicUsize,
    wake: (Mutex<()>, Condvar),
    panic: Mutex<Option<Box<dyn std::any::Any + Send>>>,
}

impl Team {
    /// Runs `f(0..parts)` and returns when every part has run; re-raises a part's panic.
    fn run(&self, parts: usize, f: &(dyn Fn(usize) + Sync)) {
        let participants = parts.min(self.helpers + 1);
        if participants <= 1
            || self
                .busy
                .compare_exchange(false, true, Ordering::Acquire, Ordering::Relaxed)
                .is_err()
        {
            (0..parts).for_each(f);
            return;
        }
        // SAFETY: only the lifetime is erased; `f` outlives the job, since this function
        // waits below until no helper will touch it again, panics included.
        let f: *const (dyn Fn(usize) + Sync + 'static) = unsafe { std::mem::transmute(f) };
        // Only the caller holding `busy` changes the epoch.
        let epoch = self.epoch.load(Ordering::SeqCst) + 1;
        self.pending.store(participants - 1, Ordering::SeqCst);
        *lock(&self.job) = Some(Job {
            f,
            parts,
            participants,
            epoch,
        });
        self.epoch.store(epoch, Ordering::SeqCst);
        if self.sleeping.load(Ordering::SeqCst) > 0 {
            let _guard = lock(&self.wake.0);
            self.wake.1.notify_all();
        }
        let mine = catch_unwind(AssertUnwindSafe(|| {
            // SAFETY: as above, `f` is alive.
            (0..parts)
                .step_by(participants)
                .for_each(|p| unsafe { (*f)(p) })
        }));
        let mut spins = 0u32;
        while self.pending.load(Ordering::Acquire) > 0 {
            spins = spins.saturating_add(1);
            if spins < 1 << 14 {
                std::hint::spin_loop();
            } else {
                std::thread::yield_now();
            }
        }
        *lock(&self.job) = None;
        let theirs = lock(&self.panic).take();
        self.busy.store(false, Ordering::Release);
        if let Err(payload) = mine {
            resume_unwind(payload);
        }
        if let Some(payload) = theirs {
            resume_unwind(payload);
        }
    }

    /// A helper's life: wait for a new epoch (spinning for [`SPIN`] since it last worked,
    /// then sleeping), and run its parts of the job if it takes part.
    fn helper(&self, index: usize) {
        let (mut seen, mut last_run) = (0u64, 0u64);
        let mut since = Instant::now();
        loop {
            let mut spins = 0u32;
            loop {
                let epoch = self.epoch.load(Ordering::Acquire);
                if epoch != seen {
                    seen = epoch;
                    break;
                }
                spins = spins.wrapping_add(1);
                if spins.is_multiple_of(256) && since.elapsed() > SPIN {
                    let mut guard = lock(&self.wake.0);
                    self.sleeping.fetch_add(1, Ordering::SeqCst);
                    while self.epoch.load(Ordering::SeqCst) == seen {
                        guard = self.wake.1.wait(guard).unwrap_or_else(|e| e.into_inner());
                    }
                    self.sleeping.fetch_sub(1, Ordering::SeqCst);
                } else {
                    std::hint::spin_loop();
                }
            }
            // The job may already be a later one than the epoch seen (a job this helper
            // takes no part in can end before it looks); a job it takes part in cannot end
            // without it, so none is missed, and `last_run` keeps any from running twice.
            let job = *lock(&self.job);
            let Some(job) = job else { continue };
            if index >= job.participants || job.epoch == last_run {
                continue;
            }
            last_run = job.epoch;
            let ran = catch_unwind(AssertUnwindSafe(|| {
                (index..job.parts)
                    .step_by(job.participants)
                    // SAFETY: the caller keeps `f` alive until `pending` reaches 0.
                    .for_each(|p| unsafe { (*job.f)(p) })
            }));
            if let Err(payload) = ran {
                lock(&self.panic).get_or_insert(payload);
            }
            self.pending.fetch_sub(1, Ordering::AcqRel);
            since = Instant::now();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every item is mapped once, in order, over many rounds (each a job of the team), and
    /// a panicking part reaches the caller without leaving the team busy.
    #[test]
    fn every_part_runs_once_in_order_and_a_panic_reaches_the_caller() {
        for round in 0..200usize {
            let parts = 1 + round % 7;
            let out = map((0..parts).collect(), |i| i * i + round);
            assert_eq!(out, (0..parts).map(|i| i * i + round).collect::<Vec<_>>());
        }
        let caught = std::panic::catch_unwind(|| {
            for_each((0..4).collect(), |i: usize| assert!(i != 2, "part two"));
        });
        assert!(caught.is_err());
        assert_eq!(map(vec![1, 2, 3], |i| i + 1), vec![2, 3, 4]);
    }

    /// Callers on several threads at once (one has the team, the others run their parts
    /// themselves), with nested use from inside a part.
    #[test]
    fn concurrent_and_nested_callers_all_finish() {
        std::thread::scope(|s| {
            for t in 0..3usize {
                s.spawn(move || {
                    for _ in 0..100 {
                        let sums = map((0..4usize).collect(), |i| {
                            map((0..3usize).collect(), |j| i * j + t)
                                .iter()
                                .sum::<usize>()
                        });
                        let expected: Vec<usize> = (0..4).map(|i| 3 * i + 3 * t).collect();
                        assert_eq!(sums, expected);
                    }
                });
            }
        });
    }
}
