// Partial sums, per column c of two panels a and b (N×P, row-major), of Σ_i (m_i a_ic)² and
// Σ_i (m_i b_ic)²: with a = B u − θ u and b = u these give the relative residual
// ‖Lu − θMu‖ / (θ‖Mu‖). Workgroup g covers rows [g·R, (g+1)·R), R = a0; its 16 row lanes are
// summed in workgroup memory and the two 16-vectors go to partials[g·256 + {0, 16}..],
// laid out like a Gram tile (rows 0 and 1) so reduce.wgsl serves both.
// CPU twin: src/eigen/block/cpu.rs `column_norms`.

struct Params {
    n: u32,
    p: u32,
    count: u32, // number of workgroups
    flags: u32,
    a0: u32,    // rows per workgroup
    a1: u32,
    a2: u32,
    a3: u32,
    coef: array<vec4<f32>, 16>,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> mass: array<f32>;
@group(0) @binding(2) var<storage, read> a: array<f32>;
@group(0) @binding(3) var<storage, read> b: array<f32>;
@group(0) @binding(4) var<storage, read_write> partials: array<f32>;

var<workgroup> sa: array<f32, 256>;
var<workgroup> sb: array<f32, 256>;

@compute @workgroup_size(256)
fn main(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let g = wid.y * nwg.x + wid.x;
    if (g >= params.count) {
        return;
    }
    let p = params.p;
    let lane = lid / 16u;
    let c = lid % 16u;
    let first = g * params.a0;
    let last = min(first + params.a0, params.n);
    var acc_a = 0.0;
    var acc_b = 0.0;
    if (c < p) {
        for (var row = first + lane; row < last; row = row + 16u) {
            let m = mass[row];
            let va = m * a[row * p + c];
            let vb = m * b[row * p + c];
            acc_a = acc_a + va * va;
            acc_b = acc_b + vb * vb;
        }
    }
    sa[lid] = acc_a;
    sb[lid] = acc_b;
    workgroupBarrier();
    for (var half = 8u; half > 0u; half = half / 2u) {
        if (lane < half) {
            sa[lid] = sa[lid] + sa[lid + half * 16u];
            sb[lid] = sb[lid] + sb[lid + half * 16u];
        }
        workgroupBarrier();
    }
    if (lane == 0u) {
        partials[g * 256u + c] = sa[c];
        partials[g * 256u + 16u + c] = sb[c];
    }
}
