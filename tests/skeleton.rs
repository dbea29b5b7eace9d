//! Skeletons and segmentations (paper §5): tips for protrusions, one bone for an ellipsoid,
//! loops kept on surfaces with handles, the hierarchy never losing coarse nodes, pose
//! consistency on the lion, and the benchmark metrics.

mod common;

use adf::eigen::Backend;
use adf::evaluate::compare;
use adf::mesh::{self, TriMesh};
use adf::progress::Progress;
use adf::skeleton::{self, Analysis, NodeKind, SkeletonOptions};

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
        let coarse = analyse(
            &m,
            &SkeletonOptions {
                levels: 1,
                ..Default::default()
            },
        );
        let fine = analyse(
            &m,
            &SkeletonOptions {
                levels: 4,
                ..Default::default()
            },
        );
        assert!(fine.skeleton.bones.len() >= coarse.skeleton.bones.len());
        for n in &coarse.skeleton.nodes {
            let survives = fine
                .skeleton
                .nodes
                .iter()
                .any(|f| f.vertices.iter().any(|v| n.vertices.contains(v)))
                || (n.kind == NodeKind::Joint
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
        // Tips stay tips.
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

#[test]
fn lion_poses_structure() {
    let dir = common::shared_mesh("poses/lion");
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    assert_eq!(files.len(), 10);
    let mut structures = Vec::new();
    for f in &files {
        let m = mesh::load(f).unwrap();
        let a = analyse(&m, &SkeletonOptions::default());
        let s = &a.skeleton;
        assert_eq!(s.loops(), 0, "a genus-0 lion has a tree skeleton");
        let key = (
            s.count(NodeKind::Joint) + s.count(NodeKind::Improvement),
            s.count(NodeKind::Tip),
            s.bones.len(),
        );
        eprintln!(
            "{}: joints+improvement {}, tips {}, bones {}, segments {}",
            f.file_name().unwrap().to_string_lossy(),
            key.0,
            key.1,
            key.2,
            a.segments
        );
        structures.push(key);
    }
    // Structure = (nodes, bones) of the skeleton graph; the finer one also tells tips from
    // improvement joints, which depends on a threshold and so on the pose.
    let shapes: Vec<(usize, usize)> = structures.iter().map(|k| (k.0 + k.1, k.2)).collect();
    let share = |v: &[(usize, usize)]| {
        v.iter()
            .map(|k| v.iter().filter(|x| *x == k).count())
            .max()
            .unwrap()
    };
    let detailed: Vec<(usize, usize)> = structures.iter().map(|k| (k.0 * 100 + k.1, k.2)).collect();
    let (by_shape, by_kind) = (share(&shapes), share(&detailed));
    eprintln!(
        "{by_shape} of 10 poses share the majority (nodes, bones); {by_kind} of 10 also the tip count"
    );
    // Measured 8 of 10 and 4 of 10 with the defaults (the goal is 10): regression guards.
    assert!(
        by_shape >= 8,
        "only {by_shape} of 10 poses share the skeleton's shape"
    );
    assert!(
        by_kind >= 4,
        "only {by_kind} of 10 poses share the detailed structure"
    );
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
