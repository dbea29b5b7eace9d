//! The eigen stage against analytic spectra, a dense reference solve and its own invariants.

mod common;

use adf::eigen::{self, Backend, EigenOptions, Eigenpairs};
use adf::mesh::{self, TriMesh};
use adf::operator::{LaplaceBeltrami, MassKind};
use adf::progress::Progress;
use common::sphere_exact;
use nalgebra::DMatrix;

fn solve(mesh: &TriMesh, mass: MassKind, k: usize) -> (LaplaceBeltrami, Eigenpairs) {
    let op = LaplaceBeltrami::new(mesh, mass).unwrap();
    let pairs = eigen::solve(
        &op,
        k,
        Backend::Cpu,
        &EigenOptions::default(),
        &Progress::hidden(),
    )
    .unwrap();
    (op, pairs)
}

fn assert_pairs_sound(op: &LaplaceBeltrami, pairs: &Eigenpairs) {
    assert!(
        pairs.values.windows(2).all(|w| w[0] <= w[1]),
        "eigenvalues not ascending"
    );
    assert!(
        pairs.values[0].abs() < 1e-8 * pairs.values[1],
        "λ₀ = {} is not ≈ 0",
        pairs.values[0]
    );
    // Residuals recomputed here, independently of the solver's own report.
    let fresh = eigen::relative_residuals(op, &pairs.values, pairs.vectors.as_ref());
    let worst = fresh.iter().cloned().fold(0.0, f64::max);
    assert!(worst <= 1e-8, "max relative residual {worst:e} > 1e-8");
    let defect = common::orthonormality_defect(op, pairs);
    assert!(defect < 1e-9, "ΦᵀMΦ differs from I by {defect:e}");
}

/// Mean relative error of each l-cluster l = 1..=lmax.
fn cluster_errors(values: &[f64], lmax: usize) -> Vec<f64> {
    (1..=lmax)
        .map(|l| {
            let exact = (l * (l + 1)) as f64;
            let idx = l * l..(l + 1) * (l + 1);
            values[idx.clone()]
                .iter()
                .map(|v| (v - exact).abs() / exact)
                .sum::<f64>()
                / idx.len() as f64
        })
        .collect()
}

#[test]
fn sphere_converges_at_second_order_with_complete_multiplicities() {
    let k = 100; // l = 0..=9 exactly: 1 + 3 + … + 19
    let mut previous: Option<Vec<f64>> = None;
    for level in 2..=5 {
        let (op, pairs) = solve(&mesh::icosphere(level), MassKind::Lumped, k);
        assert_pairs_sound(&op, &pairs);
        if level >= 4 {
            // Every l-cluster complete: the 2l+1 values nearest l(l+1) are exactly indices l²..(l+1)².
            for l in 1..=9usize {
                let exact = (l * (l + 1)) as f64;
                for i in l * l..(l + 1) * (l + 1) {
                    let rel = (pairs.values[i] - exact).abs() / exact;
                    assert!(
                        rel < 0.05,
                        "level {level}: λ_{i} = {} not in the l = {l} cluster",
                        pairs.values[i]
                    );
                }
            }
        }
        let errors = cluster_errors(&pairs.values, 9);
        if let Some(prev) = &previous {
            for (l, (e0, e1)) in prev.iter().zip(&errors).enumerate() {
                let ratio = e0 / e1;
                println!(
                    "level {level}, l = {}: error {e1:.3e}, ratio {ratio:.3}",
                    l + 1
                );
                if level >= 4 && l == 0 {
                    // l = 1 superconverges (the coordinate functions are almost exact discrete
                    // eigenvectors on an inscribed mesh): at least second order.
                    assert!(
                        ratio > 3.6,
                        "l = 1: error ratio {ratio} is below second order"
                    );
                } else if level >= 4 {
                    assert!(
                        (3.6..4.4).contains(&ratio),
                        "l = {}: error ratio {ratio} is not ≈ 4",
                        l + 1
                    );
                }
            }
        }
        previous = Some(errors);
    }
}

#[test]
fn sphere_40k_matches_the_reference_accuracy() {
    let sphere = mesh::icosphere(6);
    assert_eq!(sphere.num_vertices(), 40962);
    let (op, pairs) = solve(&sphere, MassKind::Lumped, 101);
    assert!(pairs.stats.method.contains("Lanczos"));
    let rel = |i: usize| (pairs.values[i] - sphere_exact(i)).abs() / sphere_exact(i);
    println!(
        "λ_10 relative error {:.3e}, λ_100 {:.3e}",
        rel(10),
        rel(100)
    );
    assert!(rel(10) < 3e-4, "λ_10 relative error {}", rel(10));
    assert!(rel(100) < 3e-3, "λ_100 relative error {}", rel(100));
    assert_pairs_sound(&op, &pairs);
}

/// Neumann eigenvalues of the unit square, π²(m² + n²), m, n ≥ 0, ascending.
fn square_exact(count: usize) -> Vec<f64> {
    let mut v: Vec<f64> = (0..20)
        .flat_map(|m| (0..20).map(move |n| std::f64::consts::PI.powi(2) * (m * m + n * n) as f64))
        .collect();
    v.sort_by(f64::total_cmp);
    v.truncate(count);
    v
}

#[test]
fn neumann_square_spectrum_and_multiplicities() {
    let (op, pairs) = solve(&mesh::grid_square(64), MassKind::Lumped, 40);
    assert_pairs_sound(&op, &pairs);
    let exact = square_exact(40);
    for (i, (v, e)) in pairs.values.iter().zip(&exact).enumerate().skip(1) {
        let rel = (v - e).abs() / e;
        assert!(rel < 1e-2, "λ_{i} = {v}, exact {e}, relative error {rel}");
    }
    // Multiplicities: values of one exact group are closer to each other than to any other group.
    let mut i = 1;
    while i < 40 {
        let mut j = i;
        while j + 1 < 40 && (exact[j + 1] - exact[i]).abs() < 1e-9 {
            j += 1;
        }
        let spread = pairs.values[j] - pairs.values[i];
        if j + 1 < 40 {
            let gap = pairs.values[j + 1] - pairs.values[j];
            assert!(
                spread < 0.2 * gap,
                "group at {}: spread {spread} vs gap {gap}",
                exact[i]
            );
        }
        i = j + 1;
    }
}

/// A dense generalised solve in nalgebra, written here independently of the crate.
fn dense_reference(op: &LaplaceBeltrami) -> Vec<f64> {
    let n = op.n();
    let l = DMatrix::from_fn(n, n, |i, j| op.stiffness.get(i, j));
    let m = match &op.mass {
        adf::operator::Mass::Lumped(d) => {
            DMatrix::from_diagonal(&nalgebra::DVector::from_vec(d.clone()))
        }
        adf::operator::Mass::Fem(m) => DMatrix::from_fn(n, n, |i, j| m.get(i, j)),
    };
    let c = nalgebra::Cholesky::new(m).unwrap().l();
    let x = c.solve_lower_triangular(&l).unwrap();
    let b = c.solve_lower_triangular(&x.transpose()).unwrap();
    let b = (&b + b.transpose()) * 0.5;
    let mut v: Vec<f64> = nalgebra::SymmetricEigen::new(b)
        .eigenvalues
        .iter()
        .cloned()
        .collect();
    v.sort_by(f64::total_cmp);
    v
}

fn bumpy_sphere() -> TriMesh {
    let mut s = mesh::icosphere(3);
    for p in &mut s.positions {
        let r = 1.0 + 0.15 * (3.0 * p[0]).sin() * (2.0 * p[1] + 0.5).cos() + 0.1 * p[2] * p[2];
        *p = [r * p[0] * 1.3, r * p[1], r * p[2] * 0.8];
    }
    s.name = "bumpy sphere".into();
    s
}

#[test]
fn small_meshes_agree_with_a_dense_solve() {
    for (mesh, k) in [(bumpy_sphere(), 60), (mesh::torus(1.0, 0.35, 40, 20), 60)] {
        for mass in [MassKind::Lumped, MassKind::Fem] {
            let (op, pairs) = solve(&mesh, mass, k);
            assert!(
                pairs.stats.method.contains("Lanczos"),
                "{}: the iterative path must run",
                mesh.name
            );
            assert_pairs_sound(&op, &pairs);
            let reference = dense_reference(&op);
            let scale = reference[1];
            for (i, (&v, &r)) in pairs.values.iter().zip(&reference).enumerate() {
                let err = (v - r).abs() / r.max(scale);
                assert!(
                    err < 1e-9,
                    "{} {mass:?}: λ_{i} = {v} vs dense {r} ({err:e})",
                    mesh.name
                );
            }
        }
    }
}

#[test]
fn torus_and_fem_mass_give_positive_spectra_and_tiny_meshes_use_the_dense_path() {
    // Tiny mesh: the dense path, same guarantees.
    let (op, pairs) = solve(&mesh::icosphere(1), MassKind::Fem, 20);
    assert!(pairs.stats.method.contains("dense"));
    assert_pairs_sound(&op, &pairs);
    // The dense path against the independent nalgebra reference, both masses.
    for mass in [MassKind::Lumped, MassKind::Fem] {
        let (op, pairs) = solve(&mesh::torus(1.0, 0.35, 20, 10), mass, 100);
        assert!(pairs.stats.method.contains("dense"));
        assert_pairs_sound(&op, &pairs);
        let reference = dense_reference(&op);
        for (i, (&v, &r)) in pairs.values.iter().zip(&reference).enumerate() {
            let err = (v - r).abs() / r.max(reference[1]);
            assert!(err < 1e-9, "dense {mass:?}: λ_{i} = {v} vs {r}");
        }
    }
    // Asking for more pairs than vertices is a clear error.
    let op = LaplaceBeltrami::new(&mesh::icosphere(1), MassKind::Lumped).unwrap();
    let err = eigen::solve(
        &op,
        43,
        Backend::Cpu,
        &EigenOptions::default(),
        &Progress::hidden(),
    )
    .unwrap_err();
    assert!(err.to_string().contains("only 42 vertices"), "{err}");
    // A request whose working set no machine has (k = 30,000 on 163,842 vertices goes dense:
    // ~640 GB) is refused before anything is allocated, on every backend.
    let big = LaplaceBeltrami::new(&mesh::icosphere(7), MassKind::Lumped).unwrap();
    for backend in [Backend::Cpu, Backend::CpuIterative] {
        let err = eigen::solve(
            &big,
            30_000,
            backend,
            &EigenOptions::default(),
            &Progress::hidden(),
        )
        .unwrap_err();
        let msg = err.to_string();
        assert!(
            msg.contains("needs about") && msg.contains("GB are available"),
            "{backend:?}: {msg}"
        );
        assert_eq!(err.exit_code(), 4);
    }
}

#[test]
fn same_seed_same_result_and_k_is_respected() {
    let s = bumpy_sphere();
    let (_, a) = solve(&s, MassKind::Lumped, 30);
    let (_, b) = solve(&s, MassKind::Lumped, 30);
    assert_eq!(a.values, b.values, "a seeded solve must be reproducible");
    assert_eq!(a.len(), 30);
    assert_eq!(a.vectors.ncols(), 30);
    assert_eq!(a.vectors.nrows(), s.num_vertices());
}
