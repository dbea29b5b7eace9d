// Skeleton overlay: flat-coloured triangles already expanded in screen space on the CPU
// (thick bone polylines, joint discs), drawn after the mesh without depth test so the
// skeleton shows through the surface.

struct VertexIn {
    @location(0) clip: vec4<f32>,
    @location(1) colour: vec4<f32>,
}

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) colour: vec4<f32>,
}

@vertex
fn vs_main(v: VertexIn) -> VertexOut {
    var o: VertexOut;
    o.clip = v.clip;
    o.colour = v.colour;
    return o;
}

@fragment
fn fs_main(i: VertexOut) -> @location(0) vec4<f32> {
    return i.colour;
}
