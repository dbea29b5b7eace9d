"""Type stubs of the native module (the public API, documented, is in ``adf``)."""

from typing import Any

import numpy as np
import numpy.typing as npt

__version__: str

class GpuError(RuntimeError):
    """The GPU (or its driver) is missing, too small, or failed mid-run."""

def load(path: str) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]]: ...
def laplacian(
    vertices: npt.NDArray[Any], faces: npt.NDArray[Any], mass: str
) -> tuple[
    tuple[npt.NDArray[np.int64], npt.NDArray[np.int32], npt.NDArray[np.float64]],
    Any,
    str,
]: ...
def eigen(
    vertices: npt.NDArray[Any], faces: npt.NDArray[Any], k: int, options: dict[str, Any]
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], str]: ...
def eigsh(
    n: int,
    l_indptr: npt.NDArray[np.int64],
    l_indices: npt.NDArray[np.int64],
    l_data: npt.NDArray[np.float64],
    m_indptr: npt.NDArray[np.int64],
    m_indices: npt.NDArray[np.int64],
    m_data: npt.NDArray[np.float64],
    k: int,
    options: dict[str, Any],
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], str]: ...
def adf_fields(
    vertices: npt.NDArray[Any],
    faces: npt.NDArray[Any],
    ts: list[float],
    delta: float,
    options: dict[str, Any],
) -> tuple[npt.NDArray[np.float64], str]: ...
def skeleton(
    vertices: npt.NDArray[Any],
    faces: npt.NDArray[Any],
    t: float,
    kappa: float,
    levels: int | None,
    t_min: float | None,
    geometry: str,
    limb_ends: str,
    cuts: str,
    options: dict[str, Any],
) -> tuple[str, npt.NDArray[np.int64], npt.NDArray[np.int64], str]: ...
def evaluate(labels_ours: npt.NDArray[np.int64], labels_truth: npt.NDArray[np.int64]) -> str: ...
def set_memory_limit(limit: float | str | None = None) -> int | None: ...
def render_image(
    vertices: npt.NDArray[Any],
    faces: npt.NDArray[Any],
    kind: str,
    values: npt.NDArray[np.float64] | None,
    segment_labels: npt.NDArray[np.int64] | None,
    ts: list[float],
    label: str | None,
    skeleton_json: str | None,
    width: int,
    height: int,
    view: str,
    isolines: int,
    grid: bool,
    renderer: str,
    path: str | None,
    options: dict[str, Any],
) -> npt.NDArray[np.uint8]: ...
def geodesic(
    vertices: npt.NDArray[Any],
    faces: npt.NDArray[Any],
    sources: list[int],
    each: bool,
    options: dict[str, Any],
) -> npt.NDArray[np.float64]: ...
def match_meshes(
    source_vertices: npt.NDArray[Any],
    source_faces: npt.NDArray[Any],
    target_vertices: npt.NDArray[Any],
    target_faces: npt.NDArray[Any],
    k_fit: int,
    k_max: int,
    options: dict[str, Any],
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64], npt.NDArray[np.float64], str]: ...
def descriptors(
    vertices: npt.NDArray[Any],
    faces: npt.NDArray[Any],
    kind: str,
    count: int,
    k: int,
    options: dict[str, Any],
) -> npt.NDArray[np.float64]: ...
