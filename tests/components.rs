//! Meshes of several connected components under `--components each`: every component is
//! analysed on its own, with its own λ₁, and the results come back in the whole mesh's (and
//! the input's) numbering.

use adf::eigen::Backend;
use adf::field::{self, AdfOptions, Spectra};
use adf::mesh::{self, Components, TriMesh};
use adf::operator::{LaplaceBeltrami, MassKind};
use adf::progress::Progress;
use adf::skeleton::{self, NodeKind, SkeletonOptions};
use std::process::Command;

/// `parts` placed side by side (each scaled and shifted), as one mesh.
fn side_by_side(parts: &[(TriMesh, f64, f64)]) -> TriMesh {
    let (mut positions, mut faces) = (Vec::new(), Vec::new());
    for (m, scale, shift) in parts {
        let base = positions.len() as u32;
        positions.extend(
            m.positions
                .iter()
                .map(|p| [p[0] * scale + shift, p[1] * scale, p[2] * scale]),
        );
        faces.extend(m.faces.iter().map(|f| f.map(|v| v + base)));
    }
    TriMesh::new(positions, faces, "parts").unwrap()
}

fn tetrahedron() -> TriMesh {
    let p = vec![
        [1.0, 1.0, 1.0],
        [1.0, -1.0, -1.0],
        [-1.0, 1.0, -1.0],
        [-1.0, -1.0, 1.0],
    ];
    TriMesh::new(p, vec![[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]], "tetra").unwrap()
}

fn solve(mesh: &TriMesh, t_min: f64) -> Spectra {
    Spectra::solve(
        mesh,
        MassKind::Lumped,
        t_min,
        &AdfOptions::default(),
        Backend::Cpu,
        &Default::default(),
        &Progress::hidden(),
    )
    .unwrap()
}

#[test]
fn each_component_gets_its_own_lambda1() {
    // A unit sphere, the same sphere at half size, and a tetrahedron too small for any ADF.
    let sphere = mesh::icosphere(3);
    let n = sphere.num_vertices();
    let whole = side_by_side(&[
        (sphere.clone(), 0.5, 0.0),
        (tetrahedron(), 0.1, -3.0),
        (sphere.clone(), 1.0, 3.0),
    ]);
    // `info` lists the components, largest area first.
    let r = whole.report();
    let listed: Vec<(usize, usize)> = r
        .largest_components
        .iter()
        .map(|c| (c.vertices, c.faces))
        .collect();
    let nf = sphere.num_faces();
    assert_eq!(listed, vec![(n, nf), (n, nf), (4, 4)]);
    assert!((r.largest_components[0].area / r.largest_components[1].area - 4.0).abs() < 1e-9);
    let prepared = whole.prepare(Components::Each, false).unwrap();
    assert_eq!(prepared.components, 3);
    assert!(
        prepared.notes.iter().any(|n| n.contains("kept all 3")),
        "{:?}",
        prepared.notes
    );
    // Largest first: the unit sphere, then the half one, then the tetrahedron.
    let parts = prepared.mesh.connected_components();
    let sizes: Vec<usize> = parts.iter().map(|c| c.mesh.num_vertices()).collect();
    assert_eq!(sizes, vec![n, n, 4]);
    assert_eq!(parts[0].vertices[0], (n + 4) as u32);

    let t = 0.5;
    let spectra = solve(&prepared.mesh, t);
    assert_eq!(spectra.parts.len(), 3);
    assert!(
        spectra.parts[2].pairs.is_none(),
        "the tetrahedron is left out"
    );
    assert!(
        spectra.notes[0].contains("component 3 of 3 (4 vertices) left out"),
        "{:?}",
        spectra.notes
    );
    // λ₁ scales as 1/s²: the half sphere's is 4× the unit sphere's.
    let l1 = spectra.lambda1s();
    assert!((l1[1] / l1[0] - 4.0).abs() < 1e-9, "{l1:?}");
    // Own λ₁ makes ADF_t scale-invariant up to 1/s²: the half sphere's values are exactly
    // 4× the unit sphere's, vertex by vertex; the tetrahedron's are NaN.
    let adf = spectra.adf(t, &AdfOptions::default()).unwrap();
    for v in 0..n {
        let (small, big) = (adf.values[v], adf.values[n + 4 + v]);
        assert!(
            (small / big - 4.0).abs() < 1e-6,
            "vertex {v}: {small} vs {big}"
        );
    }
    assert!(adf.values[n..n + 4].iter().all(|v| v.is_nan()));
    // And each equals the ADF of that sphere solved on its own.
    let alone = solve(&sphere, t).adf(t, &AdfOptions::default()).unwrap();
    for v in 0..n {
        let rel = (adf.values[n + 4 + v] - alone.values[v]).abs() / alone.values[v];
        assert!(rel < 1e-6, "vertex {v}: {rel:e}");
    }
    // Back in the input's numbering: the same values at the same input vertices.
    let input = prepared.vertex_values_to_input(&adf.values, f64::NAN);
    assert_eq!(input.len(), whole.num_vertices());
    assert_eq!(input[n + 4].to_bits(), adf.values[n + 4].to_bits());
    // Largest (the default) keeps only the unit sphere.
    let largest = whole.prepare(Components::Largest, false).unwrap();
    assert_eq!((largest.components, largest.mesh.num_vertices()), (1, n));
    // A single too-small mesh is an error, not an empty result.
    let e = Spectra::solve(
        &tetrahedron(),
        MassKind::Lumped,
        t,
        &AdfOptions::default(),
        Backend::Cpu,
        &Default::default(),
        &Progress::hidden(),
    )
    .err()
    .expect("a tetrahedron has too few eigenpairs");
    assert!(e.to_string().contains("only 4 vertices"), "{e}");
    assert_eq!(e.exit_code(), 4);
}

#[test]
fn skeletons_of_components_are_merged_in_the_whole_mesh() {
    // Two ellipsoids (one bone each) and a tetrahedron (left out: one segment of its own).
    let mut long = mesh::icosphere(4);
    for p in &mut long.positions {
        p[0] *= 2.5;
    }
    let whole = side_by_side(&[
        (long.clone(), 1.0, 0.0),
        (tetrahedron(), 0.1, 20.0),
        (long.clone(), 0.7, 10.0),
    ]);
    let options = SkeletonOptions::default();
    let spectra = solve(&whole, options.t_min());
    let a =
        skeleton::skeletonize_spectra(&whole, &spectra, &options, &AdfOptions::default()).unwrap();
    let s = &a.skeleton;
    assert_eq!((s.bones.len(), s.count(NodeKind::Tip)), (2, 4));
    assert_eq!(s.loops(), 0);
    for (i, node) in s.nodes.iter().enumerate() {
        assert_eq!(node.id, i);
    }
    // Each bone's vertices and its two nodes lie on one ellipsoid, which its x range shows.
    let nv = long.num_vertices() as u32;
    for b in &s.bones {
        let first = b.vertices.iter().all(|&v| v < nv);
        let second = b.vertices.iter().all(|&v| v >= nv + 4);
        assert!(first != second, "bone {} spans components", b.id);
        for end in [b.from, b.to] {
            let x = s.nodes[end].position[0];
            assert_eq!(x < 5.0, first, "bone {} ends on its own ellipsoid", b.id);
        }
    }
    // Segments: every face labelled, components never share a label, the tetrahedron is one.
    assert_eq!(a.face_labels.len(), whole.num_faces());
    let nf = long.num_faces();
    let labels = |r: std::ops::Range<usize>| -> std::collections::BTreeSet<u32> {
        a.face_labels[r].iter().copied().collect()
    };
    let (l0, lt, l2) = (
        labels(0..nf),
        labels(nf..nf + 4),
        labels(nf + 4..2 * nf + 4),
    );
    assert_eq!(lt.len(), 1);
    assert!(l0.is_disjoint(&lt) && l0.is_disjoint(&l2) && lt.is_disjoint(&l2));
    assert_eq!(l0.len() + lt.len() + l2.len(), a.segments);
    // The same skeleton as each ellipsoid alone (the bigger one here).
    let op = LaplaceBeltrami::new(&long, MassKind::Lumped).unwrap();
    let pairs = field::solve_for_adf(
        &op,
        options.t_min(),
        &AdfOptions::default(),
        Backend::Cpu,
        &Default::default(),
        &Progress::hidden(),
    )
    .unwrap();
    let alone =
        skeleton::skeletonize(&long, &op, &pairs, &options, &AdfOptions::default()).unwrap();
    assert_eq!(alone.skeleton.bones[0].vertices, s.bones[0].vertices);
    assert_eq!(alone.segments, l0.len());
}

fn adf_cli(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_adf"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn cli_components_each() {
    let dir = tempfile::tempdir().unwrap();
    let sphere = mesh::icosphere(3);
    let n = sphere.num_vertices();
    let whole = side_by_side(&[(sphere.clone(), 0.5, 0.0), (sphere, 1.0, 3.0)]);
    let path = dir.path().join("two.obj");
    adf::output::write_obj(&path, &whole).unwrap();
    let p = path.to_str().unwrap();
    let npy = dir.path().join("adf.npy");
    let o = adf_cli(&[
        "field",
        p,
        "-t",
        "1",
        "--components",
        "each",
        "--json",
        "--quiet",
        "--out",
        npy.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let comps = v["components"].as_array().unwrap();
    assert_eq!(comps.len(), 2);
    let (l_big, l_small) = (
        comps[0]["lambda1"].as_f64().unwrap(),
        comps[1]["lambda1"].as_f64().unwrap(),
    );
    assert!((l_small / l_big - 4.0).abs() < 1e-9);
    assert_eq!(v["lambda1"].as_f64(), Some(l_big));
    // The .npy is in the input's numbering: the small sphere (first in the file) is 4× the
    // big one at corresponding vertices.
    let bytes = std::fs::read(&npy).unwrap();
    let header = 10 + u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
    let values: Vec<f64> = bytes[header..]
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
        .collect();
    assert_eq!(values.len(), 2 * n);
    assert!((values[7] / values[n + 7] - 4.0).abs() < 1e-6);
    // Default: the larger one only (the other's vertices NaN).
    let o = adf_cli(&["field", p, "-t", "1", "--json", "--quiet"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["vertices"].as_u64(), Some(n as u64));
    // eigen: one spectrum per component, rows mapped to input vertices by vertices.npy.
    let eig = dir.path().join("eig");
    let o = adf_cli(&[
        "eigen",
        p,
        "-k",
        "5",
        "--components",
        "each",
        "--json",
        "--quiet",
        "--out",
        eig.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let comps = v["components"].as_array().unwrap();
    let l1 = |c: usize| comps[c]["eigenvalues"][1].as_f64().unwrap();
    assert!((l1(1) / l1(0) - 4.0).abs() < 1e-9);
    for (c, first_input_vertex) in [(1, n as u32), (2, 0)] {
        let d = eig.join(format!("component_{c}"));
        let (shape, _) = adf::output::read_npy(&d.join("evecs.npy")).unwrap();
        assert_eq!(shape, vec![n, 5]);
        let bytes = std::fs::read(d.join("vertices.npy")).unwrap();
        let header = 10 + u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
        assert!(String::from_utf8_lossy(&bytes[..header]).contains("'<u4'"));
        let ids: Vec<u32> = bytes[header..]
            .chunks_exact(4)
            .map(|b| u32::from_le_bytes(b.try_into().unwrap()))
            .collect();
        // The larger sphere (component 1) is the second in the file.
        assert_eq!(ids.len(), n);
        assert_eq!(ids[0], first_input_vertex);
        assert!(ids.windows(2).all(|w| w[1] == w[0] + 1));
    }
    let o = adf_cli(&[
        "render",
        p,
        "--components",
        "each",
        "--eigenvector",
        "1",
        "--out",
        dir.path().join("e.png").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(4));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("two.obj") && e.contains("needs one spectrum") && e.contains("2 components"),
        "{e}"
    );
    // Skeleton per component: two spheres' skeletons, ids running on.
    let skel = dir.path().join("skel.json");
    let o = adf_cli(&[
        "segment",
        p,
        "--components",
        "each",
        "--json",
        "--quiet",
        "--out",
        dir.path().join("s.seg").to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let seg = adf::output::read_seg(&dir.path().join("s.seg")).unwrap();
    assert_eq!(seg.len(), whole.num_faces());
    let nf = whole.num_faces() / 2;
    let first: std::collections::BTreeSet<u32> = seg[..nf].iter().copied().collect();
    let second: std::collections::BTreeSet<u32> = seg[nf..].iter().copied().collect();
    assert!(first.is_disjoint(&second));
    let o = adf_cli(&[
        "skeleton",
        p,
        "--components",
        "each",
        "--quiet",
        "--out",
        skel.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = adf::output::read_skeleton_json(&skel).unwrap();
    assert!(s.nodes.iter().enumerate().all(|(i, n)| n.id == i));
    assert!(
        s.bones
            .iter()
            .all(|b| b.from < s.nodes.len() && b.to < s.nodes.len())
    );
}

#[test]
fn an_open_minor_component_has_no_skeleton_but_the_rest_does() {
    // An ellipsoid and, beside it, a small open square (no skeleton on an open surface).
    let mut long = mesh::icosphere(4);
    for p in &mut long.positions {
        p[0] *= 2.5;
    }
    let whole = side_by_side(&[(long.clone(), 1.0, 0.0), (mesh::grid_square(6), 0.5, 5.0)]);
    let options = SkeletonOptions::default();
    let spectra = solve(&whole, options.t_min());
    let a =
        skeleton::skeletonize_spectra(&whole, &spectra, &options, &AdfOptions::default()).unwrap();
    assert_eq!(
        (a.skeleton.bones.len(), a.skeleton.count(NodeKind::Tip)),
        (1, 2)
    );
    assert_eq!(a.left_out.len(), 1);
    assert!(
        a.left_out[0].contains("component 2 of 2"),
        "{:?}",
        a.left_out
    );
    // The square's faces are one segment of their own.
    let square: std::collections::BTreeSet<u32> =
        a.face_labels[long.num_faces()..].iter().copied().collect();
    assert_eq!(square.len(), 1);
    assert!(!a.face_labels[..long.num_faces()].contains(square.first().unwrap()));
    // The open part being the largest is still an error.
    let whole = side_by_side(&[(long, 0.2, 0.0), (mesh::grid_square(6), 5.0, 5.0)]);
    let spectra = solve(&whole, options.t_min());
    assert!(
        skeleton::skeletonize_spectra(&whole, &spectra, &options, &AdfOptions::default()).is_err()
    );
}
