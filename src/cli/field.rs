//! `adf field`: ADF_t for one or more t, as `.npy` or PLY.

use super::args::{Common, PictureArgs, SolverArgs};
use super::{print_json_with_peak_memory, print_notes};
use adf::error::{Error, Result};
use adf::field;
use adf::mesh;
use adf::output;
use adf::pipeline;
use adf::progress::Progress;
use adf::render;
use std::path::Path;

fn t_name(t: f64) -> String {
    format!("adf_t{t}")
}

/// Writes the fields to `.npy` (the input's numbering, NaN where a vertex was dropped) or
/// PLY (the prepared mesh with one property per t).
pub fn write_fields(
    out: &Path,
    mesh_path: &Path,
    p: &mesh::Prepared,
    fields: &[field::AdfField],
) -> Result<()> {
    output::refuse_overwriting_input(out, &[mesh_path])?;
    let ext = out
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    match ext.as_str() {
        "npy" => {
            let n = p.input_vertices;
            let mapped: Vec<Vec<f64>> = fields
                .iter()
                .map(|f| p.vertex_values_to_input(&f.values, f64::NAN))
                .collect();
            if fields.len() == 1 {
                output::write_npy(out, &[n], |i| mapped[0][i])
            } else {
                let c = fields.len();
                output::write_npy(out, &[n, c], |i| mapped[i % c][i / c])
            }
        }
        "ply" => {
            let props: Vec<(String, &[f64])> = fields
                .iter()
                .map(|f| (t_name(f.t), f.values.as_slice()))
                .collect();
            output::write_ply_with_values(out, &p.mesh, &props)
        }
        _ => Err(Error::InvalidRequest(format!(
            "{}: --out must end in .npy or .ply",
            out.display()
        ))),
    }
}

pub fn run(
    path: &Path,
    ts: &[f64],
    delta: f64,
    out: Option<&Path>,
    png: Option<&Path>,
    solver: &SolverArgs,
    common: &Common,
) -> Result<()> {
    if let Some(o) = png {
        output::refuse_overwriting_input(o, &[path])?;
    }
    let settings = solver.settings();
    let p = super::prepare(path, &settings, common.quiet)?;
    let progress = Progress::terminal(common.quiet);
    let r = pipeline::fields(&p, ts, delta, &settings, &progress)?;
    progress.finish();
    print_notes(path, &r.spectra.notes, common.quiet);
    if let Some(out) = out {
        write_fields(out, path, &p, &r.fields)?;
    }
    if let Some(o) = png {
        let colouring = render::Colouring::Field(r.fields[0].values.clone());
        let label = Some(render::adf_label(r.fields[0].t));
        PictureArgs::default().render(
            &p.mesh,
            &colouring,
            label,
            None,
            solver.adapter.clone(),
            o,
        )?;
    }
    if common.json {
        print_json_with_peak_memory(&r.summary);
    } else {
        let l1: Vec<String> = r
            .spectra
            .lambda1s()
            .iter()
            .map(|l| format!("{l:.6e}"))
            .collect();
        println!(
            "{}: {} eigenpairs (λ₁ = {}{}), max relative residual {:.2e}",
            path.display(),
            r.spectra.eigenpairs(),
            l1.join(", "),
            if l1.len() > 1 {
                " for the components, largest first"
            } else {
                ""
            },
            r.spectra.max_residual()
        );
        for (f, j) in r.fields.iter().zip(r.summary["fields"].as_array().unwrap()) {
            println!(
                "  t = {}: {} pairs{}, range [{:.4e}, {:.4e}], {} feature points",
                f.t,
                f.pairs_used,
                if f.cluster_extended {
                    " (cut moved to complete a cluster)"
                } else {
                    ""
                },
                j["min"].as_f64().unwrap(),
                j["max"].as_f64().unwrap(),
                j["feature_points"].as_array().unwrap().len()
            );
        }
        if let Some(out) = out {
            println!("  wrote {}", out.display());
        }
    }
    Ok(())
}
