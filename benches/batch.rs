//! `cargo bench --bench batch`: `adf batch` (field + skeleton + segment) over the 76 models of
//! `../shared/psb`, with `--jobs 1` and `--jobs 2`: total time, per-mesh median, speed-up.

use serde_json::Value;
use std::path::Path;
use std::process::Command;
use std::time::Instant;

mod common;

fn main() {
    println!("machine: {}", common::machine());
    let psb = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/psb/off");
    let mut meshes: Vec<_> = std::fs::read_dir(&psb)
        .expect("../shared/psb/off")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .collect();
    meshes.sort();
    let tmp = std::env::temp_dir().join(format!("adf-bench-batch-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    let list = tmp.join("list.txt");
    std::fs::write(
        &list,
        meshes
            .iter()
            .map(|m| m.display().to_string())
            .collect::<Vec<_>>()
            .join("\n"),
    )
    .unwrap();
    let mut totals = Vec::new();
    for jobs in [1, 2] {
        let out = tmp.join(format!("out{jobs}"));
        let t = Instant::now();
        let o = Command::new(env!("CARGO_BIN_EXE_adf"))
            .args(["batch", "--list"])
            .arg(&list)
            .arg("--out")
            .arg(&out)
            .args([
                "--steps",
                "field,skeleton,segment",
                "--jobs",
                &jobs.to_string(),
                "--quiet",
                "--json",
            ])
            .output()
            .unwrap();
        let total = t.elapsed().as_secs_f64();
        let v: Value = serde_json::from_slice(&o.stdout).unwrap_or(Value::Null);
        let mut per: Vec<f64> = std::fs::read_to_string(out.join("log.jsonl"))
            .unwrap_or_default()
            .lines()
            .filter_map(|l| serde_json::from_str::<Value>(l).ok())
            .filter_map(|l| l["figures"]["seconds"]["total"].as_f64())
            .collect();
        per.sort_by(f64::total_cmp);
        println!(
            "--jobs {jobs}: {} meshes ok, {} failed, total {total:.1} s, per-mesh median {:.2} s, max {:.2} s",
            v["ok"],
            v["failed"],
            per.get(per.len() / 2).copied().unwrap_or(0.0),
            per.last().copied().unwrap_or(0.0)
        );
        totals.push(total);
    }
    println!(
        "speed-up of --jobs 2 over --jobs 1: {:.2}x",
        totals[0] / totals[1]
    );
    let _ = std::fs::remove_dir_all(&tmp);
}
