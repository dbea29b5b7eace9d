//! Stage 6 (pictures): a mesh coloured by a field, an eigenvector or a segmentation, with
//! iso-curves, a legend in words and numbers and the skeleton drawn through the surface, to
//! PNG — on a GPU (wgpu's render pipeline, 4× multisampled) or on the CPU (a rasteriser that
//! is the GPU path's twin: the same scene, samples, shading and overlay), whichever exists.
//!
//! Colours: viridis for the ADF, blue–white–red (symmetric about 0) for eigenvectors, distinct
//! golden-angle hues for segments; bones thick yellow, improvement joints red, joints blue,
//! tips yellow (the paper's colours). The default camera looks along the shape's axis of least
//! extent with its largest extent along the picture's longer side ([`View::Shape`]), so the
//! picture does not depend on how the file happens to be oriented.
//!
//! ```
//! use adf::render::{self, Colouring, RenderOptions, RendererKind};
//! let s = adf::mesh::icosphere(3);
//! let z: Vec<f64> = s.positions.iter().map(|p| p[2]).collect();
//! let o = RenderOptions { renderer: RendererKind::Cpu, ..Default::default() };
//! let img = render::render(&s, &Colouring::Field(z), None, &o).unwrap();
//! assert_eq!(img.rgba.len(), (4 * img.width * img.height) as usize);
//! ```

mod cpu;
mod gpu;
mod legend;
mod text;
mod view;

pub use legend::{adf_label, eigenvector_label, format_t, plain_number};
pub use view::principal_axes;

use crate::error::{Error, Result};
use crate::mesh::TriMesh;
use crate::skeleton::{NodeKind, Skeleton};
use bytemuck::{Pod, Zeroable};
use glam::{Mat4, Vec4};

/// What colours the surface.
#[derive(Clone, Debug)]
pub enum Colouring {
    /// A per-vertex scalar, viridis, legend from min to max.
    Field(Vec<f64>),
    /// A per-vertex signed scalar, blue–white–red symmetric about 0.
    Signed(Vec<f64>),
    /// One label per face, a distinct colour each.
    Segments(Vec<u32>),
    /// A colour per vertex (RGB in [0, 1]), interpolated across faces; no legend.
    Rgb(Vec<[f32; 3]>),
    /// Plain grey.
    Plain,
}

/// Where the camera looks from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum View {
    /// Along the surface's axis of least extent, the largest extent along the picture's longer
    /// side: in a landscape picture the largest runs across and the second is up, in a square
    /// or portrait one the largest is up (area-weighted principal axes; signs from the
    /// skewness along each axis: the camera on the side of the longer tail of the least axis,
    /// the longer tail of the up axis down): the same picture however the file is rotated —
    /// an animal on its legs from the side, a flat part face-on.
    Shape,
    /// Fixed in the file's axes: azimuth about y (0: looking down −z) and elevation, degrees.
    Angles {
        /// Degrees about the vertical (y) axis.
        azimuth: f64,
        /// Degrees above the horizontal, within ±89.
        elevation: f64,
    },
}

/// Which rasteriser draws.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum RendererKind {
    /// A hardware GPU when one is found, else the CPU rasteriser (also when the only adapter
    /// is a software one such as lavapipe, which the CPU path outruns). Naming an adapter
    /// (`adapter`, `ADF_ADAPTER`) asks for that GPU.
    #[default]
    Auto,
    /// wgpu on an adapter (lavapipe counts); an error when none opens.
    Gpu,
    /// The CPU rasteriser (no driver needed).
    Cpu,
}

impl RendererKind {
    /// `auto`, `gpu` or `cpu`.
    pub fn parse(s: &str) -> Result<RendererKind> {
        match s {
            "auto" => Ok(RendererKind::Auto),
            "gpu" => Ok(RendererKind::Gpu),
            "cpu" => Ok(RendererKind::Cpu),
            other => Err(Error::InvalidRequest(format!(
                "--renderer must be auto, gpu or cpu; got {other:?}"
            ))),
        }
    }
}

/// Camera and picture settings.
#[derive(Clone, Debug)]
pub struct RenderOptions {
    /// Pixels.
    pub width: u32,
    /// Pixels.
    pub height: u32,
    /// Camera placement.
    pub view: View,
    /// Iso-curves of the field (0: none).
    pub isolines: u32,
    /// Lambert/Blinn shading (off: exact colours, for tests).
    pub lighting: bool,
    /// Draw the legend (fields, segments, a skeleton over plain grey); no margin is kept
    /// without it.
    pub legend: bool,
    /// The legend's title ("ADF, t = 1/2", "φ₁₂"); `None`: "field", "signed field" or
    /// "segments: n".
    pub label: Option<String>,
    /// GPU or CPU.
    pub renderer: RendererKind,
    /// GPU adapter name substring.
    pub adapter: Option<String>,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            width: 800,
            height: 600,
            view: View::Shape,
            isolines: 10,
            lighting: true,
            legend: true,
            label: None,
            renderer: RendererKind::Auto,
            adapter: None,
        }
    }
}

impl RenderOptions {
    /// `auto` (from the shape), a named view (`front`, `side`, `back`, `top`, in the file's
    /// axes) or `AZ,EL` in degrees.
    pub fn set_view(&mut self, view: &str) -> Result<()> {
        let (azimuth, elevation) = match view {
            "auto" => {
                self.view = View::Shape;
                return Ok(());
            }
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
        self.view = View::Angles { azimuth, elevation };
        Ok(())
    }
}

fn bad_view(v: &str) -> Error {
    Error::InvalidRequest(format!(
        "--view must be auto, front, side, back, top or AZ,EL in degrees; got {v:?}"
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
    /// A picture filled with the background colour.
    pub fn blank(width: u32, height: u32) -> Image {
        let mut rgba = Vec::with_capacity((4 * width * height) as usize);
        for _ in 0..width * height {
            rgba.extend_from_slice(&[BACKGROUND[0], BACKGROUND[1], BACKGROUND[2], 255]);
        }
        Image {
            width,
            height,
            rgba,
        }
    }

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
        self.blend(x, y, c, 1.0);
    }

    /// Mixes `c` into the pixel at (x, y) with weight `a` (text coverage).
    fn blend(&mut self, x: i64, y: i64, c: [u8; 3], a: f32) {
        if x >= 0 && y >= 0 && (x as u32) < self.width && (y as u32) < self.height {
            let i = 4 * (y as u32 * self.width + x as u32) as usize;
            for (d, &new) in c.iter().enumerate() {
                let old = self.rgba[i + d] as f32;
                self.rgba[i + d] = (old + (new as f32 - old) * a.clamp(0.0, 1.0)).round() as u8;
            }
            self.rgba[i + 3] = 255;
        }
    }

    /// Mean absolute difference per channel byte from another picture of the same size (0 to
    /// 255; `inf` for pictures of different sizes).
    pub fn mean_difference(&self, other: &Image) -> f64 {
        if (self.width, self.height) != (other.width, other.height) {
            return f64::INFINITY;
        }
        let sum: u64 = self
            .rgba
            .iter()
            .zip(&other.rgba)
            .map(|(a, b)| a.abs_diff(*b) as u64)
            .sum();
        sum as f64 / self.rgba.len().max(1) as f64
    }

    /// Tiles pictures of equal size into a grid, `columns` wide.
    pub fn grid(images: &[Image], columns: usize) -> Image {
        let (w, h) = (images[0].width, images[0].height);
        let cols = columns.clamp(1, images.len()) as u32;
        let rows = (images.len() as u32).div_ceil(cols);
        let mut out = Image::blank(w * cols, h * rows);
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
        (
            "render_mesh",
            include_str!("../../kernels/render_mesh.wgsl"),
        ),
        (
            "render_overlay",
            include_str!("../../kernels/render_overlay.wgsl"),
        ),
    ]
}

/// One corner of a mesh triangle, as the mesh shader reads it (faces are unshared so that
/// segment colours stay flat).
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct MeshVertex {
    position: [f32; 3],
    normal: [f32; 3],
    value: f32,
    colour: [f32; 4],
}

/// One corner of an overlay triangle, already in clip space.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct OverlayVertex {
    clip: [f32; 4],
    colour: [f32; 4],
}

/// The mesh shader's uniform.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct Scene {
    view_proj: [[f32; 4]; 4],
    eye: [f32; 4],
    /// Colour mode (0 viridis, 1 diverging, 2 flat), iso-curves, lighting on, unused.
    mode: [f32; 4],
}

/// Everything either rasteriser needs for one picture.
struct Frame {
    vertices: Vec<MeshVertex>,
    overlay: Vec<OverlayVertex>,
    scene: Scene,
    width: u32,
    height: u32,
}

/// Renders a mesh to an image with the rasteriser `options.renderer` picks (opened for this
/// one picture; a [`Renderer`] keeps its device for many).
pub fn render(
    mesh: &TriMesh,
    colouring: &Colouring,
    skeleton: Option<&Skeleton>,
    options: &RenderOptions,
) -> Result<Image> {
    Renderer::new(options.renderer, options.adapter.clone())?
        .render(mesh, colouring, skeleton, options)
}

/// A rasteriser for many pictures: a GPU device with its pipelines (opening one costs more
/// than drawing a mesh of ordinary size), or the CPU twin.
pub struct Renderer {
    gpu: Option<gpu::GpuRenderer>,
}

/// One picture of a sheet: what colours it and its legend's title.
#[derive(Clone, Debug)]
pub struct Panel {
    /// The colouring.
    pub colouring: Colouring,
    /// The legend's title.
    pub label: Option<String>,
}

impl Renderer {
    /// Opens the rasteriser `kind` asks for; see [`RendererKind`] (with `Auto`, a failing GPU
    /// start is not an error: the CPU draws).
    pub fn new(kind: RendererKind, adapter: Option<String>) -> Result<Renderer> {
        let named = adapter
            .clone()
            .or_else(|| std::env::var("ADF_ADAPTER").ok())
            .is_some_and(|s| !s.is_empty());
        match kind {
            RendererKind::Cpu => Ok(Renderer::cpu()),
            RendererKind::Gpu => Ok(Renderer {
                gpu: Some(gpu::GpuRenderer::new(adapter)?),
            }),
            RendererKind::Auto if named => Ok(Renderer {
                gpu: Some(gpu::GpuRenderer::new(adapter)?),
            }),
            RendererKind::Auto => Ok(Renderer {
                gpu: gpu::GpuRenderer::new(None)
                    .ok()
                    .filter(|g| !g.is_software()),
            }),
        }
    }

    /// The CPU rasteriser.
    pub fn cpu() -> Renderer {
        Renderer { gpu: None }
    }

    /// `"cpu"` or the GPU adapter's name.
    pub fn name(&self) -> String {
        match &self.gpu {
            Some(g) => g.adapter_name().to_string(),
            None => "cpu".to_string(),
        }
    }

    /// Renders a mesh to an image (`options.renderer` and `options.adapter` are not used:
    /// the rasteriser is open).
    pub fn render(
        &self,
        mesh: &TriMesh,
        colouring: &Colouring,
        skeleton: Option<&Skeleton>,
        options: &RenderOptions,
    ) -> Result<Image> {
        self.render_with_margin(mesh, colouring, skeleton, options, 0)
    }

    /// [`Renderer::render`] with at least `min_margin` pixels kept for the legend (a sheet
    /// gives all its panels the widest one, so the mesh sits in the same place in each).
    fn render_with_margin(
        &self,
        mesh: &TriMesh,
        colouring: &Colouring,
        skeleton: Option<&Skeleton>,
        options: &RenderOptions,
        min_margin: u32,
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
        let frame_camera = view::frame(mesh, options.view, options.width > options.height);
        let (frame, legend) = prepare(
            mesh,
            colouring,
            skeleton,
            options,
            &frame_camera,
            min_margin,
        )?;
        let mut image = match &self.gpu {
            Some(g) => g.draw(&frame)?,
            None => cpu::draw(&frame),
        };
        if let Some(l) = legend {
            l.draw(&mut image);
        }
        Ok(image)
    }

    /// Several colourings of one mesh side by side (`columns` wide) in the same view, each
    /// with its own range and legend — the paper's Figure 3 for the ADF at several t.
    pub fn sheet(
        &self,
        mesh: &TriMesh,
        panels: &[Panel],
        skeleton: Option<&Skeleton>,
        options: &RenderOptions,
        columns: usize,
    ) -> Result<Image> {
        if panels.is_empty() {
            return Err(Error::InvalidRequest("a sheet needs a picture".into()));
        }
        let with_label = |p: &Panel| RenderOptions {
            label: p.label.clone(),
            ..options.clone()
        };
        let margin = panels
            .iter()
            .map(|p| legend_width(&p.colouring, skeleton.is_some(), &with_label(p)))
            .max()
            .unwrap_or(0);
        let mut images = Vec::with_capacity(panels.len());
        for p in panels {
            images.push(self.render_with_margin(
                mesh,
                &p.colouring,
                skeleton,
                &with_label(p),
                margin,
            )?);
        }
        Ok(Image::grid(&images, columns))
    }
}

/// Validates the colouring, lays out the legend and builds the rasterisers' input.
fn prepare(
    mesh: &TriMesh,
    colouring: &Colouring,
    skeleton: Option<&Skeleton>,
    options: &RenderOptions,
    camera_frame: &view::CameraFrame,
    min_margin: u32,
) -> Result<(Frame, Option<legend::Legend>)> {
    let n = mesh.num_vertices();
    let (mode, range, values): (f32, (f64, f64), Option<&Vec<f64>>) = match colouring {
        Colouring::Field(v) | Colouring::Signed(v) => {
            if v.len() != n {
                return Err(Error::InvalidRequest(format!(
                    "{} values for {n} vertices",
                    v.len()
                )));
            }
            let signed = matches!(colouring, Colouring::Signed(_));
            (signed as u32 as f32, finite_range(v, signed), Some(v))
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
        Colouring::Rgb(c) => {
            if c.len() != n {
                return Err(Error::InvalidRequest(format!(
                    "{} colours for {n} vertices",
                    c.len()
                )));
            }
            (2.0, (0.0, 1.0), None)
        }
        Colouring::Plain => (2.0, (0.0, 1.0), None),
    };
    let vertex_rgb = match colouring {
        Colouring::Rgb(c) => Some(c),
        _ => None,
    };
    // Segments are drawn on the mesh split along their boundaries (no staircases).
    let split;
    let (mesh, face_segment) = match colouring {
        Colouring::Segments(l) => {
            split = crate::skeleton::segment_boundaries::split_at_segment_boundaries(mesh, l);
            (&split.0, Some(&split.1))
        }
        _ => (mesh, None),
    };
    let normals = mesh.vertex_normals();
    let mut vertices = Vec::with_capacity(3 * mesh.num_faces());
    for (fi, f) in mesh.faces.iter().enumerate() {
        let colour = match face_segment {
            Some(l) => {
                let c = crate::skeleton::segment_boundaries::segment_colour(l[fi]);
                [
                    c[0] as f32 / 255.0,
                    c[1] as f32 / 255.0,
                    c[2] as f32 / 255.0,
                    1.0,
                ]
            }
            // Alpha 0: a face with a NaN value (a component left out) is drawn flat grey.
            _ if values.is_some_and(|vals| f.iter().any(|&v| !vals[v as usize].is_finite())) => {
                [0.6, 0.6, 0.6, 0.0]
            }
            _ => [0.75, 0.75, 0.75, 1.0],
        };
        for &v in f {
            let p = mesh.positions[v as usize];
            let colour = match vertex_rgb {
                Some(c) => {
                    let [r, g, b] = c[v as usize];
                    [r, g, b, 1.0]
                }
                None => colour,
            };
            let value = values
                .map(|vals| ((vals[v as usize] - range.0) / (range.1 - range.0)) as f32)
                .filter(|x| x.is_finite())
                .unwrap_or(0.0);
            vertices.push(MeshVertex {
                position: [p[0] as f32, p[1] as f32, p[2] as f32],
                normal: normals[v as usize].map(|x| x as f32),
                value,
                colour,
            });
        }
    }
    let mut legend = make_legend(colouring, range, skeleton.is_some(), options);
    if let Some(l) = &mut legend {
        l.widen_to(min_margin.min(options.width / 2));
    }
    let margin = legend.as_ref().map_or(0, |l| l.width());
    let (view_proj, eye) = camera_frame.camera(options.width, options.height, margin);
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
    let frame = Frame {
        vertices,
        overlay,
        scene,
        width: options.width,
        height: options.height,
    };
    Ok((frame, legend))
}

/// The legend a picture gets (none for plain grey or with `legend` off).
fn make_legend(
    colouring: &Colouring,
    range: (f64, f64),
    with_skeleton: bool,
    options: &RenderOptions,
) -> Option<legend::Legend> {
    if !options.legend {
        return None;
    }
    match colouring {
        Colouring::Field(_) => Some(legend::Legend::bar(
            options.label.clone().unwrap_or_else(|| "field".into()),
            false,
            range,
            options.width,
            options.height,
        )),
        Colouring::Signed(_) => Some(legend::Legend::bar(
            options
                .label
                .clone()
                .unwrap_or_else(|| "signed field".into()),
            true,
            range,
            options.width,
            options.height,
        )),
        Colouring::Segments(l) => {
            let mut distinct = l.clone();
            distinct.sort_unstable();
            distinct.dedup();
            Some(legend::Legend::swatches(
                options
                    .label
                    .clone()
                    .unwrap_or_else(|| format!("segments: {}", distinct.len())),
                distinct,
                options.width,
                options.height,
            ))
        }
        // Plain grey with a skeleton: a key to its colours.
        Colouring::Plain if with_skeleton => Some(legend::Legend::skeleton_key(
            options.label.clone().unwrap_or_else(|| "skeleton".into()),
            options.width,
            options.height,
        )),
        Colouring::Plain | Colouring::Rgb(_) => None,
    }
}

/// A correspondence: the source coloured by position along its own principal axes (red,
/// green, blue for the largest, second and least extent), the target coloured through the map
/// (target vertex j takes the colour of source vertex `p2p[j]`), side by side, each seen from
/// its own shape. Where the map is right, the two colourings match part for part; a symmetric
/// flip shows as swapped colours on the two sides.
pub fn correspondence_picture(
    renderer: &Renderer,
    source: &TriMesh,
    target: &TriMesh,
    p2p: &[u32],
    options: &RenderOptions,
) -> Result<Image> {
    let map: Vec<i64> = p2p.iter().map(|&s| s as i64).collect();
    map_picture(renderer, source, target, &map, options)
}

/// [`correspondence_picture`] of a map as files hold it: `map[j]` is the source vertex of
/// target vertex j, or −1 for none (drawn grey). Refuses a map of the wrong length or with
/// an entry that is not a source vertex, naming the entry.
pub fn map_picture(
    renderer: &Renderer,
    source: &TriMesh,
    target: &TriMesh,
    map: &[i64],
    options: &RenderOptions,
) -> Result<Image> {
    if map.len() != target.num_vertices() {
        return Err(Error::InvalidRequest(format!(
            "the map has {} entries for a target of {} vertices",
            map.len(),
            target.num_vertices()
        )));
    }
    let n = source.num_vertices() as i64;
    if let Some((j, &bad)) = map.iter().enumerate().find(|(_, s)| **s < -1 || **s >= n) {
        return Err(Error::InvalidRequest(format!(
            "map entry {j} is {bad}, not a vertex of the source (0 to {}, or −1)",
            n - 1
        )));
    }
    let colours = position_colours(source);
    const UNMAPPED: [f32; 3] = [0.55, 0.55, 0.55];
    let mapped: Vec<[f32; 3]> = map
        .iter()
        .map(|&s| if s < 0 { UNMAPPED } else { colours[s as usize] })
        .collect();
    let half = RenderOptions {
        width: (options.width / 2).max(16),
        legend: false,
        ..options.clone()
    };
    let a = renderer.render(source, &Colouring::Rgb(colours), None, &half)?;
    let b = renderer.render(target, &Colouring::Rgb(mapped), None, &half)?;
    Ok(Image::grid(&[a, b], 2))
}

/// Each vertex's position along the mesh's principal axes (largest extent first), scaled to
/// [0.15, 0.95] per axis: a smooth colouring that is the same however the mesh is placed.
fn position_colours(mesh: &TriMesh) -> Vec<[f32; 3]> {
    let (centre, axes) = crate::mesh::vertex_principal_axes(&mesh.positions);
    let coords: Vec<[f64; 3]> = mesh
        .positions
        .iter()
        .map(|x| {
            let r = crate::mesh::sub(*x, centre);
            axes.map(|a| crate::mesh::dot(r, a))
        })
        .collect();
    let lo = [0, 1, 2].map(|d| coords.iter().map(|c| c[d]).fold(f64::INFINITY, f64::min));
    let hi = [0, 1, 2].map(|d| {
        coords
            .iter()
            .map(|c| c[d])
            .fold(f64::NEG_INFINITY, f64::max)
    });
    coords
        .iter()
        .map(|c| {
            [0, 1, 2].map(|d| {
                let t = (c[d] - lo[d]) / (hi[d] - lo[d]).max(1e-300);
                (0.15 + 0.8 * t) as f32
            })
        })
        .collect()
}

/// Pixels the legend of this picture takes at its right edge (`with_skeleton`: a skeleton is
/// drawn too); 0 when none is drawn (the mesh is then framed in the whole width).
pub fn legend_width(colouring: &Colouring, with_skeleton: bool, options: &RenderOptions) -> u32 {
    let range = match colouring {
        Colouring::Field(v) | Colouring::Signed(v) => {
            finite_range(v, matches!(colouring, Colouring::Signed(_)))
        }
        _ => (0.0, 1.0),
    };
    make_legend(colouring, range, with_skeleton, options).map_or(0, |l| l.width())
}

/// The colour scale's range: min to max, or symmetric about 0 for signed values.
fn finite_range(v: &[f64], signed: bool) -> (f64, f64) {
    let (lo, hi) = v
        .iter()
        .filter(|x| x.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    let (lo, hi) = if lo <= hi { (lo, hi) } else { (0.0, 0.0) };
    if signed {
        let m = lo.abs().max(hi.abs()).max(f64::MIN_POSITIVE);
        (-m, m)
    } else {
        (lo, if hi > lo { hi } else { lo + 1.0 })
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
