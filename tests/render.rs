//! Pictures, each test on both rasterisers (the CPU one always, the GPU one on lavapipe in
//! CI): known colours where they must be, iso-curves, segment colours, the skeleton overlay,
//! byte-identical output for the same input, the legend's margin.

mod common;

use adf::mesh;
use adf::render::{self, BACKGROUND, BONE, Colouring, Image, RenderOptions, Renderer, View};
use adf::skeleton::{NodeKind, Skeleton, SkeletonBone, SkeletonNode};

/// The CPU rasteriser, and the GPU one where an adapter exists (a loud skip line otherwise,
/// a failure under `ADF_REQUIRE_GPU=1`).
pub fn renderers() -> Vec<(&'static str, Renderer)> {
    let mut r = vec![("cpu", Renderer::cpu())];
    if common::gpu_available() {
        r.push((
            "gpu",
            Renderer::new(render::RendererKind::Gpu, None).expect("GPU renderer"),
        ));
    }
    r
}

fn front() -> View {
    View::Angles {
        azimuth: 0.0,
        elevation: 0.0,
    }
}

fn plain_options() -> RenderOptions {
    RenderOptions {
        width: 200,
        height: 160,
        view: front(),
        isolines: 0,
        lighting: false,
        legend: false,
        ..Default::default()
    }
}

fn close(a: [u8; 4], b: [u8; 3], tol: i32) -> bool {
    (0..3).all(|i| (a[i] as i32 - b[i] as i32).abs() <= tol)
}

fn count(img: &Image, f: impl Fn([u8; 4]) -> bool) -> usize {
    (0..img.height)
        .flat_map(|y| (0..img.width).map(move |x| (x, y)))
        .filter(|&(x, y)| f(img.pixel(x, y)))
        .count()
}

#[test]
fn a_known_field_has_the_expected_colours() {
    for (name, r) in renderers() {
        let s = mesh::icosphere(4);
        // Field = z: the front view (camera on +z) sees z = 1 at the centre, viridis(1) = yellow.
        let z: Vec<f64> = s.positions.iter().map(|p| p[2]).collect();
        let img = r
            .render(&s, &Colouring::Field(z.clone()), None, &plain_options())
            .unwrap();
        let centre = img.pixel(img.width / 2, img.height / 2);
        assert!(
            close(centre, [253, 231, 37], 12),
            "{name}: centre {centre:?}"
        );
        for (x, y) in [
            (0, 0),
            (img.width - 1, 0),
            (0, img.height - 1),
            (img.width - 1, img.height - 1),
        ] {
            assert!(
                close(img.pixel(x, y), BACKGROUND, 0),
                "{name}: corner ({x}, {y})"
            );
        }
        // Seen from the back the centre is z = −1: viridis(0), dark purple.
        let mut back = plain_options();
        back.set_view("back").unwrap();
        let img = r.render(&s, &Colouring::Field(z), None, &back).unwrap();
        let centre = img.pixel(img.width / 2, img.height / 2);
        assert!(
            close(centre, [68, 1, 84], 12),
            "{name}: back centre {centre:?}"
        );
    }
}

#[test]
fn isolines_grow_with_their_number() {
    for (name, r) in renderers() {
        let s = mesh::icosphere(4);
        let y: Vec<f64> = s.positions.iter().map(|p| p[1]).collect();
        let dark = |n: u32| {
            let o = RenderOptions {
                isolines: n,
                ..plain_options()
            };
            let img = r
                .render(&s, &Colouring::Field(y.clone()), None, &o)
                .unwrap();
            count(&img, |p| p[0] < 40 && p[1] < 40 && p[2] < 40)
        };
        let (none, few, many) = (dark(0), dark(5), dark(20));
        assert_eq!(none, 0, "{name}: viridis itself has no near-black");
        assert!(few > 50, "{name}: 5 iso-curves drew {few} pixels");
        assert!(
            many > 2 * few,
            "{name}: 20 iso-curves ({many} px) vs 5 ({few} px)"
        );
    }
}

/// Four quadrants of a sphere by the signs of x and y: all visible from the front.
fn quadrant_labels(s: &adf::mesh::TriMesh) -> Vec<u32> {
    s.faces
        .iter()
        .map(|f| {
            let c = f.iter().fold([0.0; 3], |a, &v| {
                let p = s.positions[v as usize];
                [a[0] + p[0], a[1] + p[1], a[2] + p[2]]
            });
            (c[0] > 0.0) as u32 + 2 * (c[1] > 0.0) as u32
        })
        .collect()
}

#[test]
fn segments_show_one_colour_each() {
    for (name, r) in renderers() {
        let s = mesh::icosphere(4);
        let labels = quadrant_labels(&s);
        let img = r
            .render(&s, &Colouring::Segments(labels), None, &plain_options())
            .unwrap();
        for l in 0..4 {
            let c = adf::output::segment_colour(l);
            assert!(
                count(&img, |p| close(p, c, 1)) > 200,
                "{name}: segment {l} colour visible"
            );
        }
        let c = adf::output::segment_colour(4);
        assert_eq!(
            count(&img, |p| close(p, c, 1)),
            0,
            "{name}: no colour of an absent label"
        );
    }
}

/// A bone through the unit sphere's inside, a joint and a tip at its ends.
fn inner_bone() -> Skeleton {
    Skeleton {
        nodes: vec![
            SkeletonNode {
                id: 0,
                kind: NodeKind::Joint,
                position: [-0.8, 0.0, 0.0],
                vertices: vec![],
            },
            SkeletonNode {
                id: 1,
                kind: NodeKind::Tip,
                position: [0.8, 0.0, 0.0],
                vertices: vec![],
            },
        ],
        bones: vec![SkeletonBone {
            id: 0,
            from: 0,
            to: 1,
            polyline: vec![[-0.8, 0.0, 0.0], [0.0, 0.1, 0.0], [0.8, 0.0, 0.0]],
            vertices: vec![],
            t: 1.0,
        }],
        levels: vec![1.0],
        epsilons: vec![0.0],
    }
}

#[test]
fn the_skeleton_is_drawn_through_the_surface() {
    for (name, r) in renderers() {
        let s = mesh::icosphere(4);
        let skel = inner_bone();
        let o = plain_options();
        let without = r.render(&s, &Colouring::Plain, None, &o).unwrap();
        let with = r.render(&s, &Colouring::Plain, Some(&skel), &o).unwrap();
        assert_eq!(count(&without, |p| close(p, BONE, 2)), 0, "{name}");
        assert!(
            count(&with, |p| close(p, BONE, 2)) > 100,
            "{name}: bone pixels"
        );
        assert!(
            count(&with, |p| close(p, render::JOINT, 2)) > 10,
            "{name}: joint disc pixels"
        );
    }
}

#[test]
fn same_input_same_bytes() {
    for (name, r) in renderers() {
        let s = mesh::icosphere(3);
        let v: Vec<f64> = s.positions.iter().map(|p| p[0] * p[1]).collect();
        let o = RenderOptions::default();
        let a = r
            .render(&s, &Colouring::Signed(v.clone()), None, &o)
            .unwrap();
        let b = r.render(&s, &Colouring::Signed(v), None, &o).unwrap();
        assert_eq!(a, b, "{name}");
        let dir = tempfile::tempdir().unwrap();
        let (pa, pb) = (dir.path().join("a.png"), dir.path().join("b.png"));
        render::write_png(&pa, &a).unwrap();
        render::write_png(&pb, &b).unwrap();
        assert_eq!(std::fs::read(pa).unwrap(), std::fs::read(pb).unwrap());
        // Bad requests are refused clearly.
        let tiny = RenderOptions {
            width: 4,
            ..Default::default()
        };
        assert!(r.render(&s, &Colouring::Plain, None, &tiny).is_err());
    }
    assert!(RenderOptions::default().set_view("sideways").is_err());
    assert!(render::RendererKind::parse("vulkan").is_err());
}

#[test]
fn one_renderer_draws_many_pictures_like_fresh_devices() {
    if !common::gpu_available() {
        return;
    }
    let mesh = adf::mesh::icosphere(3);
    let z: Vec<f64> = mesh.positions.iter().map(|p| p[2]).collect();
    let renderer = Renderer::new(render::RendererKind::Gpu, None).unwrap();
    for (view, colouring) in [
        ("front", render::Colouring::Field(z.clone())),
        ("top", render::Colouring::Signed(z.clone())),
        ("side", render::Colouring::Plain),
    ] {
        let mut o = render::RenderOptions {
            width: 96,
            height: 64,
            renderer: render::RendererKind::Gpu,
            ..Default::default()
        };
        o.set_view(view).unwrap();
        let reused = renderer.render(&mesh, &colouring, None, &o).unwrap();
        let fresh = render::render(&mesh, &colouring, None, &o).unwrap();
        assert_eq!(reused.rgba, fresh.rgba, "{view}");
    }
}

#[test]
fn the_legend_has_its_own_margin_and_none_is_kept_without_one() {
    for (name, r) in renderers() {
        // A long ellipsoid fills the width: with a legend it is framed left of it, not under it.
        let mut e = mesh::icosphere(4);
        e.positions.iter_mut().for_each(|p| p[0] *= 3.0);
        let x: Vec<f64> = e.positions.iter().map(|p| p[0]).collect();
        let o = RenderOptions {
            width: 800,
            height: 600,
            view: front(),
            ..Default::default()
        };
        let field = Colouring::Field(x);
        let img = r.render(&e, &field, None, &o).unwrap();
        let m = render::legend_width(&field, false, &o);
        assert!(m > 40 && m < 400, "{name}: legend width {m}");
        let y = img.height / 2;
        let edge = img.width - m;
        let row_has_mesh = |img: &Image, xs: std::ops::Range<u32>| {
            xs.into_iter()
                .any(|x| !close(img.pixel(x, y), BACKGROUND, 0))
        };
        assert!(
            !row_has_mesh(&img, edge..edge + 10),
            "{name}: nothing drawn where the legend's margin begins"
        );
        assert!(
            row_has_mesh(&img, edge - 120..edge),
            "{name}: the mesh still reaches close to the margin"
        );
        // No legend, no margin: plain grey, or the legend switched off.
        for (c, legend) in [(&Colouring::Plain, true), (&field, false)] {
            let o = RenderOptions {
                legend,
                ..o.clone()
            };
            assert_eq!(render::legend_width(c, false, &o), 0, "{name}");
            let img = r.render(&e, c, None, &o).unwrap();
            assert!(
                row_has_mesh(&img, 800 - 120..800),
                "{name}: the mesh uses the whole width"
            );
        }
    }
}

/// Bounding box (x0, y0, x1, y1) of the pixels `f` picks in columns [from, to).
fn bbox(img: &Image, from: u32, to: u32, f: impl Fn([u8; 4]) -> bool) -> Option<[u32; 4]> {
    let mut b: Option<[u32; 4]> = None;
    for y in 0..img.height {
        for x in from..to {
            if f(img.pixel(x, y)) {
                let v = b.get_or_insert([x, y, x, y]);
                *v = [v[0].min(x), v[1].min(y), v[2].max(x), v[3].max(y)];
            }
        }
    }
    b
}

#[test]
fn the_legend_names_the_field_in_legible_text_with_its_range() {
    let r = Renderer::cpu();
    let mut e = mesh::icosphere(4);
    e.positions.iter_mut().for_each(|p| p[0] *= 2.0);
    let x: Vec<f64> = e.positions.iter().map(|p| p[0]).collect();
    let o = RenderOptions {
        width: 800,
        height: 600,
        view: front(),
        label: Some(render::adf_label(0.5)),
        ..Default::default()
    };
    let field = Colouring::Field(x.clone());
    let a = r.render(&e, &field, None, &o).unwrap();
    let m = render::legend_width(&field, false, &o);
    let legend_x = 800 - m;
    let ink = |p: [u8; 4]| p[0] < 110 && p[1] < 110 && p[2] < 110;
    // The title: a line of dark glyphs at the top of the legend, at least 10 px tall.
    let title = bbox(&a, legend_x, 800, ink).expect("legend ink");
    let title_rows = (0..60)
        .filter(|&y| (legend_x..800).any(|x| ink(a.pixel(x, y))))
        .count();
    assert!(title_rows >= 10, "title {title_rows} px tall: {title:?}");
    // A sheet: two titles and two ranges in the same view: the mesh is drawn alike in both
    // panels (colours relative to each range), the titles and numbers differ.
    let doubled = Colouring::Field(x.iter().map(|v| 2.0 * v).collect());
    let panels = [
        render::Panel {
            colouring: field.clone(),
            label: Some(render::adf_label(0.5)),
        },
        render::Panel {
            colouring: doubled,
            label: Some(render::eigenvector_label(12)),
        },
    ];
    let sheet = r.sheet(&e, &panels, None, &o, 2).unwrap();
    assert_eq!((sheet.width, sheet.height), (1600, 600));
    let m = render::legend_width(&field, false, &o);
    let legend_x = 800 - m;
    let differs = |y0: u32, y1: u32, x0: u32, x1: u32| {
        (y0..y1).any(|y| (x0..x1).any(|x| sheet.pixel(x, y) != sheet.pixel(x + 800, y)))
    };
    assert!(
        !differs(0, 600, 0, legend_x),
        "the mesh alike in both panels"
    );
    assert!(differs(0, 60, legend_x, 800), "the titles differ");
    assert!(differs(60, 600, legend_x, 800), "the numbers differ");
    // Plain grey with a skeleton: a key to the skeleton's colours (and none without one).
    let s = mesh::icosphere(4);
    let skel = inner_bone();
    assert_eq!(render::legend_width(&Colouring::Plain, false, &o), 0);
    let m = render::legend_width(&Colouring::Plain, true, &o);
    assert!(m > 40, "skeleton key width {m}");
    let img = r.render(&s, &Colouring::Plain, Some(&skel), &o).unwrap();
    for c in [BONE, render::JOINT, render::IMPROVEMENT] {
        assert!(
            bbox(&img, 800 - m, 800, |p| close(p, c, 0)).is_some(),
            "key colour {c:?} in the legend"
        );
    }
    // Segments: the count in words and one swatch per segment.
    let s = mesh::icosphere(4);
    let seg = Colouring::Segments(quadrant_labels(&s));
    let img = r.render(&s, &seg, None, &o).unwrap();
    let m = render::legend_width(&seg, false, &o);
    for l in 0..4 {
        let c = adf::output::segment_colour(l);
        let swatch = bbox(&img, 800 - m, 800, |p| close(p, c, 0)).expect("swatch");
        assert!(swatch[2] - swatch[0] >= 10, "swatch {l} {swatch:?}");
    }
}

/// Rotates `p` by the unit quaternion (w, x, y, z).
fn rotate(q: [f64; 4], p: [f64; 3]) -> [f64; 3] {
    let [w, x, y, z] = q;
    let m = [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ];
    [0, 1, 2].map(|i| m[i][0] * p[0] + m[i][1] * p[1] + m[i][2] * p[2])
}

#[test]
fn the_default_view_comes_from_the_shape_not_the_file_axes() {
    // A lopsided egg: longest along x (heavier towards +x), least along z (bulging to +z).
    let mut egg = mesh::icosphere(4);
    for p in &mut egg.positions {
        let [x, y, z] = *p;
        *p = [3.0 * x + 0.8 * y * y, 1.8 * y, 0.9 * z + 0.35 * x * x];
    }
    let field: Vec<f64> = egg.positions.iter().map(|p| p[0] + 0.5 * p[1]).collect();
    let o = RenderOptions {
        width: 240,
        height: 240,
        legend: false,
        ..Default::default()
    };
    let r = Renderer::cpu();
    let reference = r
        .render(&egg, &Colouring::Field(field.clone()), None, &o)
        .unwrap();
    let mesh_px = |p: [u8; 4]| !close(p, BACKGROUND, 0);
    // Up along the largest extent: the silhouette is about 3.8/1.8 times taller than wide
    // (seen along y instead it would be twice as narrow).
    let b = bbox(&reference, 0, 240, mesh_px).unwrap();
    let ratio = (b[3] - b[1]) as f64 / (b[2] - b[0]) as f64;
    assert!((1.5..2.6).contains(&ratio), "aspect {ratio} of {b:?}");
    // A landscape picture puts the largest extent across instead: wider than tall.
    let wide = RenderOptions {
        width: 360,
        height: 240,
        ..o.clone()
    };
    let landscape = r
        .render(&egg, &Colouring::Field(field.clone()), None, &wide)
        .unwrap();
    let b = bbox(&landscape, 0, 360, mesh_px).unwrap();
    let ratio = (b[2] - b[0]) as f64 / (b[3] - b[1]) as f64;
    assert!(
        (1.5..2.6).contains(&ratio),
        "landscape aspect {ratio} of {b:?}"
    );
    for q in [
        [0.8, 0.36, 0.48, 0.0],
        [0.5, -0.5, 0.5, 0.5],
        [0.0, 0.6, 0.0, 0.8],
        [0.27, 0.54, -0.72, 0.36],
    ] {
        let n = q.iter().map(|v: &f64| v * v).sum::<f64>().sqrt();
        let q = q.map(|v| v / n);
        let mut turned = egg.clone();
        for p in &mut turned.positions {
            let r = rotate(q, *p);
            *p = [r[0] + 5.0, r[1] - 2.0, r[2] + 1.0];
        }
        let img = r
            .render(&turned, &Colouring::Field(field.clone()), None, &o)
            .unwrap();
        let diff = img.mean_difference(&reference);
        assert!(diff < 0.5, "rotation {q:?}: mean difference {diff}");
        // Seen in the file's fixed axes the rotated egg looks different.
        let fixed = r
            .render(
                &turned,
                &Colouring::Field(field.clone()),
                None,
                &RenderOptions {
                    view: front(),
                    ..o.clone()
                },
            )
            .unwrap();
        let fixed_diff = fixed.mean_difference(&reference);
        assert!(
            fixed_diff > 5.0,
            "control: a fixed view differs ({fixed_diff})"
        );
    }
}

#[test]
fn a_flat_part_is_seen_face_on() {
    // A thin slab: the camera looks along its thickness, so it shows its full face.
    let mut slab = mesh::icosphere(3);
    for p in &mut slab.positions {
        let [x, y, z] = *p;
        *p = rotate([0.9, 0.3, 0.3, 0.1], [2.0 * x, 1.2 * y, 0.05 * z]);
    }
    let o = RenderOptions {
        width: 200,
        height: 200,
        legend: false,
        lighting: false,
        ..Default::default()
    };
    let img = Renderer::cpu()
        .render(&slab, &Colouring::Plain, None, &o)
        .unwrap();
    let covered = count(&img, |p| !close(p, BACKGROUND, 0)) as f64 / 40_000.0;
    // An ellipse 2 × 1.2 framed by its long side fills about π/4 · 0.6 of the square.
    assert!(covered > 0.3, "covered {covered}");
}

/// Mean per-channel difference, and how many of `mask`'s pixels in `a` have one within a
/// pixel in `b` (both ways, the smaller share).
fn compare(a: &Image, b: &Image, mask: impl Fn([u8; 4]) -> bool) -> (f64, f64, usize) {
    let mean = a.mean_difference(b);
    let near = |img: &Image, x: u32, y: u32| {
        (x.saturating_sub(1)..=(x + 1).min(img.width - 1)).any(|u| {
            (y.saturating_sub(1)..=(y + 1).min(img.height - 1)).any(|v| mask(img.pixel(u, v)))
        })
    };
    let share = |p: &Image, q: &Image| {
        let (mut n, mut hit) = (0usize, 0usize);
        for y in 0..p.height {
            for x in 0..p.width {
                if mask(p.pixel(x, y)) {
                    n += 1;
                    hit += near(q, x, y) as usize;
                }
            }
        }
        (if n == 0 { 1.0 } else { hit as f64 / n as f64 }, n)
    };
    let ((ab, n), (ba, _)) = (share(a, b), share(b, a));
    (mean, ab.min(ba), n)
}

#[test]
fn the_cpu_rasteriser_is_the_gpu_one_twin() {
    if !common::gpu_available() {
        return;
    }
    let gpu = Renderer::new(render::RendererKind::Gpu, None).unwrap();
    let cpu = Renderer::cpu();
    let spot =
        adf::mesh::load(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/spot.obj"))
            .unwrap();
    let wave: Vec<f64> = spot
        .positions
        .iter()
        .map(|p| p[1] + 0.3 * (3.0 * p[0]).sin() + 0.2 * p[2])
        .collect();
    let mut partly_nan = wave.clone();
    partly_nan.iter_mut().take(600).for_each(|v| *v = f64::NAN);
    let sphere = mesh::icosphere(4);
    let xy: Vec<f64> = sphere.positions.iter().map(|p| p[0] * p[1]).collect();
    let mut angled = RenderOptions {
        width: 400,
        height: 300,
        ..Default::default()
    };
    angled.set_view("60,20").unwrap();
    let lit = RenderOptions {
        width: 400,
        height: 300,
        isolines: 12,
        ..Default::default()
    };
    let scenes: Vec<(
        &str,
        &adf::mesh::TriMesh,
        Colouring,
        Option<Skeleton>,
        RenderOptions,
    )> = vec![
        (
            "spot field",
            &spot,
            Colouring::Field(wave.clone()),
            None,
            lit.clone(),
        ),
        (
            "spot NaN faces",
            &spot,
            Colouring::Field(partly_nan),
            None,
            angled.clone(),
        ),
        (
            "sphere signed",
            &sphere,
            Colouring::Signed(xy),
            None,
            angled.clone(),
        ),
        (
            "sphere segments + skeleton",
            &sphere,
            Colouring::Segments(quadrant_labels(&sphere)),
            Some(inner_bone()),
            lit.clone(),
        ),
        (
            "spot plain + skeleton",
            &spot,
            Colouring::Plain,
            Some(inner_bone()),
            angled.clone(),
        ),
    ];
    let dark = |p: [u8; 4]| p[0] < 70 && p[1] < 70 && p[2] < 70;
    let overlay = |p: [u8; 4]| close(p, BONE, 8) || close(p, render::JOINT, 8);
    for (name, mesh, colouring, skel, o) in scenes {
        let a = cpu.render(mesh, &colouring, skel.as_ref(), &o).unwrap();
        let b = gpu.render(mesh, &colouring, skel.as_ref(), &o).unwrap();
        let (mean, curves, n_curves) = compare(&a, &b, dark);
        let (_, marks, n_marks) = compare(&a, &b, overlay);
        eprintln!(
            "{name}: mean |cpu − gpu| {mean:.3}/255; dark pixels {n_curves} ({:.4} matched within a pixel), overlay {n_marks} ({marks:.4})",
            curves
        );
        assert!(mean <= 3.0, "{name}: mean difference {mean}/255");
        assert!(curves >= 0.98, "{name}: iso-curve pixels matched {curves}");
        assert!(marks >= 0.98, "{name}: overlay pixels matched {marks}");
        if skel.is_some() {
            assert!(n_marks > 100, "{name}: the overlay is drawn");
        }
    }
}

/// Length of the edges whose two faces have different labels.
fn boundary_length(m: &adf::mesh::TriMesh, labels: &[u32]) -> f64 {
    let mut faces_of: std::collections::HashMap<(u32, u32), Vec<usize>> = Default::default();
    for (f, t) in m.faces.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            faces_of.entry((a.min(b), a.max(b))).or_default().push(f);
        }
    }
    faces_of
        .iter()
        .filter(|(_, fs)| fs.len() == 2 && labels[fs[0]] != labels[fs[1]])
        .map(|(&(a, b), _)| {
            let (p, q) = (m.positions[a as usize], m.positions[b as usize]);
            (0..3).map(|k| (p[k] - q[k]).powi(2)).sum::<f64>().sqrt()
        })
        .sum()
}

/// Pictures draw a segment boundary along the level set it comes from, not as the staircase
/// of whole faces that one label per face makes: a sphere labelled by the face majority of
/// z > 0.3 has a boundary of mesh edges far longer than the circle z = 0.3; split at the
/// boundary it is as long as the circle (within 3%) and lies within half an edge of it. The
/// split keeps the surface (its area) and both segments.
#[test]
fn segment_boundaries_are_split_along_the_level_set_not_drawn_as_staircases() {
    let s = adf::mesh::icosphere(4);
    let labels: Vec<u32> = s
        .faces
        .iter()
        .map(|t| {
            (t.iter()
                .filter(|&&v| s.positions[v as usize][2] > 0.3)
                .count()
                >= 2) as u32
        })
        .collect();
    let circle = 2.0 * std::f64::consts::PI * (1.0f64 - 0.3 * 0.3).sqrt();
    let staircase = boundary_length(&s, &labels);
    let (split, split_labels) = adf::output::split_at_segment_boundaries(&s, &labels);
    let smooth = boundary_length(&split, &split_labels);
    eprintln!("circle {circle:.3}, face boundary {staircase:.3}, split boundary {smooth:.3}");
    assert!(staircase > 1.15 * circle, "{staircase} vs {circle}");
    assert!((smooth / circle - 1.0).abs() < 0.03, "{smooth} vs {circle}");
    assert!((split.area() / s.area() - 1.0).abs() < 1e-12);
    // And it lies on the level set: its points' mean distance from z = 0.3, against the
    // mesh's edge length.
    let crossing = &split.positions[s.num_vertices()..];
    let off = crossing.iter().map(|p| (p[2] - 0.3).abs()).sum::<f64>() / crossing.len() as f64;
    let edges: Vec<f64> = s
        .faces
        .iter()
        .map(|t| {
            let (p, q) = (s.positions[t[0] as usize], s.positions[t[1] as usize]);
            (0..3).map(|k| (p[k] - q[k]).powi(2)).sum::<f64>().sqrt()
        })
        .collect();
    let edge = edges.iter().sum::<f64>() / edges.len() as f64;
    eprintln!("mean |z - 0.3| {off:.4}, mean edge {edge:.4}");
    assert!(off < 0.5 * edge, "{off} vs {edge}");
    assert_eq!(split_labels.len(), split.num_faces());
    assert!(split_labels.contains(&0) && split_labels.contains(&1));
    // A picture of it: the renderer draws the split mesh.
    let img = Renderer::cpu()
        .render(&s, &Colouring::Segments(labels), None, &plain_options())
        .unwrap();
    assert!(count(&img, |p| p[3] > 0) > 0);
}
