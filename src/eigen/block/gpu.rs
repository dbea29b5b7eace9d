//! The WGSL kernels of `kernels/` on wgpu: headless (no window, no surface), f32 only.
//!
//! Work is recorded as a list of dispatches; each dispatch's parameters live in one slot of a
//! uniform arena bound with a dynamic offset, so a whole filter sweep (thousands of
//! dispatches) goes out in one submission. Reductions end in a results buffer that is read
//! back in one copy. Panels are separate buffers, each within one storage binding.

use super::{AdapterInfo, BlockDevice, DeviceOperator, MAX_PANEL, PanelId, StepCoef};
use crate::error::{Error, Result};
use bytemuck::{Pod, Zeroable};
use std::sync::{Arc, Mutex};

/// Where a device comes from and which limits it pretends to have (tests shrink them to
/// force windows and folded dispatches on small problems).
#[derive(Clone, Debug, Default)]
pub struct GpuConfig {
    /// Pick the first adapter whose name contains this (case-insensitive); else `ADF_ADAPTER`,
    /// else the default high-performance adapter.
    pub adapter: Option<String>,
    /// Use at most this many bytes per panel binding (the panel width shrinks to fit, so a
    /// block spans more panels); the adapter's own limit always applies.
    pub max_binding_bytes: Option<u64>,
    /// Fold dispatches wider than this many workgroups into a second dimension.
    pub max_workgroups_per_dim: Option<u32>,
    /// Widest panel to use (≤ 16).
    pub max_panel_width: Option<usize>,
    /// Fault test: destroy the device after this many readbacks, as a driver reset or a
    /// removed GPU would (also set by `ADF_GPU_FAULT=lose-after:N`, for the CLI's tests).
    pub lose_device_after_readbacks: Option<usize>,
}

impl GpuConfig {
    /// Reads the fault-test variable `ADF_GPU_FAULT` (`lose-after:N`); unset → no fault.
    pub fn with_fault_from_env(mut self) -> Result<Self> {
        if let Ok(v) = std::env::var("ADF_GPU_FAULT") {
            let n = v
                .strip_prefix("lose-after:")
                .and_then(|n| n.parse().ok())
                .ok_or_else(|| {
                    Error::InvalidRequest(format!("ADF_GPU_FAULT must be lose-after:N, got {v:?}"))
                })?;
            self.lose_device_after_readbacks = Some(n);
        }
        Ok(self)
    }
}

const SLOT: u64 = 512; // bytes per parameter slot (≥ size of Params, 256-aligned)
const SLOTS: u64 = 4096;
const SMALL_CAP: usize = 1 << 20; // floats in the small-matrix arena
const RESULTS_CAP: usize = 1 << 20; // floats in the results buffer
const WG: u32 = 256;

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct Params {
    n: u32,
    p: u32,
    count: u32,
    flags: u32,
    a: [u32; 4],
    coef: [[f32; 4]; MAX_PANEL],
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Kernel {
    ChebStep,
    Combine,
    Gram,
    ColumnNorms,
    Reduce,
    FillRandom,
}

/// A compute kernel's source with the shared `kernels/params.wgsl` in front.
macro_rules! with_params {
    ($file:literal) => {
        concat!(
            include_str!("../../../kernels/params.wgsl"),
            include_str!($file)
        )
    };
}

const KERNELS: [(Kernel, &str, &str, &[Access]); 6] = [
    (
        Kernel::ChebStep,
        "cheb_step",
        with_params!("../../../kernels/cheb_step.wgsl"),
        &[R, R, R, R, R, R, W],
    ),
    (
        Kernel::Combine,
        "combine",
        with_params!("../../../kernels/combine.wgsl"),
        &[R, R, W],
    ),
    (
        Kernel::Gram,
        "gram",
        with_params!("../../../kernels/gram.wgsl"),
        &[R, R, R, W],
    ),
    (
        Kernel::ColumnNorms,
        "column_norms",
        with_params!("../../../kernels/column_norms.wgsl"),
        &[R, R, R, W],
    ),
    (
        Kernel::Reduce,
        "reduce",
        with_params!("../../../kernels/reduce.wgsl"),
        &[R, W],
    ),
    (
        Kernel::FillRandom,
        "fill_random",
        with_params!("../../../kernels/fill_random.wgsl"),
        &[W],
    ),
];

/// Every kernel's WGSL source by name (with `params.wgsl` in front), for validation tests.
pub fn kernel_sources() -> Vec<(&'static str, &'static str)> {
    KERNELS.iter().map(|k| (k.1, k.2)).collect()
}

#[derive(Clone, Copy)]
enum Access {
    Read,
    Write,
}
const R: Access = Access::Read;
const W: Access = Access::Write;

struct Dispatch {
    kernel: usize,
    bind_group: wgpu::BindGroup,
    offset: u32,
    groups: (u32, u32),
}

/// Panels and kernels on a wgpu device.
pub struct GpuDevice {
    device: wgpu::Device,
    queue: wgpu::Queue,
    info: AdapterInfo,
    n: usize,
    p: usize,
    max_dim: u32,
    pipelines: Vec<wgpu::ComputePipeline>,
    layouts: Vec<wgpu::BindGroupLayout>,
    row_ptr: wgpu::Buffer,
    cols: wgpu::Buffer,
    weights: wgpu::Buffer,
    inv_mass: wgpu::Buffer,
    mass: wgpu::Buffer,
    params: wgpu::Buffer,
    small: wgpu::Buffer,
    partials: wgpu::Buffer,
    results: wgpu::Buffer,
    rows_per_group: u32,
    groups: u32,
    panels: Vec<wgpu::Buffer>,
    pending_params: Vec<u8>,
    pending_small: Vec<f32>,
    pending: Vec<Dispatch>,
    bytes: u64,
    error: Arc<Mutex<Option<String>>>,
    readbacks: usize,
    lose_after: Option<usize>,
}

/// What the eigen solver suggests when no adapter opens.
pub(crate) const EIGEN_FALLBACK: &str = "use --backend cpu (or cpu-iterative) instead";

fn no_adapter(why: impl std::fmt::Display, fallback: &str) -> Error {
    Error::Device(format!("no usable GPU adapter ({why}); {fallback}"))
}

/// Opens a headless device on the chosen adapter (`wanted` name substring, else `ADF_ADAPTER`,
/// else the default high-performance adapter) with the adapter's own buffer limits; the error
/// without one ends with `fallback`, what the caller can do instead.
pub(crate) fn open_device(
    wanted: Option<String>,
    fallback: &str,
) -> Result<(wgpu::Device, wgpu::Queue, AdapterInfo, wgpu::Limits)> {
    let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
        backends: wgpu::Backends::PRIMARY,
        ..wgpu::InstanceDescriptor::new_without_display_handle()
    });
    let wanted = wanted
        .or_else(|| std::env::var("ADF_ADAPTER").ok())
        .filter(|s| !s.is_empty());
    let adapter = match &wanted {
        Some(name) => {
            let all = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::PRIMARY));
            let names: Vec<String> = all.iter().map(|a| a.get_info().name).collect();
            all.into_iter()
                .find(|a| {
                    a.get_info()
                        .name
                        .to_lowercase()
                        .contains(&name.to_lowercase())
                })
                .ok_or_else(|| {
                    no_adapter(
                        format!(
                            "none matches {name:?}; available: {}",
                            if names.is_empty() {
                                "none".to_string()
                            } else {
                                names.join(", ")
                            }
                        ),
                        fallback,
                    )
                })?
        }
        None => pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: false,
            compatible_surface: None,
            apply_limit_buckets: false,
        }))
        .map_err(|e| no_adapter(e, fallback))?,
    };
    let ai = adapter.get_info();
    let info = AdapterInfo {
        name: ai.name.clone(),
        backend: format!("{:?}", ai.backend),
        driver: format!("{} {}", ai.driver, ai.driver_info)
            .trim()
            .to_string(),
        device_type: format!("{:?}", ai.device_type),
    };
    let have = adapter.limits();
    let mut limits = wgpu::Limits::default();
    limits.max_storage_buffer_binding_size = have.max_storage_buffer_binding_size;
    limits.max_buffer_size = have.max_buffer_size;
    limits.max_storage_buffers_per_shader_stage = 8.max(
        limits
            .max_storage_buffers_per_shader_stage
            .min(have.max_storage_buffers_per_shader_stage),
    );
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        label: Some("adf"),
        required_features: wgpu::Features::empty(),
        required_limits: limits.clone(),
        ..Default::default()
    }))
    .map_err(|e| no_adapter(format!("{}: {e}", info.name), fallback))?;
    Ok((device, queue, info, limits))
}

impl GpuDevice {
    /// Opens an adapter and uploads the operator.
    pub fn new(op: &DeviceOperator, config: &GpuConfig) -> Result<Self> {
        let (device, queue, info, limits) = open_device(config.adapter.clone(), EIGEN_FALLBACK)?;
        let error = Arc::new(Mutex::new(None::<String>));
        {
            let error = error.clone();
            device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
                let what = match &e {
                    wgpu::Error::OutOfMemory { .. } => format!("out of GPU memory ({e})"),
                    _ => e.to_string(),
                };
                let mut slot = error.lock().unwrap_or_else(|p| p.into_inner());
                if slot.is_none() {
                    *slot = Some(what);
                }
            }));
        }
        {
            // A lost device explains every later error: it replaces whatever came first.
            let error = error.clone();
            device.set_device_lost_callback(move |reason, message| {
                let why = match reason {
                    wgpu::DeviceLostReason::Destroyed => "destroyed",
                    _ => "driver reset or GPU removed",
                };
                let detail = if message.is_empty() {
                    String::new()
                } else {
                    format!(": {message}")
                };
                *error.lock().unwrap_or_else(|p| p.into_inner()) =
                    Some(format!("the device was lost mid-solve ({why}{detail})"));
            });
        }

        let adapter_binding = limits
            .max_storage_buffer_binding_size
            .min(limits.max_buffer_size);
        let binding = config
            .max_binding_bytes
            .unwrap_or(u64::MAX)
            .min(adapter_binding);
        let n = op.n;
        // Panels are read as vec4: a multiple of 4 columns.
        let p = ((binding / (4 * n.max(1) as u64)) as usize)
            .min(config.max_panel_width.unwrap_or(MAX_PANEL))
            .min(MAX_PANEL)
            / 4
            * 4;
        if p == 0 {
            return Err(Error::Device(format!(
                "{} vertices need {} bytes per 4-column panel but {} allows {binding} per \
                 binding; use --backend cpu",
                n,
                16 * n,
                info.name
            )));
        }
        if 4 * op.cols.len() as u64 > adapter_binding {
            return Err(Error::Device(format!(
                "the operator's {} neighbour entries exceed one storage binding \
                 ({adapter_binding} bytes) on {}; use --backend cpu",
                op.cols.len(),
                info.name
            )));
        }
        let max_dim = config
            .max_workgroups_per_dim
            .unwrap_or(u32::MAX)
            .min(limits.max_compute_workgroups_per_dimension)
            .max(1);

        let mut layouts = Vec::new();
        let mut pipelines = Vec::new();
        for (_, name, src, access) in KERNELS.iter() {
            let mut entries = vec![wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::COMPUTE,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: true,
                    min_binding_size: None,
                },
                count: None,
            }];
            for (b, a) in access.iter().enumerate() {
                entries.push(wgpu::BindGroupLayoutEntry {
                    binding: b as u32 + 1,
                    visibility: wgpu::ShaderStages::COMPUTE,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Storage {
                            read_only: matches!(a, Access::Read),
                        },
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                    count: None,
                });
            }
            let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some(name),
                entries: &entries,
            });
            let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(name),
                source: wgpu::ShaderSource::Wgsl((*src).into()),
            });
            let pl = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some(name),
                bind_group_layouts: &[Some(&layout)],
                immediate_size: 0,
            });
            pipelines.push(
                device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                    label: Some(name),
                    layout: Some(&pl),
                    module: &module,
                    entry_point: Some("main"),
                    compilation_options: Default::default(),
                    cache: None,
                }),
            );
            layouts.push(layout);
        }

        let mut bytes = 0u64;
        let mut storage = |label: &str, data: &[u8]| {
            let size = (data.len() as u64).max(16).next_multiple_of(4);
            bytes += size;
            let buf = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size,
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            queue.write_buffer(&buf, 0, data);
            buf
        };
        let row_ptr = storage("row_ptr", bytemuck::cast_slice(&op.row_ptr));
        let cols = storage("cols", bytemuck::cast_slice(&op.cols));
        let weights = storage("weights", bytemuck::cast_slice(&op.weights));
        let inv_mass = storage("inv_mass", bytemuck::cast_slice(&op.inv_mass));
        let mass = storage("mass", bytemuck::cast_slice(&op.mass));
        // Row chunks of the reductions: at most ~1024 workgroups, a multiple of 16 rows.
        let rows_per_group = (n.div_ceil(1024).next_multiple_of(16)).max(256) as u32;
        let groups = (n as u32).div_ceil(rows_per_group).max(1);
        let mut make = |label: &str, size: u64, usage: wgpu::BufferUsages| {
            bytes += size;
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size,
                usage,
                mapped_at_creation: false,
            })
        };
        use wgpu::BufferUsages as U;
        let params = make("params", SLOT * SLOTS, U::UNIFORM | U::COPY_DST);
        let small = make("small", 4 * SMALL_CAP as u64, U::STORAGE | U::COPY_DST);
        let partials = make("partials", groups as u64 * 256 * 4, U::STORAGE);
        let results = make(
            "results",
            4 * RESULTS_CAP as u64,
            U::STORAGE | U::COPY_SRC | U::COPY_DST,
        );
        Ok(GpuDevice {
            device,
            queue,
            info,
            n,
            p,
            max_dim,
            pipelines,
            layouts,
            row_ptr,
            cols,
            weights,
            inv_mass,
            mass,
            params,
            small,
            partials,
            results,
            rows_per_group,
            groups,
            panels: Vec::new(),
            pending_params: Vec::new(),
            pending_small: Vec::new(),
            pending: Vec::new(),
            bytes,
            error,
            readbacks: 0,
            lose_after: config.lose_device_after_readbacks,
        })
    }

    fn buf(&self, id: PanelId) -> &wgpu::Buffer {
        &self.panels[id]
    }

    fn push(&mut self, kernel: Kernel, params: Params, buffers: &[&wgpu::Buffer], groups: u32) {
        if self.pending.len() as u64 >= SLOTS {
            self.flush();
        }
        let ki = KERNELS.iter().position(|k| k.0 == kernel).unwrap();
        let offset = (self.pending.len() as u64 * SLOT) as u32;
        let mut bytes = bytemuck::bytes_of(&params).to_vec();
        bytes.resize(SLOT as usize, 0);
        self.pending_params.extend_from_slice(&bytes);
        let mut entries = vec![wgpu::BindGroupEntry {
            binding: 0,
            resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                buffer: &self.params,
                offset: 0,
                size: wgpu::BufferSize::new(std::mem::size_of::<Params>() as u64),
            }),
        }];
        for (b, buf) in buffers.iter().enumerate() {
            entries.push(wgpu::BindGroupEntry {
                binding: b as u32 + 1,
                resource: buf.as_entire_binding(),
            });
        }
        let bind_group = self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: None,
            layout: &self.layouts[ki],
            entries: &entries,
        });
        let groups = groups.max(1);
        let gx = groups.min(self.max_dim);
        self.pending.push(Dispatch {
            kernel: ki,
            bind_group,
            offset,
            groups: (gx, groups.div_ceil(gx)),
        });
    }

    /// Submits everything recorded so far.
    fn flush(&mut self) {
        if self.pending.is_empty() {
            return;
        }
        self.queue
            .write_buffer(&self.params, 0, &self.pending_params);
        if !self.pending_small.is_empty() {
            self.queue
                .write_buffer(&self.small, 0, bytemuck::cast_slice(&self.pending_small));
        }
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: None });
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: None,
                timestamp_writes: None,
            });
            for d in &self.pending {
                pass.set_pipeline(&self.pipelines[d.kernel]);
                pass.set_bind_group(0, &d.bind_group, &[d.offset]);
                pass.dispatch_workgroups(d.groups.0, d.groups.1, 1);
            }
        }
        self.queue.submit([encoder.finish()]);
        self.pending.clear();
        self.pending_params.clear();
        self.pending_small.clear();
    }

    fn check_error(&self) -> Result<()> {
        if let Some(e) = self.error.lock().unwrap_or_else(|p| p.into_inner()).take() {
            return Err(Error::Device(format!(
                "{} reported: {e}; use --backend cpu",
                self.info.name
            )));
        }
        Ok(())
    }

    fn read_buffer(&mut self, src: &wgpu::Buffer, bytes: u64) -> Result<Vec<f32>> {
        self.readbacks += 1;
        if self.lose_after == Some(self.readbacks) {
            self.device.destroy();
        }
        self.flush();
        let staging = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: bytes.max(4),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: None });
        encoder.copy_buffer_to_buffer(src, 0, &staging, 0, bytes);
        self.queue.submit([encoder.finish()]);
        let (tx, rx) = std::sync::mpsc::channel();
        staging.slice(..).map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.device
            .poll(wgpu::PollType::Wait {
                submission_index: None,
                timeout: None,
            })
            .map_err(|e| Error::Device(format!("{}: {e}; use --backend cpu", self.info.name)))?;
        self.check_error()?;
        match rx.recv() {
            Ok(Ok(())) => {}
            _ => {
                return Err(Error::Device(format!(
                    "{}: reading results back failed (device lost?); use --backend cpu",
                    self.info.name
                )));
            }
        }
        let view = staging
            .slice(..)
            .get_mapped_range()
            .map_err(|e| Error::Device(e.to_string()))?;
        let out = bytemuck::cast_slice::<u8, f32>(&view[..bytes as usize]).to_vec();
        drop(view);
        staging.unmap();
        Ok(out)
    }

    fn params(&self, count: u32, flags: u32, a: [u32; 4]) -> Params {
        Params {
            n: self.n as u32,
            p: self.p as u32,
            count,
            flags,
            a,
            coef: [[0.0; 4]; MAX_PANEL],
        }
    }

    fn reduce(&mut self, rows: u32, slot: usize) {
        let count = rows * self.p as u32;
        assert!(
            slot + count as usize <= RESULTS_CAP,
            "results slot out of range"
        );
        let prm = self.params(count, 0, [self.groups, slot as u32, rows, 0]);
        let (partials, results) = (self.partials.clone(), self.results.clone());
        self.push(
            Kernel::Reduce,
            prm,
            &[&partials, &results],
            count.div_ceil(WG),
        );
    }

    /// Invocations of a row-wise kernel: one per row and 4 columns.
    fn items(&self) -> u32 {
        (self.n * self.p / 4) as u32
    }
}

impl BlockDevice for GpuDevice {
    fn n(&self) -> usize {
        self.n
    }

    fn panel_width(&self) -> usize {
        self.p
    }

    fn alloc_panel(&mut self) -> Result<PanelId> {
        let size = (self.n * self.p * 4) as u64;
        let buf = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("panel"),
            size,
            usage: wgpu::BufferUsages::STORAGE
                | wgpu::BufferUsages::COPY_SRC
                | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        self.bytes += size;
        self.panels.push(buf);
        self.check_error()?;
        Ok(self.panels.len() - 1)
    }

    fn fill_random(&mut self, out: PanelId, seed: u32, first_col: u32) {
        let count = (self.n * self.p) as u32;
        let prm = self.params(count, 0, [seed, first_col, 0, 0]);
        let o = self.buf(out).clone();
        let g = count.div_ceil(WG);
        self.push(Kernel::FillRandom, prm, &[&o], g);
    }

    fn cheb_step(
        &mut self,
        y: PanelId,
        r: Option<PanelId>,
        out: PanelId,
        coef: &[StepCoef],
        accumulate: bool,
    ) {
        let flags = r.is_some() as u32 | (accumulate as u32) << 1;
        let mut prm = self.params(self.items(), flags, [0; 4]);
        // Packed as vec4 per quantity: coef[4·k + q][l] is quantity k of column 4q + l.
        for (c, k) in coef.iter().enumerate().take(self.p) {
            for (which, v) in k.iter().enumerate() {
                prm.coef[4 * which + c / 4][c % 4] = *v;
            }
        }
        let yb = self.buf(y).clone();
        let rb = r.map(|r| self.buf(r).clone()).unwrap_or_else(|| yb.clone());
        let ob = self.buf(out).clone();
        let bufs = [
            &self.row_ptr.clone(),
            &self.cols.clone(),
            &self.weights.clone(),
            &self.inv_mass.clone(),
            &yb,
            &rb,
            &ob,
        ];
        let g = self.items().div_ceil(WG);
        self.push(Kernel::ChebStep, prm, &bufs, g);
    }

    fn combine(&mut self, out: PanelId, x: PanelId, c: &[f32], beta: Option<f32>) {
        let p = self.p;
        if self.pending_small.len() + p * p > SMALL_CAP {
            self.flush();
        }
        let at = self.pending_small.len();
        self.pending_small.extend_from_slice(&c[..p * p]);
        let mut prm = self.params(
            self.items(),
            (beta.is_some() as u32) << 1,
            [at as u32, 0, 0, 0],
        );
        prm.coef[0][3] = beta.unwrap_or(0.0);
        let xb = self.buf(x).clone();
        let ob = self.buf(out).clone();
        let small = self.small.clone();
        let g = self.items().div_ceil(WG);
        self.push(Kernel::Combine, prm, &[&xb, &small, &ob], g);
    }

    fn gram(&mut self, x: PanelId, y: PanelId, mass: bool, slot: usize) {
        let prm = self.params(self.groups, mass as u32, [self.rows_per_group, 0, 0, 0]);
        let bufs = [
            &self.mass.clone(),
            &self.buf(x).clone(),
            &self.buf(y).clone(),
            &self.partials.clone(),
        ];
        self.push(Kernel::Gram, prm, &bufs, self.groups);
        self.reduce(self.p as u32, slot);
    }

    fn column_norms(&mut self, a: PanelId, b: PanelId, slot: usize) {
        let prm = self.params(self.groups, 0, [self.rows_per_group, 0, 0, 0]);
        let bufs = [
            &self.mass.clone(),
            &self.buf(a).clone(),
            &self.buf(b).clone(),
            &self.partials.clone(),
        ];
        self.push(Kernel::ColumnNorms, prm, &bufs, self.groups);
        self.reduce(2, slot);
    }

    fn results(&mut self, len: usize) -> Result<Vec<f32>> {
        let results = self.results.clone();
        self.read_buffer(&results, (4 * len.min(RESULTS_CAP)) as u64)
    }

    fn download(&mut self, panel: PanelId) -> Result<Vec<f32>> {
        let b = self.buf(panel).clone();
        self.read_buffer(&b, (self.n * self.p * 4) as u64)
    }

    fn upload(&mut self, panel: PanelId, data: &[f32]) -> Result<()> {
        self.flush();
        let b = self.buf(panel).clone();
        self.queue.write_buffer(&b, 0, bytemuck::cast_slice(data));
        self.check_error()
    }

    fn adapter(&self) -> AdapterInfo {
        self.info.clone()
    }

    fn memory_bytes(&self) -> u64 {
        self.bytes
    }
}

/// Results capacity in floats (the solver sizes its Gram slots within it).
pub const RESULTS_CAPACITY: usize = RESULTS_CAP;
