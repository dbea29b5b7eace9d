// Partial Gram products G = Xᵀ D Y of two panels (N×P, row-major), D = diag(mass) when
// flags bit 0 is set, else I. Workgroup g covers rows [g·R, (g+1)·R) with R = a0 (a multiple
// of 16) and writes its 16×16 tile of partial sums to partials[g·256 ..]; reduce.wgsl then
// sums the tiles (a tree: thread sums over R rows, then over workgroups), so no long f32
// sum runs over all N rows.
// CPU twin: src/eigen/block/cpu.rs `gram`.

struct Params {
    n: u32,
    p: u32,
    count: u32, // number of workgroups (row chunks)
    flags: u32,
    a0: u32,    // rows per workgroup
    a1: u32,
    a2: u32,
    a3: u32,
    coef: array<vec4<f32>, 16>,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> mass: array<f32>;
@group(0) @binding(2) var<storage, read> x: array<f32>;
@group(0) @binding(3) var<storage, read> y: array<f32>;
@group(0) @binding(4) var<storage, read_write> partials: array<f32>;

var<workgroup> xs: array<f32, 256>;
var<workgroup> ys: array<f32, 256>;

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
    let a = lid / 16u;
    let b = lid % 16u;
    let first = g * params.a0;
    let last = min(first + params.a0, params.n);
    var acc = 0.0;
    for (var base = first; base < last; base = base + 16u) {
        // Thread (a, b) stages row base + a, column b of both panels.
        let row = base + a;
        var xv = 0.0;
        var yv = 0.0;
        if (row < last && b < p) {
            xv = x[row * p + b];
            yv = y[row * p + b];
            if ((params.flags & 1u) != 0u) {
                xv = xv * mass[row];
            }
        }
        xs[lid] = xv;
        ys[lid] = yv;
        workgroupBarrier();
        for (var r = 0u; r < 16u; r = r + 1u) {
            acc = acc + xs[r * 16u + a] * ys[r * 16u + b];
        }
        workgroupBarrier();
    }
    partials[g * 256u + lid] = acc;
}
