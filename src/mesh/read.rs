//! Streaming readers for OBJ, OFF and PLY (ASCII and binary).
//!
//! All three keep the file's vertex numbering (unreferenced vertices included), so outputs
//! map one-to-one onto the input. Polygons are fan-triangulated. Declared counts are never
//! trusted for allocation beyond what the file can actually hold.
//!
//! OBJ is parsed here rather than with `tobj`, which renumbers vertices per object group and
//! drops unreferenced ones; tests cross-check this reader against `tobj` on real assets.

use super::TriMesh;
use crate::error::{Error, Result};
use std::fs::File;
use std::io::{BufRead, BufReader};
use std::path::Path;

/// Reads a mesh, choosing the format by extension (`.obj`, `.off`, `.ply`, any case).
pub fn load(path: impl AsRef<Path>) -> Result<TriMesh> {
    let path = path.as_ref();
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase())
        .unwrap_or_default();
    let file = File::open(path).map_err(|e| Error::io(path, e))?;
    if file.metadata().map(|m| m.is_dir()).unwrap_or(false) {
        return Err(Error::parse(path, "is a directory, not a mesh file"));
    }
    let file_len = file.metadata().map(|m| m.len()).unwrap_or(u64::MAX);
    let reader = BufReader::with_capacity(1 << 20, file);
    let (positions, faces) = match ext.as_str() {
        "obj" => read_obj(reader, path)?,
        "off" => read_off(reader, path)?,
        "ply" => read_ply(reader, path, file_len)?,
        _ => {
            return Err(Error::parse(
                path,
                format!("unknown mesh format '.{ext}' (expected .obj, .off or .ply)"),
            ));
        }
    };
    if positions.is_empty() {
        return Err(Error::parse(path, "the file contains no vertices"));
    }
    if faces.is_empty() {
        return Err(Error::parse(path, "the file contains no faces"));
    }
    TriMesh::new(positions, faces, path.display().to_string()).map_err(|e| match e {
        Error::InvalidMesh { message, .. } => Error::parse(path, message),
        other => other,
    })
}

type Parsed = (Vec<[f64; 3]>, Vec<[u32; 3]>);

/// Reads lines as bytes (the file need not be UTF-8), reusing one buffer.
struct Lines<R> {
    reader: R,
    buf: Vec<u8>,
    number: usize,
}

impl<R: BufRead> Lines<R> {
    fn new(reader: R) -> Self {
        Lines {
            reader,
            buf: Vec::with_capacity(256),
            number: 0,
        }
    }
    fn next_line(&mut self, path: &Path) -> Result<Option<(usize, &[u8])>> {
        self.buf.clear();
        let n = self
            .reader
            .read_until(b'\n', &mut self.buf)
            .map_err(|e| Error::io(path, e))?;
        if n == 0 {
            return Ok(None);
        }
        self.number += 1;
        Ok(Some((self.number, trim(&self.buf))))
    }
}

fn trim(mut s: &[u8]) -> &[u8] {
    while let [first, rest @ ..] = s {
        if first.is_ascii_whitespace() {
            s = rest;
        } else {
            break;
        }
    }
    while let [rest @ .., last] = s {
        if last.is_ascii_whitespace() {
            s = rest;
        } else {
            break;
        }
    }
    s
}

fn tokens(s: &[u8]) -> impl Iterator<Item = &[u8]> {
    s.split(|c| c.is_ascii_whitespace())
        .filter(|t| !t.is_empty())
}

fn parse_f64(t: &[u8]) -> Option<f64> {
    std::str::from_utf8(t).ok()?.parse::<f64>().ok()
}

fn parse_i64(t: &[u8]) -> Option<i64> {
    std::str::from_utf8(t).ok()?.parse::<i64>().ok()
}

fn show(t: &[u8]) -> String {
    let s = String::from_utf8_lossy(t);
    if s.chars().count() > 40 {
        format!("{}…", s.chars().take(40).collect::<String>())
    } else {
        s.into_owned()
    }
}

fn fan(poly: &[u32], faces: &mut Vec<[u32; 3]>) {
    for i in 1..poly.len() - 1 {
        faces.push([poly[0], poly[i], poly[i + 1]]);
    }
}

fn read_obj<R: BufRead>(reader: R, path: &Path) -> Result<Parsed> {
    let mut lines = Lines::new(reader);
    let mut positions: Vec<[f64; 3]> = Vec::new();
    let mut faces: Vec<[u32; 3]> = Vec::new();
    let mut poly: Vec<u32> = Vec::with_capacity(8);
    // Faces are checked once all vertices are known: OBJ allows forward references.
    while let Some((at, line)) = lines.next_line(path)? {
        let mut it = tokens(line);
        match it.next() {
            Some(b"v") => {
                let mut p = [0.0; 3];
                for (d, c) in p.iter_mut().enumerate() {
                    let t = it.next().ok_or_else(|| {
                        Error::parse(
                            path,
                            format!("line {at}: vertex has {d} coordinates, expected 3"),
                        )
                    })?;
                    *c = parse_f64(t).ok_or_else(|| {
                        Error::parse(path, format!("line {at}: '{}' is not a number", show(t)))
                    })?;
                    if !c.is_finite() {
                        return Err(Error::parse(
                            path,
                            format!(
                                "line {at}: vertex {} has a non-finite coordinate '{}'",
                                positions.len() + 1,
                                show(t)
                            ),
                        ));
                    }
                }
                positions.push(p);
            }
            Some(b"f") => {
                poly.clear();
                for t in it {
                    let idx = t.split(|&c| c == b'/').next().unwrap_or(t);
                    let i = parse_i64(idx).ok_or_else(|| {
                        Error::parse(
                            path,
                            format!("line {at}: '{}' is not a vertex index", show(t)),
                        )
                    })?;
                    // 1-based; negative counts back from the latest vertex.
                    let resolved = if i > 0 {
                        i - 1
                    } else if i < 0 {
                        positions.len() as i64 + i
                    } else {
                        return Err(Error::parse(
                            path,
                            format!("line {at}: vertex index 0 (OBJ indices start at 1)"),
                        ));
                    };
                    if resolved < 0 || resolved >= u32::MAX as i64 {
                        return Err(Error::parse(
                            path,
                            format!("line {at}: vertex index {i} is out of range"),
                        ));
                    }
                    poly.push(resolved as u32);
                }
                if poly.len() < 3 {
                    return Err(Error::parse(
                        path,
                        format!(
                            "line {at}: a face needs at least 3 vertices, found {}",
                            poly.len()
                        ),
                    ));
                }
                fan(&poly, &mut faces);
            }
            _ => {}
        }
    }
    let n = positions.len();
    if let Some((fi, f)) = faces
        .iter()
        .enumerate()
        .find(|(_, f)| f.iter().any(|&v| v as usize >= n))
    {
        let bad = f.iter().find(|&&v| v as usize >= n).unwrap();
        return Err(Error::parse(
            path,
            format!(
                "triangle {fi} uses vertex {} but the file has only {n} vertices",
                bad + 1
            ),
        ));
    }
    Ok((positions, faces))
}

/// OFF: optional prefixes (C, N, ST, 4 are not supported beyond ignoring extra columns),
/// `#` comments, counts possibly on the header line.
fn read_off<R: BufRead>(reader: R, path: &Path) -> Result<Parsed> {
    let mut lines = Lines::new(reader);
    let next_content = |lines: &mut Lines<R>| -> Result<Option<(usize, Vec<Vec<u8>>)>> {
        loop {
            let Some((at, line)) = lines.next_line(path)? else {
                return Ok(None);
            };
            let line = match line.iter().position(|&c| c == b'#') {
                Some(p) => trim(&line[..p]),
                None => line,
            };
            if !line.is_empty() {
                let toks = tokens(line).map(|t| t.to_vec()).collect();
                return Ok(Some((at, toks)));
            }
        }
    };
    let Some((_, header)) = next_content(&mut lines)? else {
        return Err(Error::parse(path, "empty file"));
    };
    let magic = String::from_utf8_lossy(&header[0]).to_string();
    if !magic.ends_with("OFF") {
        return Err(Error::parse(
            path,
            format!("not an OFF file (starts with '{}')", show(&header[0])),
        ));
    }
    if magic.contains('4') || magic.contains('n') {
        return Err(Error::parse(
            path,
            format!("'{magic}' (4D or n-D OFF) is not supported"),
        ));
    }
    let counts: Vec<Vec<u8>> = if header.len() > 1 {
        header[1..].to_vec()
    } else {
        match next_content(&mut lines)? {
            Some((_, c)) => c,
            None => return Err(Error::parse(path, "missing the vertex/face counts line")),
        }
    };
    let count = |i: usize, what: &str| -> Result<usize> {
        counts
            .get(i)
            .and_then(|t| parse_i64(t))
            .filter(|&c| c >= 0)
            .map(|c| c as usize)
            .ok_or_else(|| Error::parse(path, format!("bad or missing {what} count in the header")))
    };
    let (nv, nf) = (count(0, "vertex")?, count(1, "face")?);
    // Each declared record needs at least a few bytes; reserve conservatively.
    let mut positions = Vec::with_capacity(nv.min(1 << 20));
    let mut faces = Vec::with_capacity(nf.min(1 << 20));
    for i in 0..nv {
        let Some((at, t)) = next_content(&mut lines)? else {
            return Err(Error::parse(
                path,
                format!("file ends after {i} of {nv} declared vertices"),
            ));
        };
        if t.len() < 3 {
            return Err(Error::parse(
                path,
                format!(
                    "line {at}: vertex {i} has {} coordinates, expected 3",
                    t.len()
                ),
            ));
        }
        let mut p = [0.0; 3];
        for d in 0..3 {
            p[d] = parse_f64(&t[d]).ok_or_else(|| {
                Error::parse(
                    path,
                    format!("line {at}: '{}' is not a number", show(&t[d])),
                )
            })?;
            if !p[d].is_finite() {
                return Err(Error::parse(
                    path,
                    format!("line {at}: vertex {i} has a non-finite coordinate"),
                ));
            }
        }
        positions.push(p);
    }
    let mut poly = Vec::with_capacity(8);
    for i in 0..nf {
        let Some((at, t)) = next_content(&mut lines)? else {
            return Err(Error::parse(
                path,
                format!("file ends after {i} of {nf} declared faces"),
            ));
        };
        let k = parse_i64(&t[0]).filter(|&k| k >= 0).ok_or_else(|| {
            Error::parse(
                path,
                format!("line {at}: '{}' is not a vertex count", show(&t[0])),
            )
        })? as usize;
        if k < 3 {
            return Err(Error::parse(
                path,
                format!("line {at}: face {i} has {k} vertices, expected at least 3"),
            ));
        }
        if t.len() < 1 + k {
            return Err(Error::parse(
                path,
                format!(
                    "line {at}: face {i} lists {} of its {k} vertices",
                    t.len() - 1
                ),
            ));
        }
        poly.clear();
        for tok in &t[1..=k] {
            let v = parse_i64(tok).ok_or_else(|| {
                Error::parse(
                    path,
                    format!("line {at}: '{}' is not a vertex index", show(tok)),
                )
            })?;
            if v < 0 || v as usize >= nv {
                return Err(Error::parse(
                    path,
                    format!("line {at}: face {i} uses vertex {v} but the file has {nv} vertices"),
                ));
            }
            poly.push(v as u32);
        }
        fan(&poly, &mut faces);
    }
    Ok((positions, faces))
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(name: &str) -> Option<Self> {
        Some(match name {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }
    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }
}

#[derive(Clone, Debug)]
enum PlyProperty {
    Scalar(String, Scalar),
    List(String, Scalar, Scalar),
}

#[derive(Clone, Debug)]
struct PlyElement {
    name: String,
    count: u64,
    properties: Vec<PlyProperty>,
}

#[derive(Clone, Copy, PartialEq)]
enum PlyFormat {
    Ascii,
    Little,
    Big,
}

fn read_ply<R: BufRead>(mut reader: R, path: &Path, file_len: u64) -> Result<Parsed> {
    // Header: ASCII lines up to "end_header".
    let mut header_bytes = 0u64;
    let mut line = Vec::new();
    let mut read_header_line = |reader: &mut R, line: &mut Vec<u8>| -> Result<bool> {
        line.clear();
        let n = reader
            .read_until(b'\n', line)
            .map_err(|e| Error::io(path, e))?;
        header_bytes += n as u64;
        if header_bytes > 1 << 20 {
            return Err(Error::parse(path, "PLY header longer than 1 MiB"));
        }
        Ok(n > 0)
    };
    if !read_header_line(&mut reader, &mut line)? || trim(&line) != b"ply" {
        return Err(Error::parse(
            path,
            "not a PLY file (first line is not 'ply')",
        ));
    }
    let mut format = None;
    let mut elements: Vec<PlyElement> = Vec::new();
    loop {
        if !read_header_line(&mut reader, &mut line)? {
            return Err(Error::parse(path, "PLY header has no 'end_header'"));
        }
        let l = String::from_utf8_lossy(trim(&line)).to_string();
        let t: Vec<&str> = l.split_whitespace().collect();
        match t.first().copied() {
            Some("end_header") => break,
            Some("format") => {
                format = Some(match t.get(1).copied() {
                    Some("ascii") => PlyFormat::Ascii,
                    Some("binary_little_endian") => PlyFormat::Little,
                    Some("binary_big_endian") => PlyFormat::Big,
                    other => {
                        return Err(Error::parse(path, format!("unknown PLY format {other:?}")));
                    }
                })
            }
            Some("element") => {
                let (Some(name), Some(count)) =
                    (t.get(1), t.get(2).and_then(|c| c.parse::<u64>().ok()))
                else {
                    return Err(Error::parse(path, format!("bad PLY element line '{l}'")));
                };
                elements.push(PlyElement {
                    name: name.to_string(),
                    count,
                    properties: Vec::new(),
                });
            }
            Some("property") => {
                let Some(el) = elements.last_mut() else {
                    return Err(Error::parse(path, "PLY property before any element"));
                };
                let prop = if t.get(1) == Some(&"list") {
                    match (
                        t.get(2).and_then(|s| Scalar::parse(s)),
                        t.get(3).and_then(|s| Scalar::parse(s)),
                        t.get(4),
                    ) {
                        (Some(c), Some(v), Some(n)) => PlyProperty::List(n.to_string(), c, v),
                        _ => {
                            return Err(Error::parse(path, format!("bad PLY list property '{l}'")));
                        }
                    }
                } else {
                    match (t.get(1).and_then(|s| Scalar::parse(s)), t.get(2)) {
                        (Some(s), Some(n)) => PlyProperty::Scalar(n.to_string(), s),
                        _ => return Err(Error::parse(path, format!("bad PLY property '{l}'"))),
                    }
                };
                el.properties.push(prop);
            }
            _ => {} // comment, obj_info
        }
    }
    let Some(format) = format else {
        return Err(Error::parse(path, "PLY header has no 'format' line"));
    };
    // Refuse declarations the file cannot hold, before allocating anything for them.
    let body = file_len.saturating_sub(header_bytes);
    let mut min_bytes: u64 = 0;
    for el in &elements {
        // Binary: the fixed sizes (lists at least their count); ASCII: a digit and a separator.
        let per: u64 = if format == PlyFormat::Ascii {
            2 * el.properties.len() as u64
        } else {
            el.properties
                .iter()
                .map(|p| match p {
                    PlyProperty::Scalar(_, s) => s.size() as u64,
                    PlyProperty::List(_, c, _) => c.size() as u64,
                })
                .sum()
        };
        min_bytes = min_bytes.saturating_add(per.saturating_mul(el.count));
    }
    if min_bytes > body {
        return Err(Error::parse(
            path,
            format!(
                "PLY header declares more data ({min_bytes} bytes at least) than the file holds ({body} bytes)"
            ),
        ));
    }
    let mut positions: Vec<[f64; 3]> = Vec::new();
    let mut faces: Vec<[u32; 3]> = Vec::new();
    let mut source = PlySource {
        reader,
        format,
        ascii_tokens: Vec::new(),
        ascii_pos: 0,
        line: 0,
    };
    let mut poly: Vec<u32> = Vec::new();
    for el in &elements {
        let xyz: Vec<Option<usize>> = el
            .properties
            .iter()
            .map(|p| match p {
                PlyProperty::Scalar(n, _) => ["x", "y", "z"].iter().position(|a| a == n),
                _ => None,
            })
            .collect();
        let is_vertex = el.name == "vertex";
        let is_face = el.name == "face";
        if is_vertex {
            if (0..3).any(|d| !xyz.contains(&Some(d))) {
                return Err(Error::parse(path, "PLY vertex element lacks x, y or z"));
            }
            positions.reserve(el.count as usize);
        }
        let index_list = el.properties.iter().position(|p| {
            matches!(p, PlyProperty::List(n, _, _) if n == "vertex_indices" || n == "vertex_index")
        });
        if is_face && index_list.is_none() {
            return Err(Error::parse(
                path,
                "PLY face element has no 'vertex_indices' list",
            ));
        }
        for rec in 0..el.count {
            if format == PlyFormat::Ascii {
                source.next_record(path)?;
            }
            let mut p = [0.0; 3];
            for (pi, prop) in el.properties.iter().enumerate() {
                match prop {
                    PlyProperty::Scalar(_, s) => {
                        let v = source.scalar(*s, path)?;
                        if let Some(d) = xyz[pi]
                            && is_vertex
                        {
                            p[d] = v;
                        }
                    }
                    PlyProperty::List(_, cs, vs) => {
                        let count = source.scalar(*cs, path)?;
                        if !(0.0..=1e6).contains(&count) || count.fract() != 0.0 {
                            return Err(Error::parse(
                                path,
                                format!("{} {rec}: bad list length {count}", el.name),
                            ));
                        }
                        let take = is_face && Some(pi) == index_list;
                        poly.clear();
                        for _ in 0..count as usize {
                            let v = source.scalar(*vs, path)?;
                            if take {
                                if v < 0.0 || v.fract() != 0.0 || v >= u32::MAX as f64 {
                                    return Err(Error::parse(
                                        path,
                                        format!("face {rec}: bad vertex index {v}"),
                                    ));
                                }
                                poly.push(v as u32);
                            }
                        }
                        if take {
                            if poly.len() < 3 {
                                return Err(Error::parse(
                                    path,
                                    format!(
                                        "face {rec} has {} vertices, expected at least 3",
                                        poly.len()
                                    ),
                                ));
                            }
                            fan(&poly, &mut faces);
                        }
                    }
                }
            }
            if is_vertex {
                if p.iter().any(|c| !c.is_finite()) {
                    return Err(Error::parse(
                        path,
                        format!("vertex {rec} has a non-finite coordinate"),
                    ));
                }
                positions.push(p);
            }
        }
    }
    let n = positions.len();
    if let Some((fi, f)) = faces
        .iter()
        .enumerate()
        .find(|(_, f)| f.iter().any(|&v| v as usize >= n))
    {
        return Err(Error::parse(
            path,
            format!(
                "triangle {fi} uses vertex {:?} but the file has {n} vertices",
                f
            ),
        ));
    }
    Ok((positions, faces))
}

struct PlySource<R> {
    reader: R,
    format: PlyFormat,
    ascii_tokens: Vec<Vec<u8>>,
    ascii_pos: usize,
    line: usize,
}

impl<R: BufRead> PlySource<R> {
    fn next_record(&mut self, path: &Path) -> Result<()> {
        let mut buf = Vec::new();
        loop {
            buf.clear();
            let n = self
                .reader
                .read_until(b'\n', &mut buf)
                .map_err(|e| Error::io(path, e))?;
            if n == 0 {
                return Err(Error::parse(
                    path,
                    "PLY file ends before all declared elements were read",
                ));
            }
            self.line += 1;
            let t = trim(&buf);
            if !t.is_empty() {
                self.ascii_tokens = tokens(t).map(|x| x.to_vec()).collect();
                self.ascii_pos = 0;
                return Ok(());
            }
        }
    }

    fn scalar(&mut self, s: Scalar, path: &Path) -> Result<f64> {
        if self.format == PlyFormat::Ascii {
            let Some(t) = self.ascii_tokens.get(self.ascii_pos) else {
                return Err(Error::parse(
                    path,
                    format!("PLY body line {}: too few values", self.line),
                ));
            };
            self.ascii_pos += 1;
            return parse_f64(t).ok_or_else(|| {
                Error::parse(
                    path,
                    format!("PLY body line {}: '{}' is not a number", self.line, show(t)),
                )
            });
        }
        let mut b = [0u8; 8];
        let n = s.size();
        self.reader.read_exact(&mut b[..n]).map_err(|_| {
            Error::parse(path, "PLY file ends before all declared elements were read")
        })?;
        if self.format == PlyFormat::Big {
            b[..n].reverse();
        }
        Ok(match s {
            Scalar::I8 => b[0] as i8 as f64,
            Scalar::U8 => b[0] as f64,
            Scalar::I16 => i16::from_le_bytes([b[0], b[1]]) as f64,
            Scalar::U16 => u16::from_le_bytes([b[0], b[1]]) as f64,
            Scalar::I32 => i32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            Scalar::U32 => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            Scalar::F32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            Scalar::F64 => f64::from_le_bytes(b),
        })
    }
}
