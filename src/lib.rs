//! # adf — spectral shape analysis with the Auto Diffusion Function
//!
//! An implementation of Gębal, Bærentzen, Aanæs and Larsen, *Shape Analysis Using the Auto
//! Diffusion Function* (SGP 2009). Data flows one way through one module per stage, each with
//! one obvious call:
//!
//! 1. [`mesh`]: [`mesh::load`] (OBJ/OFF/PLY) or a generator; [`mesh::TriMesh::report`] for
//!    topology, [`mesh::TriMesh::prepare`] to make a real-world mesh analysable (welding,
//!    `--repair`, components, with the way back to the input's numbering);
//! 2. [`operator`]: [`operator::LaplaceBeltrami::new`] — cotangent stiffness `L`, mass `M`
//!    (slivers mollified, so no NaN or ∞ can enter);
//! 3. [`eigen`]: [`eigen::solve`] with a [`eigen::Backend`] — the lowest k pairs of
//!    `L φ = λ M φ`, M-orthonormal, each with its f64 residual;
//! 4. [`field`]: [`field::solve_for_adf`] (as many pairs as t needs) and [`field::adf`];
//!    [`field::Spectra`] does both per connected component, each with its own λ₁;
//! 5. [`reeb`]: [`reeb::reeb_graph`] of any per-vertex function on a closed surface;
//! 6. [`skeleton`]: [`skeleton::skeletonize`] — joints, bones, hierarchy, skeleton and
//!    segmentation (§5); [`skeleton::skeletonize_mesh`] from a mesh in one call;
//!    [`evaluate::compare`] scores a segmentation against a reference;
//! 7. [`output`] (`.npy`, PLY, `.seg`, skeleton JSON/OBJ) and [`render`] (PNG pictures);
//! 8. [`batch`]: the pipeline over many meshes, resumable and shardable;
//! 9. [`pipeline`]: the calls the front ends (CLI, Python) share — settings, prepared
//!    meshes, results in the input's numbering and the JSON summaries.
//!
//! Conventions: `L` is positive semi-definite (`L_ii = Σ_j w_ij`, `L_ij = −w_ij`,
//! `w_ij = ½(cot α + cot β)`), so eigenvalues are ≥ 0 and the unit sphere's approach
//! l(l+1); `M` is lumped (barycentric) by default, or the consistent FEM mass; eigenvectors
//! satisfy φᵀMφ = I, so φ² scales as 1/area and ADF·area is scale-invariant;
//! `ADF_t = Σ_{i≥1} e^{−tλ_i/λ₁} φ_i²` over the pairs whose weight is ≥ δ = 0.01.
//!
//! Backends: [`eigen::Backend::Cpu`] (shift-invert block Lanczos on a sparse Cholesky
//! factor, f64, residuals to 1e-8) is the default and the fastest on a CPU;
//! [`eigen::Backend::Gpu`] (Chebyshev-filtered subspace iteration in WGSL on wgpu, f32 with
//! mixed-precision refinement, residuals ≈ 1e-5) where a GPU is at hand; nothing after the
//! eigen stage knows which ran. Every error is an [`Error`] with an exit code.
//!
//! ```
//! use adf::{mesh, operator::{LaplaceBeltrami, MassKind}, eigen, field, progress::Progress};
//! let sphere = mesh::icosphere(3);
//! let op = LaplaceBeltrami::new(&sphere, MassKind::Lumped).unwrap();
//! let pairs = eigen::solve(&op, 16, eigen::Backend::Cpu, &Default::default(), &Progress::hidden()).unwrap();
//! assert!((pairs.values[1] - 2.0).abs() < 0.05); // l = 1 on the unit sphere
//! let adf = field::adf(&pairs, 1.0, &Default::default()).unwrap();
//! assert_eq!(adf.values.len(), sphere.num_vertices());
//! ```

#![deny(missing_docs)]
// `!(x > 0.0)` is used on purpose: it is also true for NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod batch;
pub mod correspondence;
pub mod eigen;
pub mod error;
pub mod evaluate;
pub mod field;
pub mod geodesic;
pub mod heap;
pub mod mesh;
pub mod operator;
pub mod output;
pub mod pipeline;
pub mod progress;
mod random;
pub mod reeb;
pub mod render;
mod simd;
pub mod skeleton;

pub use error::{Error, Result};
