"""adf.eigen / adf.eigsh / adf.laplacian against scipy and robust_laplacian, input handling."""

from __future__ import annotations

import pathlib
import subprocess
import sys

import numpy as np
import pytest
import scipy.linalg as la
import scipy.sparse as sp
import scipy.sparse.linalg as sla

import adf


def clusters(values: np.ndarray, rtol: float = 1e-3) -> list[np.ndarray]:
    """Index groups of near-equal eigenvalues (relative gap < rtol to the next)."""
    scale = max(values[1], 1e-300)
    groups, current = [], [0]
    for i in range(1, len(values)):
        if values[i] - values[i - 1] < rtol * max(values[i], scale):
            current.append(i)
        else:
            groups.append(np.array(current))
            current = [i]
    groups.append(np.array(current))
    return groups


def assert_same_pairs(w_a, phi_a, w_b, phi_b, M, drop_last_cluster=True):
    scale = np.maximum(np.abs(w_b), w_b[1])
    np.testing.assert_array_less(np.abs(w_a - w_b) / scale, 1e-8)
    groups = clusters(w_b)
    if drop_last_cluster:
        groups = groups[:-1]  # may be cut by k
    assert sum(len(g) for g in groups) >= len(w_b) // 2
    for g in groups:
        s = np.linalg.svd(phi_a[:, g].T @ (M @ phi_b[:, g]), compute_uv=False)
        assert s.min() >= 1 - 1e-6, (g, s)
        assert s.max() <= 1 + 1e-6, (g, s)


def test_eigen_equals_scipy_shift_invert_on_the_same_matrices(spot):
    V, F = spot
    k = 36
    w, phi = adf.eigen(V, F, k)
    assert w.shape == (k,) and phi.shape == (V.shape[0], k)
    assert w.dtype == np.float64 and phi.dtype == np.float64
    L, M = adf.laplacian(V, F)
    w_s, phi_s = sla.eigsh(L, k, M, sigma=-1e-8)
    assert_same_pairs(w, phi, w_s, phi_s, M)
    np.testing.assert_allclose(phi.T @ (M @ phi), np.eye(k), atol=1e-9)


def test_eigen_keeps_clusters_whole_against_a_dense_solve(sphere3):
    # The icosphere's l = 5 cluster splits into near-equal groups; ARPACK (scipy's eigsh)
    # misses members of them at k = 36 on this mesh, so the reference is a dense solve.
    V, F = sphere3
    k = 36
    w, phi = adf.eigen(V, F, k)
    L, M = adf.laplacian(V, F)
    w_d, phi_d = la.eigh(L.toarray(), M.toarray(), subset_by_index=[0, k - 1])
    assert_same_pairs(w, phi, w_d, phi_d, M, drop_last_cluster=False)


def test_sphere_clusters_and_laplacian_conventions(sphere3):
    V, F = sphere3
    L, M = adf.laplacian(V, F)
    assert sp.isspmatrix_csr(L) and sp.isspmatrix_csr(M)
    assert abs(L - L.T).max() < 1e-14
    np.testing.assert_allclose(L @ np.ones(len(V)), 0, atol=1e-12)
    assert L.diagonal().min() > 0  # positive semi-definite sign
    assert abs(M.sum() - 4 * np.pi) < 0.01 * 4 * np.pi  # inscribed polyhedron: a little less
    w, _ = adf.eigen(V, F, 36)
    sizes = [len(g) for g in clusters(w, rtol=0.05)]
    assert sizes == [1, 3, 5, 7, 9, 11]  # multiplicities 2l+1, l = 0..5
    degree = np.repeat(np.arange(6), [1, 3, 5, 7, 9, 11])
    np.testing.assert_allclose(
        w[1:], (degree * (degree + 1))[1:], rtol=0.05
    )  # O(h²) at 642 vertices


def test_laplacian_matches_robust_laplacian_without_flips(sphere3):
    rl = pytest.importorskip("robust_laplacian")
    V, F = sphere3  # every triangle Delaunay: no intrinsic flips
    L, M = adf.laplacian(V, F)
    L_r, M_r = rl.mesh_laplacian(V, F, mollify_factor=0.0)
    assert abs(L - L_r).max() < 1e-10 * abs(L).max()
    assert abs(M - M_r).max() < 1e-10 * M.max()


def test_fem_mass(spot):
    V, F = spot
    L, M = adf.laplacian(V, F, mass="fem")
    assert M.nnz > len(V)
    w, phi = adf.eigen(V, F, 12, mass="fem")
    w_s, phi_s = sla.eigsh(L, 12, M, sigma=-1e-8)
    assert_same_pairs(w, phi, w_s, phi_s, M)


def test_eigsh_drop_in_for_robust_laplacian_pipelines(spot):
    rl = pytest.importorskip("robust_laplacian")
    V, F = spot
    L, M = rl.mesh_laplacian(V, F)
    eps = 1e-8
    L_eigsh = (L + eps * sp.identity(L.shape[0]) @ M).tocsc()  # DiffusionNet's recipe
    w_s, phi_s = sla.eigsh(L_eigsh, 24, M, sigma=eps)
    w, phi = adf.eigsh(L_eigsh, 24, M, sigma=eps)
    assert_same_pairs(w, phi, w_s, phi_s, M)
    w_only = adf.eigsh(L_eigsh, 24, M, sigma=eps, return_eigenvectors=False)
    np.testing.assert_allclose(w_only, w, rtol=1e-12)
    # General (non-diagonal) M and the standard problem (M = None).
    L2, M2 = adf.laplacian(V, F, mass="fem")
    assert_same_pairs(*adf.eigsh(L2, 10, M2), *sla.eigsh(L2, 10, M2, sigma=-1e-8), M2)
    A = (L2 + sp.identity(L2.shape[0])).tocsr()
    w3, v3 = adf.eigsh(A, 8)
    w3_s, v3_s = sla.eigsh(A, 8, sigma=0)
    assert_same_pairs(w3, v3, w3_s, v3_s, sp.identity(A.shape[0]))


def test_eigsh_details(spot):
    V, F = spot
    L, M = adf.laplacian(V, F)
    w, phi, details = adf.eigsh(L, 10, M, return_details=True)
    assert details["k"] == 10 and details["mass"] == "diagonal"
    assert details["max_relative_residual"] <= 1e-8
    _, _, d = adf.eigen(V, F, 10, return_details=True)
    for key in ("eigenvalues", "residuals", "max_relative_residual", "seconds", "solver"):
        assert key in d
    assert d["solver"]["backend"] == "cpu" and d["solver"]["operator_applications"] > 0


def test_dtypes_and_layouts_give_the_same_answer(spot):
    V, F = spot
    V32 = V.astype(np.float32)
    ref_w, ref_phi = adf.eigen(V32.astype(np.float64), F, 10)
    variants = {
        "float32": (V32, F),
        "int32": (V32.astype(np.float64), F.astype(np.int32)),
        "fortran": (np.asfortranarray(V32.astype(np.float64)), np.asfortranarray(F)),
    }
    wide_v = np.zeros((len(V), 6))
    wide_v[:, ::2] = V32
    wide_f = np.zeros((len(F), 6), dtype=np.int64)
    wide_f[:, 1::2] = F
    variants["sliced"] = (wide_v[:, ::2], wide_f[:, 1::2])
    assert not variants["sliced"][0].flags["C_CONTIGUOUS"]
    for name, (v, f) in variants.items():
        w, phi = adf.eigen(v, f, 10)
        np.testing.assert_allclose(w, ref_w, rtol=1e-12, atol=1e-14, err_msg=name)
        np.testing.assert_allclose(np.abs(phi), np.abs(ref_phi), atol=1e-9, err_msg=name)
    # float32 coordinates are the float64 problem of the rounded positions, not a different one.
    w64, _ = adf.eigen(V, F, 10)
    np.testing.assert_allclose(w64[1:], ref_w[1:], rtol=1e-5)


def test_bad_mesh_input_raises_clear_errors(spot):
    V, F = spot
    bad = V.copy()
    bad[7, 1] = np.nan
    with pytest.raises(ValueError, match="vertex 7 has a non-finite coordinate"):
        adf.eigen(bad, F, 5)
    out = F.copy()
    out[3, 2] = len(V)
    with pytest.raises(ValueError, match="face 3 refers to vertex"):
        adf.eigen(V, out, 5)
    neg = F.copy()
    neg[4, 0] = -1
    with pytest.raises(ValueError, match=r"faces\[4, 0\] = -1 is negative"):
        adf.eigen(V, neg, 5)
    with pytest.raises(ValueError, match=r"vertices must have shape \(N, 3\)"):
        adf.eigen(V[:, :2], F, 5)
    with pytest.raises(ValueError, match=r"faces must have shape \(F, 3\)"):
        adf.eigen(V, F[:, :2], 5)
    with pytest.raises(TypeError, match="faces must be an integer array"):
        adf.eigen(V, F.astype(np.float64), 5)
    with pytest.raises(ValueError, match="asked for 5000 eigenpairs but the mesh has only 2930"):
        adf.eigen(V, F, 5000)
    with pytest.raises(ValueError, match="k must be at least 1"):
        adf.eigen(V, F, 0)
    with pytest.raises(ValueError, match="backend must be cpu, gpu or cpu-iterative"):
        adf.eigen(V, F, 5, backend="cuda")
    with pytest.raises(ValueError, match=r"tolerance must be in \(0, 1\)"):
        adf.eigen(V, F, 5, tolerance=2.0)
    with pytest.raises(FileNotFoundError, match="nothing.obj"):
        adf.load("nothing.obj")


def test_bad_matrices_raise_clear_errors(spot):
    V, F = spot
    L, M = adf.laplacian(V, F)
    n = L.shape[0]
    with pytest.raises(ValueError, match="k = 2930 must be smaller than N = 2930"):
        adf.eigsh(L, n, M)
    with pytest.raises(ValueError, match="L must be square"):
        adf.eigsh(L[:, :-1], 5, M)
    with pytest.raises(ValueError, match="M must be 2930×2930"):
        adf.eigsh(L, 5, M[:-1, :-1])
    i, j = next((i, j) for i, j in zip(*L.nonzero()) if i < j)
    skew = L.tolil()
    skew[i, j] = skew[i, j] * 2
    with pytest.raises(ValueError, match=rf"L is not symmetric: L\[{i},{j}\]"):
        adf.eigsh(skew.tocsr(), 5, M)
    with pytest.raises(ValueError, match="not positive semi-definite"):
        adf.eigsh(-L, 5, M)
    # Symmetric, positive diagonal, but indefinite.
    indefinite = (L - 30.0 * M).tocsr()
    indefinite = indefinite + sp.diags(np.maximum(0, -indefinite.diagonal()) + 1e-3)
    with pytest.raises(ValueError, match="indefinite"):
        adf.eigsh(indefinite, 5, M)
    with pytest.raises(ValueError, match="M is not positive definite"):
        adf.eigsh(L, 5, -M)
    nan = L.copy()
    nan.data[0] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        adf.eigsh(nan, 5, M)
    with pytest.raises(ValueError, match="smallest eigenvalues only"):
        adf.eigsh(L, 5, M, which="LA")


def test_memory_guard_raises_memory_error(sphere6):
    V, F = sphere6  # 40,962 vertices: a dense solve would need ~40 GB
    with pytest.raises(MemoryError, match="needs about .* GB of memory"):
        adf.eigen(V, F, 30000)


def test_gpu_trouble_is_a_gpu_error(spot):
    V, F = spot
    assert issubclass(adf.GpuError, RuntimeError)
    try:
        adf.eigen(V, F, 8, backend="gpu", adapter="no adapter has this name")
    except adf.GpuError as e:
        assert "no GPU adapter" in str(e) or "adapter" in str(e)
    else:
        pytest.fail("an adapter that does not exist must raise adf.GpuError")


def test_a_memory_limit_refuses_a_solve_that_cannot_fit_and_lifts(sphere6):
    V, F = sphere6
    try:
        assert adf.set_memory_limit("1M") == 1_000_000
        with pytest.raises(MemoryError, match="under the memory limit of 0.00 GB"):
            adf.eigen(V, F, 60)
        with pytest.raises(ValueError, match="unknown unit"):
            adf.set_memory_limit("20X")
        with pytest.raises(TypeError, match="memory limit"):
            adf.set_memory_limit([1])
    finally:
        assert adf.set_memory_limit(None) is None
    w, _ = adf.eigen(V, F, 60)
    assert abs(w[1] - 2.0) < 1e-2


def test_a_solve_leaves_only_its_result_in_the_process():
    # In a fresh interpreter, so no other test's heap counts. glibc's own policy kept the
    # solver's freed blocks in the heap: 91 MB held after two calls beside a 33 MB result,
    # 64 MB once it was freed; the extension maps its large blocks itself (adf::heap): 46-50
    # MB and 16 MB (huge pages round some blocks up).
    script = """
import sys
sys.path.insert(0, sys.argv[1])
from conftest import icosphere
import adf

def rss():
    with open("/proc/self/status") as f:
        return next(int(l.split()[1]) * 1024 for l in f if l.startswith("VmRSS"))

V, F = icosphere(6)
before = rss()
for _ in range(2):
    w, phi = adf.eigen(V, F, 100)
held = rss() - before
del phi
print(w.size * V.shape[0] * 8, held, rss() - before)
"""
    if not pathlib.Path("/proc/self/status").exists():
        pytest.skip("reads the resident set from /proc")
    tests = str(pathlib.Path(__file__).resolve().parent)
    out = subprocess.run(
        [sys.executable, "-c", script, tests], capture_output=True, text=True, check=True
    ).stdout.split()
    result, held, after = (int(x) for x in out)
    assert result == 100 * 40962 * 8
    assert held <= 2.0 * result, f"{held / 1e6:.1f} MB held beside a {result / 1e6:.1f} MB result"
    assert after <= 0.75 * result, f"{after / 1e6:.1f} MB held after the result was freed"
