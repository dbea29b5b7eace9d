//! Making real-world meshes analysable, with every change stated and every output index
//! traceable to the input (see [`Prepared`]).
//!
//! Policies:
//! - faces that repeat a vertex index are dropped (they have no area);
//! - vertices no face uses are dropped;
//! - several connected components: [`Components::Largest`] keeps the one with the largest
//!   area (default), [`Components::Each`] keeps them all, each to be analysed on its own
//!   (its own spectrum, so its own λ₁ scales its ADF; see [`TriMesh::connected_components`]),
//!   [`Components::Error`] refuses;
//! - non-manifold edges and vertices are an error naming the first offenders, unless
//!   `repair` is set: every vertex is then split into one copy per *fan* of its triangles
//!   (triangles around it connected through edges shared by exactly two triangles), which
//!   makes every edge and vertex manifold (non-manifold edges become boundary edges);
//! - open boundaries are kept: the operator has natural (Neumann) conditions there.

use super::TriMesh;
use crate::error::{Error, Result};
use std::collections::HashMap;

/// What to do with several connected components.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Components {
    /// Keep the component with the largest area (the others are reported).
    #[default]
    Largest,
    /// Keep every component; the spectral stages treat each as a mesh of its own.
    Each,
    /// Refuse meshes with more than one component.
    Error,
}

/// One connected component of a mesh, as a mesh of its own and the way back.
#[derive(Clone, Debug)]
pub struct Component {
    /// The component (vertices and faces in the parent's order).
    pub mesh: TriMesh,
    /// Parent vertex of each vertex of `mesh`.
    pub vertices: Vec<u32>,
    /// Parent face of each face of `mesh`.
    pub faces: Vec<u32>,
}

impl TriMesh {
    /// The connected components (faces sharing vertices), largest area first; vertices no
    /// face uses belong to none. A connected mesh gives one component equal to itself.
    pub fn connected_components(&self) -> Vec<Component> {
        let n = self.num_vertices();
        let mut parent: Vec<u32> = (0..n as u32).collect();
        for f in &self.faces {
            for k in 1..3 {
                let (a, b) = (find_root(&mut parent, f[0]), find_root(&mut parent, f[k]));
                if a != b {
                    parent[a as usize] = b;
                }
            }
        }
        // Components numbered by their first face, so the order is deterministic.
        let mut index_of_root: HashMap<u32, usize> = HashMap::new();
        let mut face_lists: Vec<Vec<u32>> = Vec::new();
        for (fi, f) in self.faces.iter().enumerate() {
            let root = find_root(&mut parent, f[0]);
            let next = face_lists.len();
            let c = *index_of_root.entry(root).or_insert(next);
            if c == face_lists.len() {
                face_lists.push(Vec::new());
            }
            face_lists[c].push(fi as u32);
        }
        let mut local = vec![u32::MAX; n];
        let mut parts: Vec<(f64, Component)> = face_lists
            .into_iter()
            .map(|faces| {
                let mut vertices: Vec<u32> =
                    faces.iter().flat_map(|&f| self.faces[f as usize]).collect();
                vertices.sort_unstable();
                vertices.dedup();
                for (i, &v) in vertices.iter().enumerate() {
                    local[v as usize] = i as u32;
                }
                let mesh = TriMesh {
                    positions: vertices
                        .iter()
                        .map(|&v| self.positions[v as usize])
                        .collect(),
                    faces: faces
                        .iter()
                        .map(|&f| self.faces[f as usize].map(|v| local[v as usize]))
                        .collect(),
                    name: self.name.clone(),
                };
                (
                    mesh.area(),
                    Component {
                        mesh,
                        vertices,
                        faces,
                    },
                )
            })
            .collect();
        // Stable: equal areas keep the order of their first faces.
        parts.sort_by(|a, b| b.0.total_cmp(&a.0));
        parts.into_iter().map(|(_, c)| c).collect()
    }
}

fn find_root(p: &mut [u32], mut x: u32) -> u32 {
    while p[x as usize] != x {
        p[x as usize] = p[p[x as usize] as usize];
        x = p[x as usize];
    }
    x
}

/// A mesh ready for the spectral stages, with the way back to the input.
#[derive(Clone, Debug)]
pub struct Prepared {
    /// The analysable mesh.
    pub mesh: TriMesh,
    /// Input vertex of each vertex of `mesh` (split copies share their input vertex).
    pub vertex_origin: Vec<u32>,
    /// Input face of each face of `mesh`.
    pub face_origin: Vec<u32>,
    /// Vertices of the input.
    pub input_vertices: usize,
    /// Faces of the input.
    pub input_faces: usize,
    /// What was changed, one sentence each.
    pub notes: Vec<String>,
    /// Welded input vertices and the input vertex they were merged into.
    pub welded: Vec<(u32, u32)>,
    /// Connected components of `mesh` (more than one only with [`Components::Each`]).
    pub components: usize,
}

impl Prepared {
    /// Spreads per-vertex values back to the input's vertices (`fill` where a vertex was
    /// dropped; the first copy's value where one was split).
    pub fn vertex_values_to_input(&self, values: &[f64], fill: f64) -> Vec<f64> {
        let mut out = vec![fill; self.input_vertices];
        let mut set = vec![false; self.input_vertices];
        for (v, &o) in self.vertex_origin.iter().enumerate() {
            if !set[o as usize] {
                out[o as usize] = values[v];
                set[o as usize] = true;
            }
        }
        for &(dup, canonical) in &self.welded {
            out[dup as usize] = out[canonical as usize];
        }
        out
    }

    /// Spreads per-face labels back to the input's faces (`fill` where a face was dropped).
    pub fn face_labels_to_input(&self, labels: &[u32], fill: u32) -> Vec<u32> {
        let mut out = vec![fill; self.input_faces];
        for (f, &o) in self.face_origin.iter().enumerate() {
            out[o as usize] = labels[f];
        }
        out
    }
}

/// Positions, the input vertex of each, faces, and the number of extra vertex copies.
type Split = (Vec<[f64; 3]>, Vec<u32>, Vec<[u32; 3]>, usize);

/// Splits every vertex into one copy per fan of its triangles.
fn split_nonmanifold(mesh: &TriMesh, faces: &[[u32; 3]]) -> Split {
    let n = mesh.num_vertices();
    let mut edge_faces: HashMap<(u32, u32), Vec<u32>> = HashMap::new();
    for (fi, f) in faces.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            edge_faces
                .entry((a.min(b), a.max(b)))
                .or_default()
                .push(fi as u32);
        }
    }
    let mut vert_faces: Vec<Vec<u32>> = vec![Vec::new(); n];
    for (fi, f) in faces.iter().enumerate() {
        for &v in f {
            vert_faces[v as usize].push(fi as u32);
        }
    }
    fn find(p: &mut [usize], mut x: usize) -> usize {
        while p[x] != x {
            p[x] = p[p[x]];
            x = p[x];
        }
        x
    }
    // Fan id of every corner (face, k).
    let mut corner_fan = vec![[0u32; 3]; faces.len()];
    let mut splits = 0;
    for v in 0..n as u32 {
        let around = &vert_faces[v as usize];
        if around.is_empty() {
            continue;
        }
        let index: HashMap<u32, usize> = around.iter().enumerate().map(|(i, &f)| (f, i)).collect();
        let mut parent: Vec<usize> = (0..around.len()).collect();
        for &f in around {
            for &w in &faces[f as usize] {
                if w == v {
                    continue;
                }
                let shared = &edge_faces[&(v.min(w), v.max(w))];
                if shared.len() == 2 {
                    let a = find(&mut parent, index[&shared[0]]);
                    let b = find(&mut parent, index[&shared[1]]);
                    parent[a] = b;
                }
            }
        }
        let mut fan_of_root: HashMap<usize, u32> = HashMap::new();
        for (i, &f) in around.iter().enumerate() {
            let root = find(&mut parent, i);
            let next = fan_of_root.len() as u32;
            let fan = *fan_of_root.entry(root).or_insert(next);
            let k = faces[f as usize].iter().position(|&x| x == v).unwrap();
            corner_fan[f as usize][k] = fan;
        }
        splits += fan_of_root.len() - 1;
    }
    let mut fresh: HashMap<(u32, u32), u32> = HashMap::new();
    let (mut positions, mut origin) = (Vec::new(), Vec::new());
    let new_faces = faces
        .iter()
        .zip(&corner_fan)
        .map(|(f, fans)| {
            [0, 1, 2].map(|k| {
                let key = (f[k], fans[k]);
                let next = fresh.len() as u32;
                *fresh.entry(key).or_insert_with(|| {
                    positions.push(mesh.positions[f[k] as usize]);
                    origin.push(f[k]);
                    next
                })
            })
        })
        .collect();
    (positions, origin, new_faces, splits)
}

impl TriMesh {
    /// Applies the policies of this module; errors name the file and the problem.
    pub fn prepare(&self, components: Components, repair: bool) -> Result<Prepared> {
        let fail = |message: String| Error::InvalidMesh {
            context: self.name.clone(),
            message,
        };
        let mut notes = Vec::new();
        // 0. Weld vertices at bitwise-identical positions, where that adds no non-manifold spot.
        let mut canonical: HashMap<[u64; 3], u32> = HashMap::new();
        let mut welded = Vec::new();
        let target: Vec<u32> = self
            .positions
            .iter()
            .enumerate()
            .map(|(v, p)| {
                let key = p.map(f64::to_bits);
                let c = *canonical.entry(key).or_insert(v as u32);
                if c != v as u32 {
                    welded.push((v as u32, c));
                }
                c
            })
            .collect();
        // Only a welded copy of the mesh is made; otherwise the input is read in place.
        let mut source = std::borrow::Cow::Borrowed(self);
        let mut r = self.report();
        if !welded.is_empty() {
            let candidate = TriMesh {
                positions: self.positions.clone(),
                faces: self
                    .faces
                    .iter()
                    .map(|f| f.map(|v| target[v as usize]))
                    .collect(),
                name: self.name.clone(),
            };
            let after = candidate.report();
            if after.nonmanifold_edges + after.nonmanifold_vertices
                <= r.nonmanifold_edges + r.nonmanifold_vertices
            {
                notes.push(format!(
                    "welded {} vertices at identical positions",
                    welded.len()
                ));
                source = std::borrow::Cow::Owned(candidate);
                r = after;
            } else {
                notes.push(format!(
                    "kept {} vertices at identical positions apart (welding would add non-manifold spots)",
                    welded.len()
                ));
                welded.clear();
            }
        }
        // 1. Faces with a repeated index.
        let mut faces: Vec<[u32; 3]> = Vec::with_capacity(source.faces.len());
        let mut face_origin: Vec<u32> = Vec::with_capacity(source.faces.len());
        for (i, f) in source.faces.iter().enumerate() {
            if f[0] != f[1] && f[1] != f[2] && f[0] != f[2] {
                faces.push(*f);
                face_origin.push(i as u32);
            }
        }
        if faces.len() < self.faces.len() {
            notes.push(format!(
                "dropped {} faces that repeat a vertex index",
                self.faces.len() - faces.len()
            ));
        }
        if faces.is_empty() {
            return Err(fail("the mesh has no faces".into()));
        }
        // 2. Non-manifold spots: error, or split into fans.
        let (mut positions, mut origin): (Vec<[f64; 3]>, Vec<u32>);
        if r.nonmanifold_edges > 0 || r.nonmanifold_vertices > 0 {
            if !repair {
                return Err(fail(format!(
                    "not a manifold: {} non-manifold edges and {} non-manifold vertices{}; \
                     --repair splits them",
                    r.nonmanifold_edges,
                    r.nonmanifold_vertices,
                    first_offenders(&source)
                )));
            }
            let (p, o, f, splits) = split_nonmanifold(&source, &faces);
            notes.push(format!(
                "--repair: split non-manifold spots into {splits} extra vertex copies ({} non-manifold edges, {} vertices before)",
                r.nonmanifold_edges, r.nonmanifold_vertices
            ));
            positions = p;
            origin = o;
            faces = f;
        } else {
            positions = source.positions.clone();
            origin = (0..source.num_vertices() as u32).collect();
        }
        // 3. Components (by faces sharing vertices): keep the largest by area, or all.
        let nv = positions.len();
        let mut parent: Vec<u32> = (0..nv as u32).collect();
        for f in &faces {
            for k in 1..3 {
                let (a, b) = (find_root(&mut parent, f[0]), find_root(&mut parent, f[k]));
                if a != b {
                    parent[a as usize] = b;
                }
            }
        }
        let mut comp_area: HashMap<u32, (f64, usize)> = HashMap::new();
        let tmp = TriMesh {
            positions: positions.clone(),
            faces: Vec::new(),
            name: self.name.clone(),
        };
        for f in &faces {
            let root = find_root(&mut parent, f[0]);
            let e = comp_area.entry(root).or_default();
            e.0 += tmp.face_area(f);
            e.1 += 1;
        }
        if comp_area.len() > 1 {
            match components {
                Components::Error => {
                    return Err(fail(format!(
                        "the mesh has {} connected components; the ADF needs one (λ₁ would be 0); \
                         --components largest keeps the largest, --components each analyses each",
                        comp_area.len()
                    )));
                }
                Components::Each => notes.push(format!(
                    "kept all {} connected components; each gets its own spectrum (its own λ₁)",
                    comp_area.len()
                )),
                Components::Largest => {
                    let (&keep, &(area, _)) = comp_area
                        .iter()
                        .max_by(|a, b| a.1.0.total_cmp(&b.1.0).then(b.0.cmp(a.0)))
                        .unwrap();
                    let total: f64 = comp_area.values().map(|c| c.0).sum();
                    let kept: Vec<usize> = (0..faces.len())
                        .filter(|&i| find_root(&mut parent, faces[i][0]) == keep)
                        .collect();
                    notes.push(format!(
                        "kept the largest of {} connected components ({} of {} faces, {:.1}% of the area)",
                        comp_area.len(),
                        kept.len(),
                        faces.len(),
                        100.0 * area / total
                    ));
                    faces = kept.iter().map(|&i| faces[i]).collect();
                    face_origin = kept.iter().map(|&i| face_origin[i]).collect();
                }
            }
        }
        // 4. Unreferenced vertices.
        let mut used = vec![false; positions.len()];
        for f in &faces {
            for &v in f {
                used[v as usize] = true;
            }
        }
        let dropped = used.iter().filter(|u| !**u).count();
        // Welded vertices are unused now; they were reported above.
        let unused = dropped.saturating_sub(welded.len());
        if dropped > 0 {
            let mut remap = vec![u32::MAX; positions.len()];
            let (mut p2, mut o2) = (Vec::new(), Vec::new());
            for (v, &u) in used.iter().enumerate() {
                if u {
                    remap[v] = p2.len() as u32;
                    p2.push(positions[v]);
                    o2.push(origin[v]);
                }
            }
            for f in faces.iter_mut() {
                *f = f.map(|v| remap[v as usize]);
            }
            positions = p2;
            origin = o2;
            if unused > 0 {
                notes.push(format!(
                    "dropped {unused} vertices no face uses (outputs keep the input's numbering)"
                ));
            }
        }
        let mesh = TriMesh {
            positions,
            faces,
            name: self.name.clone(),
        };
        let report = if components == Components::Each && comp_area.len() > 1 {
            // Each component must be analysable on its own.
            for (i, c) in mesh.connected_components().iter().enumerate() {
                c.mesh.check_analysable().map_err(|e| match e {
                    Error::InvalidMesh { context, message } => Error::InvalidMesh {
                        context,
                        message: format!("component {} of {}: {message}", i + 1, comp_area.len()),
                    },
                    other => other,
                })?;
            }
            mesh.report()
        } else {
            mesh.check_analysable()?
        };
        if report.boundary_edges > 0 {
            notes.push(format!(
                "open surface: {} boundary edges in {} loops get natural (Neumann) boundary conditions",
                report.boundary_edges, report.boundary_loops
            ));
        }
        Ok(Prepared {
            mesh,
            vertex_origin: origin,
            face_origin,
            input_vertices: self.num_vertices(),
            input_faces: self.faces.len(),
            notes,
            welded,
            components: if components == Components::Each {
                comp_area.len()
            } else {
                1
            },
        })
    }
}

/// " (first: edge 3–7, vertex 12, …)" for the error message.
fn first_offenders(mesh: &TriMesh) -> String {
    let mut count: HashMap<(u32, u32), usize> = HashMap::new();
    for f in &mesh.faces {
        for k in 0..3 {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            *count.entry((a.min(b), a.max(b))).or_default() += 1;
        }
    }
    let mut edges: Vec<(u32, u32)> = count
        .into_iter()
        .filter(|(_, c)| *c > 2)
        .map(|(e, _)| e)
        .collect();
    edges.sort();
    let listed: Vec<String> = edges
        .iter()
        .take(3)
        .map(|(a, b)| format!("edge {a}–{b}"))
        .collect();
    if listed.is_empty() {
        " (non-manifold vertices: bow-ties where separate fans of triangles meet; `adf info` counts them)".into()
    } else {
        format!(" (first: {})", listed.join(", "))
    }
}
