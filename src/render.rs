//! Stage 6 (pictures): headless rendering of a mesh coloured by a field, an eigenvector or a
//! segmentation, with iso-curves, a colour legend and the skeleton drawn through the surface,
//! to PNG — wgpu's render pipeline on any adapter (lavapipe in CI), 4× multisampled.
//!
//! Colours: viridis for the ADF, blue–white–red (symmetric about 0) for eigenvectors, distinct
//! golden-angle hues for segments; bones thick yellow, improvement joints red, joints blue,
//! tips yellow (the paper's colours). The camera frames the bounding box.
//!
//! ```
//! use adf::render::{self, Colouring, RenderOptions};
//! let s = adf::mesh::icosphere(3);
//! let z: Vec<f64> = s.positions.iter().map(|p| p[2]).collect();
//! match render::render(&s, &Colouring::Field(z), None, &RenderOptions::default()) {
//!     Ok(img) => assert_eq!(img.rgba.len(), (4 * img.width * img.height) as usize),
//!     Err(adf::Error::Device(_)) => {} // no GPU adapter on this machine
//!     Err(e) => panic!("{e}"),
//! }
//! ```

use crate::error::{Error, Result};
use crate::mesh::TriMesh;
use crate::skeleton::{NodeKind, Skeleton};
use bytemuck::{Pod, Zeroable};
use glam::{Mat4, Vec3, Vec4};

/// What colours the surface.
#[derive(Clone, Debug)]
pub enum Colouring {
    /// A per-vertex scalar, viridis, legend from min to max.
    Field(Vec<f64>),
    /// A per-vertex signed scalar, blue–white–red symmetric about 0.
    Signed(Vec<f64>),
    /// One label per face, a distinct colour each.
    Segments(Vec<u32>),
    /// Plain grey.
    Plain,
}

/// Camera and picture settings.
#[derive(Clone, Debug)]
pub struct RenderOptions {
    /// Pixels.
    pub width: u32,
    /// Pixels.
    pub height: u32,
    /// Camera azimuth about the vertical (y) axis, degrees (0: looking down −z).
    pub azimuth: f64,
    /// Camera elevation, degrees.
    pub elevation: f64,
    /// Iso-curves of the field (0: none).
    pub isolines: u32,
    /// Lambert/Blinn shading (off: exact colours, for tests).
    pub lighting: bool,
    /// Draw the colour legend (fields only).
    pub legend: bool,
    /// GPU adapter name substring.
    pub adapter: Option<String>,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            width: 800,
            height: 600,
            azimuth: 0.0,
            elevation: 15.0,
            isolines: 10,
            lighting: true,
            legend: true,
            adapter: None,
        }
    }
}

impl RenderOptions {
    /// A named view (`front`, `side`, `top`, `back`) or `AZ,EL` in degrees.
    pub fn set_view(&mut self, view: &str) -> Result<()> {
        let (az, el) = match view {
            "front" => (0.0, 15.0),
            "side" => (90.0, 15.0),
            "back" => (180.0, 15.0),
            "top" => (0.0, 89.0),
            other => {
                let parts: Vec<&str> = other.split(',').collect();
                let parse = |s: &str| s.trim().parse::<f64>().ok().filter(|v| v.is_finite());
                match parts.as_slice() {
                    [a, e] => match (parse(a), parse(e)) {
                        (Some(a), Some(e)) => (a, e.clamp(-89.0, 89.0)),
                        _ => return Err(bad_view(other)),
                    },
                    _ => return Err(bad_view(other)),
                }
            }
        };
        self.azimuth = az;
        self.elevation = el;
        Ok(())
    }
}

fn bad_view(v: &str) -> Error {
    Error::InvalidRequest(format!(
        "--view must be front, side, back, top or AZ,EL in degrees; got {v:?}"
    ))
}

/// An RGBA8 picture.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    /// Pixels.
    pub width: u32,
    /// Pixels.
    pub height: u32,
    /// Row-major RGBA, top row first.
    pub rgba: Vec<u8>,
}

impl Image {
    /// The pixel at (x, y).
    pub fn pixel(&self, x: u32, y: u32) -> [u8; 4] {
        let i = 4 * (y * self.width + x) as usize;
        [
            self.rgba[i],
            self.rgba[i + 1],
            self.rgba[i + 2],
            self.rgba[i + 3],
        ]
    }

    fn put(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as u32) < self.width && (y as u32) < self.height {
            let i = 4 * (y as u32 * self.width + x as u32) as usize;
            self.rgba[i..i + 3].copy_from_slice(&c);
            self.rgba[i + 3] = 255;
        }
    }

    /// Tiles pictures of equal size into a grid, `columns` wide.
    pub fn grid(images: &[Image], columns: usize) -> Image {
        let (w, h) = (images[0].width, images[0].height);
        let cols = columns.clamp(1, images.len()) as u32;
        let rows = (images.len() as u32).div_ceil(cols);
        let mut out = Image {
            width: w * cols,
            height: h * rows,
            rgba: vec![255; (w * cols * h * rows * 4) as usize],
        };
        for (k, img) in images.iter().enumerate() {
            let (ox, oy) = ((k as u32 % cols) * w, (k as u32 / cols) * h);
            for y in 0..h {
                let src = &img.rgba[(4 * y * w) as usize..(4 * (y + 1) * w) as usize];
                let at = (4 * ((oy + y) * out.width + ox)) as usize;
                out.rgba[at..at + src.len()].copy_from_slice(src);
            }
        }
        out
    }
}

/// The background colour.
pub const BACKGROUND: [u8; 3] = [255, 255, 255];
/// Bone colour.
pub const BONE: [u8; 3] = [255, 214, 0];
/// Improvement-joint colour.
pub const IMPROVEMENT: [u8; 3] = [220, 30, 30];
/// Joint colour.
pub const JOINT: [u8; 3] = [30, 80, 230];

/// Every shader of the render pipeline by name, for validation tests.
pub fn shader_sources() -> Vec<(&'static str, &'static str)> {
    vec![
        ("render_mesh", include_str!("../kernels/render_mesh.wgsl")),
        (
            "render_overlay",
            include_str!("../kernels/render_overlay.wgsl"),
        ),
    ]
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct MeshVertex {
    position: [f32; 3],
    normal: [f32; 3],
    value: f32,
    colour: [f32; 4],
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct OverlayVertex {
    clip: [f32; 4],
    colour: [f32; 4],
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct Scene {
    view_proj: [[f32; 4]; 4],
    eye: [f32; 4],
    mode: [f32; 4],
}

fn vertex_normals(mesh: &TriMesh) -> Vec<Vec3> {
    let mut n = vec![Vec3::ZERO; mesh.num_vertices()];
    for f in &mesh.faces {
        let p = f.map(|v| {
            let q = mesh.positions[v as usize];
            Vec3::new(q[0] as f32, q[1] as f32, q[2] as f32)
        });
        let fnrm = (p[1] - p[0]).cross(p[2] - p[0]); // area-weighted
        for &v in f {
            n[v as usize] += fnrm;
        }
    }
    n.into_iter().map(|v| v.normalize_or_zero()).collect()
}

/// Pixels at the right edge a legend takes (bar, labels and margins); the mesh is framed
/// in the rest of the picture.
pub fn legend_width(width: u32, height: u32) -> u32 {
    let scale = (height / 200).max(1);
    (62 * scale + 8).min(width / 3)
}

/// Camera looking at the bounding box from (azimuth, elevation); with `right_margin` pixels
/// kept free on the right (the legend), the mesh is framed in the rest of the picture.
fn camera(mesh: &TriMesh, o: &RenderOptions, right_margin: u32) -> (Mat4, Vec3) {
    let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
    for p in &mesh.positions {
        let q = Vec3::new(p[0] as f32, p[1] as f32, p[2] as f32);
        lo = lo.min(q);
        hi = hi.max(q);
    }
    let centre = (lo + hi) * 0.5;
    let radius = ((hi - lo).length() * 0.5).max(1e-12);
    let (az, el) = (
        o.azimuth.to_radians() as f32,
        o.elevation.to_radians() as f32,
    );
    let dir = Vec3::new(el.cos() * az.sin(), el.sin(), el.cos() * az.cos());
    let fov = 30f32.to_radians();
    let used = (o.width - right_margin.min(o.width / 2)) as f32;
    let aspect = used / o.height as f32;
    // Distance that fits the bounding sphere in the narrower field of view.
    let half = (fov * 0.5).tan().min((fov * 0.5).tan() * aspect);
    let dist = radius / half * 1.08;
    let eye = centre + dir * dist;
    let up = if el.abs() > 80f32.to_radians() {
        Vec3::Z * -1.0
    } else {
        Vec3::Y
    };
    let view = Mat4::look_at_rh(eye, centre, up);
    let proj = Mat4::perspective_rh(
        fov,
        aspect,
        (dist - radius * 1.5).max(dist * 1e-3),
        dist + radius * 1.5,
    );
    // Squeeze clip-space x from [−1, 1] into the left `used / width` of the picture.
    let f = used / o.width as f32;
    let squeeze = Mat4::from_translation(Vec3::new(f - 1.0, 0.0, 0.0))
        * Mat4::from_scale(Vec3::new(f, 1.0, 1.0));
    (squeeze * proj * view, eye)
}

/// Renders a mesh to an image on a device opened for this one picture (`options.adapter`);
/// a [`Renderer`] keeps its device for many.
pub fn render(
    mesh: &TriMesh,
    colouring: &Colouring,
    skeleton: Option<&Skeleton>,
    options: &RenderOptions,
) -> Result<Image> {
    Renderer::new(options.adapter.clone())?.render(mesh, colouring, skeleton, options)
}

/// A GPU device with the two render pipelines, for drawing many pictures (opening a device
/// costs more than drawing a mesh of ordinary size).
pub struct Renderer {
    device: wgpu::Device,
    queue: wgpu::Queue,
    adapter: String,
    error: std::sync::Arc<std::sync::Mutex<Option<String>>>,
    layout: wgpu::BindGroupLayout,
    mesh_pipeline: wgpu::RenderPipeline,
    overlay_pipeline: wgpu::RenderPipeline,
}

const FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;

impl Renderer {
    /// Opens an adapter (the first whose name contains `adapter`, else `ADF_ADAPTER`, else
    /// the default) and builds the pipelines.
    pub fn new(adapter: Option<String>) -> Result<Renderer> {
        let (device, queue, info, _) = crate::eigen::block::gpu::open_device(adapter)?;
        let error = std::sync::Arc::new(std::sync::Mutex::new(None::<String>));
        {
            let error = error.clone();
            device.on_uncaptured_error(std::sync::Arc::new(move |e: wgpu::Error| {
                error
                    .lock()
                    .unwrap_or_else(|p| p.into_inner())
                    .get_or_insert(e.to_string());
            }));
        }
        let (layout, mesh_pipeline, overlay_pipeline) = pipelines(&device);
        Ok(Renderer {
            device,
            queue,
            adapter: info.name,
            error,
            layout,
            mesh_pipeline,
            overlay_pipeline,
        })
    }

    /// Renders a mesh to an image (`options.adapter` is not used: the device is open).
    pub fn render(
        &self,
        mesh: &TriMesh,
        colouring: &Colouring,
        skeleton: Option<&Skeleton>,
        options: &RenderOptions,
    ) -> Result<Image> {
        if options.width < 16
            || options.height < 16
            || options.width > 8192
            || options.height > 8192
        {
            return Err(Error::InvalidRequest(format!(
                "picture size {}x{} out of range (16..=8192 per side)",
                options.width, options.height
            )));
        }
        let n = mesh.num_vertices();
        let (mode, range, values): (f32, (f64, f64), Option<&Vec<f64>>) = match colouring {
            Colouring::Field(v) | Colouring::Signed(v) => {
                if v.len() != n {
                    return Err(Error::InvalidRequest(format!(
                        "{} values for {n} vertices",
                        v.len()
                    )));
                }
                let (lo, hi) = v
                    .iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
                        (a.min(x), b.max(x))
                    });
                if matches!(colouring, Colouring::Signed(_)) {
                    let m = lo.abs().max(hi.abs()).max(f64::MIN_POSITIVE);
                    (1.0, (-m, m), Some(v))
                } else {
                    (0.0, (lo, if hi > lo { hi } else { lo + 1.0 }), Some(v))
                }
            }
            Colouring::Segments(l) => {
                if l.len() != mesh.num_faces() {
                    return Err(Error::InvalidRequest(format!(
                        "{} segment labels for {} faces",
                        l.len(),
                        mesh.num_faces()
                    )));
                }
                (2.0, (0.0, 1.0), None)
            }
            Colouring::Plain => (2.0, (0.0, 1.0), None),
        };
        let normals = vertex_normals(mesh);
        let mut vertices = Vec::with_capacity(3 * mesh.num_faces());
        for (fi, f) in mesh.faces.iter().enumerate() {
            let colour = match colouring {
                Colouring::Segments(l) => {
                    let c = crate::output::segment_colour(l[fi]);
                    [
                        c[0] as f32 / 255.0,
                        c[1] as f32 / 255.0,
                        c[2] as f32 / 255.0,
                        1.0,
                    ]
                }
                // Alpha 0: a face with a NaN value (a component left out) is drawn flat grey.
                _ if values.is_some_and(|vals| f.iter().any(|&v| vals[v as usize].is_nan())) => {
                    [0.6, 0.6, 0.6, 0.0]
                }
                _ => [0.75, 0.75, 0.75, 1.0],
            };
            for &v in f {
                let p = mesh.positions[v as usize];
                let value = values
                    .map(|vals| ((vals[v as usize] - range.0) / (range.1 - range.0)) as f32)
                    .filter(|x| !x.is_nan())
                    .unwrap_or(0.0);
                vertices.push(MeshVertex {
                    position: [p[0] as f32, p[1] as f32, p[2] as f32],
                    normal: normals[v as usize].to_array(),
                    value,
                    colour,
                });
            }
        }
        let with_legend = options.legend && values.is_some();
        let margin = if with_legend {
            legend_width(options.width, options.height)
        } else {
            0
        };
        let (view_proj, eye) = camera(mesh, options, margin);
        let overlay = skeleton
            .map(|s| overlay_triangles(s, view_proj, options))
            .unwrap_or_default();
        let scene = Scene {
            view_proj: view_proj.to_cols_array_2d(),
            eye: [eye.x, eye.y, eye.z, 1.0],
            mode: [
                mode,
                if values.is_some() {
                    options.isolines as f32
                } else {
                    0.0
                },
                options.lighting as u32 as f32,
                0.0,
            ],
        };
        let mut image = self.draw(&vertices, &overlay, &scene, options)?;
        if with_legend {
            legend(&mut image, mode, range);
        }
        Ok(image)
    }
}

/// Screen-space quads for bones (thick polylines) and discs for nodes, in clip space.
fn overlay_triangles(s: &Skeleton, view_proj: Mat4, o: &RenderOptions) -> Vec<OverlayVertex> {
    let (w, h) = (o.width as f32, o.height as f32);
    let px = |p: [f64; 3]| {
        let c = view_proj * Vec4::new(p[0] as f32, p[1] as f32, p[2] as f32, 1.0);
        let c = c / c.w;
        glam::Vec2::new(c.x, c.y)
    };
    let to_ndc = |v: glam::Vec2| [v.x, v.y, 0.0, 1.0];
    let col = |c: [u8; 3]| {
        [
            c[0] as f32 / 255.0,
            c[1] as f32 / 255.0,
            c[2] as f32 / 255.0,
            1.0,
        ]
    };
    let thickness = (w.min(h) / 150.0).max(3.0);
    let mut tris = Vec::new();
    let mut quad = |a: glam::Vec2, b: glam::Vec2, half_px: f32, c: [f32; 4]| {
        let d = b - a;
        let dpx = glam::Vec2::new(d.x * w, d.y * h);
        if dpx.length() < 1e-6 {
            return;
        }
        let nrm = glam::Vec2::new(-dpx.y, dpx.x).normalize() * half_px;
        let off = glam::Vec2::new(nrm.x / w * 2.0, nrm.y / h * 2.0);
        for p in [a + off, a - off, b + off, b - off, b + off, a - off] {
            tris.push(OverlayVertex {
                clip: to_ndc(p),
                colour: c,
            });
        }
    };
    for b in &s.bones {
        for seg in b.polyline.windows(2) {
            quad(px(seg[0]), px(seg[1]), thickness * 0.5, col(BONE));
        }
    }
    for n in &s.nodes {
        let c = match n.kind {
            NodeKind::Improvement => IMPROVEMENT,
            NodeKind::Joint => JOINT,
            NodeKind::Tip => BONE,
        };
        let centre = px(n.position);
        let r = thickness * if n.kind == NodeKind::Tip { 1.2 } else { 2.2 };
        let seg = 16;
        for k in 0..seg {
            let (a0, a1) = (
                k as f32 / seg as f32 * std::f32::consts::TAU,
                (k + 1) as f32 / seg as f32 * std::f32::consts::TAU,
            );
            let p = |a: f32| centre + glam::Vec2::new(a.cos() * r / w * 2.0, a.sin() * r / h * 2.0);
            for q in [centre, p(a0), p(a1)] {
                tris.push(OverlayVertex {
                    clip: to_ndc(q),
                    colour: col(c),
                });
            }
        }
    }
    tris
}

/// The bind group layout (the scene uniform) and the mesh and overlay pipelines.
fn pipelines(
    device: &wgpu::Device,
) -> (
    wgpu::BindGroupLayout,
    wgpu::RenderPipeline,
    wgpu::RenderPipeline,
) {
    let format = FORMAT;
    let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: None,
        entries: &[wgpu::BindGroupLayoutEntry {
            binding: 0,
            visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        }],
    });
    let shaders = shader_sources();
    let module = |i: usize| {
        device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some(shaders[i].0),
            source: wgpu::ShaderSource::Wgsl(shaders[i].1.into()),
        })
    };
    let (mesh_module, overlay_module) = (module(0), module(1));
    let mesh_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: None,
        bind_group_layouts: &[Some(&layout)],
        immediate_size: 0,
    });
    let overlay_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: None,
        bind_group_layouts: &[],
        immediate_size: 0,
    });
    let mesh_attrs =
        wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Float32, 3 => Float32x4];
    let overlay_attrs = wgpu::vertex_attr_array![0 => Float32x4, 1 => Float32x4];
    let pipeline = |layout: &wgpu::PipelineLayout,
                    module: &wgpu::ShaderModule,
                    stride: usize,
                    attrs: &[wgpu::VertexAttribute],
                    depth_test: bool| {
        device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: None,
            layout: Some(layout),
            vertex: wgpu::VertexState {
                module,
                entry_point: Some("vs_main"),
                compilation_options: Default::default(),
                buffers: &[Some(wgpu::VertexBufferLayout {
                    array_stride: stride as u64,
                    step_mode: wgpu::VertexStepMode::Vertex,
                    attributes: attrs,
                })],
            },
            primitive: wgpu::PrimitiveState::default(),
            depth_stencil: Some(wgpu::DepthStencilState {
                format: wgpu::TextureFormat::Depth32Float,
                depth_write_enabled: Some(depth_test),
                depth_compare: Some(if depth_test {
                    wgpu::CompareFunction::Less
                } else {
                    wgpu::CompareFunction::Always
                }),
                stencil: Default::default(),
                bias: Default::default(),
            }),
            multisample: wgpu::MultisampleState {
                count: 4,
                ..Default::default()
            },
            fragment: Some(wgpu::FragmentState {
                module,
                entry_point: Some("fs_main"),
                compilation_options: Default::default(),
                targets: &[Some(wgpu::ColorTargetState {
                    format,
                    blend: None,
                    write_mask: wgpu::ColorWrites::ALL,
                })],
            }),
            multiview_mask: None,
            cache: None,
        })
    };
    let mesh_pipeline = pipeline(
        &mesh_layout,
        &mesh_module,
        std::mem::size_of::<MeshVertex>(),
        &mesh_attrs,
        true,
    );
    let overlay_pipeline = pipeline(
        &overlay_layout,
        &overlay_module,
        std::mem::size_of::<OverlayVertex>(),
        &overlay_attrs,
        false,
    );
    (layout, mesh_pipeline, overlay_pipeline)
}

impl Renderer {
    fn draw(
        &self,
        vertices: &[MeshVertex],
        overlay: &[OverlayVertex],
        scene: &Scene,
        o: &RenderOptions,
    ) -> Result<Image> {
        let (device, queue) = (&self.device, &self.queue);
        let (layout, mesh_pipeline, overlay_pipeline) =
            (&self.layout, &self.mesh_pipeline, &self.overlay_pipeline);
        let format = FORMAT;
        let size = wgpu::Extent3d {
            width: o.width,
            height: o.height,
            depth_or_array_layers: 1,
        };
        let texture = |label, samples, format, usage| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size,
                mip_level_count: 1,
                sample_count: samples,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        use wgpu::TextureUsages as T;
        let msaa = texture("msaa", 4, format, T::RENDER_ATTACHMENT);
        let resolve = texture("resolve", 1, format, T::RENDER_ATTACHMENT | T::COPY_SRC);
        let depth = texture(
            "depth",
            4,
            wgpu::TextureFormat::Depth32Float,
            T::RENDER_ATTACHMENT,
        );
        let (msaa_view, resolve_view, depth_view) = (
            msaa.create_view(&Default::default()),
            resolve.create_view(&Default::default()),
            depth.create_view(&Default::default()),
        );
        let buffer = |label, bytes: &[u8], usage| {
            let b = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: (bytes.len() as u64).max(16).next_multiple_of(4),
                usage: usage | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            queue.write_buffer(&b, 0, bytes);
            b
        };
        let vbuf = buffer(
            "mesh",
            bytemuck::cast_slice(vertices),
            wgpu::BufferUsages::VERTEX,
        );
        let obuf = buffer(
            "overlay",
            bytemuck::cast_slice(overlay),
            wgpu::BufferUsages::VERTEX,
        );
        let ubuf = buffer(
            "scene",
            bytemuck::bytes_of(scene),
            wgpu::BufferUsages::UNIFORM,
        );
        let bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: None,
            layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: ubuf.as_entire_binding(),
            }],
        });
        let bytes_per_row = (4 * o.width).next_multiple_of(256);
        let readback = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("picture"),
            size: (bytes_per_row * o.height) as u64,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut encoder = device.create_command_encoder(&Default::default());
        {
            let bg = BACKGROUND.map(|c| c as f64 / 255.0);
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: None,
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &msaa_view,
                    depth_slice: None,
                    resolve_target: Some(&resolve_view),
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color {
                            r: bg[0],
                            g: bg[1],
                            b: bg[2],
                            a: 1.0,
                        }),
                        store: wgpu::StoreOp::Store,
                    },
                })],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &depth_view,
                    depth_ops: Some(wgpu::Operations {
                        load: wgpu::LoadOp::Clear(1.0),
                        store: wgpu::StoreOp::Store,
                    }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_pipeline(mesh_pipeline);
            pass.set_bind_group(0, &bind, &[]);
            pass.set_vertex_buffer(0, vbuf.slice(..));
            pass.draw(0..vertices.len() as u32, 0..1);
            if !overlay.is_empty() {
                pass.set_pipeline(overlay_pipeline);
                pass.set_vertex_buffer(0, obuf.slice(..));
                pass.draw(0..overlay.len() as u32, 0..1);
            }
        }
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &resolve,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &readback,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(bytes_per_row),
                    rows_per_image: Some(o.height),
                },
            },
            size,
        );
        queue.submit([encoder.finish()]);
        let (tx, rx) = std::sync::mpsc::channel();
        readback.slice(..).map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        device
            .poll(wgpu::PollType::Wait {
                submission_index: None,
                timeout: None,
            })
            .map_err(|e| Error::Device(format!("{}: {e}", self.adapter)))?;
        if let Some(e) = self.error.lock().unwrap_or_else(|p| p.into_inner()).take() {
            return Err(Error::Device(format!("{}: {e}", self.adapter)));
        }
        if !matches!(rx.recv(), Ok(Ok(()))) {
            return Err(Error::Device(format!(
                "{}: reading the picture back failed",
                self.adapter
            )));
        }
        let view = readback
            .slice(..)
            .get_mapped_range()
            .map_err(|e| Error::Device(e.to_string()))?;
        let mut rgba = Vec::with_capacity((4 * o.width * o.height) as usize);
        for y in 0..o.height {
            let row =
                &view[(y * bytes_per_row) as usize..(y * bytes_per_row + 4 * o.width) as usize];
            rgba.extend_from_slice(row);
        }
        Ok(Image {
            width: o.width,
            height: o.height,
            rgba,
        })
    }
}

/// 3×5 bitmap glyphs for numbers.
fn glyph(c: char) -> [u8; 5] {
    match c {
        '0' => [7, 5, 5, 5, 7],
        '1' => [2, 6, 2, 2, 7],
        '2' => [7, 1, 7, 4, 7],
        '3' => [7, 1, 7, 1, 7],
        '4' => [5, 5, 7, 1, 1],
        '5' => [7, 4, 7, 1, 7],
        '6' => [7, 4, 7, 5, 7],
        '7' => [7, 1, 1, 1, 1],
        '8' => [7, 5, 7, 5, 7],
        '9' => [7, 5, 7, 1, 7],
        '.' => [0, 0, 0, 0, 2],
        '-' => [0, 0, 7, 0, 0],
        '+' => [0, 2, 7, 2, 0],
        'e' => [0, 7, 7, 4, 7],
        _ => [0; 5],
    }
}

fn text(img: &mut Image, x: i64, y: i64, s: &str, scale: i64) {
    for (k, c) in s.chars().enumerate() {
        let g = glyph(c);
        for (row, bits) in g.iter().enumerate() {
            for col in 0..3 {
                if bits & (4 >> col) != 0 {
                    for dy in 0..scale {
                        for dx in 0..scale {
                            img.put(
                                x + (k as i64 * 4 + col) * scale + dx,
                                y + row as i64 * scale + dy,
                                [20, 20, 20],
                            );
                        }
                    }
                }
            }
        }
    }
}

/// A vertical colour bar at the right with the min and max values.
fn legend(img: &mut Image, mode: f32, range: (f64, f64)) {
    let (w, h) = (img.width as i64, img.height as i64);
    let scale = (h / 200).max(1);
    let (bw, bh) = (12 * scale, h / 2);
    let (x0, y0) = (w - bw - 40 * scale, h / 4);
    for y in 0..bh {
        let t = 1.0 - y as f64 / (bh - 1).max(1) as f64;
        let c = if mode < 0.5 { viridis(t) } else { diverging(t) };
        for x in 0..bw {
            img.put(x0 + x, y0 + y, c);
        }
    }
    for y in -1..=bh {
        img.put(x0 - 1, y0 + y, [20, 20, 20]);
        img.put(x0 + bw, y0 + y, [20, 20, 20]);
    }
    for x in -1..=bw {
        img.put(x0 + x, y0 - 1, [20, 20, 20]);
        img.put(x0 + x, y0 + bh, [20, 20, 20]);
    }
    let fmt = |v: f64| format!("{v:.2e}");
    text(img, x0 - 10 * scale, y0 - 8 * scale, &fmt(range.1), scale);
    text(
        img,
        x0 - 10 * scale,
        y0 + bh + 3 * scale,
        &fmt(range.0),
        scale,
    );
}

/// The viridis fit of the shader, on the CPU (for the legend).
fn viridis(t: f64) -> [u8; 3] {
    let c: [[f64; 3]; 7] = [
        [0.2777273272, 0.0054073445, 0.3340998053],
        [0.1050930431, 1.4046134858, 1.3845901617],
        [-0.3308618287, 0.2148475595, 0.0950952419],
        [-4.6342304986, -5.7991007000, -19.3324409563],
        [6.2282699364, 14.1799333668, 56.6905526007],
        [4.7763848075, -13.7451453767, -65.3530326334],
        [-5.4354558568, 4.6458521283, 26.3124352495],
    ];
    [0, 1, 2].map(|d| {
        let v = c.iter().rev().fold(0.0, |acc, k| acc * t + k[d]);
        (v.clamp(0.0, 1.0) * 255.0) as u8
    })
}

fn diverging(t: f64) -> [u8; 3] {
    let (b, w, r) = (
        [0.230, 0.299, 0.754],
        [0.865, 0.865, 0.865],
        [0.706, 0.016, 0.150],
    );
    [0, 1, 2].map(|d| {
        let v = if t < 0.5 {
            b[d] + (w[d] - b[d]) * t * 2.0
        } else {
            w[d] + (r[d] - w[d]) * (t - 0.5) * 2.0
        };
        (v * 255.0) as u8
    })
}

/// Writes an image as PNG (atomically).
pub fn write_png(path: &std::path::Path, img: &Image) -> Result<()> {
    crate::output::write_atomic(path, |w| {
        let mut enc = png::Encoder::new(w, img.width, img.height);
        enc.set_color(png::ColorType::Rgba);
        enc.set_depth(png::BitDepth::Eight);
        let mut writer = enc.write_header().map_err(std::io::Error::other)?;
        writer
            .write_image_data(&img.rgba)
            .map_err(std::io::Error::other)?;
        writer.finish().map_err(std::io::Error::other)
    })
}
