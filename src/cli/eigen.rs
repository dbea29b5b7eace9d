//! `adf eigen`: the lowest k eigenpairs, as `.npy` files.

use super::args::{Common, SolverArgs};
use super::{print_json, print_notes};
use adf::error::{Error, Result};
use adf::mesh;
use adf::output;
use adf::pipeline::{self, peak_rss_bytes};
use adf::progress::Progress;
use serde_json::json;
use std::path::Path;
use std::time::Instant;

fn create_dir(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::Write {
        path: dir.to_path_buf(),
        source: e,
    })
}

pub fn run(
    path: &Path,
    k: usize,
    out: Option<&Path>,
    solver: &SolverArgs,
    common: &Common,
) -> Result<()> {
    let start = Instant::now();
    let settings = solver.settings();
    settings.eigen_options()?;
    let p = super::prepare(path, &settings, common.quiet)?;
    if p.components > 1 {
        return each_component(path, &p, k, out, solver, common);
    }
    let progress = Progress::terminal(common.quiet);
    let r = pipeline::eigen(&p, k, &settings, &progress)?;
    progress.finish();
    let pairs = &r.pairs;
    if let Some(dir) = out {
        create_dir(dir)?;
        let (evals, evecs) = (dir.join("evals.npy"), dir.join("evecs.npy"));
        output::refuse_overwriting_input(&evals, &[path])?;
        output::refuse_overwriting_input(&evecs, &[path])?;
        output::write_npy(&evals, &[k], |i| pairs.values[i])?;
        // Rows in the input's vertex numbering; NaN rows for vertices that were dropped.
        // Streamed from the vectors themselves: a flat copy in the input's numbering took
        // the peak of k = 1000 on 163k vertices from 1.79 to 2.50 GiB.
        let n = p.input_vertices;
        let rows = r.input_rows();
        output::write_npy(&evecs, &[n, k], |i| {
            rows[i / k].map_or(f64::NAN, |v| pairs.vectors[(v as usize, i % k)])
        })?;
    }
    let total = start.elapsed().as_secs_f64();
    let [operator_seconds, solve_seconds] = r.seconds;
    if common.json {
        print_json(&r.summary(total));
    } else {
        println!(
            "{}: {} eigenpairs in {:.2} s (operator {:.2} s, solve {:.2} s), max relative residual {:.2e}",
            path.display(),
            k,
            total,
            operator_seconds,
            solve_seconds,
            pairs.max_residual()
        );
        let show: Vec<String> = pairs
            .values
            .iter()
            .take(12)
            .map(|v| format!("{v:.5e}"))
            .collect();
        println!(
            "  λ = [{}{}]",
            show.join(", "),
            if k > 12 { ", …" } else { "" }
        );
        if let Some(dir) = out {
            println!(
                "  wrote {}/evals.npy and {}/evecs.npy",
                dir.display(),
                dir.display()
            );
        }
    }
    Ok(())
}

/// `eigen --components each` on a mesh of several components: one spectrum per component,
/// written to `DIR/component_I/` (I = 1 for the largest): `evals.npy`, `evecs.npy` (rows =
/// the component's vertices) and `vertices.npy` (uint32: the input vertex of each row). A
/// component other than the largest with fewer than k vertices is left out with a note.
fn each_component(
    path: &Path,
    p: &mesh::Prepared,
    k: usize,
    out: Option<&Path>,
    solver: &SolverArgs,
    common: &Common,
) -> Result<()> {
    let start = Instant::now();
    let progress = Progress::terminal(common.quiet);
    let spectra = pipeline::eigen_each(p, k, &solver.settings(), &progress)?;
    progress.finish();
    print_notes(path, &spectra.notes, common.quiet);
    let count = spectra.parts.len();
    let mut summaries = Vec::new();
    for (i, part) in spectra.parts.iter().enumerate() {
        let c = &part.component;
        let Some(pairs) = &part.pairs else {
            summaries.push(json!({ "vertices": c.mesh.num_vertices(), "left_out": true }));
            continue;
        };
        if let Some(dir) = out {
            let dir = dir.join(format!("component_{}", i + 1));
            create_dir(&dir)?;
            let files = ["evals.npy", "evecs.npy", "vertices.npy"].map(|f| dir.join(f));
            for f in &files {
                output::refuse_overwriting_input(f, &[path])?;
            }
            let n = c.mesh.num_vertices();
            output::write_npy(&files[0], &[k], |j| pairs.values[j])?;
            output::write_npy(&files[1], &[n, k], |x| pairs.vectors[(x / k, x % k)])?;
            let input: Vec<u32> = c
                .vertices
                .iter()
                .map(|&v| p.vertex_origin[v as usize])
                .collect();
            output::write_npy_indices(&files[2], &input)?;
        }
        summaries.push(json!({
            "vertices": c.mesh.num_vertices(),
            "faces": c.mesh.num_faces(),
            "eigenvalues": pairs.values,
            "max_relative_residual": pairs.max_residual(),
            "backend": pairs.stats.backend,
        }));
    }
    if common.json {
        print_json(&json!({
            "vertices": p.mesh.num_vertices(),
            "faces": p.mesh.num_faces(),
            "k": k,
            "input": pipeline::input_json(p),
            "components": summaries,
            "left_out": spectra.notes,
            "seconds": { "operator": spectra.operator_seconds, "solve": spectra.solve_seconds, "total": start.elapsed().as_secs_f64() },
            "peak_rss_bytes": peak_rss_bytes(),
        }));
    } else {
        println!(
            "{}: {count} components, {k} eigenpairs each in {:.2} s",
            path.display(),
            start.elapsed().as_secs_f64()
        );
        for (i, s) in summaries.iter().enumerate() {
            match s["eigenvalues"].as_array() {
                Some(values) => println!(
                    "  component {}: {} vertices, λ₁ = {:.5e}, max relative residual {:.2e}",
                    i + 1,
                    s["vertices"],
                    values.get(1).and_then(|v| v.as_f64()).unwrap_or(f64::NAN),
                    s["max_relative_residual"].as_f64().unwrap_or(f64::NAN)
                ),
                None => println!("  component {}: left out", i + 1),
            }
        }
        if let Some(dir) = out {
            println!(
                "  wrote {}/component_*/{{evals,evecs,vertices}}.npy",
                dir.display()
            );
        }
    }
    Ok(())
}
