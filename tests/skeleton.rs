//! Skeletons and segmentations (paper §5): tips for protrusions, one bone for an ellipsoid,
//! loops kept on surfaces with handles, the hierarchy never losing coarse nodes, pose
//! consistency on the lion, and the benchmark metrics.

mod common;

use adf::eigen::Backend;
use adf::evaluate::compare;
use adf::mesh::{self, TriMesh};
use adf::progress::Progress;
use adf::skeleton::{self, Analysis, LimbEnds, NodeKind, SkeletonOptions};

fn analyse(mesh: &TriMesh, options: &SkeletonOptions) -> Analysis {
    let (_, a) = skeleton::skeletonize_mesh(
        mesh,
        options,
        Backend::Cpu,
        &Default::default(),
        &Progress::hidden(),
    )
    .unwrap();
    // Invariants of every result: labels cover every face, segments are contiguous, bones
    // join existing nodes, polylines start and end at their nodes.
    assert_eq!(a.face_labels.len(), mesh.num_faces());
    let mut used = vec![false; a.segments];
    for &l in &a.face_labels {
        used[l as usize] = true;
    }
    assert!(used.iter().all(|&u| u), "every segment label is used");
    let s = &a.skeleton;
    for b in &s.bones {
        assert!(b.from < s.nodes.len() && b.to < s.nodes.len());
        assert_eq!(b.polyline.first(), Some(&s.nodes[b.from].position));
        assert_eq!(b.polyline.last(), Some(&s.nodes[b.to].position));
    }
    a
}

/// A unit sphere with Gaussian bumps along the given unit directions.
fn bumpy(directions: &[[f64; 3]]) -> TriMesh {
    let mut s = mesh::icosphere(5);
    for p in &mut s.positions {
        let r = 1.0
            + directions
                .iter()
                .map(|d| 1.2 * ((p[0] * d[0] + p[1] * d[1] + p[2] * d[2] - 1.0) * 12.0).exp())
                .sum::<f64>();
        *p = [p[0] * r, p[1] * r, p[2] * r];
    }
    s
}

#[test]
fn an_ellipsoid_is_one_bone() {
    let mut e = mesh::icosphere(4);
    for p in &mut e.positions {
        p[0] *= 2.5;
    }
    let a = analyse(&e, &SkeletonOptions::default());
    let s = &a.skeleton;
    assert_eq!(
        s.bones.len(),
        1,
        "{:?}",
        s.nodes.iter().map(|n| n.kind).collect::<Vec<_>>()
    );
    assert_eq!(s.count(NodeKind::Tip), 2);
    // The bone runs along the long axis from one end to the other.
    let b = &s.bones[0];
    let (p, q) = (b.polyline[0], *b.polyline.last().unwrap());
    assert!(
        (p[0] - q[0]).abs() > 4.0,
        "tips at both ends of the long axis"
    );
}

#[test]
fn n_protrusions_give_n_tips() {
    let s = 1.0 / 3f64.sqrt();
    for dirs in [
        vec![[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
        vec![
            [1.0, 0.0, 0.0],
            [-1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, -1.0, 0.0],
            [0.0, 0.0, 1.0],
        ],
        vec![[s, s, s], [-s, -s, s], [s, -s, -s], [-s, s, -s]],
    ] {
        let a = analyse(&bumpy(&dirs), &SkeletonOptions::default());
        let tips = a.skeleton.count(NodeKind::Tip);
        assert_eq!(tips, dirs.len(), "{} bumps", dirs.len());
        assert_eq!(a.skeleton.loops(), 0);
    }
}

#[test]
fn skeletons_keep_the_surfaces_loops() {
    let torus = mesh::torus(1.0, 0.35, 60, 20);
    assert_eq!(
        analyse(&torus, &SkeletonOptions::default())
            .skeleton
            .loops(),
        1
    );
    // Princeton benchmark models with 1, 2, 3 and 5 handles.
    for id in [101, 364, 102, 361] {
        let m = mesh::load(common::shared().join(format!("psb/off/{id}.off"))).unwrap();
        let genus = m.report().genus.unwrap() as usize;
        let a = analyse(&m, &SkeletonOptions::default());
        assert_eq!(a.skeleton.loops(), genus, "PSB {id}");
    }
}

#[test]
fn refinement_never_loses_a_coarse_node() {
    for m in [
        mesh::load(common::shared_mesh("shapes/armadillo.obj")).unwrap(),
        mesh::load(common::shared_mesh("shapes/hand.obj")).unwrap(),
        bumpy(&[
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
            [0.0, 0.0, -1.0],
        ]),
    ] {
        for limb_ends in [LimbEnds::Paper, LimbEnds::Tip] {
            let with_levels = |levels| {
                let options = SkeletonOptions {
                    levels,
                    limb_ends,
                    ..Default::default()
                };
                analyse(&m, &options)
            };
            let (coarse, fine) = (with_levels(1), with_levels(4));
            assert!(fine.skeleton.bones.len() >= coarse.skeleton.bones.len());
            for n in &coarse.skeleton.nodes {
                let survives = fine
                    .skeleton
                    .nodes
                    .iter()
                    .any(|f| f.vertices.iter().any(|v| n.vertices.contains(v)))
                    || ((n.kind == NodeKind::Joint || limb_ends == LimbEnds::Tip)
                        && fine
                            .skeleton
                            .bones
                            .iter()
                            .any(|b| b.vertices.iter().any(|v| n.vertices.contains(v))));
                assert!(
                    survives,
                    "{}: coarse {:?} node {} lost",
                    m.name, n.kind, n.id
                );
            }
            // Tips stay tips (§5.4). A limb end tipped at a coarse level may instead be refined
            // into a joint with finer bones (a hand into fingers): it lies in those, as above.
            if limb_ends == LimbEnds::Tip {
                continue;
            }
            for n in coarse
                .skeleton
                .nodes
                .iter()
                .filter(|n| n.kind == NodeKind::Tip)
            {
                assert!(
                    fine.skeleton
                        .nodes
                        .iter()
                        .any(|f| f.kind == NodeKind::Tip && f.vertices == n.vertices),
                    "{}: tip at vertex {:?} lost",
                    m.name,
                    n.vertices
                );
            }
        }
    }
}

/// The parts of a reference segmentation that hold each tip of a skeleton, sorted: which
/// limb ends are tips (vertex i of every pose is vertex i of the reference).
fn tip_parts(a: &Analysis, vertex_part: &[u32]) -> Vec<u32> {
    let mut parts: Vec<u32> = a
        .skeleton
        .nodes
        .iter()
        .filter(|n| n.kind == NodeKind::Tip)
        .map(|n| vertex_part[n.vertices[0] as usize])
        .collect();
    parts.sort();
    parts
}

/// Skeleton shape of every pose: (nodes, bones, tips), and which parts hold the tips.
fn pose_structures(
    poses: &[TriMesh],
    reference: &TriMesh,
) -> Vec<((usize, usize, usize), Vec<u32>)> {
    let r = analyse(reference, &SkeletonOptions::default());
    let mut vertex_part = vec![0u32; reference.num_vertices()];
    for (f, face) in reference.faces.iter().enumerate() {
        for &v in face {
            vertex_part[v as usize] = r.face_labels[f];
        }
    }
    poses
        .iter()
        .map(|m| {
            let a = analyse(m, &SkeletonOptions::default());
            let s = &a.skeleton;
            assert_eq!(s.loops(), 0, "a genus-0 shape has a tree skeleton");
            let key = (s.nodes.len(), s.bones.len(), s.count(NodeKind::Tip));
            let parts = tip_parts(&a, &vertex_part);
            eprintln!(
                "{}: nodes {}, bones {}, tips {} in parts {parts:?}, segments {}",
                m.name, key.0, key.1, key.2, a.segments
            );
            (key, parts)
        })
        .collect()
}

#[test]
fn lion_poses_give_one_skeleton() {
    let dir = common::shared_mesh("poses/lion");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    assert_eq!(files.len(), 10);
    let poses: Vec<TriMesh> = files.iter().map(|f| mesh::load(f).unwrap()).collect();
    let reference = mesh::load(dir.join("lion_ref.obj")).unwrap();
    let found = pose_structures(&poses, &reference);
    // The same (nodes, bones, tips) in all ten poses, and the tips at the same limb ends.
    let same = found.iter().filter(|x| **x == found[0]).count();
    assert_eq!(
        same, 10,
        "only {same} of 10 poses share the first one's skeleton"
    );
    assert_eq!(found[0].0.2, 6, "four paws, head and tail are tips");
}

#[test]
fn metrics_on_known_cases() {
    let a = [0, 0, 1, 1, 2, 2];
    let relabelled = [5, 5, 3, 3, 9, 9];
    let s = compare(&a, &relabelled).unwrap();
    assert_eq!(
        (s.rand_index_error, s.hamming, s.gce, s.lce),
        (0.0, 0.0, 0.0, 0.0)
    );
    // Two halves against one segment: 4 of 6 face pairs disagree; refinement errors vanish one
    // way (GCE = LCE = 0); half the faces are missed (Rm = 0.5), none falsely split (Rf = 0).
    let s = compare(&[0, 0, 1, 1], &[0, 0, 0, 0]).unwrap();
    assert!((s.rand_index_error - 4.0 / 6.0).abs() < 1e-12);
    assert_eq!((s.gce, s.lce), (0.0, 0.0));
    assert_eq!((s.hamming_rm, s.hamming_rf, s.hamming), (0.5, 0.0, 0.25));
    // Swapping the roles swaps Rm and Rf and keeps RI, GCE, LCE.
    let t = compare(&[0, 0, 0, 0], &[0, 0, 1, 1]).unwrap();
    assert_eq!((t.hamming_rm, t.hamming_rf), (0.0, 0.5));
    assert_eq!(t.rand_index_error, s.rand_index_error);
    // A crossing split: LCE ≤ GCE always.
    let u = compare(&[0, 0, 1, 1, 2, 2, 2], &[0, 1, 1, 1, 2, 2, 0]).unwrap();
    assert!(u.lce <= u.gce && u.gce > 0.0);
    assert!(compare(&[0, 1], &[0, 1, 2]).is_err());
}

/// Rotates `p` about the axis through `pivot` along unit `axis` by `angle`.
fn rotate_about(p: [f64; 3], pivot: [f64; 3], axis: [f64; 3], angle: f64) -> [f64; 3] {
    let v = [0, 1, 2].map(|d| p[d] - pivot[d]);
    let (c, s) = (angle.cos(), angle.sin());
    let dot = v[0] * axis[0] + v[1] * axis[1] + v[2] * axis[2];
    let cross = [
        axis[1] * v[2] - axis[2] * v[1],
        axis[2] * v[0] - axis[0] * v[2],
        axis[0] * v[1] - axis[1] * v[0],
    ];
    [0, 1, 2].map(|d| pivot[d] + v[d] * c + cross[d] * s + axis[d] * dot * (1.0 - c))
}

#[test]
fn a_generated_creature_gives_one_skeleton_in_every_pose() {
    // Four legs and a head on a body: bumps on a sphere. A pose bends every limb about its
    // base: vertices beyond the base turn rigidly, those across the base by a smooth blend
    // (skinning), so each pose is nearly isometric to the rest pose, as real poses are.
    let s = 0.5f64.sqrt();
    let limbs = [
        [s, 0.0, -s],
        [-s, 0.0, -s],
        [0.0, s, -s],
        [0.0, -s, -s],
        [0.0, 0.0, 1.0],
    ];
    // Each limb ends in three toes: small bumps around its end, so its top holds several
    // maxima (as paws and hands do) and which of them a scale resolves varies with the pose.
    let mut rest = bumpy(&limbs);
    for (p, q) in rest.positions.iter_mut().zip(&mesh::icosphere(5).positions) {
        let mut toes = 0.0;
        for d in &limbs {
            let u = if d[2].abs() > 0.9 {
                [1.0, 0.0, 0.0]
            } else {
                [0.0, 0.0, 1.0]
            };
            let w = [
                d[1] * u[2] - d[2] * u[1],
                d[2] * u[0] - d[0] * u[2],
                d[0] * u[1] - d[1] * u[0],
            ];
            for k in 0..3 {
                let a = 2.0 * std::f64::consts::PI * k as f64 / 3.0;
                let e = [0, 1, 2].map(|i| d[i] + 0.25 * (a.cos() * u[i] + a.sin() * w[i]));
                let l = (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt();
                let c = (q[0] * e[0] + q[1] * e[1] + q[2] * e[2]) / l;
                toes += 0.5 * ((c - 1.0) * 60.0).exp();
            }
        }
        let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
        *p = p.map(|x| x * (r + toes) / r);
    }
    let part: Vec<u32> = mesh::icosphere(5)
        .positions
        .iter()
        .map(|p| {
            limbs
                .iter()
                .position(|d| p[0] * d[0] + p[1] * d[1] + p[2] * d[2] > 0.9)
                .map_or(0, |k| k as u32 + 1)
        })
        .collect();
    let pose = |angles: [f64; 5]| -> TriMesh {
        let mut m = rest.clone();
        for (k, d) in limbs.iter().enumerate() {
            // Any axis across the limb; the base is where the bump leaves the body.
            let axis = if d[2].abs() > 0.9 {
                [1.0, 0.0, 0.0]
            } else {
                let a = [-d[1], d[0], 0.0];
                let l = (a[0] * a[0] + a[1] * a[1]).sqrt();
                [a[0] / l, a[1] / l, 0.0]
            };
            let pivot = d.map(|x| 1.2 * x);
            for p in &mut m.positions {
                let along = p[0] * d[0] + p[1] * d[1] + p[2] * d[2];
                let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
                if along < 0.8 * r {
                    continue;
                }
                let x = ((along - 1.1) / 0.4).clamp(0.0, 1.0);
                let w = x * x * (3.0 - 2.0 * x);
                *p = rotate_about(*p, pivot, axis, w * angles[k]);
            }
        }
        m
    };
    let poses: Vec<TriMesh> = [
        [0.0; 5],
        [0.5, -0.5, 0.3, -0.3, 0.6],
        [-0.6, 0.6, -0.4, 0.5, -0.5],
        [0.7, 0.2, -0.6, 0.0, 0.3],
        [-0.3, -0.7, 0.6, 0.6, -0.7],
        [0.4, 0.4, 0.4, 0.4, 0.4],
    ]
    .into_iter()
    .map(pose)
    .collect();
    let found: Vec<_> = poses
        .iter()
        .map(|m| {
            let a = analyse(m, &SkeletonOptions::default());
            let sk = &a.skeleton;
            assert_eq!(sk.loops(), 0);
            let key = (sk.nodes.len(), sk.bones.len(), sk.count(NodeKind::Tip));
            let parts = tip_parts(&a, &part);
            eprintln!(
                "pose: nodes {}, bones {}, tips {} in parts {parts:?}",
                key.0, key.1, key.2
            );
            (key, parts)
        })
        .collect();
    assert_eq!(
        found[0].1,
        vec![1, 2, 3, 4, 5],
        "a tip at the end of every limb"
    );
    for (i, f) in found.iter().enumerate() {
        assert_eq!(f, &found[0], "pose {i} differs from the rest pose");
    }
}

/// A 3:1:1 ellipsoid whose cross-section radius is scaled by `profile(x)`.
fn spindle(profile: impl Fn(f64) -> f64) -> TriMesh {
    let mut m = mesh::icosphere(5);
    for p in &mut m.positions {
        let x = 3.0 * p[0];
        let s = profile(x);
        *p = [x, p[1] * s, p[2] * s];
    }
    m
}

/// The labels of the faces whose centroid has x below `a` and above `b`.
fn labels_beyond(m: &TriMesh, labels: &[u32], a: f64, b: f64) -> (Vec<u32>, Vec<u32>) {
    let (mut low, mut high) = (Vec::new(), Vec::new());
    for (f, face) in m.faces.iter().enumerate() {
        let x = face
            .iter()
            .map(|&v| m.positions[v as usize][0])
            .sum::<f64>()
            / 3.0;
        if x < a {
            low.push(labels[f]);
        } else if x > b {
            high.push(labels[f]);
        }
    }
    for v in [&mut low, &mut high] {
        v.sort();
        v.dedup();
    }
    (low, high)
}

/// Segments the defaults give `m` below x = `a` and above x = `b`, asserting that none
/// spans the gap between (where the neck or step is).
fn apart_across(m: &TriMesh, a: f64, b: f64) -> (Vec<u32>, Vec<u32>) {
    let ours = analyse(m, &SkeletonOptions::default());
    let (low, high) = labels_beyond(m, &ours.face_labels, a, b);
    eprintln!(
        "segments {}: labels below x = {a}: {low:?}, above x = {b}: {high:?}",
        ours.segments
    );
    assert!(
        low.iter().all(|l| !high.contains(l)),
        "a segment spans x = {a}..{b} (the neck/step): {low:?} vs {high:?}"
    );
    (low, high)
}

#[test]
fn segments_end_at_a_neck_and_a_step_but_not_on_a_plain_spindle() {
    let paper = SkeletonOptions {
        cuts: skeleton::Cuts::Paper,
        ..Default::default()
    };
    // No neck, no cut: one bone, one segment, with either method.
    let plain = spindle(|_| 1.0);
    assert_eq!(analyse(&plain, &SkeletonOptions::default()).segments, 1);
    assert_eq!(analyse(&plain, &paper).segments, 1);
    // A neck at x = 1.5 (half the radius) and, separately, a step at x = 1.2 (the end
    // beyond it half as thick): the parts on either side are different segments, cut near
    // the neck (the step's inner corner), where the paper's method keeps one segment.
    let shapes: [(TriMesh, f64, f64); 3] = [
        (
            spindle(|x| 1.0 - 0.5 * (-((x - 1.5) / 0.35).powi(2)).exp()),
            1.1,
            1.9,
        ),
        (
            spindle(|x| 1.0 - 0.25 * (1.0 + ((x - 1.2) / 0.08).tanh())),
            0.8,
            1.7,
        ),
        // A small sharp step (the end beyond x = 1.2 15% thinner, over one ring of faces):
        // too shallow for the profile rule, but its inner corner is a concave crease.
        (spindle(|x| if x > 1.2 { 0.85 } else { 1.0 }), 1.0, 1.4),
    ];
    for (m, a, b) in &shapes {
        apart_across(m, *a, *b);
        assert_eq!(
            analyse(m, &paper).segments,
            1,
            "the paper's method: one bone"
        );
    }
}

/// A neck in the middle of a shape is where the ADF has its minimum: the Reeb graph puts a
/// valley joint there (two bones rising from it) and §5.5 joins its two bones into one
/// segment. The default keeps the two halves apart at the neck (the minima rule), and still
/// joins a plain spindle's convex waist (the test above).
#[test]
fn a_neck_at_the_field_minimum_divides_a_dumbbell() {
    let dumbbell = spindle(|x| 1.0 - 0.6 * (-(x / 0.4).powi(2)).exp());
    let (low, high) = apart_across(&dumbbell, -0.5, 0.5);
    // Each half is one part: no cut on the convex bells.
    assert_eq!(
        (low.len(), high.len()),
        (1, 1),
        "each half one segment: {low:?} vs {high:?}"
    );
    let paper = SkeletonOptions {
        cuts: skeleton::Cuts::Paper,
        ..Default::default()
    };
    assert_eq!(analyse(&dumbbell, &paper).segments, 1, "§5.5: one segment");
}
