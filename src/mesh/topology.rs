//! Topological and geometric measurements of a [`TriMesh`].

use super::TriMesh;
use crate::error::{Error, Result};
use serde::Serialize;

/// What a mesh is: counts, manifoldness, boundary, components, genus, degeneracies.
///
/// Conventions: `edges` are distinct undirected vertex pairs of non-degenerate faces; a
/// boundary edge has one incident face, a non-manifold edge three or more; a non-manifold
/// vertex is one whose incident faces form more than one edge-connected fan (a "bow-tie"),
/// or which lies on a non-manifold edge. `components` are face-connected components (faces
/// sharing a vertex are connected). `euler = V − E + F` counts referenced vertices only.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct MeshReport {
    /// All vertices in the file.
    pub vertices: usize,
    /// All triangles (after fan triangulation of polygons).
    pub faces: usize,
    /// Distinct undirected edges.
    pub edges: usize,
    /// Edges with exactly one incident face.
    pub boundary_edges: usize,
    /// Closed loops formed by boundary edges.
    pub boundary_loops: usize,
    /// Edges with three or more incident faces.
    pub nonmanifold_edges: usize,
    /// Vertices whose neighbourhood is not a single disc or half-disc.
    pub nonmanifold_vertices: usize,
    /// Vertices no face refers to.
    pub unreferenced_vertices: usize,
    /// Face-connected components.
    pub components: usize,
    /// Euler characteristic V − E + F of the referenced part.
    pub euler: i64,
    /// Genus, when every component is a closed oriented 2-manifold: `(2·C − χ) / 2`.
    pub genus: Option<i64>,
    /// Whether every manifold edge is traversed once in each direction by its two faces.
    pub consistently_oriented: bool,
    /// Faces whose area is zero to rounding (collinear or repeated vertices).
    pub zero_area_faces: usize,
    /// Faces that repeat a vertex index.
    pub repeated_index_faces: usize,
    /// Axis-aligned bounding box of the referenced vertices: `[min, max]`.
    pub bounding_box: [[f64; 3]; 2],
    /// Total surface area.
    pub area: f64,
}

impl MeshReport {
    /// True for a closed (no boundary) oriented 2-manifold, the case the Reeb-graph genus
    /// formulas assume.
    pub fn is_closed_manifold(&self) -> bool {
        self.boundary_edges == 0
            && self.nonmanifold_edges == 0
            && self.nonmanifold_vertices == 0
            && self.consistently_oriented
    }
}

struct UnionFind(Vec<u32>);

impl UnionFind {
    fn new(n: usize) -> Self {
        UnionFind((0..n as u32).collect())
    }
    fn find(&mut self, mut x: u32) -> u32 {
        while self.0[x as usize] != x {
            let p = self.0[x as usize];
            self.0[x as usize] = self.0[p as usize];
            x = p;
        }
        x
    }
    fn union(&mut self, a: u32, b: u32) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            self.0[ra.max(rb) as usize] = ra.min(rb);
        }
    }
}

impl TriMesh {
    /// Measures the mesh. O(F log F).
    pub fn report(&self) -> MeshReport {
        let n = self.num_vertices();
        let mut referenced = vec![false; n];
        let mut repeated_index_faces = 0;
        let mut zero_area_faces = 0;
        let mut area = 0.0;
        // Directed half-edges (a, b, face) of faces with three distinct indices.
        let mut half_edges: Vec<(u32, u32, u32)> = Vec::with_capacity(self.faces.len() * 3);
        let scale = self.bbox_diagonal();
        for (fi, f) in self.faces.iter().enumerate() {
            for &v in f {
                referenced[v as usize] = true;
            }
            if f[0] == f[1] || f[1] == f[2] || f[2] == f[0] {
                repeated_index_faces += 1;
                zero_area_faces += 1;
                continue;
            }
            let a = self.face_area(f);
            area += a;
            if a <= 1e-14 * scale * scale {
                zero_area_faces += 1;
            }
            for e in 0..3 {
                half_edges.push((f[e], f[(e + 1) % 3], fi as u32));
            }
        }
        // Group half-edges by undirected edge.
        let mut undirected: Vec<(u32, u32, u32, bool)> = half_edges
            .iter()
            .map(|&(a, b, f)| (a.min(b), a.max(b), f, a < b))
            .collect();
        undirected.sort_unstable();
        let mut edges = 0;
        let mut boundary_edges = 0;
        let mut nonmanifold_edges = 0;
        let mut consistently_oriented = true;
        let mut on_nonmanifold_edge = vec![false; n];
        let mut boundary_uf = UnionFind::new(n);
        let mut on_boundary = vec![false; n];
        let mut i = 0;
        while i < undirected.len() {
            let (a, b) = (undirected[i].0, undirected[i].1);
            let mut j = i;
            while j < undirected.len() && undirected[j].0 == a && undirected[j].1 == b {
                j += 1;
            }
            edges += 1;
            match j - i {
                1 => {
                    boundary_edges += 1;
                    boundary_uf.union(a, b);
                    on_boundary[a as usize] = true;
                    on_boundary[b as usize] = true;
                }
                2 => {
                    if undirected[i].3 == undirected[i + 1].3 {
                        consistently_oriented = false;
                    }
                }
                _ => {
                    nonmanifold_edges += 1;
                    on_nonmanifold_edge[a as usize] = true;
                    on_nonmanifold_edge[b as usize] = true;
                }
            }
            i = j;
        }
        let boundary_loops = {
            let mut roots: Vec<u32> = (0..n as u32)
                .filter(|&v| on_boundary[v as usize])
                .map(|v| boundary_uf.find(v))
                .collect();
            roots.sort_unstable();
            roots.dedup();
            roots.len()
        };
        // A vertex is non-manifold when its incident faces fall into several fans: faces
        // around v are joined when they share an edge (v, w); more than one group is a bow-tie.
        let mut corners: Vec<(u32, u32, u32)> = Vec::with_capacity(self.faces.len() * 6);
        for (fi, f) in self.faces.iter().enumerate() {
            if f[0] != f[1] && f[1] != f[2] && f[2] != f[0] {
                for e in 0..3 {
                    let (v, a, b) = (f[e], f[(e + 1) % 3], f[(e + 2) % 3]);
                    corners.push((v, a, fi as u32));
                    corners.push((v, b, fi as u32));
                }
            }
        }
        corners.sort_unstable();
        let mut nonmanifold_vertices = 0;
        let mut i = 0;
        let mut local: Vec<u32> = Vec::new();
        let mut parent: Vec<usize> = Vec::new();
        while i < corners.len() {
            let v = corners[i].0;
            let mut j = i;
            while j < corners.len() && corners[j].0 == v {
                j += 1;
            }
            let ring = &corners[i..j];
            local.clear();
            local.extend(ring.iter().map(|c| c.2));
            local.sort_unstable();
            local.dedup();
            parent.clear();
            parent.extend(0..local.len());
            fn root(p: &mut [usize], mut x: usize) -> usize {
                while p[x] != x {
                    p[x] = p[p[x]];
                    x = p[x];
                }
                x
            }
            let mut groups = local.len();
            for w in ring.windows(2) {
                if w[0].1 == w[1].1 {
                    let a = local.binary_search(&w[0].2).unwrap();
                    let b = local.binary_search(&w[1].2).unwrap();
                    let (ra, rb) = (root(&mut parent, a), root(&mut parent, b));
                    if ra != rb {
                        parent[ra] = rb;
                        groups -= 1;
                    }
                }
            }
            if groups > 1 || on_nonmanifold_edge[v as usize] {
                nonmanifold_vertices += 1;
            }
            i = j;
        }
        // Face-connected components via shared vertices.
        let mut vuf = UnionFind::new(n);
        for f in &self.faces {
            vuf.union(f[0], f[1]);
            vuf.union(f[1], f[2]);
        }
        let mut roots: Vec<u32> = (0..n as u32)
            .filter(|&v| referenced[v as usize])
            .map(|v| vuf.find(v))
            .collect();
        roots.sort_unstable();
        roots.dedup();
        let components = roots.len();
        let referenced_count = referenced.iter().filter(|&&r| r).count();
        let proper_faces = self.faces.len() - repeated_index_faces;
        let euler = referenced_count as i64 - edges as i64 + proper_faces as i64;
        let closed = boundary_edges == 0 && nonmanifold_edges == 0 && nonmanifold_vertices == 0;
        let genus = (closed && consistently_oriented && (2 * components as i64 - euler) % 2 == 0)
            .then(|| (2 * components as i64 - euler) / 2);
        MeshReport {
            vertices: n,
            faces: self.faces.len(),
            edges,
            boundary_edges,
            boundary_loops,
            nonmanifold_edges,
            nonmanifold_vertices,
            unreferenced_vertices: n - referenced_count,
            components,
            euler,
            genus,
            consistently_oriented,
            zero_area_faces,
            repeated_index_faces,
            bounding_box: self.bbox(),
            area,
        }
    }

    fn bbox(&self) -> [[f64; 3]; 2] {
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for f in &self.faces {
            for &v in f {
                let p = self.positions[v as usize];
                for d in 0..3 {
                    lo[d] = lo[d].min(p[d]);
                    hi[d] = hi[d].max(p[d]);
                }
            }
        }
        if self.faces.is_empty() {
            return [[0.0; 3]; 2];
        }
        [lo, hi]
    }

    /// Length of the bounding-box diagonal (the mesh's length scale).
    pub fn bbox_diagonal(&self) -> f64 {
        let [lo, hi] = self.bbox();
        super::norm(super::sub(hi, lo))
    }

    /// Checks what the spectral stages need: at least one face, every vertex referenced,
    /// one connected component, a manifold (boundary allowed: Neumann conditions), and no
    /// repeated-index faces. Returns the report for further use.
    pub fn check_analysable(&self) -> Result<MeshReport> {
        let r = self.report();
        let fail = |message: String| {
            Err(Error::InvalidMesh {
                context: self.name.clone(),
                message,
            })
        };
        if r.faces == 0 {
            return fail("the mesh has no faces".into());
        }
        if r.nonmanifold_edges > 0 || r.nonmanifold_vertices > 0 {
            return fail(format!(
                "not a manifold: {} non-manifold edges and {} non-manifold vertices (see `adf info`)",
                r.nonmanifold_edges, r.nonmanifold_vertices
            ));
        }
        if r.repeated_index_faces > 0 {
            return fail(format!(
                "{} faces repeat a vertex index",
                r.repeated_index_faces
            ));
        }
        if r.unreferenced_vertices > 0 {
            return fail(format!(
                "{} vertices are not used by any face; remove them first",
                r.unreferenced_vertices
            ));
        }
        if r.components > 1 {
            return fail(format!(
                "the mesh has {} connected components; the ADF needs one (λ₁ would be 0)",
                r.components
            ));
        }
        if !(r.area > 0.0) {
            return fail("the mesh has zero area".into());
        }
        Ok(r)
    }
}
