//! Skeleton geometry: placing its points inside the surface (a fast inside test, chords along
//! inward normals, resampling and smoothing that never leaves the inside — used by
//! [`super::Geometry::Inside`]), and measuring how a skeleton sits in its surface: the share
//! of its points inside (generalised winding number > ½), whether its joint centres are, how
//! smooth and how dense its bones are.

use super::{NodeKind, Skeleton};
use crate::mesh::{TriMesh, cross, dot, norm, sub};
use serde::Serialize;

/// Geometry figures of a skeleton in its mesh.
#[derive(Clone, Debug, Serialize)]
pub struct GeometryReport {
    /// Points of all bone polylines (a bone's end points included).
    pub polyline_points: usize,
    /// Of those, inside the surface (winding number > ½).
    pub polyline_points_inside: usize,
    /// Joint and improvement-joint centres.
    pub joints: usize,
    /// Of those, inside.
    pub joints_inside: usize,
    /// Mean angle between consecutive segments of a polyline, degrees, over every interior
    /// polyline point.
    pub mean_turning_degrees: f64,
    /// The mean length of a polyline segment over the mesh's bounding-box diagonal.
    pub mean_spacing: f64,
    /// The longest polyline segment over the mesh's bounding-box diagonal.
    pub max_spacing: f64,
}

impl GeometryReport {
    /// Share of polyline points inside.
    pub fn inside_fraction(&self) -> f64 {
        if self.polyline_points == 0 {
            1.0
        } else {
            self.polyline_points_inside as f64 / self.polyline_points as f64
        }
    }
}

/// Degrees between `a → b` and `b → c` (0 for a straight line); `None` where a segment has
/// no length.
pub(super) fn turning_degrees(a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> Option<f64> {
    let (u, v) = (sub(b, a), sub(c, b));
    let (lu, lv) = (norm(u), norm(v));
    if lu == 0.0 || lv == 0.0 {
        return None;
    }
    let cos = dot(u, v) / (lu * lv);
    Some(cos.clamp(-1.0, 1.0).acos().to_degrees())
}

/// Measures a skeleton against its (closed, outward-oriented) mesh.
pub fn geometry_report(mesh: &TriMesh, skeleton: &Skeleton) -> GeometryReport {
    let points: Vec<[f64; 3]> = skeleton
        .bones
        .iter()
        .flat_map(|b| b.polyline.iter().copied())
        .collect();
    let joints: Vec<[f64; 3]> = skeleton
        .nodes
        .iter()
        .filter(|n| n.kind != NodeKind::Tip)
        .map(|n| n.position)
        .collect();
    let all: Vec<[f64; 3]> = points.iter().chain(&joints).copied().collect();
    let w = crate::mesh::winding_numbers(mesh, &all);
    let (wp, wj) = w.split_at(points.len());
    let (mut turning, mut turns) = (0.0, 0usize);
    let (mut longest, mut total, mut segments) = (0.0f64, 0.0, 0usize);
    for b in &skeleton.bones {
        for s in b.polyline.windows(2) {
            let l = norm(sub(s[1], s[0]));
            longest = longest.max(l);
            total += l;
            segments += 1;
        }
        for s in b.polyline.windows(3) {
            if let Some(a) = turning_degrees(s[0], s[1], s[2]) {
                turning += a;
                turns += 1;
            }
        }
    }
    let diagonal = mesh.bbox_diagonal().max(f64::MIN_POSITIVE);
    GeometryReport {
        polyline_points: points.len(),
        polyline_points_inside: wp.iter().filter(|&&x| x > 0.5).count(),
        joints: joints.len(),
        joints_inside: wj.iter().filter(|&&x| x > 0.5).count(),
        mean_turning_degrees: if turns == 0 {
            0.0
        } else {
            turning / turns as f64
        },
        mean_spacing: total / segments.max(1) as f64 / diagonal,
        max_spacing: longest / diagonal,
    }
}

/// Fast inside/outside for a closed, outward-oriented surface: the winding number counted
/// along a ray in +z (each crossing above the point adds the sign of the face's z normal),
/// with faces binned by their xy bounding boxes so a query reads only its column's faces.
pub(super) struct InsideTest<'m> {
    mesh: &'m TriMesh,
    lo: [f64; 2],
    cell: f64,
    cells: usize,
    bins: Vec<Vec<u32>>,
    /// A tiny xy offset so a query never falls exactly on an edge shared by two faces.
    nudge: [f64; 2],
}

impl<'m> InsideTest<'m> {
    pub(super) fn new(mesh: &'m TriMesh) -> Self {
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for p in &mesh.positions {
            for d in 0..2 {
                lo[d] = lo[d].min(p[d]);
                hi[d] = hi[d].max(p[d]);
            }
        }
        let extent = (hi[0] - lo[0]).max(hi[1] - lo[1]).max(f64::MIN_POSITIVE);
        let cells = ((mesh.num_faces() as f64).sqrt() as usize).clamp(1, 1024);
        let cell = extent / cells as f64 * (1.0 + 1e-9);
        let mut bins = vec![Vec::new(); cells * cells];
        let index = |x: f64, d: usize| (((x - lo[d]) / cell) as usize).min(cells - 1);
        for (fi, f) in mesh.faces.iter().enumerate() {
            let p = f.map(|v| mesh.positions[v as usize]);
            let (x0, x1) = (
                p[0][0].min(p[1][0]).min(p[2][0]),
                p[0][0].max(p[1][0]).max(p[2][0]),
            );
            let (y0, y1) = (
                p[0][1].min(p[1][1]).min(p[2][1]),
                p[0][1].max(p[1][1]).max(p[2][1]),
            );
            if !(x0.is_finite() && y0.is_finite() && x1.is_finite() && y1.is_finite()) {
                continue;
            }
            for i in index(x0, 0)..=index(x1, 0) {
                for j in index(y0, 1)..=index(y1, 1) {
                    bins[i * cells + j].push(fi as u32);
                }
            }
        }
        InsideTest {
            mesh,
            lo,
            cell,
            cells,
            bins,
            nudge: [extent * 1.234_567e-9, extent * 2.345_678e-9],
        }
    }

    /// The (integer) winding number of the surface at `p`.
    pub(super) fn winding(&self, p: [f64; 3]) -> i32 {
        let (x, y) = (p[0] + self.nudge[0], p[1] + self.nudge[1]);
        let (i, j) = ((x - self.lo[0]) / self.cell, (y - self.lo[1]) / self.cell);
        if !(i >= 0.0 && j >= 0.0 && (i as usize) < self.cells && (j as usize) < self.cells) {
            return 0;
        }
        let mut w = 0;
        for &fi in &self.bins[i as usize * self.cells + j as usize] {
            let f = self.mesh.faces[fi as usize];
            let [a, b, c] = f.map(|v| self.mesh.positions[v as usize]);
            // Signed area of the xy projection, and the point's barycentric coordinates.
            let area = (b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1]);
            if area == 0.0 {
                continue;
            }
            let e =
                |u: [f64; 3], v: [f64; 3]| (v[0] - u[0]) * (y - u[1]) - (v[1] - u[1]) * (x - u[0]);
            let (l0, l1, l2) = (e(b, c) / area, e(c, a) / area, e(a, b) / area);
            if l0 < 0.0 || l1 < 0.0 || l2 < 0.0 {
                continue;
            }
            let z = l0 * a[2] + l1 * b[2] + l2 * c[2];
            if z > p[2] {
                w += if area > 0.0 { 1 } else { -1 };
            }
        }
        w
    }

    pub(super) fn inside(&self, p: [f64; 3]) -> bool {
        self.winding(p) > 0
    }

    /// Inside, and not on the surface: still inside `delta` away along each axis.
    pub(super) fn clearly_inside(&self, p: [f64; 3], delta: f64) -> bool {
        self.inside(p)
            && (0..3).all(|d| {
                [-delta, delta].iter().all(|&s| {
                    let mut q = p;
                    q[d] += s;
                    self.inside(q)
                })
            })
    }
}

/// Distances along the ray `o + t·d` (t > 0) at which it crosses the surface, ascending
/// (Möller–Trumbore over every face).
fn crossings(mesh: &TriMesh, o: [f64; 3], d: [f64; 3]) -> Vec<f64> {
    let mut ts: Vec<f64> = mesh
        .faces
        .iter()
        .filter_map(|f| {
            let [a, b, c] = f.map(|v| mesh.positions[v as usize]);
            let (e1, e2) = (sub(b, a), sub(c, a));
            let h = cross(d, e2);
            let det = dot(e1, h);
            if det.abs() < 1e-300 {
                return None;
            }
            let s = sub(o, a);
            let u = dot(s, h) / det;
            let q = cross(s, e1);
            let v = dot(d, q) / det;
            let t = dot(e2, q) / det;
            (u >= 0.0 && v >= 0.0 && u + v <= 1.0 && t > 0.0).then_some(t)
        })
        .collect();
    ts.sort_by(f64::total_cmp);
    // A ray through an edge or vertex hits every face there at one distance: count it once.
    let scale = 1e-12 * (1.0 + norm(o));
    ts.dedup_by(|b, a| (*b - *a).abs() <= scale);
    ts
}

/// The index of the mesh vertex nearest to `p`.
pub(super) fn nearest_vertex(mesh: &TriMesh, p: [f64; 3]) -> Option<usize> {
    mesh.positions
        .iter()
        .map(|&a| norm(sub(a, p)))
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(i, _)| i)
}

/// How far the ray from a surface point `p` along `d` (pointing into the material) runs
/// inside before it leaves again.
pub(super) fn depth_along(mesh: &TriMesh, p: [f64; 3], d: [f64; 3]) -> Option<f64> {
    let len = norm(d);
    if len == 0.0 || !len.is_finite() {
        return None;
    }
    let d = d.map(|x| x / len);
    // Skip the surface the ray starts on.
    let skip = 1e-9 * (1.0 + norm(p));
    crossings(mesh, p, d).into_iter().find(|&t| t > skip)
}

/// Smooths a polyline (ends fixed) with a few passes of the [1 2 1]/4 filter, keeping every
/// point inside: a move that would leave the surface is not made.
pub(super) fn smooth_inside(points: &mut [[f64; 3]], inside: &InsideTest, passes: usize) {
    let n = points.len();
    if n < 3 {
        return;
    }
    for _ in 0..passes {
        let before = points.to_vec();
        for i in 1..n - 1 {
            let q = [0, 1, 2]
                .map(|d| 0.25 * before[i - 1][d] + 0.5 * before[i][d] + 0.25 * before[i + 1][d]);
            if inside.inside(q) || !inside.inside(before[i]) {
                points[i] = q;
            }
        }
    }
}

/// The polyline resampled at equal steps of arc length, as close to `spacing` as a whole
/// number of steps allows (its two ends kept): dense enough to follow a limb, and no denser,
/// so the level sets' small-scale jitter does not become sharp turns.
pub(super) fn resample(points: &[[f64; 3]], spacing: f64) -> Vec<[f64; 3]> {
    if points.len() < 2 {
        return points.to_vec();
    }
    let lengths: Vec<f64> = points.windows(2).map(|w| norm(sub(w[1], w[0]))).collect();
    let total: f64 = lengths.iter().sum();
    let steps = (total / spacing).round().max(1.0) as usize;
    let step = total / steps as f64;
    let mut out = vec![points[0]];
    let (mut seg, mut walked) = (0usize, 0.0);
    for k in 1..steps {
        let at = k as f64 * step;
        while seg + 1 < lengths.len() && walked + lengths[seg] < at {
            walked += lengths[seg];
            seg += 1;
        }
        let s = if lengths[seg] > 0.0 {
            ((at - walked) / lengths[seg]).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let (a, b) = (points[seg], points[seg + 1]);
        out.push([0, 1, 2].map(|d| a[d] + s * (b[d] - a[d])));
    }
    out.push(points[points.len() - 1]);
    out
}
