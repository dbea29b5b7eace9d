//! `cargo bench --bench pipeline`: the whole pipeline (read, prepare, operator, eigenpairs
//! for t = 1, 1/2, 1/4, Reeb graphs, skeleton, segmentation, outputs) on a generated
//! 1,002,252-vertex torus and on the 435k-vertex dragon scan: peak memory (the process's
//! VmHWM) and the time of each stage, per vertex, so the bound can be scaled to other sizes,
//! and the ratio to the floor any implementation needs (mesh arrays plus the eigenvectors).

use serde_json::Value;
use std::process::Command;
use std::time::Instant;

mod common;

fn run(label: &str, mesh: &std::path::Path, out: &std::path::Path) {
    let t = Instant::now();
    let o = Command::new(env!("CARGO_BIN_EXE_adf"))
        .arg("segment")
        .arg(mesh)
        .args(["--json", "--quiet", "--out"])
        .arg(out.join("labels.seg"))
        .arg("--ply")
        .arg(out.join("segments.ply"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let wall = t.elapsed().as_secs_f64();
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    let n = v["vertices"].as_f64().unwrap();
    let rss = v["peak_rss_bytes"].as_f64().unwrap();
    // The floor any pipeline needs: the mesh arrays and one f64 per vertex per eigenpair.
    let floor = n * 24.0
        + v["faces"].as_f64().unwrap() * 12.0
        + n * 8.0 * v["eigenpairs"].as_f64().unwrap();
    let s = &v["seconds"];
    println!(
        "{label}: {} vertices, {} eigenpairs, {} bones, {} segments, {} loops\n  \
         peak memory {:.2} GB = {:.0} bytes/vertex = {:.1}x the floor (mesh arrays + eigenvectors); wall {wall:.1} s (operator {:.1} s, eigen {:.1} s, \
         skeleton+segmentation {:.1} s; the rest reading and writing)",
        v["vertices"],
        v["eigenpairs"],
        v["bones"],
        v["segments"],
        v["loops"],
        rss / 1e9,
        rss / n,
        rss / floor,
        s["operator"].as_f64().unwrap(),
        s["eigen"].as_f64().unwrap(),
        s["skeleton"].as_f64().unwrap(),
    );
}

fn main() {
    println!("machine: {}", common::machine());
    let dir = std::env::temp_dir().join("adf-bench-meshes");
    std::fs::create_dir_all(&dir).unwrap();
    let torus = dir.join("torus1M.obj");
    if !torus.exists() {
        let ok = Command::new(env!("CARGO_BIN_EXE_adf"))
            .args(["generate", "torus", "--level", "578", "--out"])
            .arg(&torus)
            .status()
            .unwrap()
            .success();
        assert!(ok);
    }
    let out = tempfile::tempdir().unwrap();
    run("torus (generated)", &torus, out.path());
    let dragon = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/meshes/large/dragon_435k.obj");
    if dragon.exists() {
        run("dragon_435k (scan, genus 55)", &dragon, out.path());
    } else {
        println!("dragon: {} not found, skipped", dragon.display());
    }
}
