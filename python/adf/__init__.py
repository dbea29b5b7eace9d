"""adf — spectral shape analysis of triangle meshes, from Python.

The engine is Rust (the ``adf`` crate); this package hands it numpy arrays and scipy sparse
matrices and gets numpy arrays back. Every function runs with the GIL released (other Python
threads keep running) and stops promptly on Ctrl-C with ``KeyboardInterrupt``.

Conventions (the same as the ``adf`` command line):

* vertices: ``(N, 3)`` float64 or float32; faces: ``(F, 3)`` int32 or int64, 0-based vertex
  rows; any memory layout (C, Fortran, sliced views). Results are float64.
* ``L`` is the cotangent Laplacian with the positive semi-definite sign
  (``L_ii = Σ_j w_ij``, ``L_ij = −w_ij``, ``w_ij = ½(cot α_ij + cot β_ij)``), ``M`` the
  barycentric lumped mass (a third of each incident triangle's area) or the consistent FEM
  mass; eigenpairs solve ``L φ = λ M φ`` with ``λ`` ascending (``λ₀ ≈ 0``) and
  ``φᵀ M φ = I``. On the unit sphere ``λ`` approaches ``l(l+1)``.
* The ADF is ``ADF_t(x) = Σ_{i≥1} exp(−t λ_i/λ₁) φ_i(x)²`` summed over the pairs whose weight
  is at least ``delta`` (Gębal et al., SGP 2009).
* Meshes are prepared as on the command line: vertices at identical positions are welded
  unless that makes the mesh non-manifold, vertices no face uses are dropped, and only the
  largest connected component is kept unless ``components="each"``. Per-vertex results are
  always in the input's numbering, with NaN for vertices that were dropped.

Errors: ``ValueError`` for bad input or an impossible request (the message names the
argument or the problem), ``FileNotFoundError``/``OSError`` for files, ``MemoryError`` when
a solve would need more memory than is available (refused before allocating),
:class:`GpuError` for GPU trouble (no adapter, out of device memory, device lost), and
``RuntimeError`` for numerical failures.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import _adf
from ._adf import GpuError

__all__ = [
    "GpuError",
    "MatchResult",
    "Skeleton",
    "adf",
    "descriptors",
    "eigen",
    "eigsh",
    "evaluate",
    "geodesic",
    "laplacian",
    "load",
    "match",
    "render",
    "segment",
    "set_memory_limit",
    "skeleton",
]

__version__: str = _adf.__version__

_DEFAULT_SEED = 0x05EEDADF


def _vertices(vertices: Any) -> np.ndarray:
    v = np.asarray(vertices)
    if v.dtype not in (np.float64, np.float32):
        if v.dtype.kind in "iu":
            v = v.astype(np.float64)
        else:
            raise TypeError(f"vertices must be float64 or float32, got dtype {v.dtype}")
    if v.ndim != 2 or v.shape[1] != 3:
        raise ValueError(f"vertices must have shape (N, 3), got {v.shape}")
    return v


def _faces(faces: Any) -> np.ndarray:
    f = np.asarray(faces)
    if f.dtype.kind not in "iu":
        raise TypeError(f"faces must be an integer array (0-based indices), got dtype {f.dtype}")
    if f.dtype not in (np.int32, np.int64):
        if f.dtype == np.uint64 and f.size and f.max() > np.iinfo(np.int64).max:
            raise ValueError("faces has an index beyond int64")
        f = f.astype(np.int64)
    if f.ndim != 2 or f.shape[1] != 3:
        raise ValueError(f"faces must have shape (F, 3) (triangles), got {f.shape}")
    return f


def _k(k: Any) -> int:
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)):
        raise TypeError(f"k must be an integer, got {type(k).__name__}")
    if k < 1:
        raise ValueError(f"k must be at least 1, got {k}")
    return int(k)


def _options(**kw: Any) -> dict:
    return {key: value for key, value in kw.items() if value is not None}


def load(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """Reads a mesh file (OBJ, OFF, PLY ASCII or binary).

    Returns ``(V, F)``: vertices ``(N, 3)`` float64 and faces ``(F, 3)`` int64, 0-based, as
    stored in the file (polygons are fanned into triangles; nothing is welded or dropped).
    Raises ``FileNotFoundError``/``OSError`` for unreadable files and ``ValueError`` naming
    the file and line for malformed ones.
    """
    return _adf.load(os.fspath(path))


def laplacian(vertices: Any, faces: Any, mass: str = "lumped") -> tuple[Any, Any]:
    """The cotangent Laplace–Beltrami operator of a mesh as scipy sparse matrices.

    Parameters
    ----------
    vertices : (N, 3) float64 or float32 array
    faces : (F, 3) int32 or int64 array, 0-based
    mass : ``"lumped"`` (diagonal, a third of each incident triangle's area per vertex) or
        ``"fem"`` (consistent P1 mass: A/6 on the diagonal, A/12 off it, per triangle)

    Returns
    -------
    (L, M) : ``scipy.sparse.csr_matrix`` of shape (N, N), float64. ``L`` is symmetric
        positive semi-definite with ``L @ 1 = 0`` (``L_ij = −½(cot α + cot β)``, so the sign
        and scaling are those of ``robust_laplacian.mesh_laplacian``; robust_laplacian also
        flips to an intrinsic Delaunay triangulation and mollifies with a larger ε, so its
        entries differ on meshes with obtuse or sliver triangles). Slivers and zero-area
        triangles are mollified (Sharp & Crane 2020), so no entry is NaN or infinite.

    The mesh is used exactly as given (no welding, no component selection), so row i is
    vertex i; a vertex no face uses has zero mass and is a ``ValueError``.
    """
    import scipy.sparse as sp

    v, f = _vertices(vertices), _faces(faces)
    (lp, li, lx), m, _details = _adf.laplacian(v, f, mass)
    n = v.shape[0]
    stiffness = sp.csr_matrix((lx, li, lp), shape=(n, n))
    if isinstance(m, tuple):
        mp, mi, mx = m
        mass_matrix = sp.csr_matrix((mx, mi, mp), shape=(n, n))
    else:
        mass_matrix = sp.diags(m, format="csr")
    return stiffness, mass_matrix


def eigen(
    vertices: Any,
    faces: Any,
    k: int,
    *,
    backend: str = "cpu",
    mass: str = "lumped",
    tolerance: float = 1e-8,
    threads: int = 0,
    seed: int = _DEFAULT_SEED,
    block_size: int = 16,
    adapter: str | None = None,
    components: str = "largest",
    repair: bool = False,
    return_details: bool = False,
) -> tuple[np.ndarray, np.ndarray] | tuple[np.ndarray, np.ndarray, dict]:
    """The lowest ``k`` eigenpairs of ``L φ = λ M φ`` of a mesh.

    Parameters
    ----------
    vertices : (N, 3) float64 or float32 array, any layout
    faces : (F, 3) int32 or int64 array, 0-based, any layout
    k : number of pairs, ``λ₀ ≈ 0`` included
    backend : ``"cpu"`` (shift-invert block Lanczos on a sparse Cholesky factor, f64,
        residuals to ``tolerance``), ``"gpu"`` (Chebyshev-filtered subspace iteration in
        WGSL on wgpu, f32 with mixed-precision refinement, residuals ≈ 1e-5) or
        ``"cpu-iterative"`` (the GPU's algorithm on the CPU)
    mass : ``"lumped"`` or ``"fem"`` (see :func:`laplacian`; the GPU backends need lumped)
    tolerance : target relative residual ``‖Lφ − λMφ‖ / (max(λ, λ₁)‖Mφ‖)``, in (0, 1)
    threads : cores the solve may use (0 = all); use 1 when running one solve per core
    seed : seed of the random start block (results are reproducible for a given seed)
    block_size : Krylov block size (at most 8 in a Chebyshev-filtered solve with a small
        factor, and in a memory-bound one: a basis of 3k over 2 GiB, which then takes 2k)
    adapter : GPU adapter name substring (default: ``ADF_ADAPTER``, else the best adapter)
    components : ``"largest"`` (keep the largest component by area), ``"error"`` (refuse
        meshes of several components); ``"each"`` is accepted when one component remains
    repair : split non-manifold vertices and edges first
    return_details : also return a dict with what ``adf eigen --json`` prints (residuals,
        timings, solver statistics, adapter, what was changed in the input)

    Returns
    -------
    evals : (k,) float64, ascending
    evecs : (N, k) float64 (Fortran order), column j = φ_j, ``φᵀMφ = I``; rows in the
        input's vertex numbering, NaN rows for vertices that preparation dropped
    details : dict, only with ``return_details=True``
    """
    v, f = _vertices(vertices), _faces(faces)
    opts = _options(
        backend=backend,
        mass=mass,
        tolerance=float(tolerance),
        threads=threads,
        seed=seed,
        block_size=block_size,
        adapter=adapter,
        components=components,
        repair=bool(repair),
    )
    values, vectors_t, details = _adf.eigen(v, f, _k(k), opts)
    if return_details:
        return values, vectors_t.T, json.loads(details)
    return values, vectors_t.T


def _csr_parts(a: Any, n: int, name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    import scipy.sparse as sp

    if not sp.issparse(a):
        a = np.asarray(a)
        if a.ndim != 2:
            raise ValueError(f"{name} must be a square matrix, got shape {a.shape}")
    if a.shape != (n, n):
        raise ValueError(f"{name} must be {n}×{n} (square, like L), got shape {a.shape}")
    c = sp.csr_matrix(a, dtype=np.float64)
    return (
        c.indptr.astype(np.int64, copy=False),
        c.indices.astype(np.int64, copy=False),
        c.data.astype(np.float64, copy=False),
    )


def eigsh(
    L: Any,
    k: int = 6,
    M: Any = None,
    *,
    sigma: float | None = None,
    which: str = "LM",
    return_eigenvectors: bool = True,
    backend: str = "cpu",
    tolerance: float = 1e-8,
    threads: int = 0,
    seed: int = _DEFAULT_SEED,
    block_size: int = 16,
    return_details: bool = False,
) -> Any:
    """The ``k`` smallest eigenpairs of ``L x = λ M x``: a drop-in for the shift-invert call
    ``scipy.sparse.linalg.eigsh(L, k, M, sigma=σ)`` that mesh pipelines make.

    ``L`` must be symmetric positive semi-definite and ``M`` symmetric positive definite
    (diagonal or general); ``M=None`` means the identity. Any scipy sparse matrix or dense
    array is accepted (converted to CSR, float64). ``sigma`` and ``which`` are accepted for
    compatibility: with a small ``sigma`` (as in ``sigma=1e-8``) scipy returns the pairs
    nearest σ, which for a positive semi-definite ``L`` are the smallest — what this
    returns; a ``sigma`` far inside the spectrum is a ``ValueError``. Rows of ``L`` need not
    sum to zero (``L + εM`` is fine on the cpu backend).

    Checked, each a ``ValueError`` with the reason: non-square or mismatched shapes,
    non-finite entries, asymmetry beyond ``1e-10 × max|entry|``, a negative diagonal,
    indefinite ``L`` (the factorisation of ``L + σM`` fails or an eigenvalue is below
    ``−1e-8 × max|λ|``), ``M`` not positive definite, ``k ≥ N``.

    Returns ``(evals (k,), evecs (N, k))`` like scipy (eigenvalues ascending, eigenvectors
    M-orthonormal), ``evals`` alone with ``return_eigenvectors=False``, and a details dict
    (residuals, timings, solver statistics) last with ``return_details=True``.
    """
    import scipy.sparse as sp

    if which not in ("LM", "SM", "SA"):
        raise ValueError(f"which={which!r}: adf.eigsh computes the smallest eigenvalues only")
    shape = L.shape if sp.issparse(L) else np.shape(L)
    if len(shape) != 2 or shape[0] != shape[1]:
        raise ValueError(f"L must be square, got shape {tuple(shape)}")
    n = int(shape[0])
    k = _k(k)
    if k >= n:
        raise ValueError(f"k = {k} must be smaller than N = {n} (as for scipy's eigsh)")
    lp, li, lx = _csr_parts(L, n, "L")
    if M is None:
        mp, mi, mx = (
            np.arange(n + 1, dtype=np.int64),
            np.arange(n, dtype=np.int64),
            np.ones(n, dtype=np.float64),
        )
    else:
        mp, mi, mx = _csr_parts(M, n, "M")
    opts = _options(
        backend=backend,
        tolerance=float(tolerance),
        threads=threads,
        seed=seed,
        block_size=block_size,
    )
    values, vectors_t, details = _adf.eigsh(n, lp, li, lx, mp, mi, mx, k, opts)
    if sigma is not None and sigma > 0 and sigma > values[-1]:
        raise ValueError(
            f"sigma = {sigma:g} lies above the {k} smallest eigenvalues; adf.eigsh returns "
            "the smallest (use sigma ≈ 0, as mesh pipelines do)"
        )
    out: list[Any] = [values]
    if return_eigenvectors:
        out.append(vectors_t.T)
    if return_details:
        out.append(json.loads(details))
    return out[0] if len(out) == 1 else tuple(out)


def adf(
    vertices: Any,
    faces: Any,
    t: float | Sequence[float],
    *,
    delta: float = 0.01,
    backend: str = "cpu",
    mass: str = "lumped",
    tolerance: float = 1e-8,
    threads: int = 0,
    seed: int = _DEFAULT_SEED,
    adapter: str | None = None,
    components: str = "largest",
    repair: bool = False,
    return_details: bool = False,
) -> Any:
    """The Auto Diffusion Function ``ADF_t(x) = Σ_{i≥1} exp(−t λ_i/λ₁) φ_i(x)²``.

    ``t`` is one scale (dimensionless: time in units of ``1/λ₁``) or a list of scales; as
    many eigenpairs are computed as the smallest ``t`` needs (every pair with weight
    ``exp(−tλ_i/λ₁) ≥ delta``, a cluster of equal eigenvalues kept whole). Values scale as
    1/area (``φᵀMφ = I``), so ``ADF·area`` is scale-invariant.

    Returns ``(N,)`` float64 for one ``t``, ``(N, T)`` for a list (column j = ``t[j]``), in
    the input's vertex numbering (NaN for dropped vertices and for components left out
    with ``components="each"``), and a details dict (what ``adf field --json`` prints:
    eigenpairs, λ₁, residuals, feature points per t) with ``return_details=True``.
    Solver options as for :func:`eigen`.
    """
    v, f = _vertices(vertices), _faces(faces)
    single = np.ndim(t) == 0
    ts = [float(t)] if single else [float(x) for x in t]
    opts = _options(
        backend=backend,
        mass=mass,
        tolerance=float(tolerance),
        threads=threads,
        seed=seed,
        adapter=adapter,
        components=components,
        repair=bool(repair),
    )
    values_t, details = _adf.adf_fields(v, f, ts, float(delta), opts)
    values = values_t[0] if single else values_t.T
    if return_details:
        return values, json.loads(details)
    return values


@dataclass
class SkeletonNode:
    """A skeleton node: ``kind`` is ``"joint"``, ``"improvement"`` (a joint holding detail
    its scale does not resolve) or ``"tip"``; ``vertices`` are input vertex indices."""

    id: int
    kind: str
    position: np.ndarray
    vertices: np.ndarray


@dataclass
class SkeletonBone:
    """A bone from node ``start`` (lower ADF) to node ``end``; ``polyline`` (P, 3) runs
    through level-set centres; ``t`` is the level it came from."""

    id: int
    start: int
    end: int
    polyline: np.ndarray
    vertices: np.ndarray
    t: float


@dataclass
class Skeleton:
    """The skeleton and segmentation of §5 of the paper (the fields of ``skel.json``).

    ``vertex_labels`` (N,) and ``face_labels`` (F,) are segment labels in the input's
    numbering (-1 for vertices preparation dropped; dropped faces share one extra label),
    ``details`` is what ``adf skeleton --json`` prints.
    """

    nodes: list[SkeletonNode]
    bones: list[SkeletonBone]
    levels: list[float]
    epsilons: list[float]
    vertex_labels: np.ndarray
    face_labels: np.ndarray
    details: dict = field(default_factory=dict)
    _json: str = field(default="", repr=False)

    @property
    def segments(self) -> int:
        """Number of segments."""
        return int(self.details.get("segments", len(np.unique(self.face_labels))))

    def count(self, kind: str) -> int:
        """Number of nodes of a kind (``"joint"``, ``"improvement"``, ``"tip"``)."""
        return sum(1 for n in self.nodes if n.kind == kind)

    def to_json(self) -> str:
        """The skeleton as ``adf skeleton --out`` writes it."""
        return self._json


def _skeleton(
    v: np.ndarray, f: np.ndarray, t, kappa, levels, t_min, geometry, limb_ends, cuts, opts
) -> Skeleton:
    text, vertex_labels, face_labels, details = _adf.skeleton(
        v, f, t, kappa, levels, t_min, geometry, limb_ends, cuts, opts
    )
    s = json.loads(text)
    return Skeleton(
        nodes=[
            SkeletonNode(
                id=n["id"],
                kind=n["kind"],
                position=np.asarray(n["position"], dtype=np.float64),
                vertices=np.asarray(n["vertices"], dtype=np.int64),
            )
            for n in s["nodes"]
        ],
        bones=[
            SkeletonBone(
                id=b["id"],
                start=b["from"],
                end=b["to"],
                polyline=np.asarray(b["polyline"], dtype=np.float64).reshape(-1, 3),
                vertices=np.asarray(b["vertices"], dtype=np.int64),
                t=b["t"],
            )
            for b in s["bones"]
        ],
        levels=s["levels"],
        epsilons=s["epsilons"],
        vertex_labels=vertex_labels,
        face_labels=face_labels,
        details=json.loads(details),
        _json=text,
    )


def skeleton(
    vertices: Any,
    faces: Any,
    *,
    t: float = 1.0,
    kappa: float = 0.05,
    levels: int | None = None,
    t_min: float | None = None,
    geometry: str = "inside",
    limb_ends: str = "tip",
    cuts: str = "concave",
    backend: str = "cpu",
    tolerance: float = 1e-8,
    threads: int = 0,
    seed: int = _DEFAULT_SEED,
    adapter: str | None = None,
    components: str = "largest",
    repair: bool = False,
) -> Skeleton:
    """The skeleton of §5 from the ADF's Reeb graphs at ``t, t/2, …`` (a closed manifold).

    ``kappa`` sets the joint threshold ``ε = κμ``; ``levels`` (default 3) or ``t_min`` (the
    finest t) set the hierarchy. ``geometry="inside"`` (default) puts bone polylines through
    level-set centres about every 1% of the bounding-box diagonal, smoothed and kept inside
    the surface with the joint centres; ``"paper"`` is §5.5 as written.
    ``limb_ends="tip"`` (default) makes an improvement joint that ends a single bone (a
    protrusion whose top holds several maxima) that bone's tip; ``"paper"`` keeps it an
    improvement joint (§5.3). ``cuts="profile"`` also ends segments where a bone's
    cross-section bends inward (a neck, the inner corner of a step); ``cuts="concave"``
    (default) does that, also cuts along rings of sharp concave creases (a shaft's shallow
    steps), keeps valley joints (the field's minimum between two parts: a bust's neck, the
    bridge of glasses) apart, and then joins neighbouring segments whose common boundary is
    neither concave (deep inside the two parts' convex hull) nor on a crease (a cut across a
    smooth wall or along a convex rim is joined); ``"paper"`` keeps a bone one segment
    (§5.5). Returns a :class:`Skeleton`. Solver options as for :func:`eigen`; open or
    non-manifold meshes are a ``ValueError``.
    """
    v, f = _vertices(vertices), _faces(faces)
    opts = _options(
        backend=backend,
        tolerance=float(tolerance),
        threads=threads,
        seed=seed,
        adapter=adapter,
        components=components,
        repair=bool(repair),
    )
    return _skeleton(v, f, float(t), float(kappa), levels, t_min, geometry, limb_ends, cuts, opts)


def segment(
    vertices: Any,
    faces: Any,
    *,
    t: float = 1.0,
    kappa: float = 0.05,
    levels: int | None = None,
    t_min: float | None = None,
    cuts: str = "concave",
    backend: str = "cpu",
    tolerance: float = 1e-8,
    threads: int = 0,
    seed: int = _DEFAULT_SEED,
    adapter: str | None = None,
    components: str = "largest",
    repair: bool = False,
) -> np.ndarray:
    """The segmentation of §5.5: one int64 label per input face, (F,) — the labels
    ``adf segment --out`` writes. Options as for :func:`skeleton` (its ``geometry`` and
    ``limb_ends`` do not change the labels, so they are not asked for and the skeleton's
    points are not placed)."""
    return skeleton(
        vertices,
        faces,
        t=t,
        kappa=kappa,
        levels=levels,
        t_min=t_min,
        geometry="paper",
        cuts=cuts,
        backend=backend,
        tolerance=tolerance,
        threads=threads,
        seed=seed,
        adapter=adapter,
        components=components,
        repair=repair,
    ).face_labels


def evaluate(labels: Any, truth: Any) -> dict:
    """Scores a segmentation against a reference (the Princeton benchmark's measures).

    ``labels`` and ``truth`` are one non-negative integer label per face, (F,). Returns a
    dict with ``rand_index_error``, ``hamming`` (and ``hamming_rm``, ``hamming_rf``),
    ``gce`` and ``lce``; all in [0, 1], 0 for identical segmentations up to renaming.
    """
    a = np.ascontiguousarray(np.asarray(labels).astype(np.int64, copy=False))
    b = np.ascontiguousarray(np.asarray(truth).astype(np.int64, copy=False))
    return json.loads(_adf.evaluate(a, b))


def set_memory_limit(limit: float | str | None) -> int | None:
    """Caps the memory this process's solves plan for, or lifts the cap (``None``).

    ``limit`` is bytes or a size such as ``"20G"`` or ``"16GiB"``. A solve sizes itself to
    fit under the cap with what the process already holds (a band solve takes a smaller
    basis, down to the least it converges with) or raises ``MemoryError`` before it
    allocates, as it does against the machine's and the control group's memory (a Slurm
    job's ``--mem``). The same as the CLI's ``--memory-limit``. Returns the cap in bytes.
    """
    return _adf.set_memory_limit(limit)


def render(
    vertices: Any,
    faces: Any,
    values: Any = None,
    *,
    t: float | Sequence[float] | None = None,
    signed: bool = False,
    segments: Any = None,
    skeleton: Skeleton | None = None,
    label: str | None = None,
    view: str = "auto",
    size: tuple[int, int] = (800, 600),
    isolines: int = 10,
    grid: bool = False,
    renderer: str = "auto",
    path: str | os.PathLike | None = None,
    adapter: str | None = None,
) -> np.ndarray:
    """A picture of the mesh: per-vertex ``values`` (viridis with iso-curves and legend, or
    blue–white–red symmetric about 0 with ``signed=True``), ``segments`` (one label per
    face), the ADF at ``t`` (computed; a sequence of t gives them side by side in one view,
    each with its own range and legend — the paper's Figure 3), or plain grey; a
    :class:`Skeleton` drawn through the surface. ``label`` titles the legend (default: "ADF,
    t = 1/2" for the ADF, "field", "signed field", "segments: n").

    ``view`` is ``"auto"`` (along the shape's axis of least extent, up along its largest: the
    same picture however the mesh is rotated), front, side, back, top (the file's axes) or
    ``"AZ,EL"`` in degrees; ``size`` is ``(width, height)`` of one picture; ``grid`` gives a
    2×2 sheet of the four named views. ``renderer`` is ``"auto"`` (a hardware GPU if there is
    one, else the CPU), ``"gpu"`` (any adapter, lavapipe included; :class:`GpuError` without
    one) or ``"cpu"`` — no driver is needed for a picture.

    Returns an ``(H, W, 4)`` uint8 RGBA array, and writes a PNG to ``path`` when given.
    """
    v, f = _vertices(vertices), _faces(faces)
    width, height = (int(size[0]), int(size[1]))
    vals = None
    labels = None
    ts: list[float] = [1.0]
    if segments is not None:
        kind = "segments"
        labels = np.ascontiguousarray(np.asarray(segments).astype(np.int64, copy=False))
    elif values is not None:
        kind = "signed" if signed else "field"
        vals = np.ascontiguousarray(np.asarray(values, dtype=np.float64))
        if vals.ndim != 1:
            raise ValueError(f"values must be one per vertex, (N,), got shape {vals.shape}")
    elif t is not None:
        kind = "adf"
        ts = [float(x) for x in np.atleast_1d(np.asarray(t, dtype=np.float64))]
        if not ts:
            raise ValueError("t is an empty sequence")
    else:
        kind = "plain"
    return _adf.render_image(
        v,
        f,
        kind,
        vals,
        labels,
        ts,
        label,
        skeleton.to_json() if skeleton is not None else None,
        width,
        height,
        view,
        int(isolines),
        bool(grid),
        renderer,
        os.fspath(path) if path is not None else None,
        _options(adapter=adapter),
    )


def geodesic(
    vertices: Any,
    faces: Any,
    sources: Any,
    *,
    each: bool = False,
    components: str = "largest",
    repair: bool = False,
) -> np.ndarray:
    """Geodesic distances from source vertices, by the heat method on the intrinsic Delaunay
    triangulation (as ``adf geodesic``).

    ``sources``: one vertex index or a sequence of them (the input's numbering). Returns
    ``(N,)`` float64, the distance of every vertex to the nearest source, or with
    ``each=True`` ``(N, S)``, one column per source; NaN for vertices preparation dropped.
    """
    v, f = _vertices(vertices), _faces(faces)
    src = np.atleast_1d(np.asarray(sources))
    if src.dtype.kind not in "iu":
        raise TypeError(f"sources must be vertex indices (integers), got dtype {src.dtype}")
    if src.size == 0:
        raise ValueError("sources is empty: give at least one source vertex")
    opts = _options(components=components, repair=bool(repair))
    columns = _adf.geodesic(v, f, [int(x) for x in src.ravel()], bool(each), opts)
    return columns.T if each else columns[0]


@dataclass
class MatchResult:
    """A dense correspondence from :func:`match` (maps in the inputs' vertex numbering).

    Attributes
    ----------
    p2p : (N_target,) int64, ``p2p[j]`` = the source vertex matched to target vertex j
        (−1 for a target vertex left out of the analysis)
    p2p_reverse : (N_source,) int64, ``p2p_reverse[i]`` = the target vertex of source vertex i
    fmap : (k, k) float64, the functional map: target coefficients = ``fmap @`` source's
        (both eigenbases area-normalised)
    landmarks : (L, 2) int64, matched ADF feature points (source vertex, target vertex) in
        the analysed meshes' numbering, empty when none matched
    details : dict, what ``adf match --json`` reports (orientation decision, energies,
        timings, settings)
    """

    p2p: np.ndarray
    p2p_reverse: np.ndarray
    fmap: np.ndarray
    landmarks: np.ndarray
    details: dict = field(default_factory=dict)


def match(
    source_vertices: Any,
    source_faces: Any,
    target_vertices: Any,
    target_faces: Any,
    *,
    k_fit: int = 30,
    k_max: int = 100,
    backend: str = "cpu",
    threads: int = 0,
    components: str = "largest",
    repair: bool = False,
) -> MatchResult:
    """Dense correspondence between two meshes (as ``adf match``): ADF feature points
    matched by signature, geodesic consistency and handedness (left and right decided
    explicitly), a functional map fitted to descriptors and to heat kernels at the matched
    points, refined by ZoomOut from ``k_fit`` to ``k_max`` pairs.

    Meshes may differ in triangulation, resolution, vertex order, scale and placement.
    Raises ``ValueError`` for meshes too small to match or malformed arrays.
    """
    a, b = _vertices(source_vertices), _faces(source_faces)
    c, d = _vertices(target_vertices), _faces(target_faces)
    opts = _options(backend=backend, threads=threads, components=components, repair=bool(repair))
    p2p, reverse, fmap, details = _adf.match_meshes(a, b, c, d, _k(k_fit), _k(k_max), opts)
    info = json.loads(details)
    pairs = (info.get("landmarks") or {}).get("pairs") or []
    landmarks = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    return MatchResult(p2p=p2p, p2p_reverse=reverse, fmap=fmap, landmarks=landmarks, details=info)


def descriptors(
    vertices: Any,
    faces: Any,
    kind: str = "adf",
    *,
    count: int = 32,
    k: int = 100,
    backend: str = "cpu",
    components: str = "largest",
    repair: bool = False,
) -> np.ndarray:
    """Scale-free pointwise spectral descriptors from the lowest ``k`` eigenpairs:
    ``"adf"`` (the ADF at ``count`` log-spaced t in units of 1/λ₁), ``"hks"`` (the heat kernel
    signature, φ₀ included) or ``"wks"`` (the wave kernel signature over log λ). Each is
    multiplied by the area, so a scaled copy of a shape gets the same values. Returns
    ``(N, count)`` float64, NaN rows for dropped vertices.
    """
    if kind not in ("adf", "hks", "wks"):
        raise ValueError(f"kind must be 'adf', 'hks' or 'wks', got {kind!r}")
    v, f = _vertices(vertices), _faces(faces)
    opts = _options(backend=backend, components=components, repair=bool(repair))
    columns = _adf.descriptors(v, f, kind, _k(count), _k(k), opts)
    return columns.T
