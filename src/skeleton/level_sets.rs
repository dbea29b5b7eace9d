//! Level sets of a per-vertex function inside a region of faces: their length and centroid,
//! shared by the skeleton's polylines and the segmentation's profile cuts.

use crate::mesh::TriMesh;

/// Faces with at least two vertices in a region.
pub(super) fn vertex_faces_of<'m>(
    mesh: &'m TriMesh,
    inside: &std::collections::HashSet<u32>,
) -> Vec<&'m [u32; 3]> {
    mesh.faces
        .iter()
        .filter(|f| f.iter().filter(|v| inside.contains(v)).count() >= 2)
        .collect()
}

/// Length-weighted centroid of the level set `values = y` inside the given faces.
pub(super) fn level_set_centre(
    mesh: &TriMesh,
    values: &[f64],
    faces: &[&[u32; 3]],
    y: f64,
) -> Option<[f64; 3]> {
    level_set(mesh, values, faces, y).1
}

/// The length of the level set `f = y` in `faces` and its length-weighted centroid.
pub(super) fn level_set(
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
