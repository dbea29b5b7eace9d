//! Every WGSL kernel: validated by naga (no adapter needed), and compared with its CPU twin
//! on random inputs on whatever adapter wgpu finds (lavapipe in CI), including panel splits
//! forced by a small binding window and dispatches folded past the workgroup limit.

use adf::eigen::block::cpu::CpuDevice;
use adf::eigen::block::gpu::{GpuConfig, GpuDevice, kernel_sources};
use adf::eigen::block::{BlockDevice, DeviceOperator, StepCoef};

mod common;
use common::gpu_or_skip;

#[test]
fn every_kernel_parses_and_validates_with_naga() {
    let mut sources = kernel_sources();
    assert!(sources.len() >= 6);
    sources.extend(adf::render::shader_sources());
    let dir = std::fs::read_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/kernels")).unwrap();
    let on_disk = dir
        .filter_map(|e| e.ok())
        .filter(|e| e.path().extension().is_some_and(|x| x == "wgsl"))
        .count();
    // params.wgsl is the header every compute kernel is loaded with, not a kernel itself.
    assert_eq!(
        on_disk,
        sources.len() + 1,
        "every kernels/*.wgsl is used by the GPU device"
    );
    let header = include_str!("../kernels/params.wgsl");
    for (name, src) in kernel_sources() {
        assert!(src.starts_with(header), "{name} is loaded with params.wgsl");
    }
    for (name, src) in sources {
        let module = naga::front::wgsl::parse_str(src)
            .unwrap_or_else(|e| panic!("{name}.wgsl: {}", e.emit_to_string(src)));
        naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::empty(),
        )
        .validate(&module)
        .unwrap_or_else(|e| panic!("{name}.wgsl does not validate: {e:?}"));
        assert!(
            module
                .entry_points
                .iter()
                .any(|e| ["main", "vs_main", "fs_main"].contains(&e.name.as_str())),
            "{name}.wgsl has an entry point"
        );
    }
}

fn rng(seed: u64) -> impl FnMut() -> f32 {
    let mut s = seed;
    move || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((s >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    }
}

/// A random sparse symmetric pattern (a ring plus random chords), positive masses.
fn random_operator(n: usize, seed: u64) -> DeviceOperator {
    let mut r = rng(seed);
    let mut nb: Vec<Vec<(u32, f32)>> = vec![Vec::new(); n];
    let mut add = |i: usize, j: usize, w: f32| {
        nb[i].push((j as u32, w));
        nb[j].push((i as u32, w));
    };
    for i in 0..n {
        add(i, (i + 1) % n, 0.5 + 0.5 * r());
        let j = ((r() * 0.5 + 0.5) * (n - 1) as f32) as usize;
        if j != i {
            add(i, j, 0.3 * r());
        }
    }
    let mut row_ptr = vec![0u32];
    let (mut cols, mut weights) = (Vec::new(), Vec::new());
    for row in &nb {
        for &(j, w) in row {
            cols.push(j);
            weights.push(w);
        }
        row_ptr.push(cols.len() as u32);
    }
    let mass: Vec<f32> = (0..n).map(|_| 0.5 + 0.4 * r()).collect();
    DeviceOperator {
        n,
        row_ptr,
        cols,
        weights,
        inv_mass: mass.iter().map(|m| 1.0 / m).collect(),
        mass,
    }
}

fn random_panel(len: usize, seed: u64) -> Vec<f32> {
    let mut r = rng(seed);
    (0..len).map(|_| r()).collect()
}

fn max_rel_diff(a: &[f32], b: &[f32]) -> f32 {
    let scale = b.iter().fold(0f32, |m, v| m.max(v.abs())).max(1e-30);
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
        / scale
}

/// Runs every kernel on both devices with identical inputs and compares.
fn compare_all(n: usize, config: GpuConfig, seed: u64) {
    let op = random_operator(n, seed);
    let Some(mut g) = gpu_or_skip(&op, &config) else {
        return;
    };
    let p = g.panel_width();
    if let Some(limit) = config.max_binding_bytes {
        assert!((n * p * 4) as u64 <= limit, "panel fits the binding window");
        assert!(p < 16, "the window forces narrower panels");
    }
    let mut c = CpuDevice::new(op.clone(), p, 0);
    assert_eq!(c.panel_width(), p);
    let ids: Vec<_> = (0..4)
        .map(|_| (g.alloc_panel().unwrap(), c.alloc_panel().unwrap()))
        .collect();
    for (t, &(gi, ci)) in ids.iter().enumerate() {
        let data = random_panel(n * p, seed * 10 + t as u64);
        g.upload(gi, &data).unwrap();
        c.upload(ci, &data).unwrap();
    }
    let check = |g: &mut GpuDevice, c: &mut CpuDevice, id: (usize, usize), what: &str, tol: f32| {
        let (a, b) = (g.download(id.0).unwrap(), c.download(id.1).unwrap());
        let d = max_rel_diff(&a, &b);
        assert!(
            d <= tol,
            "{what}: GPU vs CPU twin differ by {d:e} (n = {n}, P = {p})"
        );
    };
    let mut r = rng(seed + 99);
    let coef: Vec<StepCoef> = (0..p).map(|_| [r(), 10.0 * r(), r(), r()]).collect();
    // cheb_step: plain, with r, accumulating.
    for (with_r, acc) in [(false, false), (true, false), (true, true), (false, true)] {
        let rr = with_r.then_some(ids[2]);
        g.cheb_step(ids[0].0, rr.map(|x| x.0), ids[3].0, &coef, acc);
        c.cheb_step(ids[0].1, rr.map(|x| x.1), ids[3].1, &coef, acc);
        check(
            &mut g,
            &mut c,
            ids[3],
            &format!("cheb_step r={with_r} acc={acc}"),
            1e-5,
        );
    }
    // combine: overwrite and accumulate.
    let cm: Vec<f32> = (0..p * p).map(|_| r()).collect();
    g.combine(ids[1].0, ids[0].0, &cm, None);
    c.combine(ids[1].1, ids[0].1, &cm, None);
    check(&mut g, &mut c, ids[1], "combine", 1e-5);
    g.combine(ids[1].0, ids[2].0, &cm, Some(-0.75));
    c.combine(ids[1].1, ids[2].1, &cm, Some(-0.75));
    check(&mut g, &mut c, ids[1], "combine β", 1e-5);
    // Gram (with and without mass) and column norms.
    let tile = p * p;
    g.gram(ids[0].0, ids[1].0, true, 0);
    c.gram(ids[0].1, ids[1].1, true, 0);
    g.gram(ids[2].0, ids[2].0, false, tile);
    c.gram(ids[2].1, ids[2].1, false, tile);
    g.column_norms(ids[0].0, ids[3].0, 2 * tile);
    c.column_norms(ids[0].1, ids[3].1, 2 * tile);
    let (rg, rc) = (
        g.results(2 * tile + 2 * p).unwrap(),
        c.results(2 * tile + 2 * p).unwrap(),
    );
    for (what, range) in [
        ("gram (mass)", 0..tile),
        ("gram", tile..2 * tile),
        ("column norms", 2 * tile..2 * tile + 2 * p),
    ] {
        let d = max_rel_diff(&rg[range.clone()], &rc[range]);
        assert!(
            d <= 2e-5,
            "{what}: GPU vs CPU twin differ by {d:e} (n = {n}, P = {p})"
        );
    }
    // Random fill: the same bits.
    g.fill_random(ids[1].0, 7, 32);
    c.fill_random(ids[1].1, 7, 32);
    assert_eq!(g.download(ids[1].0).unwrap(), c.download(ids[1].1).unwrap());
}

#[test]
fn kernels_match_their_cpu_twins() {
    compare_all(3000, GpuConfig::default(), 1);
}

#[test]
fn kernels_match_across_binding_windows_and_folded_dispatches() {
    // 100 KB per binding: 5000 rows fit 5 columns, so panels are 4 wide (the narrowest) and
    // a block of 16 columns needs four bindings; 3 workgroups per dimension folds every
    // dispatch into 2-D.
    compare_all(
        5000,
        GpuConfig {
            max_binding_bytes: Some(100_000),
            max_workgroups_per_dim: Some(3),
            ..Default::default()
        },
        2,
    );
    // 8-wide panels.
    compare_all(
        2000,
        GpuConfig {
            max_binding_bytes: Some(11 * 4 * 2000),
            ..Default::default()
        },
        3,
    );
}

#[test]
fn dispatches_beyond_65535_workgroups() {
    // 1.1 M rows × 16 columns = 68,750 workgroups of 256: past the per-dimension limit.
    let n = 1_100_000;
    let op = random_operator(n, 4);
    let Some(mut g) = gpu_or_skip(&op, &GpuConfig::default()) else {
        return;
    };
    let p = g.panel_width();
    assert_eq!(p, 16);
    let mut c = CpuDevice::new(op, p, 0);
    let (g0, g1) = (g.alloc_panel().unwrap(), g.alloc_panel().unwrap());
    let (c0, c1) = (c.alloc_panel().unwrap(), c.alloc_panel().unwrap());
    g.fill_random(g0, 11, 0);
    c.fill_random(c0, 11, 0);
    let coef = vec![[1.0f32, 0.5, 0.0, 0.0]; p];
    g.cheb_step(g0, None, g1, &coef, false);
    c.cheb_step(c0, None, c1, &coef, false);
    let (a, b) = (g.download(g1).unwrap(), c.download(c1).unwrap());
    assert!(max_rel_diff(&a, &b) <= 1e-5);
    // The last rows were written (a dropped fold would leave zeros there).
    assert!(a[(n - 1) * p..].iter().any(|v| *v != 0.0));
}
