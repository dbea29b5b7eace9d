//! `cargo bench --bench psb`: `segment` + `evaluate` over the 76 models of the Princeton
//! Segmentation Benchmark in `../shared/psb`, one fixed parameter set (the defaults:
//! t = 1, κ = 0.05, 3 levels), scored against every human segmentation of each model; prints
//! per-category and mean scores beside the published ones (Chen et al. 2009, Rand Index error).

use adf::eigen::Backend;
use adf::evaluate::{Scores, compare};
use adf::field::AdfOptions;
use adf::progress::Progress;
use adf::skeleton::{self, SkeletonOptions};
use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

mod common;

fn main() {
    println!("machine: {}", common::machine());
    let psb = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/psb");
    let categories = std::fs::read_to_string(psb.join("categories.tsv")).expect("categories.tsv");
    // `-- --t T --kappa K --levels L` to explore; the README's table uses the defaults.
    let args: Vec<String> = std::env::args().collect();
    let arg = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .map(|v| v.parse::<f64>().expect("a number"))
    };
    let d = SkeletonOptions::default();
    let options = SkeletonOptions {
        t: arg("--t").unwrap_or(d.t),
        kappa: arg("--kappa").unwrap_or(d.kappa),
        levels: arg("--levels").map(|l| l as usize).unwrap_or(d.levels),
        // The labels do not depend on where the skeleton's points go: not placed here.
        geometry: skeleton::Geometry::Paper,
        ..d
    };
    // The paper's segmentation (§5.3–5.5 as written) from the same eigenpairs, side by side.
    let paper = SkeletonOptions {
        limb_ends: skeleton::LimbEnds::Paper,
        cuts: skeleton::Cuts::Paper,
        ..options.clone()
    };
    println!(
        "parameters: t = {}, kappa = {}, levels = {}, delta = {}, lumped mass, cpu backend",
        options.t,
        options.kappa,
        options.levels,
        AdfOptions::default().delta
    );
    let mut by_cat: BTreeMap<String, Vec<(Scores, Scores)>> = BTreeMap::new();
    let mut all = Vec::new();
    let mut seconds = Vec::new();
    for line in categories.lines().skip(1) {
        let mut it = line.split('\t');
        let (Some(id), Some(cat)) = (it.next(), it.next()) else {
            continue;
        };
        let t = Instant::now();
        let mesh = adf::mesh::load(psb.join(format!("off/{id}.off"))).expect("mesh");
        let result = skeleton::skeletonize_mesh(
            &mesh,
            &options,
            Backend::Cpu,
            &Default::default(),
            &Progress::hidden(),
        );
        let (spectra, analysis) = match result {
            Ok(x) => x,
            Err(e) => {
                println!("{id:>4} {cat:<12} failed: {e}");
                continue;
            }
        };
        seconds.push(t.elapsed().as_secs_f64());
        let as_paper =
            skeleton::skeletonize_spectra(&mesh, &spectra, &paper, &AdfOptions::default())
                .expect("the paper's segmentation");
        let mut scores = Vec::new();
        let mut refs: Vec<_> = std::fs::read_dir(psb.join(format!("seg/{id}")))
            .unwrap()
            .filter_map(|e| e.ok().map(|e| e.path()))
            .collect();
        refs.sort();
        let mut paper_scores = Vec::new();
        for r in refs {
            let truth = adf::output::read_seg(&r).expect("seg");
            scores.push(compare(&analysis.face_labels, &truth).expect("compare"));
            paper_scores.push(compare(&as_paper.face_labels, &truth).expect("compare"));
        }
        let (m, p) = (Scores::mean(&scores), Scores::mean(&paper_scores));
        println!(
            "{id:>4} {cat:<12} segments {:>3}  RI err {:.3}  HD {:.3}  GCE {:.3}  LCE {:.3}  | paper: segments {:>3}  RI err {:.3}  ({} refs)",
            analysis.segments,
            m.rand_index_error,
            m.hamming,
            m.gce,
            m.lce,
            as_paper.segments,
            p.rand_index_error,
            scores.len()
        );
        by_cat.entry(cat.to_string()).or_default().push((m, p));
        all.push((m, p));
    }
    let row = |name: &str, s: &[(Scores, Scores)]| {
        let m = Scores::mean(&s.iter().map(|x| x.0).collect::<Vec<_>>());
        let p = Scores::mean(&s.iter().map(|x| x.1).collect::<Vec<_>>());
        println!(
            "{name:<12} {:>7}  {:.3}  {:.3}  {:.3}  {:.3} |  {:.3}  {:.3}  {:.3}  {:.3}",
            s.len(),
            m.rand_index_error,
            m.hamming,
            m.gce,
            m.lce,
            p.rand_index_error,
            p.hamming,
            p.gce,
            p.lce
        );
    };
    println!("\n                     default (concave cuts, tipped limb ends) | paper (§5.3–5.5)");
    println!("category      models  RI err     HD    GCE    LCE | RI err     HD    GCE    LCE");
    for (cat, s) in &by_cat {
        row(cat, s);
    }
    row("MEAN", &all);
    seconds.sort_by(f64::total_cmp);
    println!(
        "time per model: median {:.2} s, total {:.1} s",
        seconds.get(seconds.len() / 2).copied().unwrap_or(0.0),
        seconds.iter().sum::<f64>()
    );
    println!(
        "published Rand Index error (Chen et al. 2009, whole benchmark): human 0.10, Randomized \
         Cuts 0.15, Normalized Cuts 0.17, Shape Diameter 0.17, Core Extraction 0.21, Random \
         Walks 0.21, Fitting Primitives 0.21, K-Means 0.25"
    );
}
