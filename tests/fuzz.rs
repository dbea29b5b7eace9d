//! A seeded mutation fuzzer for every reader (cargo-fuzz needs a nightly toolchain this
//! project's CI does not have): valid OBJ, OFF, ASCII and binary PLY, `.seg` and skeleton
//! JSON files are mutated (byte flips, truncation, inserted garbage, huge and negative
//! numbers, non-UTF-8) and read; every mutant must give a value or an error, never a panic.
//! `ADF_FUZZ_ITERATIONS` (default 2000 per seed file) sets the run length.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::Path;

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

const TOKENS: &[&[u8]] = &[
    b"-1",
    b"4294967296",
    b"99999999999999999999",
    b"1e308",
    b"nan",
    b"-0",
    b"\xff\xfe",
    b"\n",
    b" ",
    b"/",
    b"//",
    b"f ",
    b"v ",
    b"element vertex 1000000000\n",
    b"end_header\n",
    b"3 0 0 0\n",
    b"0",
    b"\0\0\0\0",
    b"{",
    b"}",
    b"\"nodes\":",
    b"[",
    b"]",
];

fn mutate(seed: &[u8], rng: &mut Rng) -> Vec<u8> {
    let mut b = seed.to_vec();
    for _ in 0..1 + rng.below(4) {
        if b.is_empty() {
            b.extend_from_slice(TOKENS[rng.below(TOKENS.len())]);
            continue;
        }
        let at = rng.below(b.len());
        match rng.below(5) {
            0 => b[at] ^= 1 << rng.below(8),
            1 => b.truncate(at),
            2 => {
                let t = TOKENS[rng.below(TOKENS.len())];
                b.splice(at..at, t.iter().copied());
            }
            3 => {
                let end = (at + 1 + rng.below(16)).min(b.len());
                b.drain(at..end);
            }
            _ => b[at] = rng.next() as u8,
        }
    }
    b
}

fn binary_ply() -> Vec<u8> {
    let mut b = b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n\
property float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
        .to_vec();
    for v in [[0f32, 0., 0.], [1., 0., 0.], [0., 1., 0.]] {
        for c in v {
            b.extend_from_slice(&c.to_le_bytes());
        }
    }
    b.push(3);
    for i in [0i32, 1, 2] {
        b.extend_from_slice(&i.to_le_bytes());
    }
    b
}

fn fuzz(name: &str, seed: &[u8], read: impl Fn(&Path)) {
    let iterations: usize = std::env::var("ADF_FUZZ_ITERATIONS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2000);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join(name);
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15 ^ name.len() as u64);
    for i in 0..iterations {
        let bytes = mutate(seed, &mut rng);
        std::fs::write(&path, &bytes).unwrap();
        if catch_unwind(AssertUnwindSafe(|| read(&path))).is_err() {
            let keep = std::env::temp_dir().join(format!("adf-fuzz-crash-{name}"));
            std::fs::write(&keep, &bytes).unwrap();
            panic!("{name}: mutant {i} panicked (saved to {})", keep.display());
        }
    }
}

fn read_mesh(p: &Path) {
    if let Ok(m) = adf::mesh::load(p) {
        // The rest of the input stage must cope with whatever the reader accepted.
        let _ = m.report();
        let _ = m.prepare(Default::default(), true);
    }
}

#[test]
fn obj_reader_survives_mutants() {
    let seed = b"# cube corner\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nvn 0 0 1\nvt 0 0\n\
f 1/1/1 2/1/1 3/1/1\nf 1 3 4\nf 1 4 2\nf 2 4 3\ng part\nf -4 -3 -2\n";
    fuzz("m.obj", seed, read_mesh);
}

#[test]
fn off_reader_survives_mutants() {
    fuzz(
        "m.off",
        b"OFF\n4 4 6\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 1 2\n3 0 2 3\n3 0 3 1\n3 1 3 2\n",
        read_mesh,
    );
}

#[test]
fn ply_readers_survive_mutants() {
    let ascii = b"ply\nformat ascii 1.0\ncomment x\nelement vertex 3\nproperty float x\nproperty float y\n\
property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n";
    fuzz("a.ply", ascii, read_mesh);
    fuzz("b.ply", &binary_ply(), read_mesh);
}

#[test]
fn seg_and_skeleton_readers_survive_mutants() {
    fuzz("l.seg", b"0\n0\n1\n2\n2\n", |p| {
        let _ = adf::output::read_seg(p);
    });
    let skel = br#"{"nodes":[{"id":0,"kind":"joint","position":[0,0,0],"vertices":[1,2]},{"id":1,"kind":"tip","position":[1,0,0],"vertices":[3]}],"bones":[{"id":0,"from":0,"to":1,"polyline":[[0,0,0],[1,0,0]],"vertices":[4],"t":1.0}],"levels":[1.0],"epsilons":[0.1]}"#;
    fuzz("s.json", skel, |p| {
        if let Ok(s) = adf::output::read_skeleton_json(p) {
            assert!(
                s.bones
                    .iter()
                    .all(|b| b.from < s.nodes.len() && b.to < s.nodes.len())
            );
        }
    });
}
