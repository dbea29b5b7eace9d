//! Mesh input: the readers on real assets, against the data manifest and an independent
//! reader, round trips, and clear errors for bad files.

mod common;

use adf::mesh::{self, TriMesh};
use adf::output;
use std::io::Write;
use std::path::{Path, PathBuf};

#[test]
fn reports_match_the_manifest_for_every_listed_mesh() {
    let shared = common::shared();
    let manifest = std::fs::read_to_string(shared.join("meshes/manifest.tsv")).unwrap();
    let mut lines = manifest.lines();
    let header: Vec<&str> = lines.next().unwrap().split('\t').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let mut checked = 0;
    for line in lines.filter(|l| !l.trim().is_empty()) {
        let f: Vec<&str> = line.split('\t').collect();
        let path = shared.join("meshes").join(f[col("file")]);
        let m = mesh::load(&path).unwrap();
        let r = m.report();
        let num = |name: &str| f[col(name)].parse::<i64>().unwrap();
        let what = f[col("file")];
        assert_eq!(r.vertices as i64, num("vertices"), "{what}: vertices");
        assert_eq!(r.faces as i64, num("faces"), "{what}: faces");
        assert_eq!(
            r.boundary_edges as i64,
            num("boundary_edges"),
            "{what}: boundary edges"
        );
        assert_eq!(
            r.nonmanifold_edges as i64,
            num("nonmanifold_edges"),
            "{what}: non-manifold edges"
        );
        assert_eq!(
            r.nonmanifold_vertices as i64,
            num("nonmanifold_vertices"),
            "{what}: non-manifold vertices"
        );
        assert_eq!(r.components as i64, num("components"), "{what}: components");
        assert_eq!(r.euler, num("euler"), "{what}: Euler characteristic");
        let closed = f[col("closed_oriented_2manifold")] == "True";
        assert_eq!(
            r.is_closed_manifold(),
            closed,
            "{what}: closed oriented manifold"
        );
        let genus = f[col("genus")].parse::<f64>().ok().map(|g| g as i64);
        assert_eq!(r.genus, genus, "{what}: genus");
        checked += 1;
    }
    assert!(checked >= 30, "only {checked} manifest rows checked");
}

#[test]
fn obj_reader_agrees_with_tobj() {
    for name in [
        "shapes/spot.obj",
        "shapes/armadillo.obj",
        "poses/lion/lion_ref.obj",
    ] {
        let path = common::shared_mesh(name);
        let ours = mesh::load(&path).unwrap();
        let (models, _) = tobj::load_obj(
            &path,
            &tobj::LoadOptions {
                triangulate: true,
                ..Default::default()
            },
        )
        .unwrap();
        // tobj renumbers vertices per model, so compare triangle corner positions in order.
        let mut corners = Vec::new();
        for m in &models {
            for &i in &m.mesh.indices {
                let p = &m.mesh.positions[3 * i as usize..3 * i as usize + 3];
                corners.push([p[0] as f64, p[1] as f64, p[2] as f64]);
            }
        }
        let mine: Vec<[f64; 3]> = ours
            .faces
            .iter()
            .flat_map(|f| f.iter().map(|&v| ours.positions[v as usize]))
            .collect();
        assert_eq!(mine.len(), corners.len(), "{name}: corner count");
        for (a, b) in mine.iter().zip(&corners) {
            for d in 0..3 {
                assert!(
                    (a[d] - b[d]).abs() <= 1e-6 * (1.0 + a[d].abs()),
                    "{name}: {a:?} vs {b:?}"
                );
            }
        }
    }
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::File::create(&p).unwrap().write_all(bytes).unwrap();
    p
}

#[test]
fn off_and_ply_variants_read_the_same_mesh() {
    let dir = tempfile::tempdir().unwrap();
    let off = write(
        dir.path(),
        "quad.off",
        b"OFF\n# a unit square as one quad plus a triangle\n5 2 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n0.5 2 0\n4 0 1 2 3\n3 3 2 4 255 0 0\n",
    );
    let m = mesh::load(&off).unwrap();
    assert_eq!(m.faces, vec![[0, 1, 2], [0, 2, 3], [3, 2, 4]]);
    let ascii = write(
        dir.path(),
        "quad.ply",
        b"ply\nformat ascii 1.0\ncomment x\nelement vertex 5\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nelement face 2\nproperty list uchar int vertex_indices\nend_header\n0 0 0 1\n1 0 0 1\n1 1 0 1\n0 1 0 1\n0.5 2 0 1\n4 0 1 2 3\n3 3 2 4\n",
    );
    let a = mesh::load(&ascii).unwrap();
    assert_eq!(a.faces, m.faces);
    assert_eq!(a.positions, m.positions);
    // Big-endian binary with doubles and a uint list.
    let mut be = b"ply\nformat binary_big_endian 1.0\nelement vertex 5\nproperty double x\nproperty double y\nproperty double z\nelement face 2\nproperty list uchar uint vertex_indices\nend_header\n".to_vec();
    for p in &m.positions {
        for c in p {
            be.extend_from_slice(&c.to_be_bytes());
        }
    }
    be.push(4);
    for v in [0u32, 1, 2, 3] {
        be.extend_from_slice(&v.to_be_bytes());
    }
    be.push(3);
    for v in [3u32, 2, 4] {
        be.extend_from_slice(&v.to_be_bytes());
    }
    let b = mesh::load(write(dir.path(), "be.ply", &be)).unwrap();
    assert_eq!(b.faces, m.faces);
    assert_eq!(b.positions, m.positions);
}

#[test]
fn our_ply_output_reads_back_with_its_values() {
    let dir = tempfile::tempdir().unwrap();
    let sphere = mesh::icosphere(2);
    let values: Vec<f64> = sphere.positions.iter().map(|p| p[2]).collect();
    let path = dir.path().join("s.ply");
    output::write_ply_with_values(&path, &sphere, &[("adf_t0.5".into(), &values)]).unwrap();
    let back = mesh::load(&path).unwrap();
    assert_eq!(back.faces, sphere.faces);
    for (a, b) in back.positions.iter().zip(&sphere.positions) {
        for d in 0..3 {
            assert!((a[d] - b[d]).abs() < 1e-6);
        }
    }
    let text = std::fs::read(&path).unwrap();
    let header = String::from_utf8_lossy(&text[..300]);
    assert!(header.contains("property float adf_t0.5"), "{header}");
}

#[test]
fn psb_off_files_load() {
    let dir = common::shared().join("psb/off");
    let mut entries: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    entries.sort();
    for p in entries.iter().take(5) {
        let m = mesh::load(p).unwrap();
        assert!(m.num_faces() > 100, "{}", p.display());
    }
}

fn load_err(dir: &Path, name: &str, bytes: &[u8]) -> String {
    let p = write(dir, name, bytes);
    let e = mesh::load(&p).expect_err(name).to_string();
    assert!(e.contains(name), "the message must name the file: {e}");
    e
}

#[test]
fn bad_files_give_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cases: &[(&str, &[u8], &str)] = &[
        ("index.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n", "only 3 vertices"),
        ("zero.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", "index 0"),
        ("nan.obj", b"v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n", "non-finite"),
        ("inf.off", b"OFF\n3 1 0\n0 0 0\ninf 0 0\n0 1 0\n3 0 1 2\n", "non-finite"),
        ("empty.obj", b"", "no vertices"),
        ("nofaces.obj", b"v 0 0 0\n", "no faces"),
        ("word.obj", b"v 0 zero 0\n", "not a number"),
        ("short.off", b"OFF\n4 2 0\n0 0 0\n1 0 0\n", "file ends after 2 of 4"),
        ("neg.off", b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 -2\n", "uses vertex -2"),
        ("huge.ply", b"ply\nformat binary_little_endian 1.0\nelement vertex 4000000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n\0\0\0\0", "declares more data"),
        ("trunc.ply", b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\x03", "ends before"),
        ("garbage.ply", b"\x89PNG\r\n\x1a\n\xff\xfe", "not a PLY file"),
        ("latin1.off", b"OFF\n3 1 0\n0 0 0\n1 \xe9 0\n0 1 0\n3 0 1 2\n", "not a number"),
        ("mesh.stl", b"solid x\n", "unknown mesh format"),
        ("huge.off", b"OFF\n4000000000 4000000000 0\n0 0 0\n", "declare"),
        ("hugeascii.ply", b"ply\nformat ascii 1.0\nelement vertex 4000000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n", "declare"),
        ("bigindex.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 99999999999999999999\n", "line 4"),
        ("negindex.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 -7\n", "line 4"),
        ("binary.obj", b"\x00\x01\x02\xff\xfe\n\x7fELF", "no vertices"),
    ];
    for (name, bytes, expect) in cases {
        let e = load_err(d, name, bytes);
        assert!(e.contains(expect), "{name}: expected '{expect}' in '{e}'");
    }
    // The other readers: segmentations and skeletons.
    let seg_cases: &[(&str, &[u8], &str)] = &[
        ("word.seg", b"0\n1\nx\n", "line 3"),
        ("neg.seg", b"0\n-1\n", "line 2"),
        ("big.seg", b"0\n99999999999\n", "line 2"),
        ("latin1.seg", b"0\n\xe9\n", "invalid UTF-8"),
        ("empty.seg", b"", "no labels"),
    ];
    for (name, bytes, expect) in seg_cases {
        let path = write(d, name, bytes);
        let e = output::read_seg(&path).unwrap_err().to_string();
        assert!(
            e.contains(name) && e.contains(expect),
            "{name}: expected '{expect}' in '{e}'"
        );
    }
    let skel_cases: &[(&str, &[u8], &str)] = &[
        ("dangling.json", br#"{"nodes":[],"bones":[{"id":0,"from":0,"to":3,"polyline":[],"vertices":[],"t":1.0}],"levels":[1.0],"epsilons":[0.1]}"#, "node"),
        ("trunc.json", br#"{"nodes":[{"id":0,"#, "EOF"),
        ("binary.json", b"\xff\xfe\x00", "expected value"),
    ];
    for (name, bytes, expect) in skel_cases {
        let path = write(d, name, bytes);
        let e = output::read_skeleton_json(&path).unwrap_err().to_string();
        assert!(
            e.contains(name) && e.contains(expect),
            "{name}: expected '{expect}' in '{e}'"
        );
    }
    let missing = mesh::load(d.join("missing.obj")).unwrap_err().to_string();
    assert!(
        missing.contains("missing.obj") && missing.contains("cannot read"),
        "{missing}"
    );
}

#[test]
fn analysable_check_names_the_problem() {
    let two = {
        let a = mesh::icosphere(1);
        let n = a.num_vertices() as u32;
        let mut positions = a.positions.clone();
        positions.extend(a.positions.iter().map(|p| [p[0] + 5.0, p[1], p[2]]));
        let mut faces = a.faces.clone();
        faces.extend(a.faces.iter().map(|f| [f[0] + n, f[1] + n, f[2] + n]));
        TriMesh::new(positions, faces, "two spheres").unwrap()
    };
    let e = two.check_analysable().unwrap_err().to_string();
    assert!(
        e.contains("two spheres") && e.contains("2 connected components"),
        "{e}"
    );
    let cow = mesh::load(common::shared_mesh("flawed/cow.obj")).unwrap();
    let e = cow.check_analysable().unwrap_err().to_string();
    assert!(
        e.contains("not a manifold") && e.contains("1 non-manifold vertices"),
        "{e}"
    );
    let bunny = mesh::load(common::shared_mesh("flawed/bunny_stanford_orig.obj")).unwrap();
    let e = bunny.check_analysable().unwrap_err().to_string();
    assert!(e.contains("1113 vertices are not used"), "{e}");
    // Open boundaries are fine (Neumann).
    assert!(mesh::grid_square(4).check_analysable().is_ok());
    assert!(
        mesh::load(common::shared_mesh("flawed/alligator.obj"))
            .unwrap()
            .check_analysable()
            .is_ok()
    );
}

#[test]
fn generated_meshes_have_the_right_topology() {
    let s = mesh::icosphere(3).report();
    assert_eq!((s.vertices, s.euler, s.genus), (642, 2, Some(0)));
    let t = mesh::torus(1.0, 0.3, 24, 12).report();
    assert_eq!((t.euler, t.genus), (0, Some(1)));
    let q = mesh::grid_square(5).report();
    assert_eq!(
        (q.boundary_edges, q.boundary_loops, q.euler, q.genus),
        (20, 1, 1, None)
    );
}

#[test]
fn coincident_vertices_are_welded_and_outputs_map_back() {
    // Cut an icosphere open at vertex 0: a copy of it takes the faces on one side, as a
    // seam-split export would. Welding restores the closed sphere.
    let mut m = adf::mesh::icosphere(2);
    let n = m.num_vertices() as u32;
    m.positions.push(m.positions[0]);
    let mut moved = 0;
    for f in m.faces.iter_mut() {
        if f.contains(&0) && moved < 2 {
            for v in f.iter_mut() {
                if *v == 0 {
                    *v = n;
                }
            }
            moved += 1;
        }
    }
    assert!(!m.report().is_closed_manifold());
    let p = m.prepare(Default::default(), false).unwrap();
    assert!(p.mesh.report().is_closed_manifold(), "{:?}", p.notes);
    assert!(
        p.notes.iter().any(|s| s.contains("welded 1 vertices")),
        "{:?}",
        p.notes
    );
    assert_eq!(p.mesh.num_vertices(), n as usize);
    let values: Vec<f64> = (0..p.mesh.num_vertices()).map(|v| v as f64).collect();
    let back = p.vertex_values_to_input(&values, f64::NAN);
    assert_eq!(back.len(), n as usize + 1);
    assert_eq!(
        back[n as usize], back[0],
        "the welded copy shares its vertex's value"
    );
    assert!(back.iter().all(|v| v.is_finite()));
}

/// The topology report against a brute-force count (hash maps, no vertex rings) on random
/// triangle soups full of boundary, non-manifold edges, bow-ties and flipped faces.
#[test]
fn topology_report_agrees_with_brute_force_on_random_soups() {
    use std::collections::{HashMap, HashSet};
    let mut state = 0x9e3779b97f4a7c15u64;
    let mut next = |m: u32| {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state % m as u64) as u32
    };
    for trial in 0..300 {
        let n = 4 + next(20);
        let faces: Vec<[u32; 3]> = (0..1 + next(40))
            .map(|_| [next(n), next(n), next(n)])
            .collect();
        let positions = (0..n)
            .map(|i| [i as f64, (i * i % 7) as f64, (i % 3) as f64])
            .collect();
        let m = TriMesh::new(positions, faces.clone(), "soup").unwrap();
        let r = m.report();
        let proper: Vec<usize> = (0..faces.len())
            .filter(|&i| {
                let f = faces[i];
                f[0] != f[1] && f[1] != f[2] && f[0] != f[2]
            })
            .collect();
        // Edge → (faces, directions a<b).
        let mut edge: HashMap<(u32, u32), Vec<(usize, bool)>> = HashMap::new();
        for &fi in &proper {
            let f = faces[fi];
            for k in 0..3 {
                let (a, b) = (f[k], f[(k + 1) % 3]);
                edge.entry((a.min(b), a.max(b)))
                    .or_default()
                    .push((fi, a < b));
            }
        }
        let boundary = edge.values().filter(|v| v.len() == 1).count();
        let nonmanifold: Vec<&(u32, u32)> = edge
            .iter()
            .filter(|(_, v)| v.len() > 2)
            .map(|(e, _)| e)
            .collect();
        let oriented = edge
            .values()
            .filter(|v| v.len() == 2)
            .all(|v| v[0].1 != v[1].1);
        // A vertex is non-manifold when on a non-manifold edge or when its faces, joined
        // through shared edges at it, form several groups (flood fill per vertex).
        let on_bad_edge: HashSet<u32> = nonmanifold.iter().flat_map(|e| [e.0, e.1]).collect();
        let mut bad_vertices = 0;
        for v in 0..n {
            let around: Vec<usize> = proper
                .iter()
                .copied()
                .filter(|&fi| faces[fi].contains(&v))
                .collect();
            if around.is_empty() {
                continue;
            }
            let mut seen = vec![false; around.len()];
            let mut groups = 0;
            for s in 0..around.len() {
                if seen[s] {
                    continue;
                }
                groups += 1;
                let mut stack = vec![s];
                seen[s] = true;
                while let Some(x) = stack.pop() {
                    for y in 0..around.len() {
                        let shared = faces[around[x]]
                            .iter()
                            .filter(|&&w| w != v && faces[around[y]].contains(&w))
                            .count();
                        if !seen[y] && shared > 0 {
                            seen[y] = true;
                            stack.push(y);
                        }
                    }
                }
            }
            if groups > 1 || on_bad_edge.contains(&v) {
                bad_vertices += 1;
            }
        }
        let what = format!("trial {trial}: {faces:?}");
        assert_eq!(r.edges, edge.len(), "{what}");
        assert_eq!(r.boundary_edges, boundary, "{what}");
        assert_eq!(r.nonmanifold_edges, nonmanifold.len(), "{what}");
        assert_eq!(r.nonmanifold_vertices, bad_vertices, "{what}");
        assert_eq!(r.consistently_oriented, oriented, "{what}");
    }
}
