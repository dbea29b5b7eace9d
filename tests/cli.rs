//! The `adf` binary: outputs, JSON summaries, exit codes and error messages.

mod common;

use std::path::Path;
use std::process::{Command, Output};

fn adf(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_adf"))
        .args(args)
        .output()
        .unwrap()
}

fn stdout_json(o: &Output) -> serde_json::Value {
    assert!(
        o.status.success(),
        "adf failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).expect("stdout is one JSON document")
}

fn spot() -> String {
    concat!(env!("CARGO_MANIFEST_DIR"), "/assets/spot.obj").to_string()
}

#[test]
fn info_json_reports_topology() {
    let v = stdout_json(&adf(&["info", &spot(), "--json"]));
    assert_eq!(v["vertices"], 2930);
    assert_eq!(v["faces"], 5856);
    assert_eq!(v["genus"], 0);
    assert_eq!(v["euler"], 2);
    assert_eq!(v["closed_manifold"], true);
    let open = stdout_json(&adf(&[
        "info",
        common::shared_mesh("flawed/alligator.obj")
            .to_str()
            .unwrap(),
        "--json",
    ]));
    assert_eq!(open["boundary_edges"], 433);
    assert!(open["genus"].is_null());
}

#[test]
fn eigen_writes_npy_and_a_json_summary() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("eig");
    let o = adf(&[
        "eigen",
        &spot(),
        "-k",
        "24",
        "--out",
        out.to_str().unwrap(),
        "--json",
        "--quiet",
    ]);
    let v = stdout_json(&o);
    assert_eq!(v["k"], 24);
    assert_eq!(v["vertices"], 2930);
    assert_eq!(v["backend"], "cpu");
    assert_eq!(v["eigenvalues"].as_array().unwrap().len(), 24);
    assert!(v["max_relative_residual"].as_f64().unwrap() <= 1e-8);
    for key in ["operator", "solve", "total"] {
        assert!(v["seconds"][key].as_f64().unwrap() >= 0.0, "seconds.{key}");
    }
    // Every figure names the machine it came from.
    let simd = v["machine"]["simd"].as_str().unwrap();
    assert!(["AVX-512", "AVX2", "baseline"].contains(&simd), "{simd}");
    assert!(v["machine"]["cores"].as_u64().unwrap() >= 1);
    assert!(!v["machine"]["cpu"].as_str().unwrap().is_empty());
    let (shape, evals) = adf::output::read_npy(&out.join("evals.npy")).unwrap();
    assert_eq!(shape, vec![24]);
    // serde_json's default float parsing may differ from the text by one ulp.
    assert!((evals[5] - v["eigenvalues"][5].as_f64().unwrap()).abs() <= 1e-14 * evals[5]);
    let (shape, evecs) = adf::output::read_npy(&out.join("evecs.npy")).unwrap();
    assert_eq!(shape, vec![2930, 24]);
    // Column 0 is the constant eigenvector: C order means stride 24 between its entries.
    let c0: Vec<f64> = (0..2930).map(|i| evecs[i * 24]).collect();
    let spread = c0.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
        - c0.iter().cloned().fold(f64::INFINITY, f64::min);
    assert!(
        spread < 1e-6 * c0[0].abs(),
        "φ₀ is not constant: spread {spread}"
    );
}

#[test]
fn field_writes_npy_and_ply_and_reports_each_t() {
    let dir = tempfile::tempdir().unwrap();
    let npy = dir.path().join("adf.npy");
    let v = stdout_json(&adf(&[
        "field",
        &spot(),
        "-t",
        "1",
        "-t",
        "0.25",
        "--out",
        npy.to_str().unwrap(),
        "--json",
    ]));
    let fields = v["fields"].as_array().unwrap();
    assert_eq!(fields.len(), 2);
    assert!(
        fields[1]["eigenpairs_used"].as_u64().unwrap()
            > fields[0]["eigenpairs_used"].as_u64().unwrap()
    );
    assert!(!fields[0]["feature_points"].as_array().unwrap().is_empty());
    let (shape, data) = adf::output::read_npy(&npy).unwrap();
    assert_eq!(shape, vec![2930, 2]);
    let mean0 = (0..2930).map(|i| data[2 * i]).sum::<f64>() / 2930.0;
    assert!((mean0 - fields[0]["mean"].as_f64().unwrap()).abs() < 1e-12);
    let ply = dir.path().join("adf.ply");
    let o = adf(&[
        "field",
        &spot(),
        "-t",
        "0.5",
        "--out",
        ply.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success());
    let back = adf::mesh::load(&ply).unwrap();
    assert_eq!(back.num_vertices(), 2930);
    let bytes = std::fs::read(&ply).unwrap();
    assert!(String::from_utf8_lossy(&bytes[..400]).contains("property float adf_t0.5"));
}

fn expect_error(args: &[&str], code: i32, needles: &[&str]) {
    let o = adf(args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(code), "exit code for {args:?}: {err}");
    assert_eq!(err.lines().count(), 1, "one-line error expected: {err}");
    assert!(!err.contains("panicked"), "{err}");
    for n in needles {
        assert!(err.contains(n), "'{n}' missing from: {err}");
    }
}

#[test]
fn bad_input_exits_non_zero_with_a_one_line_message() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let put = |name: &str, text: &[u8]| {
        let p = d.join(name);
        std::fs::write(&p, text).unwrap();
        p.to_str().unwrap().to_string()
    };
    let missing = d.join("nope.obj");
    expect_error(
        &["info", missing.to_str().unwrap()],
        3,
        &["nope.obj", "cannot read"],
    );
    let bad_index = put("bad.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n");
    expect_error(
        &["eigen", &bad_index, "-k", "2"],
        3,
        &["bad.obj", "vertex 9"],
    );
    let nan = put("nan.off", b"OFF\n3 1 0\n0 0 0\nnan 0 0\n0 1 0\n3 0 1 2\n");
    expect_error(&["field", &nan, "-t", "1"], 3, &["nan.off", "non-finite"]);
    let empty = put("empty.ply", b"");
    expect_error(&["info", &empty], 3, &["empty.ply", "not a PLY file"]);
    let empty_obj = put("empty.obj", b"# nothing\n");
    expect_error(&["info", &empty_obj], 3, &["empty.obj", "no vertices"]);
    expect_error(
        &["eigen", &spot(), "-k", "5000"],
        4,
        &["only 2930 vertices"],
    );
    expect_error(&["field", &spot(), "-t", "-1"], 4, &["-t must be positive"]);
    expect_error(
        &["segment", &spot(), "--cuts", "necks"],
        4,
        &["--cuts must be concave, profile or paper", "\"necks\""],
    );
    expect_error(
        &["skeleton", &spot(), "--limb-ends", "tips"],
        4,
        &["--limb-ends must be tip or paper"],
    );
    // Past t = ln(1/δ) no eigenpair has weight δ: an error, not an ADF of zeros.
    expect_error(
        &["field", &spot(), "-t", "5"],
        4,
        &["sums no eigenpair", "t ≤ ln(1/δ) = 4.605"],
    );
    let cow = common::shared_mesh("flawed/cow.obj");
    expect_error(
        &["eigen", cow.to_str().unwrap(), "-k", "10"],
        3,
        &["cow.obj", "not a manifold"],
    );
    // An output path equal to the input is refused, and the input is untouched.
    let copy = put("copy.obj", &std::fs::read(spot()).unwrap());
    let before = std::fs::read(&copy).unwrap();
    expect_error(
        &["field", &copy, "-t", "1", "--out", &copy],
        4,
        &["refusing to overwrite"],
    );
    assert_eq!(std::fs::read(&copy).unwrap(), before);
    // A mesh too coarse for the requested scale says what is possible.
    let tiny = d.join("tiny.obj");
    adf::output::write_obj(&tiny, &adf::mesh::icosphere(1)).unwrap();
    expect_error(
        &["field", tiny.to_str().unwrap(), "-t", "0.001"],
        4,
        &[
            "only 42 vertices",
            "larger t",
            "smallest t these 42 eigenpairs support",
        ],
    );
    // … and the t it names does work.
    let o = adf(&["field", tiny.to_str().unwrap(), "-t", "0.001", "--quiet"]);
    let e = String::from_utf8_lossy(&o.stderr);
    let t_ok = e
        .split("support is about ")
        .nth(1)
        .and_then(|r| r.split(';').next())
        .unwrap()
        .to_string();
    let o = adf(&["field", tiny.to_str().unwrap(), "-t", &t_ok, "--quiet"]);
    assert!(
        o.status.success(),
        "t = {t_ok}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let wrong_ext = d.join("out.txt");
    expect_error(
        &[
            "field",
            &spot(),
            "-t",
            "1",
            "--out",
            wrong_ext.to_str().unwrap(),
        ],
        4,
        &[".npy or .ply"],
    );
}

/// `adf` with every Vulkan driver hidden: a machine without a GPU driver.
fn adf_without_gpu_driver(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_adf"))
        .args(args)
        .env("VK_ICD_FILENAMES", "/nonexistent")
        .env("VK_DRIVER_FILES", "/nonexistent")
        .env_remove("ADF_ADAPTER")
        .output()
        .unwrap()
}

/// Width and height of a PNG, and its pixels.
fn read_png(path: &Path) -> (u32, u32, Vec<u8>) {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    buf.truncate(info.buffer_size());
    (info.width, info.height, buf)
}

#[test]
fn demo_runs_the_pipeline_on_the_shipped_mesh_without_a_gpu_driver() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("demo");
    let v = stdout_json(&adf_without_gpu_driver(&[
        "demo",
        "--out",
        out.to_str().unwrap(),
        "--json",
        "--quiet",
    ]));
    for f in v["outputs"].as_array().unwrap() {
        let p = out.join(f.as_str().unwrap());
        assert!(Path::new(&p).is_file(), "missing {}", p.display());
    }
    assert_eq!(v["field"]["fields"].as_array().unwrap().len(), 3);
    // Every picture drawn, on the CPU: the Figure 3 sheet of three t side by side.
    assert_eq!(v["pictures"]["renderer"], "cpu");
    let (w, h, sheet) = read_png(&out.join("adf_sheet.png"));
    assert_eq!((w, h), (3 * 640, 480));
    let panel = |k: u32| -> Vec<u8> {
        (0..h)
            .flat_map(|y| {
                let row = (4 * (y * w + k * 640)) as usize;
                sheet[row..row + 4 * 640].to_vec()
            })
            .collect()
    };
    assert!(
        panel(0) != panel(1) && panel(1) != panel(2),
        "each t its own picture"
    );
    for name in ["skeleton.png", "segments.png"] {
        let (_, _, px) = read_png(&out.join(name));
        assert!(
            px.chunks(4).any(|p| p[..3] == adf::render::BONE),
            "{name}: skeleton drawn"
        );
    }
}

#[test]
fn render_sheet_of_several_t_and_the_renderer_flag() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).to_str().unwrap().to_string();
    let ok = |o: Output| assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let size = ["--size", "320x240", "--renderer", "cpu", "--quiet"];
    ok(adf(&[
        &[
            "render",
            &spot(),
            "-t",
            "2",
            "-t",
            "0.5",
            "-t",
            "1/32",
            "--sheet",
            "--out",
            &p("sheet.png"),
        ][..],
        &size[..],
    ]
    .concat()));
    let (w, h, sheet) = read_png(Path::new(&p("sheet.png")));
    assert_eq!((w, h), (960, 240));
    // Each panel is the picture of its own t (own range and legend), in one view.
    for (k, t) in ["2", "0.5", "1/32"].iter().enumerate() {
        let single = p(&format!("t{k}.png"));
        ok(adf(&[
            &["render", &spot(), "-t", t, "--out", &single][..],
            &size[..],
        ]
        .concat()));
        let (_, _, one) = read_png(Path::new(&single));
        let mut differing = 0usize;
        for y in 0..240usize {
            for x in 0..320usize {
                let a = &one[4 * (y * 320 + x)..4 * (y * 320 + x) + 3];
                let i = 4 * (y * 960 + k * 320 + x);
                let b = &sheet[i..i + 3];
                differing += a.iter().zip(b).any(|(u, v)| u.abs_diff(*v) > 2) as usize;
            }
        }
        // The legend column may be wider on the sheet (one width for all panels), which
        // frames the mesh a little smaller: compare loosely.
        assert!(
            differing < 320 * 240 / 4,
            "panel {k} (t = {t}) vs its own picture: {differing} px"
        );
    }
    // Several -t without --sheet is refused with the fix; --renderer gpu without a driver says
    // what to do instead, and auto falls back to the CPU.
    let o = adf(&[
        "render",
        &spot(),
        "-t",
        "2",
        "-t",
        "1",
        "--out",
        &p("x.png"),
    ]);
    assert_eq!(o.status.code(), Some(4));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--sheet"));
    let o = adf_without_gpu_driver(&["render", &spot(), "--renderer", "gpu", "--out", &p("x.png")]);
    assert_eq!(o.status.code(), Some(5));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--renderer cpu"));
    assert!(!Path::new(&p("x.png")).exists());
    let o = adf_without_gpu_driver(&["render", &spot(), "--json", "--quiet", "--out", &p("y.png")]);
    assert_eq!(stdout_json(&o)["renderer"], "cpu");
    let o = adf(&["render", &spot(), "-t", "1/0x", "--out", &p("x.png")]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("fraction such as 1/32"));
}

#[test]
fn gpu_backend_from_the_command_line() {
    // A missing adapter is a clear error pointing at the CPU backend, exit code 5.
    let o = adf(&[
        "eigen",
        &spot(),
        "-k",
        "20",
        "--backend",
        "gpu",
        "--adapter",
        "no-such-adapter-xyz",
        "--quiet",
    ]);
    assert_eq!(o.status.code(), Some(5));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("no-such-adapter-xyz") && err.contains("--backend cpu"),
        "{err}"
    );
    // With an adapter: the JSON names it and agrees with the CPU backend.
    if !common::gpu_available() {
        return;
    }
    let g = stdout_json(&adf(&[
        "eigen",
        &spot(),
        "-k",
        "30",
        "--backend",
        "gpu",
        "--json",
        "--quiet",
    ]));
    let c = stdout_json(&adf(&["eigen", &spot(), "-k", "30", "--json", "--quiet"]));
    assert_eq!(g["backend"], "gpu");
    let it = &g["solver"]["iterative"];
    assert!(
        it["adapter"]["name"]
            .as_str()
            .is_some_and(|s| !s.is_empty())
    );
    assert!(it["device_bytes"].as_u64().unwrap() > 0);
    assert!(g["max_relative_residual"].as_f64().unwrap() <= 1e-4);
    let (ge, ce) = (
        g["eigenvalues"].as_array().unwrap(),
        c["eigenvalues"].as_array().unwrap(),
    );
    for (a, b) in ge.iter().zip(ce).skip(1) {
        let (a, b) = (a.as_f64().unwrap(), b.as_f64().unwrap());
        assert!((a - b).abs() <= 1e-5 * b, "{a} vs {b}");
    }
}

#[test]
fn skeleton_segment_and_evaluate_from_the_command_line() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).to_str().unwrap().to_string();
    let v = stdout_json(&adf(&[
        "skeleton",
        &spot(),
        "--out",
        &p("s.json"),
        "--obj",
        &p("s.obj"),
        "--json",
        "--quiet",
    ]));
    assert_eq!(
        v["levels"].as_array().unwrap().len(),
        v["epsilons"].as_array().unwrap().len()
    );
    let skel: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(p("s.json")).unwrap()).unwrap();
    let nodes = skel["nodes"].as_array().unwrap();
    let bones = skel["bones"].as_array().unwrap();
    assert!(!bones.is_empty());
    assert_eq!(bones.len() as u64, v["bones"].as_u64().unwrap());
    for n in nodes {
        assert!(["joint", "improvement", "tip"].contains(&n["kind"].as_str().unwrap()));
        assert_eq!(n["position"].as_array().unwrap().len(), 3);
    }
    for b in bones {
        assert!(b["from"].as_u64().unwrap() < nodes.len() as u64);
        assert!(b["polyline"].as_array().unwrap().len() >= 2);
    }
    let obj = std::fs::read_to_string(p("s.obj")).unwrap();
    assert_eq!(
        obj.lines().filter(|l| l.starts_with("l ")).count(),
        bones.len()
    );

    let v = stdout_json(&adf(&[
        "segment",
        &spot(),
        "--out",
        &p("a.seg"),
        "--ply",
        &p("a.ply"),
        "--json",
        "--quiet",
    ]));
    let seg = std::fs::read_to_string(p("a.seg")).unwrap();
    assert_eq!(seg.lines().count(), 5856, "one label per face");
    let labels: std::collections::BTreeSet<u32> = seg.lines().map(|l| l.parse().unwrap()).collect();
    assert_eq!(labels.len() as u64, v["segments"].as_u64().unwrap());
    assert!(std::fs::read(p("a.ply")).unwrap().starts_with(b"ply\n"));

    // Against itself: all scores zero.
    let e = stdout_json(&adf(&[
        "evaluate",
        "--seg",
        &p("a.seg"),
        "--truth",
        &p("a.seg"),
        "--json",
    ]));
    assert_eq!(e["mean"]["rand_index_error"], 0.0);
    assert_eq!(e["mean"]["gce"], 0.0);
    // Wrong face count: exit 4; not a .seg: exit 3, naming the file.
    std::fs::write(p("short.seg"), "0\n1\n").unwrap();
    let o = adf(&["evaluate", "--seg", &p("a.seg"), "--truth", &p("short.seg")]);
    assert_eq!(o.status.code(), Some(4));
    std::fs::write(p("bad.seg"), "0\nleg\n").unwrap();
    let o = adf(&["evaluate", "--seg", &p("bad.seg"), "--truth", &p("a.seg")]);
    assert_eq!(o.status.code(), Some(3));
    assert!(String::from_utf8_lossy(&o.stderr).contains("bad.seg"));
    // An open mesh: a clear refusal.
    let o = adf(&[
        "skeleton",
        common::shared_mesh("flawed/alligator.obj")
            .to_str()
            .unwrap(),
        "--quiet",
    ]);
    assert_eq!(o.status.code(), Some(3));
    assert!(String::from_utf8_lossy(&o.stderr).contains("closed manifold"));
}

#[test]
fn render_and_png_shortcuts() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).to_str().unwrap().to_string();
    let png = |f: &str| {
        let bytes = std::fs::read(p(f)).unwrap();
        assert!(bytes.starts_with(b"\x89PNG\r\n\x1a\n"), "{f} is a PNG");
        // IHDR width and height.
        (
            u32::from_be_bytes(bytes[16..20].try_into().unwrap()),
            u32::from_be_bytes(bytes[20..24].try_into().unwrap()),
        )
    };
    let ok = |args: &[&str]| {
        let o = adf(args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    ok(&[
        "render",
        &spot(),
        "-t",
        "0.5",
        "--size",
        "320x200",
        "--out",
        &p("a.png"),
        "--quiet",
    ]);
    assert_eq!(png("a.png"), (320, 200));
    ok(&[
        "render",
        &spot(),
        "--eigenvector",
        "3",
        "--view",
        "30,10",
        "--size",
        "160x120",
        "--grid",
        "--out",
        &p("g.png"),
        "--quiet",
    ]);
    assert_eq!(png("g.png"), (320, 240), "2×2 contact sheet");
    ok(&[
        "skeleton",
        &spot(),
        "--out",
        &p("s.json"),
        "--png",
        &p("s.png"),
        "--quiet",
    ]);
    ok(&[
        "segment",
        &spot(),
        "--out",
        &p("l.seg"),
        "--png",
        &p("l.png"),
        "--quiet",
    ]);
    ok(&["field", &spot(), "-t", "1", "--png", &p("f.png"), "--quiet"]);
    for f in ["s.png", "l.png", "f.png"] {
        assert_eq!(png(f), (800, 600));
    }
    ok(&[
        "render",
        &spot(),
        "--segments",
        &p("l.seg"),
        "--skeleton",
        &p("s.json"),
        "--out",
        &p("r.png"),
        "--quiet",
    ]);
    // Bad requests: exit 4 with a message.
    let o = adf(&["render", &spot(), "--size", "big", "--out", &p("x.png")]);
    assert_eq!(o.status.code(), Some(4));
    let o = adf(&[
        "render",
        &spot(),
        "--view",
        "sideways",
        "--out",
        &p("x.png"),
    ]);
    assert_eq!(o.status.code(), Some(4));
    assert!(
        !dir.path().join("x.png").exists(),
        "nothing written on error"
    );
}

/// A temporary folder with a 40,962-vertex sphere `s.obj` and the path of an output folder.
fn sphere_40k_fixture() -> (tempfile::TempDir, std::path::PathBuf, std::path::PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let mesh = dir.path().join("s.obj");
    adf::output::write_obj(&mesh, &adf::mesh::icosphere(6)).unwrap();
    let out = dir.path().join("out");
    (dir, mesh, out)
}

/// `adf eigen MESH -k K --out OUT --quiet` in the background (stderr captured).
fn spawn_eigen(mesh: &Path, out: &Path, k: &str) -> std::process::Child {
    Command::new(env!("CARGO_BIN_EXE_adf"))
        .arg("eigen")
        .arg(mesh)
        .args(["-k", k, "--quiet", "--out"])
        .arg(out)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap()
}

#[test]
fn a_killed_run_leaves_the_previous_output_intact() {
    // evecs.npy of a 40,962-vertex sphere at k = 100 is 33 MB: kills at several moments,
    // some of them while it is being written, must leave the earlier file whole.
    let (_dir, mesh, out) = sphere_40k_fixture();
    let run = |k: &str| spawn_eigen(&mesh, &out, k);
    assert!(run("20").wait().unwrap().success());
    let evecs = out.join("evecs.npy");
    let before = std::fs::read(&evecs).unwrap();
    let (shape, _) = adf::output::read_npy(&evecs).unwrap();
    assert_eq!(shape, vec![40962, 20]);
    for delay_ms in [300u64, 900, 1500, 2100, 2700, 3300] {
        let mut child = run("100");
        std::thread::sleep(std::time::Duration::from_millis(delay_ms));
        let _ = child.kill();
        let status = child.wait().unwrap();
        // Either the old file (killed) or the complete new one (finished first, or killed
        // between its rename and its exit).
        let (shape, _) = adf::output::read_npy(&evecs).expect("evecs.npy is never truncated");
        if status.success() || shape == vec![40962, 100] {
            assert_eq!(shape, vec![40962, 100]);
            break;
        }
        assert_eq!(
            std::fs::read(&evecs).unwrap(),
            before,
            "killed at {delay_ms} ms"
        );
    }
}

/// Sends SIGINT (what Ctrl-C sends) to a child.
fn interrupt(child: &std::process::Child) {
    let ok = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok, "kill -INT");
}

/// Hidden temporary outputs left in a folder.
fn leftovers(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .filter(|n| n.contains(".tmp-"))
        .collect()
}

#[test]
fn ctrl_c_stops_at_once_and_leaves_no_partial_files() {
    let (_dir, mesh, out) = sphere_40k_fixture();
    let run = |k: &str| spawn_eigen(&mesh, &out, k);
    assert!(run("10").wait().unwrap().success());
    let evecs = out.join("evecs.npy");
    let before = std::fs::read(&evecs).unwrap();
    // Mid-solve: k = 400 on 40,962 vertices is far from done after a second, so exit 130
    // without a new file shows the run stopped where it was.
    let child = run("400");
    std::thread::sleep(std::time::Duration::from_millis(1000));
    interrupt(&child);
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(130));
    assert!(String::from_utf8_lossy(&o.stderr).contains("adf: interrupted"));
    assert_eq!(std::fs::read(&evecs).unwrap(), before);
    assert!(leftovers(&out).is_empty());
    // Mid-write: interrupt as soon as the 33 MB temporary evecs file appears; it is removed
    // and the earlier file is untouched (if the rename won the race, the new one is whole).
    for _ in 0..5 {
        let mut child = run("100");
        let tmp_seen = loop {
            if leftovers(&out).iter().any(|n| n.starts_with(".evecs.npy")) {
                break true;
            }
            if child.try_wait().unwrap().is_some() {
                break false;
            }
            std::thread::sleep(std::time::Duration::from_micros(200));
        };
        if tmp_seen {
            interrupt(&child);
        }
        let o = child.wait_with_output().unwrap();
        let (shape, _) = adf::output::read_npy(&evecs).expect("evecs.npy is never truncated");
        assert!(leftovers(&out).is_empty(), "{:?}", leftovers(&out));
        let e = String::from_utf8_lossy(&o.stderr);
        if o.status.code() == Some(130) && e.contains("1 unfinished output(s) removed") {
            assert_eq!(std::fs::read(&evecs).unwrap(), before);
            return;
        }
        assert!(o.status.success() || o.status.code() == Some(130), "{e}");
        if std::fs::read(&evecs).unwrap() != before {
            assert_eq!(shape, vec![40962, 100]);
        }
        // Restore the earlier output for the next try.
        std::fs::write(&evecs, &before).unwrap();
    }
    panic!("never caught the write in progress in five tries");
}

#[test]
fn a_gpu_lost_mid_solve_is_a_clear_error_not_a_hang() {
    if !common::gpu_available() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let mesh = dir.path().join("s.obj");
    adf::output::write_obj(&mesh, &adf::mesh::icosphere(4)).unwrap();
    let out = dir.path().join("out");
    // The device is destroyed (what a driver reset or a removed GPU does) after the 1st, 8th
    // and 25th readback: in set-up, mid-iteration and in the refinement (the whole solve
    // needs about 35).
    for after in [1, 8, 25] {
        let mut child = Command::new(env!("CARGO_BIN_EXE_adf"))
            .args([
                "eigen",
                mesh.to_str().unwrap(),
                "-k",
                "20",
                "--backend",
                "gpu",
                "--quiet",
                "--out",
                out.to_str().unwrap(),
            ])
            .env("ADF_GPU_FAULT", format!("lose-after:{after}"))
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        // A hang guard, not a timing claim: the healthy solve takes under a second.
        let start = std::time::Instant::now();
        while child.try_wait().unwrap().is_none() {
            if start.elapsed().as_secs() > 120 {
                let _ = child.kill();
                panic!("lost device after {after} readbacks: the run hangs");
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        let o = child.wait_with_output().unwrap();
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(5), "after {after}: {e}");
        assert!(
            e.contains("the device was lost mid-solve") && e.contains("use --backend cpu"),
            "after {after}: {e}"
        );
        assert!(!out.join("evecs.npy").exists(), "nothing is written");
    }
    // Without the fault the same run succeeds (the fault, not the mesh, failed it).
    let o = adf(&[
        "eigen",
        mesh.to_str().unwrap(),
        "-k",
        "20",
        "--backend",
        "gpu",
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn generate_jitters_shuffles_and_subdivides() {
    let dir = tempfile::tempdir().unwrap();
    let path = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
    let plain = path("plain.obj");
    let moved = path("moved.obj");
    assert!(
        adf(&["generate", "icosphere", "--level", "2", "--out", &plain])
            .status
            .success()
    );
    let o = adf(&[
        "generate",
        "icosphere",
        "--level",
        "2",
        "--jitter",
        "1e-9",
        "--shuffle",
        "--out",
        &moved,
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let a = stdout_json(&adf(&["info", &plain, "--json"]));
    let b = stdout_json(&adf(&["info", &moved, "--json"]));
    assert_eq!(a["vertices"], b["vertices"]);
    assert_eq!(b["genus"], 0);
    assert_ne!(
        std::fs::read_to_string(&plain).unwrap(),
        std::fs::read_to_string(&moved).unwrap()
    );
    let fine = path("fine.obj");
    let o = adf(&[
        "generate",
        "subdivided",
        "--from",
        &spot(),
        "--level",
        "1",
        "--out",
        &fine,
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let f = stdout_json(&adf(&["info", &fine, "--json"]));
    assert_eq!(f["faces"], 4 * 5856);
    assert_eq!(f["euler"], 2);
    // Wrong combinations are refused with a message naming the argument.
    let o = adf(&["generate", "subdivided", "--out", &path("x.obj")]);
    assert_eq!(o.status.code(), Some(4));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--from"));
    let o = adf(&[
        "generate",
        "icosphere",
        "--jitter=-1",
        "--out",
        &path("x.obj"),
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--jitter"));
}

#[test]
fn render_draws_a_map_file_and_refuses_a_wrong_one() {
    let dir = tempfile::tempdir().unwrap();
    let map = dir.path().join("map.npy");
    let png = dir.path().join("map.png");
    // The identity on spot, one vertex unmapped (drawn grey).
    let mut identity: Vec<i64> = (0..2930).collect();
    identity[7] = -1;
    adf::output::write_npy_i64(&map, &identity).unwrap();
    let args = |map: &Path, png: &Path| {
        vec![
            "render".to_string(),
            spot(),
            "--map".into(),
            map.to_str().unwrap().into(),
            "--source".into(),
            spot(),
            "--size".into(),
            "320x120".into(),
            "--out".into(),
            png.to_str().unwrap().into(),
        ]
    };
    let o = adf(&args(&map, &png)
        .iter()
        .map(String::as_str)
        .collect::<Vec<_>>());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[1..4], b"PNG");
    // An entry past the source's vertices: refused, naming the file and the entry.
    identity[11] = 2930;
    adf::output::write_npy_i64(&map, &identity).unwrap();
    let bad = dir.path().join("bad.png");
    let o = adf(&args(&map, &bad)
        .iter()
        .map(String::as_str)
        .collect::<Vec<_>>());
    assert_eq!(o.status.code(), Some(4));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("map.npy") && err.contains("entry 11"), "{err}");
    assert!(!bad.exists());
}

/// `ADF_SIMD` caps the instruction width of adf's own loops (to measure the narrower
/// variants on a wider CPU): the JSON names the level run and the CPU's, the AVX2 variant's
/// eigenpairs are the widest one's bit for bit (each entry takes the same fused
/// multiply-adds in the same order), the scalar one's agree to rounding, and a value it
/// does not name is reported and ignored.
#[test]
fn simd_cap_runs_the_narrower_kernels_with_the_same_results() {
    let dir = tempfile::tempdir().unwrap();
    let run = |cap: Option<&str>, name: &str| {
        let out = dir.path().join(name);
        let mut command = Command::new(env!("CARGO_BIN_EXE_adf"));
        command.env_remove("ADF_SIMD");
        if let Some(cap) = cap {
            command.env("ADF_SIMD", cap);
        }
        let o = command
            .args(["eigen", &spot(), "-k", "24", "--json", "--quiet", "--out"])
            .arg(&out)
            .output()
            .unwrap();
        let v = stdout_json(&o);
        let (_, evecs) = adf::output::read_npy(&out.join("evecs.npy")).unwrap();
        let (_, evals) = adf::output::read_npy(&out.join("evals.npy")).unwrap();
        let simd = v["machine"]["simd"].as_str().unwrap().to_string();
        (
            simd,
            evals,
            evecs,
            String::from_utf8_lossy(&o.stderr).to_string(),
        )
    };
    let (widest, evals, evecs, _) = run(None, "cpu");
    let (avx2, evals2, evecs2, _) = run(Some("AVX2"), "avx2");
    match widest.as_str() {
        "AVX-512" => assert_eq!(avx2, "AVX2 (ADF_SIMD; the CPU has AVX-512)"),
        other => assert_eq!(avx2, other, "a cap never widens"),
    }
    assert!(evals2 == evals && evecs2 == evecs, "AVX2 variant differs");
    let (scalar, evals0, _, _) = run(Some("baseline"), "baseline");
    assert!(scalar.starts_with("baseline"), "{scalar}");
    for (a, b) in evals0.iter().zip(&evals) {
        assert!(
            (a - b).abs() <= 1e-10 * b.abs().max(evals[1]),
            "{a} against {b}"
        );
    }
    let (ignored, evals_bad, _, stderr) = run(Some("sse9"), "bad");
    assert!(stderr.contains("ADF_SIMD=\"sse9\" ignored"), "{stderr}");
    assert_eq!(ignored, widest);
    assert_eq!(evals_bad, evals);
}

/// `--memory-limit`: under a cap below what the usual solve takes, the band solve takes a
/// smaller basis (2k instead of 3k) and a lower peak, with the same eigenpairs; under a cap
/// it cannot fit, it is refused before it allocates, the cap named; a size that is not one
/// is refused, the flag named.
#[test]
fn a_memory_limit_shrinks_the_solve_or_refuses_it() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = dir.path().join("sphere.obj");
    let mesh = mesh.to_str().unwrap();
    let made = adf(&["generate", "icosphere", "--level", "5", "--out", mesh]);
    assert!(made.status.success());
    let solve = |cap: Option<&str>| {
        let mut args = vec!["eigen", mesh, "-k", "60", "--json", "--quiet"];
        if let Some(cap) = cap {
            args.extend(["--memory-limit", cap]);
        }
        stdout_json(&adf(&args))
    };
    let free = solve(None);
    let peak = free["peak_rss_bytes"].as_f64().unwrap();
    let cap = format!("{}", (0.8 * peak) as u64);
    let capped = solve(Some(&cap));
    let basis = |v: &serde_json::Value| v["solver"]["basis_size"].as_u64().unwrap();
    assert!(
        basis(&capped) < basis(&free),
        "basis {} under a cap of {cap} bytes against {}",
        basis(&capped),
        basis(&free)
    );
    let capped_peak = capped["peak_rss_bytes"].as_f64().unwrap();
    assert!(capped_peak < peak, "peak {capped_peak} against {peak}");
    let values = |v: &serde_json::Value| -> Vec<f64> {
        v["eigenvalues"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    };
    let (a, b) = (values(&free), values(&capped));
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(&b) {
        assert!((x - y).abs() <= 1e-9 * x.abs().max(a[1]), "{x} against {y}");
    }
    let worst = capped["residuals"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r.as_f64().unwrap())
        .fold(0.0, f64::max);
    assert!(worst <= 1e-8, "residual {worst:e}");
    expect_error(
        &["eigen", mesh, "-k", "60", "--memory-limit", "1M", "--quiet"],
        4,
        &[
            "k = 60 on 10242 vertices",
            "under the memory limit of 0.00 GB",
        ],
    );
    let bad = adf(&["eigen", mesh, "-k", "60", "--memory-limit", "20X"]);
    let err = String::from_utf8_lossy(&bad.stderr);
    assert_eq!(bad.status.code(), Some(2), "{err}");
    assert!(
        err.contains("--memory-limit") && err.contains("unknown unit \"X\""),
        "{err}"
    );
}
