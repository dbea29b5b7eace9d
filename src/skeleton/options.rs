//! The skeleton's parameters: scales, ε, levels, and how limb ends, cuts and geometry are
//! chosen, with the constants behind each choice.

use crate::error::{Error, Result};
use serde::Serialize;

/// Parameters of the skeleton.
#[derive(Clone, Debug, Serialize)]
pub struct SkeletonOptions {
    /// The coarsest scale t.
    pub t: f64,
    /// ε = κμ.
    pub kappa: f64,
    /// Levels t, t/2, …, t/2^(levels−1); refinement stops early when no improvement joint is
    /// left.
    pub levels: usize,
    /// Level-set bands per bone polyline, at least.
    pub samples: usize,
    /// How bone polylines and joint centres are placed.
    pub geometry: Geometry,
    /// What a protrusion's top with several maxima becomes.
    pub limb_ends: LimbEnds,
    /// Where segments end besides the skeleton's joints.
    pub cuts: Cuts,
}

/// A cut where a bone's profile radius lies this fraction of itself below the mean of the
/// radii at h before and after it, for some window h of 1, 2, 4 or 8 local radii (see
/// [`Cuts::Profile`]). The PSB mean moves by at most 0.004 over 0.1–0.3.
pub const PROFILE_DEPTH: f64 = 0.15;

/// Where segments end besides the skeleton's joints.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Cuts {
    /// §5.5 as written: a bone (with the joints the paper merges into it) is one segment.
    Paper,
    /// Beyond the paper: a bone is also cut along the level set where its cross-section
    /// profile bends inward — a neck, the inner corner of a step (see [`PROFILE_DEPTH`]).
    Profile,
    /// The default: [`Cuts::Profile`] and cuts along concave crease rings (level sets that
    /// run along sharp concave edges for half their length, see [`CREASE_ANGLE`]: a step's
    /// inner corner, however shallow), and the two bones of a valley joint (both rising from
    /// it: the field's minimum between two parts) not joined through it in advance; then
    /// neighbouring segments whose common boundary is neither concave (see
    /// [`JOIN_CONCAVITY`]) nor on a crease are joined — both halves of the minima rule
    /// (Hoffman & Richards): part boundaries lie in concavities, and only there.
    #[default]
    Concave,
}

/// Neighbouring segments are joined unless their boundary lies at least this many of its
/// own radii (RMS distance of its vertices from their centre) inside the convex hull of
/// the two together, at its 90th percentile (see [`Cuts::Concave`]). A scale-free
/// salience: a neck or an armpit lies deep inside, a cut across a smooth wall or along a
/// convex rim on the hull. PSB mean Rand Index error 0.202 / 0.190 / 0.176 / 0.177 / 0.177 /
/// 0.207 / 0.260 at 0.1 / 0.2 / 0.3 / 0.4 / 0.5 / 0.7 / 1.0: the middle of the plateau.
pub const JOIN_CONCAVITY: f64 = 0.4;

/// A concave mesh edge is a crease where its faces' normals are more than this many degrees
/// apart: the feature angle geometry tools use by default (VTK's feature edges, Blender's
/// auto smooth). PSB mean Rand Index error 0.151 / 0.154 / 0.158 / 0.158 / 0.163 / 0.166 /
/// 0.169 at 15 / 20 / 30 / 45 / 60 / 75 / 90°; lower angles reach smooth concave regions of
/// coarse meshes, which depend on the resolution, so not below the convention.
pub const CREASE_ANGLE: f64 = 30.0;

/// A level set (or a segment boundary) runs along a crease where crease edges make up at
/// least this fraction of its length (of its vertices, for a boundary): half the ring. PSB
/// mean 0.155 / 0.158 / 0.167 at 0.3 / 0.5 / 0.7 (at 45°).
pub const CREASE_FRACTION: f64 = 0.5;

impl Cuts {
    /// `concave`, `profile` or `paper`.
    pub fn parse(s: &str) -> Result<Cuts> {
        match s {
            "concave" => Ok(Cuts::Concave),
            "profile" => Ok(Cuts::Profile),
            "paper" => Ok(Cuts::Paper),
            other => Err(Error::InvalidRequest(format!(
                "--cuts must be concave, profile or paper; got {other:?}"
            ))),
        }
    }
}

/// The end of a bone that climbs into an improvement joint and stops there.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum LimbEnds {
    /// §5.3 as written: an improvement joint (detail the scale missed), unless refinement
    /// grafts a finer bone onto it.
    Paper,
    /// Beyond the paper (the default): after refinement, an improvement joint that only the
    /// bone into it reaches is that bone's tip, at its highest vertex — so a limb end is a
    /// tip whether its top holds one maximum or several, which varies with the pose.
    #[default]
    Tip,
}

impl LimbEnds {
    /// `tip` or `paper`.
    pub fn parse(s: &str) -> Result<LimbEnds> {
        match s {
            "tip" => Ok(LimbEnds::Tip),
            "paper" => Ok(LimbEnds::Paper),
            other => Err(Error::InvalidRequest(format!(
                "--limb-ends must be tip or paper; got {other:?}"
            ))),
        }
    }
}

/// Placement of the skeleton's points.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Geometry {
    /// §5.5 as written: joint centres at the joint area's centroid, bone polylines through
    /// the centroids of `samples` level sets per bone.
    Paper,
    /// Beyond the paper (the default): polylines through level-set centres about every 1% of
    /// the bounding-box diagonal, smoothed; any point or joint centre that
    /// falls outside the surface (a bent limb, a cup's wall) moved to the middle of the
    /// nearest wall; tips just inside their maximum vertex.
    #[default]
    Inside,
}

impl Geometry {
    /// `inside` or `paper`.
    pub fn parse(s: &str) -> Result<Geometry> {
        match s {
            "inside" => Ok(Geometry::Inside),
            "paper" => Ok(Geometry::Paper),
            other => Err(Error::InvalidRequest(format!(
                "--geometry must be inside or paper; got {other:?}"
            ))),
        }
    }
}

impl Default for SkeletonOptions {
    fn default() -> Self {
        SkeletonOptions {
            t: 1.0,
            kappa: 0.05,
            levels: 3,
            samples: 8,
            geometry: Geometry::Inside,
            limb_ends: LimbEnds::Tip,
            cuts: Cuts::Concave,
        }
    }
}

impl SkeletonOptions {
    /// The t of each level, coarse to fine.
    pub fn level_ts(&self) -> Vec<f64> {
        (0..self.levels.max(1))
            .map(|l| self.t / (1u64 << l) as f64)
            .collect()
    }

    /// The finest level's t: the eigenpairs must reach this far (see
    /// [`crate::field::solve_for_adf`]).
    pub fn t_min(&self) -> f64 {
        self.t / (1u64 << (self.levels.max(1) - 1)) as f64
    }
}
