//! Pictures (on lavapipe in CI): known colours where they must be, iso-curves, segment
//! colours, the skeleton overlay, and byte-identical output for the same input.

mod common;

use adf::mesh;
use adf::render::{self, BACKGROUND, BONE, Colouring, Image, RenderOptions};
use adf::skeleton::{NodeKind, Skeleton, SkeletonBone, SkeletonNode};

fn plain_options() -> RenderOptions {
    RenderOptions {
        width: 200,
        height: 160,
        elevation: 0.0,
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
    if !common::gpu_available() {
        return;
    }
    let s = mesh::icosphere(4);
    // Field = z: the front view (camera on +z) sees z = 1 at the centre, viridis(1) = yellow.
    let z: Vec<f64> = s.positions.iter().map(|p| p[2]).collect();
    let img = render::render(&s, &Colouring::Field(z.clone()), None, &plain_options()).unwrap();
    let centre = img.pixel(img.width / 2, img.height / 2);
    assert!(close(centre, [253, 231, 37], 12), "centre {centre:?}");
    for (x, y) in [
        (0, 0),
        (img.width - 1, 0),
        (0, img.height - 1),
        (img.width - 1, img.height - 1),
    ] {
        assert!(close(img.pixel(x, y), BACKGROUND, 0), "corner ({x}, {y})");
    }
    // Seen from the back the centre is z = −1: viridis(0), dark purple.
    let mut back = plain_options();
    back.set_view("back").unwrap();
    let img = render::render(&s, &Colouring::Field(z), None, &back).unwrap();
    let centre = img.pixel(img.width / 2, img.height / 2);
    assert!(close(centre, [68, 1, 84], 12), "back centre {centre:?}");
}

#[test]
fn isolines_grow_with_their_number() {
    if !common::gpu_available() {
        return;
    }
    let s = mesh::icosphere(4);
    let y: Vec<f64> = s.positions.iter().map(|p| p[1]).collect();
    let dark = |n: u32| {
        let o = RenderOptions {
            isolines: n,
            ..plain_options()
        };
        let img = render::render(&s, &Colouring::Field(y.clone()), None, &o).unwrap();
        count(&img, |p| p[0] < 40 && p[1] < 40 && p[2] < 40)
    };
    let (none, few, many) = (dark(0), dark(5), dark(20));
    assert_eq!(none, 0, "viridis itself has no near-black");
    assert!(few > 50, "5 iso-curves drew {few} pixels");
    assert!(many > 2 * few, "20 iso-curves ({many} px) vs 5 ({few} px)");
}

#[test]
fn segments_show_one_colour_each() {
    if !common::gpu_available() {
        return;
    }
    let s = mesh::icosphere(4);
    // Four quadrants by the signs of x and y: all visible from the front.
    let labels: Vec<u32> = s
        .faces
        .iter()
        .map(|f| {
            let c = f.iter().fold([0.0; 3], |a, &v| {
                let p = s.positions[v as usize];
                [a[0] + p[0], a[1] + p[1], a[2] + p[2]]
            });
            (c[0] > 0.0) as u32 + 2 * (c[1] > 0.0) as u32
        })
        .collect();
    let img = render::render(&s, &Colouring::Segments(labels), None, &plain_options()).unwrap();
    for l in 0..4 {
        let c = adf::output::segment_colour(l);
        assert!(
            count(&img, |p| close(p, c, 1)) > 200,
            "segment {l} colour visible"
        );
    }
    let c = adf::output::segment_colour(4);
    assert_eq!(
        count(&img, |p| close(p, c, 1)),
        0,
        "no colour of an absent label"
    );
}

#[test]
fn the_skeleton_is_drawn_through_the_surface() {
    if !common::gpu_available() {
        return;
    }
    let s = mesh::icosphere(4);
    // A bone through the sphere's inside, hidden by the surface if depth-tested.
    let skel = Skeleton {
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
    };
    let o = plain_options();
    let without = render::render(&s, &Colouring::Plain, None, &o).unwrap();
    let with = render::render(&s, &Colouring::Plain, Some(&skel), &o).unwrap();
    assert_eq!(count(&without, |p| close(p, BONE, 2)), 0);
    assert!(count(&with, |p| close(p, BONE, 2)) > 100, "bone pixels");
    assert!(
        count(&with, |p| close(p, render::JOINT, 2)) > 10,
        "joint disc pixels"
    );
}

#[test]
fn same_input_same_bytes() {
    if !common::gpu_available() {
        return;
    }
    let s = mesh::icosphere(3);
    let v: Vec<f64> = s.positions.iter().map(|p| p[0] * p[1]).collect();
    let o = RenderOptions::default();
    let a = render::render(&s, &Colouring::Signed(v.clone()), None, &o).unwrap();
    let b = render::render(&s, &Colouring::Signed(v), None, &o).unwrap();
    assert_eq!(a, b);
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
    assert!(render::render(&s, &Colouring::Plain, None, &tiny).is_err());
    assert!(RenderOptions::default().set_view("sideways").is_err());
}

#[test]
fn one_renderer_draws_many_pictures_like_fresh_devices() {
    if !common::gpu_available() {
        return;
    }
    let mesh = adf::mesh::icosphere(3);
    let z: Vec<f64> = mesh.positions.iter().map(|p| p[2]).collect();
    let renderer = render::Renderer::new(None).unwrap();
    for (view, colouring) in [
        ("front", render::Colouring::Field(z.clone())),
        ("top", render::Colouring::Signed(z.clone())),
        ("side", render::Colouring::Plain),
    ] {
        let mut o = render::RenderOptions {
            width: 96,
            height: 64,
            ..Default::default()
        };
        o.set_view(view).unwrap();
        let reused = renderer.render(&mesh, &colouring, None, &o).unwrap();
        let fresh = render::render(&mesh, &colouring, None, &o).unwrap();
        assert_eq!(reused.rgba, fresh.rgba, "{view}");
    }
}

#[test]
fn the_legend_has_its_own_margin() {
    if !common::gpu_available() {
        return;
    }
    // A long ellipsoid fills the width: with a legend it is framed left of it, not under it.
    let mut e = mesh::icosphere(4);
    e.positions.iter_mut().for_each(|p| p[0] *= 3.0);
    let x: Vec<f64> = e.positions.iter().map(|p| p[0]).collect();
    let o = RenderOptions {
        width: 800,
        height: 600,
        elevation: 0.0,
        ..Default::default()
    };
    let img = render::render(&e, &Colouring::Field(x), None, &o).unwrap();
    let m = render::legend_width(800, 600);
    let y = img.height / 2;
    let edge = img.width - m;
    assert!(
        (edge..edge + 20).all(|x| close(img.pixel(x, y), BACKGROUND, 0)),
        "nothing drawn where the legend's margin begins"
    );
    assert!(
        (edge - 120..edge).any(|x| !close(img.pixel(x, y), BACKGROUND, 0)),
        "the mesh still reaches close to the margin"
    );
}
