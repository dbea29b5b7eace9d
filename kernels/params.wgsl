// Shared by the compute kernels: prepended to each of them when it is loaded
// (src/eigen/block/gpu.rs `KERNELS`), since WGSL has no #include. One uniform slot per
// dispatch; what count, flags, a0..a3 and coef mean is stated by each kernel.

struct Params {
    n: u32, // rows (vertices)
    p: u32, // panel width, a multiple of 4
    count: u32,
    flags: u32,
    a0: u32,
    a1: u32,
    a2: u32,
    a3: u32,
    coef: array<vec4<f32>, 16>,
}

// This workgroup's index in a dispatch folded into 2-D (≤ 65,535 workgroups per dimension).
fn flat_workgroup(wid: vec3<u32>, nwg: vec3<u32>) -> u32 {
    return wid.y * nwg.x + wid.x;
}

