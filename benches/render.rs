//! `cargo bench --bench render`: one 1920×1080 picture of the 435k-vertex dragon (plain, and
//! coloured by a coordinate with iso-curves and legend) on the CPU rasteriser and on
//! whatever GPU adapter wgpu finds (lavapipe here), side by side in one run; device start-up
//! is timed separately. Prints the CPU/GPU ratio and how far the two pictures differ.

use adf::render::{Colouring, RenderOptions, Renderer, RendererKind};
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
    let t = Instant::now();
    let gpu = Renderer::new(RendererKind::Gpu, None);
    let start_up = t.elapsed().as_secs_f64();
    match &gpu {
        Ok(g) => println!("GPU adapter: {} (opened in {start_up:.2} s)", g.name()),
        Err(e) => println!("no GPU adapter ({e}): CPU only"),
    }
    let cpu = Renderer::cpu();
    let z: Vec<f64> = m.positions.iter().map(|p| p[2]).collect();
    println!(
        "{:<28} {:>9} {:>9} {:>10} {:>14}",
        "dragon435k 1920x1080", "cpu s", "gpu s", "cpu/gpu", "mean |diff|"
    );
    for (name, c) in [
        ("plain", Colouring::Plain),
        ("field+isolines+legend", Colouring::Field(z)),
    ] {
        // Best of three (the first run also warms caches and the allocator).
        let time = |r: &Renderer| {
            let mut best = f64::INFINITY;
            let mut img = None;
            for _ in 0..3 {
                let t = Instant::now();
                img = Some(r.render(&m, &c, None, &o).expect("render"));
                best = best.min(t.elapsed().as_secs_f64());
            }
            (best, img.unwrap())
        };
        let (tc, ic) = time(&cpu);
        match &gpu {
            Ok(g) => {
                let (tg, ig) = time(g);
                let diff = ic.mean_difference(&ig);
                println!(
                    "{name:<28} {tc:>9.3} {tg:>9.3} {:>10.2} {:>10.3}/255",
                    tc / tg,
                    diff
                );
            }
            Err(_) => println!("{name:<28} {tc:>9.3} {:>9} {:>10} {:>14}", "-", "-", "-"),
        }
    }
}
