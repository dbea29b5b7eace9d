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
    /// The largest components by area (at most [`LISTED_COMPONENTS`]), largest first.
    pub largest_components: Vec<ComponentSize>,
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

/// How many of the largest components a report lists.
pub const LISTED_COMPONENTS: usize = 8;

/// Size of one connected component.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ComponentSize {
    /// Vertices it uses.
    pub vertices: usize,
    /// Its faces (repeated-index faces included).
    pub faces: usize,
    /// Its area.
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
    /// Measures the mesh: O(F) plus a small sort per vertex ring.
    pub fn report(&self) -> MeshReport {
        let n = self.num_vertices();
        let mut referenced = vec![false; n];
        let mut repeated_index_faces = 0;
        let mut zero_area_faces = 0;
        let mut area = 0.0;
        // Corners per vertex of faces with three distinct indices (for the counting sort).
        let mut offsets = vec![0usize; n + 1];
        let scale = self.bbox_diagonal();
        for f in &self.faces {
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
            for &v in f {
                offsets[v as usize + 1] += 1;
            }
        }
        // Vertex → incident proper faces (counting sort, O(F)): everything about edges and
        // fans is then read off each vertex's own small ring, never from a global sort.
        for v in 0..n {
            offsets[v + 1] += offsets[v];
        }
        let mut incident = vec![0u32; offsets[n]];
        let mut fill = offsets.clone();
        for (fi, f) in self.faces.iter().enumerate() {
            if f[0] != f[1] && f[1] != f[2] && f[2] != f[0] {
                for &v in f {
                    incident[fill[v as usize]] = fi as u32;
                    fill[v as usize] += 1;
                }
            }
        }
        drop(fill);
        let mut edges = 0;
        let mut boundary_edges = 0;
        let mut nonmanifold_edges = 0;
        let mut nonmanifold_vertices = 0;
        let mut consistently_oriented = true;
        let mut boundary_uf = UnionFind::new(n);
        let mut on_boundary = vec![false; n];
        // (neighbour w, index of the face in the ring, v→w is the face's direction)
        let mut spokes: Vec<(u32, u32, bool)> = Vec::new();
        let mut parent: Vec<usize> = Vec::new();
        fn root(p: &mut [usize], mut x: usize) -> usize {
            while p[x] != x {
                p[x] = p[p[x]];
                x = p[x];
            }
            x
        }
        for v in 0..n {
            let ring = &incident[offsets[v]..offsets[v + 1]];
            if ring.is_empty() {
                continue;
            }
            spokes.clear();
            for (i, &fi) in ring.iter().enumerate() {
                let f = self.faces[fi as usize];
                let k = f.iter().position(|&x| x == v as u32).unwrap();
                spokes.push((f[(k + 1) % 3], i as u32, true));
                spokes.push((f[(k + 2) % 3], i as u32, false));
            }
            spokes.sort_unstable();
            parent.clear();
            parent.extend(0..ring.len());
            let mut groups = ring.len();
            let mut on_nonmanifold_edge = false;
            let mut i = 0;
            while i < spokes.len() {
                let w = spokes[i].0;
                let mut j = i;
                while j < spokes.len() && spokes[j].0 == w {
                    j += 1;
                }
                let faces_on_edge = j - i;
                // Faces sharing the edge (v, w) are one fan around v.
                for k in i + 1..j {
                    let (ra, rb) = (
                        root(&mut parent, spokes[k - 1].1 as usize),
                        root(&mut parent, spokes[k].1 as usize),
                    );
                    if ra != rb {
                        parent[ra] = rb;
                        groups -= 1;
                    }
                }
                if faces_on_edge > 2 {
                    on_nonmanifold_edge = true;
                }
                // Each undirected edge is counted once, at its smaller end.
                if w > v as u32 {
                    edges += 1;
                    match faces_on_edge {
                        1 => {
                            boundary_edges += 1;
                            boundary_uf.union(v as u32, w);
                            on_boundary[v] = true;
                            on_boundary[w as usize] = true;
                        }
                        2 => {
                            if spokes[i].2 == spokes[i + 1].2 {
                                consistently_oriented = false;
                            }
                        }
                        _ => nonmanifold_edges += 1,
                    }
                }
                i = j;
            }
            // Several fans around v (a bow-tie), or v on a non-manifold edge.
            if groups > 1 || on_nonmanifold_edge {
                nonmanifold_vertices += 1;
            }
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
        let largest_components = {
            let mut size: std::collections::HashMap<u32, ComponentSize> =
                std::collections::HashMap::new();
            for f in &self.faces {
                let c = size.entry(vuf.find(f[0])).or_insert(ComponentSize {
                    vertices: 0,
                    faces: 0,
                    area: 0.0,
                });
                c.faces += 1;
                c.area += self.face_area(f);
            }
            for v in (0..n as u32).filter(|&v| referenced[v as usize]) {
                if let Some(c) = size.get_mut(&vuf.find(v)) {
                    c.vertices += 1;
                }
            }
            let mut all: Vec<(u32, ComponentSize)> = size.into_iter().collect();
            all.sort_by(|a, b| b.1.area.total_cmp(&a.1.area).then(a.0.cmp(&b.0)));
            all.into_iter()
                .take(LISTED_COMPONENTS)
                .map(|(_, c)| c)
                .collect()
        };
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
            largest_components,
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
