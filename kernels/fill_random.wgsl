// Seeded uniform values in [−1, 1) for a panel (N×P, row-major): a PCG hash of
// (seed, global column a1 + c, row), so any backend and any panel split gives the same
// start block. CPU twin: src/eigen/block/cpu.rs `random_value`.

// Params (params.wgsl): a0 = seed, a1 = global index of the panel's first column.

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read_write> out: array<f32>;

fn pcg(v: u32) -> u32 {
    let state = v * 747796405u + 2891336453u;
    let word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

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
    let i = t / params.p;
    let c = t % params.p;
    let h = pcg(i ^ pcg((params.a1 + c) ^ pcg(params.a0)));
    out[t] = f32(h >> 8u) * (2.0 / 16777216.0) - 1.0;
}
