//! Stage 4: the Auto Diffusion Function (paper eq. 1).
//!
//! `ADF_t(x) = Σ_{i≥1} exp(−t λ_i/λ₁) φ_i(x)²` with M-orthonormal φ, summing every i whose
//! weight is at least δ (default 0.01). Dividing by λ₁ makes it scale-invariant up to the
//! factor 1/area that M-normalisation gives φ²: scaling a mesh by s multiplies ADF by 1/s².
//! A cut that would fall inside a cluster of near-equal eigenvalues (relative spread below
//! `cluster_rtol`) is moved past the cluster, since its members are an arbitrary basis of one
//! eigenspace and only the whole cluster is invariant.
//!
//! ```
//! use adf::field::{self, AdfOptions};
//! use adf::operator::{LaplaceBeltrami, MassKind};
//! let op = LaplaceBeltrami::new(&adf::mesh::icosphere(3), MassKind::Lumped).unwrap();
//! let options = AdfOptions::default();
//! let pairs = field::solve_for_adf(&op, 0.5, &options, adf::eigen::Backend::Cpu,
//!     &Default::default(), &adf::progress::Progress::hidden()).unwrap();
//! let adf = field::adf(&pairs, 0.5, &options).unwrap();
//! assert_eq!(adf.pairs_used, 15); // l = 1, 2, 3 on the sphere
//! ```

use crate::eigen::{self, Backend, EigenOptions, Eigenpairs};
use crate::error::{Error, Result};
use crate::mesh::{Component, TriMesh};
use crate::operator::LaplaceBeltrami;
use crate::progress::Progress;
use serde::Serialize;

/// Parameters of the ADF truncation.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct AdfOptions {
    /// Smallest weight `exp(−tλ_i/λ₁)` still summed (paper: 0.01).
    pub delta: f64,
    /// Consecutive eigenvalues closer than this (relative) count as one cluster.
    pub cluster_rtol: f64,
}

impl Default for AdfOptions {
    fn default() -> Self {
        AdfOptions {
            delta: 0.01,
            cluster_rtol: 1e-3,
        }
    }
}

/// One ADF_t on every vertex.
#[derive(Clone, Debug)]
pub struct AdfField {
    /// The scale t.
    pub t: f64,
    /// Per-vertex values.
    pub values: Vec<f64>,
    /// Eigenpairs summed (i = 1..=pairs_used; the constant φ₀ is left out as in the paper).
    pub pairs_used: usize,
    /// True when the δ cut was moved to complete a cluster.
    pub cluster_extended: bool,
}

/// Largest eigenvalue with weight ≥ δ: `λ₁·ln(1/δ)/t`.
pub fn cutoff_eigenvalue(lambda1: f64, t: f64, delta: f64) -> f64 {
    lambda1 * (1.0 / delta).ln() / t
}

/// How many pairs i ≥ 1 the ADF at `t` sums, and whether the cut was moved past a cluster.
/// `None` when the computed spectrum does not reach past the cut (more pairs are needed).
pub fn pairs_needed(values: &[f64], t: f64, options: &AdfOptions) -> Option<(usize, bool)> {
    let lambda1 = *values.get(1)?;
    let cut = cutoff_eigenvalue(lambda1, t, options.delta);
    // last index i ≥ 1 with weight ≥ δ
    let mut last = 0;
    while last + 1 < values.len() && values[last + 1] <= cut {
        last += 1;
    }
    if last + 1 >= values.len() {
        return None;
    }
    let mut extended = false;
    while values[last + 1] <= values[last] * (1.0 + options.cluster_rtol) {
        last += 1;
        extended = true;
        if last + 1 >= values.len() {
            return None;
        }
    }
    Some((last, extended))
}

/// Computes ADF_t from eigenpairs that reach far enough (see [`solve_for_adf`]).
pub fn adf(pairs: &Eigenpairs, t: f64, options: &AdfOptions) -> Result<AdfField> {
    if !(t > 0.0 && t.is_finite()) {
        return Err(Error::InvalidRequest(format!(
            "t must be positive, got {t}"
        )));
    }
    let lambda1 = pairs.lambda1().filter(|&l| l > 0.0).ok_or_else(|| {
        Error::InvalidRequest("the ADF needs λ₁ > 0 (at least two eigenpairs)".into())
    })?;
    let (used, extended) = pairs_needed(&pairs.values, t, options).ok_or_else(|| {
        Error::InvalidRequest(format!(
            "ADF at t = {t} needs eigenvalues up to {:.4e} but only {} pairs (up to {:.4e}) were computed",
            cutoff_eigenvalue(lambda1, t, options.delta),
            pairs.len(),
            pairs.values.last().unwrap()
        ))
    })?;
    if used == 0 {
        // exp(−tλ₁/λ₁) = e^{−t} < δ: the sum would be empty and the ADF identically 0.
        return Err(Error::InvalidRequest(format!(
            "ADF at t = {t} sums no eigenpair: its largest weight e^(-t) = {:.4} is below δ = {}; \
             use t ≤ ln(1/δ) = {:.3} (or a smaller --delta)",
            (-t).exp(),
            options.delta,
            (1.0 / options.delta).ln()
        )));
    }
    let n = pairs.vectors.nrows();
    let mut values = vec![0.0; n];
    for i in 1..=used {
        let w = (-t * pairs.values[i] / lambda1).exp();
        let col = pairs.vectors.col(i);
        for (x, v) in values.iter_mut().enumerate() {
            let p = col[x];
            *v += w * p * p;
        }
    }
    Ok(AdfField {
        t,
        values,
        pairs_used: used,
        cluster_extended: extended,
    })
}

/// Solves for as many eigenpairs as ADF at the smallest `t_min` needs: a first small solve
/// finds λ₁, Weyl's law `N(λ) ≈ Aλ/4π` sizes the second, which grows until the spectrum
/// passes the cut (and its cluster). The factorisation is shared by all solves.
pub fn solve_for_adf(
    op: &LaplaceBeltrami,
    t_min: f64,
    options: &AdfOptions,
    backend: Backend,
    eigen_options: &EigenOptions,
    progress: &Progress,
) -> Result<Eigenpairs> {
    let n = op.n();
    let mut solver = eigen::solver(op, backend, eigen_options, progress)?;
    let mut k = n.min(16);
    loop {
        let pairs = solver.solve(k, progress)?;
        if pairs_needed(&pairs.values, t_min, options).is_some() {
            return Ok(pairs);
        }
        if k == n {
            // Every pair is known: the cut must stay below the largest eigenvalue.
            let lambda1 = pairs.values.get(1).copied().unwrap_or(0.0);
            let largest = pairs.values.last().copied().unwrap_or(0.0);
            let t_max = (1.0 / options.delta).ln();
            let t_ok = 1.01 * lambda1 * t_max / largest.max(f64::MIN_POSITIVE);
            let possible = if !(lambda1 > 0.0) || t_ok > t_max {
                "; no t works on this mesh (its non-zero eigenvalues are one cluster)".to_string()
            } else {
                // Three significant digits, rounded up (so the t printed does work).
                let exponent = t_ok.log10().floor() as i32 - 2;
                let unit = 10f64.powi(exponent);
                format!(
                    "; the smallest t these {n} eigenpairs support is about {:.*}",
                    (-exponent).max(0) as usize,
                    (t_ok / unit).ceil() * unit
                )
            };
            return Err(Error::TooSmall(format!(
                "the mesh has only {n} vertices: ADF at t = {t_min} needs more eigenpairs than exist{possible}; use a larger t or a finer mesh"
            )));
        }
        let lambda1 = pairs.values[1].max(f64::MIN_POSITIVE);
        let cut = cutoff_eigenvalue(lambda1, t_min, options.delta);
        let last = *pairs.values.last().unwrap();
        let weyl = (op.area * cut / (4.0 * std::f64::consts::PI) * 1.15) as usize + 16;
        let grow = ((k as f64) * (cut / last.max(f64::MIN_POSITIVE)) * 1.2) as usize + 8;
        let next = if k <= 16 {
            weyl.max(grow)
        } else {
            grow.max(k + k / 2)
        };
        k = next.min(n).max(k + 1);
    }
}

/// Feature points: strict local maxima over the 1-ring, ties broken by vertex id (the same
/// total order the Reeb graph uses).
pub fn feature_points(mesh: &TriMesh, values: &[f64]) -> Vec<u32> {
    let (offsets, nbrs) = mesh.vertex_neighbours();
    let above = |a: usize, b: usize| (values[a], a) > (values[b], b);
    (0..mesh.num_vertices())
        .filter(|&v| {
            let ring = &nbrs[offsets[v]..offsets[v + 1]];
            !ring.is_empty() && ring.iter().all(|&u| above(v, u as usize))
        })
        .map(|v| v as u32)
        .collect()
}

/// One connected component with its own operator and eigenpairs.
pub struct SpectrumPart {
    /// The component and its way back to the whole mesh.
    pub component: Component,
    /// Its Laplace–Beltrami operator.
    pub op: LaplaceBeltrami,
    /// Its eigenpairs; `None` when it has too few vertices for the ADF at the smallest t
    /// (its values are then NaN, see [`Spectra::solve`]).
    pub pairs: Option<Eigenpairs>,
}

/// A mesh's spectra, one per connected component: each component is analysed as a mesh of
/// its own, so its own λ₁ scales its ADF. A connected mesh gives one part, equal to solving
/// it directly.
pub struct Spectra {
    /// Vertices of the whole mesh.
    pub vertices: usize,
    /// Faces of the whole mesh.
    pub faces: usize,
    /// Largest component (by area) first.
    pub parts: Vec<SpectrumPart>,
    /// What was left out, one sentence each.
    pub notes: Vec<String>,
    /// Seconds building the operators.
    pub operator_seconds: f64,
    /// Seconds in the eigensolver.
    pub solve_seconds: f64,
}

impl Spectra {
    /// Solves every component for the ADF down to `t_min` (see [`solve_for_adf`]). A
    /// component other than the largest that is too small for `t_min` is left out with a
    /// note (its ADF values are NaN); the largest being too small is an error.
    pub fn solve(
        mesh: &TriMesh,
        mass: crate::operator::MassKind,
        t_min: f64,
        options: &AdfOptions,
        backend: Backend,
        eigen_options: &EigenOptions,
        progress: &Progress,
    ) -> Result<Spectra> {
        Self::solve_each(mesh, mass, |op| {
            solve_for_adf(op, t_min, options, backend, eigen_options, progress)
        })
    }

    /// The lowest `k` eigenpairs of every component (see [`eigen::solve`]), with the same
    /// rule for components too small for `k`.
    pub fn solve_k(
        mesh: &TriMesh,
        mass: crate::operator::MassKind,
        k: usize,
        backend: Backend,
        eigen_options: &EigenOptions,
        progress: &Progress,
    ) -> Result<Spectra> {
        Self::solve_each(mesh, mass, |op| {
            eigen::solve(op, k, backend, eigen_options, progress)
        })
    }

    /// One operator and one `solve` per component, largest first.
    fn solve_each(
        mesh: &TriMesh,
        mass: crate::operator::MassKind,
        solve: impl Fn(&LaplaceBeltrami) -> Result<Eigenpairs>,
    ) -> Result<Spectra> {
        let components = mesh.connected_components();
        let count = components.len();
        let (mut operator_seconds, mut solve_seconds) = (0.0, 0.0);
        let mut parts = Vec::with_capacity(count);
        let mut notes = Vec::new();
        for (i, component) in components.into_iter().enumerate() {
            let t0 = std::time::Instant::now();
            let op = LaplaceBeltrami::new(&component.mesh, mass)?;
            operator_seconds += t0.elapsed().as_secs_f64();
            let t1 = std::time::Instant::now();
            let pairs = match solve(&op) {
                Ok(p) => Some(p),
                Err(Error::TooSmall(m)) if i > 0 => {
                    notes.push(format!(
                        "component {} of {count} ({} vertices) left out: {m}",
                        i + 1,
                        component.mesh.num_vertices()
                    ));
                    None
                }
                Err(e) if count > 1 => return Err(in_component(e, i, count)),
                Err(e) => return Err(e),
            };
            solve_seconds += t1.elapsed().as_secs_f64();
            parts.push(SpectrumPart {
                component,
                op,
                pairs,
            });
        }
        Ok(Spectra {
            vertices: mesh.num_vertices(),
            faces: mesh.num_faces(),
            parts,
            notes,
            operator_seconds,
            solve_seconds,
        })
    }

    /// The largest component's eigenpairs (a connected mesh's only ones).
    pub fn main(&self) -> &Eigenpairs {
        self.parts[0]
            .pairs
            .as_ref()
            .expect("the largest component is always solved")
    }

    /// The parts that were solved, with their eigenpairs.
    pub fn solved(&self) -> impl Iterator<Item = (&SpectrumPart, &Eigenpairs)> {
        self.parts
            .iter()
            .filter_map(|p| p.pairs.as_ref().map(|e| (p, e)))
    }

    /// λ₁ of every solved component, largest component first.
    pub fn lambda1s(&self) -> Vec<f64> {
        self.solved().map(|(_, e)| e.values[1]).collect()
    }

    /// Largest relative residual over all components.
    pub fn max_residual(&self) -> f64 {
        self.solved()
            .map(|(_, e)| e.max_residual())
            .fold(0.0, f64::max)
    }

    /// The widest Krylov basis of the components' solves (0 where none was iterative).
    pub fn basis_size(&self) -> usize {
        self.solved()
            .map(|(_, e)| e.stats.basis_size)
            .max()
            .unwrap_or(0)
    }

    /// Eigenpairs computed over all components.
    pub fn eigenpairs(&self) -> usize {
        self.solved().map(|(_, e)| e.len()).sum()
    }

    /// ADF_t over the whole mesh, each component on its own scale (NaN where a component
    /// was left out). `pairs_used` is the largest component's; `cluster_extended` any's.
    pub fn adf(&self, t: f64, options: &AdfOptions) -> Result<AdfField> {
        let mut values = vec![f64::NAN; self.vertices];
        let mut merged: Option<AdfField> = None;
        for (part, pairs) in self.solved() {
            let f = adf(pairs, t, options)?;
            for (local, &v) in part.component.vertices.iter().enumerate() {
                values[v as usize] = f.values[local];
            }
            match &mut merged {
                None => merged = Some(f),
                Some(m) => m.cluster_extended |= f.cluster_extended,
            }
        }
        let mut m = merged.expect("the largest component is always solved");
        m.values = values;
        Ok(m)
    }
}

/// Prefixes "component i of n" (1-based in the message) to an error about one component.
pub fn in_component(e: Error, i: usize, count: usize) -> Error {
    let at = format!("component {} of {count}", i + 1);
    match e {
        Error::InvalidMesh { context, message } => Error::InvalidMesh {
            context,
            message: format!("{at}: {message}"),
        },
        Error::InvalidRequest(m) => Error::InvalidRequest(format!("{at}: {m}")),
        Error::TooSmall(m) => Error::TooSmall(format!("{at}: {m}")),
        Error::Numerical(m) => Error::Numerical(format!("{at}: {m}")),
        other => other,
    }
}
