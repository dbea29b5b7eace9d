//! Joints and bones of one level (§5.3): ownership of mesh vertices by joints and bones,
//! derived from the Reeb graph of ADF_t, and the gluing of touching joint areas.

use crate::error::Result;
use crate::mesh::TriMesh;
use crate::reeb::{CriticalKind, ReebGraph, reeb_graph};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum NodeRef {
    Joint(usize),
    Tip(usize),
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Owner {
    Joint(usize),
    Bone(usize),
}

#[derive(Clone, Debug)]
pub(super) struct Joint {
    pub(super) improvement: bool,
}

#[derive(Clone, Debug)]
pub(super) struct Bone {
    pub(super) from: NodeRef,
    pub(super) to: NodeRef,
    /// Critical vertices at its two ends (from, to).
    pub(super) ends: [u32; 2],
    /// Index of the level it came from.
    pub(super) level: usize,
    /// Its arc in that level's Reeb graph.
    pub(super) arc: usize,
    /// The area of the improvement joint it climbed into, when that limb end became its tip
    /// ([`Structure::tip_limb_ends`]); part of the bone's segment, not of its level sets.
    pub(super) top: Vec<u32>,
}

/// The joints and bones of one or more levels, as ownership of mesh vertices.
#[derive(Clone, Debug)]
pub(super) struct Structure {
    pub(super) owner: Vec<Owner>,
    pub(super) joints: Vec<Joint>,
    pub(super) tips: Vec<u32>,
    pub(super) bones: Vec<Bone>,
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

pub(super) struct UnionFind(pub(super) Vec<usize>);
impl UnionFind {
    pub(super) fn new(n: usize) -> Self {
        UnionFind((0..n).collect())
    }
    pub(super) fn find(&mut self, mut x: usize) -> usize {
        while self.0[x] != x {
            self.0[x] = self.0[self.0[x]];
            x = self.0[x];
        }
        x
    }
    pub(super) fn union(&mut self, a: usize, b: usize) -> bool {
        let (a, b) = (self.find(a), self.find(b));
        if a == b {
            return false;
        }
        self.0[a] = b;
        true
    }
}

/// Joints and bones of one level (§5.3).
pub(super) fn level_structure(level: &Level, level_index: usize) -> Structure {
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
    pub(super) fn glue_touching_joints(&mut self, adjacency: &(Vec<usize>, Vec<u32>)) {
        let (offsets, nbrs) = adjacency;
        loop {
            let mut touching = std::collections::BTreeSet::new();
            for (v, o) in self.owner.iter().enumerate() {
                let Owner::Joint(a) = *o else { continue };
                for &u in &nbrs[offsets[v]..offsets[v + 1]] {
                    if let Owner::Joint(c) = self.owner[u as usize]
                        && a < c
                    {
                        touching.insert((a, c));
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
    pub(super) fn remove_joint(&mut self, j: usize) {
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

    /// Each bone's own area: the vertices it owns, less a tipped limb end's top (which is
    /// part of its segment but not of its level sets).
    pub(super) fn bone_areas(&self) -> Vec<Vec<u32>> {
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

    pub(super) fn vertices_of(&self, o: Owner) -> Vec<u32> {
        (0..self.owner.len() as u32)
            .filter(|&v| self.owner[v as usize] == o)
            .collect()
    }
}
