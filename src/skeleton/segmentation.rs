//! The segmentation (§5.5): segments from the skeleton's joints and bones, cut where the
//! chosen rule says, face labels by vertex majority, and segments across convex boundaries
//! joined.

use super::cuts::profile_cuts;
use super::options::*;
use super::structure::*;
use crate::mesh::TriMesh;

/// Segments (§5.5): a joint with two bones joins them, a joint with one bone joins it, a
/// one-parent-many-children joint joins its parent bone, other joints stay alone. Face
/// label: the majority label of its vertices (the lowest vertex's label on a three-way tie).
pub(super) fn segment(
    mesh: &TriMesh,
    s: &Structure,
    levels: &[Level],
    cuts: Cuts,
    creases: &[(u32, u32)],
) -> Vec<u32> {
    let nj = s.joints.len();
    // Each bone's profile cuts (none for the paper's method): its pieces are items of their own.
    let mut bone_cuts: Vec<Vec<f64>> = vec![Vec::new(); s.bones.len()];
    if matches!(cuts, Cuts::Profile | Cuts::Concave) {
        // Over the bone's own level sets, not a tipped limb end's top.
        let areas = s.bone_areas();
        for (b, bone) in s.bones.iter().enumerate() {
            let values = &levels[bone.level.min(levels.len() - 1)].values;
            bone_cuts[b] = profile_cuts(mesh, values, &areas[b], PROFILE_DEPTH, creases);
        }
    }
    let mut first_item = Vec::with_capacity(s.bones.len());
    let mut items = nj;
    for c in &bone_cuts {
        first_item.push(items);
        items += c.len() + 1;
    }
    let bone_item = |b: usize, v: usize| {
        let values = &levels[s.bones[b].level.min(levels.len() - 1)].values;
        first_item[b] + bone_cuts[b].iter().filter(|&&y| values[v] > y).count()
    };
    let item = |v: usize| match s.owner[v] {
        Owner::Joint(j) => j,
        Owner::Bone(b) => bone_item(b, v),
    };
    // A joint meets a bone's lowest piece where the bone starts, its highest where it ends.
    let low = |b: usize| first_item[b];
    let high = |b: usize| first_item[b] + bone_cuts[b].len();
    let mut uf = UnionFind::new(items);
    for j in 0..nj {
        let parents: Vec<usize> = (0..s.bones.len())
            .filter(|&b| s.bones[b].to == NodeRef::Joint(j))
            .collect();
        let children: Vec<usize> = (0..s.bones.len())
            .filter(|&b| s.bones[b].from == NodeRef::Joint(j))
            .collect();
        let degree = parents.len() + children.len();
        // A valley joint — two bones rising from it: the field's minimum between two parts
        // (the bridge of a glasses frame, a bust's neck between head and shoulders, the neck
        // of a dumbbell; also the waist of an ellipsoid) — stays a segment of its own here,
        // and the minima rule of the concave join decides whether the parts meet there (a
        // neck) or not (a convex waist is joined). Where the field passes through a joint
        // (one bone in, one out), the joint is a piece of one limb, joined as in §5.5.
        if cuts == Cuts::Concave && degree == 2 && children.len() == 2 {
            continue;
        }
        if degree == 2 || degree == 1 {
            for &b in &parents {
                uf.union(j, high(b));
            }
            for &b in &children {
                uf.union(j, low(b));
            }
        } else if parents.len() == 1 && children.len() >= 2 {
            uf.union(j, high(parents[0]));
        }
    }
    let vertex_item: Vec<usize> = (0..s.owner.len()).map(|v| uf.find(item(v))).collect();
    numbered_in_order(mesh.faces.iter().map(|f| {
        let l = f.map(|v| vertex_item[v as usize]);
        if l[0] == l[1] || l[0] == l[2] {
            l[0]
        } else if l[1] == l[2] {
            l[1]
        } else {
            l[(0..3).min_by_key(|&k| f[k]).unwrap()]
        }
    }))
}

/// Labels 0, 1, … in the order their items first appear.
fn numbered_in_order<T: std::hash::Hash + Eq>(items: impl Iterator<Item = T>) -> Vec<u32> {
    let mut number = std::collections::HashMap::new();
    items
        .map(|x| {
            let next = number.len() as u32;
            *number.entry(x).or_insert(next)
        })
        .collect()
}

/// Neighbouring segments whose common boundary is not concave are joined, the least concave
/// pair first, until every boundary left lies at least `salience` of its own radius inside
/// the convex hull of its two segments ([`JOIN_CONCAVITY`]). The hull is its support
/// function in 162 directions (an outer approximation), so two segments' hull is the max of
/// two vectors. A boundary whose vertices lie on concave creases (`on_crease`) for
/// [`CREASE_FRACTION`] of them is never joined: a sharp step is a part boundary however
/// shallow. Labels are renumbered in order of first face.
pub(super) fn join_across_convex_boundaries(
    mesh: &TriMesh,
    labels: &mut [u32],
    salience: f64,
    on_crease: &[bool],
) {
    use crate::mesh::{dot, norm, sub};
    use std::collections::{BTreeMap, BTreeSet};
    let dirs: Vec<[f64; 3]> = crate::mesh::icosphere(2)
        .positions
        .iter()
        .map(|&p| {
            let n = norm(p);
            p.map(|x| x / n)
        })
        .collect();
    let count = labels.iter().map(|&l| l as usize + 1).max().unwrap_or(0);
    let mut support = vec![vec![f64::NEG_INFINITY; dirs.len()]; count];
    // Segments meeting at each vertex.
    let mut at: Vec<BTreeSet<usize>> = vec![BTreeSet::new(); mesh.positions.len()];
    for (i, f) in mesh.faces.iter().enumerate() {
        let l = labels[i] as usize;
        for &v in f {
            at[v as usize].insert(l);
            let x = mesh.positions[v as usize];
            for (k, &d) in dirs.iter().enumerate() {
                support[l][k] = support[l][k].max(dot(d, x));
            }
        }
    }
    // Boundary vertices of each pair of segments.
    let mut boundary: BTreeMap<(usize, usize), Vec<usize>> = BTreeMap::new();
    for (v, ls) in at.iter().enumerate() {
        let ls: Vec<usize> = ls.iter().copied().collect();
        for a in 0..ls.len() {
            for b in a + 1..ls.len() {
                boundary.entry((ls[a], ls[b])).or_default().push(v);
            }
        }
    }
    // Depth of a boundary inside the two segments' hull, in boundary radii.
    let concavity = |a: usize, b: usize, verts: &[usize], support: &[Vec<f64>]| {
        let along = verts.iter().filter(|&&v| on_crease[v]).count();
        if along as f64 >= CREASE_FRACTION * verts.len() as f64 {
            return f64::INFINITY;
        }
        let mut depth: Vec<f64> = verts
            .iter()
            .map(|&v| {
                let x = mesh.positions[v];
                dirs.iter()
                    .enumerate()
                    .map(|(k, &d)| support[a][k].max(support[b][k]) - dot(d, x))
                    .fold(f64::INFINITY, f64::min)
            })
            .collect();
        depth.sort_by(f64::total_cmp);
        let q = depth[(0.9 * (depth.len() - 1) as f64).round() as usize];
        let n = verts.len() as f64;
        let mut c = [0.0; 3];
        for &v in verts {
            for (ci, xi) in c.iter_mut().zip(mesh.positions[v]) {
                *ci += xi / n;
            }
        }
        let radius = (verts
            .iter()
            .map(|&v| {
                let d = sub(mesh.positions[v], c);
                dot(d, d)
            })
            .sum::<f64>()
            / n)
            .sqrt();
        q / radius.max(f64::MIN_POSITIVE)
    };
    // Each pair's boundary vertices and concavity; a join changes only the pairs it touches.
    let mut pairs: BTreeMap<(usize, usize), (Vec<usize>, f64)> = boundary
        .into_iter()
        .map(|((a, b), verts)| {
            let c = concavity(a, b, &verts, &support);
            ((a, b), (verts, c))
        })
        .collect();
    let mut parent: Vec<usize> = (0..count).collect();
    loop {
        let best = pairs
            .iter()
            .map(|(&(a, b), &(_, c))| (c, a, b))
            .min_by(|x, y| x.0.total_cmp(&y.0));
        let Some((c, a, b)) = best else { break };
        if !(c < salience) {
            break;
        }
        // b joins a.
        parent[b] = a;
        let joined = std::mem::take(&mut support[b]);
        for (h, g) in support[a].iter_mut().zip(joined) {
            *h = h.max(g);
        }
        let mut touched: BTreeMap<(usize, usize), Vec<usize>> = BTreeMap::new();
        pairs.retain(|&(x, y), (verts, _)| {
            if x != a && x != b && y != a && y != b {
                return true;
            }
            let (x, y) = (if x == b { a } else { x }, if y == b { a } else { y });
            if x != y {
                touched
                    .entry((x.min(y), x.max(y)))
                    .or_default()
                    .append(verts);
            }
            false
        });
        for ((x, y), mut verts) in touched {
            verts.sort_unstable();
            verts.dedup();
            let c = concavity(x, y, &verts, &support);
            pairs.insert((x, y), (verts, c));
        }
    }
    let root = |mut l: usize| {
        while parent[l] != l {
            l = parent[l];
        }
        l
    };
    let joined = numbered_in_order(labels.iter().map(|&l| root(l as usize)));
    labels.copy_from_slice(&joined);
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Labels of a sphere cut by the plane z = `z0` (and, for `three`, by z = −`z0`).
    fn sphere_halves(mesh: &TriMesh, z0: f64, three: bool) -> Vec<u32> {
        mesh.faces
            .iter()
            .map(|f| {
                let z = f
                    .iter()
                    .map(|&v| mesh.positions[v as usize][2])
                    .sum::<f64>()
                    / 3.0;
                u32::from(z > z0) + u32::from(three && z < -z0) * 2
            })
            .collect()
    }

    #[test]
    fn cuts_across_a_convex_surface_are_joined_and_a_neck_is_kept() {
        // A sphere cut anywhere: every boundary lies on the hull, one segment is left.
        let sphere = crate::mesh::icosphere(4);
        for (z0, three) in [(0.0, false), (0.6, false), (0.3, true)] {
            let mut labels = sphere_halves(&sphere, z0, three);
            join_across_convex_boundaries(
                &sphere,
                &mut labels,
                JOIN_CONCAVITY,
                &vec![false; sphere.positions.len()],
            );
            assert!(labels.iter().all(|&l| l == 0), "z0 = {z0}: {labels:?}");
        }
        // Two spheres joined by a neck a third as wide, cut at the neck: the boundary lies
        // deep inside the hull of the two, so the halves stay apart.
        let mut dumbbell = crate::mesh::icosphere(4);
        for p in &mut dumbbell.positions {
            p[2] *= 2.2;
            let s = 1.0 - (2.0 / 3.0) * (-(p[2] / 0.5).powi(2)).exp();
            p[0] *= s;
            p[1] *= s;
        }
        let mut labels = sphere_halves(&dumbbell, 0.0, false);
        let before = labels.clone();
        join_across_convex_boundaries(
            &dumbbell,
            &mut labels,
            JOIN_CONCAVITY,
            &vec![false; dumbbell.positions.len()],
        );
        // The same two parts (renumbered in order of first face).
        let first = before[0];
        assert!(
            labels
                .iter()
                .zip(&before)
                .all(|(&l, &b)| (l == 0) == (b == first))
        );
        assert!(labels.contains(&1));
    }
}
