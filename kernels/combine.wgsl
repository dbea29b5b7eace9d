// out = β·out + X·C for panels out, X (N×P, row-major, P a multiple of 4) and a P×P matrix C
// (row-major, C[c_in·P + c_out]) taken from the small-matrix arena at float offset a0 (a
// multiple of 4). Block rotations (Rayleigh–Ritz), orthonormalisation and projections are
// sums of these. One invocation per (row, 4 output columns).
// CPU twin: src/eigen/block/cpu.rs `combine`.

// Params (params.wgsl): count = rows · P/4; flags bit 1: add β·out; coef[0].w = β.

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> x: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> small: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> out: array<vec4<f32>>;

@compute @workgroup_size(256)
fn main(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let t = (flat_workgroup(wid, nwg)) * 256u + lid;
    if (t >= params.count) {
        return;
    }
    let q4 = params.p / 4u;
    let i = t / q4;
    let o = t % q4;
    let base = params.a0 / 4u;
    var acc = vec4<f32>(0.0);
    for (var qi = 0u; qi < q4; qi = qi + 1u) {
        let xv = x[i * q4 + qi];
        let c0 = base + (4u * qi) * q4 + o;
        acc = acc + xv.x * small[c0] + xv.y * small[c0 + q4] + xv.z * small[c0 + 2u * q4]
            + xv.w * small[c0 + 3u * q4];
    }
    if ((params.flags & 2u) != 0u) {
        acc = acc + params.coef[0].w * out[t];
    }
    out[t] = acc;
}
