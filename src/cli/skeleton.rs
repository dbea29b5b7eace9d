//! `adf skeleton` and `adf segment`: the skeleton and segmentation of §5.

use super::args::{Common, PictureArgs, SkeletonArgs, SolverArgs};
use super::{print_json_with_peak_memory, print_notes};
use adf::error::{Error, Result};
use adf::mesh;
use adf::output;
use adf::pipeline::{self, SkeletonResult};
use adf::progress::Progress;
use adf::render;
use adf::skeleton::NodeKind;
use std::path::Path;

/// Loads, prepares and skeletonises, refusing first to overwrite the input with any output.
fn analyse<'a>(
    path: &Path,
    p: &'a mesh::Prepared,
    args: &SkeletonArgs,
    solver: &SolverArgs,
    common: &Common,
) -> Result<SkeletonResult<'a>> {
    let options = args.options()?;
    let progress = Progress::terminal(common.quiet);
    let r =
        pipeline::skeleton(p, &options, &solver.settings(), &progress).map_err(|e| match e {
            Error::InvalidMesh { message, .. } => Error::InvalidMesh {
                context: path.display().to_string(),
                message,
            },
            other => other,
        })?;
    progress.finish();
    print_notes(
        path,
        r.spectra.notes.iter().chain(&r.analysis.left_out),
        common.quiet,
    );
    Ok(r)
}

fn prepared(
    path: &Path,
    outputs: &[Option<&Path>],
    solver: &SolverArgs,
    common: &Common,
) -> Result<mesh::Prepared> {
    for o in outputs.iter().flatten() {
        output::refuse_overwriting_input(o, &[path])?;
    }
    super::prepare(path, &solver.settings(), common.quiet)
}

/// The `--png` picture: the mesh in `colouring` with the skeleton over it.
fn picture(
    r: &SkeletonResult,
    colouring: render::Colouring,
    label: Option<String>,
    solver: &SolverArgs,
    out: &Path,
) -> Result<()> {
    PictureArgs::default().render(
        &r.prepared.mesh,
        &colouring,
        label,
        Some(&r.analysis.skeleton),
        solver.adapter.clone(),
        out,
    )
}

pub fn skeleton(
    path: &Path,
    args: &SkeletonArgs,
    outputs: [Option<&Path>; 3],
    solver: &SolverArgs,
    common: &Common,
) -> Result<()> {
    let [out, obj, png] = outputs;
    let p = prepared(path, &outputs, solver, common)?;
    let r = analyse(path, &p, args, solver, common)?;
    if let Some(o) = png {
        picture(
            &r,
            render::Colouring::Field(r.coarse_adf.clone()),
            Some(render::adf_label(r.coarse_t)),
            solver,
            o,
        )?;
    }
    if let Some(o) = out {
        output::write_skeleton_json(o, &r.skeleton_in_input_numbering())?;
    }
    if let Some(o) = obj {
        output::write_skeleton_obj(o, &r.analysis.skeleton)?;
    }
    if common.json {
        print_json_with_peak_memory(&r.summary);
    } else {
        let s = &r.analysis.skeleton;
        println!(
            "{}: {} joints, {} improvement joints, {} tips, {} bones, {} loops (levels t = {:?})",
            path.display(),
            s.count(NodeKind::Joint),
            s.count(NodeKind::Improvement),
            s.count(NodeKind::Tip),
            s.bones.len(),
            s.loops(),
            s.levels
        );
    }
    Ok(())
}

pub fn segment(
    path: &Path,
    args: &SkeletonArgs,
    outputs: [Option<&Path>; 3],
    solver: &SolverArgs,
    common: &Common,
) -> Result<()> {
    let [out, ply, png] = outputs;
    let p = prepared(path, &outputs, solver, common)?;
    let r = analyse(path, &p, args, solver, common)?;
    if let Some(o) = png {
        let colouring = render::Colouring::Segments(r.analysis.face_labels.clone());
        picture(&r, colouring, None, solver, o)?;
    }
    if let Some(o) = out {
        output::write_seg(o, &r.face_labels_in_input_numbering())?;
    }
    if let Some(o) = ply {
        output::write_ply_with_face_labels(o, &p.mesh, &r.analysis.face_labels)?;
    }
    if common.json {
        print_json_with_peak_memory(&r.summary);
    } else {
        println!(
            "{}: {} segments over {} faces",
            path.display(),
            r.analysis.segments,
            p.mesh.num_faces()
        );
    }
    Ok(())
}
