//! `cargo run --release --example gallery [-- OUT_DIR]` (default `docs/gallery`): the README's
//! gallery, after the paper's Figures 6 and 7 — skeletons over the ADF on several shapes, and
//! the lion's ten poses segmented, every picture with the defaults (no per-mesh settings).
//! Reads the meshes from `../shared`.

use adf::eigen::Backend;
use adf::progress::Progress;
use adf::render::{self, Colouring, Image, RenderOptions, Renderer, RendererKind};
use adf::skeleton::{self, SkeletonOptions};
use std::path::{Path, PathBuf};

fn shared(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared")
        .join(rel)
}

fn main() -> adf::Result<()> {
    let out = std::env::args().nth(1).map_or_else(
        || Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/gallery"),
        PathBuf::from,
    );
    std::fs::create_dir_all(&out).map_err(|e| adf::Error::Write {
        path: out.clone(),
        source: e,
    })?;
    let renderer = Renderer::new(RendererKind::Auto, None)?;
    let options = SkeletonOptions::default();
    let analyse = |path: &Path| -> adf::Result<(adf::mesh::TriMesh, skeleton::Analysis, Vec<f64>)> {
        let mesh = adf::mesh::load(path)?;
        let (spectra, a) = skeleton::skeletonize_mesh(
            &mesh,
            &options,
            Backend::Cpu,
            &Default::default(),
            &Progress::hidden(),
        )?;
        let adf = spectra.adf(options.t, &Default::default())?.values;
        Ok((mesh, a, adf))
    };
    // Figure 6: skeletons over ADF_t (t = 1), three levels of refinement.
    let shapes = [
        ("human", "meshes/shapes/human_smpl_woman.obj"),
        ("cat", "meshes/shapes/cat.obj"),
        ("hand", "meshes/shapes/hand.obj"),
        ("armadillo", "meshes/shapes/armadillo.obj"),
        ("octopus (PSB 121)", "psb/off/121.off"),
        ("ant (PSB 81)", "psb/off/81.off"),
    ];
    let mut pictures = Vec::new();
    for (name, rel) in shapes {
        let (mesh, a, adf) = analyse(&shared(rel))?;
        let o = RenderOptions {
            width: 420,
            height: 420,
            label: Some(format!("{name}: {}", render::adf_label(options.t))),
            ..Default::default()
        };
        pictures.push(renderer.render(&mesh, &Colouring::Field(adf), Some(&a.skeleton), &o)?);
        eprintln!(
            "{name}: {} bones, {} segments",
            a.skeleton.bones.len(),
            a.segments
        );
    }
    render::write_png(&out.join("skeletons.png"), &Image::grid(&pictures, 3))?;
    // Figure 7: one lion in ten poses, segmented, all seen from the reference pose's side.
    let mut poses = Vec::new();
    let names = (1..=9)
        .map(|i| format!("lion_pose0{i}.obj"))
        .chain(["lion_ref.obj".to_string()]);
    for name in names {
        let (mesh, a, _) = analyse(&shared(&format!("meshes/poses/lion/{name}")))?;
        let mut o = RenderOptions {
            width: 300,
            height: 300,
            legend: false,
            ..Default::default()
        };
        o.set_view("90,15")?;
        poses.push(renderer.render(
            &mesh,
            &Colouring::Segments(a.face_labels.clone()),
            Some(&a.skeleton),
            &o,
        )?);
        eprintln!("{name}: {} segments", a.segments);
    }
    render::write_png(&out.join("lion_poses.png"), &Image::grid(&poses, 5))?;
    println!(
        "wrote {}/skeletons.png and lion_poses.png ({})",
        out.display(),
        renderer.name()
    );
    Ok(())
}
