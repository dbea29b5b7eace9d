// out = β·out + X·C for panels out, X (N×P, row-major) and a P×P matrix C (row-major,
// C[c_in·P + c_out]) taken from the small-matrix arena at float offset a0. Block rotations
// (Rayleigh–Ritz), orthonormalisation and projections are sums of these.
// CPU twin: src/eigen/block/cpu.rs `combine`.

struct Params {
    n: u32,
    p: u32,
    count: u32,
    flags: u32, // bit 1: add β·out
    a0: u32,
    a1: u32,
    a2: u32,
    a3: u32,
    coef: array<vec4<f32>, 16>, // coef[0].w = β
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read> small: array<f32>;
@group(0) @binding(3) var<storage, read_write> out: array<f32>;

@compute @workgroup_size(256)
fn main(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let t = (wid.y * nwg.x + wid.x) * 256u + lid;
    if (t >= params.count) {
        return;
    }
    let p = params.p;
    let i = t / p;
    let o = t % p;
    let row = i * p;
    var acc = 0.0;
    for (var c = 0u; c < p; c = c + 1u) {
        acc = acc + x[row + c] * small[params.a0 + c * p + o];
    }
    if ((params.flags & 2u) != 0u) {
        acc = acc + params.coef[0].w * out[t];
    }
    out[t] = acc;
}
