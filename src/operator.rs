//! Stage 2: the discrete Laplace–Beltrami operator — cotangent stiffness `L` and mass `M`.
//!
//! Conventions: `L_ij = −½(cot α_ij + cot β_ij)` for each edge ij (α, β the angles opposite
//! it), `L_ii = −Σ_j L_ij`, so `L` is symmetric positive semi-definite with `L·1 = 0`; open
//! boundaries get natural (Neumann) conditions. Cotangents and areas are computed from edge
//! lengths; where some triangle is degenerate or a sliver (its triangle inequality holds by
//! less than ε = 10⁻⁶ × the mean edge length), every edge length is first increased by the
//! same δ ≤ ε so that all triangles satisfy it by at least ε — the *intrinsic mollification*
//! of Sharp & Crane, "A Laplacian for Nonmanifold Triangle Meshes" (SGP 2020). Every triangle
//! then has positive area and bounded cotangents (|cot| ≲ √(mean edge / ε) ≈ 10³), `L` stays
//! positive semi-definite, no NaN or ∞ can arise, and meshes without slivers are untouched. `M` is the barycentric lumped mass (a third
//! of each incident triangle's area per vertex) or the consistent P1 FEM mass. The
//! generalised problem `L φ = λ M φ` then has, on the unit sphere, eigenvalues → l(l+1).
//!
//! ```
//! use adf::operator::{LaplaceBeltrami, MassKind};
//! let sphere = adf::mesh::icosphere(3);
//! let op = LaplaceBeltrami::new(&sphere, MassKind::Lumped).unwrap();
//! // L annihilates constants; M sums to the area (≈ 4π).
//! let (ones, mut y) = (vec![1.0; op.n()], vec![0.0; op.n()]);
//! op.apply_stiffness(&ones, &mut y);
//! assert!(y.iter().all(|v| v.abs() < 1e-12));
//! assert!((op.area - 4.0 * std::f64::consts::PI).abs() < 0.1);
//! ```

use crate::error::{Error, Result};
use crate::mesh::{TriMesh, norm, sub};
use serde::Serialize;

/// Which mass matrix to build.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum MassKind {
    /// Diagonal, area/3 of each incident triangle (the default).
    #[default]
    Lumped,
    /// Consistent P1 finite-element mass: `A/6` on the diagonal, `A/12` off it, per triangle.
    Fem,
}

/// A square sparse matrix in compressed-row form with sorted column indices per row.
#[derive(Clone, Debug, PartialEq)]
pub struct CsrMatrix {
    /// Dimension.
    pub n: usize,
    /// Row `i` occupies `row_ptr[i]..row_ptr[i+1]` of `cols` / `vals`.
    pub row_ptr: Vec<usize>,
    /// Column indices.
    pub cols: Vec<u32>,
    /// Values.
    pub vals: Vec<f64>,
}

impl CsrMatrix {
    /// Assembles from (row, col, value) triplets, summing duplicates.
    pub fn from_triplets(n: usize, mut t: Vec<(u32, u32, f64)>) -> Self {
        t.sort_unstable_by_key(|&(r, c, _)| (r, c));
        let mut row_ptr = vec![0usize; n + 1];
        let mut cols = Vec::with_capacity(t.len());
        let mut vals: Vec<f64> = Vec::with_capacity(t.len());
        let mut last: Option<(u32, u32)> = None;
        for (r, c, v) in t {
            if last == Some((r, c)) {
                *vals.last_mut().unwrap() += v;
            } else {
                cols.push(c);
                vals.push(v);
                row_ptr[r as usize + 1] += 1;
                last = Some((r, c));
            }
        }
        for i in 0..n {
            row_ptr[i + 1] += row_ptr[i];
        }
        CsrMatrix {
            n,
            row_ptr,
            cols,
            vals,
        }
    }

    /// Number of stored entries.
    pub fn nnz(&self) -> usize {
        self.vals.len()
    }

    /// `y = A x` for one vector.
    pub fn apply(&self, x: &[f64], y: &mut [f64]) {
        for (i, yi) in y.iter_mut().enumerate().take(self.n) {
            let r = self.row_ptr[i]..self.row_ptr[i + 1];
            *yi = self.vals[r.clone()]
                .iter()
                .zip(&self.cols[r])
                .map(|(v, &c)| v * x[c as usize])
                .sum();
        }
    }

    /// Entry (i, j), zero where not stored.
    pub fn get(&self, i: usize, j: usize) -> f64 {
        let r = self.row_ptr[i]..self.row_ptr[i + 1];
        match self.cols[r.clone()].binary_search(&(j as u32)) {
            Ok(p) => self.vals[r.start + p],
            Err(_) => 0.0,
        }
    }
}

/// The mass matrix.
#[derive(Clone, Debug, PartialEq)]
pub enum Mass {
    /// Diagonal entries.
    Lumped(Vec<f64>),
    /// Sparse consistent mass.
    Fem(CsrMatrix),
}

/// Columns [`LaplaceBeltrami::apply_stiffness_columns`] takes at once.
pub const STIFFNESS_COLUMNS: usize = 8;

impl Mass {
    /// `y = M x` for one vector.
    pub fn apply(&self, x: &[f64], y: &mut [f64]) {
        match self {
            Mass::Lumped(d) => {
                for ((yi, xi), di) in y.iter_mut().zip(x).zip(d) {
                    *yi = di * xi;
                }
            }
            Mass::Fem(m) => m.apply(x, y),
        }
    }

    /// Which kind this is.
    pub fn kind(&self) -> MassKind {
        match self {
            Mass::Lumped(_) => MassKind::Lumped,
            Mass::Fem(_) => MassKind::Fem,
        }
    }
}

/// The pair (L, M) of a mesh.
#[derive(Clone, Debug)]
pub struct LaplaceBeltrami {
    /// Cotangent stiffness, symmetric, diagonal included.
    pub stiffness: CsrMatrix,
    /// Mass.
    pub mass: Mass,
    /// Total area (Σ M).
    pub area: f64,
    /// Triangles whose triangle inequality held by less than ε (slivers, zero-area faces).
    pub mollified_faces: usize,
    /// δ added to every edge length (0 when no triangle needed it).
    pub mollification: f64,
    /// `L_ii − Σ_{j≠i} w_ij` per row for an operator given as matrices
    /// ([`LaplaceBeltrami::from_matrices`]) whose rows need not sum to zero (e.g. `L + εM`);
    /// empty for a mesh's operator (`L·1 = 0`).
    pub diagonal_excess: Vec<f64>,
}

/// ε of the mollification, relative to the mean edge length (Sharp & Crane's default).
pub const MOLLIFY_EPSILON: f64 = 1e-6;

/// Edge lengths of a face: `l[k]` is the length of the edge opposite corner k.
fn opposite_lengths(mesh: &TriMesh, f: &[u32; 3]) -> [f64; 3] {
    let p = f.map(|v| mesh.positions[v as usize]);
    [0, 1, 2].map(|k| norm(sub(p[(k + 2) % 3], p[(k + 1) % 3])))
}

/// Finite entries and `|A_ij − A_ji| ≤ 1e-10 · max|A|`, or an error naming the first pair.
fn check_symmetric(a: &CsrMatrix, name: &str) -> Result<()> {
    if let Some(p) = a.vals.iter().position(|v| !v.is_finite()) {
        return Err(Error::InvalidRequest(format!(
            "{name} has a non-finite entry ({})",
            a.vals[p]
        )));
    }
    let scale = a.vals.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    for i in 0..a.n {
        for p in a.row_ptr[i]..a.row_ptr[i + 1] {
            let j = a.cols[p] as usize;
            let (v, w) = (a.vals[p], a.get(j, i));
            if (v - w).abs() > SYMMETRY_TOLERANCE * scale {
                return Err(Error::InvalidRequest(format!(
                    "{name} is not symmetric: {name}[{i},{j}] = {v:e} but {name}[{j},{i}] = {w:e} \
                     (tolerance {SYMMETRY_TOLERANCE:e} × max|{name}|)"
                )));
            }
        }
    }
    Ok(())
}

/// Relative asymmetry accepted in matrices given to [`LaplaceBeltrami::from_matrices`].
pub const SYMMETRY_TOLERANCE: f64 = 1e-10;

/// Area from edge lengths (Kahan's stable Heron formula).
fn heron(l: [f64; 3]) -> f64 {
    let mut s = l;
    s.sort_by(|a, b| b.total_cmp(a));
    let [a, b, c] = s;
    let q = (a + (b + c)) * (c - (a - b)) * (c + (a - b)) * (a + (b - c));
    0.25 * q.max(0.0).sqrt()
}

impl LaplaceBeltrami {
    /// Builds L and M for a mesh, mollifying slivers and zero-area triangles (module docs).
    /// A vertex left with zero mass is an error.
    pub fn new(mesh: &TriMesh, mass: MassKind) -> Result<Self> {
        let n = mesh.num_vertices();
        // Squared lengths and areas must stay far from f64's range limits.
        let size = mesh.bbox_diagonal();
        if !(1e-60..=1e60).contains(&size) {
            return Err(Error::InvalidMesh {
                context: mesh.name.clone(),
                message: format!(
                    "the mesh spans {size:e} units, beyond what f64 squared lengths and areas \
                     can hold (1e-60 to 1e60); rescale it (λ scales by 1/s², the ADF by 1/s²)"
                ),
            });
        }
        let mut lt: Vec<(u32, u32, f64)> = Vec::with_capacity(mesh.faces.len() * 12);
        let mut mt: Vec<(u32, u32, f64)> = Vec::new();
        let mut lumped = vec![0.0; n];
        // Mollification: the smallest δ giving every triangle a margin of at least ε.
        let (mut sum, mut count) = (0.0, 0usize);
        for f in &mesh.faces {
            let l = opposite_lengths(mesh, f);
            sum += l.iter().sum::<f64>();
            count += 3;
        }
        let epsilon = MOLLIFY_EPSILON * sum / count.max(1) as f64;
        let (mut delta, mut mollified) = (0.0f64, 0);
        for f in &mesh.faces {
            let l = opposite_lengths(mesh, f);
            let margin = (0..3)
                .map(|k| l[(k + 1) % 3] + l[(k + 2) % 3] - l[k])
                .fold(f64::INFINITY, f64::min);
            if margin < epsilon {
                mollified += 1;
                delta = delta.max(epsilon - margin);
            }
        }
        for f in &mesh.faces {
            let l = opposite_lengths(mesh, f).map(|x| x + delta);
            let area = heron(l);
            if !(area > 0.0) {
                // Only when every edge of the mesh has length 0 (ε = 0): nothing to add.
                continue;
            }
            for k in 0..3 {
                // The angle at corner k is opposite edge (i, j), of length l[k].
                let (i, j) = ((k + 1) % 3, (k + 2) % 3);
                let cot = (l[i] * l[i] + l[j] * l[j] - l[k] * l[k]) / (4.0 * area);
                let w = 0.5 * cot;
                let (a, b) = (f[i], f[j]);
                lt.push((a, b, -w));
                lt.push((b, a, -w));
                lt.push((a, a, w));
                lt.push((b, b, w));
            }
            for &v in f {
                lumped[v as usize] += area / 3.0;
            }
            if mass == MassKind::Fem {
                for a in 0..3 {
                    for b in 0..3 {
                        mt.push((f[a], f[b], if a == b { area / 6.0 } else { area / 12.0 }));
                    }
                }
            }
        }
        if let Some(v) = lumped.iter().position(|&m| !(m > 0.0)) {
            return Err(Error::InvalidMesh {
                context: mesh.name.clone(),
                message: format!("vertex {v} has no non-degenerate triangle around it (zero mass)"),
            });
        }
        let area: f64 = lumped.iter().sum();
        // Cannot happen after the checks above; a NaN here would poison every later stage.
        if !(area.is_finite() && lt.iter().all(|t| t.2.is_finite())) {
            return Err(Error::Numerical(format!(
                "{}: the operator has non-finite entries; please report this mesh",
                mesh.name
            )));
        }
        let mass = match mass {
            MassKind::Lumped => Mass::Lumped(lumped),
            MassKind::Fem => Mass::Fem(CsrMatrix::from_triplets(n, mt)),
        };
        Ok(LaplaceBeltrami {
            stiffness: CsrMatrix::from_triplets(n, lt),
            mass,
            area,
            mollified_faces: mollified,
            mollification: delta,
            diagonal_excess: Vec::new(),
        })
    }

    /// Dimension (number of vertices).
    pub fn n(&self) -> usize {
        self.stiffness.n
    }

    /// `y = L x` in edge-difference form `Σ_j w_ij (x_i − x_j)` (plus the diagonal excess of
    /// an operator given as matrices): exact zero on constants and no cancellation between
    /// a large diagonal and its row, which keeps small eigenvalues' relative accuracy.
    pub fn apply_stiffness(&self, x: &[f64], y: &mut [f64]) {
        let l = &self.stiffness;
        for i in 0..l.n {
            let xi = x[i];
            let mut s = 0.0;
            for p in l.row_ptr[i]..l.row_ptr[i + 1] {
                let j = l.cols[p] as usize;
                if j != i {
                    s -= l.vals[p] * (xi - x[j]);
                }
            }
            y[i] = s + self.diagonal_excess.get(i).map_or(0.0, |d| d * xi);
        }
    }

    /// [`Self::apply_stiffness`] on up to [`STIFFNESS_COLUMNS`] columns at once, each column
    /// rounded exactly as alone: one pass over L's entries serves them all, and those
    /// entries (12 bytes each against 8 per vector entry) are most of what a product with
    /// one column reads.
    pub fn apply_stiffness_columns(&self, x: &[&[f64]], y: &mut [&mut [f64]]) {
        let w = x.len();
        assert!(w <= STIFFNESS_COLUMNS && y.len() == w, "{w} columns");
        let l = &self.stiffness;
        for i in 0..l.n {
            let mut xi = [0.0; STIFFNESS_COLUMNS];
            for c in 0..w {
                xi[c] = x[c][i];
            }
            let mut s = [0.0; STIFFNESS_COLUMNS];
            for p in l.row_ptr[i]..l.row_ptr[i + 1] {
                let j = l.cols[p] as usize;
                if j != i {
                    let v = l.vals[p];
                    for c in 0..w {
                        s[c] -= v * (xi[c] - x[c][j]);
                    }
                }
            }
            let excess = self.diagonal_excess.get(i);
            for c in 0..w {
                y[c][i] = s[c] + excess.map_or(0.0, |d| d * xi[c]);
            }
        }
    }

    /// An operator from given matrices: `L` symmetric positive semi-definite, `M` symmetric
    /// positive definite (diagonal → lumped, else a general sparse mass), both n×n CSR,
    /// duplicates summed. Checked: square and matching shapes, finite entries, symmetry to
    /// `1e-10 × max|entry|`, positive diagonals, rows of `L` that do not sum to zero kept
    /// exactly (as [`LaplaceBeltrami::diagonal_excess`]). Indefiniteness beyond that shows
    /// in the factorisation or in negative eigenvalues (see [`crate::pipeline::eigsh`]).
    pub fn from_matrices(stiffness: CsrMatrix, mass: CsrMatrix) -> Result<Self> {
        let n = stiffness.n;
        if mass.n != n {
            return Err(Error::InvalidRequest(format!(
                "L is {n}×{n} but M is {}×{}",
                mass.n, mass.n
            )));
        }
        check_symmetric(&stiffness, "L")?;
        check_symmetric(&mass, "M")?;
        for i in 0..n {
            let (d, m) = (stiffness.get(i, i), mass.get(i, i));
            if d < 0.0 {
                return Err(Error::InvalidRequest(format!(
                    "L is not positive semi-definite: L[{i},{i}] = {d:e} < 0 (adf uses the \
                     positive semi-definite sign convention; pass −L if yours is negative)"
                )));
            }
            if !(m > 0.0) {
                return Err(Error::InvalidRequest(format!(
                    "M is not positive definite: M[{i},{i}] = {m:e}"
                )));
            }
        }
        let diagonal_only = (0..n).all(|i| {
            (mass.row_ptr[i]..mass.row_ptr[i + 1])
                .all(|p| mass.cols[p] as usize == i || mass.vals[p] == 0.0)
        });
        let area = mass.vals.iter().sum::<f64>();
        if !(area > 0.0 && area.is_finite()) {
            return Err(Error::InvalidRequest(format!(
                "M is not positive definite: 1ᵀM1 = {area:e}"
            )));
        }
        let excess: Vec<f64> = (0..n)
            .map(|i| {
                (stiffness.row_ptr[i]..stiffness.row_ptr[i + 1])
                    .map(|p| stiffness.vals[p])
                    .sum::<f64>()
            })
            .collect();
        let mass = if diagonal_only {
            Mass::Lumped((0..n).map(|i| mass.get(i, i)).collect())
        } else {
            Mass::Fem(mass)
        };
        Ok(LaplaceBeltrami {
            stiffness,
            mass,
            area,
            mollified_faces: 0,
            mollification: 0.0,
            diagonal_excess: if excess.iter().all(|&d| d == 0.0) {
                Vec::new()
            } else {
                excess
            },
        })
    }

    /// A shift of the scale of λ₁, `4π / area` (the unit sphere's is 1, λ₁ = 2), used by
    /// shift-invert solvers: large enough that `L + σM` is well conditioned, small enough
    /// that the lowest eigenvalues stay well separated after inversion.
    pub fn natural_shift(&self) -> f64 {
        4.0 * std::f64::consts::PI / self.area
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The product on several columns at once rounds each column as the one-column
    /// product does, bit for bit, with and without a diagonal excess.
    #[test]
    fn stiffness_on_column_groups_equals_one_column_at_a_time() {
        let mesh_op = LaplaceBeltrami::new(&crate::mesh::icosphere(2), MassKind::Lumped).unwrap();
        let n = mesh_op.n();
        // The same L plus 0.5 on its diagonal, given as matrices: a diagonal excess.
        let l = &mesh_op.stiffness;
        let mut triplets = Vec::new();
        for i in 0..n {
            for p in l.row_ptr[i]..l.row_ptr[i + 1] {
                let extra = if l.cols[p] as usize == i { 0.5 } else { 0.0 };
                triplets.push((i as u32, l.cols[p], l.vals[p] + extra));
            }
        }
        let mass = CsrMatrix::from_triplets(n, (0..n as u32).map(|i| (i, i, 1.0)).collect());
        let given =
            LaplaceBeltrami::from_matrices(CsrMatrix::from_triplets(n, triplets), mass).unwrap();
        assert!(!given.diagonal_excess.is_empty());
        let columns: Vec<Vec<f64>> = (0..STIFFNESS_COLUMNS)
            .map(|c| {
                (0..n)
                    .map(|i| ((i * 7 + c * 13) % 11) as f64 - 5.0)
                    .collect()
            })
            .collect();
        for op in [&mesh_op, &given] {
            for w in 1..=STIFFNESS_COLUMNS {
                let x: Vec<&[f64]> = columns[..w].iter().map(|c| c.as_slice()).collect();
                let mut out = vec![vec![0.0; n]; w];
                let mut y: Vec<&mut [f64]> = out.iter_mut().map(|c| c.as_mut_slice()).collect();
                op.apply_stiffness_columns(&x, &mut y);
                for c in 0..w {
                    let mut alone = vec![0.0; n];
                    op.apply_stiffness(x[c], &mut alone);
                    assert_eq!(out[c], alone, "column {c} of {w}");
                }
            }
        }
    }
}
