//! `adf batch`: good meshes complete, broken ones are logged and do not stop the others, a
//! rerun does no work, a killed run resumes, and shards cover the list exactly once.

mod common;

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

fn adf() -> Command {
    Command::new(env!("CARGO_BIN_EXE_adf"))
}

/// Ten small closed meshes, a file that is not a mesh and an open mesh (no skeleton).
fn dataset(dir: &Path) -> PathBuf {
    let mut names = Vec::new();
    for (k, m) in [
        adf::mesh::icosphere(2),
        adf::mesh::icosphere(3),
        adf::mesh::torus(1.0, 0.4, 24, 10),
        adf::mesh::torus(1.0, 0.3, 30, 12),
    ]
    .into_iter()
    .cycle()
    .take(10)
    .enumerate()
    {
        let mut m = m;
        for p in &mut m.positions {
            p[0] *= 1.0 + 0.1 * k as f64; // ten different shapes
        }
        let name = format!("mesh{k:02}.obj");
        adf::output::write_obj(&dir.join(&name), &m).unwrap();
        names.push(name);
    }
    std::fs::write(
        dir.join("broken.obj"),
        "v 0 0 0\nf 1 2 3\nthis is not a mesh\n",
    )
    .unwrap();
    names.insert(4, "broken.obj".into());
    adf::output::write_obj(&dir.join("open.obj"), &adf::mesh::grid_square(6)).unwrap();
    names.push("open.obj".into());
    let list = dir.join("list.txt");
    std::fs::write(&list, format!("# twelve meshes\n{}\n", names.join("\n"))).unwrap();
    list
}

/// `adf batch --list LIST --out OUT`, to be given its steps and options.
fn batch_command(list: &Path, out: &Path) -> Command {
    let mut c = adf();
    c.args(["batch", "--list"]).arg(list).arg("--out").arg(out);
    c
}

fn batch(list: &Path, out: &Path, extra: &[&str]) -> (Option<i32>, Value) {
    let o = batch_command(list, out)
        .args([
            "--steps",
            "field,segment",
            "--levels",
            "2",
            "--json",
            "--quiet",
        ])
        .args(extra)
        .output()
        .unwrap();
    let v = serde_json::from_slice(&o.stdout)
        .unwrap_or_else(|_| panic!("batch JSON; stderr: {}", String::from_utf8_lossy(&o.stderr)));
    (o.status.code(), v)
}

fn log(out: &Path) -> Vec<Value> {
    std::fs::read_to_string(out.join("log.jsonl"))
        .unwrap_or_default()
        .lines()
        .map(|l| serde_json::from_str(l).expect("one JSON object per line"))
        .collect()
}

#[test]
fn batch_runs_resumes_and_shards() {
    let dir = tempfile::tempdir().unwrap();
    let list = dataset(dir.path());
    let out = dir.path().join("out");

    let (code, v) = batch(&list, &out, &["--jobs", "2"]);
    assert_eq!(
        code,
        Some(1),
        "failures give a non-zero exit after all meshes ran"
    );
    assert_eq!(
        (
            v["assigned"].as_u64(),
            v["ok"].as_u64(),
            v["failed"].as_u64()
        ),
        (Some(12), Some(10), Some(2))
    );
    for k in 0..10 {
        let d = out.join(format!("mesh{k:02}"));
        for f in ["done.json", "adf.npy", "segments.seg"] {
            assert!(d.join(f).exists(), "{} missing", d.join(f).display());
        }
    }
    let lines = log(&out);
    assert_eq!(lines.len(), 12);
    let errors: Vec<&Value> = lines.iter().filter(|l| l["status"] == "error").collect();
    assert_eq!(errors.len(), 2);
    assert!(
        errors
            .iter()
            .any(|e| e["error"].as_str().unwrap().contains("broken.obj"))
    );
    assert!(
        errors
            .iter()
            .any(|e| e["error"].as_str().unwrap().contains("closed manifold"))
    );

    // A rerun does no work for the complete meshes.
    let (_, v) = batch(&list, &out, &[]);
    assert_eq!(
        (
            v["ok"].as_u64(),
            v["skipped"].as_u64(),
            v["failed"].as_u64()
        ),
        (Some(0), Some(10), Some(2))
    );

    // A half-written mesh (no done.json) is redone, and only it.
    std::fs::remove_file(out.join("mesh03/done.json")).unwrap();
    let (_, v) = batch(&list, &out, &[]);
    assert_eq!(
        (v["ok"].as_u64(), v["skipped"].as_u64()),
        (Some(1), Some(9))
    );

    // The input options reach every mesh: two disjoint spheres are analysed by their larger
    // one by default and refused with --components error.
    let mut two = adf::mesh::icosphere(3);
    let small = adf::mesh::icosphere(2);
    let offset = two.num_vertices() as u32;
    two.positions.extend(
        small
            .positions
            .iter()
            .map(|p| [p[0] * 0.5 + 3.0, p[1] * 0.5, p[2] * 0.5]),
    );
    two.faces
        .extend(small.faces.iter().map(|f| f.map(|v| v + offset)));
    adf::output::write_obj(&dir.path().join("two.obj"), &two).unwrap();
    let two_list = dir.path().join("two.txt");
    std::fs::write(&two_list, "two.obj\n").unwrap();
    let (code, v) = batch(&two_list, &dir.path().join("largest"), &[]);
    assert_eq!((code, v["ok"].as_u64()), (Some(0), Some(1)));
    let (code, v) = batch(
        &two_list,
        &dir.path().join("strict"),
        &["--components", "error"],
    );
    assert_eq!((code, v["failed"].as_u64()), (Some(1), Some(1)));
    // --components each analyses both spheres, each with its own λ₁ (4× for half the size).
    let each = dir.path().join("each");
    let (code, v) = batch(&two_list, &each, &["--components", "each"]);
    assert_eq!((code, v["ok"].as_u64()), (Some(0), Some(1)));
    let line = &log(&each)[0]["figures"];
    assert_eq!(line["components"].as_u64(), Some(2), "{line}");
    let l1: Vec<f64> = line["lambda1"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    assert!(l1[1] / l1[0] > 3.5 && l1[1] / l1[0] < 4.5, "{l1:?}");

    // Shards 1/2 and 2/2 cover the list exactly once.
    let (a, b) = (dir.path().join("s1"), dir.path().join("s2"));
    batch(&list, &a, &["--shard", "1/2"]);
    batch(&list, &b, &["--shard", "2/2"]);
    let mut seen: Vec<u64> = log(&a)
        .iter()
        .chain(log(&b).iter())
        .map(|l| l["index"].as_u64().unwrap())
        .collect();
    seen.sort();
    assert_eq!(seen, (0..12).collect::<Vec<u64>>());
}

#[test]
fn a_killed_batch_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let list = dataset(dir.path());
    let out = dir.path().join("out");
    let mut child = batch_command(&list, &out)
        .args(["--steps", "field,segment", "--levels", "2", "--quiet"])
        .spawn()
        .unwrap();
    // Kill it once some meshes are done.
    let t0 = std::time::Instant::now();
    while log(&out).len() < 3 && t0.elapsed().as_secs() < 120 {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let complete_before = (0..10)
        .filter(|k| out.join(format!("mesh{k:02}/done.json")).exists())
        .count();
    assert!(complete_before >= 2);
    assert!(complete_before < 10, "the kill came before the end");
    // No truncated output anywhere: every adf.npy present parses.
    for k in 0..10 {
        let f = out.join(format!("mesh{k:02}/adf.npy"));
        if f.exists() {
            adf::output::read_npy(&f).expect("an interrupted run leaves no truncated file");
        }
    }
    let (_, v) = batch(&list, &out, &[]);
    assert_eq!(v["skipped"].as_u64(), Some(complete_before as u64));
    assert_eq!(v["ok"].as_u64(), Some(10 - complete_before as u64));
    assert!((0..10).all(|k| out.join(format!("mesh{k:02}/done.json")).exists()));
}

#[test]
fn batch_pictures_without_a_gpu_driver() {
    let dir = tempfile::tempdir().unwrap();
    let mut names = Vec::new();
    for (k, m) in [
        adf::mesh::icosphere(2),
        adf::mesh::torus(1.0, 0.4, 24, 10),
        adf::mesh::icosphere(3),
    ]
    .into_iter()
    .enumerate()
    {
        let name = format!("m{k}.obj");
        adf::output::write_obj(&dir.path().join(&name), &m).unwrap();
        names.push(name);
    }
    let list = dir.path().join("list.txt");
    std::fs::write(&list, names.join("\n")).unwrap();
    let out = dir.path().join("out");
    let o = batch_command(&list, &out)
        .args([
            "--steps",
            "field,segment,render",
            "--levels",
            "2",
            "--quiet",
        ])
        .env("VK_ICD_FILENAMES", "/nonexistent")
        .env("VK_DRIVER_FILES", "/nonexistent")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut pictures = Vec::new();
    for k in 0..3 {
        for p in ["adf.png", "segments.png"] {
            let bytes = std::fs::read(out.join(format!("m{k}/{p}"))).unwrap();
            assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "m{k}/{p}");
            pictures.push(bytes);
        }
    }
    // Each mesh got its own pictures (the renderer carried no state from one to the next).
    pictures.sort();
    pictures.dedup();
    assert_eq!(pictures.len(), 6);
}

/// Two jobs under a memory limit that holds one solve but not two at once: without a
/// ledger both planned for the whole room and one was refused (or the peak passed the
/// limit); with it the second waits for the first, both finish with the eigenpairs of a
/// one-job run, and the process stays under the limit.
#[test]
fn jobs_under_a_memory_limit_wait_for_each_other_instead_of_failing() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = adf::mesh::icosphere(6);
    let list = dir.path().join("list.txt");
    for name in ["a.obj", "b.obj"] {
        adf::output::write_obj(&dir.path().join(name), &mesh).unwrap();
    }
    std::fs::write(&list, "a.obj\nb.obj\n").unwrap();
    let run = |out: &str, extra: &[&str]| {
        let out = dir.path().join(out);
        let o = batch_command(&list, &out)
            .args(["--steps", "field", "--quiet"])
            .args(extra)
            .output()
            .unwrap();
        let lines = log(&out);
        let err = String::from_utf8_lossy(&o.stderr).to_string();
        assert!(o.status.success(), "{extra:?}: {err} {lines:?}");
        assert_eq!(lines.len(), 2, "{lines:?}");
        lines
    };
    let alone = run("alone", &["--jobs", "1"]);
    let peak = |l: &Value| l["figures"]["peak_rss_bytes"].as_f64().unwrap();
    // One solve's peak with a margin: two at once (about 1.7× here) do not fit.
    let limit = 1.3 * peak(&alone[1]);
    let together = run(
        "together",
        &[
            "--jobs",
            "2",
            "--memory-limit",
            &format!("{}", limit as u64),
        ],
    );
    for l in &together {
        assert!(peak(l) <= limit, "peak {} over the limit {limit}", peak(l));
        let lambda1 = l["figures"]["lambda1"][0].as_f64().unwrap();
        let expected = alone[0]["figures"]["lambda1"][0].as_f64().unwrap();
        assert!(
            (lambda1 - expected).abs() < 1e-9 * expected,
            "{lambda1} {expected}"
        );
    }
}
