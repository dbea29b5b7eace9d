//! Correspondence between shapes on real assets: `adf match` against ground truth (the lion
//! poses of ../shared/matching), robustness to rigid motion, scale and renumbering, the
//! scorer's own invariants, geodesics against exact answers, and errors for bad input.

use adf::correspondence::score::{mirror_map, score_map};
use adf::correspondence::{MatchOptions, Shape, match_shapes};
use adf::geodesic::HeatGeodesics;
use adf::mesh::{Components, TriMesh};
use adf::progress::Progress;
use std::path::{Path, PathBuf};
use std::process::Command;

fn shared(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared")
        .join(rel)
}

fn load(rel: &str) -> TriMesh {
    adf::mesh::load(shared(rel))
        .unwrap()
        .prepare(Components::Largest, false)
        .unwrap()
        .mesh
}

fn truth(rel: &str) -> Vec<i64> {
    adf::output::read_npy_indices(&shared(rel)).unwrap()
}

/// Matches target to source and scores the map against `truth` (None: identity).
fn error_of(source: &TriMesh, target: &TriMesh, truth: Option<&[i64]>) -> (f64, Option<f64>) {
    let options = MatchOptions::default();
    let hidden = Progress::hidden();
    let s = Shape::new(source, &options, &hidden).unwrap();
    let t = Shape::new(target, &options, &hidden).unwrap();
    let m = match_shapes(&s, &t, &options, &hidden).unwrap();
    assert_eq!(m.p2p.len(), target.num_vertices());
    assert_eq!(m.p2p_reverse.len(), source.num_vertices());
    let map: Vec<i64> = m.p2p.iter().map(|&v| v as i64).collect();
    let score = score_map(source, &map, truth).unwrap();
    (score.mean_error, score.flips)
}

/// The same triangulation in another pose (ground truth: the identity) and the same pose
/// remeshed and renumbered: errors (÷ √area) measured 0.0040 and 0.0125; no symmetric flip.
#[test]
fn lion_poses_match_their_ground_truth() {
    let source = load("meshes/poses/lion/lion_ref.obj");
    let (same, flips) = error_of(&source, &load("meshes/poses/lion/lion_pose03.obj"), None);
    assert!(same < 0.01, "same triangulation: mean error {same}");
    assert!(flips.unwrap() < 0.05, "flips {flips:?}");
    let gt = truth("matching/lion_remeshed/lion_pose03_remeshed.gt.npy");
    let (remeshed, flips) = error_of(
        &source,
        &load("matching/lion_remeshed/lion_pose03_remeshed.obj"),
        Some(&gt),
    );
    assert!(remeshed < 0.025, "remeshed: mean error {remeshed}");
    assert!(flips.unwrap() < 0.05, "flips {flips:?}");
}

/// A rotated, ×100 scaled and renumbered target gives the same error within 0.002.
#[test]
fn a_moved_scaled_renumbered_target_matches_as_well() {
    let source = load("meshes/poses/lion/lion_ref.obj");
    let target = load("meshes/poses/lion/lion_pose05.obj");
    let (base, _) = error_of(&source, &target, None);
    // Rotation about a tilted axis, ×100, and a shift.
    let (c, s) = (0.6f64.cos(), 0.6f64.sin());
    let n = target.num_vertices();
    // A renumbering: vertex i of the target becomes vertex order[i] of the moved copy.
    let order: Vec<usize> = (0..n).map(|i| (i * 7919) % n).collect();
    assert_eq!(gcd(7919, n), 1);
    let mut positions = vec![[0.0; 3]; n];
    for (i, p) in target.positions.iter().enumerate() {
        let r = [c * p[0] - s * p[1], s * p[0] + c * p[1], p[2]];
        let r = [r[0], c * r[1] - s * r[2], s * r[1] + c * r[2]];
        positions[order[i]] = [100.0 * r[0] + 3.0, 100.0 * r[1] - 7.0, 100.0 * r[2] + 1.0];
    }
    let moved = TriMesh::new(positions, renumbered(&target.faces, &order), "moved").unwrap();
    // Truth for the moved copy: its vertex order[i] is the source's vertex i.
    let mut gt = vec![0i64; n];
    for (i, &o) in order.iter().enumerate() {
        gt[o] = i as i64;
    }
    let (after, _) = error_of(&source, &moved, Some(&gt));
    eprintln!("mean error {base:.5} before, {after:.5} after moving, scaling and renumbering");
    assert!(
        (after - base).abs() <= 0.002,
        "error {base} before, {after} after moving, scaling and renumbering"
    );
}

/// Beyond the lion: a symmetric shape of another class (homer) against a copy made as another
/// scan would differ — subdivided (4× the vertices), Gaussian noise of 0.1 × each vertex's
/// mean edge length per coordinate, rotated, ×7, renumbered; the truth of a copy's vertex the
/// original vertex nearest to it before the noise. Measured 0.0058 with 0.5% flips
/// (`benches/match_copies.py` runs every shape this way).
#[test]
fn a_noisy_finer_copy_of_another_symmetric_shape_matches_without_a_flip() {
    let source = load("meshes/shapes/homer.obj");
    let fine = adf::mesh::subdivided(&source, 1);
    let n = fine.num_vertices();
    let truth: Vec<i64> = fine
        .positions
        .iter()
        .map(|p| {
            let d = |q: &[f64; 3]| (0..3).map(|i| (p[i] - q[i]).powi(2)).sum::<f64>();
            (0..source.num_vertices())
                .min_by(|&a, &b| d(&source.positions[a]).total_cmp(&d(&source.positions[b])))
                .unwrap() as i64
        })
        .collect();
    let mut edge_sum = vec![0.0; n];
    let mut edge_count = vec![0usize; n];
    for f in &fine.faces {
        for e in 0..3 {
            let (a, b) = (f[e] as usize, f[(e + 1) % 3] as usize);
            let (p, q) = (fine.positions[a], fine.positions[b]);
            let length = (0..3).map(|i| (p[i] - q[i]).powi(2)).sum::<f64>().sqrt();
            for v in [a, b] {
                edge_sum[v] += length;
                edge_count[v] += 1;
            }
        }
    }
    // Gaussian noise by Box–Muller from a SplitMix64 stream (reproducible).
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    let mut uniform = || {
        state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut gaussian = || {
        let (u, v) = (uniform().max(1e-300), uniform());
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    };
    let (c, s) = (0.9f64.cos(), 0.9f64.sin());
    let order: Vec<usize> = (0..n).map(|i| (i * 7919) % n).collect();
    assert_eq!(gcd(7919, n), 1);
    let mut positions = vec![[0.0; 3]; n];
    let mut gt = vec![0i64; n];
    for (i, p) in fine.positions.iter().enumerate() {
        let sigma = 0.1 * edge_sum[i] / edge_count[i] as f64;
        let p = p.map(|x| x + sigma * gaussian());
        let r = [c * p[0] + s * p[2], p[1], -s * p[0] + c * p[2]];
        let r = [c * r[0] - s * r[1], s * r[0] + c * r[1], r[2]];
        positions[order[i]] = r.map(|x| 7.0 * x + 2.0);
        gt[order[i]] = truth[i];
    }
    let copy = TriMesh::new(positions, renumbered(&fine.faces, &order), "noisy copy").unwrap();
    let (error, flips) = error_of(&source, &copy, Some(&gt));
    eprintln!("homer against its noisy, finer copy: mean error {error:.4}, flips {flips:?}");
    assert!(error < 0.015, "mean error {error}");
    assert!(flips.unwrap() < 0.03, "flips {flips:?}");
}

/// Faces with vertex v renamed `order[v]`.
fn renumbered(faces: &[[u32; 3]], order: &[usize]) -> Vec<[u32; 3]> {
    faces
        .iter()
        .map(|f| f.map(|v| order[v as usize] as u32))
        .collect()
}

fn gcd(a: usize, b: usize) -> usize {
    if b == 0 { a } else { gcd(b, a % b) }
}

/// The scorer: the identity scores 0 with no flips; the lion's mirror map (its left–right
/// reflection, found from its own geometry) scores as flips almost everywhere off the plane.
#[test]
fn the_identity_scores_zero_and_the_mirror_scores_as_flips() {
    let lion = load("meshes/poses/lion/lion_ref.obj");
    let identity: Vec<i64> = (0..lion.num_vertices() as i64).collect();
    let s = score_map(&lion, &identity, None).unwrap();
    assert_eq!(s.mean_error, 0.0);
    assert_eq!(s.flips, Some(0.0));
    assert_eq!(s.within[0].1, 1.0);
    let (mirror, misfit) = mirror_map(&lion).expect("the lion is left-right symmetric");
    assert!(misfit < 0.01, "mirror misfit {misfit}");
    let mirrored: Vec<i64> = mirror.iter().map(|&v| v as i64).collect();
    let m = score_map(&lion, &mirrored, None).unwrap();
    assert!(
        m.flips.unwrap() > 0.8,
        "flips of the mirror map: {:?}",
        m.flips
    );
    assert!(
        m.mean_error > 0.05,
        "the mirror map's error {}",
        m.mean_error
    );
    // Bad maps are refused with the entry named.
    let mut bad = identity.clone();
    bad[3] = lion.num_vertices() as i64;
    let e = score_map(&lion, &bad, None).unwrap_err().to_string();
    assert!(e.contains("entry 3"), "{e}");
}

/// Geodesics on a real, sliver-filled mesh behave as a metric: each source's distance to
/// itself is 0, distances are symmetric to the method's accuracy (2% of √area), and the
/// triangle inequality holds on the sources' triples.
#[test]
fn geodesics_are_symmetric_and_metric_on_a_deformed_pose() {
    let mesh = load("meshes/poses/lion/lion_pose03.obj");
    let g = HeatGeodesics::new(&mesh).unwrap();
    assert!(
        g.flips() > 0,
        "this pose's sliver triangles need intrinsic flips"
    );
    let sources = [4682u32, 4147, 4937, 1336, 1821];
    let d = g.distances_from_each(&sources).unwrap();
    let scale = mesh.area().sqrt();
    for (i, &a) in sources.iter().enumerate() {
        assert_eq!(d[(a as usize, i)], 0.0);
        for (j, &b) in sources.iter().enumerate() {
            let (ab, ba) = (d[(b as usize, i)], d[(a as usize, j)]);
            assert!((ab - ba).abs() < 0.02 * scale, "{a}–{b}: {ab} vs {ba}");
            for &c in &sources {
                assert!(
                    d[(c as usize, i)] <= ab + d[(c as usize, j)] + 0.02 * scale,
                    "triangle inequality {a} {b} {c}"
                );
            }
        }
    }
}

/// Meshes too small to match get an error naming the problem, never a panic.
#[test]
fn degenerate_meshes_are_refused() {
    let options = MatchOptions::default();
    let hidden = Progress::hidden();
    let tri = TriMesh::new(
        vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
        vec![[0, 1, 2]],
        "one triangle",
    )
    .unwrap();
    let e = Shape::new(&tri, &options, &hidden)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("too few"), "{e}");
    let small = adf::mesh::icosphere(1);
    let e = Shape::new(&small, &options, &hidden)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("too few"), "{e}");
}

/// Shapes prepared side by side come back in the meshes' order, each the same as
/// `Shape::new` with its share of the threads (half each for near-equal sizes, all of them
/// for the larger of two far apart), and a mesh that cannot be matched gives its error in
/// its own place without spoiling the others.
#[test]
fn shapes_prepared_side_by_side_equal_shapes_prepared_alone() {
    let hidden = Progress::hidden();
    let mut options = MatchOptions::default();
    options.eigen.threads = 2;
    let (a, b) = (
        load("meshes/poses/lion/lion_ref.obj"),
        load("meshes/poses/lion/lion_pose05.obj"),
    );
    let small = adf::mesh::icosphere(1);
    let shapes = Shape::many(&[&a, &b, &small, &a], &options, &hidden);
    assert_eq!(shapes.len(), 4);
    let with_threads = |m: &TriMesh, threads: usize| {
        let mut o = options.clone();
        o.eigen.threads = threads;
        Shape::new(m, &o, &hidden).unwrap()
    };
    let e = shapes[2].as_ref().err().unwrap().to_string();
    assert!(e.contains("too few"), "{e}");
    for (side_by_side, expected) in [
        (&shapes[0], with_threads(&a, 1)),
        (&shapes[1], with_threads(&b, 1)),
        (&shapes[3], with_threads(&a, 2)),
    ] {
        let got = side_by_side.as_ref().unwrap();
        assert_eq!(got.basis.values, expected.basis.values);
        assert_eq!(got.landmarks.vertices, expected.landmarks.vertices);
        assert_eq!(got.landmarks.distances, expected.landmarks.distances);
        assert_eq!(got.spread, expected.spread);
        assert!(got.descriptors == expected.descriptors);
    }
}

fn adf_bin() -> &'static str {
    env!("CARGO_BIN_EXE_adf")
}

/// Runs an `adf` command that must succeed (its stderr shown where it does not).
fn run_ok(command: &mut Command) -> std::process::Output {
    let out = command.output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// `adf match SOURCE TARGET --out OUT --quiet`, which must succeed: the map it wrote.
fn match_files(source: &Path, target: &Path, out: &Path) -> Vec<i64> {
    run_ok(
        Command::new(adf_bin())
            .arg("match")
            .arg(source)
            .arg(target)
            .arg("--out")
            .arg(out)
            .arg("--quiet"),
    );
    adf::output::read_npy_indices(out).unwrap()
}

/// `adf match SOURCE TARGET --out MAP.npy` in exactly that form: an int64 map of the
/// target's length into the source; `adf evaluate` scores it; bad inputs exit 3 or 4 with
/// the file named.
#[test]
fn the_command_line_matches_and_scores() {
    let dir = tempfile::tempdir().unwrap();
    let map = dir.path().join("map.npy");
    let source = shared("meshes/poses/lion/lion_ref.obj");
    let target = shared("matching/lion_remeshed/lion_pose03_remeshed.obj");
    let m = match_files(&source, &target, &map);
    assert_eq!(m.len(), 7325);
    assert!(m.iter().all(|&v| (0..5000).contains(&v)));
    let out = run_ok(
        Command::new(adf_bin())
            .args(["evaluate", "--json", "--quiet", "--map"])
            .arg(&map)
            .arg("--source")
            .arg(&source)
            .arg("--truth")
            .arg(shared("matching/lion_remeshed/lion_pose03_remeshed.gt.npy")),
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(v["score"]["mean_error"].as_f64().unwrap() < 0.025, "{v}");
    // An entry that is no vertex (−5) is refused with the entry named, not skipped.
    let mut bad = m.clone();
    bad[7] = -5;
    let bad_map = dir.path().join("bad.npy");
    adf::output::write_npy_i64(&bad_map, &bad).unwrap();
    let out = Command::new(adf_bin())
        .args(["evaluate", "--quiet", "--map"])
        .arg(&bad_map)
        .arg("--source")
        .arg(&source)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(4), "{stderr}");
    assert!(stderr.contains("entry 7 is -5"), "{stderr}");
    // A file that is no mesh, and a missing one.
    let junk = dir.path().join("junk.obj");
    std::fs::write(&junk, "this is not a mesh\n").unwrap();
    for bad in [junk.clone(), dir.path().join("missing.obj")] {
        let out = Command::new(adf_bin())
            .arg("match")
            .arg(&source)
            .arg(&bad)
            .arg("--out")
            .arg(dir.path().join("x.npy"))
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(3), "{stderr}");
        assert!(
            stderr.contains(bad.file_name().unwrap().to_str().unwrap()),
            "{stderr}"
        );
    }
    // The map is never written over an input.
    let out = Command::new(adf_bin())
        .arg("match")
        .arg(&source)
        .arg(&target)
        .arg("--out")
        .arg(&source)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(4));
}

/// One source against several targets (`--out-dir`): the source's side computed once, each
/// target's map, reverse map and functional map written under its own name, and each map the
/// one that target gets matched alone (the first target is prepared beside the source, the
/// next two beside each other, all of one size, so each shape's solve has the same threads).
#[test]
fn one_source_against_several_targets_gives_each_its_own_map() {
    let dir = tempfile::tempdir().unwrap();
    let source = shared("meshes/poses/lion/lion_ref.obj");
    let targets: Vec<PathBuf> = [1, 2, 3]
        .iter()
        .map(|i| shared(&format!("meshes/poses/lion/lion_pose0{i}.obj")))
        .collect();
    let out_dir = dir.path().join("maps");
    let run = run_ok(
        Command::new(adf_bin())
            .arg("match")
            .arg(&source)
            .args(&targets)
            .arg("--out-dir")
            .arg(&out_dir)
            .args(["--json", "--quiet"]),
    );
    let summary: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    let matches = summary["matches"].as_array().unwrap();
    assert_eq!(matches.len(), 3);
    for (i, (target, reported)) in targets.iter().zip(matches).enumerate() {
        assert_eq!(reported["target"], target.display().to_string(), "{i}");
        let stem = target.file_stem().unwrap().to_str().unwrap();
        let map = adf::output::read_npy_indices(&out_dir.join(format!("{stem}.npy"))).unwrap();
        let reverse =
            adf::output::read_npy_indices(&out_dir.join(format!("{stem}.reverse.npy"))).unwrap();
        assert!(out_dir.join(format!("{stem}.fmap.npy")).exists());
        assert_eq!((map.len(), reverse.len()), (5000, 5000));
        let alone = match_files(&source, target, &dir.path().join("alone.npy"));
        assert!(
            map == alone,
            "{stem}: the map differs from the one matched alone"
        );
        // Poses of one triangulation: the identity is the truth.
        let score = score_map(&load("meshes/poses/lion/lion_ref.obj"), &map, None).unwrap();
        assert!(score.mean_error < 0.03, "{stem}: {}", score.mean_error);
    }
}

/// The cases the issue names besides poses and remeshing, through the command line: a target
/// with five small holes and a stray part (a tetrahedron beside it) is matched on its
/// largest part, the dropped vertices −1 in the file's numbering; a source four times finer
/// (subdivided, its first vertices the original ones) matches as well. Measured: 0.0191 and
/// 0.0223 against 0.0206 for the plain pair (pose07).
#[test]
fn holes_a_stray_part_and_a_finer_source_match_as_well() {
    let dir = tempfile::tempdir().unwrap();
    let reference = load("meshes/poses/lion/lion_ref.obj");
    let pose = load("meshes/poses/lion/lion_pose07.obj");
    let n = pose.num_vertices();
    let run = |source: &Path, target: &Path, name: &str| -> Vec<i64> {
        match_files(source, target, &dir.path().join(name))
    };
    let error = |source: &TriMesh, map: &[i64], truth: &[i64]| {
        score_map(source, map, Some(truth)).unwrap().mean_error
    };
    let plain = {
        let map = run(
            &shared("meshes/poses/lion/lion_ref.obj"),
            &shared("meshes/poses/lion/lion_pose07.obj"),
            "plain.npy",
        );
        error(&reference, &map, &(0..n as i64).collect::<Vec<_>>())
    };

    // Holes: the faces about five vertices removed (those vertices then belong to no face);
    // the stray part: a small tetrahedron off the lion's bounding box.
    let holes = [17u32, 1203, 2500, 3777, 4901];
    let mut positions = pose.positions.clone();
    let mut faces: Vec<[u32; 3]> = pose
        .faces
        .iter()
        .filter(|f| !f.iter().any(|v| holes.contains(v)))
        .copied()
        .collect();
    let high = [0, 1, 2].map(|d| pose.positions.iter().map(|p| p[d]).fold(f64::MIN, f64::max));
    for corner in [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
    ] {
        positions.push([0, 1, 2].map(|d| high[d] + 0.3 + 0.05 * corner[d]));
    }
    let t = n as u32;
    faces.extend([
        [t, t + 2, t + 1],
        [t, t + 1, t + 3],
        [t, t + 3, t + 2],
        [t + 1, t + 2, t + 3],
    ]);
    let flawed = dir.path().join("flawed.obj");
    adf::output::write_obj(&flawed, &TriMesh::new(positions, faces, "flawed").unwrap()).unwrap();
    let map = run(
        &shared("meshes/poses/lion/lion_ref.obj"),
        &flawed,
        "flawed.npy",
    );
    assert_eq!(map.len(), n + 4);
    for v in holes.iter().map(|&v| v as usize).chain(n..n + 4) {
        assert_eq!(
            map[v], -1,
            "vertex {v} is in no face of the lion's largest part"
        );
    }
    assert_eq!(map.iter().filter(|&&v| v < 0).count(), holes.len() + 4);
    let mut truth: Vec<i64> = (0..n as i64).collect();
    truth.extend([-1; 4]);
    let with_holes = error(&reference, &map, &truth);

    // A source four times finer: its vertex i < 5000 is the reference's vertex i.
    let fine = adf::mesh::subdivided(&reference, 1);
    assert_eq!(fine.positions[..n], reference.positions[..]);
    let fine_path = dir.path().join("fine.obj");
    adf::output::write_obj(&fine_path, &fine).unwrap();
    let map = run(
        &fine_path,
        &shared("meshes/poses/lion/lion_pose07.obj"),
        "fine.npy",
    );
    let finer = error(&fine, &map, &(0..n as i64).collect::<Vec<_>>());
    eprintln!(
        "mean error: plain {plain:.4}, holes and a stray part {with_holes:.4}, source 4× finer {finer:.4}"
    );
    for (what, e) in [
        ("holes and a stray part", with_holes),
        ("a 4× finer source", finer),
    ] {
        assert!(
            e < 0.03 && e < plain + 0.005,
            "{what}: mean error {e} against {plain}"
        );
    }
}

/// `adf geodesic` writes distances in the file's numbering and refuses a vertex that does
/// not exist.
#[test]
fn the_command_line_computes_geodesics() {
    let dir = tempfile::tempdir().unwrap();
    let out_path = dir.path().join("d.npy");
    let sphere = dir.path().join("sphere.obj");
    adf::output::write_obj(&sphere, &adf::mesh::icosphere(4)).unwrap();
    run_ok(
        Command::new(adf_bin())
            .arg("geodesic")
            .arg(&sphere)
            .args(["--from", "0", "--quiet", "--out"])
            .arg(&out_path),
    );
    let (shape, d) = adf::output::read_npy(&out_path).unwrap();
    assert_eq!(shape, vec![2562]);
    let far = d.iter().cloned().fold(0.0, f64::max);
    assert!(
        (far - std::f64::consts::PI).abs() < 0.03 * std::f64::consts::PI,
        "{far}"
    );
    let out = Command::new(adf_bin())
        .arg("geodesic")
        .arg(&sphere)
        .args(["--from", "99999", "--out"])
        .arg(&out_path)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(4));
    assert!(String::from_utf8_lossy(&out.stderr).contains("99999"));
}
