//! Stage 5b–6: joints and bones from the Reeb graph of ADF_t, the hierarchy over t, t/2, …,
//! the final skeleton and the segmentation (paper §5.3–5.5).
//!
//! Conventions and the choices the paper leaves open:
//! - ε = κ·μ with μ = (1/A) Σ_{i≥1} e^{−tλ_i/λ₁} over the pairs the ADF sums: the value ADF_t
//!   would take if every M-orthonormal φ_i were constant (φ_i² = 1/A). The paper writes 1/N
//!   for its vertex-normalised vectors and sums from i = 0; ours matches our ADF (i ≥ 1).
//! - An arc shorter than 2ε (in ADF value) is absorbed into one joint with both ends; a sink
//!   arc (ending at a maximum) shorter than 3ε is absorbed into its start joint; arcs from a
//!   source (minimum) with no brother, and recursively their unbranched continuations, are
//!   absorbed too ("sink edges" of §5.3). An absorption that would join two nodes already in
//!   one joint is refused, so no handle is ever collapsed: the skeleton keeps the surface's
//!   loops.
//! - A joint that contains a maximum is an *improvement* joint: detail the scale t missed.
//! - Refinement (§5.4) grafts a bone of the finer level that ends at a tip (a bone between
//!   two joints inside one joint area would only add a spurious loop) onto an improvement
//!   joint when both of its end points lie in that joint's area — or its far end does and its near end lies
//!   in a coarse bone incident to the joint (the finer ADF often moves a branching point
//!   below the coarse joint; the paper's strict rule then grafts nothing) — taking the part
//!   of the fine bone inside the joint, splits the joint into its connected pieces when the
//!   bone disconnects it, and never removes a coarse node.
//! - In the output skeleton a regular joint with exactly two bone ends (no branching) is
//!   dissolved and its bones joined, so a plain ellipsoid is one bone.
//!
//! ```
//! use adf::{field, operator::{LaplaceBeltrami, MassKind}, skeleton::{self, SkeletonOptions}};
//! let mut ellipsoid = adf::mesh::icosphere(3);
//! ellipsoid.positions.iter_mut().for_each(|p| p[0] *= 2.5);
//! let op = LaplaceBeltrami::new(&ellipsoid, MassKind::Lumped).unwrap();
//! let options = SkeletonOptions::default();
//! let t_min = options.t_min();
//! let pairs = field::solve_for_adf(&op, t_min, &Default::default(), adf::eigen::Backend::Cpu,
//!     &Default::default(), &adf::progress::Progress::hidden()).unwrap();
//! let a = skeleton::skeletonize(&ellipsoid, &op, &pairs, &options, &Default::default()).unwrap();
//! assert_eq!(a.skeleton.bones.len(), 1);
//! assert_eq!(a.face_labels.len(), ellipsoid.num_faces());
//! ```

mod assembly;
mod cuts;
mod geometry;
mod hierarchy;
mod level_sets;
mod limb_ends;
mod options;
pub mod segment_boundaries;
mod segmentation;
mod structure;

pub use assembly::{NodeKind, Skeleton, SkeletonBone, SkeletonNode};
pub use geometry::{GeometryReport, geometry_report};
pub use options::{
    CREASE_ANGLE, CREASE_FRACTION, Cuts, Geometry, JOIN_CONCAVITY, LimbEnds, PROFILE_DEPTH,
    SkeletonOptions,
};
pub use structure::Level;

use crate::error::{Error, Result};
use crate::mesh::TriMesh;
use assembly::assemble;
use cuts::concave_creases;
use segmentation::{join_across_convex_boundaries, segment};
use structure::level_structure;

/// Skeleton, segmentation and what produced them.
#[derive(Clone, Debug)]
pub struct Analysis {
    /// The final skeleton.
    pub skeleton: Skeleton,
    /// Segment of every face, 0-based and contiguous.
    pub face_labels: Vec<u32>,
    /// Number of segments.
    pub segments: usize,
    /// Bones grafted at each refinement level (first entry: the coarse level's bones).
    pub bones_per_level: Vec<usize>,
    /// Components left out of a multi-component analysis, one sentence each.
    pub left_out: Vec<String>,
}

/// Computes the skeleton and segmentation of a mesh from ADF values of each level (coarse
/// to fine, `levels[l].t` halving), `weights` the per-vertex areas (lumped mass).
pub fn analyse(
    mesh: &TriMesh,
    levels: &[Level],
    weights: &[f64],
    samples: usize,
    geometry: Geometry,
    limb_ends: LimbEnds,
    cuts: Cuts,
) -> Result<Analysis> {
    let first = levels
        .first()
        .ok_or_else(|| Error::InvalidRequest("no level to analyse".into()))?;
    let adjacency = mesh.vertex_neighbours();
    let mut s = level_structure(first, 0);
    s.glue_touching_joints(&adjacency);
    let mut bones_per_level = vec![s.bones.len()];
    let mut used = 1;
    for (l, fine) in levels.iter().enumerate().skip(1) {
        if !s.joints.iter().any(|j| j.improvement) {
            break;
        }
        let mut fine_s = level_structure(fine, l);
        fine_s.glue_touching_joints(&adjacency);
        bones_per_level.push(s.refine(fine, &fine_s, &adjacency));
        used += 1;
    }
    if limb_ends == LimbEnds::Tip {
        s.tip_limb_ends(&levels[..used]);
    }
    let creases = if cuts == Cuts::Concave {
        concave_creases(mesh)
    } else {
        Vec::new()
    };
    let mut face_labels = segment(mesh, &s, &levels[..used], cuts, &creases);
    if cuts == Cuts::Concave {
        let mut on_crease = vec![false; mesh.positions.len()];
        for &(a, b) in &creases {
            on_crease[a as usize] = true;
            on_crease[b as usize] = true;
        }
        join_across_convex_boundaries(mesh, &mut face_labels, JOIN_CONCAVITY, &on_crease);
    }
    let segments = face_labels
        .iter()
        .map(|&l| l as usize + 1)
        .max()
        .unwrap_or(0);
    let skeleton = assemble(
        mesh,
        &s,
        &levels[..used],
        weights,
        samples,
        geometry,
        limb_ends,
    );
    Ok(Analysis {
        skeleton,
        face_labels,
        segments,
        bones_per_level,
        left_out: Vec::new(),
    })
}

/// μ of a level: `(1/A) Σ_{i=1..=used} e^{−tλ_i/λ₁}`.
pub fn mu(values: &[f64], used: usize, t: f64, area: f64) -> f64 {
    let l1 = values[1];
    (1..=used.min(values.len() - 1))
        .map(|i| (-t * values[i] / l1).exp())
        .sum::<f64>()
        / area
}

/// The whole §5 pipeline from eigenpairs: ADF at each level's t, Reeb graphs, joints and
/// bones, refinement, skeleton and segmentation. `pairs` must reach far enough for the
/// finest t (see [`crate::field::solve_for_adf`]).
pub fn skeletonize(
    mesh: &TriMesh,
    op: &crate::operator::LaplaceBeltrami,
    pairs: &crate::eigen::Eigenpairs,
    options: &SkeletonOptions,
    adf_options: &crate::field::AdfOptions,
) -> Result<Analysis> {
    if !(options.kappa > 0.0 && options.kappa.is_finite()) {
        return Err(Error::InvalidRequest(format!(
            "kappa must be positive, got {}",
            options.kappa
        )));
    }
    let weights: Vec<f64> = match &op.mass {
        crate::operator::Mass::Lumped(m) => m.clone(),
        crate::operator::Mass::Fem(m) => (0..m.n)
            .map(|i| (m.row_ptr[i]..m.row_ptr[i + 1]).map(|p| m.vals[p]).sum())
            .collect(),
    };
    let mut levels = Vec::new();
    for t in options.level_ts() {
        let field = crate::field::adf(pairs, t, adf_options)?;
        let mu = mu(&pairs.values, field.pairs_used, t, op.area);
        levels.push(Level::new(mesh, t, field.values, mu, options.kappa)?);
    }
    analyse(
        mesh,
        &levels,
        &weights,
        options.samples,
        options.geometry,
        options.limb_ends,
        options.cuts,
    )
}

/// [`skeletonize`] for every component of a mesh (see [`crate::field::Spectra`]), merged
/// into one analysis of the whole mesh: node and bone ids run on from one component to the
/// next, vertex lists are the whole mesh's, segment labels are numbered on (a component
/// left out for being too small is one segment of its own). `levels` is the longest list of
/// levels any component used, `epsilons` are the largest component's. A component other
/// than the largest that cannot be skeletonised (an open surface) is left out the same way,
/// with a note in `left_out`.
pub fn skeletonize_spectra(
    mesh: &TriMesh,
    spectra: &crate::field::Spectra,
    options: &SkeletonOptions,
    adf_options: &crate::field::AdfOptions,
) -> Result<Analysis> {
    let count = spectra.parts.len();
    let mut merged = Analysis {
        skeleton: Skeleton {
            nodes: Vec::new(),
            bones: Vec::new(),
            levels: Vec::new(),
            epsilons: Vec::new(),
        },
        face_labels: vec![0; mesh.num_faces()],
        segments: 0,
        bones_per_level: Vec::new(),
        left_out: Vec::new(),
    };
    for (i, part) in spectra.parts.iter().enumerate() {
        let c = &part.component;
        // A component left out gets one segment of its own and no skeleton.
        let leave_out = |merged: &mut Analysis, why: Option<String>| {
            for &f in &c.faces {
                merged.face_labels[f as usize] = merged.segments as u32;
            }
            merged.segments += 1;
            if let Some(why) = why {
                merged.left_out.push(format!(
                    "component {} of {count} ({} vertices) has no skeleton: {why}",
                    i + 1,
                    c.mesh.num_vertices()
                ));
            }
        };
        let Some(pairs) = &part.pairs else {
            leave_out(&mut merged, None); // already reported by the spectra
            continue;
        };
        let a = match skeletonize(&c.mesh, &part.op, pairs, options, adf_options) {
            Ok(a) => a,
            // A minor component the skeleton cannot handle (open, say) is left out; the
            // largest failing fails the whole analysis.
            Err(Error::InvalidMesh { message, .. }) if i > 0 => {
                leave_out(&mut merged, Some(message));
                continue;
            }
            Err(e) if count > 1 => return Err(crate::field::in_component(e, i, count)),
            Err(e) => return Err(e),
        };
        let to_mesh =
            |v: &[u32]| -> Vec<u32> { v.iter().map(|&x| c.vertices[x as usize]).collect() };
        let (node_base, bone_base) = (merged.skeleton.nodes.len(), merged.skeleton.bones.len());
        let s = &mut merged.skeleton;
        for n in a.skeleton.nodes {
            s.nodes.push(SkeletonNode {
                id: n.id + node_base,
                vertices: to_mesh(&n.vertices),
                ..n
            });
        }
        for b in a.skeleton.bones {
            s.bones.push(SkeletonBone {
                id: b.id + bone_base,
                from: b.from + node_base,
                to: b.to + node_base,
                vertices: to_mesh(&b.vertices),
                ..b
            });
        }
        if a.skeleton.levels.len() > s.levels.len() {
            s.levels = a.skeleton.levels;
        }
        if i == 0 {
            s.epsilons = a.skeleton.epsilons;
        }
        for (&f, &label) in c.faces.iter().zip(&a.face_labels) {
            merged.face_labels[f as usize] = label + merged.segments as u32;
        }
        merged.segments += a.segments;
        if a.bones_per_level.len() > merged.bones_per_level.len() {
            merged.bones_per_level.resize(a.bones_per_level.len(), 0);
        }
        for (m, b) in merged.bones_per_level.iter_mut().zip(&a.bones_per_level) {
            *m += b;
        }
    }
    Ok(merged)
}

/// The whole pipeline from a mesh: spectra down to the finest level's t (one per connected
/// component, see [`crate::field::Spectra`]), then [`skeletonize_spectra`]. The spectra are
/// returned too, for ADF values at other t.
pub fn skeletonize_mesh(
    mesh: &TriMesh,
    options: &SkeletonOptions,
    backend: crate::eigen::Backend,
    eigen_options: &crate::eigen::EigenOptions,
    progress: &crate::progress::Progress,
) -> Result<(crate::field::Spectra, Analysis)> {
    let adf_options = crate::field::AdfOptions::default();
    let spectra = crate::field::Spectra::solve(
        mesh,
        crate::operator::MassKind::Lumped,
        options.t_min(),
        &adf_options,
        backend,
        eigen_options,
        progress,
    )?;
    let analysis = skeletonize_spectra(mesh, &spectra, options, &adf_options)?;
    Ok((spectra, analysis))
}
