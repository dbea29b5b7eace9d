"""adf.match, adf.geodesic and adf.descriptors: the same results as the command line,
geodesics against potpourri3d and exact answers, scale-free descriptors, and the usual
exception types for bad input."""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest

import adf
from conftest import ROOT, SHARED, icosphere

LION = SHARED / "meshes/poses/lion"
ADF = ROOT / "target/release/adf"


def test_geodesic_on_the_sphere_is_the_great_circle_distance():
    v, f = icosphere(4)
    v = v / np.linalg.norm(v, axis=1, keepdims=True)
    d = adf.geodesic(v, f, 0)
    exact = np.arccos(np.clip(v @ v[0], -1.0, 1.0))
    assert d.shape == (len(v),)
    assert d[0] == 0.0
    assert np.abs(d - exact).mean() < 0.01 * np.pi
    both = adf.geodesic(v, f, [0, 5], each=True)
    assert both.shape == (len(v), 2)
    assert np.allclose(both[:, 0], d)


def test_geodesic_agrees_with_potpourri3d_on_a_sliver_filled_pose():
    pp3d = pytest.importorskip("potpourri3d")
    v, f = adf.load(LION / "lion_pose03.obj")
    ours = adf.geodesic(v, f, 4682)
    theirs = pp3d.MeshHeatMethodDistanceSolver(v, f).compute_distance(4682)
    # Both are the heat method on the intrinsic Delaunay triangulation; measured 0.6%.
    assert np.abs(ours - theirs).mean() / theirs.mean() < 0.02


def test_descriptors_are_scale_free():
    # k = 36: the sphere's clusters l ≤ 5 complete (a cut cluster's Σφ² depends on the basis
    # chosen inside it, so only whole clusters are invariant).
    v, f = icosphere(3)
    a = adf.descriptors(v, f, "adf", count=8, k=36)
    b = adf.descriptors(10.0 * v, f, "adf", count=8, k=36)
    assert a.shape == (len(v), 8)
    assert np.allclose(a, b, rtol=1e-6)
    w = adf.descriptors(v, f, "wks", count=8, k=36)
    assert np.allclose(w, adf.descriptors(3.0 * v, f, "wks", count=8, k=36), rtol=1e-6)
    with pytest.raises(ValueError, match="kind"):
        adf.descriptors(v, f, "sift")


def test_match_in_python_equals_the_command_line(tmp_path):
    source, target = LION / "lion_ref.obj", LION / "lion_pose03.obj"
    v1, f1 = adf.load(source)
    v2, f2 = adf.load(target)
    result = adf.match(v1, f1, v2, f2)
    assert result.p2p.shape == (len(v2),) and result.p2p.dtype == np.int64
    assert result.p2p_reverse.shape == (len(v1),)
    assert result.landmarks.shape[1] == 2 and len(result.landmarks) >= 3
    assert result.fmap.shape == (100, 100)
    assert result.details["landmarks"]["confidence"] > 0.5
    out = tmp_path / "map.npy"
    subprocess.run([ADF, "match", source, target, "--out", out, "--quiet"], check=True)
    assert np.array_equal(np.load(out), result.p2p)
    # Same triangulation: the identity is the truth.
    score = subprocess.run(
        [ADF, "evaluate", "--map", out, "--source", source, "--json", "--quiet"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    assert json.loads(score)["score"]["mean_error"] < 0.01


def test_match_refuses_bad_input_with_value_errors():
    v, f = icosphere(3)
    tri_v = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    tri_f = np.array([[0, 1, 2]])
    with pytest.raises(ValueError, match="too few"):
        adf.match(v, f, tri_v, tri_f)
    with pytest.raises(ValueError):
        adf.match(v, f, np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64))
    with pytest.raises(TypeError):
        adf.geodesic(v, f, [0.5])
    with pytest.raises(ValueError, match="does not exist"):
        adf.geodesic(v, f, [len(v) + 5])
