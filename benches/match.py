"""adf match against pyFM's quick-start pipeline on the development correspondence pairs.

Both methods run on every pair in one run, are timed the same way (wall clock, eigenbases
included) and are scored by the same evaluator (`adf evaluate --map`: geodesic error on the
source ÷ √area, share within 0.05, symmetric flips). pyFM's pipeline is the one its
documentation gives: `preprocess(descr_type="WKS", subsample_step=2)`, `fit(K=30, w_descr=1,
w_lap=0.1, w_dcomm=1, w_orient=1)`, `zoomout_refine(nit=16, step=5)`, `get_p2p`.

Usage (a venv with pyfmaps, numpy and scipy; the release binary built):
    python benches/match.py [--pairs N] [--only NAME] [--skip-pyfm] [--oracle [--oracle-k K]]
        [--adf target/release/adf]
It prints a table, the ratios and the machine (CPU model, SIMD level, cores).

`--oracle` adds the bound of the route both methods take: the ground truth's own functional
map (k = 100, or `--oracle-k K`; cotangent Laplacian and lumped mass, scipy's eigsh) turned
into a point map by the same nearest neighbours in the spectral embedding. No map refined at
k pairs and converted this way can be expected to score much below it.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
# The scipy anchor's numpy discretisation (benches/scipy_anchor.py) is shared, not copied.
sys.path.insert(0, str(ROOT / "benches"))
SHARED = ROOT.parent / "shared"


def pairs() -> list[tuple[str, Path, Path, Path | None]]:
    """(name, source, target, truth or None for the identity) for every development pair."""
    lion = SHARED / "meshes/poses/lion"
    remeshed = SHARED / "matching/lion_remeshed"
    out = []
    for i in range(1, 10):
        out.append(
            (f"lion pose{i:02d}", lion / "lion_ref.obj", lion / f"lion_pose{i:02d}.obj", None)
        )
    for i in range(1, 10):
        stem = f"lion_pose{i:02d}_remeshed"
        out.append(
            (
                f"lion pose{i:02d} remeshed",
                lion / "lion_ref.obj",
                remeshed / f"{stem}.obj",
                remeshed / f"{stem}.gt.npy",
            )
        )
    shapes = SHARED / "meshes/shapes"
    out.append(
        ("SMPL man → woman", shapes / "human_smpl_man.obj", shapes / "human_smpl_woman.obj", None)
    )
    return out


def machine() -> str:
    model, flags = platform.processor() or "unknown CPU", set()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name") and model in ("", "unknown CPU", platform.processor()):
                model = line.split(":", 1)[1].strip()
            if line.startswith("flags"):
                flags = set(line.split(":", 1)[1].split())
    except OSError:
        pass
    simd = "AVX-512" if "avx512f" in flags else "AVX2" if "avx2" in flags else "SSE/other"
    if "fma" in flags:
        simd += "+FMA"
    return f"{model}, {simd}, {os.cpu_count()} cores"


def score(adf: str, map_path: Path, source: Path, truth: Path | None) -> dict:
    cmd = [adf, "evaluate", "--map", str(map_path), "--source", str(source), "--json", "--quiet"]
    if truth is not None:
        cmd += ["--truth", str(truth)]
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    return json.loads(out)["score"]


def run_adf(adf: str, source: Path, target: Path, out: Path) -> float:
    tic = time.perf_counter()
    subprocess.run(
        [adf, "match", str(source), str(target), "--out", str(out), "--quiet"], check=True
    )
    return time.perf_counter() - tic


def run_pyfm(source: Path, target: Path, out: Path) -> float:
    from pyFM.functional import FunctionalMapping
    from pyFM.mesh import TriMesh

    tic = time.perf_counter()
    # pyFM ≥ 1.3 reads files with TriMesh.load (the constructor's path form is deprecated).
    read = getattr(TriMesh, "load", TriMesh)
    mesh1, mesh2 = read(str(source)), read(str(target))
    model = FunctionalMapping(mesh1, mesh2)
    model.preprocess(descr_type="WKS", subsample_step=2, verbose=False)
    model.fit(K=30, w_descr=1, w_lap=0.1, w_dcomm=1, w_orient=1, verbose=False)
    model.zoomout_refine(nit=16, step=5, verbose=False)
    p2p = model.get_p2p()
    seconds = time.perf_counter() - tic
    np.save(out, np.asarray(p2p, dtype=np.int64))
    return seconds


@functools.lru_cache(maxsize=4)
def spectral_basis(path: Path, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The lowest k eigenvectors (M-orthonormal) and the lumped mass of a mesh, on the
    scipy anchor's own cotangent Laplacian (cached: every lion pair has the same source)."""
    from scipy.sparse.linalg import eigsh
    from scipy_anchor import cotan_laplacian, load_obj

    laplacian, mass = cotan_laplacian(*load_obj(path))
    _, vectors = eigsh(laplacian, k, mass, sigma=-1e-8)
    return vectors, mass.diagonal()


def oracle_map(source: Path, target: Path, truth: Path | None, out: Path, k: int = 100) -> None:
    """The ground truth's own functional map at k pairs, turned into a point map."""
    from scipy.spatial import cKDTree

    phi_s, _ = spectral_basis(source, k)
    phi_t, mass_t = spectral_basis(target, k)
    gt = np.arange(len(phi_t)) if truth is None else np.load(truth)
    c = phi_t.T @ (mass_t[:, None] * phi_s[gt])
    np.save(out, cKDTree(phi_s @ c.T).query(phi_t)[1].astype(np.int64))


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--adf", default=str(ROOT / "target/release/adf"))
    parser.add_argument("--pairs", type=int, default=0, help="only the first N pairs")
    parser.add_argument("--only", default="", help="only pairs whose name contains this")
    parser.add_argument("--skip-pyfm", action="store_true")
    parser.add_argument("--oracle", action="store_true", help="add the bound (see above)")
    parser.add_argument(
        "--oracle-k", type=int, default=100, help="pairs of the bound's functional map"
    )
    args = parser.parse_args()
    chosen = [p for p in pairs() if args.only in p[0]]
    if args.pairs:
        chosen = chosen[: args.pairs]
    print(f"machine: {machine()}")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, source, target, truth in chosen:
            ours = Path(tmp) / "adf.npy"
            t_adf = run_adf(args.adf, source, target, ours)
            s_adf = score(args.adf, ours, source, truth)
            row = {"pair": name, "adf": (s_adf, t_adf)}
            if not args.skip_pyfm:
                theirs = Path(tmp) / "pyfm.npy"
                t_pyfm = run_pyfm(source, target, theirs)
                row["pyfm"] = (score(args.adf, theirs, source, truth), t_pyfm)
            if args.oracle:
                bound = Path(tmp) / "oracle.npy"
                oracle_map(source, target, truth, bound, k=args.oracle_k)
                row["oracle"] = score(args.adf, bound, source, truth)["mean_error"]
            rows.append(row)
            print(format_row(row), flush=True)
    print_summary(rows, args.oracle_k)
    return 0


def cell(s: dict, t: float) -> str:
    flips = "n/a" if s["flips"] is None else f"{100 * s['flips']:.1f}%"
    return f"{s['mean_error']:.4f} | {100 * s['within'][1][1]:.1f}% | {flips} | {t:.2f}"


def format_row(row: dict) -> str:
    out = f"| {row['pair']} | {cell(*row['adf'])} |"
    if "pyfm" in row:
        out += f" {cell(*row['pyfm'])} | {row['pyfm'][1] / row['adf'][1]:.1f}× |"
    if "oracle" in row:
        out += f" {row['oracle']:.4f} |"
    return out


def print_summary(rows: list[dict], oracle_k: int = 100) -> None:
    if not rows:
        return
    errors = [r["adf"][0]["mean_error"] for r in rows]
    seconds = [r["adf"][1] for r in rows]
    line = (
        f"adf: mean error {np.mean(errors):.4f} (worst {max(errors):.4f}), "
        f"{np.sum(seconds):.1f} s in all"
    )
    if "pyfm" in rows[0]:
        perr = [r["pyfm"][0]["mean_error"] for r in rows]
        psec = [r["pyfm"][1] for r in rows]
        line += (
            f"; pyFM: mean error {np.mean(perr):.4f} (worst {max(perr):.4f}), "
            f"{np.sum(psec):.1f} s; "
            f"adf {np.sum(psec) / np.sum(seconds):.1f}× faster in all"
        )
    if "oracle" in rows[0]:
        bounds = [r["oracle"] for r in rows]
        line += f"; the k = {oracle_k} bound: mean {np.mean(bounds):.4f} (worst {max(bounds):.4f})"
    print(line)


if __name__ == "__main__":
    sys.exit(main())
