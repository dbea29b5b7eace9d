//! Helpers shared by the integration tests.
#![allow(dead_code)]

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
