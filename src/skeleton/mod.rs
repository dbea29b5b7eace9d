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

mod geometry;
pub use geometry::{GeometryReport, geometry_report};

use crate::error::{Error, Result};
use crate::mesh::TriMesh;
use crate::reeb::{CriticalKind, ReebGraph, reeb_graph};
use serde::{Deserialize, Serialize};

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

/// What a skeleton node is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum NodeKind {
    /// A branching (or end) joint.
    Joint,
    /// A joint containing maxima: detail not captured at its scale.
    Improvement,
    /// The end of a bone at a maximum (a protrusion's tip).
    Tip,
}

/// A skeleton node.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SkeletonNode {
    /// Index in `nodes`.
    pub id: usize,
    /// Joint, improvement joint or tip.
    pub kind: NodeKind,
    /// Centre of mass of the joint area (a tip: its vertex).
    pub position: [f64; 3],
    /// Mesh vertices of the joint area (a tip: its vertex).
    pub vertices: Vec<u32>,
}

/// A skeleton bone.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SkeletonBone {
    /// Index in `bones`.
    pub id: usize,
    /// Node at its lower-ADF end.
    pub from: usize,
    /// Node at its higher-ADF end.
    pub to: usize,
    /// From `from`'s position through level-set centres to `to`'s.
    pub polyline: Vec<[f64; 3]>,
    /// Mesh vertices of the bone area.
    pub vertices: Vec<u32>,
    /// The t of the level the bone came from.
    pub t: f64,
}

/// The final skeleton.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Skeleton {
    /// Joints, improvement joints and tips.
    pub nodes: Vec<SkeletonNode>,
    /// Bones.
    pub bones: Vec<SkeletonBone>,
    /// The t values used, coarse to fine.
    pub levels: Vec<f64>,
    /// ε of each level.
    pub epsilons: Vec<f64>,
}

impl Skeleton {
    /// Independent cycles: bones − nodes + connected components.
    pub fn loops(&self) -> usize {
        crate::reeb::independent_cycles(self.nodes.len(), self.bones.iter().map(|b| (b.from, b.to)))
    }

    /// Nodes of a kind.
    pub fn count(&self, kind: NodeKind) -> usize {
        self.nodes.iter().filter(|n| n.kind == kind).count()
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum NodeRef {
    Joint(usize),
    Tip(usize),
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Owner {
    Joint(usize),
    Bone(usize),
}

#[derive(Clone, Debug)]
struct Joint {
    improvement: bool,
}

#[derive(Clone, Debug)]
struct Bone {
    from: NodeRef,
    to: NodeRef,
    /// Critical vertices at its two ends (from, to).
    ends: [u32; 2],
    /// Index of the level it came from.
    level: usize,
    /// Its arc in that level's Reeb graph.
    arc: usize,
    /// The area of the improvement joint it climbed into, when that limb end became its tip
    /// ([`Structure::tip_limb_ends`]); part of the bone's segment, not of its level sets.
    top: Vec<u32>,
}

/// The joints and bones of one or more levels, as ownership of mesh vertices.
#[derive(Clone, Debug)]
struct Structure {
    owner: Vec<Owner>,
    joints: Vec<Joint>,
    tips: Vec<u32>,
    bones: Vec<Bone>,
}

/// One level: ADF values, ε, and its Reeb graph.
pub struct Level {
    /// Scale.
    pub t: f64,
    /// ε = κμ.
    pub epsilon: f64,
    /// ADF_t per vertex.
    pub values: Vec<f64>,
    /// The Reeb graph of `values`.
    pub graph: ReebGraph,
}

impl Level {
    /// ε and the Reeb graph for ADF values at scale t (`mu` as in the module docs).
    pub fn new(mesh: &TriMesh, t: f64, values: Vec<f64>, mu: f64, kappa: f64) -> Result<Level> {
        let graph = reeb_graph(mesh, &values)?;
        Ok(Level {
            t,
            epsilon: kappa * mu,
            values,
            graph,
        })
    }
}

struct UnionFind(Vec<usize>);
impl UnionFind {
    fn new(n: usize) -> Self {
        UnionFind((0..n).collect())
    }
    fn find(&mut self, mut x: usize) -> usize {
        while self.0[x] != x {
            self.0[x] = self.0[self.0[x]];
            x = self.0[x];
        }
        x
    }
    fn union(&mut self, a: usize, b: usize) -> bool {
        let (a, b) = (self.find(a), self.find(b));
        if a == b {
            return false;
        }
        self.0[a] = b;
        true
    }
}

/// Joints and bones of one level (§5.3).
fn level_structure(level: &Level, level_index: usize) -> Structure {
    let g = &level.graph;
    let f = &level.values;
    let eps = level.epsilon;
    let nn = g.nodes.len();
    let span = |a: usize| {
        f[g.nodes[g.arcs[a].to].vertex as usize] - f[g.nodes[g.arcs[a].from].vertex as usize]
    };
    let is_sink = |a: usize| g.nodes[g.arcs[a].to].kind == CriticalKind::Maximum;
    let mut uf = UnionFind::new(nn);
    let mut absorbed = vec![false; g.arcs.len()];
    let mut order: Vec<usize> = (0..g.arcs.len()).collect();
    order.sort_by(|&a, &b| span(a).total_cmp(&span(b)));
    for &a in &order {
        let limit = if is_sink(a) { 3.0 } else { 2.0 } * eps;
        if span(a) < limit && uf.union(g.arcs[a].from, g.arcs[a].to) {
            absorbed[a] = true;
        }
    }
    // Unbranched arcs from sources, and their unbranched continuations (not into maxima).
    let mut out: Vec<Vec<usize>> = vec![Vec::new(); nn];
    let mut inc: Vec<Vec<usize>> = vec![Vec::new(); nn];
    for (a, arc) in g.arcs.iter().enumerate() {
        out[arc.from].push(a);
        inc[arc.to].push(a);
    }
    let mut trunk = vec![false; g.arcs.len()];
    let mut by_value: Vec<usize> = (0..nn).collect();
    by_value.sort_by_key(|&n| g.rank[g.nodes[n].vertex as usize]);
    for &n in &by_value {
        let parent_ok = inc[n].is_empty() || (inc[n].len() == 1 && trunk[inc[n][0]]);
        if out[n].len() == 1 && parent_ok {
            let a = out[n][0];
            if !is_sink(a) {
                trunk[a] = true;
                if !absorbed[a] && uf.union(g.arcs[a].from, g.arcs[a].to) {
                    absorbed[a] = true;
                }
            }
        }
    }
    // Classes → joints; a lone maximum is a tip.
    let mut class_size = vec![0usize; nn];
    for n in 0..nn {
        let r = uf.find(n);
        class_size[r] += 1;
    }
    let mut node_ref = vec![NodeRef::Tip(0); nn];
    let mut joint_of_root = vec![usize::MAX; nn];
    let mut s = Structure {
        owner: vec![Owner::Joint(0); f.len()],
        joints: Vec::new(),
        tips: Vec::new(),
        bones: Vec::new(),
    };
    for (n, node) in g.nodes.iter().enumerate() {
        let r = uf.find(n);
        if node.kind == CriticalKind::Maximum && class_size[r] == 1 {
            node_ref[n] = NodeRef::Tip(s.tips.len());
            s.tips.push(node.vertex);
        } else {
            if joint_of_root[r] == usize::MAX {
                joint_of_root[r] = s.joints.len();
                s.joints.push(Joint { improvement: false });
            }
            let j = joint_of_root[r];
            node_ref[n] = NodeRef::Joint(j);
            if node.kind == CriticalKind::Maximum {
                s.joints[j].improvement = true;
            }
        }
    }
    // Bones for the kept arcs.
    let mut bone_of_arc = vec![usize::MAX; g.arcs.len()];
    for (a, arc) in g.arcs.iter().enumerate() {
        if !absorbed[a] {
            bone_of_arc[a] = s.bones.len();
            s.bones.push(Bone {
                from: node_ref[arc.from],
                to: node_ref[arc.to],
                ends: [g.nodes[arc.from].vertex, g.nodes[arc.to].vertex],
                level: level_index,
                arc: a,
                top: Vec::new(),
            });
        }
    }
    // Ownership: node vertices, arc vertices by joint areas J_s, J_e and bone areas.
    for (n, node) in g.nodes.iter().enumerate() {
        s.owner[node.vertex as usize] = match node_ref[n] {
            NodeRef::Joint(j) => Owner::Joint(j),
            NodeRef::Tip(_) => {
                let a = inc[n][0];
                Owner::Bone(bone_of_arc[a])
            }
        };
    }
    for (a, arc) in g.arcs.iter().enumerate() {
        let (fs, fe) = (
            f[g.nodes[arc.from].vertex as usize],
            f[g.nodes[arc.to].vertex as usize],
        );
        let from_joint = match node_ref[arc.from] {
            NodeRef::Joint(j) => j,
            NodeRef::Tip(_) => unreachable!("a tip has no outgoing arc"),
        };
        for &v in &arc.vertices {
            let fv = f[v as usize];
            s.owner[v as usize] = if absorbed[a] || fv <= fs + eps {
                Owner::Joint(from_joint)
            } else if let (NodeRef::Joint(j), true) = (node_ref[arc.to], fv >= fe - eps) {
                Owner::Joint(j)
            } else {
                Owner::Bone(bone_of_arc[a])
            };
        }
    }
    s
}

impl Structure {
    /// "Neighbouring joint areas are glued together into one joint area" (§5.3): two joints
    /// whose areas touch on the surface and that one bone joins become one joint, with that
    /// bone's area (the bone is contracted, so the skeleton keeps its loops). Touching joints
    /// that no single bone joins stay apart: gluing them would close a path of bones into a
    /// loop the surface does not have.
    fn glue_touching_joints(&mut self, adjacency: &(Vec<usize>, Vec<u32>)) {
        let (offsets, nbrs) = adjacency;
        loop {
            let mut touching = std::collections::BTreeSet::new();
            for (v, o) in self.owner.iter().enumerate() {
                let Owner::Joint(a) = *o else { continue };
                for &u in &nbrs[offsets[v]..offsets[v + 1]] {
                    if let Owner::Joint(c) = self.owner[u as usize] {
                        if a < c {
                            touching.insert((a, c));
                        }
                    }
                }
            }
            let joins = |b: &Bone, a: usize, c: usize| {
                (b.from == NodeRef::Joint(a) && b.to == NodeRef::Joint(c))
                    || (b.from == NodeRef::Joint(c) && b.to == NodeRef::Joint(a))
            };
            let Some((a, c, bone)) = touching.into_iter().find_map(|(a, c)| {
                let between: Vec<usize> = (0..self.bones.len())
                    .filter(|&b| joins(&self.bones[b], a, c))
                    .collect();
                (between.len() == 1).then(|| (a, c, between[0]))
            }) else {
                return;
            };
            for o in &mut self.owner {
                *o = match *o {
                    Owner::Joint(j) if j == c => Owner::Joint(a),
                    Owner::Bone(b) if b == bone => Owner::Joint(a),
                    Owner::Bone(b) if b > bone => Owner::Bone(b - 1),
                    other => other,
                };
            }
            self.bones.remove(bone);
            for b in &mut self.bones {
                for r in [&mut b.from, &mut b.to] {
                    if *r == NodeRef::Joint(c) {
                        *r = NodeRef::Joint(a);
                    }
                }
            }
            self.joints[a].improvement |= self.joints[c].improvement;
            self.remove_joint(c);
        }
    }

    /// Removes joint `j`, which no vertex or bone refers to any more; later joints move down
    /// by one.
    fn remove_joint(&mut self, j: usize) {
        self.joints.remove(j);
        let shift = |i: &mut usize| {
            if *i > j {
                *i -= 1;
            }
        };
        for bone in &mut self.bones {
            for r in [&mut bone.from, &mut bone.to] {
                if let NodeRef::Joint(i) = r {
                    shift(i);
                }
            }
        }
        for o in &mut self.owner {
            if let Owner::Joint(i) = o {
                shift(i);
            }
        }
    }

    /// Beyond the paper ([`LimbEnds::Tip`]): an improvement joint that is the upper end of
    /// exactly one bone is the top of a protrusion whose maxima (toes, a mane) lie within ε
    /// of each other — detail below the scale, not a branching. It becomes that bone's tip,
    /// at its highest vertex in the bone's level, and its area the end of the bone. Whether
    /// such a top holds one maximum or several depends on the pose; with this rule a limb end
    /// is a tip either way. Segments are unchanged (a one-bone joint is its bone's segment).
    fn tip_limb_ends(&mut self, levels: &[Level]) {
        let mut j = 0;
        while j < self.joints.len() {
            let incident: Vec<usize> = (0..self.bones.len())
                .filter(|&b| {
                    self.bones[b].from == NodeRef::Joint(j) || self.bones[b].to == NodeRef::Joint(j)
                })
                .collect();
            let limb_end = self.joints[j].improvement
                && incident.len() == 1
                && self.bones[incident[0]].to == NodeRef::Joint(j)
                && self.bones[incident[0]].from != NodeRef::Joint(j);
            if !limb_end {
                j += 1;
                continue;
            }
            let b = incident[0];
            let values = &levels[self.bones[b].level.min(levels.len() - 1)].values;
            let area = self.vertices_of(Owner::Joint(j));
            let Some(&top) = area
                .iter()
                .max_by(|&&x, &&y| values[x as usize].total_cmp(&values[y as usize]))
            else {
                j += 1;
                continue;
            };
            for &v in &area {
                self.owner[v as usize] = Owner::Bone(b);
            }
            self.bones[b].top = area;
            self.tips.push(top);
            self.bones[b].to = NodeRef::Tip(self.tips.len() - 1);
            self.bones[b].ends[1] = top;
            self.remove_joint(j);
        }
    }

    /// Each bone's own area: the vertices it owns, less a tipped limb end's top (which is
    /// part of its segment but not of its level sets).
    fn bone_areas(&self) -> Vec<Vec<u32>> {
        let mut areas: Vec<Vec<u32>> = vec![Vec::new(); self.bones.len()];
        for (v, o) in self.owner.iter().enumerate() {
            if let Owner::Bone(b) = *o {
                areas[b].push(v as u32);
            }
        }
        for (area, bone) in areas.iter_mut().zip(&self.bones) {
            if !bone.top.is_empty() {
                let top: std::collections::HashSet<u32> = bone.top.iter().copied().collect();
                area.retain(|v| !top.contains(v));
            }
        }
        areas
    }

    fn vertices_of(&self, o: Owner) -> Vec<u32> {
        (0..self.owner.len() as u32)
            .filter(|&v| self.owner[v as usize] == o)
            .collect()
    }

    /// Grafts the finer level's bones onto improvement joints (§5.4). Returns the number of
    /// bones grafted.
    fn refine(
        &mut self,
        fine: &Level,
        fine_s: &Structure,
        adjacency: &(Vec<usize>, Vec<u32>),
    ) -> usize {
        let (offsets, nbrs) = adjacency;
        let g = &fine.graph;
        let maxima: Vec<u32> = g
            .nodes
            .iter()
            .filter(|n| n.kind == CriticalKind::Maximum)
            .map(|n| n.vertex)
            .collect();
        let mut grafted = 0;
        let joints_now = self.joints.len();
        for j in 0..joints_now {
            if !self.joints[j].improvement {
                continue;
            }
            let mut new_bones = Vec::new();
            for (fb, bone) in fine_s.bones.iter().enumerate() {
                // Only bones that end at a tip carry the missed detail (a finger); a bone
                // between two joints inside one joint area would only add a spurious loop.
                if !matches!(bone.to, NodeRef::Tip(_)) {
                    continue;
                }
                let [start, end] = bone.ends;
                // The far end must lie in the joint; the near end in it too, or in a bone
                // incident to it (a finer ADF often moves the branching point down into
                // the coarse bone).
                let near_ok = match self.owner[start as usize] {
                    Owner::Joint(o) => o == j,
                    Owner::Bone(cb) => {
                        self.bones[cb].from == NodeRef::Joint(j)
                            || self.bones[cb].to == NodeRef::Joint(j)
                    }
                };
                if self.owner[end as usize] != Owner::Joint(j) || !near_ok {
                    continue;
                }
                let area: Vec<u32> = (0..fine_s.owner.len() as u32)
                    .filter(|&v| {
                        fine_s.owner[v as usize] == Owner::Bone(fb)
                            && self.owner[v as usize] == Owner::Joint(j)
                    })
                    .collect();
                if area.is_empty() {
                    continue;
                }
                let id = self.bones.len();
                for &v in &area {
                    self.owner[v as usize] = Owner::Bone(id);
                }
                let to = match bone.to {
                    NodeRef::Tip(_) => {
                        self.tips.push(end);
                        NodeRef::Tip(self.tips.len() - 1)
                    }
                    NodeRef::Joint(_) => NodeRef::Joint(j),
                };
                self.bones.push(Bone {
                    from: NodeRef::Joint(j),
                    to,
                    ends: bone.ends,
                    level: bone.level,
                    arc: bone.arc,
                    top: Vec::new(),
                });
                new_bones.push((id, start, end, matches!(bone.to, NodeRef::Joint(_))));
                grafted += 1;
            }
            if new_bones.is_empty() {
                continue;
            }
            // Split the joint into its connected pieces.
            let rest = self.vertices_of(Owner::Joint(j));
            let mut piece = vec![usize::MAX; self.owner.len()];
            let mut pieces = 0usize;
            for &seed in &rest {
                if piece[seed as usize] != usize::MAX {
                    continue;
                }
                let id = if pieces == 0 {
                    j
                } else {
                    self.joints.len() + pieces - 1
                };
                let mut stack = vec![seed];
                piece[seed as usize] = id;
                while let Some(v) = stack.pop() {
                    for &u in &nbrs[offsets[v as usize]..offsets[v as usize + 1]] {
                        if piece[u as usize] == usize::MAX
                            && self.owner[u as usize] == Owner::Joint(j)
                        {
                            piece[u as usize] = id;
                            stack.push(u);
                        }
                    }
                }
                pieces += 1;
            }
            for _ in 1..pieces {
                self.joints.push(Joint { improvement: false });
            }
            for &v in &rest {
                self.owner[v as usize] = Owner::Joint(piece[v as usize]);
            }
            // Improvement where a fine maximum is still inside a piece.
            self.joints[j].improvement = false;
            for &m in &maxima {
                if let Owner::Joint(p) = self.owner[m as usize] {
                    if p == j || p >= joints_now {
                        self.joints[p].improvement = true;
                    }
                }
            }
            // Grafted bones attach to the pieces holding their end points.
            for &(id, start, end, to_joint) in &new_bones {
                if let Owner::Joint(p) = self.owner[start as usize] {
                    self.bones[id].from = NodeRef::Joint(p);
                }
                if to_joint {
                    if let Owner::Joint(p) = self.owner[end as usize] {
                        self.bones[id].to = NodeRef::Joint(p);
                    }
                }
            }
            // Older bones attach to the piece they touch most.
            if pieces > 1 {
                for b in 0..self.bones.len() {
                    if new_bones.iter().any(|nb| nb.0 == b) {
                        continue;
                    }
                    let touches = |s: &Structure| {
                        let mut count = std::collections::HashMap::<usize, usize>::new();
                        for v in 0..s.owner.len() {
                            if s.owner[v] != Owner::Bone(b) {
                                continue;
                            }
                            for &u in &nbrs[offsets[v]..offsets[v + 1]] {
                                if let Owner::Joint(p) = s.owner[u as usize] {
                                    if p == j || p >= joints_now {
                                        *count.entry(p).or_default() += 1;
                                    }
                                }
                            }
                        }
                        count
                            .into_iter()
                            .max_by_key(|&(p, c)| (c, std::cmp::Reverse(p)))
                            .map(|x| x.0)
                    };
                    let best = touches(self);
                    if let Some(p) = best {
                        let bone = &mut self.bones[b];
                        if bone.from == NodeRef::Joint(j) {
                            bone.from = NodeRef::Joint(p);
                        }
                        if bone.to == NodeRef::Joint(j) {
                            bone.to = NodeRef::Joint(p);
                        }
                    }
                }
            }
        }
        grafted
    }
}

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

fn centroid(mesh: &TriMesh, vertices: &[u32], weights: &[f64]) -> [f64; 3] {
    let (mut c, mut w) = ([0.0; 3], 0.0);
    for &v in vertices {
        let p = mesh.positions[v as usize];
        let m = weights[v as usize];
        for d in 0..3 {
            c[d] += m * p[d];
        }
        w += m;
    }
    if w > 0.0 {
        [c[0] / w, c[1] / w, c[2] / w]
    } else {
        [0.0; 3]
    }
}

/// Final geometry (§5.5): joint centres, bone polylines through level-set band centroids,
/// regular two-bone joints dissolved.
fn assemble(
    mesh: &TriMesh,
    s: &Structure,
    levels: &[Level],
    weights: &[f64],
    samples: usize,
    geometry: Geometry,
    limb_ends: LimbEnds,
) -> Skeleton {
    let refined = geometry == Geometry::Inside;
    let inside_test = refined.then(|| geometry::InsideTest::new(mesh));
    let spacing = 0.01 * mesh.bbox_diagonal();
    let normals = if refined {
        mesh.vertex_normals()
    } else {
        Vec::new()
    };
    // A point outside the surface (a level-set centre of a bent limb, a cup's cavity) or on
    // it (a one-vertex joint) moves to the middle of the nearest wall: from the surface vertex
    // nearest to it — nearest to `hint` when given, the previous point's side, so a polyline
    // through a cavity keeps to one side — halfway along the chord of the inward normal
    // (refined only).
    let pull_near = |p: [f64; 3], hint: Option<[f64; 3]>| -> [f64; 3] {
        let Some(it) = &inside_test else { return p };
        if it.clearly_inside(p, 1e-4 * spacing) {
            return p;
        }
        let Some(v) = hint
            .and_then(|h| geometry::nearest_vertex(mesh, h))
            .or_else(|| geometry::nearest_vertex(mesh, p))
        else {
            return p;
        };
        let (q, d) = (mesh.positions[v], normals[v].map(|x| -x));
        geometry::depth_along(mesh, q, d)
            .map(|t| [0, 1, 2].map(|k| q[k] + 0.5 * t * d[k]))
            .filter(|&m| it.clearly_inside(m, 1e-4 * spacing))
            .unwrap_or(p)
    };
    let pull = |p: [f64; 3]| pull_near(p, None);
    // The interior points of a polyline, in order, each outside one towards the side its
    // predecessor was moved to.
    let pull_polyline = |points: &mut [[f64; 3]]| {
        let n = points.len();
        if n < 3 {
            return;
        }
        let original = points.to_vec();
        for i in 1..n - 1 {
            let shift = [0, 1, 2].map(|d| points[i - 1][d] + original[i][d] - original[i - 1][d]);
            points[i] = pull_near(original[i], Some(shift));
        }
    };
    let nj = s.joints.len();
    let mut joint_vertices: Vec<Vec<u32>> = vec![Vec::new(); nj];
    for (v, o) in s.owner.iter().enumerate() {
        if let Owner::Joint(j) = *o {
            joint_vertices[j].push(v as u32);
        }
    }
    // A tipped limb end's top is drawn as the joint it was (see below), not as level sets.
    let bone_vertices = s.bone_areas();
    // Nodes: joints then tips.
    let mut nodes: Vec<SkeletonNode> = Vec::new();
    let node_of = |r: NodeRef| -> usize {
        match r {
            NodeRef::Joint(j) => j,
            NodeRef::Tip(t) => nj + t,
        }
    };
    for (j, joint) in s.joints.iter().enumerate() {
        nodes.push(SkeletonNode {
            id: j,
            kind: if joint.improvement {
                NodeKind::Improvement
            } else {
                NodeKind::Joint
            },
            position: pull(centroid(mesh, &joint_vertices[j], weights)),
            vertices: joint_vertices[j].clone(),
        });
    }
    for (t, &v) in s.tips.iter().enumerate() {
        let p = mesh.positions[v as usize];
        // Refined: a quarter of the way along the inward normal's chord, at most half a
        // spacing, so the bone ends inside the surface at its maximum vertex.
        let position = match &inside_test {
            Some(it) => {
                let d = normals[v as usize].map(|x| -x);
                geometry::depth_along(mesh, p, d)
                    .map(|depth| {
                        let step = (0.25 * depth).min(0.5 * spacing);
                        [0, 1, 2].map(|k| p[k] + step * d[k])
                    })
                    .filter(|&q| it.clearly_inside(q, 1e-4 * spacing))
                    .unwrap_or(p)
            }
            None => p,
        };
        nodes.push(SkeletonNode {
            id: nj + t,
            kind: NodeKind::Tip,
            position,
            vertices: vec![v],
        });
    }
    // The part of joint j that came from bone b's own arc (its joint area J_s or J_e).
    let joint_part = |b: usize, j: usize| -> Vec<u32> {
        let bone = &s.bones[b];
        let level = &levels[bone.level.min(levels.len() - 1)];
        joint_vertices[j]
            .iter()
            .copied()
            .filter(|&v| level.graph.vertex_arc[v as usize] == bone.arc as u32)
            .collect()
    };
    // One parent and several children: the centre moves to the parent's joint area.
    for (j, node) in nodes.iter_mut().enumerate().take(nj) {
        let parents: Vec<usize> = (0..s.bones.len())
            .filter(|&b| s.bones[b].to == NodeRef::Joint(j))
            .collect();
        let children = (0..s.bones.len())
            .filter(|&b| s.bones[b].from == NodeRef::Joint(j))
            .count();
        if parents.len() == 1 && children >= 2 {
            let part = joint_part(parents[0], j);
            if !part.is_empty() {
                node.position = pull(centroid(mesh, &part, weights));
            }
        }
    }
    let mut bones: Vec<SkeletonBone> = s
        .bones
        .iter()
        .enumerate()
        .map(|(b, bone)| {
            let (from, to) = (node_of(bone.from), node_of(bone.to));
            let level = &levels[bone.level.min(levels.len() - 1)];
            let values = &level.values;
            let sorted = |mut v: Vec<u32>| {
                v.sort_by(|&x, &y| values[x as usize].total_cmp(&values[y as usize]));
                v
            };
            // Centres of the level sets (length-weighted centroids of the level-set
            // segments in the faces of a region) at `count` values spread over the region.
            let bands = |v: &[u32], count: usize| -> Vec<(f64, [f64; 3])> {
                if v.is_empty() {
                    return Vec::new();
                }
                let (lo, hi) = (values[v[0] as usize], values[v[v.len() - 1] as usize]);
                let inside: std::collections::HashSet<u32> = v.iter().copied().collect();
                let faces: Vec<&[u32; 3]> = vertex_faces_of(mesh, &inside);
                let centres = |count: usize| {
                    let mut out = Vec::new();
                    for k in 0..count {
                        let y = lo + (hi - lo) * (k as f64 + 0.5) / count as f64;
                        if let Some(c) = level_set_centre(mesh, values, &faces, y) {
                            out.push((y, c));
                        }
                    }
                    out
                };
                let mut out = centres(count.max(1));
                if refined && out.len() >= 2 {
                    // As many level sets as the region's length needs for one every spacing.
                    let length: f64 = out
                        .windows(2)
                        .map(|w| crate::mesh::norm([0, 1, 2].map(|d| w[1].1[d] - w[0].1[d])))
                        .sum();
                    let dense = ((length / spacing).ceil() as usize + 1).clamp(count, 400);
                    if dense > out.len() {
                        out = centres(dense);
                    }
                }
                if out.is_empty() {
                    let f = values[v[v.len() / 2] as usize];
                    out.push((f, centroid(mesh, v, weights)));
                }
                out
            };
            let blend = |c: [f64; 3], centre: [f64; 3], w: f64| {
                let w = w.clamp(0.0, 1.0);
                [0, 1, 2].map(|d| w * c[d] + (1.0 - w) * centre[d])
            };
            let (fs, fe) = (values[bone.ends[0] as usize], values[bone.ends[1] as usize]);
            let eps = level.epsilon.max(f64::MIN_POSITIVE);
            let mut polyline = vec![nodes[from].position];
            // Inside the joint areas the level-set centres are pulled towards the joint
            // centre, fully at the critical point (§5.5).
            if let NodeRef::Joint(j) = bone.from {
                for (f, c) in bands(&sorted(joint_part(b, j)), samples / 2) {
                    polyline.push(blend(c, nodes[from].position, (f - fs) / eps));
                }
            }
            for (_, c) in bands(&sorted(bone_vertices[b].clone()), samples) {
                polyline.push(c);
            }
            if let NodeRef::Joint(j) = bone.to {
                for (f, c) in bands(&sorted(joint_part(b, j)), samples / 2) {
                    polyline.push(blend(c, nodes[to].position, (fe - f) / eps));
                }
            }
            // A tipped limb end: through the centre of the joint area it was (not through its
            // level sets: they may be several cycles, the horns of a head, whose centroid is
            // no centre) when that centre is inside; else (between two horns) straight on.
            if !bone.top.is_empty() {
                let c = centroid(mesh, &bone.top, weights);
                if inside_test
                    .as_ref()
                    .is_none_or(|it| it.clearly_inside(c, 1e-4 * spacing))
                {
                    polyline.push(c);
                }
            }
            polyline.push(nodes[to].position);
            if let Some(it) = &inside_test {
                // Every point inside, one every `spacing`, then smoothed inside; twice, as
                // moving points inside can open gaps.
                pull_polyline(&mut polyline);
                for _ in 0..2 {
                    let mut even = geometry::resample(&polyline, spacing);
                    pull_polyline(&mut even);
                    geometry::smooth_inside(&mut even, it, 12);
                    polyline = even;
                }
            }
            SkeletonBone {
                id: b,
                from,
                to,
                polyline,
                vertices: {
                    let mut v = bone_vertices[b].clone();
                    v.extend(&bone.top);
                    v.sort_unstable();
                    v
                },
                t: level.t,
            }
        })
        .collect();
    // A tip still on the surface (a sharp spike, whose inward normal misleads) moves towards
    // its bone's previous point, as far as it stays inside (refined only).
    if let Some(it) = &inside_test {
        for bone in &mut bones {
            let n = bone.polyline.len();
            if nodes[bone.to].kind != NodeKind::Tip || n < 2 {
                continue;
            }
            let (tip, prev) = (bone.polyline[n - 1], bone.polyline[n - 2]);
            if it.clearly_inside(tip, 1e-4 * spacing) {
                continue;
            }
            let gap = crate::mesh::norm([0, 1, 2].map(|d| prev[d] - tip[d]));
            let mut s = (0.5 * spacing).min(0.5 * gap) / gap.max(f64::MIN_POSITIVE);
            for _ in 0..6 {
                let q = [0, 1, 2].map(|d| tip[d] + s * (prev[d] - tip[d]));
                if it.clearly_inside(q, 1e-4 * spacing) {
                    bone.polyline[n - 1] = q;
                    nodes[bone.to].position = q;
                    break;
                }
                s = (2.0 * s).min(1.0);
            }
        }
    }
    // Dissolve regular joints with exactly two bone ends on two different bones: they are
    // no branching (the segmentation joins their bones too). With tipped limb ends an
    // improvement joint between a limb and the finer bone grafted beyond it is no branching
    // either (a head with a nose: whether the nose was grafted varies with the pose).
    let dissolvable = |kind: NodeKind| {
        kind == NodeKind::Joint || (limb_ends == LimbEnds::Tip && kind == NodeKind::Improvement)
    };
    let mut alive = vec![true; nodes.len()];
    loop {
        let mut changed = false;
        for j in 0..nj {
            if !alive[j] || !dissolvable(nodes[j].kind) {
                continue;
            }
            let ends: Vec<(usize, bool)> = bones
                .iter()
                .enumerate()
                .flat_map(|(b, bone)| {
                    let mut e = Vec::new();
                    if bone.from == j {
                        e.push((b, false));
                    }
                    if bone.to == j {
                        e.push((b, true));
                    }
                    e
                })
                .collect();
            if ends.len() != 2 || ends[0].0 == ends[1].0 {
                continue;
            }
            let (b1, b1_ends_here) = ends[0];
            let (b2, b2_ends_here) = ends[1];
            // Orient both towards and away from j, then join.
            let mut first = bones[b1].clone();
            if !b1_ends_here {
                std::mem::swap(&mut first.from, &mut first.to);
                first.polyline.reverse();
            }
            let mut second = bones[b2].clone();
            if b2_ends_here {
                std::mem::swap(&mut second.from, &mut second.to);
                second.polyline.reverse();
            }
            let mut polyline = first.polyline;
            polyline.extend(second.polyline.into_iter().skip(1));
            let mut vertices = first.vertices;
            vertices.extend(&nodes[j].vertices);
            vertices.extend(second.vertices);
            let merged = SkeletonBone {
                id: 0,
                from: first.from,
                to: second.to,
                polyline,
                vertices,
                t: first.t.max(second.t),
            };
            let (lo, hi) = (b1.min(b2), b1.max(b2));
            bones.remove(hi);
            bones.remove(lo);
            bones.push(merged);
            alive[j] = false;
            changed = true;
        }
        if !changed {
            break;
        }
    }
    // Renumber the surviving nodes.
    let mut new_id = vec![usize::MAX; nodes.len()];
    let mut kept = Vec::new();
    for (i, mut n) in nodes.into_iter().enumerate() {
        if alive[i] {
            new_id[i] = kept.len();
            n.id = kept.len();
            kept.push(n);
        }
    }
    for (i, b) in bones.iter_mut().enumerate() {
        b.id = i;
        b.from = new_id[b.from];
        b.to = new_id[b.to];
    }
    Skeleton {
        nodes: kept,
        bones,
        levels: levels.iter().map(|l| l.t).collect(),
        epsilons: levels.iter().map(|l| l.epsilon).collect(),
    }
}

/// Segments (§5.5): a joint with two bones joins them, a joint with one bone joins it, a
/// one-parent-many-children joint joins its parent bone, other joints stay alone. Face
/// label: the majority label of its vertices (the lowest vertex's label on a three-way tie).
fn segment(
    mesh: &TriMesh,
    s: &Structure,
    levels: &[Level],
    cuts: Cuts,
    creases: &[(u32, u32)],
) -> Vec<u32> {
    let nj = s.joints.len();
    // Each bone's profile cuts (none for the paper's method): its pieces are items of their own.
    let mut bone_cuts: Vec<Vec<f64>> = vec![Vec::new(); s.bones.len()];
    if matches!(cuts, Cuts::Profile | Cuts::Concave) {
        // Over the bone's own level sets, not a tipped limb end's top.
        let areas = s.bone_areas();
        for (b, bone) in s.bones.iter().enumerate() {
            let values = &levels[bone.level.min(levels.len() - 1)].values;
            bone_cuts[b] = profile_cuts(mesh, values, &areas[b], PROFILE_DEPTH, creases);
        }
    }
    let mut first_item = Vec::with_capacity(s.bones.len());
    let mut items = nj;
    for c in &bone_cuts {
        first_item.push(items);
        items += c.len() + 1;
    }
    let bone_item = |b: usize, v: usize| {
        let values = &levels[s.bones[b].level.min(levels.len() - 1)].values;
        first_item[b] + bone_cuts[b].iter().filter(|&&y| values[v] > y).count()
    };
    let item = |v: usize| match s.owner[v] {
        Owner::Joint(j) => j,
        Owner::Bone(b) => bone_item(b, v),
    };
    // A joint meets a bone's lowest piece where the bone starts, its highest where it ends.
    let low = |b: usize| first_item[b];
    let high = |b: usize| first_item[b] + bone_cuts[b].len();
    let mut uf = UnionFind::new(items);
    for j in 0..nj {
        let parents: Vec<usize> = (0..s.bones.len())
            .filter(|&b| s.bones[b].to == NodeRef::Joint(j))
            .collect();
        let children: Vec<usize> = (0..s.bones.len())
            .filter(|&b| s.bones[b].from == NodeRef::Joint(j))
            .collect();
        let degree = parents.len() + children.len();
        // A valley joint — two bones rising from it: the field's minimum between two parts
        // (the bridge of a glasses frame, a bust's neck between head and shoulders, the neck
        // of a dumbbell; also the waist of an ellipsoid) — stays a segment of its own here,
        // and the minima rule of the concave join decides whether the parts meet there (a
        // neck) or not (a convex waist is joined). Where the field passes through a joint
        // (one bone in, one out), the joint is a piece of one limb, joined as in §5.5.
        if cuts == Cuts::Concave && degree == 2 && children.len() == 2 {
            continue;
        }
        if degree == 2 || degree == 1 {
            for &b in &parents {
                uf.union(j, high(b));
            }
            for &b in &children {
                uf.union(j, low(b));
            }
        } else if parents.len() == 1 && children.len() >= 2 {
            uf.union(j, high(parents[0]));
        }
    }
    let vertex_item: Vec<usize> = (0..s.owner.len()).map(|v| uf.find(item(v))).collect();
    numbered_in_order(mesh.faces.iter().map(|f| {
        let l = f.map(|v| vertex_item[v as usize]);
        if l[0] == l[1] || l[0] == l[2] {
            l[0]
        } else if l[1] == l[2] {
            l[1]
        } else {
            l[(0..3).min_by_key(|&k| f[k]).unwrap()]
        }
    }))
}

/// Labels 0, 1, … in the order their items first appear.
fn numbered_in_order<T: std::hash::Hash + Eq>(items: impl Iterator<Item = T>) -> Vec<u32> {
    let mut number = std::collections::HashMap::new();
    items
        .map(|x| {
            let next = number.len() as u32;
            *number.entry(x).or_insert(next)
        })
        .collect()
}

/// The mesh's concave creases: edges whose two faces meet at a valley (the far vertex of
/// one face lies on the outer side of the other's plane) with normals more than
/// [`CREASE_ANGLE`] apart — a step's inner corner, a groove. Which side is outside comes
/// from the sign of the enclosed volume, so an inside-out mesh gives the same creases.
/// Returned as vertex pairs.
fn concave_creases(mesh: &TriMesh) -> Vec<(u32, u32)> {
    use crate::mesh::{cross, dot, norm, sub};
    let p = &mesh.positions;
    let volume: f64 = mesh
        .faces
        .iter()
        .map(|f| dot(p[f[0] as usize], cross(p[f[1] as usize], p[f[2] as usize])))
        .sum();
    let outside = if volume < 0.0 { -1.0 } else { 1.0 };
    let normal = |f: &[u32; 3]| {
        let n = cross(
            sub(p[f[1] as usize], p[f[0] as usize]),
            sub(p[f[2] as usize], p[f[0] as usize]),
        );
        let l = norm(n);
        (l > 0.0).then(|| [n[0] / l, n[1] / l, n[2] / l])
    };
    let cos_limit = CREASE_ANGLE.to_radians().cos();
    // Each undirected edge's first face and that face's third vertex.
    let mut first: std::collections::HashMap<(u32, u32), (usize, u32)> =
        std::collections::HashMap::with_capacity(mesh.faces.len() * 2);
    let mut creases = Vec::new();
    for (fi, f) in mesh.faces.iter().enumerate() {
        for k in 0..3 {
            let (a, b, c) = (f[k], f[(k + 1) % 3], f[(k + 2) % 3]);
            let key = (a.min(b), a.max(b));
            match first.remove(&key) {
                None => {
                    first.insert(key, (fi, c));
                }
                Some((g, d)) => {
                    let (Some(n1), Some(n2)) = (normal(&mesh.faces[g]), normal(f)) else {
                        continue;
                    };
                    // Valley: this face's third vertex above the other face's plane.
                    let valley = outside * dot(n1, sub(p[c as usize], p[a as usize])) > 0.0
                        && outside * dot(n2, sub(p[d as usize], p[a as usize])) > 0.0;
                    if valley && dot(n1, n2) < cos_limit {
                        creases.push(key);
                    }
                }
            }
        }
    }
    creases
}

/// Neighbouring segments whose common boundary is not concave are joined, the least concave
/// pair first, until every boundary left lies at least `salience` of its own radius inside
/// the convex hull of its two segments ([`JOIN_CONCAVITY`]). The hull is its support
/// function in 162 directions (an outer approximation), so two segments' hull is the max of
/// two vectors. A boundary whose vertices lie on concave creases (`on_crease`) for
/// [`CREASE_FRACTION`] of them is never joined: a sharp step is a part boundary however
/// shallow. Labels are renumbered in order of first face.
fn join_across_convex_boundaries(
    mesh: &TriMesh,
    labels: &mut [u32],
    salience: f64,
    on_crease: &[bool],
) {
    use crate::mesh::{dot, norm, sub};
    use std::collections::{BTreeMap, BTreeSet};
    let dirs: Vec<[f64; 3]> = crate::mesh::icosphere(2)
        .positions
        .iter()
        .map(|&p| {
            let n = norm(p);
            p.map(|x| x / n)
        })
        .collect();
    let count = labels.iter().map(|&l| l as usize + 1).max().unwrap_or(0);
    let mut support = vec![vec![f64::NEG_INFINITY; dirs.len()]; count];
    // Segments meeting at each vertex.
    let mut at: Vec<BTreeSet<usize>> = vec![BTreeSet::new(); mesh.positions.len()];
    for (i, f) in mesh.faces.iter().enumerate() {
        let l = labels[i] as usize;
        for &v in f {
            at[v as usize].insert(l);
            let x = mesh.positions[v as usize];
            for (k, &d) in dirs.iter().enumerate() {
                support[l][k] = support[l][k].max(dot(d, x));
            }
        }
    }
    // Boundary vertices of each pair of segments.
    let mut boundary: BTreeMap<(usize, usize), Vec<usize>> = BTreeMap::new();
    for (v, ls) in at.iter().enumerate() {
        let ls: Vec<usize> = ls.iter().copied().collect();
        for a in 0..ls.len() {
            for b in a + 1..ls.len() {
                boundary.entry((ls[a], ls[b])).or_default().push(v);
            }
        }
    }
    // Depth of a boundary inside the two segments' hull, in boundary radii.
    let concavity = |a: usize, b: usize, verts: &[usize], support: &[Vec<f64>]| {
        let along = verts.iter().filter(|&&v| on_crease[v]).count();
        if along as f64 >= CREASE_FRACTION * verts.len() as f64 {
            return f64::INFINITY;
        }
        let mut depth: Vec<f64> = verts
            .iter()
            .map(|&v| {
                let x = mesh.positions[v];
                dirs.iter()
                    .enumerate()
                    .map(|(k, &d)| support[a][k].max(support[b][k]) - dot(d, x))
                    .fold(f64::INFINITY, f64::min)
            })
            .collect();
        depth.sort_by(f64::total_cmp);
        let q = depth[(0.9 * (depth.len() - 1) as f64).round() as usize];
        let n = verts.len() as f64;
        let mut c = [0.0; 3];
        for &v in verts {
            for (ci, xi) in c.iter_mut().zip(mesh.positions[v]) {
                *ci += xi / n;
            }
        }
        let radius = (verts
            .iter()
            .map(|&v| {
                let d = sub(mesh.positions[v], c);
                dot(d, d)
            })
            .sum::<f64>()
            / n)
            .sqrt();
        q / radius.max(f64::MIN_POSITIVE)
    };
    // Each pair's boundary vertices and concavity; a join changes only the pairs it touches.
    let mut pairs: BTreeMap<(usize, usize), (Vec<usize>, f64)> = boundary
        .into_iter()
        .map(|((a, b), verts)| {
            let c = concavity(a, b, &verts, &support);
            ((a, b), (verts, c))
        })
        .collect();
    let mut parent: Vec<usize> = (0..count).collect();
    loop {
        let best = pairs
            .iter()
            .map(|(&(a, b), &(_, c))| (c, a, b))
            .min_by(|x, y| x.0.total_cmp(&y.0));
        let Some((c, a, b)) = best else { break };
        if !(c < salience) {
            break;
        }
        // b joins a.
        parent[b] = a;
        let joined = std::mem::take(&mut support[b]);
        for (h, g) in support[a].iter_mut().zip(joined) {
            *h = h.max(g);
        }
        let mut touched: BTreeMap<(usize, usize), Vec<usize>> = BTreeMap::new();
        pairs.retain(|&(x, y), (verts, _)| {
            if x != a && x != b && y != a && y != b {
                return true;
            }
            let (x, y) = (if x == b { a } else { x }, if y == b { a } else { y });
            if x != y {
                touched
                    .entry((x.min(y), x.max(y)))
                    .or_default()
                    .append(verts);
            }
            false
        });
        for ((x, y), mut verts) in touched {
            verts.sort_unstable();
            verts.dedup();
            let c = concavity(x, y, &verts, &support);
            pairs.insert((x, y), (verts, c));
        }
    }
    let root = |mut l: usize| {
        while parent[l] != l {
            l = parent[l];
        }
        l
    };
    let joined = numbered_in_order(labels.iter().map(|&l| root(l as usize)));
    labels.copy_from_slice(&joined);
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

/// Faces with at least two vertices in a region.
fn vertex_faces_of<'m>(
    mesh: &'m TriMesh,
    inside: &std::collections::HashSet<u32>,
) -> Vec<&'m [u32; 3]> {
    mesh.faces
        .iter()
        .filter(|f| f.iter().filter(|v| inside.contains(v)).count() >= 2)
        .collect()
}

/// Length-weighted centroid of the level set `values = y` inside the given faces.
fn level_set_centre(
    mesh: &TriMesh,
    values: &[f64],
    faces: &[&[u32; 3]],
    y: f64,
) -> Option<[f64; 3]> {
    level_set(mesh, values, faces, y).1
}

/// Where a bone's cross-section profile bends inward — a neck, the inner corner of a step:
/// the concave creases at which people divide shapes into parts (Hoffman & Richards' minima
/// rule). The profile is the radius r = perimeter/2π of the level sets (the cross-sections)
/// against arc length s along their centres, at 128 level values over the bone's range. At
/// each s it is compared with the mean of r at h before and after, for windows h of 1, 2, 4
/// and 8 local radii that fit inside the bone (windows that scale with the part, so the
/// rule has no length unit); a cut goes where the largest such excess is a local maximum of
/// at least `depth` times r and no deeper cut is within a radius. Before those, a cut goes
/// along every level set that concave `creases` cover for [`CREASE_FRACTION`] of its
/// length (sharp steps too shallow for the profile: a shaft's shoulders), at the creases'
/// mean value. Returns the cuts' level values, ascending.
fn profile_cuts(
    mesh: &TriMesh,
    values: &[f64],
    area: &[u32],
    depth: f64,
    creases: &[(u32, u32)],
) -> Vec<f64> {
    const SAMPLES: usize = 128;
    if area.len() < 16 {
        return Vec::new();
    }
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for &v in area {
        lo = lo.min(values[v as usize]);
        hi = hi.max(values[v as usize]);
    }
    if !(hi > lo) {
        return Vec::new();
    }
    let inside: std::collections::HashSet<u32> = area.iter().copied().collect();
    let faces = vertex_faces_of(mesh, &inside);
    // (level value, arc length, radius) of every non-empty level set.
    let mut profile: Vec<(f64, f64, f64)> = Vec::with_capacity(SAMPLES);
    let mut last: Option<[f64; 3]> = None;
    for k in 0..SAMPLES {
        let y = lo + (hi - lo) * (k as f64 + 0.5) / SAMPLES as f64;
        let (length, centre) = level_set(mesh, values, &faces, y);
        let Some(c) = centre else { continue };
        let s = match (last, profile.last()) {
            (Some(p), Some(&(_, s0, _))) => s0 + crate::mesh::norm(crate::mesh::sub(c, p)),
            _ => 0.0,
        };
        last = Some(c);
        profile.push((y, s, length / (2.0 * std::f64::consts::PI)));
    }
    let n = profile.len();
    if n < 5 {
        return Vec::new();
    }
    // Against mesh-resolution wiggles: [1 2 1]/4 on r.
    let r: Vec<f64> = (0..n)
        .map(|k| {
            let (a, b) = (
                profile[k.saturating_sub(1)].2,
                profile[(k + 1).min(n - 1)].2,
            );
            0.25 * (a + 2.0 * profile[k].2 + b)
        })
        .collect();
    let s: Vec<f64> = profile.iter().map(|p| p.1).collect();
    let radius_at = |x: f64| -> f64 {
        let j = s.partition_point(|&v| v < x).clamp(1, n - 1);
        let (s0, s1) = (s[j - 1], s[j]);
        let w = if s1 > s0 {
            ((x - s0) / (s1 - s0)).clamp(0.0, 1.0)
        } else {
            0.0
        };
        r[j - 1] + w * (r[j] - r[j - 1])
    };
    let end = s[n - 1];
    // Relative excess at the scales of 1, 2, 4 and 8 local radii that fit inside the bone: a
    // sharp step shows at the smallest, a long gradual neck at the larger ones.
    let excess: Vec<f64> = (0..n)
        .map(|k| {
            if !(r[k] > 0.0) {
                return f64::NEG_INFINITY;
            }
            [1.0, 2.0, 4.0, 8.0]
                .iter()
                .map(|m| m * r[k])
                .filter(|&h| s[k] - h >= 0.0 && s[k] + h <= end)
                .map(|h| (0.5 * (radius_at(s[k] - h) + radius_at(s[k] + h)) - r[k]) / r[k])
                .fold(f64::NEG_INFINITY, f64::max)
        })
        .collect();
    // Crease rings: level sets along which concave creases run for much of their length
    // (a step's inner corner, however shallow). Each crease edge counts at its mean value,
    // in bins of the sample spacing; a level set gathers its own bin and the two beside it.
    let bin_width = (hi - lo) / SAMPLES as f64;
    let bin_of = |y: f64| (((y - lo) / bin_width).max(0.0) as usize).min(SAMPLES - 1);
    let (mut crease_length, mut crease_moment) = (vec![0.0; SAMPLES], vec![0.0; SAMPLES]);
    for &(a, b) in creases {
        if !(inside.contains(&a) && inside.contains(&b)) {
            continue;
        }
        let y = 0.5 * (values[a as usize] + values[b as usize]);
        let len = crate::mesh::norm(crate::mesh::sub(
            mesh.positions[a as usize],
            mesh.positions[b as usize],
        ));
        crease_length[bin_of(y)] += len;
        crease_moment[bin_of(y)] += len * y;
    }
    // (fraction of the level set on creases, the creases' mean value) per profile point.
    let along: Vec<(f64, f64)> = (0..n)
        .map(|k| {
            let bin = bin_of(profile[k].0);
            let bins = bin.saturating_sub(1)..(bin + 2).min(SAMPLES);
            let len: f64 = crease_length[bins.clone()].iter().sum();
            let moment: f64 = crease_moment[bins].iter().sum();
            let perimeter = 2.0 * std::f64::consts::PI * r[k];
            if len > 0.0 && perimeter > 0.0 {
                (len / perimeter, moment / len)
            } else {
                (0.0, profile[k].0)
            }
        })
        .collect();
    let mut rings: Vec<usize> = (0..n)
        .filter(|&k| {
            let f = along[k].0;
            f >= CREASE_FRACTION
                && (k == 0 || f >= along[k - 1].0)
                && (k + 1 == n || f > along[k + 1].0)
        })
        .collect();
    rings.sort_by(|&a, &b| along[b].0.total_cmp(&along[a].0));
    let mut profile_bends: Vec<usize> = (1..n - 1)
        .filter(|&k| excess[k] >= depth && excess[k] >= excess[k - 1] && excess[k] > excess[k + 1])
        .collect();
    profile_bends.sort_by(|&a, &b| excess[b].total_cmp(&excess[a]));
    // Creases first (where one is, the boundary is), then the deepest bends; no cut within a
    // radius of another.
    let mut cuts: Vec<usize> = Vec::new();
    let mut out: Vec<f64> = Vec::new();
    let candidates = rings
        .into_iter()
        .map(|k| (k, along[k].1))
        .chain(profile_bends.into_iter().map(|k| (k, profile[k].0)));
    for (k, value) in candidates {
        if cuts.iter().all(|&c| (s[c] - s[k]).abs() > r[c].max(r[k])) {
            cuts.push(k);
            out.push(value);
        }
    }
    out.sort_by(f64::total_cmp);
    out
}

/// The length of the level set `f = y` in `faces` and its length-weighted centroid.
fn level_set(
    mesh: &TriMesh,
    values: &[f64],
    faces: &[&[u32; 3]],
    y: f64,
) -> (f64, Option<[f64; 3]>) {
    let (mut c, mut total) = ([0.0; 3], 0.0);
    for f in faces {
        let mut pts = Vec::with_capacity(2);
        for k in 0..3 {
            let (a, b) = (f[k] as usize, f[(k + 1) % 3] as usize);
            let (fa, fb) = (values[a], values[b]);
            if (fa - y) * (fb - y) < 0.0 {
                let s = (y - fa) / (fb - fa);
                let (pa, pb) = (mesh.positions[a], mesh.positions[b]);
                pts.push([0, 1, 2].map(|d| pa[d] + s * (pb[d] - pa[d])));
            }
        }
        if let [p, q] = pts[..] {
            let len =
                ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt();
            for d in 0..3 {
                c[d] += len * 0.5 * (p[d] + q[d]);
            }
            total += len;
        }
    }
    (
        total,
        (total > 0.0).then(|| [c[0] / total, c[1] / total, c[2] / total]),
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Labels of a sphere cut by the plane z = `z0` (and, for `three`, by z = −`z0`).
    fn sphere_halves(mesh: &TriMesh, z0: f64, three: bool) -> Vec<u32> {
        mesh.faces
            .iter()
            .map(|f| {
                let z = f
                    .iter()
                    .map(|&v| mesh.positions[v as usize][2])
                    .sum::<f64>()
                    / 3.0;
                u32::from(z > z0) + u32::from(three && z < -z0) * 2
            })
            .collect()
    }

    /// The icosahedron's edges are convex (normals 41.8° apart): no creases. With one
    /// vertex pushed in through the centre (to −0.2 of its position), its five edges are
    /// valleys sharper than 30° and the only creases — the same with the mesh turned inside
    /// out.
    #[test]
    fn creases_are_the_concave_sharp_edges() {
        let mut m = crate::mesh::icosphere(0);
        assert!(concave_creases(&m).is_empty());
        m.positions[0] = m.positions[0].map(|x| -0.2 * x);
        let spokes = |m: &TriMesh| {
            let mut c = concave_creases(m);
            c.sort_unstable();
            c
        };
        let found = spokes(&m);
        assert_eq!(found.len(), 5, "{found:?}");
        assert!(found.iter().all(|&(a, _)| a == 0), "{found:?}");
        for f in &mut m.faces {
            f.swap(1, 2);
        }
        assert_eq!(spokes(&m), found);
    }

    #[test]
    fn cuts_across_a_convex_surface_are_joined_and_a_neck_is_kept() {
        // A sphere cut anywhere: every boundary lies on the hull, one segment is left.
        let sphere = crate::mesh::icosphere(4);
        for (z0, three) in [(0.0, false), (0.6, false), (0.3, true)] {
            let mut labels = sphere_halves(&sphere, z0, three);
            join_across_convex_boundaries(
                &sphere,
                &mut labels,
                JOIN_CONCAVITY,
                &vec![false; sphere.positions.len()],
            );
            assert!(labels.iter().all(|&l| l == 0), "z0 = {z0}: {labels:?}");
        }
        // Two spheres joined by a neck a third as wide, cut at the neck: the boundary lies
        // deep inside the hull of the two, so the halves stay apart.
        let mut dumbbell = crate::mesh::icosphere(4);
        for p in &mut dumbbell.positions {
            p[2] *= 2.2;
            let s = 1.0 - (2.0 / 3.0) * (-(p[2] / 0.5).powi(2)).exp();
            p[0] *= s;
            p[1] *= s;
        }
        let mut labels = sphere_halves(&dumbbell, 0.0, false);
        let before = labels.clone();
        join_across_convex_boundaries(
            &dumbbell,
            &mut labels,
            JOIN_CONCAVITY,
            &vec![false; dumbbell.positions.len()],
        );
        // The same two parts (renumbered in order of first face).
        let first = before[0];
        assert!(
            labels
                .iter()
                .zip(&before)
                .all(|(&l, &b)| (l == 0) == (b == first))
        );
        assert!(labels.contains(&1));
    }
}
