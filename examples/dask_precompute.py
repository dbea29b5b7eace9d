#!/usr/bin/env python3
"""Eigenbases for many meshes on a Dask cluster: one ``NAME.npz`` per mesh, resumable.

    python examples/dask_precompute.py MESH_OR_FOLDER... --out DIR [-k 128]
        [--scheduler tcp://HOST:8786] [--workers 4] [--backend cpu]

Each mesh becomes one task that loads it, runs ``adf.eigen(V, F, k, threads=1)`` and writes
``DIR/NAME.npz`` (``evals`` (k,), ``evecs`` (N, k), ``details`` JSON) through a temporary
file renamed into place, so an interrupted run never leaves a half-written output and a
rerun skips what exists. A mesh that fails is reported (``DIR/errors.json``, and on stderr)
without stopping the others; the exit code is 1 when any failed.

Without ``--scheduler`` a ``LocalCluster`` of ``--workers`` single-threaded processes runs
here; with it, the tasks go to that scheduler's workers (which need ``adf`` installed and
the mesh and output paths visible, e.g. on a shared file system).
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import sys
import time

MESH_SUFFIXES = {".obj", ".off", ".ply"}


def find_meshes(inputs: list[str]) -> list[pathlib.Path]:
    meshes: list[pathlib.Path] = []
    for item in inputs:
        p = pathlib.Path(item)
        if p.is_dir():
            meshes.extend(sorted(q for q in p.iterdir() if q.suffix.lower() in MESH_SUFFIXES))
        else:
            meshes.append(p)
    return meshes


def output_names(meshes: list[pathlib.Path]) -> list[str]:
    """File stems, made unique (a.obj and a.off → a, a-2) in list order."""
    seen: dict[str, int] = {}
    names = []
    for m in meshes:
        stem = m.stem
        seen[stem] = seen.get(stem, 0) + 1
        names.append(stem if seen[stem] == 1 else f"{stem}-{seen[stem]}")
    return names


def eigenbasis_task(mesh: str, out: str, k: int, backend: str) -> dict:
    """Runs on a worker: one mesh → one .npz. Never raises; failures come back as data."""
    import numpy as np

    import adf

    start = time.perf_counter()
    try:
        V, F = adf.load(mesh)
        evals, evecs, details = adf.eigen(V, F, k, backend=backend, threads=1, return_details=True)
        tmp = f"{out}.partial-{os.getpid()}"
        with open(tmp, "wb") as fh:
            np.savez(fh, evals=evals, evecs=evecs, details=json.dumps(details))
        os.replace(tmp, out)
        return {
            "mesh": mesh,
            "status": "ok",
            "vertices": int(V.shape[0]),
            "max_relative_residual": details["max_relative_residual"],
            "seconds": time.perf_counter() - start,
        }
    except Exception as e:  # reported per mesh; the run goes on
        return {"mesh": mesh, "status": "error", "error": f"{type(e).__name__}: {e}"}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("meshes", nargs="+", help="mesh files or folders of them")
    ap.add_argument("--out", required=True, help="output folder (NAME.npz per mesh)")
    ap.add_argument("-k", type=int, default=128, help="eigenpairs per mesh (default 128)")
    ap.add_argument("--backend", default="cpu", help="adf backend (cpu, gpu, cpu-iterative)")
    ap.add_argument("--scheduler", help="address of a running Dask scheduler")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="LocalCluster size")
    args = ap.parse_args(argv)

    from dask.distributed import Client, LocalCluster, as_completed

    out_dir = pathlib.Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    meshes = find_meshes(args.meshes)
    jobs = [
        (str(m.resolve()), str((out_dir / f"{name}.npz").resolve()))
        for m, name in zip(meshes, output_names(meshes))
    ]
    todo = [(m, o) for m, o in jobs if not os.path.exists(o)]
    print(f"{len(jobs)} meshes, {len(jobs) - len(todo)} already done", file=sys.stderr)

    if args.scheduler:
        client = Client(args.scheduler)
    else:
        cluster = LocalCluster(
            n_workers=args.workers, threads_per_worker=1, processes=True, dashboard_address=None
        )
        client = Client(cluster)
    results = []
    try:
        futures = [
            client.submit(eigenbasis_task, m, o, args.k, args.backend, pure=False) for m, o in todo
        ]
        for i, future in enumerate(as_completed(futures), 1):
            r = future.result()
            results.append(r)
            line = f"[{i}/{len(todo)}] {r['mesh']}: {r['status']}"
            if r["status"] == "error":
                line += f" ({r['error']})"
            print(line, file=sys.stderr)
    finally:
        client.close()
        if not args.scheduler:
            cluster.close()
    errors = sorted((r for r in results if r["status"] == "error"), key=lambda r: r["mesh"])
    report = out_dir / "errors.json"
    tmp = report.with_suffix(".json.partial")
    tmp.write_text(json.dumps(errors, indent=2) + "\n")
    os.replace(tmp, report)
    done = sum(r["status"] == "ok" for r in results)
    print(
        f"{done} written, {len(jobs) - len(todo)} skipped, {len(errors)} failed (see {report})",
        file=sys.stderr,
    )
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())
