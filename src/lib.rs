//! # adf — spectral shape analysis with the Auto Diffusion Function
//!
//! An implementation of Gębal, Bærentzen, Aanæs and Larsen, *Shape Analysis Using the Auto
//! Diffusion Function* (SGP 2009). Data flows one way through one module per stage:
//!
//! 1. [`mesh`]: read OBJ/OFF/PLY (or generate), measure topology, validate;
//! 2. [`operator`]: cotangent stiffness `L` and mass `M` (lumped or FEM);
//! 3. [`eigen`]: the lowest k pairs of `L φ = λ M φ`, M-orthonormal, residual-checked;
//! 4. [`field`]: `ADF_t(x) = Σ_{i≥1} exp(−tλ_i/λ₁) φ_i(x)²` and its feature points;
//! 5. [`output`]: `.npy` arrays and PLY meshes with per-vertex values.
//!
//! Conventions: `L` is positive semi-definite (`L_ii = Σ_j w_ij`, `L_ij = −w_ij`,
//! `w_ij = ½(cot α + cot β)`), so eigenvalues are ≥ 0 and the unit sphere's approach
//! l(l+1); eigenvectors satisfy φᵀMφ = I, so φ² scales as 1/area and ADF·area is
//! scale-invariant.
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

pub mod eigen;
pub mod error;
pub mod evaluate;
pub mod field;
pub mod mesh;
pub mod operator;
pub mod output;
pub mod progress;
pub mod reeb;
pub mod render;
pub mod skeleton;

pub use error::{Error, Result};
