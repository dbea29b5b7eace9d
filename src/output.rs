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
    write_atomic(path, |w| {
        w.write_all(&npy_header_of(&[values.len()], "<u4"))?;
        for v in values {
            w.write_all(&v.to_le_bytes())?;
        }
        Ok(())
    })
}

/// Reads back an f64 `.npy` written by [`write_npy`] (or NumPy): shape and data.
pub fn read_npy(path: &Path) -> Result<(Vec<usize>, Vec<f64>)> {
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
    if !header.contains("'<f8'") || header.contains("'fortran_order': True") {
        return Err(bad("only little-endian f64 in C order is supported"));
    }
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
    let data: Vec<f64> = bytes[start + hlen..]
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
        .collect();
    if data.len() != shape.iter().product::<usize>() {
        return Err(bad("data length does not match the shape"));
    }
    Ok((shape, data))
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

/// Segment of each vertex: the label most of its faces carry (ties: the smaller label);
/// `u32::MAX` for a vertex no face uses.
pub fn vertex_labels(mesh: &TriMesh, face_labels: &[u32]) -> Vec<u32> {
    let mut counts: Vec<Vec<(u32, u32)>> = vec![Vec::new(); mesh.num_vertices()];
    for (tri, &label) in mesh.faces.iter().zip(face_labels) {
        for &v in tri {
            let c = &mut counts[v as usize];
            match c.iter_mut().find(|(l, _)| *l == label) {
                Some(e) => e.1 += 1,
                None => c.push((label, 1)),
            }
        }
    }
    counts
        .iter()
        .map(|c| {
            c.iter()
                .max_by(|a, b| a.1.cmp(&b.1).then(b.0.cmp(&a.0)))
                .map_or(u32::MAX, |&(l, _)| l)
        })
        .collect()
}

/// The mesh with every face that segment boundaries cross split along them, and a label per
/// new face, for pictures: one label per face makes a boundary a staircase of whole faces;
/// here it crosses every edge whose ends lie in different segments once (and a face's
/// centroid where three meet) — the contour of the vertices' segments, smoothed along the
/// crossed edges, within half an edge of the level set or crease it came from. Vertices keep
/// their indices, and crossing points are shared by the split faces on both sides. A face none of whose vertices is
/// in its own segment (a segment a face or two wide) is kept whole with its label (beside a
/// split face that leaves a T-junction, harmless in a picture).
pub fn split_at_segment_boundaries(mesh: &TriMesh, face_labels: &[u32]) -> (TriMesh, Vec<u32>) {
    use crate::mesh::{dot, sub};
    use std::collections::HashMap;
    let at = vertex_labels(mesh, face_labels);
    let mut positions = mesh.positions.clone();
    let key = |a: u32, b: u32| (a.min(b), a.max(b));
    let mut midpoint: HashMap<(u32, u32), u32> = HashMap::new();
    let mut mid = |a: u32, b: u32, positions: &mut Vec<[f64; 3]>| -> u32 {
        *midpoint.entry(key(a, b)).or_insert_with(|| {
            let (p, q) = (positions[a as usize], positions[b as usize]);
            positions.push([0, 1, 2].map(|k| 0.5 * (p[k] + q[k])));
            (positions.len() - 1) as u32
        })
    };
    let (mut faces, mut labels) = (Vec::with_capacity(mesh.num_faces()), Vec::new());
    // The boundary's neighbours of each crossing point (edge) in the faces split in two.
    let mut along: HashMap<(u32, u32), Vec<(u32, u32)>> = HashMap::new();
    for (f, &own) in mesh.faces.iter().zip(face_labels) {
        let l = f.map(|v| at[v as usize]);
        if l[0] == l[1] && l[1] == l[2] {
            faces.push(*f);
            labels.push(if l[0] == u32::MAX { own } else { l[0] });
            continue;
        }
        if !l.contains(&own) {
            // None of its corners is in its segment (a segment a face or two wide): kept
            // whole, so no segment vanishes from the picture.
            faces.push(*f);
            labels.push(own);
            continue;
        }
        let m = [
            mid(f[0], f[1], &mut positions),
            mid(f[1], f[2], &mut positions),
            mid(f[2], f[0], &mut positions),
        ];
        if l[0] != l[1] && l[1] != l[2] && l[0] != l[2] {
            // Three segments: each corner's kite (corner, midpoint, centroid, midpoint).
            let c = [0, 1, 2].map(|k| {
                (0..3)
                    .map(|i| mesh.positions[f[i] as usize][k])
                    .sum::<f64>()
                    / 3.0
            });
            positions.push(c);
            let c = (positions.len() - 1) as u32;
            for i in 0..3 {
                let (before, after) = (m[(i + 2) % 3], m[i]);
                faces.push([f[i], after, c]);
                faces.push([f[i], c, before]);
                labels.extend([l[i], l[i]]);
            }
            continue;
        }
        // Two segments: corner k alone, the other two together.
        let k = (0..3)
            .find(|&i| l[i] != l[(i + 1) % 3] && l[i] != l[(i + 2) % 3])
            .unwrap();
        let (i, j) = ((k + 1) % 3, (k + 2) % 3);
        let (e_ki, e_jk) = (key(f[k], f[i]), key(f[j], f[k]));
        along.entry(e_ki).or_default().push(e_jk);
        along.entry(e_jk).or_default().push(e_ki);
        let (m_ki, m_jk) = (m[k], m[j]);
        faces.push([f[k], m_ki, m_jk]);
        labels.push(l[k]);
        faces.push([m_ki, f[i], f[j]]);
        faces.push([m_ki, f[j], m_jk]);
        labels.extend([l[i], l[i]]);
    }
    // Midpoints zigzag about a level set by up to half an edge: slide each crossing point
    // along its edge towards the middle of its two neighbours on the boundary (a few steps
    // of curve smoothing that cannot leave the band of crossed faces, so it straightens
    // the contour without moving the boundary elsewhere). Points where three segments meet
    // stay at their midpoints.
    for _ in 0..BOUNDARY_SMOOTHING_STEPS {
        let moved: Vec<((u32, u32), [f64; 3])> = along
            .iter()
            .filter(|(_, n)| n.len() == 2)
            .map(|(&(a, b), n)| {
                let (p, q) = (positions[a as usize], positions[b as usize]);
                let (u, w) = (
                    positions[midpoint[&n[0]] as usize],
                    positions[midpoint[&n[1]] as usize],
                );
                let target = sub([0, 1, 2].map(|k| 0.5 * (u[k] + w[k])), p);
                let d = sub(q, p);
                let dd = dot(d, d);
                let s = if dd > 0.0 {
                    (dot(target, d) / dd).clamp(0.1, 0.9)
                } else {
                    0.5
                };
                ((a, b), [0, 1, 2].map(|k| p[k] + s * d[k]))
            })
            .collect();
        for (e, x) in moved {
            positions[midpoint[&e] as usize] = x;
        }
    }
    (
        TriMesh {
            positions,
            faces,
            name: mesh.name.clone(),
        },
        labels,
    )
}

/// Smoothing steps of [`split_at_segment_boundaries`]' contour.
const BOUNDARY_SMOOTHING_STEPS: usize = 8;

/// A distinct, stable colour per segment label (golden-angle hues), for viewers.
pub fn segment_colour(label: u32) -> [u8; 3] {
    let h = (label as f64 * 0.618_033_988_75).fract() * 6.0;
    let (s, v) = (0.65, 0.95);
    let (i, f) = (h.floor() as u32, h.fract());
    let (p, q, t) = (v * (1.0 - s), v * (1.0 - s * f), v * (1.0 - s * (1.0 - f)));
    let (r, g, b) = match i % 6 {
        0 => (v, t, p),
        1 => (q, v, p),
        2 => (p, v, t),
        3 => (p, q, v),
        4 => (t, p, v),
        _ => (v, p, q),
    };
    [(r * 255.0) as u8, (g * 255.0) as u8, (b * 255.0) as u8]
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
