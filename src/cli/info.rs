//! `adf info`: size, topology and defects of a mesh.

use super::args::Common;
use super::print_json;
use adf::error::Result;
use adf::mesh;
use adf::pipeline::peak_rss_bytes;
use serde_json::json;
use std::path::Path;

pub fn run(path: &Path, common: &Common) -> Result<()> {
    let m = mesh::load(path)?;
    let r = m.report();
    if common.json {
        let mut v = serde_json::to_value(&r).unwrap();
        v["file"] = json!(path.display().to_string());
        v["closed_manifold"] = json!(r.is_closed_manifold());
        v["peak_rss_bytes"] = json!(peak_rss_bytes());
        print_json(&v);
        return Ok(());
    }
    println!("{}", path.display());
    println!(
        "  vertices {}  faces {}  edges {}",
        r.vertices, r.faces, r.edges
    );
    println!(
        "  boundary edges {} in {} loops{}",
        r.boundary_edges,
        r.boundary_loops,
        if r.boundary_edges > 0 {
            " (natural Neumann boundary conditions)"
        } else {
            ""
        }
    );
    println!(
        "  non-manifold edges {}  non-manifold vertices {}  unreferenced vertices {}",
        r.nonmanifold_edges, r.nonmanifold_vertices, r.unreferenced_vertices
    );
    println!(
        "  components {}  euler {}  genus {}  consistently oriented {}",
        r.components,
        r.euler,
        r.genus
            .map(|g| g.to_string())
            .unwrap_or_else(|| "n/a (not a closed manifold)".into()),
        r.consistently_oriented
    );
    if r.components > 1 {
        let listed: Vec<String> = r
            .largest_components
            .iter()
            .map(|c| {
                format!(
                    "{} v / {} f / {:.1}%",
                    c.vertices,
                    c.faces,
                    100.0 * c.area / r.area.max(f64::MIN_POSITIVE)
                )
            })
            .collect();
        println!(
            "  largest components (vertices / faces / share of the area): {}{}",
            listed.join(", "),
            if r.components > listed.len() {
                ", …"
            } else {
                ""
            }
        );
    }
    println!(
        "  zero-area faces {}  repeated-index faces {}",
        r.zero_area_faces, r.repeated_index_faces
    );
    println!(
        "  bounding box {:?} – {:?}  area {:.6e}",
        r.bounding_box[0], r.bounding_box[1], r.area
    );
    Ok(())
}
