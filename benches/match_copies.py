"""adf match beyond the development pairs: every shape of `../shared/meshes/shapes` against a
copy of itself made the way scans of one object differ.

The copy is subdivided once (4× the vertices, a different triangulation), each vertex moved
by Gaussian noise of `--noise` × its mean edge length in each coordinate (the usual protocol;
default 0.1), rotated at random, scaled ×7 (`--scale`), shifted and renumbered. The truth of
a copy's vertex is the original vertex nearest to it before the noise (a subdivided vertex
keeps its place, a new one sits on an edge's midpoint). Unlike the development pairs this
covers shapes of other classes (humans, animals, a hand, a CAD part) and the orientation
decision on each symmetric one; what it does not cover is a change of pose or of body.

Usage (a venv with numpy and scipy, the release binary built; `--pyfm` needs pyfmaps and takes
9–22 s a pair of 11k–25k target vertices here, minutes on the largest):
    python benches/match_copies.py [--noise 0.1] [--scale 7] [--only NAME,NAME]
        [--max-vertices 20000] [--pyfm] [--adf target/release/adf]
It prints a table (error ÷ √area, share within 0.05, flips, seconds), the mean and the
machine.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benches"))

from match import SHARED, machine, run_adf, run_pyfm, score  # noqa: E402
from scipy_anchor import load_obj  # noqa: E402


def subdivided(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Midpoint subdivision: every triangle into four, the original vertices first."""
    edges = np.sort(np.vstack([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    unique, index = np.unique(edges, axis=0, return_inverse=True)
    midpoints = (vertices[unique[:, 0]] + vertices[unique[:, 1]]) / 2
    ab, bc, ca = (index.reshape(3, -1) + len(vertices)).astype(faces.dtype)
    a, b, c = faces.T
    new_faces = np.vstack([np.c_[a, ab, ca], np.c_[ab, b, bc], np.c_[ca, bc, c], np.c_[ab, bc, ca]])
    return np.vstack([vertices, midpoints]), new_faces


def mean_edge_lengths(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Each vertex's mean incident edge length (edges counted once per face side)."""
    e = np.vstack([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    lengths = np.linalg.norm(vertices[e[:, 0]] - vertices[e[:, 1]], axis=1)
    total = np.bincount(e[:, 0], lengths, len(vertices)) + np.bincount(
        e[:, 1], lengths, len(vertices)
    )
    count = np.bincount(e[:, 0], minlength=len(vertices)) + np.bincount(
        e[:, 1], minlength=len(vertices)
    )
    return total / np.maximum(count, 1)


def write_obj(path: Path, vertices: np.ndarray, faces: np.ndarray) -> None:
    with open(path, "w") as f:
        f.writelines(f"v {x:.9g} {y:.9g} {z:.9g}\n" for x, y, z in vertices)
        f.writelines(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in faces)


def copy_of(
    vertices: np.ndarray,
    faces: np.ndarray,
    noise: float,
    scale: float,
    rng: np.random.Generator,
    out: Path,
    truth: Path,
) -> int:
    """Writes the copy of a mesh and its truth; returns the copy's vertex count."""
    from scipy.spatial import cKDTree

    fine, fine_faces = subdivided(vertices, faces)
    gt = cKDTree(vertices).query(fine)[1]
    noisy = (
        fine + rng.normal(size=fine.shape) * (noise * mean_edge_lengths(fine, fine_faces))[:, None]
    )
    order = rng.permutation(len(fine))
    new_index = np.empty_like(order)
    new_index[order] = np.arange(len(fine))
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    if np.linalg.det(q) < 0:
        q[:, 0] *= -1  # a rotation, not a reflection: a mirror image is another shape
    moved = scale * noisy[order] @ q.T + np.array([3.0, -1.0, 2.0])
    write_obj(out, moved, new_index[fine_faces])
    np.save(truth, gt[order].astype(np.int64))
    return len(fine)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--adf", default=str(ROOT / "target/release/adf"))
    parser.add_argument("--noise", type=float, default=0.1, help="× each vertex's mean edge")
    parser.add_argument("--scale", type=float, default=7.0, help="the copy's scale")
    parser.add_argument("--only", default="", help="only these shapes (names, comma-separated)")
    parser.add_argument("--max-vertices", type=int, default=20000)
    parser.add_argument("--pyfm", action="store_true", help="pyFM's pipeline beside adf")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    shapes = sorted((SHARED / "meshes/shapes").glob("*.obj"))
    print(f"machine: {machine()}")
    print(
        f"copies: subdivided once, noise {args.noise} × the mean edge, scaled ×{args.scale},"
        " rotated, shifted, renumbered"
    )
    head = "| shape | vertices | adf error | adf ≤ 0.05 | adf flips | adf s |"
    if args.pyfm:
        head += " pyFM error | pyFM ≤ 0.05 | pyFM flips | pyFM s |"
    print(head)
    print("|" + " --- |" * (head.count("|") - 1))
    errors = {"adf": [], "pyFM": []}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for source in shapes:
            if args.only and source.stem not in args.only.split(","):
                continue
            vertices, faces = load_obj(source)
            if len(vertices) > args.max_vertices:
                continue
            target, truth = tmp / f"{source.stem}_copy.obj", tmp / f"{source.stem}_copy.gt.npy"
            n_target = copy_of(vertices, faces, args.noise, args.scale, rng, target, truth)
            n_source = len(vertices)
            row = f"| {source.stem} | {n_source} → {n_target} |"
            names = ["adf", "pyFM"] if args.pyfm else ["adf"]
            for name in names:
                out = tmp / f"{source.stem}_{name}.npy"
                if name == "adf":
                    seconds = run_adf(args.adf, source, target, out)
                else:
                    seconds = run_pyfm(source, target, out)
                s = score(args.adf, out, source, truth)
                flips = "–" if s["flips"] is None else f"{100 * s['flips']:.1f}%"
                within = dict((t, w) for t, w in s["within"])[0.05]
                row += f" {s['mean_error']:.4f} | {100 * within:.1f}% | {flips} | {seconds:.2f} |"
                errors[name].append(s["mean_error"])
            print(row, flush=True)
    for name, e in errors.items():
        if e:
            print(
                f"{name}: mean error {np.mean(e):.4f} (worst {np.max(e):.4f}) over {len(e)} shapes"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
