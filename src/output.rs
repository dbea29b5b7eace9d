//! Stage 6: outputs — NumPy `.npy` arrays and PLY meshes with per-vertex values.
//!
//! Every file is written to a temporary sibling and renamed into place, so an interrupted
//! run never leaves a truncated file and a previous output stays intact until the new one
//! is complete.
//!
//! ```
//! let dir = std::env::temp_dir().join(format!("adf-doc-{}", std::process::id()));
//! std::fs::create_dir_all(&dir).unwrap();
//! let path = dir.join("a.npy");
//! adf::output::write_npy(&path, &[2, 3], |i| i as f64).unwrap();
//! let (shape, data) = adf::output::read_npy(&path).unwrap();
//! assert_eq!((shape, data[5]), (vec![2, 3], 5.0));
//! std::fs::remove_dir_all(&dir).unwrap();
//! ```

use crate::error::{Error, Result};
use crate::mesh::TriMesh;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

// Segment geometry moved next to the segmentation; its old paths still work.
pub use crate::skeleton::segment_boundaries::{
    segment_colour, split_at_segment_boundaries, vertex_labels,
};

/// Temporary files being written now, so that an interrupt can remove them.
static UNFINISHED: std::sync::Mutex<Vec<PathBuf>> = std::sync::Mutex::new(Vec::new());

/// Removes the temporary files of outputs still being written (for an interrupt handler: the
/// outputs they would replace stay as they were). Returns how many were removed.
pub fn remove_unfinished_outputs() -> usize {
    let list = UNFINISHED.lock().unwrap_or_else(|e| e.into_inner());
    list.iter()
        .filter(|p| std::fs::remove_file(p).is_ok())
        .count()
}

/// Writes `path` atomically: `write` fills a temporary file beside it, which is then renamed.
pub fn write_atomic(
    path: &Path,
    write: impl FnOnce(&mut BufWriter<File>) -> std::io::Result<()>,
) -> Result<()> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .ok_or_else(|| Error::write(path, std::io::Error::other("not a file path")))?;
    let tmp: PathBuf = dir.join(format!(
        ".{}.tmp-{}",
        name.to_string_lossy(),
        std::process::id()
    ));
    UNFINISHED
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .push(tmp.clone());
    let result = (|| {
        let file = File::create(&tmp)?;
        let mut w = BufWriter::with_capacity(1 << 20, file);
        write(&mut w)?;
        let file = w.into_inner().map_err(|e| e.into_error())?;
        file.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    UNFINISHED
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .retain(|p| p != &tmp);
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(Error::write(path, e));
    }
    Ok(())
}

fn npy_header(shape: &[usize]) -> Vec<u8> {
    npy_header_of(shape, "<f8")
}

fn npy_header_of(shape: &[usize], descr: &str) -> Vec<u8> {
    let shape_str = match shape {
        [n] => format!("({n},)"),
        dims => format!(
            "({})",
            dims.iter()
                .map(|d| d.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    };
    let mut header =
        format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape_str}, }}");
    // Magic (6) + version (2) + length (2) + header + '\n' is a multiple of 64.
    let total = 10 + header.len() + 1;
    header.push_str(&" ".repeat(total.div_ceil(64) * 64 - total));
    header.push('\n');
    let mut out = Vec::with_capacity(10 + header.len());
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    out
}

/// Writes an f64 array of the given shape (C order: the last index varies fastest).
/// `value(flat_index)` supplies the elements in that order.
pub fn write_npy(path: &Path, shape: &[usize], value: impl Fn(usize) -> f64) -> Result<()> {
    let count: usize = shape.iter().product();
    write_atomic(path, |w| {
        w.write_all(&npy_header(shape))?;
        for i in 0..count {
            w.write_all(&value(i).to_le_bytes())?;
        }
        Ok(())
    })
}

/// Writes indices as a 1-D little-endian uint32 `.npy`, atomically.
pub fn write_npy_indices(path: &Path, values: &[u32]) -> Result<()> {
    write_npy_vector(path, "<u4", values.iter().map(|v| v.to_le_bytes()))
}

/// A 1-D `.npy` of `descr` from its elements' little-endian bytes, atomically.
fn write_npy_vector<const W: usize>(
    path: &Path,
    descr: &str,
    values: impl ExactSizeIterator<Item = [u8; W]>,
) -> Result<()> {
    write_atomic(path, |w| {
        w.write_all(&npy_header_of(&[values.len()], descr))?;
        for v in values {
            w.write_all(&v)?;
        }
        Ok(())
    })
}

/// A `.npy` file's element type, shape and data bytes (little-endian, C order only).
fn read_npy_raw(path: &Path) -> Result<(String, Vec<usize>, Vec<u8>)> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let bad = |m: &str| Error::parse(path, format!("not a readable .npy: {m}"));
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err(bad("missing magic"));
    }
    let (hlen, start) = match bytes[6] {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        _ => {
            if bytes.len() < 12 {
                return Err(bad("short header"));
            }
            (
                u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize,
                12,
            )
        }
    };
    let header = std::str::from_utf8(
        bytes
            .get(start..start + hlen)
            .ok_or_else(|| bad("short header"))?,
    )
    .map_err(|_| bad("header is not text"))?;
    if header.contains("'fortran_order': True") {
        return Err(bad("only C order is supported"));
    }
    let descr = header
        .split("'descr':")
        .nth(1)
        .and_then(|s| s.split('\'').nth(1))
        .ok_or_else(|| bad("no descr"))?
        .to_owned();
    let shape_text = header
        .split("'shape':")
        .nth(1)
        .and_then(|s| s.split(')').next())
        .ok_or_else(|| bad("no shape"))?;
    let shape: Vec<usize> = shape_text
        .trim_start_matches([' ', '('])
        .split(',')
        .filter_map(|s| s.trim().parse().ok())
        .collect();
    Ok((descr, shape, bytes[start + hlen..].to_vec()))
}

/// Reads back an f64 `.npy` written by [`write_npy`] (or NumPy): shape and data.
pub fn read_npy(path: &Path) -> Result<(Vec<usize>, Vec<f64>)> {
    let (descr, shape, bytes) = read_npy_raw(path)?;
    let bad = |m: &str| Error::parse(path, format!("not a readable .npy: {m}"));
    if descr != "<f8" {
        return Err(bad("only little-endian f64 in C order is supported"));
    }
    let data: Vec<f64> = bytes
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
        .collect();
    if data.len() != shape.iter().product::<usize>() {
        return Err(bad("data length does not match the shape"));
    }
    Ok((shape, data))
}

/// Writes a 1-D little-endian int64 `.npy` (a vertex map), atomically.
pub fn write_npy_i64(path: &Path, values: &[i64]) -> Result<()> {
    write_npy_vector(path, "<i8", values.iter().map(|v| v.to_le_bytes()))
}

/// Reads a 1-D integer `.npy` (int64, int32, uint32 or uint64, little-endian) as i64: vertex
/// maps and ground truth.
pub fn read_npy_indices(path: &Path) -> Result<Vec<i64>> {
    let (descr, shape, bytes) = read_npy_raw(path)?;
    let bad = |m: String| Error::parse(path, format!("not a vertex index array: {m}"));
    if shape.len() != 1 {
        return Err(bad(format!("expected a 1-D array, got shape {shape:?}")));
    }
    let width = match descr.as_str() {
        "<i8" | "<u8" => 8,
        "<i4" | "<u4" => 4,
        other => {
            return Err(bad(format!(
                "expected int64, int32, uint32 or uint64, got dtype {other:?}"
            )));
        }
    };
    if bytes.len() != shape[0] * width {
        return Err(bad("data length does not match the shape".into()));
    }
    let values: Vec<i64> = bytes
        .chunks_exact(width)
        .map(|c| match descr.as_str() {
            "<i8" => i64::from_le_bytes(c.try_into().unwrap()),
            "<u8" => u64::from_le_bytes(c.try_into().unwrap()).min(i64::MAX as u64) as i64,
            "<i4" => i32::from_le_bytes(c.try_into().unwrap()) as i64,
            _ => u32::from_le_bytes(c.try_into().unwrap()) as i64,
        })
        .collect();
    Ok(values)
}

/// Writes the mesh as binary little-endian PLY with one `float` vertex property per
/// `(name, values)` pair; readable by MeshLab, ParaView, trimesh and Open3D.
pub fn write_ply_with_values(
    path: &Path,
    mesh: &TriMesh,
    properties: &[(String, &[f64])],
) -> Result<()> {
    write_atomic(path, |w| {
        writeln!(
            w,
            "ply\nformat binary_little_endian 1.0\ncomment written by adf"
        )?;
        writeln!(w, "element vertex {}", mesh.num_vertices())?;
        writeln!(w, "property float x\nproperty float y\nproperty float z")?;
        for (name, _) in properties {
            writeln!(w, "property float {name}")?;
        }
        writeln!(w, "element face {}", mesh.num_faces())?;
        writeln!(w, "property list uchar int vertex_indices\nend_header")?;
        for (i, p) in mesh.positions.iter().enumerate() {
            for c in p {
                w.write_all(&(*c as f32).to_le_bytes())?;
            }
            for (_, values) in properties {
                w.write_all(&(values[i] as f32).to_le_bytes())?;
            }
        }
        for f in &mesh.faces {
            w.write_all(&[3u8])?;
            for &v in f {
                w.write_all(&(v as i32).to_le_bytes())?;
            }
        }
        Ok(())
    })
}

/// Writes a mesh as OBJ (used by `adf generate`).
pub fn write_obj(path: &Path, mesh: &TriMesh) -> Result<()> {
    write_atomic(path, |w| {
        for p in &mesh.positions {
            writeln!(w, "v {} {} {}", p[0], p[1], p[2])?;
        }
        for f in &mesh.faces {
            writeln!(w, "f {} {} {}", f[0] + 1, f[1] + 1, f[2] + 1)?;
        }
        Ok(())
    })
}

/// Refuses to write an output over one of the inputs.
pub fn refuse_overwriting_input(output: &Path, inputs: &[&Path]) -> Result<()> {
    let canon = |p: &Path| std::fs::canonicalize(p).ok();
    if let Some(o) = canon(output) {
        for i in inputs {
            if canon(i).as_ref() == Some(&o) {
                return Err(Error::InvalidRequest(format!(
                    "{}: refusing to overwrite an input file with an output",
                    output.display()
                )));
            }
        }
    }
    Ok(())
}

/// Writes the mesh with a per-face `int segment` property and a per-face colour.
pub fn write_ply_with_face_labels(path: &Path, mesh: &TriMesh, labels: &[u32]) -> Result<()> {
    write_atomic(path, |w| {
        writeln!(
            w,
            "ply\nformat binary_little_endian 1.0\ncomment written by adf: one segment label per face"
        )?;
        writeln!(w, "element vertex {}", mesh.num_vertices())?;
        writeln!(w, "property float x\nproperty float y\nproperty float z")?;
        writeln!(w, "element face {}", mesh.num_faces())?;
        writeln!(
            w,
            "property list uchar int vertex_indices\nproperty int segment\n\
             property uchar red\nproperty uchar green\nproperty uchar blue\nend_header"
        )?;
        for p in &mesh.positions {
            for c in p {
                w.write_all(&(*c as f32).to_le_bytes())?;
            }
        }
        for (f, &l) in mesh.faces.iter().zip(labels) {
            w.write_all(&[3u8])?;
            for &v in f {
                w.write_all(&(v as i32).to_le_bytes())?;
            }
            w.write_all(&(l as i32).to_le_bytes())?;
            w.write_all(&segment_colour(l))?;
        }
        Ok(())
    })
}

/// Writes a Princeton Segmentation Benchmark `.seg`: one integer label per line, line i for
/// face i.
pub fn write_seg(path: &Path, labels: &[u32]) -> Result<()> {
    write_atomic(path, |w| {
        for l in labels {
            writeln!(w, "{l}")?;
        }
        Ok(())
    })
}

/// Reads a `.seg` file: one non-negative integer per non-empty line.
pub fn read_seg(path: &Path) -> Result<Vec<u32>> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let text = std::str::from_utf8(&bytes).map_err(|e| {
        Error::parse(
            path,
            format!("not text (invalid UTF-8 at byte {})", e.valid_up_to()),
        )
    })?;
    let mut labels = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let s = line.trim();
        if s.is_empty() {
            continue;
        }
        let v: i64 = s.parse().map_err(|_| {
            Error::parse(
                path,
                format!("line {}: {s:?} is not an integer label", i + 1),
            )
        })?;
        if !(0..=u32::MAX as i64).contains(&v) {
            return Err(Error::parse(
                path,
                format!("line {}: label {v} out of range", i + 1),
            ));
        }
        labels.push(v as u32);
    }
    if labels.is_empty() {
        return Err(Error::parse(path, "no labels"));
    }
    Ok(labels)
}

/// Writes a skeleton as JSON (`nodes`, `bones`, `levels`).
pub fn write_skeleton_json(path: &Path, skeleton: &crate::skeleton::Skeleton) -> Result<()> {
    write_atomic(path, |w| {
        serde_json::to_writer(&mut *w, skeleton).map_err(std::io::Error::other)?;
        writeln!(w)
    })
}

/// Writes a skeleton as OBJ polylines (`v` and `l` lines), viewable in any mesh viewer.
pub fn write_skeleton_obj(path: &Path, skeleton: &crate::skeleton::Skeleton) -> Result<()> {
    write_atomic(path, |w| {
        writeln!(
            w,
            "# adf skeleton: {} nodes, {} bones",
            skeleton.nodes.len(),
            skeleton.bones.len()
        )?;
        let mut next = 1;
        for n in &skeleton.nodes {
            writeln!(w, "# node {} {:?}", n.id, n.kind)?;
            writeln!(w, "v {} {} {}", n.position[0], n.position[1], n.position[2])?;
            next += 1;
        }
        for b in &skeleton.bones {
            let first = next;
            for p in &b.polyline {
                writeln!(w, "v {} {} {}", p[0], p[1], p[2])?;
                next += 1;
            }
            let ids: Vec<String> = (first..next).map(|i| i.to_string()).collect();
            writeln!(w, "l {}", ids.join(" "))?;
        }
        Ok(())
    })
}

/// Reads a skeleton written by [`write_skeleton_json`], checking that bones join existing
/// nodes.
pub fn read_skeleton_json(path: &Path) -> Result<crate::skeleton::Skeleton> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    parse_skeleton_json(&bytes, path)
}

/// Parses a skeleton from JSON text (as [`write_skeleton_json`] writes it); errors name
/// `what` (a file, or a description of where the text came from).
pub fn parse_skeleton_json(bytes: &[u8], what: &Path) -> Result<crate::skeleton::Skeleton> {
    let path = what;
    let s: crate::skeleton::Skeleton = serde_json::from_slice(bytes)
        .map_err(|e| Error::parse(path, format!("not an adf skeleton: {e}")))?;
    for b in &s.bones {
        if b.from >= s.nodes.len() || b.to >= s.nodes.len() {
            return Err(Error::parse(
                path,
                format!(
                    "bone {} joins node {} or {}, but there are {} nodes",
                    b.id,
                    b.from,
                    b.to,
                    s.nodes.len()
                ),
            ));
        }
    }
    Ok(s)
}
