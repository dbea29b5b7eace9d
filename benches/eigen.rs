//! `cargo bench --bench eigen [-- [--no-scipy] [--threads-1] [--repeat N] [--baseline ADF]
//! [--large] [FILTER…]]` (a FILTER is a part of a case's name, or `name:k`, e.g. `sphere163k:300`)
//!
//! Times `adf eigen` (the CPU backend) on a 163,842-vertex icosphere (k = 100, 300, 1000 —
//! the last sliced, and once more in one band as the comparison), the 435k-vertex dragon
//! (k = 100) and a 13,826-vertex PSB model (k = 128, the dataset-pipeline size), each in its
//! own process so peak memory is per case. `--repeat N` runs each of our cases N times and
//! reports the median (this VM's timings vary by ±25% over minutes); `--baseline ADF` runs
//! another `adf` binary (an older build) on the same cases, alternating with ours, and
//! prints the speed-up over it. And — when scipy is
//! installed (`ADF_PYTHON`, else `.venv/bin/python`, else `python3`) — the paper's method
//! (ARPACK shift-invert, scipy `eigsh`, `sigma=-1e-8`, one thread) on the same
//! discretisation, side by side, with ratios and the largest eigenvalue disagreement (not
//! at k = 1000: ARPACK takes hours there). Prints one table and the machine it ran on.
//! `--large` adds k = 100 on generated meshes of 655k, 2.62M and 10.5M vertices (spheres)
//! and the dragon subdivided once (1.74M), with the peak memory per vertex: benchmarks of
//! scale, not CI.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

mod common;
use common::machine;

struct Case {
    name: &'static str,
    mesh: PathBuf,
    k: usize,
    /// Extra `adf eigen` arguments (e.g. `--slicing off`).
    extra: &'static [&'static str],
    /// Run the scipy anchor too.
    anchor: bool,
}

fn run_adf(binary: &Path, case: &Case, threads: usize) -> Option<Value> {
    let mut cmd = Command::new(binary);
    cmd.args([
        "eigen",
        case.mesh.to_str().unwrap(),
        "-k",
        &case.k.to_string(),
        "--json",
        "--quiet",
    ])
    .args(["--threads", &threads.to_string()])
    .args(case.extra);
    json_output(cmd, case, "adf")
}

/// Runs a command that prints one JSON document; failures are reported and give `None`.
fn json_output(mut cmd: Command, case: &Case, what: &str) -> Option<Value> {
    let o = cmd.output().ok()?;
    if !o.status.success() {
        let stderr = String::from_utf8_lossy(&o.stderr);
        eprintln!(
            "{}: {what} failed: {}",
            case.name,
            stderr.lines().next().unwrap_or("")
        );
        return None;
    }
    serde_json::from_slice(&o.stdout).ok()
}

fn run_scipy(case: &Case) -> Option<Value> {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/scipy_anchor.py");
    let mut cmd = Command::new(python());
    cmd.arg(script)
        .arg(&case.mesh)
        .arg(case.k.to_string())
        .env("OMP_NUM_THREADS", "1")
        .env("OPENBLAS_NUM_THREADS", "1")
        .env("MKL_NUM_THREADS", "1");
    json_output(cmd, case, "scipy")
}

/// The Python with scipy: `ADF_PYTHON`, else the README's `.venv`, else `python3`.
fn python() -> PathBuf {
    if let Some(p) = std::env::var_os("ADF_PYTHON") {
        return p.into();
    }
    let venv = Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python");
    if venv.exists() {
        venv
    } else {
        "python3".into()
    }
}

fn scipy_available() -> bool {
    Command::new(python())
        .args(["-c", "import scipy, numpy"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false)
}

fn gib(v: &Value) -> f64 {
    v.as_f64().unwrap_or(0.0) / (1u64 << 30) as f64
}

fn total_seconds(run: &Value) -> f64 {
    run["seconds"]["total"].as_f64().unwrap_or(f64::NAN)
}

/// The median run by total time, and the lowest and highest total.
type Median = (Value, f64, f64);

/// `repeat` runs of ours (and of the baseline, alternating): each one's median run by total
/// time and the range of totals.
fn timed_runs(
    case: &Case,
    threads: usize,
    repeat: usize,
    baseline: Option<&Path>,
) -> (Option<Median>, Option<Median>) {
    let ours = Path::new(env!("CARGO_BIN_EXE_adf"));
    let (mut runs, mut base_runs) = (Vec::new(), Vec::new());
    for _ in 0..repeat {
        runs.extend(run_adf(ours, case, threads));
        if let Some(b) = baseline {
            base_runs.extend(run_adf(b, case, threads));
        }
    }
    (median_run(runs), median_run(base_runs))
}

fn median_run(mut runs: Vec<Value>) -> Option<Median> {
    runs.sort_by(|a, b| total_seconds(a).total_cmp(&total_seconds(b)));
    let (lo, hi) = (total_seconds(runs.first()?), total_seconds(runs.last()?));
    Some((runs.swap_remove(runs.len() / 2), lo, hi))
}

/// Whether the command line's filters ask for the case `name` at `k` (no filters: every
/// case). A filter is a name part, or `name:k` for one case; with `k` None, only the name
/// part is compared (a mesh any of the case's k would need).
fn selected(filters: &[&String], name: &str, k: Option<usize>) -> bool {
    filters.is_empty()
        || filters.iter().any(|f| match f.split_once(':') {
            Some((part, fk)) => name.contains(part) && k.is_none_or(|k| fk == k.to_string()),
            None => name.contains(f.as_str()),
        })
}

fn main() {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| a != "--bench")
        .collect();
    let no_scipy = args.iter().any(|a| a == "--no-scipy");
    let large = args.iter().any(|a| a == "--large");
    let single = args.iter().any(|a| a == "--threads-1");
    let value_of = |flag: &str| {
        args.iter()
            .position(|a| a == flag)
            .and_then(|i| args.get(i + 1))
            .cloned()
    };
    let repeat: usize = value_of("--repeat").map_or(1, |r| {
        r.parse()
            .ok()
            .filter(|&r| r > 0)
            .expect("--repeat takes a positive count")
    });
    let baseline = value_of("--baseline").map(PathBuf::from);
    if let Some(b) = &baseline {
        assert!(b.exists(), "--baseline {}: no such file", b.display());
    }
    let values: Vec<&String> = ["--repeat", "--baseline"]
        .iter()
        .filter_map(|f| {
            args.iter()
                .position(|a| a == f)
                .and_then(|i| args.get(i + 1))
        })
        .collect();
    let filters: Vec<&String> = args
        .iter()
        .filter(|a| !a.starts_with("--") && !values.contains(a))
        .collect();

    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target/bench-meshes");
    std::fs::create_dir_all(&dir).unwrap();
    let sphere = dir.join("icosphere7.obj");
    if !sphere.exists() {
        adf::output::write_obj(&sphere, &adf::mesh::icosphere(7)).unwrap();
    }
    let shared = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared");
    let dragon = shared.join("meshes/large/dragon_435k.obj");
    // The PSB model as OBJ, so scipy's reader gets the same mesh.
    let psb = dir.join("psb161.obj");
    let psb_off = shared.join("psb/off/161.off");
    if !psb.exists() && psb_off.exists() {
        let mesh = adf::mesh::load(&psb_off).unwrap();
        adf::output::write_obj(&psb, &mesh).unwrap();
    }
    let case = |name, mesh: &PathBuf, k, extra, anchor| Case {
        name,
        mesh: mesh.clone(),
        k,
        extra,
        anchor,
    };
    let mut cases = vec![
        case("sphere163k", &sphere, 100, &[], true),
        case("sphere163k", &sphere, 300, &[], true),
        case("sphere163k", &sphere, 1000, &[], false),
        case("sphere163k", &sphere, 1000, &["--slicing", "off"], false),
        case("dragon435k", &dragon, 100, &[], true),
        case("psb161", &psb, 128, &[], true),
    ];
    // `--large`: memory per vertex at scale (k = 100; generated once into
    // target/bench-meshes, the 10M sphere's OBJ is ~0.9 GB). Minutes to an hour each.
    if large {
        // A mesh no filter asks for is not generated (the 10M sphere takes minutes).
        let wanted = |case: &str| selected(&filters, case, None);
        let generated = |name: &str, case: &str, make: &dyn Fn() -> adf::mesh::TriMesh| {
            let path = dir.join(name);
            if wanted(case) && !path.exists() {
                adf::output::write_obj(&path, &make()).unwrap();
            }
            path
        };
        let s8 = generated("icosphere8.obj", "sphere655k", &|| adf::mesh::icosphere(8));
        let s9 = generated("icosphere9.obj", "sphere2.6M", &|| adf::mesh::icosphere(9));
        cases.push(case("sphere655k", &s8, 100, &[], false));
        cases.push(case("sphere2.6M", &s9, 100, &[], false));
        if dragon.exists() {
            let d4 = generated("dragon_1.74M.obj", "dragon1.74M", &|| {
                adf::mesh::subdivided(&adf::mesh::load(&dragon).unwrap(), 1)
            });
            cases.push(case("dragon1.74M", &d4, 100, &[], false));
        }
        let s10 = generated("icosphere10.obj", "sphere10M", &|| adf::mesh::icosphere(10));
        cases.push(case("sphere10M", &s10, 100, &[], false));
    }
    let scipy = !no_scipy && scipy_available();
    println!("machine: {}", machine());
    println!(
        "adf: CPU backend (shift-invert block Lanczos, faer Cholesky); threads: {}",
        if single { "1" } else { "all" }
    );
    if repeat > 1 {
        println!("adf times: median of {repeat} runs (of an even count, the slower middle one)");
    }
    if let Some(b) = &baseline {
        println!("baseline: {} (alternating with ours)", b.display());
    }
    println!(
        "anchor: {}",
        if scipy {
            "scipy eigsh shift-invert (sigma=-1e-8, SuperLU), 1 thread"
        } else {
            "not run (scipy not installed or --no-scipy)"
        }
    );
    println!();
    println!(
        "{:<12} {:>4} | {:>8} {:>8} {:>8} {:>9} | {:>8} {:>8} {:>9} | {:>7} {:>7} {:>9}",
        "mesh",
        "k",
        "adf s",
        "solve s",
        "GiB",
        "residual",
        "scipy s",
        "GiB",
        "residual",
        "speedup",
        "mem x",
        "max dλ/λ"
    );
    let mut totals: Vec<(&str, usize, f64)> = Vec::new();
    for case in &cases {
        if !selected(&filters, case.name, Some(case.k)) {
            continue;
        }
        if !case.mesh.exists() {
            println!(
                "{:<12} {:>4} | mesh {} not found",
                case.name,
                case.k,
                case.mesh.display()
            );
            continue;
        }
        let threads = if single { 1 } else { 0 };
        let (Some((ours, lo, hi)), base) = timed_runs(case, threads, repeat, baseline.as_deref())
        else {
            continue;
        };
        let total = total_seconds(&ours);
        let solve = ours["seconds"]["solve"].as_f64().unwrap();
        let mut line = format!(
            "{:<12} {:>4} | {:>8.2} {:>8.2} {:>8.2} {:>9.1e} |",
            case.name,
            case.k,
            total,
            solve,
            gib(&ours["peak_rss_bytes"]),
            ours["max_relative_residual"].as_f64().unwrap()
        );
        if case.anchor
            && let Some(anchor) = scipy.then(|| run_scipy(case)).flatten()
        {
            let st = anchor["seconds_total"].as_f64().unwrap();
            let ev_a: Vec<f64> = anchor["eigenvalues"]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect();
            let ev_o: Vec<f64> = ours["eigenvalues"]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect();
            let l1 = ev_o[1];
            let dl = ev_a
                .iter()
                .zip(&ev_o)
                .map(|(a, b)| (a - b).abs() / a.abs().max(l1))
                .fold(0.0, f64::max);
            line += &format!(
                " {:>8.2} {:>8.2} {:>9.1e} | {:>6.1}x {:>6.2}x {:>9.1e}",
                st,
                gib(&anchor["peak_rss_bytes"]),
                anchor["max_relative_residual"].as_f64().unwrap(),
                st / total,
                gib(&ours["peak_rss_bytes"]) / gib(&anchor["peak_rss_bytes"]),
                dl
            );
        } else {
            line += "        -        -         - |       -       -         -";
        }
        if !case.extra.is_empty() {
            line += &format!(" ({})", case.extra.join(" "));
        }
        let vertices = ours["vertices"].as_f64().unwrap_or(f64::NAN);
        line += &format!(
            " [{:.2} KB/vertex]",
            ours["peak_rss_bytes"].as_f64().unwrap_or(0.0) / vertices / 1e3
        );
        println!("{line}");
        if repeat > 1 {
            println!("{:<17} | adf s over {repeat} runs: {lo:.2}–{hi:.2}", "");
        }
        match (&baseline, &base) {
            (Some(_), Some((b, blo, bhi))) => {
                let (bt, bs) = (
                    total_seconds(b),
                    b["seconds"]["solve"].as_f64().unwrap_or(0.0),
                );
                println!(
                    "{:<17} | baseline: adf s {bt:.2} [{blo:.2}–{bhi:.2}], solve s {bs:.2}, {:.2} GiB; ours {:.2}x faster in all, {:.2}x in the solve",
                    "",
                    gib(&b["peak_rss_bytes"]),
                    bt / total,
                    bs / solve,
                );
            }
            (Some(_), None) => println!("{:<17} | baseline: failed (above)", ""),
            _ => {}
        }
        let s = &ours["solver"];
        if let Some(slices) = s["slices"].as_array() {
            let summary: Vec<String> = slices
                .iter()
                .map(|x| {
                    format!(
                        "{}:{:.1}s",
                        x["pairs"],
                        x["seconds"].as_f64().unwrap_or(0.0)
                    )
                })
                .collect();
            println!(
                "{:<17} | {} slices (pairs:seconds) {}",
                "",
                slices.len(),
                summary.join(" ")
            );
        }
        println!(
            "{:<17} | factor {:.2} s, apply {:.2} s, orthogonalise {:.2} s, Rayleigh-Ritz {:.2} s, residuals {:.2} s; {} operator applications, {} restarts, basis {}",
            "",
            s["factor_seconds"].as_f64().unwrap(),
            s["apply_seconds"].as_f64().unwrap(),
            s["orthogonalise_seconds"].as_f64().unwrap(),
            s["rayleigh_ritz_seconds"].as_f64().unwrap(),
            s["residual_seconds"].as_f64().unwrap(),
            s["operator_applications"],
            s["iterations"],
            s["basis_size"]
        );
        if case.extra.is_empty() {
            totals.push((case.name, case.k, total));
        }
    }
    let find = |name: &str, k| totals.iter().find(|t| t.0 == name && t.1 == k).map(|t| t.2);
    if let (Some(t100), Some(t1000)) = (find("sphere163k", 100), find("sphere163k", 1000)) {
        println!(
            "sphere163k: time(k = 1000) / time(k = 100) = {:.1}",
            t1000 / t100
        );
    }
    // #28: time growing no faster than N (4× the vertices: ≤ 4.4).
    if let (Some(small), Some(large)) = (find("sphere655k", 100), find("sphere2.6M", 100)) {
        println!(
            "k = 100: time(2.62M sphere) / time(655k sphere) = {:.2} (4x the vertices)",
            large / small
        );
    }
}
