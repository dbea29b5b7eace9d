//! Zero-area and sliver triangles: no NaN or ∞ reaches the operator (intrinsic
//! mollification), and every eigensolver still meets its residual target with the right
//! spectrum; without mollification the f32 solver fails loudly instead of answering wrongly.

mod common;

use adf::eigen::{self, Backend, EigenOptions, ITERATIVE_TOLERANCE_FLOOR};
use adf::mesh::{self, TriMesh};
use adf::operator::{CsrMatrix, LaplaceBeltrami, Mass, MassKind};
use adf::progress::Progress;

/// A unit icosphere where every 7th face is split at a point `gap` (relative to the edge
/// length) inside its first edge: each split leaves one sliver whose angle at the new point
/// is nearly 180° (exactly 180°, a zero-area face, when `gap` is 0).
fn sphere_with_slivers(gap: f64) -> (TriMesh, usize) {
    let s = mesh::icosphere(3);
    let (mut positions, mut faces) = (s.positions.clone(), Vec::new());
    let mut slivers = 0;
    for (i, f) in s.faces.iter().enumerate() {
        if i % 7 != 0 {
            faces.push(*f);
            continue;
        }
        let [a, b, c] = f.map(|v| s.positions[v as usize]);
        let mid = [0, 1, 2].map(|d| 0.5 * (a[d] + b[d]));
        let p = [0, 1, 2].map(|d| mid[d] + gap * (c[d] - mid[d]));
        let q = positions.len() as u32;
        positions.push(p);
        faces.extend([[f[0], f[1], q], [f[1], f[2], q], [f[2], f[0], q]]);
        slivers += 1;
    }
    (TriMesh::new(positions, faces, "slivers").unwrap(), slivers)
}

fn solve(op: &LaplaceBeltrami, backend: Backend) -> adf::error::Result<eigen::Eigenpairs> {
    eigen::solve(
        op,
        16,
        backend,
        &EigenOptions::default(),
        &Progress::hidden(),
    )
}

#[test]
fn slivers_keep_the_operator_finite_and_the_solvers_on_target() {
    let base = LaplaceBeltrami::new(&mesh::icosphere(3), MassKind::Lumped).unwrap();
    assert_eq!((base.mollified_faces, base.mollification), (0, 0.0));
    let reference = solve(&base, Backend::Cpu).unwrap();
    let mut backends = vec![Backend::Cpu, Backend::CpuIterative];
    if common::gpu_available() {
        backends.push(Backend::Gpu);
    }
    // gap 1e-2 is a fair triangle (no mollification); the smaller gaps are slivers.
    let mut mild: Option<Vec<f64>> = None;
    for gap in [1e-2, 1e-5, 1e-8, 1e-11, 0.0] {
        let (m, slivers) = sphere_with_slivers(gap);
        let op = LaplaceBeltrami::new(&m, MassKind::Lumped).unwrap();
        if gap >= 1e-2 {
            assert_eq!(op.mollified_faces, 0, "gap {gap}");
        } else {
            assert_eq!(op.mollified_faces, slivers, "gap {gap}");
            assert!(op.mollification > 0.0 && op.mollification < 1e-6);
        }
        // Finite, and bounded: no weight beyond ~√(edge/ε).
        let max_weight = op.stiffness.vals.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        assert!(
            max_weight.is_finite() && max_weight < 1e4,
            "gap {gap}: {max_weight}"
        );
        let Mass::Lumped(mass) = &op.mass else {
            unreachable!()
        };
        assert!(mass.iter().all(|m| *m > 0.0 && m.is_finite()));
        for &backend in &backends {
            let pairs = solve(&op, backend).unwrap();
            let target = match backend {
                Backend::Cpu => EigenOptions::default().tolerance,
                _ => ITERATIVE_TOLERANCE_FLOOR,
            };
            assert!(
                pairs.max_residual() <= target,
                "gap {gap} {backend:?}: residual {:e}",
                pairs.max_residual()
            );
            // The slivers change the discretisation a little, not the spectrum (l(l+1)).
            for i in 1..16 {
                let rel = (pairs.values[i] - reference.values[i]).abs() / reference.values[i];
                assert!(rel < 5e-3, "gap {gap} {backend:?} λ{i}: {rel:e}");
            }
            // As the sliver flattens, the mollified spectrum converges (to the flat split).
            if backend == Backend::Cpu {
                if let Some(prev) = &mild {
                    for (i, (now, before)) in pairs.values.iter().zip(prev).enumerate().skip(1) {
                        let rel = (now - before).abs() / before;
                        assert!(rel < 1e-3, "gap {gap} λ{i} moved {rel:e}");
                    }
                }
                mild = Some(pairs.values.clone());
            }
        }
    }
}

#[test]
fn unmollified_slivers_make_the_f32_solver_fail_loudly() {
    // The same mesh with plain vector cotangents (|cot| up to ~10⁵): the direct solver still
    // copes; the f32 iteration cannot, and says so instead of returning a wrong spectrum.
    let (m, _) = sphere_with_slivers(1e-5);
    let mut lt = Vec::new();
    let mut lumped = vec![0.0; m.num_vertices()];
    for f in &m.faces {
        let p = f.map(|v| m.positions[v as usize]);
        for k in 0..3 {
            let (i, j) = ((k + 1) % 3, (k + 2) % 3);
            let u = [0, 1, 2].map(|d| p[i][d] - p[k][d]);
            let v = [0, 1, 2].map(|d| p[j][d] - p[k][d]);
            let c = [
                u[1] * v[2] - u[2] * v[1],
                u[2] * v[0] - u[0] * v[2],
                u[0] * v[1] - u[1] * v[0],
            ];
            let cross = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
            let w = 0.5 * (u[0] * v[0] + u[1] * v[1] + u[2] * v[2]) / cross;
            let (a, b) = (f[i], f[j]);
            lt.extend([(a, b, -w), (b, a, -w), (a, a, w), (b, b, w)]);
            lumped[f[k] as usize] += cross / 6.0;
        }
    }
    let area = lumped.iter().sum();
    let op = LaplaceBeltrami {
        stiffness: CsrMatrix::from_triplets(m.num_vertices(), lt),
        mass: Mass::Lumped(lumped),
        area,
        mollified_faces: 0,
        mollification: 0.0,
        diagonal_excess: Vec::new(),
    };
    let max_weight = op.stiffness.vals.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    assert!(max_weight > 1e4, "{max_weight}");
    let direct = solve(&op, Backend::Cpu).unwrap();
    assert!(direct.max_residual() <= EigenOptions::default().tolerance);
    match solve(&op, Backend::CpuIterative) {
        Err(e) => {
            let msg = e.to_string();
            assert!(msg.contains("use --backend cpu"), "{msg}");
        }
        Ok(p) => assert!(
            p.max_residual() <= 100.0 * ITERATIVE_TOLERANCE_FLOOR,
            "a wrong answer returned as a result: residual {:e}",
            p.max_residual()
        ),
    }
}

#[test]
fn coordinates_beyond_f64_squares_are_a_clear_error() {
    for scale in [1e200, 1e-200] {
        let mut m = mesh::icosphere(2);
        m.positions
            .iter_mut()
            .for_each(|p| *p = p.map(|c| c * scale));
        let e = LaplaceBeltrami::new(&m, MassKind::Lumped)
            .err()
            .unwrap_or_else(|| panic!("scale {scale:e} accepted"));
        assert!(e.to_string().contains("rescale"), "{e}");
    }
    // Far but safe scales work, and λ scales by 1/s².
    let base = LaplaceBeltrami::new(&mesh::icosphere(2), MassKind::Lumped).unwrap();
    let mut m = mesh::icosphere(2);
    m.positions
        .iter_mut()
        .for_each(|p| *p = p.map(|c| c * 1e20));
    let far = LaplaceBeltrami::new(&m, MassKind::Lumped).unwrap();
    let (a, b) = (
        solve(&base, Backend::Cpu).unwrap(),
        solve(&far, Backend::Cpu).unwrap(),
    );
    assert!((b.values[1] * 1e40 / a.values[1] - 1.0).abs() < 1e-9);
}
