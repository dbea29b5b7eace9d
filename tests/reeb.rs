//! The Reeb graph: Morse invariants and loops = genus on generated and real surfaces, ties,
//! labels, and a clear error on open surfaces.

mod common;

use adf::mesh::{self, TriMesh};
use adf::reeb::{CriticalKind, ReebGraph, reeb_graph};

fn coordinate(mesh: &TriMesh, axis: usize) -> Vec<f64> {
    mesh.positions.iter().map(|p| p[axis]).collect()
}

/// A smooth but wiggly function with many critical points.
fn wiggly(mesh: &TriMesh) -> Vec<f64> {
    mesh.positions
        .iter()
        .map(|p| (5.0 * p[0]).sin() * (4.0 * p[1]).cos() + 0.7 * (6.0 * p[2] + 1.0).sin())
        .collect()
}

/// Checks every invariant of a Reeb graph against the surface's topology.
fn check(mesh: &TriMesh, values: &[f64], what: &str) -> ReebGraph {
    let report = mesh.report();
    let g = reeb_graph(mesh, values).unwrap_or_else(|e| panic!("{what}: {e}"));
    assert_eq!(
        g.morse_sum(),
        report.euler,
        "{what}: #max − Σ saddles + #min ≠ χ"
    );
    assert_eq!(
        g.loops() as i64,
        report.genus.expect("closed"),
        "{what}: Reeb graph loops ≠ genus"
    );
    assert!(g.count(CriticalKind::Minimum) >= 1 && g.count(CriticalKind::Maximum) >= 1);
    // Every vertex and face is labelled with an existing arc; arcs run upwards and their
    // vertices are sorted and lie between their end values.
    assert!(
        g.vertex_arc.iter().all(|&a| (a as usize) < g.arcs.len()),
        "{what}"
    );
    assert!(
        g.face_arc.iter().all(|&a| (a as usize) < g.arcs.len()),
        "{what}"
    );
    for a in &g.arcs {
        let (lo, hi) = (&g.nodes[a.from], &g.nodes[a.to]);
        assert!(
            g.rank[lo.vertex as usize] < g.rank[hi.vertex as usize],
            "{what}"
        );
        let mut last = g.rank[lo.vertex as usize];
        for &v in &a.vertices {
            assert!(g.rank[v as usize] > last && g.rank[v as usize] < g.rank[hi.vertex as usize]);
            last = g.rank[v as usize];
        }
    }
    g
}

#[test]
fn sphere_height_has_one_minimum_one_maximum() {
    let s = mesh::icosphere(4);
    let g = check(&s, &coordinate(&s, 2), "sphere z");
    assert_eq!(g.nodes.len(), 2);
    assert_eq!(g.arcs.len(), 1);
    check(&s, &wiggly(&s), "sphere wiggly");
}

#[test]
fn torus_height_has_the_classic_graph() {
    // Height across the ring: min, two saddles, max, and one loop.
    let t = mesh::torus(1.0, 0.35, 60, 20);
    let g = check(&t, &coordinate(&t, 0), "torus x");
    assert_eq!(g.count(CriticalKind::Saddle), 2);
    assert_eq!(g.arcs.len(), 4);
    assert_eq!(g.loops(), 1);
    check(&t, &wiggly(&t), "torus wiggly");
}

#[test]
fn ties_are_broken_symbolically() {
    // A constant function and a function quantised to three levels are still Morse under the
    // (value, id) order.
    let t = mesh::torus(1.0, 0.35, 40, 16);
    check(&t, &vec![1.0; t.num_vertices()], "torus constant");
    let q: Vec<f64> = wiggly(&t).iter().map(|v| v.round()).collect();
    check(&t, &q, "torus quantised");
}

#[test]
fn real_meshes_including_the_genus_55_dragon() {
    for rel in [
        "shapes/armadillo.obj",
        "shapes/hand.obj",
        "shapes/bunny_closed.obj",
        "large/dragon_435k.obj",
    ] {
        let m = mesh::load(common::shared_mesh(rel)).unwrap();
        for axis in 0..3 {
            check(&m, &coordinate(&m, axis), &format!("{rel} axis {axis}"));
        }
        check(&m, &wiggly(&m), &format!("{rel} wiggly"));
    }
}

#[test]
fn psb_models_of_any_genus() {
    // Every closed manifold model of the Princeton benchmark: loops equal the genus that
    // Euler's formula gives, for a height function.
    let dir = common::shared().join("psb/off");
    let mut checked = 0;
    let mut with_handles = 0;
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        let m = mesh::load(&path).unwrap();
        let r = m.report();
        if !r.is_closed_manifold() || r.components != 1 {
            continue;
        }
        if r.genus.unwrap() > 0 {
            with_handles += 1;
        }
        check(&m, &coordinate(&m, 1), &path.display().to_string());
        checked += 1;
    }
    assert!(checked >= 20, "only {checked} closed PSB models");
    eprintln!("{checked} closed PSB models, {with_handles} of genus > 0");
}

#[test]
fn open_surfaces_are_refused_clearly() {
    let square = mesh::grid_square(8);
    let err = reeb_graph(&square, &coordinate(&square, 0)).unwrap_err();
    assert!(err.to_string().contains("closed manifold"), "{err}");
}
