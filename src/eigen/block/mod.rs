//! The block-vector machine the iterative solver runs on: panels of columns in device memory
//! and the handful of kernels the Chebyshev-filtered subspace iteration needs. Two
//! implementations of [`BlockDevice`]: [`gpu::GpuDevice`] (WGSL on wgpu, f32) and
//! [`cpu::CpuDevice`] (the CPU twin of every kernel, same layout and arithmetic order of
//! operations where it matters). The algorithm in `chfsi.rs` is written once against the trait.
//!
//! Layout: a block of m columns is split into panels of `P ≤ 16` columns (on the GPU a
//! multiple of 4: kernels read vec4); a panel is N×P f32, row-major (`[i·P + c]`), so one
//! neighbour lookup of the sparse product reads P contiguous values, and a panel is one
//! storage binding (P is chosen so that N·P·4 bytes fit the adapter's
//! `max_storage_buffer_binding_size`, 128 MiB on lavapipe: 16 columns up to 2 M vertices).

pub mod cpu;
pub mod gpu;

use crate::error::{Error, Result};
use crate::operator::{LaplaceBeltrami, Mass};
use serde::Serialize;

/// Widest panel the kernels handle (their per-column coefficients and Gram tiles are 16 wide).
pub const MAX_PANEL: usize = 16;

/// Per-column coefficients of [`BlockDevice::cheb_step`]: `(α, s, γ, β)` in
/// `out = α (B y − s y) + γ r + β out`.
pub type StepCoef = [f32; 4];

/// Index of a panel owned by a device.
pub type PanelId = usize;

/// The operator `B = M⁻¹L` in the form the kernels read: off-diagonal weights `w_ij = −L_ij`
/// (so `(L x)_i = Σ_j w_ij (x_i − x_j)`), CSR with u32 indices, f32 values, and the lumped
/// mass and its inverse.
#[derive(Clone, Debug)]
pub struct DeviceOperator {
    /// Rows.
    pub n: usize,
    /// Row i's neighbours are `row_ptr[i]..row_ptr[i+1]`.
    pub row_ptr: Vec<u32>,
    /// Neighbour indices.
    pub cols: Vec<u32>,
    /// Edge weights `w_ij`.
    pub weights: Vec<f32>,
    /// Lumped mass `m_i`.
    pub mass: Vec<f32>,
    /// `1 / m_i`.
    pub inv_mass: Vec<f32>,
}

impl DeviceOperator {
    /// Converts an operator; the iterative backends need the lumped mass (diagonal M makes
    /// `M⁻¹L` a sparse product).
    pub fn new(op: &LaplaceBeltrami) -> Result<Self> {
        let Mass::Lumped(m) = &op.mass else {
            return Err(Error::InvalidRequest(
                "the gpu and cpu-iterative backends need the lumped mass (--mass lumped); \
                 use --backend cpu for the FEM mass"
                    .into(),
            ));
        };
        // The kernels use the edge-difference form alone: rows of L must sum to zero (up to
        // what f32 cannot see anyway).
        if let Some((i, d)) =
            op.diagonal_excess.iter().enumerate().find(|&(i, d)| {
                d.abs() > 1e-7 * op.stiffness.get(i, i).abs().max(f64::MIN_POSITIVE)
            })
        {
            return Err(Error::InvalidRequest(format!(
                "the gpu and cpu-iterative backends need a Laplacian whose rows sum to zero \
                 (L·1 = 0), but row {i} sums to {d:e}; pass L without a shift (eigenvalues \
                 of L + εM are those of L plus ε) or use backend cpu"
            )));
        }
        let l = &op.stiffness;
        if l.nnz() > u32::MAX as usize {
            return Err(Error::InvalidRequest(
                "mesh too large for 32-bit indices".into(),
            ));
        }
        let mut row_ptr = Vec::with_capacity(l.n + 1);
        let mut cols = Vec::with_capacity(l.nnz());
        let mut weights = Vec::with_capacity(l.nnz());
        row_ptr.push(0u32);
        for i in 0..l.n {
            for p in l.row_ptr[i]..l.row_ptr[i + 1] {
                let j = l.cols[p] as usize;
                if j != i {
                    cols.push(j as u32);
                    weights.push(-l.vals[p] as f32);
                }
            }
            row_ptr.push(cols.len() as u32);
        }
        Ok(DeviceOperator {
            n: l.n,
            row_ptr,
            cols,
            weights,
            mass: m.iter().map(|&v| v as f32).collect(),
            inv_mass: m.iter().map(|&v| (1.0 / v) as f32).collect(),
        })
    }
}

/// What ran the kernels, for the JSON output.
#[derive(Clone, Debug, Default, Serialize)]
pub struct AdapterInfo {
    /// Adapter (GPU or software rasteriser) name.
    pub name: String,
    /// Graphics API (Vulkan, Metal, Dx12) or "cpu" for the CPU twin.
    pub backend: String,
    /// Driver name and version.
    pub driver: String,
    /// Device type (discrete, integrated, cpu, …).
    pub device_type: String,
}

/// A machine that holds panels and runs the solver's kernels on them. Operations are queued
/// and may run asynchronously; [`BlockDevice::results`] and [`BlockDevice::download`] wait.
pub trait BlockDevice {
    /// Rows of every panel.
    fn n(&self) -> usize;
    /// Columns per panel.
    fn panel_width(&self) -> usize;
    /// A new zeroed panel.
    fn alloc_panel(&mut self) -> Result<PanelId>;
    /// Seeded uniform values in [−1, 1); `first_col` is the panel's first global column.
    fn fill_random(&mut self, out: PanelId, seed: u32, first_col: u32);
    /// `out = α_c (B y − s_c y) + γ_c r + β_c out` per column c (`r` and the old `out` are only
    /// read when `r` is given / `accumulate` is set).
    fn cheb_step(
        &mut self,
        y: PanelId,
        r: Option<PanelId>,
        out: PanelId,
        coef: &[StepCoef],
        accumulate: bool,
    );
    /// `out = β out + x C` with C P×P row-major (`C[c_in·P + c_out]`); β = None overwrites.
    fn combine(&mut self, out: PanelId, x: PanelId, c: &[f32], beta: Option<f32>);
    /// `results[slot + a·P + b] = Σ_i d_i x_ia y_ib`, d = mass (or 1 when `mass` is false).
    fn gram(&mut self, x: PanelId, y: PanelId, mass: bool, slot: usize);
    /// `results[slot + c] = Σ_i (m_i a_ic)²`, `results[slot + P + c] = Σ_i (m_i b_ic)²`.
    fn column_norms(&mut self, a: PanelId, b: PanelId, slot: usize);
    /// Waits for queued work and returns `results[0..len]`.
    fn results(&mut self, len: usize) -> Result<Vec<f32>>;
    /// Waits and copies a panel to the host (N×P row-major).
    fn download(&mut self, panel: PanelId) -> Result<Vec<f32>>;
    /// Copies host data (N×P row-major) into a panel.
    fn upload(&mut self, panel: PanelId, data: &[f32]) -> Result<()>;
    /// Who runs the kernels.
    fn adapter(&self) -> AdapterInfo;
    /// Bytes of device memory held (operator, panels, scratch).
    fn memory_bytes(&self) -> u64;
}

/// The PCG hash behind `fill_random.wgsl`.
pub fn pcg(v: u32) -> u32 {
    let state = v.wrapping_mul(747_796_405).wrapping_add(2_891_336_453);
    let word = ((state >> ((state >> 28) + 4)) ^ state).wrapping_mul(277_803_737);
    (word >> 22) ^ word
}

/// The start value at (row i, global column c) for a seed: same bits on every backend.
pub fn random_value(seed: u32, col: u32, row: u32) -> f32 {
    let h = pcg(row ^ pcg(col ^ pcg(seed)));
    (h >> 8) as f32 * (2.0 / 16_777_216.0) - 1.0
}
