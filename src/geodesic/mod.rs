//! Geodesic distances by the heat method (Crane, Weischedel & Wardetzky 2013) on the engine's
//! own factorisations: heat flows from the sources for a short time `t = h²` (h the mean
//! edge length), its normalised gradient field is integrated by a Poisson solve. Both
//! systems, `M + tL` and `L + εM`, are factorised once ([`crate::eigen::ShiftedSystem`]), so
//! every further source costs four triangular solves and two passes over the faces.
//!
//! Everything is computed on the mesh's intrinsic Delaunay triangulation ([`intrinsic`]), as
//! in Sharp & Crane's robust variant: on the sliver-filled triangulations of deformed or
//! scanned shapes the plain cotangent operator's negative weights bend the gradient field (a
//! lion pose here came out 31% short on average); the intrinsic one has none.
//!
//! ```
//! let sphere = adf::mesh::icosphere(4);
//! let geodesics = adf::geodesic::HeatGeodesics::new(&sphere).unwrap();
//! let d = geodesics.distances(&[0]).unwrap();
//! // The antipode of a unit sphere's vertex is π away.
//! let far = d.iter().cloned().fold(0.0, f64::max);
//! assert!((far - std::f64::consts::PI).abs() < 0.05 * std::f64::consts::PI);
//! ```

pub mod intrinsic;

use crate::eigen::ShiftedSystem;
use crate::error::{Error, Result};
use crate::mesh::{TriMesh, dot, sub};
use crate::operator::{CsrMatrix, LaplaceBeltrami};
use faer::Mat;
use intrinsic::{FlatFace, IntrinsicTriangulation};

/// The Poisson solve's shift over the operator's natural one (4π/area): the constant null
/// vector of L gets a finite, removable component, every other one moves by ≤ 1e-8
/// relative.
const POISSON_SHIFT: f64 = 1e-8;

/// Right-hand sides solved together (a block keeps the solves BLAS-3 and memory bounded).
const BLOCK: usize = 64;

/// A mesh's heat-method distance solver: factorised once, then asked for any sources.
pub struct HeatGeodesics {
    n: usize,
    faces: Vec<FlatFace>,
    /// Edge flips the intrinsic Delaunay triangulation made.
    flips: usize,
    heat: ShiftedSystem,
    poisson: ShiftedSystem,
    /// The heat step's time t.
    time: f64,
}

impl HeatGeodesics {
    /// Factorises the heat and Poisson systems of a mesh (t = mean edge length², lumped mass).
    pub fn new(mesh: &TriMesh) -> Result<Self> {
        Self::with_time_factor(mesh, 1.0)
    }

    /// As [`Self::new`] with `t = factor · h²` (larger: smoother, less accurate distances).
    pub fn with_time_factor(mesh: &TriMesh, factor: f64) -> Result<Self> {
        if !(factor > 0.0) || !factor.is_finite() {
            return Err(Error::InvalidRequest(format!(
                "the heat method's time factor must be positive, got {factor}"
            )));
        }
        let triangulation = IntrinsicTriangulation::delaunay(mesh)?;
        let faces = triangulation.flat_faces();
        let op = intrinsic_operator(triangulation.num_vertices(), &faces)?;
        let h = mean_edge_length(mesh);
        let time = factor * h * h;
        let systems =
            ShiftedSystem::factorise(&op, &[1.0 / time, POISSON_SHIFT * op.natural_shift()])?;
        let [heat, poisson]: [ShiftedSystem; 2] = systems
            .try_into()
            .map_err(|_| Error::Numerical("expected two factorisations".into()))?;
        Ok(HeatGeodesics {
            n: mesh.num_vertices(),
            faces,
            flips: triangulation.flips,
            heat,
            poisson,
            time,
        })
    }

    /// The heat step's time t.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Edge flips the intrinsic Delaunay triangulation made (0: the mesh was Delaunay).
    pub fn flips(&self) -> usize {
        self.flips
    }

    /// Distance of every vertex to the nearest of `sources` (one field, all sources at once).
    pub fn distances(&self, sources: &[u32]) -> Result<Vec<f64>> {
        self.check_sources(sources)?;
        let mut rhs = Mat::<f64>::zeros(self.n, 1);
        for &s in sources {
            rhs[(s as usize, 0)] = 1.0;
        }
        let d = self.solve_block(rhs, &[sources])?;
        Ok(d.col(0).iter().copied().collect())
    }

    /// Distances from each source separately: column i holds the distances from `sources[i]`.
    pub fn distances_from_each(&self, sources: &[u32]) -> Result<Mat<f64>> {
        self.check_sources(sources)?;
        let mut out = Mat::<f64>::zeros(self.n, sources.len());
        for (b, chunk) in sources.chunks(BLOCK).enumerate() {
            let mut rhs = Mat::<f64>::zeros(self.n, chunk.len());
            for (j, &s) in chunk.iter().enumerate() {
                rhs[(s as usize, j)] = 1.0;
            }
            let groups: Vec<&[u32]> = chunk.iter().map(std::slice::from_ref).collect();
            let d = self.solve_block(rhs, &groups)?;
            out.as_mut()
                .subcols_mut(b * BLOCK, chunk.len())
                .copy_from(d.as_ref());
        }
        Ok(out)
    }

    fn check_sources(&self, sources: &[u32]) -> Result<()> {
        if sources.is_empty() {
            return Err(Error::InvalidRequest(
                "geodesic distances need at least one source vertex".into(),
            ));
        }
        if let Some(&s) = sources.iter().find(|&&s| s as usize >= self.n) {
            return Err(Error::InvalidRequest(format!(
                "source vertex {s} does not exist: the mesh has {} vertices (0 to {})",
                self.n,
                self.n - 1
            )));
        }
        Ok(())
    }

    /// Heat step, normalised gradients, divergence and Poisson solve for a block of columns;
    /// column j's distances are shifted so its `groups[j]` sources are at 0.
    fn solve_block(&self, mut heat: Mat<f64>, groups: &[&[u32]]) -> Result<Mat<f64>> {
        // (M + tL) u = δ  ⇔  (L + M/t) u = δ/t; the scale drops out with the normalisation.
        self.heat.solve_in_place(heat.as_mut());
        let mut div = Mat::<f64>::zeros(self.n, heat.ncols());
        for j in 0..heat.ncols() {
            let u = heat.col(j).try_as_col_major().unwrap().as_slice();
            let d = div
                .col_mut(j)
                .try_as_col_major_mut()
                .unwrap()
                .as_slice_mut();
            self.integrated_divergence(u, d);
        }
        // Δφ = ∇·X with Δ = −L (L positive semi-definite).
        for x in div.as_mut().col_iter_mut().flat_map(|c| c.iter_mut()) {
            *x = -*x;
        }
        self.poisson.solve_in_place(div.as_mut());
        for (j, sources) in groups.iter().enumerate() {
            let col = div.col_mut(j);
            let base = sources
                .iter()
                .map(|&s| col[s as usize])
                .fold(f64::INFINITY, f64::min);
            if !base.is_finite() {
                return Err(Error::Numerical(
                    "the heat method produced a non-finite distance".into(),
                ));
            }
            for x in col.iter_mut() {
                *x = (*x - base).max(0.0);
            }
        }
        Ok(div)
    }

    /// `div[i] = ∫ ∇·X` around vertex i for `X = −∇u/|∇u|` per face (the cotangent formula,
    /// in each intrinsic face's own plane).
    fn integrated_divergence(&self, u: &[f64], div: &mut [f64]) {
        for f in &self.faces {
            let v = f.vertices.map(|v| v as usize);
            let p = &f.corners;
            // ∇u = (1/2A) Σ u_i J e_i, e_i the edge opposite corner i (counter-clockwise)
            // and J the quarter turn; the 1/2A drops out with the normalisation.
            let mut g = [0.0; 2];
            for i in 0..3 {
                let (j, k) = ((i + 1) % 3, (i + 2) % 3);
                let e = [p[k][0] - p[j][0], p[k][1] - p[j][1]];
                g[0] -= u[v[i]] * e[1];
                g[1] += u[v[i]] * e[0];
            }
            let norm = (g[0] * g[0] + g[1] * g[1]).sqrt();
            if !(norm > 0.0) {
                continue;
            }
            let x = [-g[0] / norm, -g[1] / norm];
            // Corner i: ½ [cot θ₁ (e₁ · X) + cot θ₂ (e₂ · X)] with e₁, e₂ its two edges out
            // and θ₁, θ₂ the angles opposite them.
            for i in 0..3 {
                let (j, k) = ((i + 1) % 3, (i + 2) % 3);
                let e1 = [p[j][0] - p[i][0], p[j][1] - p[i][1]];
                let e2 = [p[k][0] - p[i][0], p[k][1] - p[i][1]];
                div[v[i]] += 0.5
                    * (f.cot[k] * (e1[0] * x[0] + e1[1] * x[1])
                        + f.cot[j] * (e2[0] * x[0] + e2[1] * x[1]));
            }
        }
    }
}

/// The cotangent Laplacian and lumped mass of an intrinsic triangulation.
fn intrinsic_operator(n: usize, faces: &[FlatFace]) -> Result<LaplaceBeltrami> {
    let mut stiffness = Vec::with_capacity(12 * faces.len());
    let mut mass = vec![0.0; n];
    for f in faces {
        for i in 0..3 {
            // Corner i's cotangent weighs the edge opposite it.
            let (a, b) = (f.vertices[(i + 1) % 3], f.vertices[(i + 2) % 3]);
            let w = 0.5 * f.cot[i];
            stiffness.push((a, b, -w));
            stiffness.push((b, a, -w));
            stiffness.push((a, a, w));
            stiffness.push((b, b, w));
            mass[f.vertices[i] as usize] += f.area / 3.0;
        }
    }
    if let Some(v) = mass.iter().position(|m| !(*m > 0.0)) {
        return Err(Error::InvalidRequest(format!(
            "vertex {v} is in no face: geodesic distances need every vertex on the surface"
        )));
    }
    let mass = CsrMatrix::from_triplets(
        n,
        mass.iter()
            .enumerate()
            .map(|(i, &m)| (i as u32, i as u32, m))
            .collect(),
    );
    LaplaceBeltrami::from_matrices(CsrMatrix::from_triplets(n, stiffness), mass)
}

/// Mean length of the mesh's edges (each counted once per face side).
pub fn mean_edge_length(mesh: &TriMesh) -> f64 {
    let (mut total, mut count) = (0.0, 0usize);
    for f in &mesh.faces {
        for i in 0..3 {
            let (a, b) = (
                mesh.positions[f[i] as usize],
                mesh.positions[f[(i + 1) % 3] as usize],
            );
            let e = sub(a, b);
            total += dot(e, e).sqrt();
            count += 1;
        }
    }
    if count == 0 {
        0.0
    } else {
        total / count as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Great-circle distances on the unit sphere: exact answer d = acos(p·q).
    #[test]
    fn sphere_distances_match_great_circles() {
        let sphere = crate::mesh::icosphere(5);
        let g = HeatGeodesics::new(&sphere).unwrap();
        let d = g.distances(&[0]).unwrap();
        let p0 = sphere.positions[0];
        let (mut err, mut count) = (0.0, 0);
        for (v, p) in sphere.positions.iter().enumerate() {
            let exact = dot(*p, p0).clamp(-1.0, 1.0).acos();
            err += (d[v] - exact).abs();
            count += 1;
        }
        let mean = err / count as f64;
        assert!(mean < 0.01 * std::f64::consts::PI, "mean error {mean}");
        assert_eq!(d[0], 0.0);
    }
}
