//! `adf match` (dense maps between shapes), `adf geodesic` (heat-method distances) and the
//! map mode of `adf evaluate`.

use super::args::{Common, SolverArgs};
use super::{prepare, print_json_with_peak_memory};
use adf::correspondence::{MatchOptions, Shape};
use adf::error::{Error, Result};
use adf::output;
use adf::pipeline;
use adf::progress::Progress;
use adf::render;
use serde_json::json;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Where `adf match` writes.
pub struct MatchOutputs<'a> {
    pub out: Option<&'a Path>,
    pub out_dir: Option<&'a Path>,
    pub fmap: Option<&'a Path>,
    pub reverse_out: Option<&'a Path>,
    pub png: Option<&'a Path>,
}

/// Options of `adf match` beyond the outputs.
pub struct MatchArgs {
    pub k_fit: usize,
    pub k_max: usize,
}

pub fn run_match(
    source_path: &Path,
    targets: &[PathBuf],
    outputs: &MatchOutputs,
    args: &MatchArgs,
    solver: &SolverArgs,
    common: &Common,
) -> Result<()> {
    let tic = Instant::now();
    if targets.is_empty() {
        return Err(Error::InvalidRequest(
            "give at least one target mesh".into(),
        ));
    }
    if targets.len() > 1 && outputs.out_dir.is_none() {
        return Err(Error::InvalidRequest(format!(
            "{} targets: give --out-dir DIR (one map per target) instead of --out",
            targets.len()
        )));
    }
    if targets.len() == 1 && outputs.out_dir.is_none() && outputs.out.is_none() && !common.json {
        return Err(Error::InvalidRequest(
            "nothing to write: give --out MAP.npy (or --out-dir DIR, or --json)".into(),
        ));
    }
    let mut inputs: Vec<&Path> = vec![source_path];
    inputs.extend(targets.iter().map(|t| t.as_path()));
    if let Some(png) = outputs.png {
        output::refuse_overwriting_input(png, &inputs)?;
        if targets.len() > 1 {
            return Err(Error::InvalidRequest(
                "--png draws one match: give one target (or none of --png)".into(),
            ));
        }
    }
    for out in [outputs.out, outputs.fmap, outputs.reverse_out]
        .into_iter()
        .flatten()
    {
        output::refuse_overwriting_input(out, &inputs)?;
        if out.extension().is_none_or(|e| e != "npy") {
            return Err(Error::InvalidRequest(format!(
                "{}: map outputs are .npy files",
                out.display()
            )));
        }
    }
    if let Some(dir) = outputs.out_dir {
        std::fs::create_dir_all(dir).map_err(|e| Error::Io {
            path: dir.to_path_buf(),
            source: e,
        })?;
    }
    let settings = solver.settings();
    let options = MatchOptions {
        k_fit: args.k_fit,
        k_max: args.k_max,
        // The reverse map costs as much as the forward one: only when it is written.
        reverse: outputs.reverse_out.is_some() || outputs.out_dir.is_some(),
        ..pipeline::match_options(&settings)?
    };
    let progress = Progress::terminal(common.quiet);
    let source_prepared = prepare(source_path, &settings, common.quiet)?;
    let mut source: Option<Shape> = None;
    let mut summaries = Vec::new();
    // The source's side is computed beside the first target's, later targets' two at a time
    // ([`Shape::many`]).
    let mut rest = targets;
    while !rest.is_empty() {
        let (group, tail) = rest.split_at(if source.is_none() {
            1
        } else {
            rest.len().min(2)
        });
        rest = tail;
        let prepared = group
            .iter()
            .map(|path| prepare(path, &settings, common.quiet))
            .collect::<Result<Vec<_>>>()?;
        let mut meshes: Vec<&adf::mesh::TriMesh> = Vec::new();
        if source.is_none() {
            meshes.push(&source_prepared.mesh);
        }
        meshes.extend(prepared.iter().map(|p| &p.mesh));
        let mut shapes = Shape::many(&meshes, &options, &progress).into_iter();
        if source.is_none() {
            let first = shapes.next().expect("one shape per mesh");
            source = Some(first.map_err(|e| in_file(e, source_path))?);
        }
        let source = source.as_ref().expect("computed above");
        for ((target_path, target_prepared), target) in group.iter().zip(&prepared).zip(shapes) {
            let target = target.map_err(|e| in_file(e, target_path))?;
            summaries.push(write_match(
                (source_path, &source_prepared, source),
                (target_path, target_prepared, &target),
                outputs,
                &options,
                &progress,
                common,
            )?);
        }
    }
    if common.json {
        let source = source.as_ref().expect("at least one target");
        let summary = json!({
            "source": source_path.display().to_string(),
            "source_seconds": {"eigen": source.seconds[0], "descriptors": source.seconds[1], "landmarks": source.seconds[2]},
            "matches": summaries,
            "seconds": tic.elapsed().as_secs_f64(),
        });
        print_json_with_peak_memory(&summary);
    }
    Ok(())
}

/// Matches one target to the source, writes its outputs and returns its JSON summary (its
/// `seconds`: its own side's and the match's).
fn write_match(
    (source_path, source_prepared, source): (&Path, &adf::mesh::Prepared, &Shape),
    (target_path, target_prepared, target): (&Path, &adf::mesh::Prepared, &Shape),
    outputs: &MatchOutputs,
    options: &MatchOptions,
    progress: &Progress,
    common: &Common,
) -> Result<serde_json::Value> {
    let tic_target = Instant::now();
    let m = pipeline::match_prepared(
        source_prepared,
        source,
        target_prepared,
        target,
        options,
        progress,
    )
    .map_err(|e| in_file(e, target_path))?;
    let target_seconds = tic_target.elapsed().as_secs_f64() + target.seconds.iter().sum::<f64>();
    let (p2p, reverse) = (&m.p2p, &m.p2p_reverse);
    let (map_path, reverse_path, fmap_path) = match outputs.out_dir {
        Some(dir) => {
            let stem = target_path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "target".into());
            (
                Some(dir.join(format!("{stem}.npy"))),
                Some(dir.join(format!("{stem}.reverse.npy"))),
                Some(dir.join(format!("{stem}.fmap.npy"))),
            )
        }
        None => (
            outputs.out.map(Path::to_path_buf),
            outputs.reverse_out.map(Path::to_path_buf),
            outputs.fmap.map(Path::to_path_buf),
        ),
    };
    if let Some(p) = &map_path {
        output::write_npy_i64(p, p2p)?;
    }
    if let Some(p) = &reverse_path
        && !reverse.is_empty()
    {
        output::write_npy_i64(p, reverse)?;
    }
    if let Some(png) = outputs.png {
        let renderer = render::Renderer::new(render::RendererKind::Auto, None)?;
        // Two landscape halves, so each shape lies along its picture's width.
        let options = render::RenderOptions {
            width: 1600,
            height: 600,
            ..Default::default()
        };
        let image = render::correspondence_picture(
            &renderer,
            &source_prepared.mesh,
            &target_prepared.mesh,
            &m.prepared_p2p,
            &options,
        )?;
        render::write_png(png, &image)?;
    }
    if let Some(p) = &fmap_path {
        let (r, c) = (m.fmap.nrows(), m.fmap.ncols());
        output::write_npy(p, &[r, c], |i| m.fmap[(i / c, i % c)])?;
    }
    if !common.quiet && !common.json {
        let lm = m.details.landmarks.as_ref();
        eprintln!(
            "adf: {} → {}: {} landmarks matched{}; k {} → {}",
            target_path.display(),
            source_path.display(),
            lm.map_or(0, |l| l.pairs.len()),
            lm.map_or(String::new(), |l| format!(
                ", left/right {} (confidence {:.2})",
                if l.symmetric {
                    "decided by handedness"
                } else {
                    "unambiguous"
                },
                l.confidence
            )),
            m.details.k[0],
            m.details.k[1]
        );
    }
    Ok(json!({
        "target": target_path.display().to_string(),
        "map": map_path.map(|p| p.display().to_string()),
        "vertices": {"source": source_prepared.input_vertices, "target": target_prepared.input_vertices},
        "details": m.details,
        "seconds": target_seconds,
    }))
}

fn in_file(e: Error, path: &Path) -> Error {
    match e {
        Error::TooSmall(m) | Error::InvalidRequest(m) => {
            Error::InvalidRequest(format!("{}: {m}", path.display()))
        }
        e => e,
    }
}

pub fn run_geodesic(
    mesh_path: &Path,
    from: &[usize],
    each: bool,
    out: Option<&Path>,
    solver: &SolverArgs,
    common: &Common,
) -> Result<()> {
    let tic = Instant::now();
    if let Some(o) = out {
        output::refuse_overwriting_input(o, &[mesh_path])?;
    }
    let p = prepare(mesh_path, &solver.settings(), common.quiet)?;
    let columns = pipeline::geodesic(&p, from, each).map_err(|e| match e {
        Error::InvalidRequest(m) => {
            Error::InvalidRequest(format!("--from: {}: {m}", mesh_path.display()))
        }
        e => e,
    })?;
    let n = p.input_vertices;
    if let Some(o) = out {
        if columns.len() == 1 {
            output::write_npy(o, &[n], |i| columns[0][i])?;
        } else {
            let c = columns.len();
            output::write_npy(o, &[n, c], |i| columns[i % c][i / c])?;
        }
    }
    if common.json {
        let max: Vec<f64> = columns
            .iter()
            .map(|c| {
                c.iter()
                    .copied()
                    .filter(|x| x.is_finite())
                    .fold(0.0, f64::max)
            })
            .collect();
        print_json_with_peak_memory(&json!({
            "vertices": n,
            "sources": from,
            "each": each,
            "max_distance": max,
            "seconds": tic.elapsed().as_secs_f64(),
        }));
    }
    Ok(())
}

pub fn run_evaluate_map(
    map_path: &Path,
    truth_path: Option<&Path>,
    source_path: &Path,
    solver: &SolverArgs,
    common: &Common,
) -> Result<()> {
    let map = output::read_npy_indices(map_path)?;
    let truth = truth_path.map(output::read_npy_indices).transpose()?;
    let p = prepare(source_path, &solver.settings(), common.quiet)?;
    let s = pipeline::score_map(&p, &map, truth.as_deref()).map_err(|e| match e {
        Error::InvalidRequest(m) => Error::InvalidRequest(format!("{}: {m}", map_path.display())),
        e => e,
    })?;
    if common.json {
        print_json_with_peak_memory(&json!({
            "map": map_path.display().to_string(),
            "truth": truth_path.map(|t| t.display().to_string()),
            "source": source_path.display().to_string(),
            "score": s,
        }));
    } else {
        let shares: Vec<String> = s
            .within
            .iter()
            .map(|(x, share)| format!("{:.1}% within {x}", 100.0 * share))
            .collect();
        println!(
            "{}: mean geodesic error {:.4} (÷ √area) over {} vertices; {}; flips {}",
            map_path.display(),
            s.mean_error,
            s.scored,
            shares.join(", "),
            s.flips.map_or("n/a (no mirror plane)".into(), |f| format!(
                "{:.1}%",
                100.0 * f
            ))
        );
    }
    Ok(())
}
