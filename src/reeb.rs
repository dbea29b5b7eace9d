//! Stage 5a: the Reeb graph of a piecewise-linear function on a closed triangulated surface
//! of any genus, and its embedding (the Reeb skeleton).
//!
//! Vertices are totally ordered by (value, vertex id) — a symbolic perturbation, so ties and
//! flat regions are handled. A sweep in that order tracks the level-set cycles: at level
//! "just above vertex r" an edge is *active* when its lower end is ≤ r < its upper end, and
//! each active edge carries the id of the Reeb arc its level-set cycle belongs to. At a
//! regular vertex (one lower and one upper piece in its link) the new upper edges inherit the
//! arc of the lower ones. At a critical vertex (minimum, maximum, saddle of any
//! multiplicity) the arcs of the lower pieces end; each level-set cycle just above it is
//! walked triangle by triangle (the only non-local step), given a new arc and relabelled —
//! this is what finds loops on surfaces of genus > 0, where a split and a merge of the same
//! cycle cannot be told apart locally. Cost: O(n log n) for the order plus the lengths of the
//! level-set cycles through critical points. Every vertex and triangle gets its arc.
//!
//! ```
//! // Height on a torus: a minimum, two saddles, a maximum and one loop (genus 1).
//! let torus = adf::mesh::torus(1.0, 0.35, 40, 16);
//! let x: Vec<f64> = torus.positions.iter().map(|p| p[0]).collect();
//! let g = adf::reeb::reeb_graph(&torus, &x).unwrap();
//! assert_eq!((g.nodes.len(), g.arcs.len(), g.loops()), (4, 4, 1));
//! assert_eq!(g.morse_sum(), 0); // the Euler characteristic of a torus
//! ```

use crate::error::{Error, Result};
use crate::mesh::TriMesh;
use serde::Serialize;

/// What a critical point is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum CriticalKind {
    /// A source: every neighbour is higher.
    Minimum,
    /// A sink: every neighbour is lower.
    Maximum,
    /// Lower link in `multiplicity + 1` pieces.
    Saddle,
}

/// A node of the Reeb graph: a critical vertex.
#[derive(Clone, Debug, Serialize)]
pub struct ReebNode {
    /// The mesh vertex.
    pub vertex: u32,
    /// Its kind.
    pub kind: CriticalKind,
    /// Function value.
    pub value: f64,
    /// Saddle multiplicity (pieces of the lower link − 1); 0 for extrema.
    pub multiplicity: u32,
}

/// An arc of the Reeb graph: a family of level-set cycles between two critical points.
#[derive(Clone, Debug, Serialize)]
pub struct ReebArc {
    /// Node where the arc starts (lower value).
    pub from: usize,
    /// Node where it ends (higher value).
    pub to: usize,
    /// Its regular vertices, in increasing order of value.
    pub vertices: Vec<u32>,
}

/// The Reeb graph of a function on a mesh, with every vertex and face labelled by its arc.
#[derive(Clone, Debug)]
pub struct ReebGraph {
    /// Critical points.
    pub nodes: Vec<ReebNode>,
    /// Arcs between them.
    pub arcs: Vec<ReebArc>,
    /// Arc of each vertex (a critical vertex gets one of its outgoing arcs, or its incoming
    /// arc at a maximum).
    pub vertex_arc: Vec<u32>,
    /// Arc of each face (the arc of the level set crossing it just above its middle vertex).
    pub face_arc: Vec<u32>,
    /// Rank of each vertex in the (value, id) order.
    pub rank: Vec<u32>,
}

const NONE: u32 = u32::MAX;

/// Independent cycles of a graph (its first Betti number): edges − nodes + components.
pub fn independent_cycles(nodes: usize, edges: impl Iterator<Item = (usize, usize)>) -> usize {
    let mut parent: Vec<usize> = (0..nodes).collect();
    fn find(p: &mut [usize], mut x: usize) -> usize {
        while p[x] != x {
            p[x] = p[p[x]];
            x = p[x];
        }
        x
    }
    let (mut components, mut count) = (nodes, 0);
    for (a, b) in edges {
        count += 1;
        let (x, y) = (find(&mut parent, a), find(&mut parent, b));
        if x != y {
            parent[x] = y;
            components -= 1;
        }
    }
    count + components - nodes
}

impl ReebGraph {
    /// Independent cycles: arcs − nodes + connected components. Equals the genus on a closed
    /// orientable surface.
    pub fn loops(&self) -> usize {
        independent_cycles(self.nodes.len(), self.arcs.iter().map(|a| (a.from, a.to)))
    }

    /// `#maxima − Σ saddle multiplicities + #minima`, which equals the Euler characteristic
    /// (PL Morse theory).
    pub fn morse_sum(&self) -> i64 {
        self.nodes
            .iter()
            .map(|n| match n.kind {
                CriticalKind::Minimum | CriticalKind::Maximum => 1,
                CriticalKind::Saddle => -(n.multiplicity as i64),
            })
            .sum()
    }

    /// Count of nodes of a kind.
    pub fn count(&self, kind: CriticalKind) -> usize {
        self.nodes.iter().filter(|n| n.kind == kind).count()
    }

    /// The Reeb skeleton of an arc: centroids (weighted by `weights`, e.g. vertex areas) of
    /// its vertices in `samples` bands of equal value range, from the start node's vertex to
    /// the end node's. Vertex bands stand in for level-set components (their centroids agree
    /// up to the mesh spacing).
    pub fn arc_polyline(
        &self,
        arc: usize,
        positions: &[[f64; 3]],
        values: &[f64],
        weights: &[f64],
        samples: usize,
    ) -> Vec<[f64; 3]> {
        let a = &self.arcs[arc];
        let (n0, n1) = (&self.nodes[a.from], &self.nodes[a.to]);
        let mut line = vec![positions[n0.vertex as usize]];
        let (lo, hi) = (n0.value, n1.value);
        let samples = samples.max(1);
        let mut sums = vec![([0.0; 3], 0.0); samples];
        for &v in &a.vertices {
            let t = if hi > lo {
                ((values[v as usize] - lo) / (hi - lo)).clamp(0.0, 1.0)
            } else {
                0.5
            };
            let b = ((t * samples as f64) as usize).min(samples - 1);
            let w = weights[v as usize];
            for (s, x) in sums[b].0.iter_mut().zip(positions[v as usize]) {
                *s += w * x;
            }
            sums[b].1 += w;
        }
        for (s, w) in sums {
            if w > 0.0 {
                line.push([s[0] / w, s[1] / w, s[2] / w]);
            }
        }
        line.push(positions[n1.vertex as usize]);
        line
    }
}

/// Edges of a closed manifold mesh with their two triangles, and per-triangle edges.
struct EdgeTopology {
    /// (lower vertex id, higher vertex id) by id.
    ends: Vec<[u32; 2]>,
    tris: Vec<[u32; 2]>,
    face_edges: Vec<[u32; 3]>,
    /// Edges around each vertex, CSR.
    vert_ptr: Vec<usize>,
    vert_edges: Vec<u32>,
}

fn edge_topology(mesh: &TriMesh) -> Result<EdgeTopology> {
    let nf = mesh.faces.len();
    let mut half: Vec<(u32, u32, u32, u8)> = Vec::with_capacity(3 * nf);
    for (t, f) in mesh.faces.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            half.push((a.min(b), a.max(b), t as u32, k as u8));
        }
    }
    half.sort_unstable();
    let mut ends = Vec::with_capacity(half.len() / 2);
    let mut tris = Vec::with_capacity(half.len() / 2);
    let mut face_edges = vec![[NONE; 3]; nf];
    let mut i = 0;
    while i < half.len() {
        let mut j = i;
        while j < half.len() && half[j].0 == half[i].0 && half[j].1 == half[i].1 {
            j += 1;
        }
        if j - i != 2 {
            return Err(Error::InvalidMesh {
                context: mesh.name.clone(),
                message: format!(
                    "the Reeb graph needs a closed manifold surface, but edge {}–{} has {} \
                     triangle(s)",
                    half[i].0,
                    half[i].1,
                    j - i
                ),
            });
        }
        let e = ends.len() as u32;
        ends.push([half[i].0, half[i].1]);
        tris.push([half[i].2, half[i + 1].2]);
        for h in &half[i..j] {
            face_edges[h.2 as usize][h.3 as usize] = e;
        }
        i = j;
    }
    let n = mesh.num_vertices();
    let mut vert_ptr = vec![0usize; n + 1];
    for e in &ends {
        vert_ptr[e[0] as usize + 1] += 1;
        vert_ptr[e[1] as usize + 1] += 1;
    }
    for v in 0..n {
        vert_ptr[v + 1] += vert_ptr[v];
    }
    let mut fill = vert_ptr.clone();
    let mut vert_edges = vec![0u32; 2 * ends.len()];
    for (id, e) in ends.iter().enumerate() {
        for &v in e {
            vert_edges[fill[v as usize]] = id as u32;
            fill[v as usize] += 1;
        }
    }
    Ok(EdgeTopology {
        ends,
        tris,
        face_edges,
        vert_ptr,
        vert_edges,
    })
}

/// The Reeb graph of per-vertex `values` on a closed manifold mesh.
pub fn reeb_graph(mesh: &TriMesh, values: &[f64]) -> Result<ReebGraph> {
    let n = mesh.num_vertices();
    if values.len() != n {
        return Err(Error::InvalidRequest(format!(
            "{} values for {n} vertices",
            values.len()
        )));
    }
    if let Some(v) = values.iter().position(|x| !x.is_finite()) {
        return Err(Error::InvalidRequest(format!(
            "the function is not finite at vertex {v}"
        )));
    }
    let topo = edge_topology(mesh)?;
    let mut order: Vec<u32> = (0..n as u32).collect();
    order.sort_unstable_by(|&a, &b| {
        values[a as usize]
            .total_cmp(&values[b as usize])
            .then(a.cmp(&b))
    });
    let mut rank = vec![0u32; n];
    for (r, &v) in order.iter().enumerate() {
        rank[v as usize] = r as u32;
    }
    // Faces around each vertex (for the face labels).
    let mut face_ptr = vec![0usize; n + 1];
    for f in &mesh.faces {
        for &v in f {
            face_ptr[v as usize + 1] += 1;
        }
    }
    for v in 0..n {
        face_ptr[v + 1] += face_ptr[v];
    }
    let mut fill = face_ptr.clone();
    let mut vert_faces = vec![0u32; 3 * mesh.faces.len()];
    for (t, f) in mesh.faces.iter().enumerate() {
        for &v in f {
            vert_faces[fill[v as usize]] = t as u32;
            fill[v as usize] += 1;
        }
    }

    let ne = topo.ends.len();
    let mut label = vec![NONE; ne];
    let mut stamp = vec![NONE; ne];
    let mut nodes: Vec<ReebNode> = Vec::new();
    let mut arcs: Vec<ReebArc> = Vec::new();
    let mut vertex_arc = vec![NONE; n];
    let mut face_arc = vec![NONE; mesh.faces.len()];
    let other = |e: usize, v: u32| {
        let [a, b] = topo.ends[e];
        if a == v { b } else { a }
    };
    let mut lower_labels: Vec<u32> = Vec::new();
    let mut upper: Vec<usize> = Vec::new();
    for (r, &v) in order.iter().enumerate() {
        let r = r as u32;
        lower_labels.clear();
        upper.clear();
        for &e in &topo.vert_edges[topo.vert_ptr[v as usize]..topo.vert_ptr[v as usize + 1]] {
            let e = e as usize;
            if rank[other(e, v) as usize] < r {
                if !lower_labels.contains(&label[e]) {
                    lower_labels.push(label[e]);
                }
            } else {
                upper.push(e);
            }
        }
        // Pieces of the link: link edges (opposite v in its triangles) with one end lower
        // and one upper, halved.
        let mut mixed = 0;
        for &t in &vert_faces[face_ptr[v as usize]..face_ptr[v as usize + 1]] {
            let f = mesh.faces[t as usize];
            let k = f.iter().position(|&x| x == v).unwrap();
            let (a, b) = (f[(k + 1) % 3], f[(k + 2) % 3]);
            if (rank[a as usize] < r) != (rank[b as usize] < r) {
                mixed += 1;
            }
        }
        let pieces = mixed / 2;
        let kind = if lower_labels.is_empty() {
            Some(CriticalKind::Minimum)
        } else if upper.is_empty() {
            Some(CriticalKind::Maximum)
        } else if pieces >= 2 {
            Some(CriticalKind::Saddle)
        } else {
            None
        };
        match kind {
            None => {
                // Regular: one lower piece on one cycle, continued by the upper edges.
                let l = lower_labels[0];
                for &e in &upper {
                    label[e] = l;
                }
                arcs[l as usize].vertices.push(v);
                vertex_arc[v as usize] = l;
            }
            Some(kind) => {
                let node = nodes.len();
                nodes.push(ReebNode {
                    vertex: v,
                    kind,
                    value: values[v as usize],
                    multiplicity: if kind == CriticalKind::Saddle {
                        pieces as u32 - 1
                    } else {
                        0
                    },
                });
                for &l in &lower_labels {
                    arcs[l as usize].to = node;
                }
                if let Some(&l) = lower_labels.first() {
                    vertex_arc[v as usize] = l;
                }
                for &e0 in &upper {
                    if stamp[e0] == node as u32 {
                        continue;
                    }
                    let id = arcs.len() as u32;
                    arcs.push(ReebArc {
                        from: node,
                        to: usize::MAX,
                        vertices: Vec::new(),
                    });
                    if vertex_arc[v as usize] == NONE {
                        vertex_arc[v as usize] = id;
                    }
                    // Walk the level-set cycle above v that passes through edge e0.
                    let active = |e: usize| {
                        let [a, b] = topo.ends[e];
                        let (ra, rb) = (rank[a as usize], rank[b as usize]);
                        ra.min(rb) <= r && r < ra.max(rb)
                    };
                    let (mut e, mut t) = (e0, topo.tris[e0][0] as usize);
                    loop {
                        label[e] = id;
                        stamp[e] = node as u32;
                        let next = topo.face_edges[t]
                            .iter()
                            .map(|&x| x as usize)
                            .find(|&x| x != e && active(x))
                            .expect(
                                "a level set crossing a triangle leaves through one other edge",
                            );
                        let [t0, t1] = topo.tris[next];
                        t = if t0 as usize == t {
                            t1 as usize
                        } else {
                            t0 as usize
                        };
                        e = next;
                        if e == e0 {
                            break;
                        }
                    }
                }
            }
        }
        // Faces whose middle vertex is v: the arc of their (min, max) edge just above v.
        for &t in &vert_faces[face_ptr[v as usize]..face_ptr[v as usize + 1]] {
            let f = mesh.faces[t as usize];
            let rs = f.map(|x| rank[x as usize]);
            let mid = rs[0].max(rs[1]).min(rs[0].min(rs[1]).max(rs[2]));
            if mid != r {
                continue;
            }
            let e = topo.face_edges[t as usize]
                .iter()
                .map(|&x| x as usize)
                .find(|&x| !topo.ends[x].contains(&v))
                .unwrap();
            face_arc[t as usize] = label[e];
        }
    }
    if arcs.iter().any(|a| a.to == usize::MAX) {
        return Err(Error::Numerical(
            "Reeb graph sweep left an arc open (the surface is not closed?)".into(),
        ));
    }
    Ok(ReebGraph {
        nodes,
        arcs,
        vertex_arc,
        face_arc,
        rank,
    })
}
