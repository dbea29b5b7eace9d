//! `cargo bench --bench reeb`: Reeb graph sweep time on the 435k-vertex, genus-55 dragon
//! (target ≤ 2 s) for a height function and a wiggly function with many critical points.

use adf::mesh;
use std::time::Instant;

mod common;

fn main() {
    println!("machine: {}", common::machine());
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/meshes/large/dragon_435k.obj");
    let m = mesh::load(&path).expect("dragon");
    let fields: Vec<(&str, Vec<f64>)> = vec![
        ("height z", m.positions.iter().map(|p| p[2]).collect()),
        (
            "wiggly",
            m.positions
                .iter()
                .map(|p| (50.0 * p[0]).sin() * (40.0 * p[1]).cos() + (60.0 * p[2]).sin())
                .collect(),
        ),
    ];
    for (name, f) in &fields {
        let mut best = f64::INFINITY;
        let mut graph = None;
        for _ in 0..3 {
            let t = Instant::now();
            graph = Some(adf::reeb::reeb_graph(&m, f).unwrap());
            best = best.min(t.elapsed().as_secs_f64());
        }
        let g = graph.unwrap();
        println!(
            "dragon435k {name:<9} {:>7.3} s (best of 3)  nodes {:>6}  arcs {:>6}  loops {}",
            best,
            g.nodes.len(),
            g.arcs.len(),
            g.loops()
        );
    }
}
