// Partial sums, per column c of two panels a and b (N×P, row-major, P a multiple of 4), of
// Σ_i (m_i a_ic)² and Σ_i (m_i b_ic)²: with a = B u − θ u and b = u these give the relative
// residual ‖Lu − θMu‖ / (θ‖Mu‖). Workgroup g covers rows [g·R, (g+1)·R), R = a0, as 64 row
// lanes × 4 column quads; lanes are summed in workgroup memory and the two P-vectors go to
// partials[g·256 + c] and partials[g·256 + 16 + c], laid out like rows 0 and 1 of a Gram tile
// so that reduce.wgsl serves both.
// CPU twin: src/eigen/block/cpu.rs `column_norms`.

// Params (params.wgsl): count = number of workgroups, a0 = rows per workgroup.

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> mass: array<f32>;
@group(0) @binding(2) var<storage, read> a: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> b: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read_write> partials: array<f32>;

var<workgroup> sa: array<vec4<f32>, 256>;
var<workgroup> sb: array<vec4<f32>, 256>;

@compute @workgroup_size(256)
fn main(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let g = flat_workgroup(wid, nwg);
    if (g >= params.count) {
        return;
    }
    let q4 = params.p / 4u;
    let lane = lid / 4u;
    let q = lid % 4u;
    let first = g * params.a0;
    let last = min(first + params.a0, params.n);
    var acc_a = vec4<f32>(0.0);
    var acc_b = vec4<f32>(0.0);
    if (q < q4) {
        for (var row = first + lane; row < last; row = row + 64u) {
            let m = mass[row];
            let va = m * a[row * q4 + q];
            let vb = m * b[row * q4 + q];
            acc_a = acc_a + va * va;
            acc_b = acc_b + vb * vb;
        }
    }
    sa[lid] = acc_a;
    sb[lid] = acc_b;
    workgroupBarrier();
    for (var half = 32u; half > 0u; half = half / 2u) {
        if (lane < half) {
            sa[lid] = sa[lid] + sa[lid + half * 4u];
            sb[lid] = sb[lid] + sb[lid + half * 4u];
        }
        workgroupBarrier();
    }
    if (lane == 0u && q < q4) {
        for (var c = 0u; c < 4u; c = c + 1u) {
            partials[g * 256u + 4u * q + c] = sa[q][c];
            partials[g * 256u + 16u + 4u * q + c] = sb[q][c];
        }
    }
}
