// Shaded mesh for headless pictures: smooth per-vertex values mapped through a perceptual
// colour map (viridis for the ADF, blue–white–red for eigenvectors) or flat per-face
// colours (segments), Lambert + Blinn–Phong from a head light, and iso-curves drawn from the
// interpolated value with screen-space derivatives (constant width in pixels).

struct Scene {
    view_proj: mat4x4<f32>,
    eye: vec4<f32>,
    // x: colour mode (0 viridis, 1 diverging, 2 flat colour), y: iso-curves count,
    // z: lighting on (1) / off (0), w: unused.
    mode: vec4<f32>,
}

@group(0) @binding(0) var<uniform> scene: Scene;

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) value: f32,
    @location(3) colour: vec4<f32>,
}

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) value: f32,
    @location(3) colour: vec4<f32>,
}

@vertex
fn vs_main(v: VertexIn) -> VertexOut {
    var o: VertexOut;
    o.clip = scene.view_proj * vec4<f32>(v.position, 1.0);
    o.world = v.position;
    o.normal = v.normal;
    o.value = v.value;
    o.colour = v.colour;
    return o;
}

// Polynomial fit of matplotlib's viridis (t in [0, 1]).
fn viridis(t: f32) -> vec3<f32> {
    let c0 = vec3<f32>(0.2777273272, 0.0054073445, 0.3340998053);
    let c1 = vec3<f32>(0.1050930431, 1.4046134858, 1.3845901617);
    let c2 = vec3<f32>(-0.3308618287, 0.2148475595, 0.0950952419);
    let c3 = vec3<f32>(-4.6342304986, -5.7991007000, -19.3324409563);
    let c4 = vec3<f32>(6.2282699364, 14.1799333668, 56.6905526007);
    let c5 = vec3<f32>(4.7763848075, -13.7451453767, -65.3530326334);
    let c6 = vec3<f32>(-5.4354558568, 4.6458521283, 26.3124352495);
    return c0 + t * (c1 + t * (c2 + t * (c3 + t * (c4 + t * (c5 + t * c6)))));
}

// Blue – white – red, white at 0.5.
fn diverging(t: f32) -> vec3<f32> {
    let blue = vec3<f32>(0.230, 0.299, 0.754);
    let white = vec3<f32>(0.865, 0.865, 0.865);
    let red = vec3<f32>(0.706, 0.016, 0.150);
    if (t < 0.5) {
        return mix(blue, white, t * 2.0);
    }
    return mix(white, red, (t - 0.5) * 2.0);
}

@fragment
fn fs_main(i: VertexOut, @builtin(front_facing) front: bool) -> @location(0) vec4<f32> {
    let t = clamp(i.value, 0.0, 1.0);
    // Derivatives are taken before any branch (uniform control flow).
    let lines = scene.mode.y;
    let d = i.value * lines;
    let width = max(fwidth(d), 1e-6);
    var base: vec3<f32>;
    if (scene.mode.x < 0.5) {
        base = viridis(t);
    } else if (scene.mode.x < 1.5) {
        base = diverging(t);
    } else {
        base = i.colour.rgb;
    }
    // Alpha 0 marks faces without values (NaN: a component left out): flat grey, no curves.
    let no_value = scene.mode.x < 1.5 && i.colour.a < 0.5;
    if (no_value) {
        base = i.colour.rgb;
    }
    var n = normalize(i.normal);
    if (!front) {
        n = -n;
    }
    let to_eye = normalize(scene.eye.xyz - i.world);
    var colour = base;
    if (scene.mode.z > 0.5) {
        let diffuse = max(dot(n, to_eye), 0.0);
        let h = to_eye; // head light: half vector = view vector
        let specular = pow(max(dot(n, h), 0.0), 48.0) * 0.25;
        colour = base * (0.25 + 0.75 * diffuse) + vec3<f32>(specular);
    }
    if (lines > 0.5 && scene.mode.x < 1.5 && !no_value) {
        let f = fract(d);
        let dist = min(f, 1.0 - f) / width;
        let ink = 1.0 - clamp(dist - 0.6, 0.0, 1.0);
        colour = mix(colour, vec3<f32>(0.08, 0.08, 0.08), ink * 0.85);
    }
    return vec4<f32>(colour, 1.0);
}
