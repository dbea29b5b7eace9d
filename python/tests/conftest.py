"""Shared fixtures: the shipped mesh, generated spheres, the shared data and the CLI."""

from __future__ import annotations

import os
import pathlib
import subprocess

import numpy as np
import pytest

import adf

ROOT = pathlib.Path(__file__).resolve().parents[2]
SHARED = ROOT.parent / "shared"


def icosphere(level: int) -> tuple[np.ndarray, np.ndarray]:
    """The unit icosphere: 10·4^level + 2 vertices (the engine's generator does the same)."""
    t = (1.0 + 5.0**0.5) / 2.0
    v = [
        (-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0),
        (0, -1, t), (0, 1, t), (0, -1, -t), (0, 1, -t),
        (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1),
    ]  # fmt: skip
    f = [
        (0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11),
        (1, 5, 9), (5, 11, 4), (11, 10, 2), (10, 7, 6), (7, 1, 8),
        (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8), (3, 8, 9),
        (4, 9, 5), (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1),
    ]  # fmt: skip
    verts = np.array(v, dtype=np.float64)
    faces = np.array(f, dtype=np.int64)
    for _ in range(level):
        edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
        edges.sort(axis=1)
        unique, inverse = np.unique(edges, axis=0, return_inverse=True)
        inverse = inverse.reshape(-1)
        mid = verts.shape[0] + inverse
        m = len(faces)
        a, b, c = mid[:m], mid[m : 2 * m], mid[2 * m :]
        verts = np.concatenate([verts, 0.5 * (verts[unique[:, 0]] + verts[unique[:, 1]])])
        x, y, z = faces[:, 0], faces[:, 1], faces[:, 2]
        faces = np.concatenate(
            [np.stack(s, axis=1) for s in ((x, a, c), (y, b, a), (z, c, b), (a, b, c))]
        )
    verts /= np.linalg.norm(verts, axis=1, keepdims=True)
    return verts, faces


@pytest.fixture(scope="session")
def spot() -> tuple[np.ndarray, np.ndarray]:
    return adf.load(ROOT / "assets" / "spot.obj")


@pytest.fixture(scope="session")
def sphere3() -> tuple[np.ndarray, np.ndarray]:
    return icosphere(3)


@pytest.fixture(scope="session")
def sphere6() -> tuple[np.ndarray, np.ndarray]:
    return icosphere(6)


def shared(*parts: str) -> pathlib.Path:
    path = SHARED.joinpath(*parts)
    if not path.exists():
        pytest.fail(f"{path} is missing: the tests read ../shared beside the checkout")
    return path


def cli() -> pathlib.Path:
    """The release binary that `cargo test --release` (the README's first test step) builds."""
    binary = pathlib.Path(os.environ.get("ADF_BIN", ROOT / "target" / "release" / "adf"))
    if not binary.exists():
        subprocess.run(["cargo", "build", "--release", "--bin", "adf"], cwd=ROOT, check=True)
    return binary
