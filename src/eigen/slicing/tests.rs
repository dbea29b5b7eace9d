//! Slicing's repairs under injected misses.

use super::*;
use crate::eigen::lanczos::tests::sphere_10k;
use crate::eigen::pairs::EigenSolver;
use std::collections::HashMap;
use std::sync::Mutex;

/// Slice solves made to miss a pair, keyed by the solve's seed (each test its own, as
/// tests run side by side): an interval and attempt listed loses its last pair, as a
/// Krylov basis that had not yet found one of its pairs would.
type Misses = HashMap<u64, Vec<([f64; 2], Attempt)>>;
static MISSES: Mutex<Option<Misses>> = Mutex::new(None);

pub(super) fn injected_miss(
    seed: u64,
    attempt: Attempt,
    (lo, hi): (f64, f64),
    mut values: Vec<f64>,
) -> Vec<f64> {
    let plan = MISSES.lock().unwrap();
    let seed = match attempt {
        Attempt::First => seed,
        Attempt::Repair => seed ^ REPAIR_SEED,
    };
    let listed = plan
        .as_ref()
        .and_then(|p| p.get(&seed))
        .is_some_and(|l| l.iter().any(|&(i, a)| i == [lo, hi] && a == attempt));
    if listed {
        values.pop();
    }
    values
}

fn plan(seed: u64, misses: Vec<([f64; 2], Attempt)>) {
    MISSES
        .lock()
        .unwrap()
        .get_or_insert_with(HashMap::new)
        .insert(seed, misses);
}

fn sliced_solve(op: &LaplaceBeltrami, k: usize, seed: u64) -> Eigenpairs {
    let options = EigenOptions {
        seed,
        slicing: Slicing::On,
        slice_pairs: 60,
        ..Default::default()
    };
    let mut solver = ShiftInvertLanczos::new(op, options, &Progress::hidden()).unwrap();
    solver.solve(k, &Progress::hidden()).unwrap()
}

fn assert_matches(a: &Eigenpairs, b: &Eigenpairs) {
    assert_eq!(a.len(), b.len());
    let l1 = b.values[1];
    for (x, y) in a.values.iter().zip(&b.values) {
        assert!((x - y).abs() <= 1e-10 * y.abs().max(l1), "{x} against {y}");
    }
    assert!(a.max_residual() <= 1e-8);
}

/// A slice that misses a pair is solved again on its own, with a larger basis from
/// another start, and the report says so; no fallback to one band.
#[test]
fn a_slice_that_misses_a_pair_is_solved_again_on_its_own() {
    let op = sphere_10k();
    let k = 300;
    let reference = sliced_solve(&op, k, 11);
    assert!(reference.stats.slices.len() >= 4);
    let report = reference.stats.slicing.as_ref().unwrap();
    assert!(
        report.fallback.is_none() && report.repairs.is_empty(),
        "{report:?}"
    );
    // The third slice misses one of its pairs at first.
    let inside = reference.stats.slices[2].interval;
    plan(12, vec![(inside, Attempt::First)]);
    let repaired = sliced_solve(&op, k, 12);
    let report = repaired.stats.slicing.as_ref().unwrap();
    assert!(report.fallback.is_none(), "{report:?}");
    assert_eq!(report.repairs.len(), 1, "{report:?}");
    let repair = &report.repairs[0];
    assert!(
        repair.repaired && repair.action.contains("solved again"),
        "{repair:?}"
    );
    assert!(repair.problem.contains("found"), "{repair:?}");
    assert_eq!(repair.interval, inside);
    assert_eq!(repaired.stats.slices.len(), reference.stats.slices.len());
    assert_matches(&repaired, &reference);
}

/// A slice that misses twice is merged with its neighbour and solved as one interval.
#[test]
fn a_slice_that_misses_twice_is_merged_with_its_neighbour() {
    let op = sphere_10k();
    let k = 300;
    let reference = sliced_solve(&op, k, 21);
    let inside = reference.stats.slices[1].interval;
    plan(
        22,
        vec![(inside, Attempt::First), (inside, Attempt::Repair)],
    );
    let repaired = sliced_solve(&op, k, 22);
    let report = repaired.stats.slicing.as_ref().unwrap();
    assert!(report.fallback.is_none(), "{report:?}");
    assert_eq!(report.repairs.len(), 2, "{report:?}");
    assert!(!report.repairs[0].repaired && report.repairs[0].action.contains("merged"));
    assert!(report.repairs[1].repaired && report.repairs[1].action.contains("merged"));
    // One slice fewer, and the merged one spans both.
    assert_eq!(
        repaired.stats.slices.len() + 1,
        reference.stats.slices.len()
    );
    assert_eq!(
        repaired.stats.slices[1].interval,
        [inside[0], reference.stats.slices[2].interval[1]]
    );
    assert_matches(&repaired, &reference);
}

/// When every repair misses too, one band gives the pairs and the report says why.
#[test]
fn a_fallback_to_one_band_is_reported_with_its_reason() {
    let op = sphere_10k();
    let k = 300;
    let reference = sliced_solve(&op, k, 31);
    // The last slice misses, misses again, and merged with the slice below it misses
    // too.
    let slices = &reference.stats.slices;
    let last = slices[slices.len() - 1].interval;
    let merged = [slices[slices.len() - 2].interval[0], last[1]];
    plan(
        32,
        vec![
            (last, Attempt::First),
            (last, Attempt::Repair),
            (merged, Attempt::First),
        ],
    );
    let banded = sliced_solve(&op, k, 32);
    assert!(banded.stats.slices.is_empty(), "{}", banded.stats.method);
    let report = banded.stats.slicing.as_ref().unwrap();
    let why = report.fallback.as_deref().unwrap();
    assert!(why.contains("merged"), "{why}");
    assert_matches(&banded, &reference);
}

/// Under a memory ledger (solves side by side), a sliced solve records the peak it planned
/// for while its job lasts, so that the other jobs plan for what is left; and where the
/// room holds its slices one at a time but not two, it solves them one at a time, to the
/// same pairs.
#[test]
fn a_sliced_solve_plans_its_slices_within_a_ledgers_room() {
    use crate::eigen::base::ledger::{MemoryLedger, ledger_room, with_memory_ledger};
    use crate::eigen::base::machine::sliced_peak_bytes;
    let op = sphere_10k();
    let k = 300;
    let options = EigenOptions {
        seed: 41,
        slicing: Slicing::On,
        slice_pairs: 60,
        threads: 2,
        ..Default::default()
    };
    let solve_in = |room: f64| {
        let ledger = MemoryLedger::with_room(room);
        with_memory_ledger(Some(&ledger), 0, || {
            let mut solver =
                ShiftInvertLanczos::new(&op, options.clone(), &Progress::hidden()).unwrap();
            let entries = solver.symbolic().unwrap().len_val();
            let pairs = solver.solve(k, &Progress::hidden()).unwrap();
            // What another job of the ledger may plan for while this one's scope lasts.
            let left = with_memory_ledger(Some(&ledger), 1, ledger_room).unwrap();
            (pairs, entries, room - left)
        })
    };
    let (roomy, entries, held) = solve_in(1e12);
    let report = roomy.stats.slicing.clone().unwrap();
    assert!(report.fallback.is_none(), "{report:?}");
    assert_eq!(
        roomy.stats.slices_at_once, 2,
        "two threads and room for both"
    );
    let biggest = roomy
        .stats
        .slices
        .iter()
        .map(|s| s.count_below[1] - s.count_below[0])
        .max()
        .unwrap();
    let n = op.n();
    let peak = |jobs| sliced_peak_bytes(n, k, entries, slice_columns(biggest), jobs);
    assert!(
        held >= peak(2) && held > 8.0 * (n * k) as f64,
        "held {held} for a planned peak of {}",
        peak(2)
    );

    // Room for one slice beside the result, not for two.
    let room = 1.05 * peak(1);
    assert!(room < peak(2));
    let (tight, _, held) = solve_in(room);
    let report = tight.stats.slicing.clone().unwrap();
    assert!(report.fallback.is_none(), "{report:?}");
    assert_eq!(tight.stats.slices_at_once, 1);
    assert!(held >= peak(1) && held <= room, "held {held} of {room}");
    assert_matches(&tight, &roomy);
}
