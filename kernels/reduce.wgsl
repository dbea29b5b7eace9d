// Sums the 16×16 partial tiles written by gram.wgsl / column_norms.wgsl over `groups`
// workgroups: results[a1 + r·P + c] = Σ_g partials[g·256 + r·16 + c] for r < a2 rows and
// c < P. Each thread adds one entry over the groups in blocks of 64 (block sums added
// afterwards), so the f32 error grows with 64 + groups/64 terms, not with N rows.
// CPU twin: src/eigen/block/cpu.rs (the Gram and norm twins sum in f64).

// Params (params.wgsl): count = entries = a2 · P, a0 = groups, a1 = offset in results,
// a2 = rows of the tile used (P for Gram, 2 for norms).

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> partials: array<f32>;
@group(0) @binding(2) var<storage, read_write> results: array<f32>;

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
    let p = params.p;
    let entry = (t / p) * 16u + t % p;
    let groups = params.a0;
    var total = 0.0;
    var block_start = 0u;
    while (block_start < groups) {
        let block_end = min(block_start + 64u, groups);
        var s = 0.0;
        for (var g = block_start; g < block_end; g = g + 1u) {
            s = s + partials[g * 256u + entry];
        }
        total = total + s;
        block_start = block_end;
    }
    results[params.a1 + t] = total;
}
