//! Skeleton geometry on every closed mesh we have (the shared shapes, the lion's poses, the
//! dragon, the 76 PSB models): bone polylines and joint centres inside the surface
//! (generalised winding number > ½), smooth bones, dense enough to follow a limb.

mod common;

use adf::eigen::Backend;
use adf::progress::Progress;
use adf::skeleton::{self, GeometryReport, SkeletonOptions};
use std::path::PathBuf;

fn closed_meshes() -> Vec<PathBuf> {
    let shared = common::shared();
    let mut paths = Vec::new();
    let manifest = std::fs::read_to_string(shared.join("meshes/manifest.tsv")).expect("manifest");
    for line in manifest.lines().skip(1) {
        let cols: Vec<&str> = line.split('\t').collect();
        if cols.get(8) == Some(&"True") {
            paths.push(shared.join("meshes").join(cols[0]));
        }
    }
    let categories = std::fs::read_to_string(shared.join("psb/categories.tsv")).expect("psb");
    for line in categories.lines().skip(1) {
        if let Some(id) = line.split('\t').next() {
            paths.push(shared.join(format!("psb/off/{id}.off")));
        }
    }
    paths
}

fn report(path: &PathBuf) -> Option<GeometryReport> {
    let mesh = adf::mesh::load(path).expect("mesh");
    let (_, a) = skeleton::skeletonize_mesh(
        &mesh,
        &SkeletonOptions::default(),
        Backend::Cpu,
        &Default::default(),
        &Progress::hidden(),
    )
    .map_err(|e| eprintln!("{}: {e}", path.display()))
    .ok()?;
    Some(skeleton::geometry_report(&mesh, &a.skeleton))
}

#[test]
fn skeletons_lie_inside_and_are_smooth() {
    let (mut points, mut inside, mut joints, mut joints_in, mut n) = (0, 0, 0, 0, 0);
    let mut turning = 0.0;
    let mut failures = Vec::new();
    for path in closed_meshes() {
        let name = path.file_name().unwrap().to_string_lossy().to_string();
        let Some(r) = report(&path) else {
            failures.push(format!("{name}: no skeleton"));
            continue;
        };
        eprintln!(
            "{name:<28} inside {:>6.1}% ({}/{})  joints {}/{}  turning {:>5.1}°  spacing {:.4} max {:.3}",
            100.0 * r.inside_fraction(),
            r.polyline_points_inside,
            r.polyline_points,
            r.joints_inside,
            r.joints,
            r.mean_turning_degrees,
            r.mean_spacing,
            r.max_spacing
        );
        if r.inside_fraction() < 0.99 {
            failures.push(format!(
                "{name}: {:.2}% of polyline points inside",
                100.0 * r.inside_fraction()
            ));
        }
        if r.joints_inside != r.joints {
            failures.push(format!(
                "{name}: {} of {} joint centres inside",
                r.joints_inside, r.joints
            ));
        }
        if r.mean_turning_degrees > 8.0 {
            failures.push(format!(
                "{name}: mean turning {:.1}°",
                r.mean_turning_degrees
            ));
        }
        // About one point per 1% of the bounding-box diagonal.
        if !(0.006..=0.012).contains(&r.mean_spacing) {
            failures.push(format!(
                "{name}: mean spacing {:.4} of the diagonal",
                r.mean_spacing
            ));
        }
        points += r.polyline_points;
        inside += r.polyline_points_inside;
        joints += r.joints;
        joints_in += r.joints_inside;
        turning += r.mean_turning_degrees;
        n += 1;
    }
    eprintln!(
        "all {n}: inside {:.2}% of {points}, joints {joints_in}/{joints}, mean turning {:.1}°",
        100.0 * inside as f64 / points as f64,
        turning / n as f64
    );
    assert!(n >= 100, "only {n} meshes");
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn the_report_measures_what_it_says() {
    use adf::skeleton::{NodeKind, Skeleton, SkeletonBone, SkeletonNode};
    let sphere = adf::mesh::icosphere(3);
    let node = |id, position| SkeletonNode {
        id,
        kind: NodeKind::Joint,
        position,
        vertices: vec![],
    };
    // A straight bone inside, then one that leaves the sphere with a right-angle turn.
    let skeleton = |polyline: Vec<[f64; 3]>| Skeleton {
        nodes: vec![node(0, polyline[0]), node(1, *polyline.last().unwrap())],
        bones: vec![SkeletonBone {
            id: 0,
            from: 0,
            to: 1,
            polyline,
            vertices: vec![],
            t: 1.0,
        }],
        levels: vec![1.0],
        epsilons: vec![0.0],
    };
    let straight = skeleton((0..11).map(|i| [-0.5 + 0.1 * i as f64, 0.0, 0.0]).collect());
    let r = skeleton::geometry_report(&sphere, &straight);
    assert_eq!((r.polyline_points, r.polyline_points_inside), (11, 11));
    assert_eq!((r.joints, r.joints_inside), (2, 2));
    assert!(r.mean_turning_degrees < 1e-6);
    let bent = skeleton(vec![[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.5, 1.5, 0.0]]);
    let r = skeleton::geometry_report(&sphere, &bent);
    assert_eq!((r.polyline_points_inside, r.joints_inside), (2, 1));
    assert!((r.mean_turning_degrees - 90.0).abs() < 1e-9);
}
