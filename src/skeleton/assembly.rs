//! The final skeleton (§5.5): its public form (nodes, bones, polylines) and its assembly from
//! the refined structure — joint centres, bone polylines through level-set band centroids,
//! regular two-bone joints dissolved.

use super::geometry;
use super::level_sets::{level_set_centre, vertex_faces_of};
use super::options::*;
use super::structure::*;
use crate::mesh::TriMesh;
use serde::{Deserialize, Serialize};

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
pub(super) fn assemble(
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
