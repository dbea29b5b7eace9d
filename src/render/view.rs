//! The camera: a direction to look from (fixed angles, or the shape's principal axes) and a
//! frame that fits the mesh's extent seen from there.

use super::View;
use crate::mesh::TriMesh;
use glam::{DMat3, DVec3, Mat4, Vec3};

/// The area-weighted principal axes of a surface, largest extent first, as unit vectors,
/// with their variances; each axis's sign makes the surface's third moment along it
/// positive (the heavier tail on the + side), so the frame turns with the shape. A third
/// moment too small to tell (a symmetric shape, where either sign gives the same picture up
/// to its symmetry) falls back to the file's axes.
pub fn principal_axes(mesh: &TriMesh) -> ([[f64; 3]; 3], [f64; 3]) {
    let p = |v: u32| DVec3::from_array(mesh.positions[v as usize]);
    // Area-weighted centroid and second moment (exact for a uniform density on each face).
    let (mut area, mut first, mut second) = (0.0, DVec3::ZERO, DMat3::ZERO);
    for f in &mesh.faces {
        let [a, b, c] = f.map(p);
        let w = 0.5 * (b - a).cross(c - a).length();
        if !w.is_finite() || w == 0.0 {
            continue;
        }
        let s = a + b + c;
        area += w;
        first += w * s / 3.0;
        let outer = |u: DVec3| DMat3::from_cols(u * u.x, u * u.y, u * u.z);
        second += (outer(a) + outer(b) + outer(c) + outer(s)) * (w / 12.0);
    }
    if area <= 0.0 {
        return (
            [[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
            [0.0; 3],
        );
    }
    let mean = first / area;
    let cov = second * (1.0 / area) - DMat3::from_cols(mean * mean.x, mean * mean.y, mean * mean.z);
    let m = nalgebra::Matrix3::from_fn(|i, j| cov.col(j)[i]);
    let eig = nalgebra::SymmetricEigen::new(m);
    let mut order = [0usize, 1, 2];
    order.sort_by(|&i, &j| eig.eigenvalues[j].total_cmp(&eig.eigenvalues[i]));
    let mut axes = [DVec3::ZERO; 3];
    let mut variances = [0.0; 3];
    for (k, &i) in order.iter().enumerate() {
        let c = eig.eigenvectors.column(i);
        axes[k] = DVec3::new(c[0], c[1], c[2]).normalize();
        variances[k] = eig.eigenvalues[i].max(0.0);
    }
    // Third central moments along the three axes, in one pass over the faces: vertices
    // 3/60, edge midpoints 8/60, centroid 27/60 of each face's area (exact for cubics).
    let mut m3 = [0.0; 3];
    for f in &mesh.faces {
        let [a, b, c] = f.map(p);
        let w = 0.5 * (b - a).cross(c - a).length();
        if !w.is_finite() || w == 0.0 {
            continue;
        }
        let points = [
            (3.0, a),
            (3.0, b),
            (3.0, c),
            (8.0, (a + b) / 2.0),
            (8.0, (b + c) / 2.0),
            (8.0, (c + a) / 2.0),
            (27.0, (a + b + c) / 3.0),
        ];
        for (k, axis) in axes.iter().enumerate() {
            let cubes: f64 = points
                .iter()
                .map(|&(weight, q)| weight * (q - mean).dot(*axis).powi(3))
                .sum();
            m3[k] += w * cubes / 60.0;
        }
    }
    for (k, axis) in axes.iter_mut().enumerate() {
        let sigma = variances[k].sqrt();
        let skew = m3[k] / area / sigma.powi(3).max(f64::MIN_POSITIVE);
        let flip = if skew.abs() > 1e-3 {
            skew < 0.0
        } else {
            // Too symmetric to tell: the file's axis nearest to this one decides.
            let file = [DVec3::Y, DVec3::X, DVec3::Z][k];
            axis.dot(file) < 0.0
        };
        if flip {
            *axis = -*axis;
        }
    }
    (axes.map(|a| a.to_array()), variances)
}

/// The mesh seen from one direction: an orthonormal camera basis and the mesh's bounding
/// box in it (so the framing is as independent of the file's axes as the direction is).
pub(super) struct CameraFrame {
    right: DVec3,
    up: DVec3,
    /// From the mesh towards the eye.
    back: DVec3,
    /// Box centre and half-extents in (right, up, back) coordinates.
    centre: DVec3,
    half: DVec3,
}

pub(super) fn frame(mesh: &TriMesh, view: View, landscape: bool) -> CameraFrame {
    let (back, up) = match view {
        View::Shape => {
            // The camera on the side the least axis's longer tail points to (a face's nose
            // towards the viewer). In a landscape picture the largest extent runs along its
            // width and the second one up (an animal stands on its legs, seen from the
            // side); otherwise the largest extent is up. The up axis's longer tail (legs, a
            // stem) points down.
            let (axes, _) = principal_axes(mesh);
            let up_axis = if landscape { axes[1] } else { axes[0] };
            (DVec3::from_array(axes[2]), -DVec3::from_array(up_axis))
        }
        View::Angles { azimuth, elevation } => {
            let (az, el) = (azimuth.to_radians(), elevation.to_radians());
            let back = DVec3::new(el.cos() * az.sin(), el.sin(), el.cos() * az.cos());
            let up = if el.abs() > 80f64.to_radians() {
                -DVec3::Z
            } else {
                DVec3::Y
            };
            (back, up)
        }
    };
    let right = up.cross(back).normalize();
    let up = back.cross(right).normalize();
    let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
    for q in &mesh.positions {
        let q = DVec3::from_array(*q);
        let c = DVec3::new(q.dot(right), q.dot(up), q.dot(back));
        lo = lo.min(c);
        hi = hi.max(c);
    }
    if !(lo.is_finite() && hi.is_finite()) {
        (lo, hi) = (DVec3::splat(-1.0), DVec3::splat(1.0));
    }
    let size = (hi - lo).max_element();
    let half = ((hi - lo) * 0.5).max(DVec3::splat(if size > 0.0 { size * 1e-3 } else { 1.0 }));
    CameraFrame {
        right,
        up,
        back,
        centre: (lo + hi) * 0.5,
        half,
    }
}

impl CameraFrame {
    /// The view-projection for a `width`×`height` picture whose `right_margin` pixels on the
    /// right are kept free (the legend), and the eye position.
    pub(super) fn camera(&self, width: u32, height: u32, right_margin: u32) -> (Mat4, Vec3) {
        let fov = 30f64.to_radians();
        let tan = (fov * 0.5).tan();
        let used = (width - right_margin.min(width / 2)) as f64;
        let aspect = used / height as f64;
        // Eye distance from the box centre at which the box's front face fits the narrower
        // field of view, with an 8% margin.
        let h = self.half;
        let dist = h.z + (h.y / tan).max(h.x / (tan * aspect)) * 1.08;
        let centre =
            self.right * self.centre.x + self.up * self.centre.y + self.back * self.centre.z;
        let eye = centre + self.back * dist;
        let to_f32 = |v: DVec3| Vec3::new(v.x as f32, v.y as f32, v.z as f32);
        let view = Mat4::look_at_rh(to_f32(eye), to_f32(centre), to_f32(self.up));
        let slack = 0.05 * h.max_element();
        let near = (dist - h.z - slack).max(dist * 1e-3);
        let far = dist + h.z + slack;
        let proj = Mat4::perspective_rh(fov as f32, aspect as f32, near as f32, far as f32);
        // Squeeze clip-space x from [−1, 1] into the left `used / width` of the picture.
        let f = (used / width as f64) as f32;
        let squeeze = Mat4::from_translation(Vec3::new(f - 1.0, 0.0, 0.0))
            * Mat4::from_scale(Vec3::new(f, 1.0, 1.0));
        (squeeze * proj * view, to_f32(eye))
    }
}
