//! The GPU backend end to end (on lavapipe in CI): eigenpairs against the CPU direct
//! solver of #2, complete clusters, f64 residuals, the ADF from GPU pairs, and the
//! like-for-like CPU twin of the same iteration.

mod common;

use adf::eigen::{self, Backend, EigenOptions, Eigenpairs};
use adf::field::{self, AdfOptions};
use adf::mesh::{self, TriMesh};
use adf::operator::{LaplaceBeltrami, MassKind};
use adf::progress::Progress;
use common::gpu_available;

fn solve(op: &LaplaceBeltrami, k: usize, backend: Backend) -> Eigenpairs {
    eigen::solve(
        op,
        k,
        backend,
        &EigenOptions::default(),
        &Progress::hidden(),
    )
    .unwrap_or_else(|e| panic!("{} solve: {e}", backend.name()))
}

/// max_j |λ_j − μ_j| / λ_j over j ≥ 1.
fn max_rel_eig_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .skip(1)
        .map(|(x, y)| (x - y).abs() / y.abs())
        .fold(0.0, f64::max)
}

/// The acceptance checks of the GPU backend against the CPU direct solver.
fn check_against_cpu(mesh: &TriMesh, k: usize) -> (Eigenpairs, Eigenpairs) {
    let op = LaplaceBeltrami::new(mesh, MassKind::Lumped).unwrap();
    let cpu = solve(&op, k, Backend::Cpu);
    let gpu = solve(&op, k, Backend::Gpu);
    let stats = gpu.stats.iterative.as_ref().expect("iterative stats");
    eprintln!(
        "{}: adapter {} ({}), {} iterations, {} operator applications, max residual {:.2e}",
        mesh.name,
        stats.adapter.name,
        stats.adapter.backend,
        gpu.stats.iterations,
        gpu.stats.operator_applications,
        gpu.max_residual()
    );
    assert_eq!(gpu.stats.backend, "gpu");
    assert!(!stats.adapter.name.is_empty());
    let d = max_rel_eig_diff(&gpu.values, &cpu.values);
    assert!(
        d <= 1e-5,
        "{}: GPU eigenvalues differ from CPU by {d:e}",
        mesh.name
    );
    assert!(gpu.values[0].abs() < 1e-6 * gpu.values[1]);
    let r = gpu.max_residual();
    assert!(r <= 1e-4, "{}: GPU residual {r:e} (f64)", mesh.name);
    let o = common::orthonormality_defect(&op, &gpu);
    assert!(o <= 1e-4, "{}: ΦᵀMΦ − I = {o:e}", mesh.name);
    // ADF_0.5 from either set of pairs.
    let opts = AdfOptions::default();
    let (fa, fb) = (
        field::adf(&gpu, 0.5, &opts).unwrap(),
        field::adf(&cpu, 0.5, &opts).unwrap(),
    );
    let worst = fa
        .values
        .iter()
        .zip(&fb.values)
        .map(|(a, b)| (a - b).abs() / b.abs())
        .fold(0.0, f64::max);
    assert!(worst <= 1e-3, "{}: ADF_0.5 GPU vs CPU {worst:e}", mesh.name);
    (gpu, cpu)
}

#[test]
fn gpu_matches_cpu_on_a_40k_icosphere_with_complete_clusters() {
    if !gpu_available() {
        return;
    }
    let sphere = mesh::icosphere(6); // 40,962 vertices
    let (gpu, _) = check_against_cpu(&sphere, 100);
    // l = 0..9 fill exactly 100 pairs: every cluster of 2l+1 must be there, tight inside and
    // separated from the next.
    for l in 0..10usize {
        let range = l * l..(l + 1) * (l + 1);
        let vals = &gpu.values[range.clone()];
        let (lo, hi) = (vals[0], *vals.last().unwrap());
        let exact = (l * (l + 1)) as f64;
        assert!(
            hi - lo <= 1e-3 * exact.max(1.0),
            "l = {l}: cluster spread {lo}..{hi}"
        );
        if l > 0 {
            assert!(
                gpu.values[range.start - 1] < lo - 0.5,
                "l = {l} separated from l - 1"
            );
        }
    }
}

#[test]
fn gpu_matches_cpu_on_the_armadillo() {
    if !gpu_available() {
        return;
    }
    let mesh = mesh::load(common::shared_mesh("shapes/armadillo.obj")).unwrap();
    check_against_cpu(&mesh, 100);
}

#[test]
fn cpu_twin_runs_the_same_iteration() {
    // The cpu-iterative backend needs no adapter: always tested.
    let mut mesh = mesh::icosphere(5); // 10,242 vertices, made bumpy and anisotropic
    for p in &mut mesh.positions {
        let r = 1.0 + 0.15 * (3.0 * p[0]).sin() * (2.0 * p[1] + 0.5).cos() + 0.1 * p[2] * p[2];
        *p = [r * p[0] * 1.3, r * p[1], r * p[2] * 0.8];
    }
    let op = LaplaceBeltrami::new(&mesh, MassKind::Lumped).unwrap();
    let cpu = solve(&op, 60, Backend::Cpu);
    let twin = solve(&op, 60, Backend::CpuIterative);
    assert_eq!(twin.stats.backend, "cpu-iterative");
    let d = max_rel_eig_diff(&twin.values, &cpu.values);
    assert!(d <= 1e-6, "cpu-iterative vs cpu: {d:e}");
    assert!(twin.max_residual() <= 1e-4);
    if gpu_available() {
        let gpu = solve(&op, 60, Backend::Gpu);
        // Same algorithm, same start block: the same number of iterations (or one apart,
        // where f32 rounding tips a convergence test).
        assert!(gpu.stats.iterations.abs_diff(twin.stats.iterations) <= 1);
        let d = max_rel_eig_diff(&gpu.values, &twin.values);
        assert!(d <= 1e-6, "gpu vs cpu-iterative: {d:e}");
    }
}

#[test]
fn iterative_backends_refuse_the_fem_mass_clearly() {
    let op = LaplaceBeltrami::new(&mesh::icosphere(4), MassKind::Fem).unwrap();
    let err = eigen::solve(
        &op,
        20,
        Backend::CpuIterative,
        &EigenOptions::default(),
        &Progress::hidden(),
    )
    .unwrap_err();
    assert!(err.to_string().contains("lumped"), "{err}");
    assert_eq!(err.exit_code(), 4);
}
