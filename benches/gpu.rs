//! `cargo bench --bench gpu [-- [--with-1m] [--backends gpu,cpu-iterative,cpu] [FILTER…]]`
//!
//! GPU vs CPU in one run: `adf eigen --backend gpu` against the same algorithm on the CPU
//! (`cpu-iterative`, the kernels' CPU twins) and against the CPU direct solver (`cpu`,
//! shift-invert Lanczos on a sparse Cholesky factor), on a 163,842-vertex icosphere and the
//! 435k-vertex dragon at k = 100 and 300, and with `--with-1m` a 1,002,252-vertex generated
//! torus at k = 300. Each run is its own process (peak host memory per run); device memory
//! is what the GPU backend allocated. Prints one table with ratios and the machine and
//! adapter. On lavapipe (software Vulkan) the GPU column loses: it proves correctness only.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

mod common;
use common::machine;

fn adf() -> Command {
    Command::new(env!("CARGO_BIN_EXE_adf"))
}

fn generated(dir: &Path, name: &str, shape: &str, level: usize) -> PathBuf {
    let path = dir.join(format!("{name}.obj"));
    if !path.exists() {
        let ok = adf()
            .args(["generate", shape, "--level", &level.to_string(), "--out"])
            .arg(&path)
            .output()
            .map(|o| o.status.success())
            .unwrap_or(false);
        assert!(ok, "could not generate {name}");
    }
    path
}

fn run(mesh: &Path, k: usize, backend: &str) -> Result<Value, String> {
    let o = adf()
        .arg("eigen")
        .arg(mesh)
        .args([
            "-k",
            &k.to_string(),
            "--backend",
            backend,
            "--json",
            "--quiet",
        ])
        .output()
        .map_err(|e| e.to_string())?;
    if !o.status.success() {
        let err = String::from_utf8_lossy(&o.stderr);
        return Err(err
            .lines()
            .rfind(|l| l.contains("error"))
            .unwrap_or("failed")
            .to_string());
    }
    serde_json::from_slice(&o.stdout).map_err(|e| e.to_string())
}

fn main() {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| a != "--bench")
        .collect();
    let with_1m = args.iter().any(|a| a == "--with-1m");
    let backends: Vec<String> = args
        .iter()
        .position(|a| a == "--backends")
        .and_then(|i| args.get(i + 1))
        .map(|s| s.split(',').map(String::from).collect())
        .unwrap_or_else(|| vec!["gpu".into(), "cpu-iterative".into(), "cpu".into()]);
    let filters: Vec<&String> = args
        .iter()
        .enumerate()
        .filter(|(i, a)| !a.starts_with("--") && (*i == 0 || args[i - 1] != "--backends"))
        .map(|(_, a)| a)
        .collect();
    let dir = std::env::temp_dir().join("adf-bench-meshes");
    std::fs::create_dir_all(&dir).unwrap();
    let shared = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/meshes");
    let sphere = generated(&dir, "sphere163k", "icosphere", 7);
    let dragon = shared.join("large/dragon_435k.obj");
    let mut cases = vec![
        ("sphere163k", sphere.clone(), 100),
        ("sphere163k", sphere, 300),
        ("dragon435k", dragon.clone(), 100),
        ("dragon435k", dragon, 300),
    ];
    if with_1m {
        cases.push(("torus1M", generated(&dir, "torus1M", "torus", 578), 300));
    }
    println!("machine: {}", machine());
    println!(
        "backends: gpu = Chebyshev-filtered subspace iteration, WGSL kernels (f32); \
         cpu-iterative = same iteration, CPU twins; cpu = shift-invert block Lanczos (f64)"
    );
    let mut adapter_printed = false;
    println!(
        "\n{:<12} {:>4} {:<14} {:>8} {:>8} {:>6} {:>8} {:>9} {:>8} {:>9} {:>10}",
        "mesh",
        "k",
        "backend",
        "total s",
        "solve s",
        "iters",
        "applies",
        "residual",
        "host GiB",
        "dev MiB",
        "vs gpu"
    );
    for (name, mesh, k) in &cases {
        if !filters.is_empty() && !filters.iter().any(|f| name.contains(f.as_str())) {
            continue;
        }
        let mut gpu_time = None;
        for backend in &backends {
            // The CPU twin of the iteration on 1M vertices takes many minutes: skipped there.
            if *name == "torus1M" && backend == "cpu-iterative" {
                continue;
            }
            match run(mesh, *k, backend) {
                Ok(v) => {
                    let s = &v["solver"];
                    if let (false, Some(a)) =
                        (adapter_printed, s["iterative"]["adapter"].as_object())
                        && backend == "gpu"
                    {
                        println!(
                            "{:>50}",
                            format!(
                                "(gpu adapter: {} / {} / {})",
                                a["name"].as_str().unwrap_or("?"),
                                a["backend"].as_str().unwrap_or("?"),
                                a["driver"].as_str().unwrap_or("?")
                            )
                        );
                        adapter_printed = true;
                    }
                    let total = v["seconds"]["total"].as_f64().unwrap_or(0.0);
                    if backend == "gpu" {
                        gpu_time = Some(total);
                    }
                    let ratio = gpu_time
                        .map(|g| format!("{:.2}x", total / g))
                        .unwrap_or_else(|| "-".into());
                    println!(
                        "{:<12} {:>4} {:<14} {:>8.2} {:>8.2} {:>6} {:>8} {:>9.1e} {:>8.2} {:>9.0} {:>10}",
                        name,
                        k,
                        backend,
                        total,
                        v["seconds"]["solve"].as_f64().unwrap_or(0.0),
                        s["iterations"],
                        s["operator_applications"],
                        v["max_relative_residual"].as_f64().unwrap_or(f64::NAN),
                        v["peak_rss_bytes"].as_f64().unwrap_or(0.0) / (1u64 << 30) as f64,
                        s["iterative"]["device_bytes"].as_f64().unwrap_or(0.0)
                            / (1u64 << 20) as f64,
                        ratio
                    );
                    if let Some(it) = s["iterative"].as_object() {
                        println!(
                            "{:>18} upload {:.2} s, iterate {:.2} s (filter {:.2}, ortho {:.2}, RR {:.2}), refine {:.2} s, readback {:.2} s",
                            "",
                            it["upload_seconds"].as_f64().unwrap_or(0.0),
                            it["iterate_seconds"].as_f64().unwrap_or(0.0),
                            s["apply_seconds"].as_f64().unwrap_or(0.0),
                            s["orthogonalise_seconds"].as_f64().unwrap_or(0.0),
                            s["rayleigh_ritz_seconds"].as_f64().unwrap_or(0.0),
                            it["refine_seconds"].as_f64().unwrap_or(0.0),
                            it["readback_seconds"].as_f64().unwrap_or(0.0),
                        );
                    }
                }
                Err(e) => println!("{name:<12} {k:>4} {backend:<14} failed: {e}"),
            }
        }
    }
    println!(
        "\n'vs gpu' = this backend's total time / the gpu backend's (> 1: the GPU is faster). \
         Timings on a shared VM vary by ±20%."
    );
}
