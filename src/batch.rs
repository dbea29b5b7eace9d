//! Work at scale: the pipeline over many meshes, resumable and shardable, without a scheduler
//! of its own (Slurm job arrays, GNU parallel or Ray hand out the shards).
//!
//! Each mesh gets a folder `OUT/<name>/` (name = file stem, made unique over the whole list
//! by appending the list index when stems repeat, so every shard agrees). Its `done.json` is
//! written last, atomically, so a mesh whose folder has one — for the same steps and the same
//! input size and modification time — is complete and skipped; one without is redone (every
//! output is itself atomic). One JSON line per processed mesh is appended to `OUT/log.jsonl`
//! (status `ok`, `skipped` or `error` with the message, timings, key figures). A failing mesh
//! never stops the others. `--shard I/N` takes the meshes whose list index is `I−1 mod N`.
//!
//! Memory: one mesh per job at a time; the jobs' solves record what they plan for in one
//! [`crate::eigen::MemoryLedger`] of the room the batch started with (the machine's, the
//! control group's or `--memory-limit`'s), each plans for what the others leave, and one that
//! does not fit beside them waits for one to end: refused only where it would be alone;
//! threads: each job's solver gets `--threads` or, when that is 0 (all), `max(1, cores / jobs)`.
//!
//! ```
//! use adf::batch::{self, BatchOptions, Step};
//! let dir = std::env::temp_dir().join(format!("adf-doc-batch-{}", std::process::id()));
//! std::fs::create_dir_all(&dir).unwrap();
//! let mesh = dir.join("sphere.obj");
//! adf::output::write_obj(&mesh, &adf::mesh::icosphere(2)).unwrap();
//! let options = BatchOptions {
//!     out: dir.join("out"),
//!     steps: vec![Step::Field, Step::Segment],
//!     ts: vec![1.0],
//!     skeleton: Default::default(),
//!     backend: adf::eigen::Backend::Cpu,
//!     eigen: Default::default(),
//!     jobs: 1,
//!     shard: (1, 1),
//!     components: Default::default(),
//!     repair: false,
//! };
//! let bar = indicatif::ProgressBar::hidden();
//! assert_eq!(batch::run(&[mesh.clone()], &options, &bar).unwrap().ok, 1);
//! assert_eq!(batch::run(&[mesh], &options, &bar).unwrap().skipped, 1); // resumable
//! std::fs::remove_dir_all(&dir).unwrap();
//! ```

use crate::eigen::{Backend, EigenOptions};
use crate::error::{Error, Result};
use crate::field::{self, AdfOptions};
use crate::operator::MassKind;
use crate::progress::Progress;
use crate::skeleton::{self, NodeKind, SkeletonOptions};
use serde_json::{Value, json};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

/// A pipeline step of a batch.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Step {
    /// `adf.npy`: ADF_t per vertex (N×T for several t).
    Field,
    /// `skeleton.json`, `skeleton.obj`.
    Skeleton,
    /// `segments.seg`.
    Segment,
    /// `adf.png` (and `segments.png` with segment).
    Render,
}

impl Step {
    /// Parses `field,skeleton,segment,render`.
    pub fn parse_list(s: &str) -> Result<Vec<Step>> {
        let mut out = Vec::new();
        for part in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            out.push(match part {
                "field" => Step::Field,
                "skeleton" => Step::Skeleton,
                "segment" => Step::Segment,
                "render" => Step::Render,
                other => {
                    return Err(Error::InvalidRequest(format!(
                        "unknown step {other:?} (steps: field, skeleton, segment, render)"
                    )));
                }
            });
        }
        out.sort();
        out.dedup();
        if out.is_empty() {
            return Err(Error::InvalidRequest("--steps is empty".into()));
        }
        Ok(out)
    }

    fn name(self) -> &'static str {
        match self {
            Step::Field => "field",
            Step::Skeleton => "skeleton",
            Step::Segment => "segment",
            Step::Render => "render",
        }
    }
}

/// Settings of a batch.
#[derive(Clone, Debug)]
pub struct BatchOptions {
    /// Output folder.
    pub out: PathBuf,
    /// Steps per mesh.
    pub steps: Vec<Step>,
    /// ADF scales for the field step.
    pub ts: Vec<f64>,
    /// Skeleton settings.
    pub skeleton: SkeletonOptions,
    /// Eigen backend.
    pub backend: Backend,
    /// Solver settings (threads are set per job).
    pub eigen: EigenOptions,
    /// Meshes processed at once.
    pub jobs: usize,
    /// `(I, N)`: this run takes list indices ≡ I−1 (mod N).
    pub shard: (usize, usize),
    /// Several components: keep the largest, analyse each, or fail the mesh.
    pub components: crate::mesh::Components,
    /// Split non-manifold spots (see [`crate::mesh::Prepared`]).
    pub repair: bool,
}

/// What a batch did.
#[derive(Clone, Debug, Default)]
pub struct BatchSummary {
    /// Meshes in this shard.
    pub assigned: usize,
    /// Completed now.
    pub ok: usize,
    /// Already complete.
    pub skipped: usize,
    /// Failed.
    pub failed: usize,
}

/// Parses `I/N` (1-based).
pub fn parse_shard(s: &str) -> Result<(usize, usize)> {
    let bad = || Error::InvalidRequest(format!("--shard must be I/N with 1 ≤ I ≤ N, got {s:?}"));
    let (i, n) = s.split_once('/').ok_or_else(bad)?;
    let (i, n): (usize, usize) = (
        i.trim().parse().map_err(|_| bad())?,
        n.trim().parse().map_err(|_| bad())?,
    );
    if n == 0 || i == 0 || i > n {
        return Err(bad());
    }
    Ok((i, n))
}

/// Reads a list file: one mesh path per line, `#` comments and blank lines ignored; relative
/// paths are relative to the list's folder.
pub fn read_list(path: &Path) -> Result<Vec<PathBuf>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let base = path.parent().unwrap_or(Path::new("."));
    Ok(text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .map(|l| {
            let p = PathBuf::from(l);
            if p.is_absolute() { p } else { base.join(p) }
        })
        .collect())
}

/// Output folder names for a list: stems, made unique by the list index.
pub fn folder_names(meshes: &[PathBuf]) -> Vec<String> {
    let stems: Vec<String> = meshes
        .iter()
        .map(|m| {
            m.file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "mesh".into())
        })
        .collect();
    stems
        .iter()
        .enumerate()
        .map(|(i, s)| {
            if stems.iter().filter(|t| *t == s).count() > 1 {
                format!("{s}-{i}")
            } else {
                s.clone()
            }
        })
        .collect()
}

fn input_stamp(path: &Path) -> Option<(u64, u128)> {
    let m = std::fs::metadata(path).ok()?;
    let mtime = m
        .modified()
        .ok()?
        .duration_since(std::time::UNIX_EPOCH)
        .ok()?
        .as_nanos();
    Some((m.len(), mtime))
}

fn is_complete(dir: &Path, mesh: &Path, steps: &[Step]) -> bool {
    let Ok(text) = std::fs::read_to_string(dir.join("done.json")) else {
        return false;
    };
    let Ok(v) = serde_json::from_str::<Value>(&text) else {
        return false;
    };
    let stamp = input_stamp(mesh);
    let done_steps: Vec<&str> = v["steps"]
        .as_array()
        .map(|a| a.iter().filter_map(|s| s.as_str()).collect())
        .unwrap_or_default();
    stamp.is_some()
        && v["input_bytes"].as_u64() == stamp.map(|s| s.0)
        && v["input_mtime_ns"].as_str() == stamp.map(|s| s.1.to_string()).as_deref()
        && steps.iter().all(|s| done_steps.contains(&s.name()))
}

/// Runs the pipeline for one mesh into `dir`; returns key figures for the log.
fn process(
    mesh_path: &Path,
    dir: &Path,
    o: &BatchOptions,
    threads: usize,
    renderer: &mut Option<crate::render::Renderer>,
) -> Result<Value> {
    let t0 = Instant::now();
    std::fs::create_dir_all(dir).map_err(|e| Error::write(dir, e))?;
    let input = crate::mesh::load(mesh_path)?.prepare(o.components, o.repair)?;
    let mesh = &input.mesh;
    let wants = |s: Step| o.steps.contains(&s);
    let needs_skeleton = wants(Step::Skeleton) || wants(Step::Segment);
    let mut t_min = o.ts.iter().cloned().fold(f64::INFINITY, f64::min);
    if needs_skeleton {
        t_min = t_min.min(o.skeleton.t_min());
    }
    if wants(Step::Render) && !wants(Step::Field) {
        t_min = t_min.min(o.ts[0]);
    }
    let eigen = EigenOptions {
        threads,
        ..o.eigen.clone()
    };
    let spectra = field::Spectra::solve(
        mesh,
        MassKind::Lumped,
        t_min,
        &AdfOptions::default(),
        o.backend,
        &eigen,
        &Progress::hidden(),
    )?;
    let solve_seconds = t0.elapsed().as_secs_f64();
    let mut figures = json!({
        "input_changes": input.notes,
        "left_out": spectra.notes,
        "vertices": mesh.num_vertices(),
        "faces": mesh.num_faces(),
        "components": spectra.parts.len(),
        "lambda1": spectra.lambda1s(),
        "eigenpairs": spectra.eigenpairs(),
        "max_relative_residual": spectra.max_residual(),
        "basis_size": spectra.basis_size(),
        "peak_rss_bytes": crate::pipeline::peak_rss_bytes(),
    });
    let fields: Vec<field::AdfField> =
        o.ts.iter()
            .map(|&t| spectra.adf(t, &AdfOptions::default()))
            .collect::<Result<_>>()?;
    if wants(Step::Field) {
        // The input's vertex numbering (NaN where a vertex was dropped), as the CLI writes.
        let n = input.input_vertices;
        let mapped: Vec<Vec<f64>> = fields
            .iter()
            .map(|f| input.vertex_values_to_input(&f.values, f64::NAN))
            .collect();
        let c = mapped.len();
        if c == 1 {
            crate::output::write_npy(&dir.join("adf.npy"), &[n], |i| mapped[0][i])?;
        } else {
            crate::output::write_npy(&dir.join("adf.npy"), &[n, c], |i| mapped[i % c][i / c])?;
        }
    }
    let analysis = if needs_skeleton {
        let a = skeleton::skeletonize_spectra(mesh, &spectra, &o.skeleton, &AdfOptions::default())?;
        let s = &a.skeleton;
        figures["skeleton"] = json!({
            "joints": s.count(NodeKind::Joint),
            "improvement": s.count(NodeKind::Improvement),
            "tips": s.count(NodeKind::Tip),
            "bones": s.bones.len(),
            "loops": s.loops(),
            "segments": a.segments,
        });
        if wants(Step::Skeleton) {
            crate::output::write_skeleton_json(&dir.join("skeleton.json"), s)?;
            crate::output::write_skeleton_obj(&dir.join("skeleton.obj"), s)?;
        }
        if wants(Step::Segment) {
            let extra = a.segments as u32;
            crate::output::write_seg(
                &dir.join("segments.seg"),
                &input.face_labels_to_input(&a.face_labels, extra),
            )?;
        }
        Some(a)
    } else {
        None
    };
    if wants(Step::Render) {
        use crate::render::{self, Colouring, RenderOptions, Renderer};
        if renderer.is_none() {
            *renderer = Some(Renderer::new(
                render::RendererKind::Auto,
                o.eigen.adapter.clone(),
            )?);
        }
        let r = renderer.as_ref().unwrap();
        let skel = analysis.as_ref().map(|a| &a.skeleton);
        let ro = RenderOptions {
            label: Some(render::adf_label(fields[0].t)),
            ..Default::default()
        };
        let img = r.render(mesh, &Colouring::Field(fields[0].values.clone()), skel, &ro)?;
        let ro = RenderOptions { label: None, ..ro };
        render::write_png(&dir.join("adf.png"), &img)?;
        if let (Some(a), true) = (&analysis, wants(Step::Segment)) {
            let img = r.render(mesh, &Colouring::Segments(a.face_labels.clone()), skel, &ro)?;
            render::write_png(&dir.join("segments.png"), &img)?;
        }
    }
    figures["seconds"] = json!({ "eigen": solve_seconds, "total": t0.elapsed().as_secs_f64() });
    Ok(figures)
}

/// Runs a batch: the shard's meshes, `jobs` at a time; `progress` gets one step per mesh.
pub fn run(
    meshes: &[PathBuf],
    o: &BatchOptions,
    bar: &indicatif::ProgressBar,
) -> Result<BatchSummary> {
    if o.steps.is_empty() || o.ts.is_empty() {
        return Err(Error::InvalidRequest(
            "nothing to do (no steps or no t)".into(),
        ));
    }
    std::fs::create_dir_all(&o.out).map_err(|e| Error::write(&o.out, e))?;
    let names = folder_names(meshes);
    let (i, n) = o.shard;
    let mine: Vec<usize> = (0..meshes.len()).filter(|k| k % n == i - 1).collect();
    let log_path = o.out.join("log.jsonl");
    let log = Mutex::new(
        std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&log_path)
            .map_err(|e| Error::write(&log_path, e))?,
    );
    let jobs = o.jobs.max(1).min(mine.len().max(1));
    let threads = if o.eigen.threads > 0 {
        o.eigen.threads
    } else {
        (crate::eigen::available_cores() / jobs).max(1)
    };
    // Jobs at once record what their solves planned for, so that each plans for the room
    // the others leave (and waits for one to end rather than failing).
    let ledger = (jobs > 1).then(crate::eigen::MemoryLedger::new).flatten();
    let job_ids = AtomicUsize::new(0);
    let next = AtomicUsize::new(0);
    let summary = Mutex::new(BatchSummary {
        assigned: mine.len(),
        ..Default::default()
    });
    bar.set_length(mine.len() as u64);
    let steps: Vec<&str> = o.steps.iter().map(|s| s.name()).collect();
    std::thread::scope(|scope| {
        for _ in 0..jobs {
            scope.spawn(|| {
                let job = job_ids.fetch_add(1, Ordering::SeqCst);
                // One render device per job, opened at its first picture.
                let mut renderer: Option<crate::render::Renderer> = None;
                loop {
                    let k = next.fetch_add(1, Ordering::SeqCst);
                    let Some(&idx) = mine.get(k) else { break };
                    let mesh = &meshes[idx];
                    let dir = o.out.join(&names[idx]);
                    let line = if is_complete(&dir, mesh, &o.steps) {
                        summary.lock().unwrap().skipped += 1;
                        json!({ "mesh": mesh.display().to_string(), "index": idx, "status": "skipped" })
                    } else {
                        let _ = std::fs::remove_file(dir.join("done.json"));
                        // A panic inside one mesh's pipeline is that mesh's error, not the batch's.
                        let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                            // What its solve planned for is held until the mesh is done.
                            crate::eigen::with_memory_ledger(ledger.as_ref(), job, || {
                                process(mesh, &dir, o, threads, &mut renderer)
                            })
                        }))
                        .unwrap_or_else(|p| {
                            let what = p
                                .downcast_ref::<String>()
                                .cloned()
                                .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                                .unwrap_or_else(|| "unknown".into());
                            Err(Error::Numerical(format!(
                                "{}: internal error (panic: {what}); please report it",
                                mesh.display()
                            )))
                        });
                        if result.is_err() {
                            // A device that failed (or was lost) is not reused.
                            renderer = None;
                        }
                        match result {
                            Ok(figures) => {
                                let stamp = input_stamp(mesh).unwrap_or((0, 0));
                                let done = json!({
                                    "mesh": mesh.display().to_string(),
                                    "steps": steps,
                                    "input_bytes": stamp.0,
                                    "input_mtime_ns": stamp.1.to_string(),
                                    "figures": figures,
                                });
                                let written = crate::output::write_atomic(&dir.join("done.json"), |w| {
                                    serde_json::to_writer_pretty(&mut *w, &done).map_err(std::io::Error::other)
                                });
                                match written {
                                    Ok(()) => {
                                        summary.lock().unwrap().ok += 1;
                                        json!({ "mesh": mesh.display().to_string(), "index": idx, "status": "ok", "folder": names[idx], "figures": figures })
                                    }
                                    Err(e) => {
                                        summary.lock().unwrap().failed += 1;
                                        json!({ "mesh": mesh.display().to_string(), "index": idx, "status": "error", "error": e.to_string() })
                                    }
                                }
                            }
                            Err(e) => {
                                summary.lock().unwrap().failed += 1;
                                json!({ "mesh": mesh.display().to_string(), "index": idx, "status": "error", "error": e.to_string(), "exit_code": e.exit_code() })
                            }
                        }
                    };
                    {
                        let mut f = log.lock().unwrap();
                        // One write per line: lines from concurrent shards do not interleave.
                        let _ = f.write_all(format!("{line}\n").as_bytes());
                        let _ = f.flush();
                    }
                    bar.inc(1);
                }
            });
        }
    });
    Ok(summary.into_inner().unwrap())
}
