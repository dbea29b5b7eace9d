#!/usr/bin/env python3
"""The paper's method as the anchor: ARPACK shift-invert (scipy eigsh, sigma=-1e-8, SuperLU)
on the same cotangent Laplacian and lumped mass, built here independently with numpy.

Usage: scipy_anchor.py MESH.obj K  ->  one JSON line on stdout.
Run with OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 for the single-thread anchor.
"""

import json
import resource
import sys
import time

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import eigsh


def load_obj(path):
    vs, fs = [], []
    with open(path, "rb") as f:
        for line in f:
            if line.startswith(b"v "):
                vs.append([float(x) for x in line.split()[1:4]])
            elif line.startswith(b"f "):
                idx = [int(t.split(b"/")[0]) for t in line.split()[1:]]
                for i in range(1, len(idx) - 1):
                    fs.append([idx[0] - 1, idx[i] - 1, idx[i + 1] - 1])
    return np.array(vs), np.array(fs)


def cotan_laplacian(v, f):
    n = len(v)
    rows, cols, vals = [], [], []
    area = 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)
    for k in range(3):
        i, j, o = f[:, (k + 1) % 3], f[:, (k + 2) % 3], f[:, k]
        u, w = v[i] - v[o], v[j] - v[o]
        cot = np.einsum("ij,ij->i", u, w) / np.linalg.norm(np.cross(u, w), axis=1)
        rows += [i, j, i, j]
        cols += [j, i, i, j]
        vals += [-0.5 * cot, -0.5 * cot, 0.5 * cot, 0.5 * cot]
    L = sp.csc_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)
    )
    mass = np.zeros(n)
    for k in range(3):
        np.add.at(mass, f[:, k], area / 3.0)
    return L, sp.diags(mass).tocsc()


def main():
    path, k = sys.argv[1], int(sys.argv[2])
    t0 = time.perf_counter()
    v, f = load_obj(path)
    L, M = cotan_laplacian(v, f)
    t1 = time.perf_counter()
    vals, vecs = eigsh(L, k, M, sigma=-1e-8)
    t2 = time.perf_counter()
    order = np.argsort(vals)
    vals, vecs = vals[order], vecs[:, order]
    lam1 = vals[1]
    res = np.linalg.norm(L @ vecs - (M @ vecs) * vals, axis=0) / (
        np.maximum(np.abs(vals), lam1) * np.linalg.norm(M @ vecs, axis=0)
    )
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    print(
        json.dumps(
            {
                "seconds_operator": t1 - t0,
                "seconds_solve": t2 - t1,
                "seconds_total": t2 - t0,
                "peak_rss_bytes": peak,
                "max_relative_residual": float(res.max()),
                "eigenvalues": vals.tolist(),
            }
        )
    )


if __name__ == "__main__":
    main()
