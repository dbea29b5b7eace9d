// Partial Gram products G = Xᵀ D Y of two panels (N×P, row-major, P a multiple of 4),
// D = diag(mass) when flags bit 0 is set, else I. Workgroup g covers rows [g·R, (g+1)·R),
// R = a0; its 256 invocations are 16 row lanes × 16 sub-tiles of 4×4 (vec4 outer products,
// no staging barriers); the lanes are summed in workgroup memory and the 16×16 tile of
// partial sums goes to partials[g·256 ..] (row a·16 + b). reduce.wgsl then sums the tiles
// over workgroups, so no long f32 sum runs over all N rows.
// CPU twin: src/eigen/block/cpu.rs `gram`.

// Params (params.wgsl): count = number of workgroups (row chunks), a0 = rows per workgroup.

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> mass: array<f32>;
@group(0) @binding(2) var<storage, read> x: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> y: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read_write> partials: array<f32>;

var<workgroup> lanes: array<mat4x4<f32>, 256>;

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
    let lane = lid / 16u;
    let sub = lid % 16u;
    let qa = sub / 4u;
    let qb = sub % 4u;
    let first = g * params.a0;
    let last = min(first + params.a0, params.n);
    var acc = mat4x4<f32>(vec4<f32>(0.0), vec4<f32>(0.0), vec4<f32>(0.0), vec4<f32>(0.0));
    if (qa < q4 && qb < q4) {
        let use_mass = (params.flags & 1u) != 0u;
        for (var row = first + lane; row < last; row = row + 16u) {
            var xv = x[row * q4 + qa];
            if (use_mass) {
                xv = xv * mass[row];
            }
            let yv = y[row * q4 + qb];
            // Column j of acc holds x · y_j: acc[j][i] = Σ x_i y_j.
            acc = acc + mat4x4<f32>(xv * yv.x, xv * yv.y, xv * yv.z, xv * yv.w);
        }
    }
    lanes[lid] = acc;
    workgroupBarrier();
    for (var half = 8u; half > 0u; half = half / 2u) {
        if (lane < half) {
            lanes[lid] = lanes[lid] + lanes[lid + half * 16u];
        }
        workgroupBarrier();
    }
    if (lane == 0u) {
        let tile = lanes[sub];
        for (var j = 0u; j < 4u; j = j + 1u) {
            for (var i = 0u; i < 4u; i = i + 1u) {
                partials[g * 256u + (4u * qa + i) * 16u + 4u * qb + j] = tile[j][i];
            }
        }
    }
}
