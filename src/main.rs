//! The `adf` command line: a thin layer over the library — argument parsing here, one
//! module per command in `cli/`, the computing in [`adf::pipeline`].

mod cli;

use adf::error::Result;
use adf::field::AdfOptions;
use adf::mesh;
use adf::output;
use clap::{Parser, Subcommand, ValueEnum};
use cli::args::{Common, PictureArgs, SkeletonArgs, SolverArgs};
use std::path::PathBuf;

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
        /// Scale parameter t, a number or a fraction such as 1/32 (repeat for several).
        #[arg(short, required = true, allow_negative_numbers = true, value_parser = cli::args::parse_scale)]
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
    /// Score a segmentation against reference segmentations (Rand index, Hamming, GCE, LCE),
    /// or a map between shapes against ground truth (geodesic error ÷ √area, the Princeton
    /// curve, symmetric flips).
    Evaluate {
        /// Our labels (.seg).
        #[arg(long, required_unless_present = "map", conflicts_with = "map")]
        seg: Option<PathBuf>,
        /// A map (int64 .npy, entry j = the source vertex matched to target vertex j).
        #[arg(long, requires = "source")]
        map: Option<PathBuf>,
        /// The map's source mesh (geodesic errors are measured on it).
        #[arg(long)]
        source: Option<PathBuf>,
        /// With --seg: reference .seg files, or folders of them (averaged). With --map: the
        /// true map (int64 .npy; the identity when omitted).
        #[arg(long, num_args = 1..)]
        truth: Vec<PathBuf>,
        #[command(flatten)]
        solver: SolverArgs,
        #[command(flatten)]
        common: Common,
    },
    /// Dense correspondence: for every target vertex, the source vertex it matches, from
    /// ADF feature points matched between the shapes and a refined functional map.
    Match {
        /// The source (template) mesh.
        source: PathBuf,
        /// Target meshes (several: the source's side is computed once; use --out-dir).
        #[arg(required = true, num_args = 1..)]
        targets: Vec<PathBuf>,
        /// The map: int64 .npy of length N_target, entry j = source vertex of target vertex j
        /// (−1: a target vertex left out of the analysis).
        #[arg(long, conflicts_with = "out_dir")]
        out: Option<PathBuf>,
        /// One target: the functional map (k × k f64 .npy, target coefficients = C · source's).
        #[arg(long, conflicts_with = "out_dir")]
        fmap: Option<PathBuf>,
        /// One target: the reverse map (source vertex → target vertex) as int64 .npy.
        #[arg(long, conflicts_with = "out_dir")]
        reverse_out: Option<PathBuf>,
        /// Several targets: DIR/<target>.npy, <target>.reverse.npy and <target>.fmap.npy.
        #[arg(long)]
        out_dir: Option<PathBuf>,
        /// One target: a picture of the match (PNG): the source coloured by position, the
        /// target coloured through the map, side by side.
        #[arg(long, conflicts_with = "out_dir")]
        png: Option<PathBuf>,
        /// Pairs of the initial functional map.
        #[arg(long, default_value_t = adf::correspondence::MatchOptions::default().k_fit)]
        k_fit: usize,
        /// Pairs the map is refined up to (ZoomOut).
        #[arg(long, default_value_t = adf::correspondence::MatchOptions::default().k_max)]
        k_max: usize,
        #[command(flatten)]
        solver: SolverArgs,
        #[command(flatten)]
        common: Common,
    },
    /// Geodesic distances from one or more vertices (heat method), as .npy.
    Geodesic {
        /// Mesh file (.obj, .off, .ply).
        mesh: PathBuf,
        /// Source vertex (the file's numbering); repeat for several.
        #[arg(long = "from", required = true, num_args = 1)]
        from: Vec<usize>,
        /// One column per source (N × S) instead of the distance to the nearest source (N).
        #[arg(long)]
        each: bool,
        /// Output .npy (f64; NaN for a vertex left out of the analysis).
        #[arg(long)]
        out: Option<PathBuf>,
        #[command(flatten)]
        solver: SolverArgs,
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
        /// Scale t of the ADF shown (when neither --eigenvector nor --segments is given), a
        /// number or a fraction; repeat with --sheet for several side by side.
        #[arg(short, default_values_t = [1.0], allow_negative_numbers = true, value_parser = cli::args::parse_scale)]
        t: Vec<f64>,
        /// The ADF at every -t side by side, in one view, each with its own range and legend
        /// (the paper's Figure 3).
        #[arg(long, conflicts_with_all = ["eigenvector", "segments", "grid"])]
        sheet: bool,
        /// Show eigenvector φ_I (blue–white–red) instead of the ADF.
        #[arg(long)]
        eigenvector: Option<usize>,
        /// Show a segmentation (.seg, one label per face).
        #[arg(long)]
        segments: Option<PathBuf>,
        /// Draw a skeleton (skel.json from `adf skeleton`).
        #[arg(long)]
        skeleton: Option<PathBuf>,
        /// Draw a map between two shapes (.npy, int64, as `adf match --out` writes it: entry
        /// j is the source vertex of target vertex j, −1 for none): MESH is the target,
        /// coloured through the map, beside --source coloured by position.
        #[arg(long, requires = "source", conflicts_with_all = ["eigenvector", "segments", "sheet", "skeleton"])]
        map: Option<PathBuf>,
        /// The source mesh of --map.
        #[arg(long, requires = "map")]
        source: Option<PathBuf>,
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
        /// Which shape (`subdivided`: the mesh given by --from).
        shape: Shape,
        /// Icosphere subdivision level / grid cells per side / torus segments / midpoint
        /// subdivisions of --from.
        #[arg(long, default_value_t = 5)]
        level: usize,
        /// The mesh to subdivide (shape `subdivided`).
        #[arg(long)]
        from: Option<PathBuf>,
        /// Move every coordinate by a uniform random amount of this size (mesh units).
        #[arg(long, default_value_t = 0.0)]
        jitter: f64,
        /// Renumber the vertices and reorder the faces at random.
        #[arg(long)]
        shuffle: bool,
        /// Seed of --jitter and --shuffle.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Output file (.obj).
        #[arg(long)]
        out: PathBuf,
    },
}

#[derive(Clone, Copy, ValueEnum)]
enum Shape {
    Icosphere,
    Square,
    Torus,
    Subdivided,
}

/// Exit code after Ctrl-C or SIGTERM (the shell's 128 + SIGINT).
const INTERRUPTED: i32 = 130;

fn main() {
    let cli = Cli::parse();
    // A match's eigensolves are small (k = 101) while its steps free and allocate many
    // buffers of 1–40 MB: with every one mapped and unmapped the 46k -> 30k pair spent 1.4 s
    // in the kernel (page faults, unmaps) against 0.7 s, 6.8–7.5 s in all against 5.8–5.9 s,
    // for 0.1 GB more peak memory. Every other command keeps freed solver memory out of the
    // heap (before any thread starts).
    if !matches!(cli.command, Command::Match { .. }) {
        adf::eigen::limit_heap_retention();
    }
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
    if let Err(e) = run(cli) {
        eprintln!("adf: error: {e}");
        std::process::exit(e.exit_code());
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Info { mesh, common } => cli::info::run(&mesh, &common),
        Command::Eigen {
            mesh,
            k,
            out,
            solver,
            common,
        } => cli::eigen::run(&mesh, k, out.as_deref(), &solver, &common),
        Command::Field {
            mesh,
            t,
            delta,
            out,
            png,
            solver,
            common,
        } => cli::field::run(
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
        } => cli::skeleton::skeleton(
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
        } => cli::skeleton::segment(
            &mesh,
            &skel,
            [out.as_deref(), ply.as_deref(), png.as_deref()],
            &solver,
            &common,
        ),
        Command::Evaluate {
            seg,
            map,
            source,
            truth,
            solver,
            common,
        } => match (seg, map) {
            (Some(seg), _) => {
                if truth.is_empty() {
                    return Err(adf::error::Error::InvalidRequest(
                        "--seg needs --truth FILE_OR_DIR".into(),
                    ));
                }
                cli::evaluate::run(&seg, &truth, &common)
            }
            (None, Some(map)) => {
                if truth.len() > 1 {
                    return Err(adf::error::Error::InvalidRequest(
                        "--map takes one --truth map".into(),
                    ));
                }
                let source = source.expect("clap requires --source with --map");
                cli::correspond::run_evaluate_map(
                    &map,
                    truth.first().map(|t| t.as_path()),
                    &source,
                    &solver,
                    &common,
                )
            }
            (None, None) => unreachable!("clap requires --seg or --map"),
        },
        Command::Match {
            source,
            targets,
            out,
            fmap,
            reverse_out,
            out_dir,
            png,
            k_fit,
            k_max,
            solver,
            common,
        } => cli::correspond::run_match(
            &source,
            &targets,
            &cli::correspond::MatchOutputs {
                out: out.as_deref(),
                out_dir: out_dir.as_deref(),
                fmap: fmap.as_deref(),
                reverse_out: reverse_out.as_deref(),
                png: png.as_deref(),
            },
            &cli::correspond::MatchArgs { k_fit, k_max },
            &solver,
            &common,
        ),
        Command::Geodesic {
            mesh,
            from,
            each,
            out,
            solver,
            common,
        } => cli::correspond::run_geodesic(&mesh, &from, each, out.as_deref(), &solver, &common),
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
        } => cli::batch::run(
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
            sheet,
            eigenvector,
            segments,
            skeleton,
            map,
            source,
            picture,
            out,
            solver,
            common,
        } => match (map, source) {
            (Some(map), Some(source)) => {
                cli::render::run_map(&mesh, &map, &source, &picture, &out, &common)
            }
            _ => cli::render::run(
                &mesh,
                &t,
                sheet,
                eigenvector,
                segments.as_deref(),
                skeleton.as_deref(),
                &picture,
                &out,
                &solver,
                &common,
            ),
        },
        Command::Demo { out, common } => cli::demo::run(&out, &common),
        Command::Generate {
            shape,
            level,
            from,
            jitter,
            shuffle,
            seed,
            out,
        } => {
            if !(jitter.is_finite() && jitter >= 0.0) {
                return Err(adf::Error::InvalidRequest(format!(
                    "--jitter {jitter}: must be a finite amount ≥ 0"
                )));
            }
            let mut m = match (shape, from) {
                (Shape::Icosphere, None) => mesh::icosphere(level as u32),
                (Shape::Square, None) => mesh::grid_square(level),
                (Shape::Torus, None) => mesh::torus(1.0, 0.4, 3 * level, level),
                (Shape::Subdivided, Some(path)) => {
                    mesh::subdivided(&mesh::load(&path)?, level as u32)
                }
                (Shape::Subdivided, None) => {
                    return Err(adf::Error::InvalidRequest(
                        "generate subdivided needs --from MESH".into(),
                    ));
                }
                (_, Some(_)) => {
                    return Err(adf::Error::InvalidRequest(
                        "--from is for `generate subdivided` only".into(),
                    ));
                }
            };
            if jitter > 0.0 {
                m = mesh::jittered(&m, jitter, seed);
            }
            if shuffle {
                m = mesh::shuffled(&m, seed);
            }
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
