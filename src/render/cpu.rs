//! The CPU rasteriser, twin of the GPU path (kernels/render_mesh.wgsl, render_overlay.wgsl):
//! the same clip-space scene, 4 samples per pixel at the standard 4× positions with a depth
//! test per sample, the fragment shader run once per pixel and triangle at the pixel centre
//! (as multisampling does), the overlay drawn over the mesh without depth test, and the
//! samples averaged. Rows are drawn in tiles of 16, in parallel; triangles are binned by tile
//! first so each tile reads only its own.

use super::{BACKGROUND, Frame, Image, MeshVertex};
use glam::{Mat4, Vec3, Vec4};
use std::sync::Mutex;

/// Vulkan/D3D standard sample positions of 4× multisampling, within the pixel.
const SAMPLES: [(f32, f32); 4] = [
    (0.375, 0.125),
    (0.875, 0.375),
    (0.125, 0.625),
    (0.625, 0.875),
];
/// Rows per tile.
const TILE: u32 = 16;
const NO_TRIANGLE: u32 = u32::MAX;

/// Polynomial fit of matplotlib's viridis (t in [0, 1]): the shader's constants digit for
/// digit, evaluated in f32 as the GPU does.
#[allow(clippy::excessive_precision)]
pub(super) fn viridis(t: f32) -> [f32; 3] {
    const C: [[f32; 3]; 7] = [
        [0.2777273272, 0.0054073445, 0.3340998053],
        [0.1050930431, 1.4046134858, 1.3845901617],
        [-0.3308618287, 0.2148475595, 0.0950952419],
        [-4.6342304986, -5.7991007000, -19.3324409563],
        [6.2282699364, 14.1799333668, 56.6905526007],
        [4.7763848075, -13.7451453767, -65.3530326334],
        [-5.4354558568, 4.6458521283, 26.3124352495],
    ];
    [0, 1, 2].map(|d| C.iter().rev().fold(0.0, |acc, k| acc * t + k[d]))
}

/// Blue – white – red, white at 0.5, as in the shader.
pub(super) fn diverging(t: f32) -> [f32; 3] {
    let (b, w, r) = (
        [0.230, 0.299, 0.754],
        [0.865, 0.865, 0.865],
        [0.706, 0.016, 0.150],
    );
    [0, 1, 2].map(|d| {
        if t < 0.5 {
            b[d] + (w[d] - b[d]) * (t * 2.0)
        } else {
            w[d] + (r[d] - w[d]) * ((t - 0.5) * 2.0)
        }
    })
}

/// A triangle in pixel coordinates (y down), with its depth and 1/w per corner.
#[derive(Clone, Copy)]
struct ScreenTriangle {
    x: [f32; 3],
    y: [f32; 3],
    z: [f32; 3],
    inv_w: [f32; 3],
    /// Twice the signed area in pixels (y down).
    area2: f32,
    /// Index of its first corner in the frame's vertex list (or overlay list).
    first: u32,
}

impl ScreenTriangle {
    /// Screen-space barycentric coordinates of (px, py) (outside the triangle: negative).
    #[inline]
    fn barycentric(&self, px: f32, py: f32) -> [f32; 3] {
        let e = |a: usize, b: usize| {
            (self.x[b] - self.x[a]) * (py - self.y[a]) - (self.y[b] - self.y[a]) * (px - self.x[a])
        };
        let inv = 1.0 / self.area2;
        [e(1, 2) * inv, e(2, 0) * inv, e(0, 1) * inv]
    }

    fn rows(&self) -> (f32, f32) {
        (
            self.y[0].min(self.y[1]).min(self.y[2]),
            self.y[0].max(self.y[1]).max(self.y[2]),
        )
    }
}

/// Projects triangles given by their corners' clip coordinates; `None` for those behind the
/// eye or without area.
fn project(clip: [Vec4; 3], first: u32, width: f32, height: f32) -> Option<ScreenTriangle> {
    if clip.iter().any(|c| c.w <= 1e-12 || !c.is_finite()) {
        return None;
    }
    let mut t = ScreenTriangle {
        x: [0.0; 3],
        y: [0.0; 3],
        z: [0.0; 3],
        inv_w: [0.0; 3],
        area2: 0.0,
        first,
    };
    for (i, c) in clip.iter().enumerate() {
        let inv = 1.0 / c.w;
        t.x[i] = (c.x * inv + 1.0) * 0.5 * width;
        t.y[i] = (1.0 - c.y * inv) * 0.5 * height;
        t.z[i] = c.z * inv;
        t.inv_w[i] = inv;
    }
    t.area2 = (t.x[1] - t.x[0]) * (t.y[2] - t.y[0]) - (t.y[1] - t.y[0]) * (t.x[2] - t.x[0]);
    (t.area2.abs() > 1e-12).then_some(t)
}

/// Calls `f(x, y, sample)` for every sample of `t` inside rows [y0, y1) of a `width`-wide
/// picture, with its barycentric coordinates.
#[inline]
fn cover(
    t: &ScreenTriangle,
    width: u32,
    y0: u32,
    y1: u32,
    mut f: impl FnMut(u32, u32, usize, [f32; 3]),
) {
    let (ylo, yhi) = t.rows();
    let xlo = t.x[0].min(t.x[1]).min(t.x[2]);
    let xhi = t.x[0].max(t.x[1]).max(t.x[2]);
    let px0 = (xlo.floor().max(0.0) as u32).min(width);
    let px1 = ((xhi.ceil().max(0.0)) as u32 + 1).min(width);
    let py0 = (ylo.floor().max(0.0) as u32).clamp(y0, y1);
    let py1 = ((yhi.ceil().max(0.0)) as u32 + 1).clamp(y0, y1);
    for py in py0..py1 {
        for px in px0..px1 {
            for (s, &(sx, sy)) in SAMPLES.iter().enumerate() {
                let b = t.barycentric(px as f32 + sx, py as f32 + sy);
                if b[0] >= 0.0 && b[1] >= 0.0 && b[2] >= 0.0 {
                    f(px, py, s, b);
                }
            }
        }
    }
}

/// The mesh shader's fragment stage at pixel centre (cx, cy) of triangle `t`.
fn shade(frame: &Frame, t: &ScreenTriangle, cx: f32, cy: f32) -> [u8; 3] {
    let corners: &[MeshVertex] = &frame.vertices[t.first as usize..t.first as usize + 3];
    // Perspective-correct weights at a point (extrapolated off the triangle, as the GPU does
    // for a pixel centre outside it).
    let weights = |px: f32, py: f32| {
        let b = t.barycentric(px, py);
        let q = [b[0] * t.inv_w[0], b[1] * t.inv_w[1], b[2] * t.inv_w[2]];
        let s = q[0] + q[1] + q[2];
        [q[0] / s, q[1] / s, q[2] / s]
    };
    let value_at = |w: [f32; 3]| (0..3).map(|i| w[i] * corners[i].value).sum::<f32>();
    let w = weights(cx, cy);
    let value = value_at(w);
    let mode = frame.scene.mode;
    let lines = mode[1];
    let d = value * lines;
    // fwidth: the change over one pixel in x plus that in y.
    let dx = value_at(weights(cx + 1.0, cy)) * lines - d;
    let dy = value_at(weights(cx, cy + 1.0)) * lines - d;
    let width = (dx.abs() + dy.abs()).max(1e-6);
    let lerp3 = |f: &dyn Fn(&MeshVertex) -> [f32; 3]| {
        let (a, b, c) = (f(&corners[0]), f(&corners[1]), f(&corners[2]));
        Vec3::new(
            w[0] * a[0] + w[1] * b[0] + w[2] * c[0],
            w[0] * a[1] + w[1] * b[1] + w[2] * c[1],
            w[0] * a[2] + w[1] * b[2] + w[2] * c[2],
        )
    };
    let colour_rgb = lerp3(&|v| [v.colour[0], v.colour[1], v.colour[2]]);
    let alpha: f32 = (0..3).map(|i| w[i] * corners[i].colour[3]).sum();
    let tv = value.clamp(0.0, 1.0);
    let mut base = if mode[0] < 0.5 {
        Vec3::from_array(viridis(tv))
    } else if mode[0] < 1.5 {
        Vec3::from_array(diverging(tv))
    } else {
        colour_rgb
    };
    let no_value = mode[0] < 1.5 && alpha < 0.5;
    if no_value {
        base = colour_rgb;
    }
    // Front-facing: counter-clockwise in clip space (y up), i.e. clockwise with y down.
    let mut n = lerp3(&|v| v.normal).normalize_or_zero();
    if t.area2 > 0.0 {
        n = -n;
    }
    let world = lerp3(&|v| v.position);
    let eye = Vec3::new(frame.scene.eye[0], frame.scene.eye[1], frame.scene.eye[2]);
    let to_eye = (eye - world).normalize_or_zero();
    let mut colour = base;
    if mode[2] > 0.5 {
        let diffuse = n.dot(to_eye).max(0.0);
        let specular = n.dot(to_eye).max(0.0).powf(48.0) * 0.25;
        colour = base * (0.25 + 0.75 * diffuse) + Vec3::splat(specular);
    }
    if lines > 0.5 && mode[0] < 1.5 && !no_value {
        let f = d - d.floor();
        let dist = f.min(1.0 - f) / width;
        let ink = 1.0 - (dist - 0.6).clamp(0.0, 1.0);
        colour = colour.lerp(Vec3::splat(0.08), ink * 0.85);
    }
    colour
        .to_array()
        .map(|c| (c.clamp(0.0, 1.0) * 255.0).round() as u8)
}

/// Draws a frame: the twin of the GPU renderer's `draw`.
pub(super) fn draw(frame: &Frame) -> Image {
    let (width, height) = (frame.width, frame.height);
    let (wf, hf) = (width as f32, height as f32);
    let view_proj = Mat4::from_cols_array_2d(&frame.scene.view_proj);
    let tiles = height.div_ceil(TILE) as usize;
    let clip_of = |p: [f32; 3]| view_proj * Vec4::new(p[0], p[1], p[2], 1.0);
    let mesh: Vec<ScreenTriangle> = frame
        .vertices
        .chunks_exact(3)
        .enumerate()
        .filter_map(|(i, c)| {
            let clip = [
                clip_of(c[0].position),
                clip_of(c[1].position),
                clip_of(c[2].position),
            ];
            project(clip, 3 * i as u32, wf, hf)
        })
        .collect();
    let overlay: Vec<ScreenTriangle> = frame
        .overlay
        .chunks_exact(3)
        .enumerate()
        .filter_map(|(i, c)| {
            let clip = [c[0].clip, c[1].clip, c[2].clip].map(Vec4::from_array);
            project(clip, 3 * i as u32, wf, hf)
        })
        .collect();
    let bin = |tris: &[ScreenTriangle]| {
        let mut bins = vec![Vec::<u32>::new(); tiles];
        for (i, t) in tris.iter().enumerate() {
            let (lo, hi) = t.rows();
            if hi < 0.0 || lo >= hf {
                continue;
            }
            let first = (lo.max(0.0) as u32 / TILE) as usize;
            let last = ((hi.min(hf - 1.0).max(0.0) as u32) / TILE) as usize;
            for b in &mut bins[first..=last.min(tiles - 1)] {
                b.push(i as u32);
            }
        }
        bins
    };
    let (mesh_bins, overlay_bins) = (bin(&mesh), bin(&overlay));
    let mut image = Image::blank(width, height);
    let queue: Mutex<Vec<(usize, &mut [u8])>> = Mutex::new(
        image
            .rgba
            .chunks_mut((4 * width * TILE) as usize)
            .enumerate()
            .rev()
            .collect(),
    );
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .min(tiles);
    std::thread::scope(|scope| {
        for _ in 0..threads {
            scope.spawn(|| {
                let samples = (width * TILE) as usize * 4;
                let mut depth = vec![1.0f32; samples];
                let mut ids = vec![NO_TRIANGLE; samples];
                let mut over = vec![0u32; samples];
                loop {
                    let next = queue.lock().unwrap_or_else(|p| p.into_inner()).pop();
                    let Some((tile, rgba)) = next else { break };
                    let y0 = tile as u32 * TILE;
                    let y1 = (y0 + TILE).min(height);
                    depth.fill(1.0);
                    ids.fill(NO_TRIANGLE);
                    over.fill(0);
                    let at = |x: u32, y: u32, s: usize| (((y - y0) * width + x) * 4) as usize + s;
                    for &i in &mesh_bins[tile] {
                        let t = &mesh[i as usize];
                        cover(t, width, y0, y1, |x, y, s, b| {
                            let z = b[0] * t.z[0] + b[1] * t.z[1] + b[2] * t.z[2];
                            let k = at(x, y, s);
                            if z < depth[k] && z >= 0.0 {
                                depth[k] = z;
                                ids[k] = i;
                            }
                        });
                    }
                    for &i in &overlay_bins[tile] {
                        let t = &overlay[i as usize];
                        let c = frame.overlay[t.first as usize].colour;
                        let packed = u32::from_le_bytes(
                            c.map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8),
                        ) | 0xff00_0000;
                        cover(t, width, y0, y1, |x, y, s, _| over[at(x, y, s)] = packed);
                    }
                    for y in y0..y1 {
                        for x in 0..width {
                            // Shaded once per triangle in the pixel, as multisampling does.
                            let mut shaded: [(u32, [u8; 3]); 4] = [(NO_TRIANGLE, BACKGROUND); 4];
                            let mut n_shaded = 0;
                            let mut sum = [0u32; 3];
                            for s in 0..4 {
                                let k = at(x, y, s);
                                let c = if over[k] != 0 {
                                    let b = over[k].to_le_bytes();
                                    [b[0], b[1], b[2]]
                                } else if ids[k] == NO_TRIANGLE {
                                    BACKGROUND
                                } else if let Some(&(_, c)) =
                                    shaded[..n_shaded].iter().find(|(id, _)| *id == ids[k])
                                {
                                    c
                                } else {
                                    let t = &mesh[ids[k] as usize];
                                    let c = shade(frame, t, x as f32 + 0.5, y as f32 + 0.5);
                                    shaded[n_shaded] = (ids[k], c);
                                    n_shaded += 1;
                                    c
                                };
                                for d in 0..3 {
                                    sum[d] += c[d] as u32;
                                }
                            }
                            let o = (((y - y0) * width + x) * 4) as usize;
                            for d in 0..3 {
                                rgba[o + d] = ((sum[d] + 2) / 4) as u8;
                            }
                            rgba[o + 3] = 255;
                        }
                    }
                }
            });
        }
    });
    image
}
