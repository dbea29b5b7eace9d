//! The pipeline as the front ends call it: a prepared mesh in, results in the input's
//! numbering and JSON summaries out.
//!
//! The CLI and the Python module are thin layers over these calls, so that nothing is
//! computed differently in one than in the other: [`Settings`] holds the solver and input
//! choices (validated here, not in a front end), [`prepare`] makes a loaded mesh analysable,
//! and [`eigen()`], [`fields`], [`skeleton()`] and [`eigsh`] run the stages and assemble what
//! the CLI prints as `--json` and what Python returns as details.
//!
//! ```
//! use adf::pipeline::{self, Settings};
//! let settings = Settings::default();
//! let mesh = adf::mesh::icosphere(3);
//! let prepared = pipeline::prepare(&mesh, &settings).unwrap();
//! let r = pipeline::eigen(&prepared, 9, &settings, &adf::progress::Progress::hidden()).unwrap();
//! assert!((r.pairs.values[3] - 2.0).abs() < 0.05);
//! assert_eq!(r.vectors_flat_in_input_numbering().len(), 9 * mesh.num_vertices());
//! ```

use crate::eigen::{self, Backend, EigenOptions, Eigenpairs};
use crate::error::{Error, Result};
use crate::field::{self, AdfOptions};
use crate::mesh::{self, Components, TriMesh};
use crate::operator::{CsrMatrix, LaplaceBeltrami, MassKind};
use crate::progress::Progress;
use crate::skeleton::{self, Analysis, NodeKind, SkeletonOptions};
use serde_json::{Value, json};
use std::time::Instant;

/// Solver and input choices shared by every stage (the CLI's solver and input options, the
/// Python keyword arguments).
#[derive(Clone, Debug, Default)]
pub struct Settings {
    /// Eigen backend.
    pub backend: Backend,
    /// Mass matrix.
    pub mass: MassKind,
    /// Solver options (tolerance, block size, seed, threads, adapter).
    pub eigen: EigenOptions,
    /// What to do with several connected components.
    pub components: Components,
    /// Split non-manifold spots.
    pub repair: bool,
}

impl Settings {
    /// The solver options after checking them.
    pub fn eigen_options(&self) -> Result<EigenOptions> {
        let t = self.eigen.tolerance;
        if !(t > 0.0 && t < 1.0) {
            return Err(Error::InvalidRequest(format!(
                "tolerance must be in (0, 1), got {t}"
            )));
        }
        Ok(EigenOptions {
            block_size: self.eigen.block_size.max(1),
            ..self.eigen.clone()
        })
    }
}

/// Parses a backend name (`cpu`, `gpu`, `cpu-iterative`).
pub fn parse_backend(s: &str) -> Result<Backend> {
    match s {
        "cpu" => Ok(Backend::Cpu),
        "gpu" => Ok(Backend::Gpu),
        "cpu-iterative" | "cpu_iterative" => Ok(Backend::CpuIterative),
        other => Err(Error::InvalidRequest(format!(
            "backend must be cpu, gpu or cpu-iterative, got {other:?}"
        ))),
    }
}

/// Parses a mass name (`lumped`, `fem`).
pub fn parse_mass(s: &str) -> Result<MassKind> {
    match s {
        "lumped" => Ok(MassKind::Lumped),
        "fem" => Ok(MassKind::Fem),
        other => Err(Error::InvalidRequest(format!(
            "mass must be lumped or fem, got {other:?}"
        ))),
    }
}

/// Parses a components policy (`largest`, `each`, `error`).
pub fn parse_components(s: &str) -> Result<Components> {
    match s {
        "largest" => Ok(Components::Largest),
        "each" => Ok(Components::Each),
        "error" => Ok(Components::Error),
        other => Err(Error::InvalidRequest(format!(
            "components must be largest, each or error, got {other:?}"
        ))),
    }
}

/// Skeleton options from the front ends' parameters: coarsest `t`, `kappa`, the levels
/// either given or implied by a finest `t_min` (t, t/2, … down to ≥ t_min), and the
/// geometry (`inside` or `paper`), the limb ends (`tip` or `paper`) and the cuts
/// (`concave`, `profile` or `paper`).
pub fn skeleton_options(
    t: f64,
    kappa: f64,
    levels: Option<usize>,
    t_min: Option<f64>,
    geometry: &str,
    limb_ends: &str,
    cuts: &str,
) -> Result<SkeletonOptions> {
    let geometry = skeleton::Geometry::parse(geometry)?;
    let limb_ends = skeleton::LimbEnds::parse(limb_ends)?;
    let cuts = skeleton::Cuts::parse(cuts)?;
    if !(t > 0.0 && t.is_finite()) {
        return Err(Error::InvalidRequest(format!(
            "-t must be positive, got {t}"
        )));
    }
    if !(kappa > 0.0 && kappa.is_finite()) {
        return Err(Error::InvalidRequest(format!(
            "kappa must be positive, got {kappa}"
        )));
    }
    let levels = match (levels, t_min) {
        (Some(l), _) => l,
        (None, Some(tm)) => {
            if !(tm > 0.0 && tm <= t) {
                return Err(Error::InvalidRequest(format!(
                    "--t-min must be in (0, t], got {tm}"
                )));
            }
            1 + (t / tm).log2().floor() as usize
        }
        (None, None) => SkeletonOptions::default().levels,
    };
    if !(1..=12).contains(&levels) {
        return Err(Error::InvalidRequest(format!(
            "--levels must be 1..=12, got {levels}"
        )));
    }
    Ok(SkeletonOptions {
        t,
        kappa,
        levels,
        geometry,
        limb_ends,
        cuts,
        ..Default::default()
    })
}

/// Makes a loaded mesh analysable ([`TriMesh::prepare`] with the settings' policies). Its
/// `notes` say what was changed; front ends print or return them.
pub fn prepare(mesh: &TriMesh, settings: &Settings) -> Result<mesh::Prepared> {
    mesh.prepare(settings.components, settings.repair)
}

/// How the input was made analysable (empty `changes` when it was used as is).
pub fn input_json(p: &mesh::Prepared) -> Value {
    json!({
        "vertices": p.input_vertices,
        "faces": p.input_faces,
        "changes": p.notes,
    })
}

/// Peak resident memory of this process (Linux), for JSON summaries.
pub fn peak_rss_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// The lowest k eigenpairs of a prepared mesh with one spectrum.
pub struct EigenResult<'a> {
    /// The mesh and the way back to the input's numbering.
    pub prepared: &'a mesh::Prepared,
    /// The operator that was solved.
    pub op: LaplaceBeltrami,
    /// The pairs, in the prepared mesh's numbering.
    pub pairs: Eigenpairs,
    /// Seconds building the operator and solving.
    pub seconds: [f64; 2],
}

impl EigenResult<'_> {
    /// The eigenvectors in the input's vertex numbering as one buffer, pair after pair
    /// (column-major N×k, i.e. row-major k×N): what front ends hand out without a second
    /// copy.
    pub fn vectors_flat_in_input_numbering(&self) -> Vec<f64> {
        let (n, k) = (self.prepared.input_vertices, self.pairs.len());
        let mut out = vec![f64::NAN; n * k];
        for j in 0..k {
            let col = self.pairs.vectors.col(j);
            let col = col
                .try_as_col_major()
                .expect("eigenvectors are column-major");
            let dst = &mut out[j * n..(j + 1) * n];
            for (v, &x) in col.as_slice().iter().enumerate() {
                dst[self.prepared.vertex_origin[v] as usize] = x;
            }
        }
        out
    }

    /// Each input vertex's row of the eigenvectors (`None`: dropped by the preparation): a
    /// writer that streams the vectors in the input's numbering needs no copy of them
    /// (k = 1000 on 163k vertices: 1.3 GB).
    pub fn input_rows(&self) -> Vec<Option<u32>> {
        let mut rows = vec![None; self.prepared.input_vertices];
        for (v, &origin) in self.prepared.vertex_origin.iter().enumerate() {
            rows[origin as usize] = Some(v as u32);
        }
        rows
    }

    /// The summary `adf eigen --json` prints (`total` seconds from the caller's clock).
    pub fn summary(&self, total_seconds: f64) -> Value {
        let (p, pairs) = (self.prepared, &self.pairs);
        json!({
            "vertices": p.mesh.num_vertices(),
            "faces": p.mesh.num_faces(),
            "k": pairs.len(),
            "backend": pairs.stats.backend,
            "mass": self.op.mass.kind(),
            "mollified_faces": self.op.mollified_faces,
            "mollification": self.op.mollification,
            "eigenvalues": pairs.values,
            "residuals": pairs.residuals,
            "max_relative_residual": pairs.max_residual(),
            "seconds": { "operator": self.seconds[0], "solve": self.seconds[1], "total": total_seconds },
            "solver": pairs.stats,
            "peak_rss_bytes": peak_rss_bytes(),
            "machine": crate::eigen::machine_info(),
            "input": input_json(p),
        })
    }
}

/// One spectrum for the whole prepared mesh: an error naming `what` when `--components
/// each` kept several components.
pub fn single_operator(
    p: &mesh::Prepared,
    what: &str,
    settings: &Settings,
) -> Result<(LaplaceBeltrami, f64)> {
    if p.components > 1 {
        return Err(Error::InvalidRequest(format!(
            "{}: {what} needs one spectrum, but components=each kept {} components; \
             use components=largest (or split the mesh)",
            p.mesh.name, p.components
        )));
    }
    let t = Instant::now();
    let op = LaplaceBeltrami::new(&p.mesh, settings.mass)?;
    Ok((op, t.elapsed().as_secs_f64()))
}

/// The lowest `k` eigenpairs of a prepared mesh of one component.
pub fn eigen<'a>(
    p: &'a mesh::Prepared,
    k: usize,
    settings: &Settings,
    progress: &Progress,
) -> Result<EigenResult<'a>> {
    let options = settings.eigen_options()?;
    let (op, operator_seconds) = single_operator(p, "eigen", settings)?;
    let t = Instant::now();
    let pairs = eigen::solve(&op, k, settings.backend, &options, progress)?;
    Ok(EigenResult {
        prepared: p,
        op,
        pairs,
        seconds: [operator_seconds, t.elapsed().as_secs_f64()],
    })
}

/// The lowest `k` pairs of every component of a prepared mesh (`--components each`).
pub fn eigen_each(
    p: &mesh::Prepared,
    k: usize,
    settings: &Settings,
    progress: &Progress,
) -> Result<field::Spectra> {
    field::Spectra::solve_k(
        &p.mesh,
        settings.mass,
        k,
        settings.backend,
        &settings.eigen_options()?,
        progress,
    )
}

/// The lowest `k` pairs of `L φ = λ M φ` for matrices given by the caller (the Python
/// `eigsh`): `L` symmetric positive semi-definite, `M` symmetric positive definite (see
/// [`LaplaceBeltrami::from_matrices`] for the checks). An `L` that turns out indefinite
/// (the factorisation of `L + σM` fails, or an eigenvalue comes out below
/// `−1e-8·max(|λ_max|, σ)`) is an error saying so.
pub fn eigsh(
    stiffness: CsrMatrix,
    mass: CsrMatrix,
    k: usize,
    settings: &Settings,
    progress: &Progress,
) -> Result<(LaplaceBeltrami, Eigenpairs)> {
    let options = settings.eigen_options()?;
    let op = LaplaceBeltrami::from_matrices(stiffness, mass)?;
    if k >= op.n() {
        return Err(Error::TooSmall(format!(
            "k = {k} must be smaller than N = {} (as for scipy's eigsh)",
            op.n()
        )));
    }
    let sigma = op.natural_shift();
    let pairs =
        eigen::solve(&op, k, settings.backend, &options, progress).map_err(|e| match e {
            Error::Numerical(m) if m.contains("Cholesky") => Error::InvalidRequest(format!(
                "L + σM (σ = {sigma:.3e}) is not positive definite: L is indefinite (or M is not \
             positive definite); adf.eigsh needs L symmetric positive semi-definite ({m})"
            )),
            other => other,
        })?;
    let scale = pairs.values.iter().fold(sigma, |m, v| m.max(v.abs()));
    if let Some(&low) = pairs.values.first()
        && low < -1e-8 * scale
    {
        return Err(Error::InvalidRequest(format!(
            "L is indefinite: it has the eigenvalue {low:.6e} < 0; adf.eigsh needs L symmetric \
             positive semi-definite"
        )));
    }
    Ok((op, pairs))
}

/// ADF fields of a prepared mesh at several t, with the spectra they came from.
pub struct FieldResult {
    /// One field per t, in the prepared mesh's numbering (NaN on components left out).
    pub fields: Vec<field::AdfField>,
    /// The spectra (one per component).
    pub spectra: field::Spectra,
    /// The summary `adf field --json` prints.
    pub summary: Value,
}

/// Per-component figures for JSON summaries (empty for a connected mesh).
pub fn components_json(spectra: &field::Spectra) -> Value {
    if spectra.parts.len() < 2 {
        return json!([]);
    }
    spectra
        .parts
        .iter()
        .map(|part| {
            json!({
                "vertices": part.component.mesh.num_vertices(),
                "faces": part.component.mesh.num_faces(),
                "area": part.op.area,
                "lambda1": part.pairs.as_ref().map(|e| e.values[1]),
                "eigenpairs": part.pairs.as_ref().map(|e| e.len()),
            })
        })
        .collect()
}

/// The spectra of a prepared mesh for the ADF down to `t_min`, one per component.
pub fn spectra(
    p: &mesh::Prepared,
    t_min: f64,
    adf_options: &AdfOptions,
    settings: &Settings,
    progress: &Progress,
) -> Result<field::Spectra> {
    field::Spectra::solve(
        &p.mesh,
        settings.mass,
        t_min,
        adf_options,
        settings.backend,
        &settings.eigen_options()?,
        progress,
    )
}

/// ADF_t for every t in `ts` (δ = `delta`) from one solve reaching the smallest t.
pub fn fields(
    p: &mesh::Prepared,
    ts: &[f64],
    delta: f64,
    settings: &Settings,
    progress: &Progress,
) -> Result<FieldResult> {
    if !(delta > 0.0 && delta < 1.0) {
        return Err(Error::InvalidRequest(format!(
            "--delta must be in (0, 1), got {delta}"
        )));
    }
    if ts.is_empty() {
        return Err(Error::InvalidRequest("give at least one t".into()));
    }
    if let Some(bad) = ts.iter().find(|t| !(**t > 0.0 && t.is_finite())) {
        return Err(Error::InvalidRequest(format!(
            "-t must be positive, got {bad}"
        )));
    }
    let adf_options = AdfOptions {
        delta,
        ..Default::default()
    };
    let t_min = ts.iter().cloned().fold(f64::INFINITY, f64::min);
    let spectra = spectra(p, t_min, &adf_options, settings, progress)?;
    let mut fields = Vec::new();
    let mut per_t = Vec::new();
    for &t in ts {
        let f = spectra.adf(t, &adf_options)?;
        // NaN marks components left out; the figures are over the others.
        let known: Vec<f64> = f.values.iter().copied().filter(|v| !v.is_nan()).collect();
        let features = field::feature_points(&p.mesh, &f.values);
        per_t.push(json!({
            "t": t,
            "eigenpairs_used": f.pairs_used,
            "cluster_extended": f.cluster_extended,
            "min": known.iter().cloned().fold(f64::INFINITY, f64::min),
            "max": known.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
            "mean": known.iter().sum::<f64>() / known.len() as f64,
            "feature_points": features,
        }));
        fields.push(f);
    }
    let main = spectra.main();
    let summary = json!({
        "vertices": p.mesh.num_vertices(),
        "faces": p.mesh.num_faces(),
        "input": input_json(p),
        "eigenpairs_computed": spectra.eigenpairs(),
        "lambda1": main.values[1],
        "max_relative_residual": spectra.max_residual(),
        "backend": main.stats.backend,
        "delta": delta,
        "mollified_faces": spectra.parts.iter().map(|x| x.op.mollified_faces).sum::<usize>(),
        "components": components_json(&spectra),
        "left_out": spectra.notes,
        "fields": per_t,
        "seconds": { "operator": spectra.operator_seconds, "solve": spectra.solve_seconds },
    });
    Ok(FieldResult {
        fields,
        spectra,
        summary,
    })
}

/// A skeleton and segmentation of a prepared mesh.
pub struct SkeletonResult<'a> {
    /// The mesh and the way back to the input's numbering.
    pub prepared: &'a mesh::Prepared,
    /// Skeleton and segmentation in the prepared mesh's numbering.
    pub analysis: Analysis,
    /// The spectra they came from.
    pub spectra: field::Spectra,
    /// ADF at the coarsest t (what pictures show under the skeleton).
    pub coarse_adf: Vec<f64>,
    /// That t.
    pub coarse_t: f64,
    /// The summary `adf skeleton --json` and `adf segment --json` print.
    pub summary: Value,
}

impl SkeletonResult<'_> {
    /// The skeleton with its vertex lists in the input's numbering.
    pub fn skeleton_in_input_numbering(&self) -> skeleton::Skeleton {
        let mut s = self.analysis.skeleton.clone();
        let origin = &self.prepared.vertex_origin;
        let map = |v: &mut Vec<u32>| {
            let mut m: Vec<u32> = v.iter().map(|&x| origin[x as usize]).collect();
            m.sort_unstable();
            m.dedup();
            *v = m;
        };
        s.nodes.iter_mut().for_each(|n| map(&mut n.vertices));
        s.bones.iter_mut().for_each(|b| map(&mut b.vertices));
        s
    }

    /// One label per input face; faces that were dropped get one extra label of their own.
    pub fn face_labels_in_input_numbering(&self) -> Vec<u32> {
        self.prepared
            .face_labels_to_input(&self.analysis.face_labels, self.analysis.segments as u32)
    }

    /// Segment of each input vertex: the label most of its faces carry (ties: the smaller
    /// label); `u32::MAX` for vertices no kept face uses.
    pub fn vertex_labels_in_input_numbering(&self) -> Vec<u32> {
        let p = self.prepared;
        let mut out = vec![u32::MAX; p.input_vertices];
        let labels =
            crate::skeleton::segment_boundaries::vertex_labels(&p.mesh, &self.analysis.face_labels);
        for (v, l) in labels.into_iter().enumerate() {
            if l != u32::MAX {
                out[p.vertex_origin[v] as usize] = l;
            }
        }
        out
    }
}

/// The skeleton and segmentation of §5 for a prepared mesh (closed manifold).
pub fn skeleton<'a>(
    p: &'a mesh::Prepared,
    options: &SkeletonOptions,
    settings: &Settings,
    progress: &Progress,
) -> Result<SkeletonResult<'a>> {
    let start = Instant::now();
    let spectra = spectra(
        p,
        options.t_min(),
        &AdfOptions::default(),
        settings,
        progress,
    )?;
    let t1 = Instant::now();
    let analysis =
        skeleton::skeletonize_spectra(&p.mesh, &spectra, options, &AdfOptions::default())?;
    let s = &analysis.skeleton;
    let summary = json!({
        "vertices": p.mesh.num_vertices(),
        "faces": p.mesh.num_faces(),
        "input": input_json(p),
        "backend": spectra.main().stats.backend,
        "eigenpairs": spectra.eigenpairs(),
        "components": components_json(&spectra),
        "left_out": spectra.notes.iter().chain(&analysis.left_out).collect::<Vec<_>>(),
        "levels": s.levels,
        "epsilons": s.epsilons,
        "kappa": options.kappa,
        "nodes": { "joint": s.count(NodeKind::Joint), "improvement": s.count(NodeKind::Improvement), "tip": s.count(NodeKind::Tip) },
        "bones": s.bones.len(),
        "bones_per_level": analysis.bones_per_level,
        "loops": s.loops(),
        "segments": analysis.segments,
        "seconds": { "operator": spectra.operator_seconds, "eigen": spectra.solve_seconds, "skeleton": t1.elapsed().as_secs_f64(), "total": start.elapsed().as_secs_f64() },
    });
    let coarse_adf = spectra.adf(options.t, &AdfOptions::default())?.values;
    Ok(SkeletonResult {
        prepared: p,
        analysis,
        spectra,
        coarse_adf,
        coarse_t: options.t,
        summary,
    })
}

/// Renders `colouring` in the given options, or a 2×2 sheet of the front, side, back and
/// top views with `grid`.
pub fn picture(
    renderer: &crate::render::Renderer,
    mesh: &TriMesh,
    colouring: &crate::render::Colouring,
    skeleton: Option<&skeleton::Skeleton>,
    options: &crate::render::RenderOptions,
    grid: bool,
) -> Result<crate::render::Image> {
    if !grid {
        return renderer.render(mesh, colouring, skeleton, options);
    }
    let mut views = Vec::new();
    for v in ["front", "side", "back", "top"] {
        let mut ov = options.clone();
        ov.set_view(v)?;
        views.push(renderer.render(mesh, colouring, skeleton, &ov)?);
    }
    Ok(crate::render::Image::grid(&views, 2))
}

/// The ADF at each t as panels of a sheet (side by side, each titled "ADF, t = …").
pub fn adf_panels(fields: &[field::AdfField]) -> Vec<crate::render::Panel> {
    fields
        .iter()
        .map(|f| crate::render::Panel {
            colouring: crate::render::Colouring::Field(f.values.clone()),
            label: Some(crate::render::adf_label(f.t)),
        })
        .collect()
}

/// Columns of a sheet of `n` panels: one row up to 4, then rows of 4.
pub fn sheet_columns(n: usize) -> usize {
    n.clamp(1, 4)
}

/// Face labels for a prepared mesh from labels given per input face (as `adf segment`
/// writes them) or per kept face.
pub fn face_labels_for_prepared(
    p: &mesh::Prepared,
    labels: Vec<u32>,
    what: &str,
) -> Result<Vec<u32>> {
    let kept = p.mesh.num_faces();
    if labels.len() == kept {
        return Ok(labels);
    }
    if labels.len() == p.input_faces {
        return Ok(p.face_origin.iter().map(|&f| labels[f as usize]).collect());
    }
    Err(Error::InvalidRequest(format!(
        "{what}: {} labels for {} faces",
        labels.len(),
        kept
    )))
}

/// Geodesic distances (heat method) on a prepared mesh from input vertices, in the input's
/// numbering (NaN for a vertex left out): one column, the distance to the nearest source, or
/// one per source with `each`.
pub fn geodesic(p: &mesh::Prepared, from: &[usize], each: bool) -> Result<Vec<Vec<f64>>> {
    let to_prepared = crate::correspondence::input_to_prepared(p);
    let sources: Vec<u32> = from
        .iter()
        .map(|&i| {
            to_prepared.get(i).copied().flatten().ok_or_else(|| {
                Error::InvalidRequest(if i >= p.input_vertices {
                    format!(
                        "source vertex {i} does not exist: the mesh has {} vertices (0 to {})",
                        p.input_vertices,
                        p.input_vertices.saturating_sub(1)
                    )
                } else {
                    format!(
                        "source vertex {i} is not part of the analysed mesh (unreferenced or in a dropped component)"
                    )
                })
            })
        })
        .collect::<Result<_>>()?;
    let g = crate::geodesic::HeatGeodesics::new(&p.mesh)?;
    Ok(if each {
        columns_to_input(p, &g.distances_from_each(&sources)?)
    } else {
        vec![p.vertex_values_to_input(&g.distances(&sources)?, f64::NAN)]
    })
}

/// A match between two prepared meshes, its maps in the input files' numbering.
pub struct MatchResult {
    /// Target input vertex → source input vertex (−1: left out of the analysis).
    pub p2p: Vec<i64>,
    /// Source input vertex → target input vertex (empty unless asked for).
    pub p2p_reverse: Vec<i64>,
    /// The functional map (target coefficients = C · source coefficients).
    pub fmap: faer::Mat<f64>,
    /// The map between the prepared meshes (for pictures).
    pub prepared_p2p: Vec<u32>,
    /// The summary.
    pub details: crate::correspondence::MatchDetails,
}

/// The match options for these settings (backend and solver options; the rest default).
pub fn match_options(settings: &Settings) -> Result<crate::correspondence::MatchOptions> {
    Ok(crate::correspondence::MatchOptions {
        backend: settings.backend,
        eigen: settings.eigen_options()?,
        ..Default::default()
    })
}

/// Matches two prepared meshes, both sides computed side by side
/// ([`crate::correspondence::Shape::many`]).
pub fn match_pair(
    source_prepared: &mesh::Prepared,
    target_prepared: &mesh::Prepared,
    options: &crate::correspondence::MatchOptions,
    progress: &Progress,
) -> Result<MatchResult> {
    let mut shapes = crate::correspondence::Shape::many(
        &[&source_prepared.mesh, &target_prepared.mesh],
        options,
        progress,
    )
    .into_iter();
    let (source, target) = (shapes.next().expect("two")?, shapes.next().expect("two")?);
    match_prepared(
        source_prepared,
        &source,
        target_prepared,
        &target,
        options,
        progress,
    )
}

/// Matches a prepared target to a source, both sides already computed
/// ([`crate::correspondence::Shape`]).
pub fn match_prepared(
    source_prepared: &mesh::Prepared,
    source: &crate::correspondence::Shape,
    target_prepared: &mesh::Prepared,
    target: &crate::correspondence::Shape,
    options: &crate::correspondence::MatchOptions,
    progress: &Progress,
) -> Result<MatchResult> {
    use crate::correspondence::{map_to_input, match_shapes};
    let m = match_shapes(source, target, options, progress)?;
    Ok(MatchResult {
        p2p: map_to_input(&m.p2p, source_prepared, target_prepared),
        p2p_reverse: if m.p2p_reverse.is_empty() {
            Vec::new()
        } else {
            map_to_input(&m.p2p_reverse, target_prepared, source_prepared)
        },
        fmap: m.fmap,
        prepared_p2p: m.p2p,
        details: m.details,
    })
}

/// Pointwise descriptors of a prepared mesh in the input's numbering (N_input × count, NaN
/// rows for dropped vertices), from its lowest `k` eigenpairs.
pub fn descriptors(
    p: &mesh::Prepared,
    kind: crate::correspondence::descriptors::DescriptorKind,
    count: usize,
    k: usize,
    settings: &Settings,
    progress: &Progress,
) -> Result<Vec<Vec<f64>>> {
    let op = crate::operator::LaplaceBeltrami::new(&p.mesh, crate::operator::MassKind::Lumped)?;
    let pairs = crate::eigen::solve(
        &op,
        k,
        settings.backend,
        &settings.eigen_options()?,
        progress,
    )?;
    let d = crate::correspondence::descriptors::descriptors(
        &pairs.values,
        pairs.vectors.as_ref(),
        op.area,
        kind,
        count,
    )?;
    Ok(columns_to_input(p, &d))
}

/// Each column of a per-vertex matrix of the prepared mesh, in the input's numbering (NaN for
/// a vertex left out).
fn columns_to_input(p: &mesh::Prepared, m: &faer::Mat<f64>) -> Vec<Vec<f64>> {
    (0..m.ncols())
        .map(|j| p.vertex_values_to_input(&m.col(j).iter().copied().collect::<Vec<_>>(), f64::NAN))
        .collect()
}

/// Scores a map given in the input files' numbering (`map[j]`: the source input vertex of
/// target vertex j, −1 unmapped; `truth` likewise, None: the identity) on the prepared source:
/// entries are checked against the source's input vertices (the message names the entry),
/// then moved to the prepared mesh (−1 where preparation dropped the vertex).
pub fn score_map(
    source: &mesh::Prepared,
    map: &[i64],
    truth: Option<&[i64]>,
) -> Result<crate::correspondence::score::MapScore> {
    let to_prepared = crate::correspondence::input_to_prepared(source);
    let convert = |what: &str, values: &[i64]| -> Result<Vec<i64>> {
        values
            .iter()
            .enumerate()
            .map(|(j, &s)| match s {
                -1 => Ok(-1),
                s if s >= 0 && (s as usize) < to_prepared.len() => {
                    Ok(to_prepared[s as usize].map_or(-1, |v| v as i64))
                }
                s => Err(Error::InvalidRequest(format!(
                    "{what} entry {j} is {s}, not a vertex of the source (0 to {}, or −1)",
                    to_prepared.len().saturating_sub(1)
                ))),
            })
            .collect()
    };
    let map = convert("map", map)?;
    let truth = truth.map(|t| convert("truth", t)).transpose()?;
    if truth.is_none() && map.len() > source.input_vertices {
        return Err(Error::InvalidRequest(format!(
            "without a truth the map is compared with the identity, but it has {} entries for a source of {} vertices",
            map.len(),
            source.input_vertices
        )));
    }
    // The identity in the input's numbering, moved to the prepared mesh like the map.
    let identity;
    let truth = match truth {
        Some(t) => Some(t),
        None if source.vertex_origin.len() == source.input_vertices
            && source
                .vertex_origin
                .iter()
                .enumerate()
                .all(|(v, &o)| o as usize == v) =>
        {
            None
        }
        None => {
            identity = convert("truth", &(0..map.len() as i64).collect::<Vec<_>>())?;
            Some(identity)
        }
    };
    crate::correspondence::score::score_map(&source.mesh, &map, truth.as_deref())
}
