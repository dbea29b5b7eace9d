"""ADF, skeleton, segmentation, evaluation and pictures from Python; the same numbers as the CLI."""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest

import adf
from conftest import ROOT, cli, shared


def run_cli(*args: str) -> dict:
    out = subprocess.run(
        [str(cli()), *args, "--json", "--quiet"], check=True, capture_output=True, text=True
    )
    return json.loads(out.stdout)


def test_python_and_cli_compute_the_same(tmp_path, spot):
    mesh = ROOT / "assets" / "spot.obj"
    V, F = spot
    # Eigenpairs.
    run_cli("eigen", str(mesh), "-k", "24", "--out", str(tmp_path / "e"))
    w_cli = np.load(tmp_path / "e" / "evals.npy")
    phi_cli = np.load(tmp_path / "e" / "evecs.npy")
    w, phi = adf.eigen(V, F, 24)
    np.testing.assert_allclose(w, w_cli, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(phi, phi_cli, rtol=1e-10, atol=1e-12)
    # ADF at two scales.
    run_cli("field", str(mesh), "-t", "1", "-t", "0.25", "--out", str(tmp_path / "f.npy"))
    np.testing.assert_allclose(adf.adf(V, F, [1.0, 0.25]), np.load(tmp_path / "f.npy"), rtol=1e-10)
    # Segmentation and skeleton.
    summary = run_cli("segment", str(mesh), "--out", str(tmp_path / "s.seg"))
    labels_cli = np.loadtxt(tmp_path / "s.seg", dtype=np.int64)
    s = adf.skeleton(V, F)
    np.testing.assert_array_equal(s.face_labels, labels_cli)
    np.testing.assert_array_equal(adf.segment(V, F), labels_cli)
    assert s.segments == summary["segments"]
    run_cli("skeleton", str(mesh), "--out", str(tmp_path / "skel.json"))
    skel_cli = json.loads((tmp_path / "skel.json").read_text())
    assert json.loads(s.to_json()) == skel_cli
    assert len(s.nodes) == len(skel_cli["nodes"]) and len(s.bones) == len(skel_cli["bones"])


def test_prepared_meshes_map_back_to_the_input_numbering(tmp_path):
    # Unreferenced vertices are dropped by preparation: NaN rows in both front ends.
    mesh = shared("meshes", "flawed", "bunny_stanford_orig.obj")
    V, F = adf.load(mesh)
    run_cli("field", str(mesh), "-t", "0.5", "--out", str(tmp_path / "f.npy"))
    ours = adf.adf(V, F, 0.5)
    theirs = np.load(tmp_path / "f.npy")
    assert ours.shape == (len(V),)
    np.testing.assert_array_equal(np.isnan(ours), np.isnan(theirs))
    assert np.isnan(ours).sum() == 1113
    np.testing.assert_allclose(ours[~np.isnan(ours)], theirs[~np.isnan(theirs)], rtol=1e-10)
    w, phi = adf.eigen(V, F, 8)
    assert np.isnan(phi).any(axis=1).sum() == 1113


def test_adf_on_the_sphere_follows_the_addition_theorem(sphere6):
    V, F = sphere6
    for t in (2.0, 0.5):
        values, details = adf.adf(V, F, t, return_details=True)
        ls = np.arange(1, 40)
        expected = np.sum(
            (2 * ls + 1)
            / (4 * np.pi)
            * np.exp(-t * ls * (ls + 1) / 2)
            * (np.exp(-t * ls * (ls + 1) / 2) >= 0.01)
        )
        assert np.max(np.abs(values / expected - 1)) < 2e-3, t
        assert details["fields"][0]["t"] == t
    both = adf.adf(V, F, [2.0, 0.5])
    assert both.shape == (len(V), 2)


def test_skeleton_object_and_evaluate(spot):
    V, F = spot
    s = adf.skeleton(V, F, t=1.0, levels=2)
    assert s.levels == [1.0, 0.5]
    assert s.face_labels.shape == (len(F),) and s.vertex_labels.shape == (len(V),)
    assert set(np.unique(s.face_labels)) == set(range(s.segments))
    assert s.count("tip") + s.count("joint") + s.count("improvement") == len(s.nodes)
    for b in s.bones:
        assert b.polyline.shape[1] == 3 and 0 <= b.start < len(s.nodes)
    assert s.details["loops"] == 0  # genus 0
    same = adf.evaluate(s.face_labels, s.face_labels)
    assert same["rand_index_error"] == 0 and same["gce"] == 0
    renamed = adf.evaluate(s.face_labels, (s.face_labels + 3) * 2)
    assert renamed["rand_index_error"] == 0
    one = adf.evaluate(s.face_labels, np.zeros(len(F), dtype=np.int64))
    assert 0 < one["rand_index_error"] < 1
    with pytest.raises(ValueError, match="label 5856 and 3 faces"):
        adf.evaluate(s.face_labels, np.zeros(3, dtype=np.int64))
    with pytest.raises(ValueError, match="-t must be positive"):
        adf.skeleton(V, F, t=-1)
    with pytest.raises(ValueError, match="--cuts must be concave, profile or paper"):
        adf.segment(V, F, cuts="necks")
    with pytest.raises(ValueError, match="--limb-ends must be tip or paper"):
        adf.skeleton(V, F, limb_ends="tips")
    # The paper's cuts keep a bone one segment; profile cuts only add cuts along bones;
    # the default ("concave") joins profile segments, and leaves a valley joint (two bones
    # rising from it: spot's neck) to that join instead of joining its bones first.
    paper = adf.segment(V, F, levels=2, cuts="paper")
    profile = adf.segment(V, F, levels=2, cuts="profile")
    concave = s.face_labels
    assert len(np.unique(paper)) <= len(np.unique(profile))
    assert len(np.unique(concave)) <= len(np.unique(profile))
    # A profile segment lies in one default segment, or is split at its valley joint (the
    # joint area and the two bones at most).
    split = [len(np.unique(concave[profile == label])) for label in np.unique(profile)]
    assert max(split) <= 3 and sum(n > 1 for n in split) <= 1, split


def test_skeleton_needs_a_closed_surface():
    V, F = adf.load(shared("meshes", "flawed", "alligator.obj"))
    with pytest.raises(ValueError, match="closed"):
        adf.skeleton(V, F)


def test_render_needs_no_gpu_and_matches_the_cli(tmp_path, spot):
    V, F = spot
    # The CPU rasteriser always draws; "auto" never fails for want of a driver.
    img = adf.render(V, F, t=0.5, size=(160, 120), renderer="cpu", path=tmp_path / "a.png")
    assert img.shape == (120, 160, 4) and img.dtype == np.uint8
    assert (tmp_path / "a.png").stat().st_size > 0
    assert (img[..., :3] < 250).any(), "something drawn"
    auto = adf.render(V, F, t=0.5, size=(160, 120))
    assert auto.shape == img.shape
    # The same picture as `adf render` (same engine, same defaults).
    cli_png = tmp_path / "cli.png"
    subprocess.run(
        [str(cli()), "render", str(ROOT / "assets" / "spot.obj"), "-t", "1/2"]
        + ["--size", "160x120", "--renderer", "cpu", "--out", str(cli_png), "--quiet"],
        check=True,
    )
    with open(tmp_path / "a.png", "rb") as a, open(cli_png, "rb") as b:
        assert a.read() == b.read()
    # Several t: side by side, each panel as wide as one picture.
    sheet = adf.render(V, F, t=[2, 0.5, 1 / 32], size=(160, 120), renderer="cpu")
    assert sheet.shape == (120, 480, 4)
    assert not np.array_equal(sheet[:, :160], sheet[:, 160:320])
    seg = adf.render(V, F, segments=adf.segment(V, F), size=(80, 60), renderer="cpu")
    assert seg.shape == (60, 80, 4)
    with pytest.raises(ValueError, match="values has 3 entries"):
        adf.render(V, F, np.zeros(3), size=(80, 60))
    with pytest.raises(ValueError, match="--renderer must be auto, gpu or cpu"):
        adf.render(V, F, size=(80, 60), renderer="opengl")


def test_render_on_a_named_adapter_that_is_missing_raises_gpu_error(spot):
    V, F = spot
    with pytest.raises(adf.GpuError, match="no-such-adapter"):
        adf.render(V, F, size=(80, 60), renderer="gpu", adapter="no-such-adapter")
