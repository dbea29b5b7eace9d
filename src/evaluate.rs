//! Segmentation quality against a reference, as in the Princeton Segmentation Benchmark
//! (Chen, Golovinskiy & Funkhouser, SIGGRAPH 2009): Rand Index error (1 − RI), directional
//! Hamming distances (Rm, Rf, HD) and the consistency errors GCE and LCE (Martin et al.),
//! each face counted once. All come from the contingency table of the two labellings.
//!
//! ```
//! use adf::evaluate::compare;
//! let a = [0, 0, 1, 1];
//! let s = compare(&a, &a).unwrap();
//! assert_eq!((s.rand_index_error, s.hamming, s.gce, s.lce), (0.0, 0.0, 0.0, 0.0));
//! ```

use crate::error::{Error, Result};
use serde::Serialize;
use std::collections::HashMap;

/// Scores of one segmentation against one reference (0 = identical).
#[derive(Clone, Copy, Debug, Default, Serialize, PartialEq)]
pub struct Scores {
    /// 1 − Rand Index.
    pub rand_index_error: f64,
    /// Missing rate: D_H(ours ⇒ reference) / faces.
    pub hamming_rm: f64,
    /// False-alarm rate: D_H(reference ⇒ ours) / faces.
    pub hamming_rf: f64,
    /// (Rm + Rf) / 2.
    pub hamming: f64,
    /// Global consistency error.
    pub gce: f64,
    /// Local consistency error.
    pub lce: f64,
}

impl Scores {
    /// Mean of several score sets.
    pub fn mean(all: &[Scores]) -> Scores {
        let n = all.len().max(1) as f64;
        let mut m = Scores::default();
        for s in all {
            m.rand_index_error += s.rand_index_error / n;
            m.hamming_rm += s.hamming_rm / n;
            m.hamming_rf += s.hamming_rf / n;
            m.hamming += s.hamming / n;
            m.gce += s.gce / n;
            m.lce += s.lce / n;
        }
        m
    }
}

/// Compares `ours` with `reference`, one label per face each.
pub fn compare(ours: &[u32], reference: &[u32]) -> Result<Scores> {
    if ours.len() != reference.len() {
        return Err(Error::InvalidRequest(format!(
            "the segmentations label {} and {} faces",
            ours.len(),
            reference.len()
        )));
    }
    let n = ours.len();
    if n < 2 {
        return Err(Error::InvalidRequest("need at least two faces".into()));
    }
    let mut cells: HashMap<(u32, u32), f64> = HashMap::new();
    let mut a: HashMap<u32, f64> = HashMap::new();
    let mut b: HashMap<u32, f64> = HashMap::new();
    for (&x, &y) in ours.iter().zip(reference) {
        *cells.entry((x, y)).or_default() += 1.0;
        *a.entry(x).or_default() += 1.0;
        *b.entry(y).or_default() += 1.0;
    }
    let nf = n as f64;
    let pairs = |c: f64| c * (c - 1.0) / 2.0;
    let same_both: f64 = cells.values().map(|&c| pairs(c)).sum();
    let same_a: f64 = a.values().map(|&c| pairs(c)).sum();
    let same_b: f64 = b.values().map(|&c| pairs(c)).sum();
    let disagreements = same_a + same_b - 2.0 * same_both;
    let rand_index_error = disagreements / pairs(nf);
    // D_H(S1 ⇒ S2) = Σ over segments of S2 of (|R| − its best overlap with S1).
    let hamming_dir = |by_second: bool| {
        let mut best: HashMap<u32, f64> = HashMap::new();
        for (&(x, y), &c) in &cells {
            let key = if by_second { y } else { x };
            let e = best.entry(key).or_default();
            *e = e.max(c);
        }
        let sizes = if by_second { &b } else { &a };
        sizes.iter().map(|(k, &s)| s - best[k]).sum::<f64>() / nf
    };
    let hamming_rm = hamming_dir(true);
    let hamming_rf = hamming_dir(false);
    // Local refinement errors summed over faces: Σ_cells n_ij (|R_i| − n_ij)/|R_i|.
    let (mut e_ab, mut e_ba, mut lce) = (0.0, 0.0, 0.0);
    for (&(x, y), &c) in &cells {
        let (ea, eb) = ((a[&x] - c) / a[&x], (b[&y] - c) / b[&y]);
        e_ab += c * ea;
        e_ba += c * eb;
        lce += c * ea.min(eb);
    }
    Ok(Scores {
        rand_index_error,
        hamming_rm,
        hamming_rf,
        hamming: (hamming_rm + hamming_rf) / 2.0,
        gce: e_ab.min(e_ba) / nf,
        lce: lce / nf,
    })
}
