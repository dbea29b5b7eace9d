//! The commands, one module each; they parse nothing (clap does, in `main.rs`) and compute
//! nothing the library does not: they call [`adf::pipeline`] and print or write.

pub mod args;
pub mod batch;
pub mod correspond;
pub mod demo;
pub mod eigen;
pub mod evaluate;
pub mod field;
pub mod info;
pub mod render;
pub mod skeleton;

use adf::error::Result;
use adf::mesh;
use adf::pipeline::{self, Settings};
use serde_json::{Value, json};
use std::path::Path;

/// A command's JSON summary with the process's peak memory so far added.
pub fn print_json_with_peak_memory(v: &Value) {
    let mut v = v.clone();
    v["peak_rss_bytes"] = json!(pipeline::peak_rss_bytes());
    print_json(&v);
}

pub fn print_json(v: &Value) {
    println!("{}", serde_json::to_string_pretty(v).unwrap());
}

/// Prints each note on stderr, prefixed by the mesh's path (unless quiet).
pub fn print_notes<'a>(path: &Path, notes: impl IntoIterator<Item = &'a String>, quiet: bool) {
    if !quiet {
        for n in notes {
            eprintln!("adf: {}: {n}", path.display());
        }
    }
}

/// Loads and prepares a mesh, printing what was changed.
pub fn prepare(path: &Path, settings: &Settings, quiet: bool) -> Result<mesh::Prepared> {
    let input = pipeline::prepare(&mesh::load(path)?, settings)?;
    print_notes(path, &input.notes, quiet);
    Ok(input)
}
