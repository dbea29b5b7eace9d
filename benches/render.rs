//! `cargo bench --bench render`: one 1920×1080 picture of the 435k-vertex dragon (plain and
//! coloured by a coordinate with iso-curves), device start-up included, on whatever adapter
//! wgpu finds (lavapipe here).

use adf::render::{self, Colouring, RenderOptions};
use std::time::Instant;

mod common;

fn main() {
    println!("machine: {}", common::machine());
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/meshes/large/dragon_435k.obj");
    let m = adf::mesh::load(&path).expect("dragon");
    let o = RenderOptions {
        width: 1920,
        height: 1080,
        ..Default::default()
    };
    let z: Vec<f64> = m.positions.iter().map(|p| p[2]).collect();
    for (name, c) in [
        ("plain", Colouring::Plain),
        ("field+isolines", Colouring::Field(z)),
    ] {
        let t = Instant::now();
        match render::render(&m, &c, None, &o) {
            Ok(img) => println!(
                "dragon435k 1920x1080 {name:<15} {:.2} s ({} px)",
                t.elapsed().as_secs_f64(),
                img.rgba.len() / 4
            ),
            Err(e) => println!("dragon435k {name}: {e}"),
        }
    }
}
