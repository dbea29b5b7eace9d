"""examples/dask_precompute.py on a LocalCluster of two worker processes."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

import adf
from conftest import ROOT, icosphere

pytest.importorskip("dask.distributed")


def write_obj(path, V, F):
    with open(path, "w") as fh:
        fh.writelines(f"v {float(x)!r} {float(y)!r} {float(z)!r}\n" for x, y, z in V)
        fh.writelines(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in F)


def test_dask_precompute_writes_every_mesh_reports_the_broken_one_and_resumes(tmp_path):
    meshes = tmp_path / "meshes"
    meshes.mkdir()
    for level in (1, 2, 3):
        for scale in (1.0, 2.0):
            V, F = icosphere(level)
            write_obj(meshes / f"sphere{level}_x{scale:g}.obj", V * scale, F)
    (meshes / "spot.obj").write_bytes((ROOT / "assets" / "spot.obj").read_bytes())
    V, F = icosphere(2)
    write_obj(meshes / "bumpy.obj", V * (1 + 0.1 * np.sin(5 * V[:, :1])), F)
    (meshes / "broken.obj").write_text("v 0 0 0\nv 1 0 0\nf 1 2 7\n")
    out = tmp_path / "out"
    cmd = [sys.executable, str(ROOT / "examples" / "dask_precompute.py"), str(meshes),
           "--out", str(out), "-k", "12", "--workers", "2"]  # fmt: skip
    first = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert first.returncode == 1, first.stderr
    written = sorted(p.stem for p in out.glob("*.npz"))
    assert len(written) == 8 and "broken" not in written
    errors = json.loads((out / "errors.json").read_text())
    assert [pathlib_name(e["mesh"]) for e in errors] == ["broken.obj"]
    assert errors[0]["error"].startswith("ValueError") and "broken.obj" in errors[0]["error"]
    assert "7 written" not in first.stderr and "8 written, 0 skipped, 1 failed" in first.stderr
    for name in written:
        z = np.load(out / f"{name}.npz")
        V, F = adf.load(meshes / f"{name}.obj")
        assert z["evals"].shape == (12,) and z["evecs"].shape == (len(V), 12)
        assert json.loads(str(z["details"]))["max_relative_residual"] <= 1e-8
    z = np.load(out / "spot.npz")
    np.testing.assert_allclose(
        z["evals"], adf.eigen(*adf.load(meshes / "spot.obj"), 12)[0], rtol=1e-12
    )
    assert not list(out.glob("*.partial*"))
    # A rerun skips what exists and tries the broken mesh again.
    before = {p.name: p.stat().st_mtime_ns for p in out.glob("*.npz")}
    second = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert second.returncode == 1
    assert "0 written, 8 skipped, 1 failed" in second.stderr, second.stderr
    assert before == {p.name: p.stat().st_mtime_ns for p in out.glob("*.npz")}


def pathlib_name(path: str) -> str:
    import pathlib

    return pathlib.Path(path).name
