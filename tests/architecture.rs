//! The source tree's layering, checked from the files themselves: which modules each layer of
//! the eigen stage may name, that the segmentation never reaches up into output or pictures,
//! and that no file grows past ~1,000 lines unless it is one concept that reads better whole.

use std::path::{Path, PathBuf};

fn src() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("src")
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// The file's code with comments and string literals blanked, so a word in a doc comment or
/// message is not taken for an import.
fn code_of(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap();
    let mut out = String::with_capacity(text.len());
    for line in text.lines() {
        let line = match line.find("//") {
            Some(i) => &line[..i],
            None => line,
        };
        let mut in_string = false;
        let mut prev = ' ';
        for c in line.chars() {
            if c == '"' && prev != '\\' {
                in_string = !in_string;
            }
            out.push(if in_string { ' ' } else { c });
            prev = c;
        }
        out.push('\n');
    }
    out
}

/// Module paths a file names: `super::x`, `crate::a::b` and `use` trees, as the words
/// following `::` or `use`.
fn names(code: &str) -> Vec<String> {
    code.split(|c: char| !(c.is_alphanumeric() || c == '_' || c == ':'))
        .filter(|w| w.contains("::"))
        .flat_map(|w| w.split("::").map(str::to_owned).collect::<Vec<_>>())
        .collect()
}

fn files_under(dir: &str) -> Vec<PathBuf> {
    let mut files = Vec::new();
    rust_files(&src().join(dir), &mut files);
    files.sort();
    files
}

fn assert_names_none(files: &[PathBuf], forbidden: &[&str], why: &str) {
    for f in files {
        let named = names(&code_of(f));
        for bad in forbidden {
            assert!(
                !named.iter().any(|n| n == bad),
                "{} names `{bad}`: {why}",
                f.strip_prefix(src()).unwrap().display()
            );
        }
    }
}

/// The base layer stands under every solver and imports none of them (nor the facade's
/// choice), so no solver reaches another through it.
#[test]
fn the_eigen_base_imports_no_solver() {
    assert_names_none(
        &files_under("eigen/base"),
        &["lanczos", "slicing", "chfsi", "direct", "gpu"],
        "the base layer must not import a solver",
    );
}

/// The band solvers never import each other, the sliced solve or the backend's choice; the
/// sliced solve runs band solves but never the choice that calls it.
#[test]
fn eigen_solvers_import_only_downwards() {
    let eigen = src().join("eigen");
    assert_names_none(
        &files_under("eigen/lanczos"),
        &["slicing", "chfsi", "direct"],
        "the band solver is below slicing and the backend's choice",
    );
    assert_names_none(
        &[eigen.join("chfsi.rs")],
        &["lanczos", "slicing", "direct"],
        "the filtered subspace iteration is a solver of its own",
    );
    assert_names_none(
        &files_under("eigen/slicing"),
        &["direct", "chfsi"],
        "slicing is below the backend's choice",
    );
    assert_names_none(
        &[eigen.join("pairs.rs")],
        &["lanczos", "slicing", "chfsi", "direct", "base"],
        "the solvers' common types import no solver",
    );
}

/// Nothing above the eigen stage knows which backend ran: no stage names a solver module.
#[test]
fn stages_above_eigen_name_no_solver() {
    let mut above = Vec::new();
    for dir in ["skeleton", "render", "cli"] {
        above.extend(files_under(dir));
    }
    for f in [
        "field.rs",
        "reeb.rs",
        "output.rs",
        "evaluate.rs",
        "batch.rs",
    ] {
        above.push(src().join(f));
    }
    assert_names_none(
        &above,
        &["lanczos", "chfsi", "direct", "base"],
        "stages above eigen use its facade only",
    );
}

/// The segmentation and the geometry pictures draw stand below output and render.
#[test]
fn the_skeleton_stage_does_not_reach_up() {
    assert_names_none(
        &files_under("skeleton"),
        &["output", "render", "batch", "pipeline"],
        "the skeleton stage is below output and render",
    );
}

/// No file in `src/` is over 1,000 lines.
#[test]
fn no_source_file_is_over_a_thousand_lines() {
    let mut files = Vec::new();
    rust_files(&src(), &mut files);
    let mut long = Vec::new();
    for f in files {
        let lines = std::fs::read_to_string(&f).unwrap().lines().count();
        if lines > 1000 {
            long.push(format!("{} ({lines} lines)", f.display()));
        }
    }
    assert!(long.is_empty(), "files over 1,000 lines: {long:?}");
}

/// The checks see imports: a file that names a forbidden module is caught.
#[test]
fn the_name_scan_finds_imports_and_skips_comments() {
    let code = "use super::lanczos::ShiftInvertLanczos;\n// slicing::wanted in a comment\nlet s = \"direct::x\";\nfoo(crate::eigen::chfsi::f);\n";
    let path = std::env::temp_dir().join(format!("adf-arch-{}.rs", std::process::id()));
    std::fs::write(&path, code).unwrap();
    let named = names(&code_of(&path));
    std::fs::remove_file(&path).unwrap();
    assert!(named.iter().any(|n| n == "lanczos"));
    assert!(named.iter().any(|n| n == "chfsi"));
    assert!(!named.iter().any(|n| n == "slicing"), "{named:?}");
    assert!(!named.iter().any(|n| n == "direct"), "{named:?}");
}
