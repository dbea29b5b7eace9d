//! `adf demo`: the whole pipeline on the shipped mesh.

use super::args::Common;
use super::field::write_fields;
use super::print_json;
use adf::error::{Error, Result};
use adf::field::{self, AdfOptions};
use adf::mesh::TriMesh;
use adf::output;
use adf::pipeline::{self, Settings};
use adf::progress::Progress;
use adf::render;
use adf::skeleton::{self, Analysis, NodeKind, SkeletonOptions};
use serde_json::json;
use std::path::Path;
use std::time::Instant;

const DEMO_MESH: &[u8] = include_bytes!("../../assets/spot.obj");

pub fn run(out: &Path, common: &Common) -> Result<()> {
    let start = Instant::now();
    std::fs::create_dir_all(out).map_err(|e| Error::Write {
        path: out.to_path_buf(),
        source: e,
    })?;
    let mesh_path = out.join("spot.obj");
    output::write_atomic(&mesh_path, |w| std::io::Write::write_all(w, DEMO_MESH))?;
    let settings = Settings::default();
    let p = super::prepare(&mesh_path, &settings, common.quiet)?;
    let report = p.mesh.report();
    let ts = [2.0, 0.5, 1.0 / 32.0];
    let progress = Progress::terminal(common.quiet);
    let r = pipeline::fields(&p, &ts, AdfOptions::default().delta, &settings, &progress)?;
    progress.finish();
    let pairs = r.spectra.main();
    let k = pairs.len();
    let n = p.mesh.num_vertices();
    output::write_npy(&out.join("evals.npy"), &[k], |i| pairs.values[i])?;
    output::write_npy(&out.join("evecs.npy"), &[n, k], |i| {
        pairs.vectors[(i / k, i % k)]
    })?;
    write_fields(&out.join("adf.ply"), &mesh_path, &p, &r.fields)?;
    write_fields(&out.join("adf.npy"), &mesh_path, &p, &r.fields)?;
    // Skeleton and segmentation (§5) from the same eigenpairs (they reach t = 1/32).
    let options = SkeletonOptions::default();
    let analysis =
        skeleton::skeletonize_spectra(&p.mesh, &r.spectra, &options, &AdfOptions::default())?;
    output::write_skeleton_json(&out.join("skeleton.json"), &analysis.skeleton)?;
    output::write_skeleton_obj(&out.join("skeleton.obj"), &analysis.skeleton)?;
    output::write_seg(&out.join("segments.seg"), &analysis.face_labels)?;
    output::write_ply_with_face_labels(&out.join("segments.ply"), &p.mesh, &analysis.face_labels)?;
    let mut outputs = vec![
        "spot.obj",
        "evals.npy",
        "evecs.npy",
        "adf.npy",
        "adf.ply",
        "skeleton.json",
        "skeleton.obj",
        "segments.seg",
        "segments.ply",
        "summary.json",
    ];
    // Pictures: on a GPU, else on the CPU (never skipped).
    let renderer = render::Renderer::new(render::RendererKind::Auto, None)?;
    outputs.extend(demo_pictures(
        out, &renderer, &p.mesh, &r.fields, &analysis,
    )?);
    let s = &analysis.skeleton;
    let summary = json!({
        "mesh": "spot.obj (Keenan Crane, public domain)",
        "info": report,
        "field": r.summary,
        "skeleton": {
            "levels": s.levels,
            "nodes": { "joint": s.count(NodeKind::Joint), "improvement": s.count(NodeKind::Improvement), "tip": s.count(NodeKind::Tip) },
            "bones": s.bones.len(),
            "segments": analysis.segments,
        },
        "pictures": { "renderer": renderer.name() },
        "outputs": outputs,
        "seconds_total": start.elapsed().as_secs_f64(),
    });
    output::write_atomic(&out.join("summary.json"), |w| {
        serde_json::to_writer_pretty(&mut *w, &summary).map_err(std::io::Error::other)?;
        std::io::Write::write_all(w, b"\n")
    })?;
    if common.json {
        print_json(&summary);
    } else {
        println!(
            "adf demo: spot ({} vertices), {} eigenpairs, ADF at t = 2, 1/2, 1/32 in {:.2} s",
            n,
            k,
            start.elapsed().as_secs_f64()
        );
        println!(
            "  skeleton: {} bones, {} segments; outputs in {}/: {}",
            analysis.skeleton.bones.len(),
            analysis.segments,
            out.display(),
            summary["outputs"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_str().unwrap())
                .collect::<Vec<_>>()
                .join(" ")
        );
    }
    Ok(())
}

/// The demo's pictures: the ADF at each t side by side (the paper's Figure 3), the skeleton
/// over plain grey, the segmentation with the skeleton.
fn demo_pictures(
    out: &Path,
    renderer: &render::Renderer,
    mesh: &TriMesh,
    fields: &[field::AdfField],
    analysis: &Analysis,
) -> Result<Vec<&'static str>> {
    // Spot's file is y-up: a fixed three-quarter view shows it standing (the shape's own
    // view would stand a quadruped on end, its longest extent up).
    let mut o = render::RenderOptions {
        width: 640,
        height: 480,
        ..Default::default()
    };
    o.set_view("60,20")?;
    let panels = pipeline::adf_panels(fields);
    let sheet = renderer.sheet(
        mesh,
        &panels,
        None,
        &o,
        pipeline::sheet_columns(panels.len()),
    )?;
    render::write_png(&out.join("adf_sheet.png"), &sheet)?;
    let skel = &analysis.skeleton;
    let plain = renderer.render(mesh, &render::Colouring::Plain, Some(skel), &o)?;
    render::write_png(&out.join("skeleton.png"), &plain)?;
    let seg = renderer.render(
        mesh,
        &render::Colouring::Segments(analysis.face_labels.clone()),
        Some(skel),
        &o,
    )?;
    render::write_png(&out.join("segments.png"), &seg)?;
    Ok(vec!["adf_sheet.png", "skeleton.png", "segments.png"])
}
