//! Options shared by several commands, and their translation into the library's settings.

use adf::eigen::slicing::Slicing;
use adf::eigen::{Backend, EigenOptions};
use adf::error::{Error, Result};
use adf::mesh::{Components, TriMesh};
use adf::operator::MassKind;
use adf::pipeline::{self, Settings};
use adf::render;
use adf::skeleton::{self, SkeletonOptions};
use clap::{Args, ValueEnum};
use std::path::Path;

/// A scale t on the command line: a number or a fraction ("0.5", "1/32").
pub fn parse_scale(s: &str) -> std::result::Result<f64, String> {
    let number = |x: &str| x.trim().parse::<f64>().ok();
    let value = match s.split_once('/') {
        Some((p, q)) => number(p).zip(number(q)).map(|(p, q)| p / q),
        None => number(s),
    };
    value.ok_or_else(|| format!("expected a number or a fraction such as 1/32, got {s:?}"))
}

#[derive(Args, Clone)]
pub struct Common {
    /// Print a JSON summary on stdout (everything else goes to stderr).
    #[arg(long)]
    pub json: bool,
    /// No progress output.
    #[arg(long, short)]
    pub quiet: bool,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum BackendArg {
    /// Shift-invert block Lanczos on a sparse Cholesky factor (f64): the fastest CPU path.
    Cpu,
    /// Chebyshev-filtered subspace iteration, WGSL kernels on a GPU via wgpu (f32).
    Gpu,
    /// The GPU's algorithm with the CPU twins of its kernels (like-for-like comparison).
    CpuIterative,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum MassArg {
    Lumped,
    Fem,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum ComponentsArg {
    Largest,
    Each,
    Error,
}

#[derive(Args, Clone)]
pub struct SolverArgs {
    /// Eigen backend.
    #[arg(long, value_enum, default_value = "cpu")]
    pub backend: BackendArg,
    /// Mass matrix.
    #[arg(long, value_enum, default_value = "lumped")]
    pub mass: MassArg,
    /// Target relative residual ‖Lφ − λMφ‖ / (max(λ,λ₁)‖Mφ‖).
    #[arg(long, default_value_t = EigenOptions::default().tolerance)]
    pub tolerance: f64,
    /// Krylov block size (at most 8 in a Chebyshev-filtered solve with a small factor, and in
    /// a memory-bound one: a 3k basis over 2 GiB, which then takes 2k).
    #[arg(long, default_value_t = EigenOptions::default().block_size)]
    pub block_size: usize,
    /// Seed of the random start block.
    #[arg(long, default_value_t = EigenOptions::default().seed)]
    pub seed: u64,
    /// Threads for dense products (0 = all cores).
    #[arg(long, default_value_t = EigenOptions::default().threads)]
    pub threads: usize,
    /// GPU adapter: the first whose name contains this (default: ADF_ADAPTER, else the
    /// high-performance adapter).
    #[arg(long)]
    pub adapter: Option<String>,
    /// Several connected components: keep the largest (by area), analyse each on its own
    /// (its own λ₁), or refuse.
    #[arg(long, value_enum, default_value = "largest")]
    pub components: ComponentsArg,
    /// Split non-manifold vertices and edges so the mesh becomes a manifold.
    #[arg(long)]
    pub repair: bool,
    /// Spectrum slicing (cpu backend): automatic for many pairs, off, or whenever possible.
    #[arg(long, value_enum, default_value = "auto")]
    pub slicing: SlicingArg,
    /// Target pairs per slice (0: the default).
    #[arg(long, default_value_t = 0)]
    pub slice_pairs: usize,
    /// The most memory the process may hold at its peak (e.g. 20G, 16GiB): solves size
    /// themselves to fit under it, or are refused before they allocate (default: what the
    /// machine and its control group leave available).
    #[arg(long, value_parser = adf::eigen::parse_bytes)]
    pub memory_limit: Option<u64>,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum SlicingArg {
    Auto,
    Off,
    On,
}

impl SolverArgs {
    /// The library's settings for these flags (and `--memory-limit`, a cap on the whole
    /// process, set on the library as it reads them).
    pub fn settings(&self) -> Settings {
        adf::eigen::set_memory_limit(self.memory_limit);
        Settings {
            backend: match self.backend {
                BackendArg::Cpu => Backend::Cpu,
                BackendArg::Gpu => Backend::Gpu,
                BackendArg::CpuIterative => Backend::CpuIterative,
            },
            mass: match self.mass {
                MassArg::Lumped => MassKind::Lumped,
                MassArg::Fem => MassKind::Fem,
            },
            eigen: EigenOptions {
                tolerance: self.tolerance,
                block_size: self.block_size,
                seed: self.seed,
                threads: self.threads,
                adapter: self.adapter.clone(),
                slicing: match self.slicing {
                    SlicingArg::Auto => Slicing::Auto,
                    SlicingArg::Off => Slicing::Off,
                    SlicingArg::On => Slicing::On,
                },
                slice_pairs: self.slice_pairs,
                ..Default::default()
            },
            components: match self.components {
                ComponentsArg::Largest => Components::Largest,
                ComponentsArg::Each => Components::Each,
                ComponentsArg::Error => Components::Error,
            },
            repair: self.repair,
        }
    }
}

#[derive(Args, Clone)]
pub struct SkeletonArgs {
    /// Coarsest scale t (a number or a fraction).
    #[arg(short, default_value_t = SkeletonOptions::default().t, value_parser = parse_scale, allow_negative_numbers = true)]
    pub t: f64,
    /// ε = κμ, the joint threshold.
    #[arg(long, default_value_t = SkeletonOptions::default().kappa)]
    pub kappa: f64,
    /// Levels t, t/2, … (refinement stops early when no improvement joint is left).
    #[arg(long, conflicts_with = "t_min")]
    pub levels: Option<usize>,
    /// Finest t (sets the levels: t, t/2, … down to ≥ this).
    #[arg(long, value_parser = parse_scale)]
    pub t_min: Option<f64>,
    /// inside (polylines through level-set centres every 1% of the diagonal, smoothed, kept
    /// inside the surface with the joint centres) or paper (§5.5 as written).
    #[arg(long, default_value = "inside")]
    pub geometry: String,
    /// tip (an improvement joint that ends a single bone — a protrusion whose top holds
    /// several maxima — is that bone's tip) or paper (it stays an improvement joint, §5.3).
    #[arg(long, default_value = "tip")]
    pub limb_ends: String,
    /// concave (profile cuts, cuts along concave crease rings and valley joints — where the
    /// field's minimum lies between two parts — kept apart, then neighbouring segments
    /// whose boundary is neither concave — deep inside the two parts' convex hull — nor on a
    /// crease are joined), profile (segments also end
    /// where a bone's cross-section bends inward: a neck, the inner corner of a step) or
    /// paper (a bone is one segment, §5.5).
    #[arg(long, default_value = "concave")]
    pub cuts: String,
}

impl SkeletonArgs {
    pub fn options(&self) -> Result<SkeletonOptions> {
        pipeline::skeleton_options(
            self.t,
            self.kappa,
            self.levels,
            self.t_min,
            &self.geometry,
            &self.limb_ends,
            &self.cuts,
        )
    }
}

#[derive(Args, Clone)]
pub struct PictureArgs {
    /// Iso-curves of the field.
    #[arg(long, default_value_t = 10)]
    pub isolines: u32,
    /// auto (along the shape's axis of least extent, up along its largest), front, side,
    /// back, top (the file's axes), or AZ,EL in degrees.
    #[arg(long, default_value = "auto")]
    pub view: String,
    /// Picture size WxH in pixels.
    #[arg(long, default_value = "800x600")]
    pub size: String,
    /// A 2×2 contact sheet of the front, side, back and top views.
    #[arg(long)]
    pub grid: bool,
    /// auto (a hardware GPU if there is one, else the CPU), gpu (any adapter, lavapipe
    /// included) or cpu.
    #[arg(long, default_value = "auto")]
    pub renderer: String,
}

impl Default for PictureArgs {
    /// `adf render`'s defaults (used by the `--png` shortcuts).
    fn default() -> Self {
        PictureArgs {
            isolines: 10,
            view: "auto".into(),
            size: "800x600".into(),
            grid: false,
            renderer: "auto".into(),
        }
    }
}

impl PictureArgs {
    pub fn options(&self, adapter: Option<String>) -> Result<render::RenderOptions> {
        let bad = || Error::InvalidRequest(format!("--size must be WxH, got {:?}", self.size));
        let (w, h) = self.size.split_once(['x', 'X']).ok_or_else(bad)?;
        let mut o = render::RenderOptions {
            width: w.trim().parse().map_err(|_| bad())?,
            height: h.trim().parse().map_err(|_| bad())?,
            isolines: self.isolines,
            renderer: render::RendererKind::parse(&self.renderer)?,
            adapter,
            ..Default::default()
        };
        o.set_view(&self.view)?;
        Ok(o)
    }

    /// Renders `colouring` (its legend titled `label`) to `out`.
    pub fn render(
        &self,
        mesh: &TriMesh,
        colouring: &render::Colouring,
        label: Option<String>,
        skeleton: Option<&skeleton::Skeleton>,
        adapter: Option<String>,
        out: &Path,
    ) -> Result<()> {
        let o = render::RenderOptions {
            label,
            ..self.options(adapter)?
        };
        let renderer = render::Renderer::new(o.renderer, o.adapter.clone())?;
        let image = pipeline::picture(&renderer, mesh, colouring, skeleton, &o, self.grid)?;
        render::write_png(out, &image)
    }
}
