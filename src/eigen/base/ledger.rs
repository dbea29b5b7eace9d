//! A ledger of the memory that solves running at once in one process have planned for
//! (`adf batch --jobs N`, a match's two shapes side by side).
//!
//! Each solve measures the room when it plans ([`super::machine::available_bytes`]), but
//! one that has planned has not yet taken what it planned for: two jobs planning together
//! would each count all of the room, and which one is then refused, or what the peak
//! reaches, would depend on timing. Under a ledger a band solve records the peak it planned
//! for ([`reserve`]) until its job's unit of work ends, the others plan for the room less
//! those records, and a job whose solve does not fit beside the others' waits for one of
//! them to end instead of failing. Only a solve that cannot fit in the whole room is
//! refused, as it would be alone.

use std::collections::{HashMap, HashSet};
use std::sync::{Arc, Condvar, Mutex};
use std::time::Duration;

/// The room that the jobs of one ledger share, and what each has planned for.
#[derive(Debug)]
pub struct MemoryLedger {
    /// Bytes the jobs may take in all (the room when the ledger was made).
    room: f64,
    state: Mutex<State>,
    /// Signalled at every change of the state.
    changed: Condvar,
}

#[derive(Debug, Default)]
struct State {
    /// Peak bytes planned for, by job, until the job's scope ends.
    held: HashMap<usize, f64>,
    /// Jobs inside their scope.
    active: HashSet<usize>,
    /// Jobs waiting for a change ([`wait_for_change`]).
    waiting: usize,
    /// Records made, scopes begun and ended so far.
    changes: usize,
    /// A job is planning a solve: its symbolic analysis allocates before it records.
    planning: bool,
}

impl State {
    fn others_hold(&self, job: usize) -> f64 {
        self.held
            .iter()
            .filter(|(j, _)| **j != job)
            .map(|(_, b)| b)
            .sum()
    }
}

thread_local! {
    /// The ledger this thread's solves plan under and the job they belong to.
    static JOB: std::cell::RefCell<Option<(Arc<MemoryLedger>, usize)>> =
        const { std::cell::RefCell::new(None) };
}

impl MemoryLedger {
    /// A ledger of the room this process may take now; None where that is not known (off
    /// Linux), where nothing is checked anyway.
    pub fn new() -> Option<Arc<MemoryLedger>> {
        super::machine::available_bytes().map(Self::with_room)
    }

    /// A ledger of `room` bytes.
    pub fn with_room(room: f64) -> Arc<MemoryLedger> {
        Arc::new(MemoryLedger {
            room,
            state: Mutex::new(State::default()),
            changed: Condvar::new(),
        })
    }

    /// Changes what the jobs hold or which are at work, and wakes every waiting job.
    fn change(&self, f: impl FnOnce(&mut State)) {
        let mut state = self.state.lock().unwrap();
        f(&mut state);
        state.changes += 1;
        self.changed.notify_all();
    }
}

/// This thread's ledger and job, if any.
fn this_job() -> Option<(Arc<MemoryLedger>, usize)> {
    JOB.with(|j| j.borrow().clone())
}

/// Runs `f` as job `job` of `ledger` (None: no ledger): the solves it starts on this thread
/// plan for the ledger's room less what the other jobs hold, and what they record is held
/// until `f` returns (a batch's mesh: its results and pipeline included). Jobs are told
/// apart by `job`.
pub fn with_memory_ledger<T>(
    ledger: Option<&Arc<MemoryLedger>>,
    job: usize,
    f: impl FnOnce() -> T,
) -> T {
    /// Ends the scope also where `f` panics: a record left behind would make the other
    /// jobs wait for nothing.
    struct Scope(Option<(Arc<MemoryLedger>, usize)>);
    impl Drop for Scope {
        fn drop(&mut self) {
            if let Some((ledger, job)) = JOB.with(|j| j.replace(self.0.take())) {
                ledger.change(|s| {
                    s.held.remove(&job);
                    s.active.remove(&job);
                });
            }
        }
    }
    if let Some(ledger) = ledger {
        ledger.change(|s| {
            s.active.insert(job);
        });
    }
    let old = JOB.with(|j| j.replace(ledger.map(|l| (l.clone(), job))));
    let _scope = Scope(old);
    f()
}

/// The ledger's room less what the other jobs hold, for a solve on this thread (None: no
/// ledger here).
pub(crate) fn ledger_room() -> Option<f64> {
    let (ledger, job) = this_job()?;
    let held = ledger.state.lock().unwrap().others_hold(job);
    Some((ledger.room - held).max(0.0))
}

/// Records that this thread's job planned a solve's peak of `bytes`, until its
/// [`with_memory_ledger`] scope ends (no-op without a ledger). A job's solves run one after
/// another, so it holds the largest of their peaks; its results and the memory its pipeline
/// holds around them go when the scope ends, which is when the record goes too.
pub(crate) fn reserve(bytes: f64) {
    if let Some((ledger, job)) = this_job() {
        ledger.change(|s| {
            let h = s.held.entry(job).or_insert(0.0);
            *h = h.max(bytes);
        });
    }
}

/// This thread's job's turn to plan a solve, waited for: one job plans at a time, so that
/// none measures the room while another's analysis holds memory it has not yet recorded.
/// Held until dropped (None: no ledger here).
pub(crate) fn turn_to_plan() -> Option<PlanTurn> {
    let (ledger, _) = this_job()?;
    let mut state = ledger.state.lock().unwrap();
    while state.planning {
        state = ledger.changed.wait(state).unwrap();
    }
    state.planning = true;
    drop(state);
    Some(PlanTurn(ledger))
}

/// A job's turn to plan ([`turn_to_plan`]).
pub(crate) struct PlanTurn(Arc<MemoryLedger>);

impl Drop for PlanTurn {
    fn drop(&mut self) {
        // Not a change of memory: it wakes the jobs waiting for the turn, not for memory.
        self.0.state.lock().unwrap().planning = false;
        self.0.changed.notify_all();
    }
}

/// The ledger's change count (None: no ledger here), to pass to [`wait_for_change`] after
/// a plan made now.
pub(crate) fn changes_seen() -> Option<usize> {
    let (ledger, _) = this_job()?;
    Some(ledger.state.lock().unwrap().changes)
}

/// After a plan that did not fit, made at change count `seen` ([`changes_seen`]): whether
/// to plan again. At once where something changed since (memory the plan counted may be
/// free now); after waiting for a change where this thread's job holds nothing and another
/// job is at work that may free memory (its own pipeline's, or a solve it recorded) —
/// unless every other job is waiting too, where one must give way: this one is refused, and
/// its scope's end wakes them. False where waiting cannot help.
pub(crate) fn wait_for_change(seen: Option<usize>) -> bool {
    let (Some((ledger, job)), Some(seen)) = (this_job(), seen) else {
        return false;
    };
    let mut state = ledger.state.lock().unwrap();
    if state.held.contains_key(&job) {
        return false;
    }
    if state.changes != seen {
        return true;
    }
    let others = state.active.iter().filter(|j| **j != job).count();
    let others_hold = state.others_hold(job) > 0.0;
    if others == 0 || (!others_hold && state.waiting >= others) {
        return false;
    }
    state.waiting += 1;
    // Woken by a change; the timeout only guards against a missed one.
    while state.changes == seen {
        state = ledger
            .changed
            .wait_timeout(state, Duration::from_secs(1))
            .unwrap()
            .0;
    }
    state.waiting -= 1;
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Barrier;

    /// Two jobs of one ledger: each plans for the room less what the other holds (its
    /// largest plan); one that holds nothing waits for the other to change something and
    /// plans again at once where a change came after its plan; one holding something, or
    /// alone, does not wait.
    #[test]
    fn jobs_plan_for_the_room_the_others_leave_and_wait_for_their_end() {
        let ledger = MemoryLedger::with_room(100.0);
        assert_eq!(ledger_room(), None);
        reserve(10.0); // no ledger: nothing recorded
        let (planned, go) = (Barrier::new(2), Barrier::new(2));
        std::thread::scope(|scope| {
            scope.spawn(|| {
                with_memory_ledger(Some(&ledger), 0, || {
                    reserve(70.0);
                    reserve(40.0);
                    assert_eq!(ledger_room(), Some(100.0), "its own plans are its own");
                    assert!(
                        !wait_for_change(changes_seen()),
                        "holding, it does not wait"
                    );
                    planned.wait();
                    go.wait();
                })
            });
            with_memory_ledger(Some(&ledger), 1, || {
                planned.wait();
                assert_eq!(ledger_room(), Some(30.0), "the other's largest plan counts");
                let seen = changes_seen();
                go.wait();
                assert!(wait_for_change(seen), "woken by the other's end");
                assert_eq!(ledger_room(), Some(100.0));
                assert!(
                    wait_for_change(seen),
                    "a plan older than a change is redone"
                );
                assert!(
                    !wait_for_change(changes_seen()),
                    "alone: nothing to wait for"
                );
            });
        });
        assert!(ledger.state.lock().unwrap().held.is_empty());
        // A panic inside a scope ends it too.
        let caught = std::panic::catch_unwind(|| {
            with_memory_ledger(Some(&ledger), 2, || {
                reserve(5.0);
                panic!("a mesh's pipeline failed");
            })
        });
        assert!(caught.is_err());
        let state = ledger.state.lock().unwrap();
        assert!(state.held.is_empty() && state.active.is_empty());
        drop(state);
        assert_eq!(ledger_room(), None);
    }

    /// Two jobs that hold nothing and whose plans both failed (each counted the other's
    /// pipeline memory): the first waits, the second gives way instead of waiting too (no
    /// deadlock), and its end wakes the first. One job plans at a time.
    #[test]
    fn jobs_waiting_on_each_other_give_way_and_plan_one_at_a_time() {
        let ledger = MemoryLedger::with_room(100.0);
        let both_in = Barrier::new(2);
        let turn_taken = std::sync::atomic::AtomicBool::new(false);
        std::thread::scope(|scope| {
            scope.spawn(|| {
                with_memory_ledger(Some(&ledger), 0, || {
                    let seen = changes_seen();
                    both_in.wait();
                    assert!(wait_for_change(seen), "woken when the other gave way");
                })
            });
            with_memory_ledger(Some(&ledger), 1, || {
                both_in.wait();
                while ledger.state.lock().unwrap().waiting == 0 {
                    std::thread::sleep(Duration::from_millis(5));
                }
                assert!(
                    !wait_for_change(changes_seen()),
                    "the other waits: give way"
                );
                let turn = turn_to_plan();
                scope.spawn(|| {
                    with_memory_ledger(Some(&ledger), 2, || {
                        let _turn = turn_to_plan();
                        assert!(turn_taken.load(std::sync::atomic::Ordering::SeqCst));
                    })
                });
                std::thread::sleep(Duration::from_millis(50));
                turn_taken.store(true, std::sync::atomic::Ordering::SeqCst);
                drop(turn);
            });
        });
    }
}
