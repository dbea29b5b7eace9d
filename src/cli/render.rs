//! `adf render`: a picture of the ADF, an eigenvector or a segmentation.

use super::args::{Common, PictureArgs, SolverArgs};
use super::{print_json, print_notes};
use adf::eigen;
use adf::error::Result;
use adf::field::AdfOptions;
use adf::output;
use adf::pipeline;
use adf::progress::Progress;
use adf::render;
use serde_json::json;
use std::path::Path;

#[allow(clippy::too_many_arguments)]
pub fn run(
    path: &Path,
    t: f64,
    eigenvector: Option<usize>,
    segments: Option<&Path>,
    skeleton_path: Option<&Path>,
    picture: &PictureArgs,
    out: &Path,
    solver: &SolverArgs,
    common: &Common,
) -> Result<()> {
    output::refuse_overwriting_input(out, &[path])?;
    let settings = solver.settings();
    let p = super::prepare(path, &settings, common.quiet)?;
    let skel = skeleton_path.map(output::read_skeleton_json).transpose()?;
    let progress = Progress::terminal(common.quiet);
    let colouring = if let Some(seg) = segments {
        let labels = output::read_seg(seg)?;
        let what = seg.display().to_string();
        render::Colouring::Segments(pipeline::face_labels_for_prepared(&p, labels, &what)?)
    } else if let Some(i) = eigenvector {
        let (op, _) = pipeline::single_operator(&p, "--eigenvector", &settings)?;
        let pairs = eigen::solve(
            &op,
            i + 1,
            settings.backend,
            &settings.eigen_options()?,
            &progress,
        )?;
        render::Colouring::Signed(pairs.vectors.col(i).iter().copied().collect())
    } else {
        let spectra = pipeline::spectra(&p, t, &AdfOptions::default(), &settings, &progress)?;
        print_notes(path, &spectra.notes, common.quiet);
        render::Colouring::Field(spectra.adf(t, &AdfOptions::default())?.values)
    };
    progress.finish();
    picture.render(
        &p.mesh,
        &colouring,
        skel.as_ref(),
        solver.adapter.clone(),
        out,
    )?;
    if common.json {
        print_json(&json!({ "wrote": out.display().to_string() }));
    } else {
        println!("wrote {}", out.display());
    }
    Ok(())
}
