// One three-term step of a polynomial in B = M⁻¹L on a panel of columns (N×P, row-major,
// P a multiple of 4, read as P/4 vec4 per row):
//   out[i,c] = α_c ((B y)[i,c] − s_c y[i,c]) + γ_c r[i,c] + β_c out[i,c]
// with (B y)_i = (1/m_i) Σ_j w_ij (y_i − y_j): the edge-difference form, so constants stay
// exactly in the null space and f32 rounding stays relative to the (small) differences.
// Used for Chebyshev filter steps (γ = 0), plain products (α = 1, s = β = γ = 0), residuals
// (s = θ) and the refinement recurrence (γ ≠ 0). One invocation per (row, 4 columns).
// CPU twin: src/eigen/block/cpu.rs `cheb_step_rows`.

// Params (params.wgsl): count = rows · P/4; flags bit 0: add γ·r, bit 1: add β·out;
// coef[q] = α, coef[4 + q] = s, coef[8 + q] = γ, coef[12 + q] = β for columns 4q..4q+3.

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> row_ptr: array<u32>;
@group(0) @binding(2) var<storage, read> cols: array<u32>;
@group(0) @binding(3) var<storage, read> weights: array<f32>;
@group(0) @binding(4) var<storage, read> inv_mass: array<f32>;
@group(0) @binding(5) var<storage, read> y: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read> r: array<vec4<f32>>;
@group(0) @binding(7) var<storage, read_write> out: array<vec4<f32>>;

@compute @workgroup_size(256)
fn main(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    // Dispatches wider than 65,535 workgroups fold into y.
    let t = (flat_workgroup(wid, nwg)) * 256u + lid;
    if (t >= params.count) {
        return;
    }
    let q4 = params.p / 4u;
    let i = t / q4;
    let q = t % q4;
    let yi = y[t];
    var acc = vec4<f32>(0.0);
    let end = row_ptr[i + 1u];
    for (var e = row_ptr[i]; e < end; e = e + 1u) {
        acc = acc + weights[e] * (yi - y[cols[e] * q4 + q]);
    }
    var v = params.coef[q] * (acc * inv_mass[i] - params.coef[4u + q] * yi);
    if ((params.flags & 1u) != 0u) {
        v = v + params.coef[8u + q] * r[t];
    }
    if ((params.flags & 2u) != 0u) {
        v = v + params.coef[12u + q] * out[t];
    }
    out[t] = v;
}
