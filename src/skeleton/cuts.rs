//! Where segments are cut: the mesh's concave creases and the cuts along a bone where its
//! cross-section profile bends inward (the minima rule).

use super::level_sets::{level_set, vertex_faces_of};
use super::options::*;
use crate::mesh::TriMesh;

/// The mesh's concave creases: edges whose two faces meet at a valley (the far vertex of
/// one face lies on the outer side of the other's plane) with normals more than
/// [`CREASE_ANGLE`] apart — a step's inner corner, a groove. Which side is outside comes
/// from the sign of the enclosed volume, so an inside-out mesh gives the same creases.
/// Returned as vertex pairs.
pub(super) fn concave_creases(mesh: &TriMesh) -> Vec<(u32, u32)> {
    use crate::mesh::{cross, dot, norm, sub};
    let p = &mesh.positions;
    let volume: f64 = mesh
        .faces
        .iter()
        .map(|f| dot(p[f[0] as usize], cross(p[f[1] as usize], p[f[2] as usize])))
        .sum();
    let outside = if volume < 0.0 { -1.0 } else { 1.0 };
    let normal = |f: &[u32; 3]| {
        let n = cross(
            sub(p[f[1] as usize], p[f[0] as usize]),
            sub(p[f[2] as usize], p[f[0] as usize]),
        );
        let l = norm(n);
        (l > 0.0).then(|| [n[0] / l, n[1] / l, n[2] / l])
    };
    let cos_limit = CREASE_ANGLE.to_radians().cos();
    // Each undirected edge's first face and that face's third vertex.
    let mut first: std::collections::HashMap<(u32, u32), (usize, u32)> =
        std::collections::HashMap::with_capacity(mesh.faces.len() * 2);
    let mut creases = Vec::new();
    for (fi, f) in mesh.faces.iter().enumerate() {
        for k in 0..3 {
            let (a, b, c) = (f[k], f[(k + 1) % 3], f[(k + 2) % 3]);
            let key = (a.min(b), a.max(b));
            match first.remove(&key) {
                None => {
                    first.insert(key, (fi, c));
                }
                Some((g, d)) => {
                    let (Some(n1), Some(n2)) = (normal(&mesh.faces[g]), normal(f)) else {
                        continue;
                    };
                    // Valley: this face's third vertex above the other face's plane.
                    let valley = outside * dot(n1, sub(p[c as usize], p[a as usize])) > 0.0
                        && outside * dot(n2, sub(p[d as usize], p[a as usize])) > 0.0;
                    if valley && dot(n1, n2) < cos_limit {
                        creases.push(key);
                    }
                }
            }
        }
    }
    creases
}

/// Where a bone's cross-section profile bends inward — a neck, the inner corner of a step:
/// the concave creases at which people divide shapes into parts (Hoffman & Richards' minima
/// rule). The profile is the radius r = perimeter/2π of the level sets (the cross-sections)
/// against arc length s along their centres, at 128 level values over the bone's range. At
/// each s it is compared with the mean of r at h before and after, for windows h of 1, 2, 4
/// and 8 local radii that fit inside the bone (windows that scale with the part, so the
/// rule has no length unit); a cut goes where the largest such excess is a local maximum of
/// at least `depth` times r and no deeper cut is within a radius. Before those, a cut goes
/// along every level set that concave `creases` cover for [`CREASE_FRACTION`] of its
/// length (sharp steps too shallow for the profile: a shaft's shoulders), at the creases'
/// mean value. Returns the cuts' level values, ascending.
pub(super) fn profile_cuts(
    mesh: &TriMesh,
    values: &[f64],
    area: &[u32],
    depth: f64,
    creases: &[(u32, u32)],
) -> Vec<f64> {
    const SAMPLES: usize = 128;
    if area.len() < 16 {
        return Vec::new();
    }
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for &v in area {
        lo = lo.min(values[v as usize]);
        hi = hi.max(values[v as usize]);
    }
    if !(hi > lo) {
        return Vec::new();
    }
    let inside: std::collections::HashSet<u32> = area.iter().copied().collect();
    let faces = vertex_faces_of(mesh, &inside);
    // (level value, arc length, radius) of every non-empty level set.
    let mut profile: Vec<(f64, f64, f64)> = Vec::with_capacity(SAMPLES);
    let mut last: Option<[f64; 3]> = None;
    for k in 0..SAMPLES {
        let y = lo + (hi - lo) * (k as f64 + 0.5) / SAMPLES as f64;
        let (length, centre) = level_set(mesh, values, &faces, y);
        let Some(c) = centre else { continue };
        let s = match (last, profile.last()) {
            (Some(p), Some(&(_, s0, _))) => s0 + crate::mesh::norm(crate::mesh::sub(c, p)),
            _ => 0.0,
        };
        last = Some(c);
        profile.push((y, s, length / (2.0 * std::f64::consts::PI)));
    }
    let n = profile.len();
    if n < 5 {
        return Vec::new();
    }
    // Against mesh-resolution wiggles: [1 2 1]/4 on r.
    let r: Vec<f64> = (0..n)
        .map(|k| {
            let (a, b) = (
                profile[k.saturating_sub(1)].2,
                profile[(k + 1).min(n - 1)].2,
            );
            0.25 * (a + 2.0 * profile[k].2 + b)
        })
        .collect();
    let s: Vec<f64> = profile.iter().map(|p| p.1).collect();
    let radius_at = |x: f64| -> f64 {
        let j = s.partition_point(|&v| v < x).clamp(1, n - 1);
        let (s0, s1) = (s[j - 1], s[j]);
        let w = if s1 > s0 {
            ((x - s0) / (s1 - s0)).clamp(0.0, 1.0)
        } else {
            0.0
        };
        r[j - 1] + w * (r[j] - r[j - 1])
    };
    let end = s[n - 1];
    // Relative excess at the scales of 1, 2, 4 and 8 local radii that fit inside the bone: a
    // sharp step shows at the smallest, a long gradual neck at the larger ones.
    let excess: Vec<f64> = (0..n)
        .map(|k| {
            if !(r[k] > 0.0) {
                return f64::NEG_INFINITY;
            }
            [1.0, 2.0, 4.0, 8.0]
                .iter()
                .map(|m| m * r[k])
                .filter(|&h| s[k] - h >= 0.0 && s[k] + h <= end)
                .map(|h| (0.5 * (radius_at(s[k] - h) + radius_at(s[k] + h)) - r[k]) / r[k])
                .fold(f64::NEG_INFINITY, f64::max)
        })
        .collect();
    // Crease rings: level sets along which concave creases run for much of their length
    // (a step's inner corner, however shallow). Each crease edge counts at its mean value,
    // in bins of the sample spacing; a level set gathers its own bin and the two beside it.
    let bin_width = (hi - lo) / SAMPLES as f64;
    let bin_of = |y: f64| (((y - lo) / bin_width).max(0.0) as usize).min(SAMPLES - 1);
    let (mut crease_length, mut crease_moment) = (vec![0.0; SAMPLES], vec![0.0; SAMPLES]);
    for &(a, b) in creases {
        if !(inside.contains(&a) && inside.contains(&b)) {
            continue;
        }
        let y = 0.5 * (values[a as usize] + values[b as usize]);
        let len = crate::mesh::norm(crate::mesh::sub(
            mesh.positions[a as usize],
            mesh.positions[b as usize],
        ));
        crease_length[bin_of(y)] += len;
        crease_moment[bin_of(y)] += len * y;
    }
    // (fraction of the level set on creases, the creases' mean value) per profile point.
    let along: Vec<(f64, f64)> = (0..n)
        .map(|k| {
            let bin = bin_of(profile[k].0);
            let bins = bin.saturating_sub(1)..(bin + 2).min(SAMPLES);
            let len: f64 = crease_length[bins.clone()].iter().sum();
            let moment: f64 = crease_moment[bins].iter().sum();
            let perimeter = 2.0 * std::f64::consts::PI * r[k];
            if len > 0.0 && perimeter > 0.0 {
                (len / perimeter, moment / len)
            } else {
                (0.0, profile[k].0)
            }
        })
        .collect();
    let mut rings: Vec<usize> = (0..n)
        .filter(|&k| {
            let f = along[k].0;
            f >= CREASE_FRACTION
                && (k == 0 || f >= along[k - 1].0)
                && (k + 1 == n || f > along[k + 1].0)
        })
        .collect();
    rings.sort_by(|&a, &b| along[b].0.total_cmp(&along[a].0));
    let mut profile_bends: Vec<usize> = (1..n - 1)
        .filter(|&k| excess[k] >= depth && excess[k] >= excess[k - 1] && excess[k] > excess[k + 1])
        .collect();
    profile_bends.sort_by(|&a, &b| excess[b].total_cmp(&excess[a]));
    // Creases first (where one is, the boundary is), then the deepest bends; no cut within a
    // radius of another.
    let mut cuts: Vec<usize> = Vec::new();
    let mut out: Vec<f64> = Vec::new();
    let candidates = rings
        .into_iter()
        .map(|k| (k, along[k].1))
        .chain(profile_bends.into_iter().map(|k| (k, profile[k].0)));
    for (k, value) in candidates {
        if cuts.iter().all(|&c| (s[c] - s[k]).abs() > r[c].max(r[k])) {
            cuts.push(k);
            out.push(value);
        }
    }
    out.sort_by(f64::total_cmp);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The icosahedron's edges are convex (normals 41.8° apart): no creases. With one
    /// vertex pushed in through the centre (to −0.2 of its position), its five edges are
    /// valleys sharper than 30° and the only creases — the same with the mesh turned inside
    /// out.
    #[test]
    fn creases_are_the_concave_sharp_edges() {
        let mut m = crate::mesh::icosphere(0);
        assert!(concave_creases(&m).is_empty());
        m.positions[0] = m.positions[0].map(|x| -0.2 * x);
        let spokes = |m: &TriMesh| {
            let mut c = concave_creases(m);
            c.sort_unstable();
            c
        };
        let found = spokes(&m);
        assert_eq!(found.len(), 5, "{found:?}");
        assert!(found.iter().all(|&(a, _)| a == 0), "{found:?}");
        for f in &mut m.faces {
            f.swap(1, 2);
        }
        assert_eq!(spokes(&m), found);
    }
}
