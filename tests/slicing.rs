//! Spectrum slicing: complete clusters, the single band's answer, clusters on a boundary.

mod common;

use adf::eigen::slicing::Slicing;
use adf::eigen::{self, Backend, EigenOptions, Eigenpairs};
use adf::mesh;
use adf::operator::{LaplaceBeltrami, MassKind};
use adf::progress::Progress;
use faer::Mat;

fn solve(op: &LaplaceBeltrami, k: usize, options: EigenOptions) -> Eigenpairs {
    eigen::solve(op, k, Backend::Cpu, &options, &Progress::hidden()).unwrap()
}

fn sliced(boundaries: Vec<f64>) -> EigenOptions {
    EigenOptions {
        slicing: Slicing::On,
        slice_boundaries: boundaries,
        ..Default::default()
    }
}

fn single() -> EigenOptions {
    EigenOptions {
        slicing: Slicing::Off,
        ..Default::default()
    }
}

/// The slices' inertia counts chain up and account for every returned pair.
fn assert_counts_consistent(pairs: &Eigenpairs, k: usize) {
    let slices = &pairs.stats.slices;
    assert!(slices.len() >= 2, "not sliced: {}", pairs.stats.method);
    assert_eq!(slices[0].count_below[0], 0);
    for w in slices.windows(2) {
        assert_eq!(w[0].count_below[1], w[1].count_below[0]);
        assert_eq!(w[0].interval[1], w[1].interval[0]);
    }
    for s in slices {
        assert_eq!(s.pairs, s.count_below[1].min(k) - s.count_below[0].min(k));
        let inside = pairs
            .values
            .iter()
            .filter(|&&v| v > s.interval[0] && v <= s.interval[1])
            .count();
        assert_eq!(inside, s.pairs, "slice {:?}", s.interval);
    }
    assert_eq!(slices.iter().map(|s| s.pairs).sum::<usize>(), k);
    assert!(slices.last().unwrap().count_below[1] >= k);
}

fn assert_sound(op: &LaplaceBeltrami, pairs: &Eigenpairs) {
    assert!(pairs.values.windows(2).all(|w| w[0] <= w[1]));
    let fresh = eigen::relative_residuals(op, &pairs.values, pairs.vectors.as_ref());
    let worst = fresh.iter().cloned().fold(0.0, f64::max);
    assert!(worst <= 1e-8, "max relative residual {worst:e}");
    // The reported residuals (most kept from the slices' own checks) are the pairs' own.
    for (j, (r, f)) in pairs.residuals.iter().zip(&fresh).enumerate() {
        assert!(
            (r - f).abs() <= 1e-6 * f,
            "pair {j}: reported {r:e}, fresh {f:e}"
        );
    }
    let defect = common::orthonormality_defect(op, pairs);
    assert!(defect <= 1e-10, "ΦᵀMΦ − I = {defect:e}");
}

fn assert_same_values(a: &Eigenpairs, b: &Eigenpairs) {
    let l1 = b.values[1];
    for (x, y) in a.values.iter().zip(&b.values) {
        let rel = (x - y).abs() / y.abs().max(l1);
        assert!(rel <= 1e-10, "{x} vs {y}: {rel:e}");
    }
}

/// Slicing delivered its pairs from slices, with no fallback to one band.
fn assert_sliced_without_fallback(pairs: &Eigenpairs) {
    assert!(
        !pairs.stats.slices.is_empty(),
        "not sliced: {}",
        pairs.stats.method
    );
    let report = pairs.stats.slicing.as_ref().expect("a slicing report");
    assert!(report.fallback.is_none(), "{report:?}");
    assert!(report.repairs.iter().all(|r| r.repaired), "{report:?}");
}

/// The icosphere of `level` jittered by `amplitude` and renumbered: the same sphere as
/// another program would write it, its clusters no longer exactly degenerate.
fn jittered_sphere(level: u32, amplitude: f64) -> LaplaceBeltrami {
    let m = mesh::shuffled(&mesh::jittered(&mesh::icosphere(level), amplitude, 5), 6);
    LaplaceBeltrami::new(&m, MassKind::Lumped).unwrap()
}

#[test]
fn jittered_and_renumbered_spheres_slice_and_match_the_single_band() {
    // Jitter from the last bits (1e-15) to 1e-6, each sphere renumbered, at k = 600 in
    // narrow slices (10 of them, so more boundaries meet the clusters): every one sliced
    // with its counts met, orthonormal to 1e-10; the extremes also against one band.
    let k = 600;
    for amplitude in [1e-15, 1e-12, 1e-9, 1e-6] {
        let op = jittered_sphere(5, amplitude);
        let options = EigenOptions {
            slice_pairs: 60,
            ..sliced(Vec::new())
        };
        let pairs = solve(&op, k, options);
        assert_sliced_without_fallback(&pairs);
        assert!(pairs.stats.slices.len() >= 8, "jitter {amplitude:e}");
        assert_counts_consistent(&pairs, k);
        assert_sound(&op, &pairs);
        if amplitude == 1e-15 || amplitude == 1e-6 {
            assert_same_values(&pairs, &solve(&op, k, single()));
        }
    }
}

#[test]
fn sphere_clusters_to_l_30_complete_at_k_1500() {
    // Jittered in the last bits and renumbered (the sphere another program writes): its
    // clusters split by ~1e-13, and every slice boundary between them must still hold.
    let op = jittered_sphere(5, 1e-12);
    let k = 1500;
    let pairs = solve(&op, k, EigenOptions::default());
    assert_sliced_without_fallback(&pairs);
    assert_counts_consistent(&pairs, k);
    assert_sound(&op, &pairs);
    // Cluster l = the 2l+1 values from l² on: their spread is well below the gaps that
    // separate them from l − 1 and l + 1, and they approach l(l+1) at second order.
    for l in 1..=30usize {
        let members = &pairs.values[l * l..(l + 1) * (l + 1)];
        let spread = members[members.len() - 1] - members[0];
        let gap_below = members[0] - pairs.values[l * l - 1];
        let gap_above = pairs.values[(l + 1) * (l + 1)] - members[members.len() - 1];
        assert!(
            spread < 0.5 * gap_below.min(gap_above),
            "l = {l}: spread {spread}, gaps {gap_below} and {gap_above}"
        );
        let exact = (l * (l + 1)) as f64;
        let mean = members.iter().sum::<f64>() / members.len() as f64;
        // Second order in l·h at this resolution: ~1e-4·l² (measured 8% at l = 30).
        assert!(
            (mean - exact).abs() / exact < 1e-4 * (l * l) as f64 + 1e-3,
            "l = {l}: {mean}"
        );
    }
}

#[test]
fn sliced_equals_the_single_band() {
    let op = LaplaceBeltrami::new(&mesh::icosphere(5), MassKind::Lumped).unwrap();
    let k = 300;
    let a = solve(&op, k, sliced(Vec::new()));
    let b = solve(&op, k, single());
    assert!(b.stats.slices.is_empty());
    assert_counts_consistent(&a, k);
    assert_sound(&op, &a);
    assert_same_values(&a, &b);
    // Same subspaces, cluster by cluster (l = 0..16 fill the first 289 pairs).
    for l in 0..17usize {
        let cols = l * l..(l + 1) * (l + 1);
        let m = cols.len();
        let (n, mut worst) = (op.n(), 1.0f64);
        let mut mb = Mat::<f64>::zeros(n, m);
        for (c, j) in cols.clone().enumerate() {
            let x: Vec<f64> = b.vectors.col(j).iter().copied().collect();
            let mut y = vec![0.0; n];
            op.mass.apply(&x, &mut y);
            for i in 0..n {
                mb[(i, c)] = y[i];
            }
        }
        let g = a.vectors.subcols(cols.start, m).transpose() * &mb;
        let s = g.singular_values().unwrap();
        for v in s {
            worst = worst.min(v);
        }
        assert!(
            worst >= 1.0 - 1e-8,
            "l = {l}: smallest singular value {worst}"
        );
    }
}

#[test]
fn slices_solved_one_at_a_time_in_the_result_equal_slices_side_by_side() {
    // One thread: one slice at a time, each in the result's free columns (the memory-bound
    // path of big meshes); two: side by side, each in a basis of its own.
    let op = LaplaceBeltrami::new(&mesh::icosphere(5), MassKind::Lumped).unwrap();
    let k = 600;
    let with = |threads| {
        solve(
            &op,
            k,
            EigenOptions {
                threads,
                ..sliced(Vec::new())
            },
        )
    };
    let (one, two) = (with(1), with(2));
    assert_eq!(one.stats.slices_at_once, 1);
    assert_eq!(two.stats.slices_at_once, 2);
    for pairs in [&one, &two] {
        assert_counts_consistent(pairs, k);
        assert_sound(&op, pairs);
    }
    assert_same_values(&one, &two);
}

#[test]
fn a_cluster_on_a_slice_boundary_comes_out_whole() {
    let op = LaplaceBeltrami::new(&mesh::icosphere(5), MassKind::Lumped).unwrap();
    let k = 300;
    let reference = solve(&op, k, single());
    // The icosphere's l = 12 cluster holds exactly degenerate groups (icosahedral
    // symmetry): put boundaries on one of them, and on the l = 15 cluster's middle.
    let on_cluster = reference.values[12 * 12 + 6];
    let also = reference.values[15 * 15 + 15];
    let boundaries = vec![60.0, on_cluster, also, 400.0];
    // Both ways of running the slices (see above) merge the slices around it.
    let one_at_a_time = EigenOptions {
        threads: 1,
        ..sliced(boundaries.clone())
    };
    let again = solve(&op, k, one_at_a_time);
    assert_eq!(again.stats.slices_at_once, 1);
    assert_counts_consistent(&again, k);
    assert_sound(&op, &again);
    assert_same_values(&again, &reference);
    let pairs = solve(&op, k, sliced(boundaries));
    assert_counts_consistent(&pairs, k);
    assert_sound(&op, &pairs);
    assert_same_values(&pairs, &reference);
    // The boundary moved off the cluster: every member lies on one side of it.
    for s in &pairs.stats.slices {
        for b in s.interval {
            let near = reference
                .values
                .iter()
                .filter(|&&v| (v - b).abs() < 1e-6 * b.abs())
                .count();
            assert_eq!(near, 0, "boundary {b} still sits on an eigenvalue");
        }
    }
    let group: Vec<f64> = reference
        .values
        .iter()
        .copied()
        .filter(|v| (v - on_cluster).abs() < 1e-9 * on_cluster)
        .collect();
    assert!(group.len() >= 3, "a degenerate group: {group:?}");
}

#[test]
fn a_solver_used_again_after_a_sliced_solve_gives_the_same_pairs() {
    // Slicing frees the band's factor once its lowest slice is done (memory); a later solve
    // on the same solver makes it again.
    let op = LaplaceBeltrami::new(&mesh::icosphere(5), MassKind::Lumped).unwrap();
    let mut solver =
        eigen::solver(&op, Backend::Cpu, &sliced(Vec::new()), &Progress::hidden()).unwrap();
    let many = solver.solve(300, &Progress::hidden()).unwrap();
    assert!(many.stats.slices.len() >= 2, "{}", many.stats.method);
    let again = solver.solve(40, &Progress::hidden()).unwrap();
    let fresh = solve(&op, 40, single());
    for (a, b) in again.values.iter().zip(&fresh.values) {
        assert!((a - b).abs() <= 1e-10 * b.abs().max(1.0), "{a} vs {b}");
    }
    assert!(again.residuals.iter().all(|&r| r <= 1e-8));
}

#[test]
fn a_torus_slices_as_it_solves_in_one_band_with_either_mass() {
    // A spectrum of pairs (the torus' rotational symmetry) rather than clusters, in narrow
    // slices, both ways of running them. The consistent (FEM) mass couples rows: the
    // slices' bases stay in the mesh's order, and the joint Rayleigh–Ritz and the residual
    // checks apply the sparse mass. Each slice's smooth start block is nearly dependent
    // (C² of a random block leans towards the eigenvalues next to its shift): normalised
    // once, it left every pair of its slice M-orthogonal only to ~3e-10 here (1e-8 on a
    // 14k-vertex PSB model at k = 600).
    for mass in [MassKind::Lumped, MassKind::Fem] {
        let op = LaplaceBeltrami::new(&mesh::torus(1.0, 0.35, 96, 40), mass).unwrap();
        let k = 200;
        let reference = solve(&op, k, single());
        for threads in [1, 2] {
            let options = EigenOptions {
                threads,
                slice_pairs: 40,
                ..sliced(Vec::new())
            };
            let pairs = solve(&op, k, options);
            assert!(
                pairs.stats.slices.len() >= 4,
                "{} slices",
                pairs.stats.slices.len()
            );
            assert_counts_consistent(&pairs, k);
            assert_sound(&op, &pairs);
            assert_same_values(&pairs, &reference);
        }
    }
}

#[test]
fn real_meshes_sliced_by_default_stay_orthonormal_and_match_the_single_band() {
    // PSB models at k = 600 (sliced by default): one slice of 161 was M-orthogonal only
    // to 1e-8, and one of 81 to 1.4e-8, before the ill-conditioned start blocks were
    // normalised twice; the icosphere never showed it.
    for id in [161, 81] {
        let m = mesh::load(common::shared().join(format!("psb/off/{id}.off"))).unwrap();
        let op = LaplaceBeltrami::new(&m, MassKind::Lumped).unwrap();
        let k = 600;
        let pairs = solve(&op, k, EigenOptions::default());
        assert!(
            pairs.stats.slices.len() >= 5,
            "PSB {id}: {}",
            pairs.stats.method
        );
        assert_counts_consistent(&pairs, k);
        assert_sound(&op, &pairs);
        assert_same_values(&pairs, &solve(&op, k, single()));
    }
}

/// Under a memory limit that holds a sliced solve's slices one at a time but not two side by
/// side, the slices run one at a time and the process stays under the limit (before, the
/// second slice's own check, beside the first slice's memory, refused the solve): the 41k
/// sphere at k = 951 (9 slices) under 650 MB, where two at a time peak at about 0.73 GB.
#[test]
fn a_memory_limit_that_holds_one_slice_at_a_time_is_kept() {
    let dir = tempfile::tempdir().unwrap();
    let sphere = dir.path().join("sphere.obj");
    adf::output::write_obj(&sphere, &mesh::icosphere(6)).unwrap();
    let limit = 650e6;
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_adf"))
        .arg("eigen")
        .arg(&sphere)
        .args(["-k", "951", "--threads", "2", "--memory-limit", "650M"])
        .args(["--json", "--quiet", "--out"])
        .arg(dir.path().join("pairs.npz"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let solver = &summary["solver"];
    assert!(solver["slices"].as_array().unwrap().len() >= 5, "{solver}");
    assert!(solver["slicing"]["fallback"].is_null(), "{solver}");
    assert_eq!(solver["slices_at_once"], 1, "{solver}");
    let peak = summary["peak_rss_bytes"].as_f64().unwrap();
    assert!(peak <= limit, "peak {peak} over the limit {limit}");
    assert!(summary["max_relative_residual"].as_f64().unwrap() <= 1e-8);
}
