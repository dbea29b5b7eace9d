//! Segments as they are shown: each vertex's segment, faces split along smooth boundary
//! contours between segments, and a stable colour per segment (pictures and PLY files).

use crate::mesh::TriMesh;

/// Segment of each vertex: the label most of its faces carry (ties: the smaller label);
/// `u32::MAX` for a vertex no face uses.
pub fn vertex_labels(mesh: &TriMesh, face_labels: &[u32]) -> Vec<u32> {
    let mut counts: Vec<Vec<(u32, u32)>> = vec![Vec::new(); mesh.num_vertices()];
    for (tri, &label) in mesh.faces.iter().zip(face_labels) {
        for &v in tri {
            let c = &mut counts[v as usize];
            match c.iter_mut().find(|(l, _)| *l == label) {
                Some(e) => e.1 += 1,
                None => c.push((label, 1)),
            }
        }
    }
    counts
        .iter()
        .map(|c| {
            c.iter()
                .max_by(|a, b| a.1.cmp(&b.1).then(b.0.cmp(&a.0)))
                .map_or(u32::MAX, |&(l, _)| l)
        })
        .collect()
}

/// The mesh with every face that segment boundaries cross split along them, and a label per
/// new face, for pictures: one label per face makes a boundary a staircase of whole faces;
/// here it crosses every edge whose ends lie in different segments once (and a face's
/// centroid where three meet) — the contour of the vertices' segments, smoothed along the
/// crossed edges, within half an edge of the level set or crease it came from. Vertices keep
/// their indices, and crossing points are shared by the split faces on both sides. A face none of whose vertices is
/// in its own segment (a segment a face or two wide) is kept whole with its label (beside a
/// split face that leaves a T-junction, harmless in a picture).
pub fn split_at_segment_boundaries(mesh: &TriMesh, face_labels: &[u32]) -> (TriMesh, Vec<u32>) {
    use crate::mesh::{dot, sub};
    use std::collections::HashMap;
    let at = vertex_labels(mesh, face_labels);
    let mut positions = mesh.positions.clone();
    let key = |a: u32, b: u32| (a.min(b), a.max(b));
    let mut midpoint: HashMap<(u32, u32), u32> = HashMap::new();
    let mut mid = |a: u32, b: u32, positions: &mut Vec<[f64; 3]>| -> u32 {
        *midpoint.entry(key(a, b)).or_insert_with(|| {
            let (p, q) = (positions[a as usize], positions[b as usize]);
            positions.push([0, 1, 2].map(|k| 0.5 * (p[k] + q[k])));
            (positions.len() - 1) as u32
        })
    };
    let (mut faces, mut labels) = (Vec::with_capacity(mesh.num_faces()), Vec::new());
    // The boundary's neighbours of each crossing point (edge) in the faces split in two.
    let mut along: HashMap<(u32, u32), Vec<(u32, u32)>> = HashMap::new();
    for (f, &own) in mesh.faces.iter().zip(face_labels) {
        let l = f.map(|v| at[v as usize]);
        if l[0] == l[1] && l[1] == l[2] {
            faces.push(*f);
            labels.push(if l[0] == u32::MAX { own } else { l[0] });
            continue;
        }
        if !l.contains(&own) {
            // None of its corners is in its segment (a segment a face or two wide): kept
            // whole, so no segment vanishes from the picture.
            faces.push(*f);
            labels.push(own);
            continue;
        }
        let m = [
            mid(f[0], f[1], &mut positions),
            mid(f[1], f[2], &mut positions),
            mid(f[2], f[0], &mut positions),
        ];
        if l[0] != l[1] && l[1] != l[2] && l[0] != l[2] {
            // Three segments: each corner's kite (corner, midpoint, centroid, midpoint).
            let c = [0, 1, 2].map(|k| {
                (0..3)
                    .map(|i| mesh.positions[f[i] as usize][k])
                    .sum::<f64>()
                    / 3.0
            });
            positions.push(c);
            let c = (positions.len() - 1) as u32;
            for i in 0..3 {
                let (before, after) = (m[(i + 2) % 3], m[i]);
                faces.push([f[i], after, c]);
                faces.push([f[i], c, before]);
                labels.extend([l[i], l[i]]);
            }
            continue;
        }
        // Two segments: corner k alone, the other two together.
        let k = (0..3)
            .find(|&i| l[i] != l[(i + 1) % 3] && l[i] != l[(i + 2) % 3])
            .unwrap();
        let (i, j) = ((k + 1) % 3, (k + 2) % 3);
        let (e_ki, e_jk) = (key(f[k], f[i]), key(f[j], f[k]));
        along.entry(e_ki).or_default().push(e_jk);
        along.entry(e_jk).or_default().push(e_ki);
        let (m_ki, m_jk) = (m[k], m[j]);
        faces.push([f[k], m_ki, m_jk]);
        labels.push(l[k]);
        faces.push([m_ki, f[i], f[j]]);
        faces.push([m_ki, f[j], m_jk]);
        labels.extend([l[i], l[i]]);
    }
    // Midpoints zigzag about a level set by up to half an edge: slide each crossing point
    // along its edge towards the middle of its two neighbours on the boundary (a few steps
    // of curve smoothing that cannot leave the band of crossed faces, so it straightens
    // the contour without moving the boundary elsewhere). Points where three segments meet
    // stay at their midpoints.
    for _ in 0..BOUNDARY_SMOOTHING_STEPS {
        let moved: Vec<((u32, u32), [f64; 3])> = along
            .iter()
            .filter(|(_, n)| n.len() == 2)
            .map(|(&(a, b), n)| {
                let (p, q) = (positions[a as usize], positions[b as usize]);
                let (u, w) = (
                    positions[midpoint[&n[0]] as usize],
                    positions[midpoint[&n[1]] as usize],
                );
                let target = sub([0, 1, 2].map(|k| 0.5 * (u[k] + w[k])), p);
                let d = sub(q, p);
                let dd = dot(d, d);
                let s = if dd > 0.0 {
                    (dot(target, d) / dd).clamp(0.1, 0.9)
                } else {
                    0.5
                };
                ((a, b), [0, 1, 2].map(|k| p[k] + s * d[k]))
            })
            .collect();
        for (e, x) in moved {
            positions[midpoint[&e] as usize] = x;
        }
    }
    (
        TriMesh {
            positions,
            faces,
            name: mesh.name.clone(),
        },
        labels,
    )
}

/// Smoothing steps of [`split_at_segment_boundaries`]' contour.
const BOUNDARY_SMOOTHING_STEPS: usize = 8;

/// A distinct, stable colour per segment label (golden-angle hues), for viewers.
pub fn segment_colour(label: u32) -> [u8; 3] {
    let h = (label as f64 * 0.618_033_988_75).fract() * 6.0;
    let (s, v) = (0.65, 0.95);
    let (i, f) = (h.floor() as u32, h.fract());
    let (p, q, t) = (v * (1.0 - s), v * (1.0 - s * f), v * (1.0 - s * (1.0 - f)));
    let (r, g, b) = match i % 6 {
        0 => (v, t, p),
        1 => (q, v, p),
        2 => (p, v, t),
        3 => (p, q, v),
        4 => (t, p, v),
        _ => (v, p, q),
    };
    [(r * 255.0) as u8, (g * 255.0) as u8, (b * 255.0) as u8]
}
