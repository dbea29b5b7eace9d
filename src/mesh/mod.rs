//! Stage 1: triangle meshes — reading (OBJ, OFF, PLY), generating, and checking topology.
//!
//! A [`TriMesh`] is exactly what the file said: every vertex in file order (also unreferenced
//! ones) and every face, polygons fan-triangulated. [`TriMesh::report`] measures what it is
//! (manifoldness, boundary, components, genus, degenerate faces), and
//! [`TriMesh::check_analysable`] turns that report into a clear error for the spectral stages.
//!
//! ```
//! let torus = adf::mesh::torus(1.0, 0.3, 32, 16);
//! let report = torus.report();
//! assert_eq!((report.euler, report.genus), (0, Some(1)));
//! assert!(torus.check_analysable().is_ok());
//! ```

mod clean;
mod generate;
mod read;
mod topology;
mod winding;
pub use clean::{Component, Components, Prepared};

pub use generate::{grid_square, icosphere, jittered, shuffled, subdivided, torus};
pub use read::load;
pub use topology::{ComponentSize, LISTED_COMPONENTS, MeshReport};
pub use winding::winding_numbers;

use crate::error::{Error, Result};

/// A triangle mesh: vertex positions and faces as vertex-index triples.
#[derive(Clone, Debug, PartialEq)]
pub struct TriMesh {
    /// Vertex positions, in input order.
    pub positions: Vec<[f64; 3]>,
    /// Triangles as indices into `positions`, counter-clockwise seen from outside.
    pub faces: Vec<[u32; 3]>,
    /// Where the mesh came from (file name or generator), used in error messages.
    pub name: String,
}

impl TriMesh {
    /// Builds a mesh from positions and faces, checking that indices are in range and
    /// coordinates finite.
    pub fn new(
        positions: Vec<[f64; 3]>,
        faces: Vec<[u32; 3]>,
        name: impl Into<String>,
    ) -> Result<Self> {
        let name = name.into();
        if let Some((i, p)) = positions
            .iter()
            .enumerate()
            .find(|(_, p)| p.iter().any(|c| !c.is_finite()))
        {
            return Err(Error::InvalidMesh {
                context: name,
                message: format!("vertex {i} has a non-finite coordinate {p:?}"),
            });
        }
        let n = positions.len();
        if let Some((f, t)) = faces
            .iter()
            .enumerate()
            .find(|(_, t)| t.iter().any(|&v| v as usize >= n))
        {
            return Err(Error::InvalidMesh {
                context: name,
                message: format!(
                    "face {f} refers to vertex {t:?} but the mesh has only {n} vertices"
                ),
            });
        }
        Ok(TriMesh {
            positions,
            faces,
            name,
        })
    }

    /// Number of vertices (including unreferenced ones).
    pub fn num_vertices(&self) -> usize {
        self.positions.len()
    }

    /// Number of triangles.
    pub fn num_faces(&self) -> usize {
        self.faces.len()
    }

    /// The enclosed volume with the faces' winding (negative: the faces point inwards).
    pub fn signed_volume(&self) -> f64 {
        self.faces
            .iter()
            .map(|f| {
                let [a, b, c] = f.map(|v| self.positions[v as usize]);
                dot(a, cross(b, c)) / 6.0
            })
            .sum()
    }

    /// Total surface area.
    pub fn area(&self) -> f64 {
        self.faces.iter().map(|f| self.face_area(f)).sum()
    }

    /// Area of one triangle.
    pub fn face_area(&self, f: &[u32; 3]) -> f64 {
        let [a, b, c] = f.map(|v| self.positions[v as usize]);
        0.5 * norm(cross(sub(b, a), sub(c, a)))
    }

    /// Applies `p ↦ s·R·p + t` to every vertex (R a rotation given as a row-major 3×3 matrix).
    pub fn transformed(
        &self,
        rotation: [[f64; 3]; 3],
        scale: f64,
        translation: [f64; 3],
    ) -> TriMesh {
        let positions = self
            .positions
            .iter()
            .map(|p| {
                let mut q = [0.0; 3];
                for (r, qr) in q.iter_mut().enumerate() {
                    *qr = scale
                        * (rotation[r][0] * p[0] + rotation[r][1] * p[1] + rotation[r][2] * p[2])
                        + translation[r];
                }
                q
            })
            .collect();
        TriMesh {
            positions,
            faces: self.faces.clone(),
            name: self.name.clone(),
        }
    }

    /// Vertex adjacency (1-rings) as compressed rows: `neighbours[offsets[v]..offsets[v+1]]`.
    pub fn vertex_neighbours(&self) -> (Vec<usize>, Vec<u32>) {
        let n = self.num_vertices();
        let mut pairs: Vec<(u32, u32)> = Vec::with_capacity(self.faces.len() * 6);
        for f in &self.faces {
            for e in 0..3 {
                let (a, b) = (f[e], f[(e + 1) % 3]);
                if a != b {
                    pairs.push((a, b));
                    pairs.push((b, a));
                }
            }
        }
        pairs.sort_unstable();
        pairs.dedup();
        let mut offsets = vec![0usize; n + 1];
        for &(a, _) in &pairs {
            offsets[a as usize + 1] += 1;
        }
        for v in 0..n {
            offsets[v + 1] += offsets[v];
        }
        (offsets, pairs.into_iter().map(|(_, b)| b).collect())
    }
}

impl TriMesh {
    /// Area-weighted unit vertex normals (outwards for an outward-oriented mesh; zero at a
    /// vertex whose faces have no area).
    pub fn vertex_normals(&self) -> Vec<[f64; 3]> {
        let mut n = vec![[0.0; 3]; self.num_vertices()];
        for f in &self.faces {
            let [a, b, c] = f.map(|v| self.positions[v as usize]);
            let w = cross(sub(b, a), sub(c, a));
            for &i in f {
                for d in 0..3 {
                    n[i as usize][d] += w[d];
                }
            }
        }
        for v in &mut n {
            let l = norm(*v);
            if l > 0.0 {
                *v = v.map(|x| x / l);
            }
        }
        n
    }
}

pub(crate) fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

pub(crate) fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

pub(crate) fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// The centroid of a set of points and their principal axes (unit, largest spread first):
/// the eigenvectors of `Σ (p − c)(p − c)ᵀ`, unweighted (the renderer's view uses the
/// area-weighted, signed axes of the surface instead).
pub(crate) fn vertex_principal_axes(positions: &[[f64; 3]]) -> ([f64; 3], [[f64; 3]; 3]) {
    let n = positions.len().max(1);
    let centre = [0, 1, 2].map(|d| positions.iter().map(|x| x[d]).sum::<f64>() / n as f64);
    let mut cov = nalgebra::Matrix3::<f64>::zeros();
    for x in positions {
        let r = sub(*x, centre);
        for i in 0..3 {
            for j in 0..3 {
                cov[(i, j)] += r[i] * r[j];
            }
        }
    }
    let eig = cov.symmetric_eigen();
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let axes = order.map(|a| {
        let v = eig.eigenvectors.column(a);
        [v[0], v[1], v[2]]
    });
    (centre, axes)
}

pub(crate) fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}
