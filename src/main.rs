//! The `adf` command line: a thin layer over the library.

use adf::eigen::{self, Backend, EigenOptions, Eigenpairs};
use adf::error::{Error, Result};
use adf::field::{self, AdfOptions};
use adf::mesh::{self, TriMesh};
use adf::operator::{LaplaceBeltrami, MassKind};
use adf::output;
use adf::progress::Progress;
use adf::render;
use adf::skeleton::{self, Analysis, NodeKind, SkeletonOptions};
use clap::{Args, Parser, Subcommand, ValueEnum};
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(Parser)]
#[command(
    name = "adf",
    version,
    about = "Spectral shape analysis with the Auto Diffusion Function"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Report a mesh's size, topology and defects.
    Info {
        /// Mesh file (.obj, .off, .ply).
        mesh: PathBuf,
        #[command(flatten)]
        common: Common,
    },
    /// Compute the lowest k eigenpairs of L φ = λ M φ.
    Eigen {
        /// Mesh file (.obj, .off, .ply).
        mesh: PathBuf,
        /// Number of eigenpairs, λ₀ ≈ 0 included.
        #[arg(short)]
        k: usize,
        /// Folder for evals.npy (k) and evecs.npy (N×k, column j = φ_j).
        #[arg(long)]
        out: Option<PathBuf>,
        #[command(flatten)]
        solver: SolverArgs,
        #[command(flatten)]
        common: Common,
    },
    /// Compute ADF_t for one or more t.
    Field {
        /// Mesh file (.obj, .off, .ply).
        mesh: PathBuf,
        /// Scale parameter t (repeat for several).
        #[arg(short, required = true, allow_negative_numbers = true)]
        t: Vec<f64>,
        /// Smallest eigenpair weight exp(−tλ_i/λ₁) summed.
        #[arg(long, default_value_t = AdfOptions::default().delta)]
        delta: f64,
        /// Output: FILE.npy (N or N×T, f64) or FILE.ply (mesh with one property per t).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Also render the first t's ADF to this PNG.
        #[arg(long)]
        png: Option<PathBuf>,
        #[command(flatten)]
        solver: SolverArgs,
        #[command(flatten)]
        common: Common,
    },
    /// Skeleton from the ADF's Reeb graphs at t, t/2, … (paper §5).
    Skeleton {
        /// Mesh file (.obj, .off, .ply); a closed manifold.
        mesh: PathBuf,
        #[command(flatten)]
        skel: SkeletonArgs,
        /// Skeleton JSON (nodes, bones, levels).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Skeleton as OBJ polylines.
        #[arg(long)]
        obj: Option<PathBuf>,
        /// Also render the skeleton over ADF_t to this PNG.
        #[arg(long)]
        png: Option<PathBuf>,
        #[command(flatten)]
        solver: SolverArgs,
        #[command(flatten)]
        common: Common,
    },
    /// Segmentation from the skeleton (paper §5.5): one label per face.
    Segment {
        /// Mesh file (.obj, .off, .ply); a closed manifold.
        mesh: PathBuf,
        #[command(flatten)]
        skel: SkeletonArgs,
        /// Labels in the Princeton benchmark's .seg format (line i = face i).
        #[arg(long)]
        out: Option<PathBuf>,
        /// The mesh with a per-face segment label and colour (PLY).
        #[arg(long)]
        ply: Option<PathBuf>,
        /// Also render the segmentation (with the skeleton) to this PNG.
        #[arg(long)]
        png: Option<PathBuf>,
        #[command(flatten)]
        solver: SolverArgs,
        #[command(flatten)]
        common: Common,
    },
    /// Score a segmentation against reference segmentations (Rand index, Hamming, GCE, LCE).
    Evaluate {
        /// Our labels (.seg).
        #[arg(long)]
        seg: PathBuf,
        /// Reference .seg files, or folders of them (averaged).
        #[arg(long, required = true, num_args = 1..)]
        truth: Vec<PathBuf>,
        #[command(flatten)]
        common: Common,
    },
    /// Run the pipeline over many meshes: resumable, shardable, one folder per mesh.
    Batch {
        /// Meshes (or use --list).
        meshes: Vec<PathBuf>,
        /// File with one mesh path per line (# comments; relative to the list's folder).
        #[arg(long)]
        list: Option<PathBuf>,
        /// Output folder: OUT/<mesh name>/…, OUT/log.jsonl.
        #[arg(long)]
        out: PathBuf,
        /// Steps: field, skeleton, segment, render (comma-separated).
        #[arg(long, default_value = "field,skeleton,segment")]
        steps: String,
        #[command(flatten)]
        skel: SkeletonArgs,
        /// Meshes processed at once (each solve then gets cores / jobs threads).
        #[arg(long, default_value_t = 1)]
        jobs: usize,
        /// Take a deterministic 1/N of the list: I/N (1-based), e.g. $SLURM_ARRAY_TASK_ID/N.
        #[arg(long, default_value = "1/1")]
        shard: String,
        #[command(flatten)]
        solver: SolverArgs,
        #[command(flatten)]
        common: Common,
    },
    /// Render a picture (PNG): the ADF, an eigenvector or a segmentation, with the skeleton.
    Render {
        /// Mesh file (.obj, .off, .ply).
        mesh: PathBuf,
        /// Scale t of the ADF shown (when neither --eigenvector nor --segments is given).
        #[arg(short, default_value_t = 1.0)]
        t: f64,
        /// Show eigenvector φ_I (blue–white–red) instead of the ADF.
        #[arg(long)]
        eigenvector: Option<usize>,
        /// Show a segmentation (.seg, one label per face).
        #[arg(long)]
        segments: Option<PathBuf>,
        /// Draw a skeleton (skel.json from `adf skeleton`).
        #[arg(long)]
        skeleton: Option<PathBuf>,
        #[command(flatten)]
        picture: PictureArgs,
        /// Output PNG.
        #[arg(long)]
        out: PathBuf,
        #[command(flatten)]
        solver: SolverArgs,
        #[command(flatten)]
        common: Common,
    },
    /// Run the whole pipeline on the shipped demo mesh (Keenan Crane's spot).
    Demo {
        /// Output folder.
        #[arg(long, default_value = "adf-demo")]
        out: PathBuf,
        #[command(flatten)]
        common: Common,
    },
    /// Write a generated mesh (for tests and benchmarks) as OBJ.
    Generate {
        /// Which shape.
        shape: Shape,
        /// Icosphere subdivision level / grid cells per side / torus segments.
        #[arg(long, default_value_t = 5)]
        level: usize,
        /// Output file (.obj).
        #[arg(long)]
        out: PathBuf,
    },
}

#[derive(Args, Clone)]
struct PictureArgs {
    /// Iso-curves of the field.
    #[arg(long, default_value_t = 10)]
    isolines: u32,
    /// front, side, back, top, or AZ,EL in degrees.
    #[arg(long, default_value = "front")]
    view: String,
    /// Picture size WxH in pixels.
    #[arg(long, default_value = "800x600")]
    size: String,
    /// A 2×2 contact sheet of the front, side, back and top views.
    #[arg(long)]
    grid: bool,
}

impl PictureArgs {
    fn options(&self, adapter: Option<String>) -> Result<render::RenderOptions> {
        let bad = || Error::InvalidRequest(format!("--size must be WxH, got {:?}", self.size));
        let (w, h) = self.size.split_once(['x', 'X']).ok_or_else(bad)?;
        let mut o = render::RenderOptions {
            width: w.trim().parse().map_err(|_| bad())?,
            height: h.trim().parse().map_err(|_| bad())?,
            isolines: self.isolines,
            adapter,
            ..Default::default()
        };
        o.set_view(&self.view)?;
        Ok(o)
    }

    fn render(
        &self,
        mesh: &TriMesh,
        colouring: &render::Colouring,
        skeleton: Option<&skeleton::Skeleton>,
        adapter: Option<String>,
        out: &Path,
    ) -> Result<()> {
        let o = self.options(adapter)?;
        let renderer = render::Renderer::new(o.adapter.clone())?;
        let image = if self.grid {
            let mut views = Vec::new();
            for v in ["front", "side", "back", "top"] {
                let mut ov = o.clone();
                ov.set_view(v)?;
                views.push(renderer.render(mesh, colouring, skeleton, &ov)?);
            }
            render::Image::grid(&views, 2)
        } else {
            renderer.render(mesh, colouring, skeleton, &o)?
        };
        render::write_png(out, &image)
    }
}

#[derive(Args, Clone)]
struct SkeletonArgs {
    /// Coarsest scale t.
    #[arg(short, default_value_t = SkeletonOptions::default().t)]
    t: f64,
    /// ε = κμ, the joint threshold.
    #[arg(long, default_value_t = SkeletonOptions::default().kappa)]
    kappa: f64,
    /// Levels t, t/2, … (refinement stops early when no improvement joint is left).
    #[arg(long, conflicts_with = "t_min")]
    levels: Option<usize>,
    /// Finest t (sets the levels: t, t/2, … down to ≥ this).
    #[arg(long)]
    t_min: Option<f64>,
}

impl SkeletonArgs {
    fn options(&self) -> Result<SkeletonOptions> {
        if !(self.t > 0.0 && self.t.is_finite()) {
            return Err(Error::InvalidRequest(format!(
                "-t must be positive, got {}",
                self.t
            )));
        }
        let levels = match (self.levels, self.t_min) {
            (Some(l), _) => l,
            (None, Some(tm)) => {
                if !(tm > 0.0 && tm <= self.t) {
                    return Err(Error::InvalidRequest(format!(
                        "--t-min must be in (0, t], got {tm}"
                    )));
                }
                1 + (self.t / tm).log2().floor() as usize
            }
            (None, None) => SkeletonOptions::default().levels,
        };
        if !(1..=12).contains(&levels) {
            return Err(Error::InvalidRequest(format!(
                "--levels must be 1..=12, got {levels}"
            )));
        }
        Ok(SkeletonOptions {
            t: self.t,
            kappa: self.kappa,
            levels,
            ..Default::default()
        })
    }
}

#[derive(Clone, Copy, ValueEnum)]
enum Shape {
    Icosphere,
    Square,
    Torus,
}

#[derive(Args, Clone)]
struct Common {
    /// Print a JSON summary on stdout (everything else goes to stderr).
    #[arg(long)]
    json: bool,
    /// No progress output.
    #[arg(long, short)]
    quiet: bool,
}

#[derive(Clone, Copy, ValueEnum)]
enum BackendArg {
    /// Shift-invert block Lanczos on a sparse Cholesky factor (f64): the fastest CPU path.
    Cpu,
    /// Chebyshev-filtered subspace iteration, WGSL kernels on a GPU via wgpu (f32).
    Gpu,
    /// The GPU's algorithm with the CPU twins of its kernels (like-for-like comparison).
    CpuIterative,
}

#[derive(Clone, Copy, ValueEnum)]
enum MassArg {
    Lumped,
    Fem,
}

#[derive(Args, Clone)]
struct SolverArgs {
    /// Eigen backend.
    #[arg(long, value_enum, default_value = "cpu")]
    backend: BackendArg,
    /// Mass matrix.
    #[arg(long, value_enum, default_value = "lumped")]
    mass: MassArg,
    /// Target relative residual ‖Lφ − λMφ‖ / (max(λ,λ₁)‖Mφ‖).
    #[arg(long, default_value_t = EigenOptions::default().tolerance)]
    tolerance: f64,
    /// Krylov block size.
    #[arg(long, default_value_t = EigenOptions::default().block_size)]
    block_size: usize,
    /// Seed of the random start block.
    #[arg(long, default_value_t = EigenOptions::default().seed)]
    seed: u64,
    /// Threads for dense products (0 = all cores).
    #[arg(long, default_value_t = EigenOptions::default().threads)]
    threads: usize,
    /// GPU adapter: the first whose name contains this (default: ADF_ADAPTER, else the
    /// high-performance adapter).
    #[arg(long)]
    adapter: Option<String>,
    /// Several connected components: keep the largest (by area), analyse each on its own
    /// (its own λ₁), or refuse.
    #[arg(long, value_enum, default_value = "largest")]
    components: ComponentsArg,
    /// Split non-manifold vertices and edges so the mesh becomes a manifold.
    #[arg(long)]
    repair: bool,
}

#[derive(Clone, Copy, ValueEnum)]
enum ComponentsArg {
    Largest,
    Each,
    Error,
}

impl Default for SolverArgs {
    /// The library's defaults, so that the CLI flags and `demo` never drift from them.
    fn default() -> Self {
        let o = EigenOptions::default();
        SolverArgs {
            backend: BackendArg::Cpu,
            mass: MassArg::Lumped,
            tolerance: o.tolerance,
            block_size: o.block_size,
            seed: o.seed,
            threads: o.threads,
            adapter: o.adapter,
            components: ComponentsArg::Largest,
            repair: false,
        }
    }
}

impl SolverArgs {
    fn backend(&self) -> Backend {
        match self.backend {
            BackendArg::Cpu => Backend::Cpu,
            BackendArg::Gpu => Backend::Gpu,
            BackendArg::CpuIterative => Backend::CpuIterative,
        }
    }
    fn components(&self) -> mesh::Components {
        match self.components {
            ComponentsArg::Largest => mesh::Components::Largest,
            ComponentsArg::Each => mesh::Components::Each,
            ComponentsArg::Error => mesh::Components::Error,
        }
    }
    fn mass(&self) -> MassKind {
        match self.mass {
            MassArg::Lumped => MassKind::Lumped,
            MassArg::Fem => MassKind::Fem,
        }
    }
    fn options(&self) -> Result<EigenOptions> {
        if !(self.tolerance > 0.0 && self.tolerance < 1.0) {
            return Err(Error::InvalidRequest(format!(
                "--tolerance must be in (0, 1), got {}",
                self.tolerance
            )));
        }
        Ok(EigenOptions {
            tolerance: self.tolerance,
            block_size: self.block_size.max(1),
            seed: self.seed,
            threads: self.threads,
            adapter: self.adapter.clone(),
            ..Default::default()
        })
    }
}

/// Exit code after Ctrl-C or SIGTERM (the shell's 128 + SIGINT).
const INTERRUPTED: i32 = 130;

fn main() {
    // Stop at once on Ctrl-C / SIGTERM (solves are not cancellable mid-iteration): remove
    // the temporary files of outputs being written, so nothing half-written remains and
    // every earlier output is as it was.
    let _ = ctrlc::set_handler(|| {
        let removed = adf::output::remove_unfinished_outputs();
        eprintln!(
            "adf: interrupted{}",
            if removed > 0 {
                format!(" ({removed} unfinished output(s) removed; earlier files untouched)")
            } else {
                String::new()
            }
        );
        std::process::exit(INTERRUPTED);
    });
    let cli = Cli::parse();
    if let Err(e) = run(cli) {
        eprintln!("adf: error: {e}");
        std::process::exit(e.exit_code());
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Info { mesh, common } => info(&mesh, &common),
        Command::Eigen {
            mesh,
            k,
            out,
            solver,
            common,
        } => eigen_command(&mesh, k, out.as_deref(), &solver, &common),
        Command::Field {
            mesh,
            t,
            delta,
            out,
            png,
            solver,
            common,
        } => field_command(
            &mesh,
            &t,
            delta,
            out.as_deref(),
            png.as_deref(),
            &solver,
            &common,
        ),
        Command::Skeleton {
            mesh,
            skel,
            out,
            obj,
            png,
            solver,
            common,
        } => skeleton_command(
            &mesh,
            &skel,
            [out.as_deref(), obj.as_deref(), png.as_deref()],
            &solver,
            &common,
        ),
        Command::Segment {
            mesh,
            skel,
            out,
            ply,
            png,
            solver,
            common,
        } => segment_command(
            &mesh,
            &skel,
            [out.as_deref(), ply.as_deref(), png.as_deref()],
            &solver,
            &common,
        ),
        Command::Evaluate { seg, truth, common } => evaluate_command(&seg, &truth, &common),
        Command::Batch {
            meshes,
            list,
            out,
            steps,
            skel,
            jobs,
            shard,
            solver,
            common,
        } => batch_command(
            meshes,
            list.as_deref(),
            &out,
            &steps,
            &skel,
            jobs,
            &shard,
            &solver,
            &common,
        ),
        Command::Render {
            mesh,
            t,
            eigenvector,
            segments,
            skeleton,
            picture,
            out,
            solver,
            common,
        } => render_command(
            &mesh,
            t,
            eigenvector,
            segments.as_deref(),
            skeleton.as_deref(),
            &picture,
            &out,
            &solver,
            &common,
        ),
        Command::Demo { out, common } => demo(&out, &common),
        Command::Generate { shape, level, out } => {
            let m = match shape {
                Shape::Icosphere => mesh::icosphere(level as u32),
                Shape::Square => mesh::grid_square(level),
                Shape::Torus => mesh::torus(1.0, 0.4, 3 * level, level),
            };
            output::write_obj(&out, &m)?;
            eprintln!(
                "wrote {} ({} vertices, {} faces)",
                out.display(),
                m.num_vertices(),
                m.num_faces()
            );
            Ok(())
        }
    }
}

/// Peak resident memory of this process (Linux), for benchmarks and JSON summaries.
fn peak_rss_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// A command's JSON summary with the process's peak memory so far added.
fn print_json_with_peak_memory(v: &Value) {
    let mut v = v.clone();
    v["peak_rss_bytes"] = json!(peak_rss_bytes());
    print_json(&v);
}

fn print_json(v: &Value) {
    println!("{}", serde_json::to_string_pretty(v).unwrap());
}

fn info(path: &Path, common: &Common) -> Result<()> {
    let m = mesh::load(path)?;
    let r = m.report();
    if common.json {
        let mut v = serde_json::to_value(&r).unwrap();
        v["file"] = json!(path.display().to_string());
        v["closed_manifold"] = json!(r.is_closed_manifold());
        v["peak_rss_bytes"] = json!(peak_rss_bytes());
        print_json(&v);
        return Ok(());
    }
    println!("{}", path.display());
    println!(
        "  vertices {}  faces {}  edges {}",
        r.vertices, r.faces, r.edges
    );
    println!(
        "  boundary edges {} in {} loops{}",
        r.boundary_edges,
        r.boundary_loops,
        if r.boundary_edges > 0 {
            " (natural Neumann boundary conditions)"
        } else {
            ""
        }
    );
    println!(
        "  non-manifold edges {}  non-manifold vertices {}  unreferenced vertices {}",
        r.nonmanifold_edges, r.nonmanifold_vertices, r.unreferenced_vertices
    );
    println!(
        "  components {}  euler {}  genus {}  consistently oriented {}",
        r.components,
        r.euler,
        r.genus
            .map(|g| g.to_string())
            .unwrap_or_else(|| "n/a (not a closed manifold)".into()),
        r.consistently_oriented
    );
    if r.components > 1 {
        let listed: Vec<String> = r
            .largest_components
            .iter()
            .map(|c| {
                format!(
                    "{} v / {} f / {:.1}%",
                    c.vertices,
                    c.faces,
                    100.0 * c.area / r.area.max(f64::MIN_POSITIVE)
                )
            })
            .collect();
        println!(
            "  largest components (vertices / faces / share of the area): {}{}",
            listed.join(", "),
            if r.components > listed.len() {
                ", …"
            } else {
                ""
            }
        );
    }
    println!(
        "  zero-area faces {}  repeated-index faces {}",
        r.zero_area_faces, r.repeated_index_faces
    );
    println!(
        "  bounding box {:?} – {:?}  area {:.6e}",
        r.bounding_box[0], r.bounding_box[1], r.area
    );
    Ok(())
}

struct Prepared {
    /// The analysable mesh (`input.mesh`), how the input became it and the way back.
    input: mesh::Prepared,
    path: PathBuf,
    quiet: bool,
}

impl Prepared {
    /// The spectra for the ADF down to `t_min`: one per component (see `--components`).
    fn spectra(
        &self,
        t_min: f64,
        adf_options: &AdfOptions,
        solver: &SolverArgs,
        progress: &Progress,
    ) -> Result<field::Spectra> {
        let s = field::Spectra::solve(
            &self.input.mesh,
            solver.mass(),
            t_min,
            adf_options,
            solver.backend(),
            &solver.options()?,
            progress,
        )?;
        if !self.quiet {
            for n in &s.notes {
                eprintln!("adf: {}: {n}", self.path.display());
            }
        }
        Ok(s)
    }

    /// One operator for the whole mesh: for requests that need one spectrum.
    fn single_operator(&self, what: &str, solver: &SolverArgs) -> Result<(LaplaceBeltrami, f64)> {
        if self.input.components > 1 {
            return Err(Error::InvalidRequest(format!(
                "{}: {what} needs one spectrum, but --components each kept {} components; \
                 use --components largest (or split the mesh)",
                self.path.display(),
                self.input.components
            )));
        }
        let t = Instant::now();
        let op = LaplaceBeltrami::new(&self.input.mesh, solver.mass())?;
        Ok((op, t.elapsed().as_secs_f64()))
    }
}

fn prepare(path: &Path, solver: &SolverArgs, quiet: bool) -> Result<Prepared> {
    let loaded = mesh::load(path)?;
    let input = loaded.prepare(solver.components(), solver.repair)?;
    if !quiet {
        for n in &input.notes {
            eprintln!("adf: {}: {n}", path.display());
        }
    }
    Ok(Prepared {
        input,
        path: path.to_path_buf(),
        quiet,
    })
}

fn eigen_json(p: &Prepared, op: &LaplaceBeltrami, pairs: &Eigenpairs, seconds: [f64; 3]) -> Value {
    let [operator, solve, total] = seconds;
    json!({
        "vertices": p.input.mesh.num_vertices(),
        "faces": p.input.mesh.num_faces(),
        "k": pairs.len(),
        "backend": pairs.stats.backend,
        "mass": op.mass.kind(),
        "mollified_faces": op.mollified_faces,
        "mollification": op.mollification,
        "eigenvalues": pairs.values,
        "max_relative_residual": pairs.max_residual(),
        "seconds": { "operator": operator, "solve": solve, "total": total },
        "solver": pairs.stats,
        "peak_rss_bytes": peak_rss_bytes(),
        "input": input_json(p),
    })
}

/// How the input was made analysable (empty `changes` when it was used as is).
fn input_json(p: &Prepared) -> Value {
    json!({
        "vertices": p.input.input_vertices,
        "faces": p.input.input_faces,
        "changes": p.input.notes,
    })
}

/// Per-vertex values in the input's numbering (NaN where the input vertex was dropped).
fn to_input(p: &Prepared, values: &[f64]) -> Vec<f64> {
    p.input.vertex_values_to_input(values, f64::NAN)
}

fn eigen_command(
    path: &Path,
    k: usize,
    out: Option<&Path>,
    solver: &SolverArgs,
    common: &Common,
) -> Result<()> {
    let start = Instant::now();
    let options = solver.options()?;
    let p = prepare(path, solver, common.quiet)?;
    if p.input.components > 1 {
        return eigen_each_component(&p, k, out, solver, common);
    }
    let (op, operator_seconds) = p.single_operator("eigen", solver)?;
    let progress = Progress::terminal(common.quiet);
    let t = Instant::now();
    let pairs = eigen::solve(&op, k, solver.backend(), &options, &progress)?;
    let solve_seconds = t.elapsed().as_secs_f64();
    progress.finish();
    if let Some(dir) = out {
        std::fs::create_dir_all(dir).map_err(|e| Error::Write {
            path: dir.to_path_buf(),
            source: e,
        })?;
        let (evals, evecs) = (dir.join("evals.npy"), dir.join("evecs.npy"));
        output::refuse_overwriting_input(&evals, &[path])?;
        output::refuse_overwriting_input(&evecs, &[path])?;
        output::write_npy(&evals, &[k], |i| pairs.values[i])?;
        // Rows in the input's vertex numbering; NaN rows for vertices that were dropped.
        let n = p.input.input_vertices;
        let cols: Vec<Vec<f64>> = (0..k)
            .map(|j| {
                to_input(
                    &p,
                    pairs.vectors.col(j).try_as_col_major().unwrap().as_slice(),
                )
            })
            .collect();
        output::write_npy(&evecs, &[n, k], |i| cols[i % k][i / k])?;
    }
    let total = start.elapsed().as_secs_f64();
    if common.json {
        print_json(&eigen_json(
            &p,
            &op,
            &pairs,
            [operator_seconds, solve_seconds, total],
        ));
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
fn eigen_each_component(
    p: &Prepared,
    k: usize,
    out: Option<&Path>,
    solver: &SolverArgs,
    common: &Common,
) -> Result<()> {
    let start = Instant::now();
    let progress = Progress::terminal(common.quiet);
    let spectra = field::Spectra::solve_k(
        &p.input.mesh,
        solver.mass(),
        k,
        solver.backend(),
        &solver.options()?,
        &progress,
    )?;
    progress.finish();
    if !common.quiet {
        for n in &spectra.notes {
            eprintln!("adf: {}: {n}", p.path.display());
        }
    }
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
            std::fs::create_dir_all(&dir).map_err(|e| Error::Write {
                path: dir.clone(),
                source: e,
            })?;
            let files = ["evals.npy", "evecs.npy", "vertices.npy"].map(|f| dir.join(f));
            for f in &files {
                output::refuse_overwriting_input(f, &[&p.path])?;
            }
            let n = c.mesh.num_vertices();
            output::write_npy(&files[0], &[k], |j| pairs.values[j])?;
            output::write_npy(&files[1], &[n, k], |x| pairs.vectors[(x / k, x % k)])?;
            let input: Vec<u32> = c
                .vertices
                .iter()
                .map(|&v| p.input.vertex_origin[v as usize])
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
            "vertices": p.input.mesh.num_vertices(),
            "faces": p.input.mesh.num_faces(),
            "k": k,
            "input": input_json(p),
            "components": summaries,
            "left_out": spectra.notes,
            "seconds": { "operator": spectra.operator_seconds, "solve": spectra.solve_seconds, "total": start.elapsed().as_secs_f64() },
            "peak_rss_bytes": peak_rss_bytes(),
        }));
    } else {
        println!(
            "{}: {count} components, {k} eigenpairs each in {:.2} s",
            p.path.display(),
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

struct FieldResult {
    fields: Vec<field::AdfField>,
    spectra: field::Spectra,
    json: Value,
}

/// Per-component figures for JSON summaries (empty for a connected mesh).
fn components_json(spectra: &field::Spectra) -> Value {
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

fn compute_fields(
    p: &Prepared,
    ts: &[f64],
    delta: f64,
    solver: &SolverArgs,
    progress: &Progress,
) -> Result<FieldResult> {
    if !(delta > 0.0 && delta < 1.0) {
        return Err(Error::InvalidRequest(format!(
            "--delta must be in (0, 1), got {delta}"
        )));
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
    let spectra = p.spectra(t_min, &adf_options, solver, progress)?;
    let mut fields = Vec::new();
    let mut per_t = Vec::new();
    for &t in ts {
        let f = spectra.adf(t, &adf_options)?;
        // NaN marks components left out; the figures are over the others.
        let known: Vec<f64> = f.values.iter().copied().filter(|v| !v.is_nan()).collect();
        let features = field::feature_points(&p.input.mesh, &f.values);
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
    let json = json!({
        "vertices": p.input.mesh.num_vertices(),
        "faces": p.input.mesh.num_faces(),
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
        json,
    })
}

fn t_name(t: f64) -> String {
    format!("adf_t{t}")
}

fn write_fields(
    out: &Path,
    mesh_path: &Path,
    p: &Prepared,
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
            // The input's vertex numbering (NaN where a vertex was dropped).
            let n = p.input.input_vertices;
            let mapped: Vec<Vec<f64>> = fields.iter().map(|f| to_input(p, &f.values)).collect();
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
            output::write_ply_with_values(out, &p.input.mesh, &props)
        }
        _ => Err(Error::InvalidRequest(format!(
            "{}: --out must end in .npy or .ply",
            out.display()
        ))),
    }
}

fn field_command(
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
    let p = prepare(path, solver, common.quiet)?;
    let progress = Progress::terminal(common.quiet);
    let r = compute_fields(&p, ts, delta, solver, &progress)?;
    progress.finish();
    if let Some(out) = out {
        write_fields(out, path, &p, &r.fields)?;
    }
    if let Some(o) = png {
        let colouring = render::Colouring::Field(r.fields[0].values.clone());
        default_picture().render(&p.input.mesh, &colouring, None, solver.adapter.clone(), o)?;
    }
    if common.json {
        print_json_with_peak_memory(&r.json);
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
        for (f, j) in r.fields.iter().zip(r.json["fields"].as_array().unwrap()) {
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

const DEMO_MESH: &[u8] = include_bytes!("../assets/spot.obj");

fn demo(out: &Path, common: &Common) -> Result<()> {
    let start = Instant::now();
    std::fs::create_dir_all(out).map_err(|e| Error::Write {
        path: out.to_path_buf(),
        source: e,
    })?;
    let mesh_path = out.join("spot.obj");
    output::write_atomic(&mesh_path, |w| std::io::Write::write_all(w, DEMO_MESH))?;
    let p = prepare(&mesh_path, &SolverArgs::default(), common.quiet)?;
    let report = p.input.mesh.report();
    let solver = SolverArgs::default();
    let ts = [2.0, 0.5, 1.0 / 32.0];
    let progress = Progress::terminal(common.quiet);
    let r = compute_fields(&p, &ts, AdfOptions::default().delta, &solver, &progress)?;
    progress.finish();
    let pairs = r.spectra.main();
    let k = pairs.len();
    let n = p.input.mesh.num_vertices();
    output::write_npy(&out.join("evals.npy"), &[k], |i| pairs.values[i])?;
    output::write_npy(&out.join("evecs.npy"), &[n, k], |i| {
        pairs.vectors[(i / k, i % k)]
    })?;
    write_fields(&out.join("adf.ply"), &mesh_path, &p, &r.fields)?;
    write_fields(&out.join("adf.npy"), &mesh_path, &p, &r.fields)?;
    // Skeleton and segmentation (§5) from the same eigenpairs (they reach t = 1/32).
    let options = SkeletonOptions::default();
    let analysis =
        skeleton::skeletonize_spectra(&p.input.mesh, &r.spectra, &options, &AdfOptions::default())?;
    output::write_skeleton_json(&out.join("skeleton.json"), &analysis.skeleton)?;
    output::write_skeleton_obj(&out.join("skeleton.obj"), &analysis.skeleton)?;
    output::write_seg(&out.join("segments.seg"), &analysis.face_labels)?;
    output::write_ply_with_face_labels(
        &out.join("segments.ply"),
        &p.input.mesh,
        &analysis.face_labels,
    )?;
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
    // Pictures, where a GPU adapter (or lavapipe) exists; the rest of the demo does not need one.
    let pictures = demo_pictures(out, &p.input.mesh, &r.fields, &analysis);
    let pictures_note = match &pictures {
        Ok(names) => {
            outputs.extend(names.iter().copied());
            "rendered".to_string()
        }
        Err(e) => {
            eprintln!("adf demo: pictures skipped: {e}");
            format!("skipped: {e}")
        }
    };
    let s = &analysis.skeleton;
    let summary = json!({
        "mesh": "spot.obj (Keenan Crane, public domain)",
        "info": report,
        "field": r.json,
        "skeleton": {
            "levels": s.levels,
            "nodes": { "joint": s.count(NodeKind::Joint), "improvement": s.count(NodeKind::Improvement), "tip": s.count(NodeKind::Tip) },
            "bones": s.bones.len(),
            "segments": analysis.segments,
        },
        "pictures": pictures_note,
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

/// The demo's pictures: the ADF at each t, the skeleton over ADF_1, the segmentation.
fn demo_pictures(
    out: &Path,
    mesh: &TriMesh,
    fields: &[field::AdfField],
    analysis: &Analysis,
) -> Result<Vec<&'static str>> {
    let mut o = render::RenderOptions {
        width: 640,
        height: 480,
        ..Default::default()
    };
    o.set_view("60,20")?;
    let renderer = render::Renderer::new(None)?;
    let names = ["adf_t2.png", "adf_t0.5.png", "adf_t1_32.png"];
    for (f, name) in fields.iter().zip(names) {
        let img = renderer.render(mesh, &render::Colouring::Field(f.values.clone()), None, &o)?;
        render::write_png(&out.join(name), &img)?;
    }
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
    Ok(names
        .into_iter()
        .chain(["skeleton.png", "segments.png"])
        .collect())
}

struct SkeletonRun {
    p: Prepared,
    analysis: Analysis,
    /// ADF at the coarsest t (what `--png` shows under the skeleton).
    coarse_adf: Vec<f64>,
    json: Value,
}

impl SkeletonRun {
    /// The `--png` picture: the mesh in `colouring` with the skeleton over it.
    fn picture(&self, colouring: render::Colouring, solver: &SolverArgs, out: &Path) -> Result<()> {
        default_picture().render(
            &self.p.input.mesh,
            &colouring,
            Some(&self.analysis.skeleton),
            solver.adapter.clone(),
            out,
        )
    }
}

/// The skeleton with its vertex lists in the input's numbering.
fn skeleton_in_input_numbering(r: &SkeletonRun) -> skeleton::Skeleton {
    let mut s = r.analysis.skeleton.clone();
    let origin = &r.p.input.vertex_origin;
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

/// Picture settings of the `--png` shortcuts: `adf render`'s defaults.
fn default_picture() -> PictureArgs {
    PictureArgs {
        isolines: 10,
        view: "front".into(),
        size: "800x600".into(),
        grid: false,
    }
}

fn run_skeleton(
    path: &Path,
    args: &SkeletonArgs,
    outputs: &[Option<&Path>],
    solver: &SolverArgs,
    common: &Common,
) -> Result<SkeletonRun> {
    for o in outputs.iter().flatten() {
        output::refuse_overwriting_input(o, &[path])?;
    }
    let start = Instant::now();
    let options = args.options()?;
    let p = prepare(path, solver, common.quiet)?;
    let progress = Progress::terminal(common.quiet);
    let t_min = options.t_min();
    let spectra = p.spectra(t_min, &AdfOptions::default(), solver, &progress)?;
    progress.finish();
    let t1 = Instant::now();
    let analysis =
        skeleton::skeletonize_spectra(&p.input.mesh, &spectra, &options, &AdfOptions::default())
            .map_err(|e| match e {
                Error::InvalidMesh { message, .. } => Error::InvalidMesh {
                    context: path.display().to_string(),
                    message,
                },
                other => other,
            })?;
    if !common.quiet {
        for n in &analysis.left_out {
            eprintln!("adf: {}: {n}", path.display());
        }
    }
    let s = &analysis.skeleton;
    let json = json!({
        "vertices": p.input.mesh.num_vertices(),
        "faces": p.input.mesh.num_faces(),
        "input": input_json(&p),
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
    Ok(SkeletonRun {
        p,
        analysis,
        coarse_adf,
        json,
    })
}

fn skeleton_command(
    path: &Path,
    args: &SkeletonArgs,
    outputs: [Option<&Path>; 3],
    solver: &SolverArgs,
    common: &Common,
) -> Result<()> {
    let [out, obj, png] = outputs;
    let r = run_skeleton(path, args, &outputs, solver, common)?;
    if let Some(o) = png {
        r.picture(render::Colouring::Field(r.coarse_adf.clone()), solver, o)?;
    }
    if let Some(o) = out {
        output::write_skeleton_json(o, &skeleton_in_input_numbering(&r))?;
    }
    if let Some(o) = obj {
        output::write_skeleton_obj(o, &r.analysis.skeleton)?;
    }
    if common.json {
        print_json_with_peak_memory(&r.json);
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

fn segment_command(
    path: &Path,
    args: &SkeletonArgs,
    outputs: [Option<&Path>; 3],
    solver: &SolverArgs,
    common: &Common,
) -> Result<()> {
    let [out, ply, png] = outputs;
    let r = run_skeleton(path, args, &outputs, solver, common)?;
    if let Some(o) = png {
        r.picture(
            render::Colouring::Segments(r.analysis.face_labels.clone()),
            solver,
            o,
        )?;
    }
    if let Some(o) = out {
        // One label per input face; faces that were dropped get their own extra label.
        let extra = r.analysis.segments as u32;
        output::write_seg(
            o,
            &r.p.input
                .face_labels_to_input(&r.analysis.face_labels, extra),
        )?;
    }
    if let Some(o) = ply {
        output::write_ply_with_face_labels(o, &r.p.input.mesh, &r.analysis.face_labels)?;
    }
    if common.json {
        print_json_with_peak_memory(&r.json);
    } else {
        println!(
            "{}: {} segments over {} faces",
            path.display(),
            r.analysis.segments,
            r.p.input.mesh.num_faces()
        );
    }
    Ok(())
}

/// `.seg` files given directly or found in the given folders, sorted.
fn seg_files(paths: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    for p in paths {
        if p.is_dir() {
            let mut found: Vec<PathBuf> = std::fs::read_dir(p)
                .map_err(|e| Error::Io {
                    path: p.clone(),
                    source: e,
                })?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|f| f.extension().is_some_and(|x| x == "seg"))
                .collect();
            if found.is_empty() {
                return Err(Error::InvalidRequest(format!(
                    "{}: no .seg files in this folder",
                    p.display()
                )));
            }
            found.sort();
            files.extend(found);
        } else {
            files.push(p.clone());
        }
    }
    Ok(files)
}

fn evaluate_command(seg: &Path, truth: &[PathBuf], common: &Common) -> Result<()> {
    let ours = output::read_seg(seg)?;
    let mut per = Vec::new();
    let mut scores = Vec::new();
    for f in seg_files(truth)? {
        let reference = output::read_seg(&f)?;
        let s = adf::evaluate::compare(&ours, &reference).map_err(|e| {
            Error::InvalidRequest(format!("{} vs {}: {e}", seg.display(), f.display()))
        })?;
        per.push(json!({ "truth": f.display().to_string(), "scores": s }));
        scores.push(s);
    }
    let mean = adf::evaluate::Scores::mean(&scores);
    if common.json {
        print_json(
            &json!({ "faces": ours.len(), "references": per.len(), "mean": mean, "each": per }),
        );
    } else {
        println!(
            "{} against {} reference(s): Rand index error {:.4}, Hamming {:.4} (Rm {:.4}, Rf {:.4}), GCE {:.4}, LCE {:.4}",
            seg.display(),
            per.len(),
            mean.rand_index_error,
            mean.hamming,
            mean.hamming_rm,
            mean.hamming_rf,
            mean.gce,
            mean.lce
        );
    }
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn render_command(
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
    let p = prepare(path, solver, common.quiet)?;
    let input = &p.input;
    let mesh = &input.mesh;
    let skel = skeleton_path.map(output::read_skeleton_json).transpose()?;
    let progress = Progress::terminal(common.quiet);
    let colouring = if let Some(seg) = segments {
        let mut labels = output::read_seg(seg)?;
        if labels.len() == input.input_faces && labels.len() != mesh.num_faces() {
            // A .seg in the input's face numbering (as `adf segment` writes it).
            labels = input
                .face_origin
                .iter()
                .map(|&f| labels[f as usize])
                .collect();
        }
        if labels.len() != mesh.num_faces() {
            return Err(Error::InvalidRequest(format!(
                "{}: {} labels for {} faces",
                seg.display(),
                labels.len(),
                mesh.num_faces()
            )));
        }
        render::Colouring::Segments(labels)
    } else {
        if let Some(i) = eigenvector {
            let (op, _) = p.single_operator("--eigenvector", solver)?;
            let pairs = eigen::solve(&op, i + 1, solver.backend(), &solver.options()?, &progress)?;
            render::Colouring::Signed(pairs.vectors.col(i).iter().copied().collect())
        } else {
            let spectra = p.spectra(t, &AdfOptions::default(), solver, &progress)?;
            render::Colouring::Field(spectra.adf(t, &AdfOptions::default())?.values)
        }
    };
    progress.finish();
    picture.render(mesh, &colouring, skel.as_ref(), solver.adapter.clone(), out)?;
    if common.json {
        print_json(&json!({ "wrote": out.display().to_string() }));
    } else {
        println!("wrote {}", out.display());
    }
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn batch_command(
    mut meshes: Vec<PathBuf>,
    list: Option<&Path>,
    out: &Path,
    steps: &str,
    skel: &SkeletonArgs,
    jobs: usize,
    shard: &str,
    solver: &SolverArgs,
    common: &Common,
) -> Result<()> {
    if let Some(l) = list {
        meshes.extend(adf::batch::read_list(l)?);
    }
    if meshes.is_empty() {
        return Err(Error::InvalidRequest(
            "no meshes: give paths or --list FILE".into(),
        ));
    }
    let options = adf::batch::BatchOptions {
        out: out.to_path_buf(),
        steps: adf::batch::Step::parse_list(steps)?,
        ts: vec![skel.t],
        skeleton: skel.options()?,
        backend: solver.backend(),
        eigen: solver.options()?,
        jobs: jobs.max(1),
        shard: adf::batch::parse_shard(shard)?,
        components: solver.components(),
        repair: solver.repair,
    };
    let bar = if common.quiet || !std::io::IsTerminal::is_terminal(&std::io::stderr()) {
        indicatif::ProgressBar::hidden()
    } else {
        let b = indicatif::ProgressBar::new(0);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "batch [{elapsed_precise}] {wide_bar} {pos}/{len} meshes, ETA {eta}",
            )
            .unwrap(),
        );
        b
    };
    let start = Instant::now();
    let summary = adf::batch::run(&meshes, &options, &bar)?;
    bar.finish_and_clear();
    let v = json!({
        "assigned": summary.assigned,
        "ok": summary.ok,
        "skipped": summary.skipped,
        "failed": summary.failed,
        "log": out.join("log.jsonl").display().to_string(),
        "seconds": start.elapsed().as_secs_f64(),
    });
    if common.json {
        print_json(&v);
    } else {
        println!(
            "batch: {} meshes in this shard: {} done, {} already complete, {} failed (see {})",
            summary.assigned,
            summary.ok,
            summary.skipped,
            summary.failed,
            out.join("log.jsonl").display()
        );
    }
    if summary.failed > 0 {
        return Err(Error::Numerical(format!(
            "{} of {} meshes failed; the others are complete (see the log)",
            summary.failed, summary.assigned
        )));
    }
    Ok(())
}
