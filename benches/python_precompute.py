#!/usr/bin/env python3
"""The DiffusionNet-style eigenbasis precompute over the PSB models, three ways, one run.

    .venv/bin/python benches/python_precompute.py [--k 128] [--psb ../shared/psb/off] [--limit N]

(a) robust_laplacian + ``scipy.sparse.linalg.eigsh(L + 1e-8 M, k, M, sigma=1e-8)`` (what
    DiffusionNet's ``compute_operators`` does), (b) robust_laplacian + ``adf.eigsh`` on the
    same ``L, M`` (the one-line change), (c) ``adf.eigen(V, F, k)`` (adf's own operator).
Each configuration runs in a child process twice: with one thread (BLAS, adf) and with all
cores. Prints per-configuration totals, ratios against (a), where the time goes, and the
largest eigenvalue disagreement of (b) against (a) on the same matrices (relative to
max(λ, λ₁)); records the machine.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import platform
import subprocess
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]


def machine() -> str:
    cpu = platform.processor() or "unknown CPU"
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    mem = ""
    try:
        kb = int(open("/proc/meminfo").readline().split()[1])
        mem = f", {kb / 2**20:.0f} GiB"
    except (OSError, ValueError, IndexError):
        pass
    return f"{cpu}, {os.cpu_count()} cores{mem}, Python {platform.python_version()}"


def child(args: argparse.Namespace) -> None:
    """One configuration; prints one JSON line per mesh."""
    import numpy as np
    import robust_laplacian
    import scipy
    import scipy.sparse.linalg as sla

    import adf

    threads = 1 if args.threads == "1" else 0
    meshes = sorted(pathlib.Path(args.psb).glob("*.off"), key=lambda p: int(p.stem))
    if args.limit:
        meshes = meshes[: args.limit]
    info = {"numpy": np.__version__, "scipy": scipy.__version__, "adf": adf.__version__}
    try:
        from threadpoolctl import threadpool_info

        info["blas"] = [
            f"{p.get('internal_api')} {p.get('version')} {p.get('num_threads')} threads"
            for p in threadpool_info()
        ]
    except ImportError:
        pass
    print(json.dumps({"info": info}), flush=True)
    eps = 1e-8
    for path in meshes:
        V, F = adf.load(path)
        t0 = time.perf_counter()
        L, M = robust_laplacian.mesh_laplacian(V, F)
        t1 = time.perf_counter()
        w_a, phi_a = sla.eigsh((L + eps * M).tocsc(), args.k, M, sigma=eps)
        t2 = time.perf_counter()
        w_b, phi_b = adf.eigsh(L + eps * M, args.k, M, sigma=eps, threads=threads)
        t3 = time.perf_counter()
        w_c, phi_c, details = adf.eigen(V, F, args.k, threads=threads, return_details=True)
        t4 = time.perf_counter()
        scale = np.maximum(np.abs(w_a), w_a[1])
        stats = details["solver"]
        print(
            json.dumps(
                {
                    "mesh": path.stem,
                    "vertices": int(V.shape[0]),
                    "laplacian_s": t1 - t0,
                    "scipy_s": t2 - t1,
                    "adf_eigsh_s": t3 - t2,
                    "adf_eigen_s": t4 - t3,
                    "dlambda_b": float(np.max(np.abs(w_b - w_a) / scale)),
                    "parts_c": {
                        key: stats[key]
                        for key in (
                            "factor_seconds",
                            "apply_seconds",
                            "orthogonalise_seconds",
                            "rayleigh_ritz_seconds",
                            "residual_seconds",
                        )
                    },
                }
            ),
            flush=True,
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--k", type=int, default=128)
    ap.add_argument("--psb", default=str(ROOT.parent / "shared" / "psb" / "off"))
    ap.add_argument("--limit", type=int, default=0, help="first N models only")
    ap.add_argument("--threads", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.threads:
        child(args)
        return
    print(f"machine: {machine()}")
    print(f"k = {args.k}, models: {args.psb}" + (f" (first {args.limit})" if args.limit else ""))
    rows = []
    for threads in ("1", "all"):
        env = dict(os.environ)
        # A current numpy runs slower under these (see the env notes); unset for the bench.
        env.pop("OPENBLAS_CORETYPE", None)
        env.pop("OPENBLAS_L2_SIZE", None)
        for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
            if threads == "1":
                env[var] = "1"
            else:
                env.pop(var, None)
        cmd = [sys.executable, __file__, "--threads", threads, "--k", str(args.k)]
        cmd += ["--psb", args.psb, "--limit", str(args.limit)]
        out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True).stdout
        lines = [json.loads(line) for line in out.splitlines() if line.strip()]
        info, meshes = lines[0]["info"], lines[1:]
        rows.append((threads, info, meshes))

    print()
    header = (
        f"{'threads':>7} | {'models':>6} | {'(a) rl+scipy s':>14} | {'(b) rl+adf.eigsh s':>18} | "
        f"{'(c) adf.eigen s':>15} | {'(b) vs (a)':>10} | {'(c) vs (a)':>10} | "
        f"{'solve only (b)':>14} | {'max dλ/λ (b)':>12}"
    )
    print(header)
    print("-" * len(header))
    for threads, _info, meshes in rows:
        lap = sum(m["laplacian_s"] for m in meshes)
        a = lap + sum(m["scipy_s"] for m in meshes)
        b = lap + sum(m["adf_eigsh_s"] for m in meshes)
        c = sum(m["adf_eigen_s"] for m in meshes)
        solve_ratio = sum(m["scipy_s"] for m in meshes) / sum(m["adf_eigsh_s"] for m in meshes)
        dl = max(m["dlambda_b"] for m in meshes)
        print(
            f"{threads:>7} | {len(meshes):>6} | {a:>14.2f} | {b:>18.2f} | {c:>15.2f} | "
            f"{a / b:>9.2f}x | {a / c:>9.2f}x | {solve_ratio:>13.2f}x | {dl:>12.1e}"
        )
    for threads, info, meshes in rows:
        parts = {}
        for m in meshes:
            for key, v in m["parts_c"].items():
                parts[key] = parts.get(key, 0.0) + v
        total = sum(m["adf_eigen_s"] for m in meshes)
        lap = sum(m["laplacian_s"] for m in meshes)
        print(
            f"threads {threads}: robust_laplacian {lap:.2f} s of (a) and (b); (c) {total:.2f} s: "
            + ", ".join(f"{k.replace('_seconds', '')} {v:.2f} s" for k, v in parts.items())
        )
        print(f"  libraries: {info}")
    big = max(rows[0][2], key=lambda m: m["vertices"])
    print(
        f"largest model {big['mesh']} ({big['vertices']} vertices), one thread: scipy "
        f"{big['scipy_s']:.2f} s, adf.eigsh {big['adf_eigsh_s']:.2f} s, "
        f"adf.eigen {big['adf_eigen_s']:.2f} s"
    )


if __name__ == "__main__":
    main()
