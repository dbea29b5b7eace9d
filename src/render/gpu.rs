//! The GPU rasteriser: wgpu's render pipeline (kernels/render_mesh.wgsl and
//! render_overlay.wgsl), 4× multisampled, read back to an [`Image`].

use super::{BACKGROUND, Frame, Image, MeshVertex, OverlayVertex, Scene};
use crate::error::{Error, Result};

/// A GPU device with the two render pipelines.
pub(super) struct GpuRenderer {
    device: wgpu::Device,
    queue: wgpu::Queue,
    adapter: String,
    software: bool,
    error: std::sync::Arc<std::sync::Mutex<Option<String>>>,
    layout: wgpu::BindGroupLayout,
    mesh_pipeline: wgpu::RenderPipeline,
    overlay_pipeline: wgpu::RenderPipeline,
}

const FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;

impl GpuRenderer {
    /// Opens an adapter (the first whose name contains `adapter`, else `ADF_ADAPTER`, else
    /// the default) and builds the pipelines.
    pub(super) fn new(adapter: Option<String>) -> Result<GpuRenderer> {
        let (device, queue, info, _) = crate::eigen::block::gpu::open_device(
            adapter,
            "use --renderer cpu (or auto, which draws on the CPU without one) for pictures",
        )?;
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
        Ok(GpuRenderer {
            device,
            queue,
            software: info.device_type == "Cpu",
            adapter: info.name,
            error,
            layout,
            mesh_pipeline,
            overlay_pipeline,
        })
    }

    pub(super) fn adapter_name(&self) -> &str {
        &self.adapter
    }

    /// A software Vulkan (lavapipe, SwiftShader): slower than the CPU rasteriser.
    pub(super) fn is_software(&self) -> bool {
        self.software
    }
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
    let shaders = super::shader_sources();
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

impl GpuRenderer {
    pub(super) fn draw(&self, frame: &Frame) -> Result<Image> {
        let (vertices, overlay, scene): (&[MeshVertex], &[OverlayVertex], &Scene) =
            (&frame.vertices, &frame.overlay, &frame.scene);
        let (device, queue) = (&self.device, &self.queue);
        let (layout, mesh_pipeline, overlay_pipeline) =
            (&self.layout, &self.mesh_pipeline, &self.overlay_pipeline);
        let format = FORMAT;
        let size = wgpu::Extent3d {
            width: frame.width,
            height: frame.height,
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
        let bytes_per_row = (4 * frame.width).next_multiple_of(256);
        let readback = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("picture"),
            size: (bytes_per_row * frame.height) as u64,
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
                    rows_per_image: Some(frame.height),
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
        let mut rgba = Vec::with_capacity((4 * frame.width * frame.height) as usize);
        for y in 0..frame.height {
            let row =
                &view[(y * bytes_per_row) as usize..(y * bytes_per_row + 4 * frame.width) as usize];
            rgba.extend_from_slice(row);
        }
        Ok(Image {
            width: frame.width,
            height: frame.height,
            rgba,
        })
    }
}
