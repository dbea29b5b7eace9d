//! `adf batch`: the pipeline over many meshes.

use super::args::{Common, SkeletonArgs, SolverArgs};
use super::print_json;
use adf::error::{Error, Result};
use serde_json::json;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[allow(clippy::too_many_arguments)]
pub fn run(
    mut meshes: Vec<PathBuf>,
    list: Option<&Path>,
    out: &Path,
    steps: &str,
    skel: &SkeletonArgs,
    jobs: usize,
    shard: &str,
    solver: &SolverArgs,
    common: &Common,
) -> Result<()> {
    if let Some(l) = list {
        meshes.extend(adf::batch::read_list(l)?);
    }
    if meshes.is_empty() {
        return Err(Error::InvalidRequest(
            "no meshes: give paths or --list FILE".into(),
        ));
    }
    let settings = solver.settings();
    let options = adf::batch::BatchOptions {
        out: out.to_path_buf(),
        steps: adf::batch::Step::parse_list(steps)?,
        ts: vec![skel.t],
        skeleton: skel.options()?,
        backend: settings.backend,
        eigen: settings.eigen_options()?,
        jobs: jobs.max(1),
        shard: adf::batch::parse_shard(shard)?,
        components: settings.components,
        repair: settings.repair,
    };
    let bar = if common.quiet || !std::io::IsTerminal::is_terminal(&std::io::stderr()) {
        indicatif::ProgressBar::hidden()
    } else {
        let b = indicatif::ProgressBar::new(0);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "batch [{elapsed_precise}] {wide_bar} {pos}/{len} meshes, ETA {eta}",
            )
            .unwrap(),
        );
        b
    };
    let start = Instant::now();
    let summary = adf::batch::run(&meshes, &options, &bar)?;
    bar.finish_and_clear();
    let v = json!({
        "assigned": summary.assigned,
        "ok": summary.ok,
        "skipped": summary.skipped,
        "failed": summary.failed,
        "log": out.join("log.jsonl").display().to_string(),
        "seconds": start.elapsed().as_secs_f64(),
    });
    if common.json {
        print_json(&v);
    } else {
        println!(
            "batch: {} meshes in this shard: {} done, {} already complete, {} failed (see {})",
            summary.assigned,
            summary.ok,
            summary.skipped,
            summary.failed,
            out.join("log.jsonl").display()
        );
    }
    if summary.failed > 0 {
        return Err(Error::Numerical(format!(
            "{} of {} meshes failed; the others are complete (see the log)",
            summary.failed, summary.assigned
        )));
    }
    Ok(())
}
