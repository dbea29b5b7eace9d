//! The ADF stage: analytic sphere values, invariances, pose invariance on real meshes.

mod common;

use adf::eigen::{Backend, EigenOptions};
use adf::field::{self, AdfOptions};
use adf::mesh::{self, TriMesh};
use adf::operator::{LaplaceBeltrami, MassKind};
use adf::progress::Progress;

fn adf_fields(
    mesh: &TriMesh,
    ts: &[f64],
    options: &EigenOptions,
) -> (Vec<f64>, Vec<field::AdfField>) {
    let op = LaplaceBeltrami::new(mesh, MassKind::Lumped).unwrap();
    let t_min = ts.iter().cloned().fold(f64::INFINITY, f64::min);
    let pairs = field::solve_for_adf(
        &op,
        t_min,
        &AdfOptions::default(),
        Backend::Cpu,
        options,
        &Progress::hidden(),
    )
    .unwrap();
    let fields = ts
        .iter()
        .map(|&t| field::adf(&pairs, t, &AdfOptions::default()).unwrap())
        .collect();
    (pairs.values, fields)
}

#[test]
fn sphere_adf_matches_the_addition_theorem() {
    // Σ_m Y_lm(x)² = (2l+1)/4π on the unit sphere, so ADF_t ≡ Σ_{l≥1} (2l+1)/4π·e^{−t·l(l+1)/2}
    // over the l whose weight is ≥ δ.
    let sphere = mesh::icosphere(5);
    let (_, fields) = adf_fields(&sphere, &[2.0, 0.5], &EigenOptions::default());
    for f in &fields {
        let mut exact = 0.0;
        let mut used = 0;
        for l in 1..40 {
            let w = (-f.t * (l * (l + 1)) as f64 / 2.0).exp();
            if w < 0.01 {
                break;
            }
            exact += (2 * l + 1) as f64 / (4.0 * std::f64::consts::PI) * w;
            used += 2 * l + 1;
        }
        assert_eq!(
            f.pairs_used, used,
            "t = {}: wrong number of pairs summed",
            f.t
        );
        let worst = f
            .values
            .iter()
            .map(|v| (v - exact).abs() / exact)
            .fold(0.0, f64::max);
        println!(
            "t = {}: exact {exact:.6}, worst relative error {worst:.2e}",
            f.t
        );
        assert!(worst < 1e-3, "t = {}: worst relative error {worst}", f.t);
    }
}

fn rotation(ax: f64, ay: f64) -> [[f64; 3]; 3] {
    let (cx, sx, cy, sy) = (ax.cos(), ax.sin(), ay.cos(), ay.sin());
    // R = Ry · Rx
    [
        [cy, sy * sx, sy * cx],
        [0.0, cx, -sx],
        [-sy, cy * sx, cy * cx],
    ]
}

#[test]
fn rigid_motion_and_scale_leave_normalised_spectrum_and_scaled_adf_unchanged() {
    let spot = mesh::load(concat!(env!("CARGO_MANIFEST_DIR"), "/assets/spot.obj")).unwrap();
    let tight = EigenOptions {
        tolerance: 5e-10,
        ..Default::default()
    };
    let (ref_values, ref_fields) = adf_fields(&spot, &[0.5], &tight);
    let s = 3.7;
    let moved = spot.transformed(rotation(0.7, -1.3), s, [5.0, -2.0, 11.0]);
    let (values, fields) = adf_fields(&moved, &[0.5], &tight);
    let k = ref_values.len().min(values.len());
    for i in 1..k {
        let (a, b) = (ref_values[i] / ref_values[1], values[i] / values[1]);
        assert!((a - b).abs() <= 1e-8 * a, "λ_{i}/λ₁: {a} vs {b}");
    }
    assert_eq!(ref_fields[0].pairs_used, fields[0].pairs_used);
    let worst = ref_fields[0]
        .values
        .iter()
        .zip(&fields[0].values)
        .map(|(a, b)| (a - b * s * s).abs() / a)
        .fold(0.0, f64::max);
    println!("ADF·s² worst relative difference {worst:.2e}");
    assert!(worst <= 1e-8, "ADF·s² differs by {worst:e}");
}

#[test]
fn adf_is_pose_invariant_on_the_lion() {
    let dir = common::shared_mesh("poses/lion");
    let load = |name: &str| mesh::load(dir.join(name)).unwrap();
    let reference = load("lion_ref.obj");
    let (_, rf) = adf_fields(&reference, &[0.5], &EigenOptions::default());
    let mut worst: f64 = 1.0;
    for i in 1..=9 {
        let pose = load(&format!("lion_pose{i:02}.obj"));
        assert_eq!(pose.faces, reference.faces, "poses must share connectivity");
        let (_, pf) = adf_fields(&pose, &[0.5], &EigenOptions::default());
        let r = common::pearson(&rf[0].values, &pf[0].values);
        println!("lion pose {i:02}: Pearson correlation of ADF_0.5 with the reference {r:.4}");
        worst = worst.min(r);
    }
    assert!(worst >= 0.98, "worst pose correlation {worst}");
}

#[test]
fn ellipsoid_feature_points_are_the_two_ends_of_the_long_axis() {
    let e = mesh::icosphere(4).transformed(
        [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        1.0,
        [0.0; 3],
    );
    let e = TriMesh {
        positions: e
            .positions
            .iter()
            .map(|p| [3.0 * p[0], p[1], 0.8 * p[2]])
            .collect(),
        ..e
    };
    let (_, fields) = adf_fields(&e, &[1.0], &EigenOptions::default());
    let tips = field::feature_points(&e, &fields[0].values);
    assert_eq!(tips.len(), 2, "feature points {tips:?}");
    for v in tips {
        assert!(
            e.positions[v as usize][0].abs() > 2.99,
            "tip {v} at {:?}",
            e.positions[v as usize]
        );
    }
}

#[test]
fn truncation_keeps_whole_clusters_and_asks_for_more_when_short() {
    let o = AdfOptions::default();
    // λ₁ = 1, t = 1: cut at ln(100) ≈ 4.605.
    let values = [0.0, 1.0, 2.0, 4.604, 4.6045, 4.6055, 9.0];
    let (used, extended) = field::pairs_needed(&values, 1.0, &o).unwrap();
    assert_eq!(
        (used, extended),
        (5, true),
        "the cut must move past the 4.6 cluster"
    );
    let (used, extended) = field::pairs_needed(&[0.0, 1.0, 2.0, 4.0, 9.0], 1.0, &o).unwrap();
    assert_eq!((used, extended), (3, false));
    assert!(field::pairs_needed(&[0.0, 1.0, 2.0, 4.0], 1.0, &o).is_none());
    assert!(field::pairs_needed(&[0.0, 1.0, 2.0, 4.6, 4.6001], 1.0, &o).is_none());
}
