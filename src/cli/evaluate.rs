//! `adf evaluate`: a segmentation against reference segmentations.

use super::args::Common;
use super::print_json;
use adf::error::{Error, Result};
use adf::output;
use serde_json::json;
use std::path::{Path, PathBuf};

/// `.seg` files given directly or found in the given folders, sorted.
fn seg_files(paths: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    for p in paths {
        if p.is_dir() {
            let mut found: Vec<PathBuf> = std::fs::read_dir(p)
                .map_err(|e| Error::Io {
                    path: p.clone(),
                    source: e,
                })?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|f| f.extension().is_some_and(|x| x == "seg"))
                .collect();
            if found.is_empty() {
                return Err(Error::InvalidRequest(format!(
                    "{}: no .seg files in this folder",
                    p.display()
                )));
            }
            found.sort();
            files.extend(found);
        } else {
            files.push(p.clone());
        }
    }
    Ok(files)
}

pub fn run(seg: &Path, truth: &[PathBuf], common: &Common) -> Result<()> {
    let ours = output::read_seg(seg)?;
    let mut per = Vec::new();
    let mut scores = Vec::new();
    for f in seg_files(truth)? {
        let reference = output::read_seg(&f)?;
        let s = adf::evaluate::compare(&ours, &reference).map_err(|e| {
            Error::InvalidRequest(format!("{} vs {}: {e}", seg.display(), f.display()))
        })?;
        per.push(json!({ "truth": f.display().to_string(), "scores": s }));
        scores.push(s);
    }
    let mean = adf::evaluate::Scores::mean(&scores);
    if common.json {
        print_json(
            &json!({ "faces": ours.len(), "references": per.len(), "mean": mean, "each": per }),
        );
    } else {
        println!(
            "{} against {} reference(s): Rand index error {:.4}, Hamming {:.4} (Rm {:.4}, Rf {:.4}), GCE {:.4}, LCE {:.4}",
            seg.display(),
            per.len(),
            mean.rand_index_error,
            mean.hamming,
            mean.hamming_rm,
            mean.hamming_rf,
            mean.gce,
            mean.lce
        );
    }
    Ok(())
}
