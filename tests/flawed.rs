//! Real broken meshes: what `info`, `field` and `skeleton` do with each file in
//! `../shared/meshes/flawed`, asserted here; the same rows are the README's table (this test
//! fails, printing the rows, when the README disagrees).

mod common;

use serde_json::Value;
use std::process::{Command, Output};

fn adf(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_adf"))
        .args(args)
        .output()
        .unwrap()
}

fn json(o: &Output) -> Value {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

fn error_line(o: &Output) -> String {
    let e = String::from_utf8_lossy(&o.stderr);
    e.lines()
        .rfind(|l| l.starts_with("adf: error:"))
        .unwrap_or("")
        .to_string()
}

/// A short description of a run: "ok (changes…)" or "exit N: reason".
fn outcome(o: &Output, expect_ok: bool, what: &str) -> String {
    if o.status.success() {
        assert!(expect_ok, "{what} should fail");
        let v: Value = serde_json::from_slice(&o.stdout).unwrap();
        let changes: Vec<String> = v["input"]["changes"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| {
                let c = c.as_str().unwrap();
                if c.starts_with("--repair") {
                    "non-manifold spots split".into()
                } else if c.starts_with("kept all") {
                    let n = c.split_whitespace().nth(2).unwrap();
                    format!("each of {n} components with its own λ₁")
                } else if c.starts_with("kept the largest") || c.starts_with("dropped") {
                    c.split(" (").next().unwrap().to_string()
                } else if c.starts_with("open surface") {
                    "Neumann boundary".into()
                } else {
                    c.to_string()
                }
            })
            .collect();
        let left_out = v["left_out"].as_array().map_or(0, |l| l.len());
        let mut changes = changes;
        if left_out > 0 {
            changes.push(format!("{left_out} components too small, left out"));
        }
        if changes.is_empty() {
            "ok".into()
        } else {
            format!("ok: {}", changes.join("; "))
        }
    } else {
        assert!(!expect_ok, "{what} failed: {}", error_line(o));
        let code = o.status.code().unwrap();
        let e = error_line(o);
        let reason = if e.contains("closed manifold") {
            "needs a closed surface"
        } else if e.contains("not a manifold") && e.contains("--repair") {
            "non-manifold, names offenders, suggests --repair"
        } else {
            panic!("{what}: unexpected error {e}")
        };
        format!("exit {code}: {reason}")
    }
}

#[test]
fn flawed_meshes_table() {
    let dir = common::shared_mesh("flawed");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    assert_eq!(files.len(), 5);
    // Expected behaviour: (field works without --repair, skeleton works with --repair).
    let expect = |name: &str| match name {
        "alligator.obj" => (true, false),
        "beast.obj" => (false, true),
        "bunny_stanford_orig.obj" => (true, false),
        "cow.obj" => (false, true),
        "ogre.obj" => (true, false),
        other => panic!("unexpected file {other}"),
    };
    let mut rows = vec![
        "| file | `adf info` | `adf field` | `adf field --repair` | `adf field --repair --components each` | `adf skeleton --repair` |"
            .to_string(),
        "| --- | --- | --- | --- | --- | --- |".to_string(),
    ];
    for f in &files {
        let name = f.file_name().unwrap().to_string_lossy().to_string();
        let path = f.to_str().unwrap();
        let (field_ok, skel_ok) = expect(&name);
        let info = json(&adf(&["info", path, "--json"]));
        let mut flaws = Vec::new();
        for (key, label) in [
            ("boundary_edges", "boundary edges"),
            ("nonmanifold_edges", "non-manifold edges"),
            ("nonmanifold_vertices", "non-manifold vertices"),
            ("unreferenced_vertices", "unreferenced vertices"),
        ] {
            let n = info[key].as_u64().unwrap();
            if n > 0 {
                flaws.push(format!("{n} {label}"));
            }
        }
        let comps = info["components"].as_u64().unwrap();
        if comps > 1 {
            flaws.push(format!("{comps} components"));
        }
        let field = adf(&["field", path, "-t", "1", "--json", "--quiet"]);
        let repaired = adf(&["field", path, "-t", "1", "--repair", "--json", "--quiet"]);
        let each = adf(&[
            "field",
            path,
            "-t",
            "1",
            "--repair",
            "--components",
            "each",
            "--json",
            "--quiet",
        ]);
        let skel = adf(&[
            "skeleton", path, "--repair", "--levels", "1", "--json", "--quiet",
        ]);
        // No NaN or ∞ in any field that was produced.
        for o in [&field, &repaired, &each] {
            if o.status.success() {
                let v: Value = serde_json::from_slice(&o.stdout).unwrap();
                let f0 = &v["fields"][0];
                assert!(
                    f0["min"].as_f64().unwrap().is_finite()
                        && f0["max"].as_f64().unwrap().is_finite()
                );
                assert!(
                    v["max_relative_residual"].as_f64().unwrap() <= 1e-6,
                    "{name}"
                );
            }
        }
        rows.push(format!(
            "| {name} | {} | {} | {} | {} | {} |",
            flaws.join(", "),
            outcome(&field, field_ok, &format!("{name} field")),
            outcome(&repaired, true, &format!("{name} field --repair")),
            outcome(&each, true, &format!("{name} field --components each")),
            outcome(&skel, skel_ok, &format!("{name} skeleton")),
        ));
    }
    let table = rows.join("\n");
    let readme =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/README.md")).unwrap();
    assert!(
        readme.contains(&table),
        "README's flawed-mesh table is out of date; it should read:\n\n{table}\n"
    );
}
