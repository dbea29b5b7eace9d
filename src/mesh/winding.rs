//! The generalised winding number (Jacobson et al. 2013): the solid angle a closed surface
//! subtends at a point over 4π — 1 inside, 0 outside, ½ on the surface, and a graceful
//! in-between for imperfect meshes. Used to keep skeletons inside the shape and to measure it.

use super::{TriMesh, cross, dot, norm, sub};

/// Solid angle of triangle (a, b, c) seen from the origin (Van Oosterom & Strackee 1983).
fn solid_angle(a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> f64 {
    let (la, lb, lc) = (norm(a), norm(b), norm(c));
    let numerator = dot(a, cross(b, c));
    let denominator = la * lb * lc + dot(a, b) * lc + dot(b, c) * la + dot(c, a) * lb;
    2.0 * numerator.atan2(denominator)
}

/// The winding number of the surface at each point (faces oriented outwards: positive
/// inside). Points are split over threads; each costs one pass over the faces.
pub fn winding_numbers(mesh: &TriMesh, points: &[[f64; 3]]) -> Vec<f64> {
    let one = |p: &[f64; 3]| {
        let rel = |v: u32| sub(mesh.positions[v as usize], *p);
        mesh.faces
            .iter()
            .map(|f| solid_angle(rel(f[0]), rel(f[1]), rel(f[2])))
            .sum::<f64>()
            / (4.0 * std::f64::consts::PI)
    };
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .min(points.len().div_ceil(16))
        .max(1);
    let chunk = points.len().div_ceil(threads).max(1);
    std::thread::scope(|scope| {
        let handles: Vec<_> = points
            .chunks(chunk)
            .map(|part| scope.spawn(move || part.iter().map(one).collect::<Vec<f64>>()))
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().expect("winding-number thread"))
            .collect()
    })
}

#[cfg(test)]
mod tests {
    #[test]
    fn one_inside_zero_outside_a_sphere() {
        let s = super::super::icosphere(3);
        let w = super::winding_numbers(
            &s,
            &[
                [0.0; 3],
                [0.3, -0.5, 0.2],
                [2.0, 0.0, 0.0],
                [0.0, 0.0, -1.5],
            ],
        );
        assert!(
            (w[0] - 1.0).abs() < 1e-9 && (w[1] - 1.0).abs() < 1e-9,
            "{w:?}"
        );
        assert!(w[2].abs() < 1e-9 && w[3].abs() < 1e-9, "{w:?}");
    }
}
