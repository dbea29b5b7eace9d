//! The intrinsic Delaunay triangulation of a mesh (Bobenko & Springborn 2007; Sharp, Soliman
//! & Crane 2019): the same vertices and surface, with edges flipped until every interior
//! edge's opposite angles sum to at most π. Only edge lengths change, never the geometry, and
//! its cotangent Laplacian has no negative weights, which the heat method needs on the
//! irregular, sliver-filled triangulations scans and deformations produce.

use crate::error::{Error, Result};
use crate::mesh::{TriMesh, dot, sub};
use std::collections::HashMap;

const NONE: u32 = u32::MAX;

/// An intrinsic triangulation as half-edges: halfedge h runs from `tail[h]` to
/// `tail[next[h]]` along an edge of length `length[h]`, `twin[h]` the opposite halfedge
/// (NONE on the boundary); the three halfedges of a face form a `next` cycle.
pub struct IntrinsicTriangulation {
    vertices: usize,
    next: Vec<u32>,
    twin: Vec<u32>,
    tail: Vec<u32>,
    length: Vec<f64>,
    /// Flips made to reach Delaunay.
    pub flips: usize,
}

/// One face laid out in the plane: its vertices, corner cotangents and area, and the 2-D
/// positions of its corners.
pub struct FlatFace {
    /// Vertices, counter-clockwise.
    pub vertices: [u32; 3],
    /// Positions of the corners in the face's own plane.
    pub corners: [[f64; 2]; 3],
    /// Cotangent of the angle at each corner.
    pub cot: [f64; 3],
    /// Area.
    pub area: f64,
}

/// Edge lengths are mollified so every triangle inequality holds by this much times the mean
/// edge length (Sharp & Crane's intrinsic mollification).
const MOLLIFY: f64 = 1e-5;

impl IntrinsicTriangulation {
    /// The intrinsic Delaunay triangulation of a manifold mesh (boundaries allowed).
    pub fn delaunay(mesh: &TriMesh) -> Result<Self> {
        let mut t = Self::of_mesh(mesh)?;
        t.mollify();
        t.flip_to_delaunay();
        Ok(t)
    }

    fn of_mesh(mesh: &TriMesh) -> Result<Self> {
        let nf = mesh.num_faces();
        let mut next = Vec::with_capacity(3 * nf);
        let mut tail = Vec::with_capacity(3 * nf);
        let mut length = Vec::with_capacity(3 * nf);
        let mut by_ends: HashMap<(u32, u32), u32> = HashMap::with_capacity(3 * nf);
        for (f, face) in mesh.faces.iter().enumerate() {
            for i in 0..3 {
                let h = (3 * f + i) as u32;
                let (a, b) = (face[i], face[(i + 1) % 3]);
                next.push((3 * f + (i + 1) % 3) as u32);
                tail.push(a);
                let e = sub(mesh.positions[a as usize], mesh.positions[b as usize]);
                length.push(dot(e, e).sqrt());
                if by_ends.insert((a, b), h).is_some() {
                    return Err(Error::InvalidMesh {
                        context: mesh.name.clone(),
                        message: format!(
                            "edge {a}–{b} is used twice in the same direction: the mesh is not an oriented manifold (try --repair)"
                        ),
                    });
                }
            }
        }
        let twin = (0..3 * nf)
            .map(|h| {
                let (a, b) = (tail[h], tail[next[h] as usize]);
                by_ends.get(&(b, a)).copied().unwrap_or(NONE)
            })
            .collect();
        Ok(IntrinsicTriangulation {
            vertices: mesh.num_vertices(),
            next,
            twin,
            tail,
            length,
            flips: 0,
        })
    }

    /// Adds δ to every length, the least that makes every triangle inequality hold by ε.
    fn mollify(&mut self) {
        let n = self.length.len();
        if n == 0 {
            return;
        }
        let mean = self.length.iter().sum::<f64>() / n as f64;
        let eps = MOLLIFY * mean;
        let mut delta: f64 = 0.0;
        for f in 0..n / 3 {
            let l = [0, 1, 2].map(|i| self.length[3 * f + i]);
            for i in 0..3 {
                delta = delta.max(eps - (l[(i + 1) % 3] + l[(i + 2) % 3] - l[i]));
            }
        }
        if delta > 0.0 {
            self.length.iter_mut().for_each(|l| *l += delta);
        }
    }

    /// Flips non-Delaunay interior edges until none is left.
    fn flip_to_delaunay(&mut self) {
        let mut queued = vec![true; self.length.len()];
        let mut queue: Vec<u32> = (0..self.length.len() as u32).collect();
        // Each flip removes a non-Delaunay edge; the bound only guards against rounding
        // cycles.
        let limit = 100 * self.length.len() + 1000;
        while let Some(h) = queue.pop() {
            queued[h as usize] = false;
            let t = self.twin[h as usize];
            if t == NONE || self.flips > limit {
                continue;
            }
            if self.opposite_cot_sum(h) >= -1e-12 {
                continue;
            }
            if !self.flip(h) {
                continue;
            }
            // The four outer edges of the quad may have stopped being Delaunay.
            for g in [
                self.next[h as usize],
                self.next[self.next[h as usize] as usize],
                self.next[t as usize],
                self.next[self.next[t as usize] as usize],
            ] {
                for x in [g, self.twin[g as usize]] {
                    if x != NONE && !queued[x as usize] {
                        queued[x as usize] = true;
                        queue.push(x);
                    }
                }
            }
        }
    }

    /// cot of the angle opposite halfedge h in its face.
    fn cot_opposite(&self, h: u32) -> f64 {
        let h1 = self.next[h as usize];
        let h2 = self.next[h1 as usize];
        let (a, b, c) = (
            self.length[h as usize],
            self.length[h1 as usize],
            self.length[h2 as usize],
        );
        (b * b + c * c - a * a) / (4.0 * triangle_area(a, b, c))
    }

    fn opposite_cot_sum(&self, h: u32) -> f64 {
        self.cot_opposite(h) + self.cot_opposite(self.twin[h as usize])
    }

    /// Flips the edge of h (a→b, faces abc and bad) to c–d; false where it would join a
    /// vertex to itself.
    fn flip(&mut self, h: u32) -> bool {
        let t = self.twin[h as usize];
        let (h, t) = (h as usize, t as usize);
        let (h1, t1) = (self.next[h] as usize, self.next[t] as usize);
        let (h2, t2) = (self.next[h1] as usize, self.next[t1] as usize);
        let (c, d) = (self.tail[h2], self.tail[t2]);
        if c == d {
            return false;
        }
        // Lay the quad out: a = (0, 0), b = (l_ab, 0), c above (face abc), d below (bad).
        let l_ab = self.length[h];
        let c2 = apex(l_ab, self.length[h2], self.length[h1]);
        let d2 = apex(l_ab, self.length[t1], self.length[t2]);
        let d2 = [d2[0], -d2[1]];
        let new_length = ((c2[0] - d2[0]).powi(2) + (c2[1] - d2[1]).powi(2)).sqrt();
        if !(new_length > 0.0) {
            return false;
        }
        // New faces: (c, a, d) = h2 → t1 → h, and (d, b, c) = t2 → h1 → t.
        self.next[h2] = t1 as u32;
        self.next[t1] = h as u32;
        self.next[h] = h2 as u32;
        self.tail[h] = d;
        self.next[t2] = h1 as u32;
        self.next[h1] = t as u32;
        self.next[t] = t2 as u32;
        self.tail[t] = c;
        self.length[h] = new_length;
        self.length[t] = new_length;
        self.flips += 1;
        true
    }

    /// Vertices.
    pub fn num_vertices(&self) -> usize {
        self.vertices
    }

    /// Every face laid out in its own plane.
    pub fn flat_faces(&self) -> Vec<FlatFace> {
        let mut seen = vec![false; self.next.len()];
        let mut out = Vec::with_capacity(self.next.len() / 3);
        for h in 0..self.next.len() {
            if seen[h] {
                continue;
            }
            let h1 = self.next[h] as usize;
            let h2 = self.next[h1] as usize;
            seen[h] = true;
            seen[h1] = true;
            seen[h2] = true;
            let vertices = [self.tail[h], self.tail[h1], self.tail[h2]];
            // Corner i sits opposite the edge from corner i+1 to i+2.
            let (l01, l12, l20) = (self.length[h], self.length[h1], self.length[h2]);
            let p2 = apex(l01, l20, l12);
            let corners = [[0.0, 0.0], [l01, 0.0], p2];
            let area = triangle_area(l01, l12, l20);
            let cot = [
                (l01 * l01 + l20 * l20 - l12 * l12) / (4.0 * area),
                (l01 * l01 + l12 * l12 - l20 * l20) / (4.0 * area),
                (l12 * l12 + l20 * l20 - l01 * l01) / (4.0 * area),
            ];
            out.push(FlatFace {
                vertices,
                corners,
                cot,
                area,
            });
        }
        out
    }
}

/// The third corner of a triangle with base (0,0)–(base,0) and sides `from_origin` and
/// `from_end`, above the base.
fn apex(base: f64, from_origin: f64, from_end: f64) -> [f64; 2] {
    let x = (base * base + from_origin * from_origin - from_end * from_end) / (2.0 * base);
    let y = (from_origin * from_origin - x * x).max(0.0).sqrt();
    [x, y]
}

/// Heron's formula in its stable form (sides sorted).
fn triangle_area(a: f64, b: f64, c: f64) -> f64 {
    let mut s = [a, b, c];
    s.sort_by(|x, y| y.total_cmp(x));
    let [a, b, c] = s;
    0.25 * ((a + (b + c)) * (c - (a - b)) * (c + (a - b)) * (a + (b - c)))
        .max(0.0)
        .sqrt()
        .max(f64::MIN_POSITIVE)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Delaunay afterwards (every interior edge's opposite cotangents sum to ≥ 0), the area
    /// unchanged, and a sliver-filled mesh needs flips while a regular one needs none.
    #[test]
    fn flips_reach_delaunay_and_keep_the_area() {
        let sphere = crate::mesh::icosphere(3);
        let t = IntrinsicTriangulation::delaunay(&sphere).unwrap();
        assert_eq!(t.flips, 0, "a regular icosphere is Delaunay already");
        // Squash it into a sliver-filled ellipsoid.
        let mut flat = sphere.clone();
        flat.positions.iter_mut().for_each(|p| p[2] *= 0.05);
        let t = IntrinsicTriangulation::delaunay(&flat).unwrap();
        assert!(t.flips > 0);
        for h in 0..t.next.len() as u32 {
            if t.twin[h as usize] != NONE {
                assert!(t.opposite_cot_sum(h) >= -1e-9, "edge {h} not Delaunay");
            }
        }
        let area: f64 = t.flat_faces().iter().map(|f| f.area).sum();
        assert!(
            (area - flat.area()).abs() < 1e-9 * flat.area(),
            "{area} vs {}",
            flat.area()
        );
    }
}
