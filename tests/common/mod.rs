//! Helpers shared by the integration tests.
#![allow(dead_code)]

use adf::eigen::Eigenpairs;
use adf::operator::LaplaceBeltrami;
use faer::Mat;
use std::path::PathBuf;

/// `../shared` beside the checkout (CI lays it there too).
pub fn shared() -> PathBuf {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared");
    assert!(
        p.join("meshes").is_dir(),
        "the shared data folder {} is missing: these tests read real meshes from it",
        p.display()
    );
    p
}

pub fn shared_mesh(rel: &str) -> PathBuf {
    shared().join("meshes").join(rel)
}

/// The exact sphere eigenvalue l(l+1) of index i (multiplicity 2l+1).
pub fn sphere_exact(i: usize) -> f64 {
    let l = (i as f64).sqrt().floor();
    l * (l + 1.0)
}

pub fn pearson(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let mut sab = 0.0;
    let mut saa = 0.0;
    let mut sbb = 0.0;
    for (x, y) in a.iter().zip(b) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma) * (x - ma);
        sbb += (y - mb) * (y - mb);
    }
    sab / (saa * sbb).sqrt()
}

/// A GPU device, or `None` (printed loudly) when the machine has no adapter at all.
/// `ADF_REQUIRE_GPU=1` (set by `.ci/run` after installing lavapipe) turns the skip into a failure.
pub fn gpu_or_skip(
    op: &adf::eigen::block::DeviceOperator,
    config: &adf::eigen::block::gpu::GpuConfig,
) -> Option<adf::eigen::block::gpu::GpuDevice> {
    use adf::eigen::block::gpu::GpuDevice;
    use adf::error::Error;
    match GpuDevice::new(op, config) {
        Ok(d) => Some(d),
        Err(Error::Device(msg)) if msg.contains("no usable GPU adapter") => {
            if std::env::var("ADF_REQUIRE_GPU").is_ok_and(|v| v == "1") {
                panic!("ADF_REQUIRE_GPU=1 but {msg}");
            }
            eprintln!("\n*** SKIPPED GPU TEST: {msg} ***\n");
            None
        }
        Err(e) => panic!("GPU device: {e}"),
    }
}

/// True when a GPU adapter exists (else prints the loud skip line, or fails under
/// `ADF_REQUIRE_GPU=1`).
pub fn gpu_available() -> bool {
    let op = adf::eigen::block::DeviceOperator::new(
        &adf::operator::LaplaceBeltrami::new(&adf::mesh::icosphere(1), Default::default()).unwrap(),
    )
    .unwrap();
    gpu_or_skip(&op, &Default::default()).is_some()
}

/// max |ΦᵀMΦ − I|, the M-orthonormality defect of a solver's pairs (one product ΦᵀMΦ,
/// fast enough for the slicing tests' k = 1500).
pub fn orthonormality_defect(op: &LaplaceBeltrami, pairs: &Eigenpairs) -> f64 {
    let (n, k) = (pairs.vectors.nrows(), pairs.len());
    let mut mx = Mat::<f64>::zeros(n, k);
    for j in 0..k {
        let x: Vec<f64> = pairs.vectors.col(j).iter().copied().collect();
        let mut y = vec![0.0; n];
        op.mass.apply(&x, &mut y);
        for i in 0..n {
            mx[(i, j)] = y[i];
        }
    }
    let g = pairs.vectors.transpose() * &mx;
    let mut worst: f64 = 0.0;
    for a in 0..k {
        for b in 0..k {
            worst = worst.max((g[(a, b)] - if a == b { 1.0 } else { 0.0 }).abs());
        }
    }
    worst
}
