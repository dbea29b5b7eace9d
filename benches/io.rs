//! `cargo bench --bench io`: streaming a 10-million-triangle OBJ (a generated 5M-vertex torus,
//! ~0.6 GB): `adf info` time and peak memory against the file size, and the time merely to
//! read the bytes (the floor), so parsing's share is visible.

use serde_json::Value;
use std::io::Read;
use std::process::Command;
use std::time::Instant;

mod common;

fn main() {
    println!("machine: {}", common::machine());
    let dir = std::env::temp_dir().join("adf-bench-meshes");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("torus10Mtri.obj");
    if !path.exists() {
        let t = Instant::now();
        let ok = Command::new(env!("CARGO_BIN_EXE_adf"))
            .args(["generate", "torus", "--level", "1291", "--out"])
            .arg(&path)
            .status()
            .unwrap()
            .success();
        assert!(ok);
        println!("generated in {:.1} s", t.elapsed().as_secs_f64());
    }
    let bytes = std::fs::metadata(&path).unwrap().len() as f64;
    // Floor: read the bytes once (warm page cache after the first pass).
    let mut floor = f64::INFINITY;
    for _ in 0..2 {
        let t = Instant::now();
        let mut f = std::fs::File::open(&path).unwrap();
        let mut buf = vec![0u8; 1 << 20];
        let mut newlines = 0usize;
        loop {
            let n = f.read(&mut buf).unwrap();
            if n == 0 {
                break;
            }
            newlines += buf[..n].iter().filter(|&&b| b == b'\n').count();
        }
        floor = floor.min(t.elapsed().as_secs_f64());
        assert!(newlines > 0);
    }
    let t = Instant::now();
    let m = adf::mesh::load(&path).unwrap();
    let parse = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let r = m.report();
    let topology = t.elapsed().as_secs_f64();
    assert_eq!(r.faces, m.num_faces());
    println!(
        "in-process: parse {parse:.2} s ({:.0} MB/s), topology report {topology:.2} s",
        bytes / 1e6 / parse
    );
    drop(m);
    let t = Instant::now();
    let o = Command::new(env!("CARGO_BIN_EXE_adf"))
        .arg("info")
        .arg(&path)
        .arg("--json")
        .output()
        .unwrap();
    let secs = t.elapsed().as_secs_f64();
    let v: Value = serde_json::from_slice(&o.stdout).expect("info JSON");
    let rss = v["peak_rss_bytes"].as_f64().unwrap_or(0.0);
    println!(
        "file {:.0} MB, {} vertices, {} faces\nadf info: {secs:.2} s ({:.0} MB/s), peak memory {:.0} MB = {:.2}x the file \
         (mesh arrays alone: {:.0} MB)\nreading the bytes and counting lines: {floor:.2} s -> parsing + topology take {:.0}% of the time",
        bytes / 1e6,
        v["vertices"],
        v["faces"],
        bytes / 1e6 / secs,
        rss / 1e6,
        rss / bytes,
        (v["vertices"].as_f64().unwrap() * 24.0 + v["faces"].as_f64().unwrap() * 12.0) / 1e6,
        100.0 * (1.0 - floor / secs)
    );
}
