//! Synthetic meshes with known spectra and topology, for tests, benchmarks and examples.

use super::TriMesh;
use crate::random::SplitMix64;
use std::collections::HashMap;

/// The unit icosphere: an icosahedron subdivided `level` times (each triangle into four),
/// vertices projected to the unit sphere. `10·4^level + 2` vertices; level 6 ≈ 41k,
/// level 7 ≈ 164k, level 8 ≈ 655k.
pub fn icosphere(level: u32) -> TriMesh {
    let t = (1.0 + 5f64.sqrt()) / 2.0;
    let mut positions: Vec<[f64; 3]> = [
        [-1.0, t, 0.0],
        [1.0, t, 0.0],
        [-1.0, -t, 0.0],
        [1.0, -t, 0.0],
        [0.0, -1.0, t],
        [0.0, 1.0, t],
        [0.0, -1.0, -t],
        [0.0, 1.0, -t],
        [t, 0.0, -1.0],
        [t, 0.0, 1.0],
        [-t, 0.0, -1.0],
        [-t, 0.0, 1.0],
    ]
    .iter()
    .map(|p| normalise(*p))
    .collect();
    let mut faces: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..level {
        faces = split_in_four(&mut positions, &faces, |p, q| {
            normalise([p[0] + q[0], p[1] + q[1], p[2] + q[2]])
        });
    }
    TriMesh {
        positions,
        faces,
        name: format!("icosphere(level {level})"),
    }
}

/// The unit square `[0,1]²` in the plane z = 0, split into `n × n` cells, each cut along the
/// diagonal that alternates like a chessboard so the mesh keeps the square's symmetries.
pub fn grid_square(n: usize) -> TriMesh {
    let id = |i: usize, j: usize| (j * (n + 1) + i) as u32;
    let mut positions = Vec::with_capacity((n + 1) * (n + 1));
    for j in 0..=n {
        for i in 0..=n {
            positions.push([i as f64 / n as f64, j as f64 / n as f64, 0.0]);
        }
    }
    let mut faces = Vec::with_capacity(2 * n * n);
    for j in 0..n {
        for i in 0..n {
            let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
            if (i + j) % 2 == 0 {
                faces.push([a, b, c]);
                faces.push([a, c, d]);
            } else {
                faces.push([a, b, d]);
                faces.push([b, c, d]);
            }
        }
    }
    TriMesh {
        positions,
        faces,
        name: format!("grid_square({n})"),
    }
}

/// A torus of tube radius `r` around a circle of radius `big_r`, `nu × nv` quads split in two.
pub fn torus(big_r: f64, r: f64, nu: usize, nv: usize) -> TriMesh {
    let mut positions = Vec::with_capacity(nu * nv);
    for i in 0..nu {
        let u = std::f64::consts::TAU * i as f64 / nu as f64;
        for j in 0..nv {
            let v = std::f64::consts::TAU * j as f64 / nv as f64;
            let rho = big_r + r * v.cos();
            positions.push([rho * u.cos(), rho * u.sin(), r * v.sin()]);
        }
    }
    let id = |i: usize, j: usize| ((i % nu) * nv + (j % nv)) as u32;
    let mut faces = Vec::with_capacity(2 * nu * nv);
    for i in 0..nu {
        for j in 0..nv {
            let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
            faces.push([a, b, c]);
            faces.push([a, c, d]);
        }
    }
    TriMesh {
        positions,
        faces,
        name: format!("torus({big_r}, {r}, {nu}x{nv})"),
    }
}

fn normalise(p: [f64; 3]) -> [f64; 3] {
    let l = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
    [p[0] / l, p[1] / l, p[2] / l]
}

/// `mesh` with every coordinate moved by a uniform random amount in `[−a/2, a/2)`
/// (`a = amplitude`, in the mesh's units; reproducible for a seed). A sphere jittered by
/// 1e-15 differs from another program's sphere only in the last bits, as independently
/// generated meshes do: symmetric spectra then split by as much, and clusters stop being
/// exactly degenerate.
pub fn jittered(mesh: &TriMesh, amplitude: f64, seed: u64) -> TriMesh {
    let mut rng = SplitMix64(seed);
    let positions = mesh
        .positions
        .iter()
        .map(|p| p.map(|x| x + amplitude * rng.next_f64()))
        .collect();
    TriMesh {
        positions,
        faces: mesh.faces.clone(),
        name: format!("{} jittered by {amplitude:e}", mesh.name),
    }
}

/// `mesh` with its vertices renumbered and its faces reordered at random (reproducible for
/// a seed): the same surface in another file's order.
pub fn shuffled(mesh: &TriMesh, seed: u64) -> TriMesh {
    let mut rng = SplitMix64(seed);
    let n = mesh.num_vertices();
    // Fisher–Yates: new index of old vertex v is order[v].
    let mut order: Vec<u32> = (0..n as u32).collect();
    for i in (1..n).rev() {
        order.swap(i, rng.below(i + 1));
    }
    let mut positions = vec![[0.0; 3]; n];
    for (v, &to) in order.iter().enumerate() {
        positions[to as usize] = mesh.positions[v];
    }
    let mut faces: Vec<[u32; 3]> = mesh
        .faces
        .iter()
        .map(|f| f.map(|v| order[v as usize]))
        .collect();
    for i in (1..faces.len()).rev() {
        faces.swap(i, rng.below(i + 1));
    }
    TriMesh {
        positions,
        faces,
        name: format!("{} shuffled", mesh.name),
    }
}

/// `mesh` with each triangle split into four at its edges' midpoints, `levels` times (the
/// surface unchanged, about 4× the vertices per level): large meshes of real shapes for
/// benchmarks (the 435k dragon once: 1.74M vertices).
pub fn subdivided(mesh: &TriMesh, levels: u32) -> TriMesh {
    let mut positions = mesh.positions.clone();
    let mut faces = mesh.faces.clone();
    for _ in 0..levels {
        faces = split_in_four(&mut positions, &faces, |p, q| {
            [0, 1, 2].map(|i| 0.5 * (p[i] + q[i]))
        });
    }
    TriMesh {
        positions,
        faces,
        name: format!("{} subdivided {levels}×", mesh.name),
    }
}

/// Every triangle split into four at its edges' new points (`point(p, q)` for the edge
/// p–q, made once per edge), in the order icosphere levels have always had.
fn split_in_four(
    positions: &mut Vec<[f64; 3]>,
    faces: &[[u32; 3]],
    point: impl Fn([f64; 3], [f64; 3]) -> [f64; 3],
) -> Vec<[u32; 3]> {
    let mut midpoint: HashMap<(u32, u32), u32> = HashMap::with_capacity(faces.len() * 2);
    let mut mid = |a: u32, b: u32, positions: &mut Vec<[f64; 3]>| -> u32 {
        let key = (a.min(b), a.max(b));
        *midpoint.entry(key).or_insert_with(|| {
            positions.push(point(positions[a as usize], positions[b as usize]));
            (positions.len() - 1) as u32
        })
    };
    let mut next = Vec::with_capacity(faces.len() * 4);
    for &[a, b, c] in faces {
        let ab = mid(a, b, positions);
        let bc = mid(b, c, positions);
        let ca = mid(c, a, positions);
        next.extend_from_slice(&[[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
    }
    next
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shuffling_renumbers_the_same_surface() {
        let m = icosphere(2);
        let s = shuffled(&m, 7);
        assert_eq!(s.num_vertices(), m.num_vertices());
        assert_eq!(s.num_faces(), m.num_faces());
        assert!((s.area() - m.area()).abs() < 1e-12 * m.area());
        assert_ne!(s.positions, m.positions);
        let mut a = m.positions.clone();
        let mut b = s.positions.clone();
        a.sort_by(|x, y| x.partial_cmp(y).unwrap());
        b.sort_by(|x, y| x.partial_cmp(y).unwrap());
        assert_eq!(a, b);
    }

    #[test]
    fn jitter_moves_coordinates_by_at_most_half_its_amplitude() {
        let m = icosphere(2);
        let j = jittered(&m, 1e-6, 3);
        let moved = m
            .positions
            .iter()
            .zip(&j.positions)
            .flat_map(|(p, q)| (0..3).map(move |i| (p[i] - q[i]).abs()))
            .fold(0.0, f64::max);
        assert!(moved > 1e-7 && moved <= 0.5e-6, "{moved:e}");
    }

    #[test]
    fn subdividing_keeps_area_and_euler_characteristic() {
        let m = torus(1.0, 0.4, 12, 8);
        let s = subdivided(&m, 2);
        assert_eq!(s.num_faces(), 16 * m.num_faces());
        // V − E + F with E = 3F/2 on a closed triangle mesh: the torus' 0 stays 0.
        let (v, f) = (s.num_vertices() as i64, s.num_faces() as i64);
        assert_eq!(v - 3 * f / 2 + f, 0);
        assert!((s.area() - m.area()).abs() < 1e-12 * m.area());
    }
}
