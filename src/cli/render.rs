//! `adf render`: a picture of the ADF (at one t, or a sheet of several), an eigenvector or a
//! segmentation.

use super::args::{Common, PictureArgs, SolverArgs};
use super::{print_json, print_notes};
use adf::eigen;
use adf::error::{Error, Result};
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
    ts: &[f64],
    sheet: bool,
    eigenvector: Option<usize>,
    segments: Option<&Path>,
    skeleton_path: Option<&Path>,
    picture: &PictureArgs,
    out: &Path,
    solver: &SolverArgs,
    common: &Common,
) -> Result<()> {
    output::refuse_overwriting_input(out, &[path])?;
    if ts.len() > 1 && !sheet {
        return Err(Error::InvalidRequest(format!(
            "-t given {} times: add --sheet to draw the ADF at each t side by side",
            ts.len()
        )));
    }
    let settings = solver.settings();
    let p = super::prepare(path, &settings, common.quiet)?;
    let skel = skeleton_path.map(output::read_skeleton_json).transpose()?;
    let progress = Progress::terminal(common.quiet);
    let options = picture.options(solver.adapter.clone())?;
    let renderer = render::Renderer::new(options.renderer, options.adapter.clone())?;
    let image = if sheet {
        let r = pipeline::fields(&p, ts, AdfOptions::default().delta, &settings, &progress)?;
        progress.finish();
        print_notes(path, &r.spectra.notes, common.quiet);
        let panels = pipeline::adf_panels(&r.fields);
        renderer.sheet(
            &p.mesh,
            &panels,
            skel.as_ref(),
            &options,
            pipeline::sheet_columns(panels.len()),
        )?
    } else {
        let (colouring, label) = if let Some(seg) = segments {
            let labels = output::read_seg(seg)?;
            let what = seg.display().to_string();
            let l = pipeline::face_labels_for_prepared(&p, labels, &what)?;
            (render::Colouring::Segments(l), None)
        } else if let Some(i) = eigenvector {
            let (op, _) = pipeline::single_operator(&p, "--eigenvector", &settings)?;
            let pairs = eigen::solve(
                &op,
                i + 1,
                settings.backend,
                &settings.eigen_options()?,
                &progress,
            )?;
            let v = pairs.vectors.col(i).iter().copied().collect();
            (
                render::Colouring::Signed(v),
                Some(render::eigenvector_label(i)),
            )
        } else {
            let t = ts[0];
            let spectra = pipeline::spectra(&p, t, &AdfOptions::default(), &settings, &progress)?;
            print_notes(path, &spectra.notes, common.quiet);
            let values = spectra.adf(t, &AdfOptions::default())?.values;
            (render::Colouring::Field(values), Some(render::adf_label(t)))
        };
        progress.finish();
        let o = render::RenderOptions { label, ..options };
        pipeline::picture(
            &renderer,
            &p.mesh,
            &colouring,
            skel.as_ref(),
            &o,
            picture.grid,
        )?
    };
    render::write_png(out, &image)?;
    if common.json {
        print_json(&json!({ "wrote": out.display().to_string(), "renderer": renderer.name() }));
    } else {
        println!("wrote {} ({})", out.display(), renderer.name());
    }
    Ok(())
}

/// `adf render TARGET --map MAP.npy --source SOURCE`: the source coloured by position, the
/// target through the map, side by side. The map is in the files' own numbering, so both
/// meshes are drawn as their files hold them.
pub fn run_map(
    target_path: &Path,
    map_path: &Path,
    source_path: &Path,
    picture: &PictureArgs,
    out: &Path,
    common: &Common,
) -> Result<()> {
    output::refuse_overwriting_input(out, &[target_path, map_path, source_path])?;
    let target = adf::mesh::load(target_path)?;
    let source = adf::mesh::load(source_path)?;
    let map = output::read_npy_indices(map_path)?;
    let options = picture.options(None)?;
    let renderer = render::Renderer::new(options.renderer, options.adapter.clone())?;
    let image =
        render::map_picture(&renderer, &source, &target, &map, &options).map_err(|e| match e {
            Error::InvalidRequest(m) => {
                Error::InvalidRequest(format!("{}: {m}", map_path.display()))
            }
            e => e,
        })?;
    render::write_png(out, &image)?;
    if common.json {
        print_json(&json!({ "wrote": out.display().to_string(), "renderer": renderer.name() }));
    } else if !common.quiet {
        println!("wrote {} ({})", out.display(), renderer.name());
    }
    Ok(())
}
