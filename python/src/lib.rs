//! `adf._adf`: the native half of the `adf` Python package.
//!
//! Every function converts its arguments, runs one [`adf::pipeline`] call on a worker
//! thread with the GIL released, and converts the result; the Python half (`adf/__init__.py`)
//! only coerces array types, builds scipy matrices and documents. Errors become the
//! exception types of [`to_py_err`], carrying the CLI's messages; Ctrl-C sets the engine's
//! cancellation flag and raises `KeyboardInterrupt` once the engine has stopped (within a
//! block step of its iteration).

use adf::error::Error;
use adf::mesh::TriMesh;
use adf::operator::{CsrMatrix, LaplaceBeltrami, Mass};
use adf::pipeline::{self, Settings};
use adf::progress::Progress;
use adf::render;
use numpy::ndarray::{Array2, ArrayView2};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::exceptions::{
    PyFileNotFoundError, PyKeyboardInterrupt, PyMemoryError, PyOSError, PyRuntimeError,
    PyTypeError, PyValueError,
};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// The extension's freed solver memory goes back to the system, not into the Python
/// process's heap; numpy's and the user's allocations keep the system allocator's policy.
#[global_allocator]
static HEAP: adf::heap::SolverHeap = adf::heap::SolverHeap;

pyo3::create_exception!(
    _adf,
    GpuError,
    PyRuntimeError,
    "The GPU (or its driver) is missing, too small, or failed mid-run; backend='cpu' is the way out."
);

/// The engine's error as the Python exception a user expects, with the same message as
/// the CLI's.
fn to_py_err(e: Error) -> PyErr {
    let message = e.to_string();
    match e {
        Error::Io { source, .. } if source.kind() == std::io::ErrorKind::NotFound => {
            PyFileNotFoundError::new_err(message)
        }
        Error::Io { .. } | Error::Write { .. } => PyOSError::new_err(message),
        Error::Parse { .. }
        | Error::InvalidMesh { .. }
        | Error::InvalidRequest(_)
        | Error::TooSmall(_) => PyValueError::new_err(message),
        Error::OutOfMemory(_) => PyMemoryError::new_err(message),
        Error::Device(_) => GpuError::new_err(message),
        Error::Interrupted => PyKeyboardInterrupt::new_err(message),
        Error::Numerical(_) => PyRuntimeError::new_err(message),
    }
}

/// Runs `work` on a worker thread with the GIL released. Every 50 ms the calling thread
/// takes the GIL back to let Python handle signals; a pending `KeyboardInterrupt` (or any
/// exception a signal handler raised) sets the engine's cancellation flag, waits for the
/// engine to stop and is raised.
fn run_released<T: Send>(
    py: Python<'_>,
    work: impl FnOnce(&Progress) -> adf::Result<T> + Send,
) -> PyResult<T> {
    let flag = Arc::new(AtomicBool::new(false));
    let progress = Progress::hidden().with_cancel(flag.clone());
    std::thread::scope(|scope| {
        let (tx, rx) = std::sync::mpsc::channel();
        // Receiver is Send but not Sync; the detached closures borrow it.
        let rx = std::sync::Mutex::new(rx);
        let worker = scope.spawn(move || {
            let _ = tx.send(work(&progress));
        });
        let outcome = loop {
            match py.detach(|| rx.lock().unwrap().recv_timeout(Duration::from_millis(50))) {
                Ok(result) => break Ok(result),
                Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
                    break Err(PyRuntimeError::new_err(
                        "adf: internal error: the engine stopped without a result (a panic); \
                         please report it",
                    ));
                }
                Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {
                    if let Err(signal) = py.check_signals() {
                        flag.store(true, Ordering::Relaxed);
                        // The engine checks the flag at every block step.
                        py.detach(|| {
                            let _ = rx.lock().unwrap().recv();
                        });
                        break Err(signal);
                    }
                }
            }
        };
        let _ = py.detach(|| worker.join());
        outcome?.map_err(to_py_err)
    })
}

fn get<'py, T: FromPyObjectOwned<'py>>(
    d: &Bound<'py, PyDict>,
    key: &str,
    default: T,
) -> PyResult<T> {
    match d.get_item(key)? {
        Some(v) if !v.is_none() => v.extract::<T>().map_err(|e| {
            let e: PyErr = e.into();
            PyTypeError::new_err(format!("{key}: {}", e.value(d.py())))
        }),
        _ => Ok(default),
    }
}

/// [`Settings`] from the keyword arguments the Python functions share.
fn settings(d: &Bound<'_, PyDict>) -> PyResult<Settings> {
    let defaults = adf::eigen::EigenOptions::default();
    let backend: String = get(d, "backend", "cpu".to_string())?;
    let mass: String = get(d, "mass", "lumped".to_string())?;
    let components: String = get(d, "components", "largest".to_string())?;
    let threads: i64 = get(d, "threads", 0)?;
    if threads < 0 {
        return Err(PyValueError::new_err(format!(
            "threads must be ≥ 0 (0 = all cores), got {threads}"
        )));
    }
    let block_size: i64 = get(d, "block_size", defaults.block_size as i64)?;
    if block_size < 1 {
        return Err(PyValueError::new_err(format!(
            "block_size must be ≥ 1, got {block_size}"
        )));
    }
    Ok(Settings {
        backend: pipeline::parse_backend(&backend).map_err(to_py_err)?,
        mass: pipeline::parse_mass(&mass).map_err(to_py_err)?,
        eigen: adf::eigen::EigenOptions {
            tolerance: get(d, "tolerance", defaults.tolerance)?,
            block_size: block_size as usize,
            seed: get(d, "seed", defaults.seed)?,
            threads: threads as usize,
            adapter: get(d, "adapter", None::<String>)?,
            ..defaults
        },
        components: pipeline::parse_components(&components).map_err(to_py_err)?,
        repair: get(d, "repair", false)?,
    })
}

/// Vertex positions from an (N, 3) float64 or float32 array of any layout.
fn positions(v: &Bound<'_, PyAny>) -> PyResult<Vec<[f64; 3]>> {
    fn rows<T: Copy + Into<f64>>(a: ArrayView2<'_, T>) -> PyResult<Vec<[f64; 3]>> {
        if a.ncols() != 3 {
            return Err(PyValueError::new_err(format!(
                "vertices must have shape (N, 3), got ({}, {})",
                a.nrows(),
                a.ncols()
            )));
        }
        Ok(a.rows()
            .into_iter()
            .map(|r| [r[0].into(), r[1].into(), r[2].into()])
            .collect())
    }
    if let Ok(a) = v.extract::<PyReadonlyArray2<'_, f64>>() {
        return rows(a.as_array());
    }
    if let Ok(a) = v.extract::<PyReadonlyArray2<'_, f32>>() {
        return rows(a.as_array());
    }
    Err(PyTypeError::new_err(
        "vertices must be a float64 or float32 array of shape (N, 3)",
    ))
}

/// Faces from an (F, 3) int32 or int64 array of any layout, 0-based.
fn faces(f: &Bound<'_, PyAny>) -> PyResult<Vec<[u32; 3]>> {
    fn rows<T: Copy + Into<i64>>(a: ArrayView2<'_, T>) -> PyResult<Vec<[u32; 3]>> {
        if a.ncols() != 3 {
            return Err(PyValueError::new_err(format!(
                "faces must have shape (F, 3) (triangles), got ({}, {})",
                a.nrows(),
                a.ncols()
            )));
        }
        let mut out = Vec::with_capacity(a.nrows());
        for (i, r) in a.rows().into_iter().enumerate() {
            let mut t = [0u32; 3];
            for c in 0..3 {
                let x: i64 = r[c].into();
                if x < 0 {
                    return Err(PyValueError::new_err(format!(
                        "faces[{i}, {c}] = {x} is negative (indices are 0-based vertex rows)"
                    )));
                }
                t[c] = u32::try_from(x).map_err(|_| {
                    PyValueError::new_err(format!("faces[{i}, {c}] = {x} is beyond 32-bit indices"))
                })?;
            }
            out.push(t);
        }
        Ok(out)
    }
    if let Ok(a) = f.extract::<PyReadonlyArray2<'_, i64>>() {
        return rows(a.as_array());
    }
    if let Ok(a) = f.extract::<PyReadonlyArray2<'_, i32>>() {
        return rows(a.as_array());
    }
    Err(PyTypeError::new_err(
        "faces must be an int32 or int64 array of shape (F, 3)",
    ))
}

fn mesh(v: &Bound<'_, PyAny>, f: &Bound<'_, PyAny>) -> PyResult<TriMesh> {
    let (p, t) = (positions(v)?, faces(f)?);
    let name = format!("mesh ({} vertices, {} faces)", p.len(), t.len());
    TriMesh::new(p, t, name).map_err(to_py_err)
}

/// (k, N) row-major from per-pair columns: its transpose is the (N, k) result, no copy.
fn columns_array(
    py: Python<'_>,
    cols: Vec<Vec<f64>>,
    n: usize,
) -> PyResult<Bound<'_, PyArray2<f64>>> {
    let k = cols.len();
    flat_array(py, cols.into_iter().flatten().collect(), k, n)
}

/// (k, N) row-major over a buffer that is moved, not copied, into numpy.
fn flat_array(
    py: Python<'_>,
    flat: Vec<f64>,
    k: usize,
    n: usize,
) -> PyResult<Bound<'_, PyArray2<f64>>> {
    let a =
        Array2::from_shape_vec((k, n), flat).map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
    Ok(a.into_pyarray(py))
}

/// The eigenvectors pair after pair in one buffer.
fn pairs_flat(pairs: &adf::eigen::Eigenpairs) -> Vec<f64> {
    let mut out = Vec::with_capacity(pairs.vectors.nrows() * pairs.len());
    for j in 0..pairs.len() {
        out.extend(pairs.vectors.col(j).iter().copied());
    }
    out
}

#[pyfunction]
#[allow(clippy::type_complexity)]
fn load(
    py: Python<'_>,
    path: PathBuf,
) -> PyResult<(Bound<'_, PyArray2<f64>>, Bound<'_, PyArray2<i64>>)> {
    let m = py.detach(|| adf::mesh::load(&path)).map_err(to_py_err)?;
    let n = m.num_vertices();
    let v = Array2::from_shape_vec((n, 3), m.positions.iter().flatten().copied().collect())
        .expect("n × 3");
    let f = Array2::from_shape_vec(
        (m.num_faces(), 3),
        m.faces.iter().flatten().map(|&x| x as i64).collect(),
    )
    .expect("f × 3");
    Ok((v.into_pyarray(py), f.into_pyarray(py)))
}

type Csr<'py> = (
    Bound<'py, PyArray1<i64>>,
    Bound<'py, PyArray1<i32>>,
    Bound<'py, PyArray1<f64>>,
);

fn csr_arrays<'py>(py: Python<'py>, m: &CsrMatrix) -> Csr<'py> {
    (
        m.row_ptr
            .iter()
            .map(|&x| x as i64)
            .collect::<Vec<_>>()
            .into_pyarray(py),
        m.cols
            .iter()
            .map(|&x| x as i32)
            .collect::<Vec<_>>()
            .into_pyarray(py),
        m.vals.clone().into_pyarray(py),
    )
}

/// (L as CSR arrays, M as a diagonal or CSR arrays, details JSON).
#[pyfunction]
#[allow(clippy::type_complexity)]
fn laplacian<'py>(
    py: Python<'py>,
    vertices: &Bound<'py, PyAny>,
    faces: &Bound<'py, PyAny>,
    mass: &str,
) -> PyResult<(Csr<'py>, Bound<'py, PyAny>, String)> {
    let m = mesh(vertices, faces)?;
    let kind = pipeline::parse_mass(mass).map_err(to_py_err)?;
    let op = run_released(py, |_| LaplaceBeltrami::new(&m, kind))?;
    let l = csr_arrays(py, &op.stiffness);
    let mass_out = match &op.mass {
        Mass::Lumped(d) => d.clone().into_pyarray(py).into_any(),
        Mass::Fem(c) => csr_arrays(py, c).into_pyobject(py)?.into_any(),
    };
    let details = serde_json::json!({
        "area": op.area,
        "mollified_faces": op.mollified_faces,
        "mollification": op.mollification,
    });
    Ok((l, mass_out, details.to_string()))
}

#[pyfunction]
#[allow(clippy::type_complexity)]
fn eigen<'py>(
    py: Python<'py>,
    vertices: &Bound<'py, PyAny>,
    faces: &Bound<'py, PyAny>,
    k: usize,
    options: &Bound<'py, PyDict>,
) -> PyResult<(Bound<'py, PyArray1<f64>>, Bound<'py, PyArray2<f64>>, String)> {
    let m = mesh(vertices, faces)?;
    let s = settings(options)?;
    let (values, flat, n, summary) = run_released(py, |progress| {
        let start = std::time::Instant::now();
        let p = pipeline::prepare(&m, &s)?;
        let r = pipeline::eigen(&p, k, &s, progress)?;
        let summary = r.summary(start.elapsed().as_secs_f64());
        let flat = r.vectors_flat_in_input_numbering();
        Ok((r.pairs.values.clone(), flat, p.input_vertices, summary))
    })?;
    let k = values.len();
    Ok((
        values.into_pyarray(py),
        flat_array(py, flat, k, n)?,
        summary.to_string(),
    ))
}

fn csr_from(
    n: usize,
    indptr: PyReadonlyArray1<'_, i64>,
    indices: PyReadonlyArray1<'_, i64>,
    data: PyReadonlyArray1<'_, f64>,
    name: &str,
) -> PyResult<CsrMatrix> {
    let (p, i, x) = (indptr.as_array(), indices.as_array(), data.as_array());
    if p.len() != n + 1 || i.len() != x.len() || p[n] as usize != x.len() {
        return Err(PyValueError::new_err(format!(
            "{name} is not a valid {n}×{n} CSR matrix"
        )));
    }
    let mut triplets = Vec::with_capacity(x.len());
    for r in 0..n {
        let (a, b) = (p[r], p[r + 1]);
        if a < 0 || b < a || b as usize > x.len() {
            return Err(PyValueError::new_err(format!(
                "{name}: bad row pointer at row {r}"
            )));
        }
        for q in a as usize..b as usize {
            let c = i[q];
            if c < 0 || c as usize >= n {
                return Err(PyValueError::new_err(format!(
                    "{name}: column index {c} out of range in row {r}"
                )));
            }
            if x[q] != 0.0 {
                triplets.push((r as u32, c as u32, x[q]));
            }
        }
    }
    Ok(CsrMatrix::from_triplets(n, triplets))
}

#[pyfunction]
#[allow(clippy::too_many_arguments, clippy::type_complexity)]
fn eigsh<'py>(
    py: Python<'py>,
    n: usize,
    l_indptr: PyReadonlyArray1<'py, i64>,
    l_indices: PyReadonlyArray1<'py, i64>,
    l_data: PyReadonlyArray1<'py, f64>,
    m_indptr: PyReadonlyArray1<'py, i64>,
    m_indices: PyReadonlyArray1<'py, i64>,
    m_data: PyReadonlyArray1<'py, f64>,
    k: usize,
    options: &Bound<'py, PyDict>,
) -> PyResult<(Bound<'py, PyArray1<f64>>, Bound<'py, PyArray2<f64>>, String)> {
    let l = csr_from(n, l_indptr, l_indices, l_data, "L")?;
    let m = csr_from(n, m_indptr, m_indices, m_data, "M")?;
    let s = settings(options)?;
    let (values, flat, summary) = run_released(py, |progress| {
        let start = std::time::Instant::now();
        let (op, pairs) = pipeline::eigsh(l, m, k, &s, progress)?;
        let summary = serde_json::json!({
            "n": op.n(),
            "k": pairs.len(),
            "backend": pairs.stats.backend,
            "mass": if matches!(op.mass, Mass::Lumped(_)) { "diagonal" } else { "general" },
            "eigenvalues": pairs.values,
            "residuals": pairs.residuals,
            "max_relative_residual": pairs.max_residual(),
            "seconds": { "total": start.elapsed().as_secs_f64() },
            "solver": pairs.stats,
        });
        Ok((pairs.values.clone(), pairs_flat(&pairs), summary))
    })?;
    let k = values.len();
    Ok((
        values.into_pyarray(py),
        flat_array(py, flat, k, n)?,
        summary.to_string(),
    ))
}

/// ADF values as (T, N) in the input's numbering, and the details JSON.
#[pyfunction]
fn adf_fields<'py>(
    py: Python<'py>,
    vertices: &Bound<'py, PyAny>,
    faces: &Bound<'py, PyAny>,
    ts: Vec<f64>,
    delta: f64,
    options: &Bound<'py, PyDict>,
) -> PyResult<(Bound<'py, PyArray2<f64>>, String)> {
    let m = mesh(vertices, faces)?;
    let s = settings(options)?;
    let (cols, n, summary) = run_released(py, |progress| {
        let p = pipeline::prepare(&m, &s)?;
        let r = pipeline::fields(&p, &ts, delta, &s, progress)?;
        let cols = r
            .fields
            .iter()
            .map(|f| p.vertex_values_to_input(&f.values, f64::NAN))
            .collect();
        Ok((cols, p.input_vertices, r.summary))
    })?;
    Ok((columns_array(py, cols, n)?, summary.to_string()))
}

/// (skeleton JSON in the input's numbering, vertex labels, face labels, details JSON).
#[pyfunction]
#[allow(clippy::too_many_arguments, clippy::type_complexity)]
fn skeleton<'py>(
    py: Python<'py>,
    vertices: &Bound<'py, PyAny>,
    faces: &Bound<'py, PyAny>,
    t: f64,
    kappa: f64,
    levels: Option<usize>,
    t_min: Option<f64>,
    geometry: &str,
    limb_ends: &str,
    cuts: &str,
    options: &Bound<'py, PyDict>,
) -> PyResult<(
    String,
    Bound<'py, PyArray1<i64>>,
    Bound<'py, PyArray1<i64>>,
    String,
)> {
    let m = mesh(vertices, faces)?;
    let s = settings(options)?;
    let skeleton_options =
        pipeline::skeleton_options(t, kappa, levels, t_min, geometry, limb_ends, cuts)
            .map_err(to_py_err)?;
    let (skel, vertex_labels, face_labels, summary) = run_released(py, |progress| {
        let p = pipeline::prepare(&m, &s)?;
        let r = pipeline::skeleton(&p, &skeleton_options, &s, progress)?;
        let skel = serde_json::to_string(&r.skeleton_in_input_numbering())
            .map_err(|e| Error::Numerical(e.to_string()))?;
        let vertex_labels: Vec<i64> = r
            .vertex_labels_in_input_numbering()
            .into_iter()
            .map(|l| if l == u32::MAX { -1 } else { l as i64 })
            .collect();
        let face_labels: Vec<i64> = r
            .face_labels_in_input_numbering()
            .into_iter()
            .map(i64::from)
            .collect();
        Ok((skel, vertex_labels, face_labels, r.summary))
    })?;
    Ok((
        skel,
        vertex_labels.into_pyarray(py),
        face_labels.into_pyarray(py),
        summary.to_string(),
    ))
}

fn labels(a: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<u32>> {
    let bad = |what: String| PyValueError::new_err(format!("{name}: {what}"));
    let v: Vec<i64> = if let Ok(x) = a.extract::<PyReadonlyArray1<'_, i64>>() {
        x.as_array().to_vec()
    } else if let Ok(x) = a.extract::<PyReadonlyArray1<'_, i32>>() {
        x.as_array().iter().map(|&l| l as i64).collect()
    } else {
        return Err(PyTypeError::new_err(format!(
            "{name} must be a 1-D integer array (one label per face)"
        )));
    };
    v.into_iter()
        .enumerate()
        .map(|(i, l)| {
            u32::try_from(l).map_err(|_| bad(format!("label {l} at {i} is not in 0..2³²")))
        })
        .collect()
}

/// Caps the memory the process's solves plan for (bytes, or a size such as "20G"; None
/// lifts the cap); returns the cap now in force.
#[pyfunction]
#[pyo3(signature = (limit=None))]
fn set_memory_limit(limit: Option<&Bound<'_, PyAny>>) -> PyResult<Option<u64>> {
    // Python's None arrives as None.
    let bytes = match limit {
        None => None,
        Some(v) => Some(match v.extract::<String>() {
            Ok(text) => adf::eigen::parse_bytes(&text).map_err(PyValueError::new_err)?,
            Err(_) => {
                let x: f64 = v.extract().map_err(|_| {
                    PyTypeError::new_err(
                        "memory limit: expected bytes (a number), a size such as \"20G\", or None",
                    )
                })?;
                adf::eigen::parse_bytes(&format!("{x}")).map_err(PyValueError::new_err)?
            }
        }),
    };
    adf::eigen::set_memory_limit(bytes);
    Ok(adf::eigen::memory_limit())
}

/// Scores JSON.
#[pyfunction]
fn evaluate(labels_ours: &Bound<'_, PyAny>, labels_truth: &Bound<'_, PyAny>) -> PyResult<String> {
    let (a, b) = (
        labels(labels_ours, "labels")?,
        labels(labels_truth, "truth")?,
    );
    let s = adf::evaluate::compare(&a, &b).map_err(to_py_err)?;
    serde_json::to_string(&s).map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

/// An (H, W, 4) uint8 picture; `kind` is "field", "signed", "segments", "plain" or "adf"
/// (the ADF at each of `ts`, computed here; several side by side).
#[pyfunction]
#[allow(clippy::too_many_arguments)]
fn render_image<'py>(
    py: Python<'py>,
    vertices: &Bound<'py, PyAny>,
    faces: &Bound<'py, PyAny>,
    kind: &str,
    values: Option<PyReadonlyArray1<'py, f64>>,
    segment_labels: Option<&Bound<'py, PyAny>>,
    ts: Vec<f64>,
    label: Option<String>,
    skeleton_json: Option<String>,
    width: u32,
    height: u32,
    view: &str,
    isolines: u32,
    grid: bool,
    renderer: &str,
    path: Option<PathBuf>,
    options: &Bound<'py, PyDict>,
) -> PyResult<Bound<'py, PyArray3<u8>>> {
    let m = mesh(vertices, faces)?;
    let s = settings(options)?;
    let n = m.num_vertices();
    let per_vertex = |v: Option<PyReadonlyArray1<'py, f64>>| -> PyResult<Vec<f64>> {
        let v = v.ok_or_else(|| PyValueError::new_err("values are required for this picture"))?;
        let v = v.as_array().to_vec();
        if v.len() != n {
            return Err(PyValueError::new_err(format!(
                "values has {} entries for {n} vertices",
                v.len()
            )));
        }
        Ok(v)
    };
    let colouring = match kind {
        "field" => Some(render::Colouring::Field(per_vertex(values)?)),
        "signed" => Some(render::Colouring::Signed(per_vertex(values)?)),
        "segments" => {
            let l = labels(
                segment_labels.ok_or_else(|| PyValueError::new_err("segments are required"))?,
                "segments",
            )?;
            if l.len() != m.num_faces() {
                return Err(PyValueError::new_err(format!(
                    "segments has {} labels for {} faces",
                    l.len(),
                    m.num_faces()
                )));
            }
            Some(render::Colouring::Segments(l))
        }
        "plain" => Some(render::Colouring::Plain),
        "adf" => None,
        other => {
            return Err(PyValueError::new_err(format!(
                "unknown picture kind {other:?}"
            )));
        }
    };
    let skel = skeleton_json
        .map(|j| adf::output::parse_skeleton_json(j.as_bytes(), std::path::Path::new("skeleton")))
        .transpose()
        .map_err(to_py_err)?;
    let mut o = render::RenderOptions {
        width,
        height,
        isolines,
        label,
        renderer: render::RendererKind::parse(renderer).map_err(to_py_err)?,
        adapter: s.eigen.adapter.clone(),
        ..Default::default()
    };
    o.set_view(view).map_err(to_py_err)?;
    if ts.len() > 1 && grid {
        return Err(PyValueError::new_err(
            "grid (four views) and several t (side by side) do not combine",
        ));
    }
    let image = run_released(py, |progress| {
        let renderer = render::Renderer::new(o.renderer, o.adapter.clone())?;
        let colouring = match colouring {
            Some(c) => c,
            None => {
                // The ADF at each t on the mesh as given (its own numbering), one solve.
                let p = pipeline::prepare(&m, &s)?;
                let delta = adf::field::AdfOptions::default().delta;
                let r = pipeline::fields(&p, &ts, delta, &s, progress)?;
                let mut panels = pipeline::adf_panels(&r.fields);
                for panel in &mut panels {
                    if let render::Colouring::Field(v) = &mut panel.colouring {
                        *v = p.vertex_values_to_input(v, f64::NAN);
                    }
                }
                if panels.len() > 1 {
                    let columns = pipeline::sheet_columns(panels.len());
                    let image = renderer.sheet(&m, &panels, skel.as_ref(), &o, columns)?;
                    if let Some(path) = &path {
                        render::write_png(path, &image)?;
                    }
                    return Ok(image);
                }
                let panel = panels.swap_remove(0);
                o.label = o.label.clone().or(panel.label);
                panel.colouring
            }
        };
        let image = pipeline::picture(&renderer, &m, &colouring, skel.as_ref(), &o, grid)?;
        if let Some(path) = &path {
            render::write_png(path, &image)?;
        }
        Ok(image)
    })?;
    let a = numpy::ndarray::Array3::from_shape_vec(
        (image.height as usize, image.width as usize, 4),
        image.rgba,
    )
    .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
    Ok(a.into_pyarray(py))
}

#[pyfunction]
fn geodesic<'py>(
    py: Python<'py>,
    vertices: &Bound<'py, PyAny>,
    faces: &Bound<'py, PyAny>,
    sources: Vec<i64>,
    each: bool,
    options: &Bound<'py, PyDict>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let m = mesh(vertices, faces)?;
    let s = settings(options)?;
    if let Some(bad) = sources.iter().find(|&&x| x < 0) {
        return Err(PyValueError::new_err(format!(
            "source vertex {bad} does not exist: vertex indices are ≥ 0"
        )));
    }
    let from: Vec<usize> = sources.iter().map(|&x| x as usize).collect();
    let (cols, n) = run_released(py, |_| {
        let p = pipeline::prepare(&m, &s)?;
        Ok((pipeline::geodesic(&p, &from, each)?, p.input_vertices))
    })?;
    columns_array(py, cols, n)
}

#[pyfunction]
#[allow(clippy::type_complexity, clippy::too_many_arguments)]
fn match_meshes<'py>(
    py: Python<'py>,
    source_vertices: &Bound<'py, PyAny>,
    source_faces: &Bound<'py, PyAny>,
    target_vertices: &Bound<'py, PyAny>,
    target_faces: &Bound<'py, PyAny>,
    k_fit: usize,
    k_max: usize,
    options: &Bound<'py, PyDict>,
) -> PyResult<(
    Bound<'py, PyArray1<i64>>,
    Bound<'py, PyArray1<i64>>,
    Bound<'py, PyArray2<f64>>,
    String,
)> {
    let (a, b) = (
        mesh(source_vertices, source_faces)?,
        mesh(target_vertices, target_faces)?,
    );
    let s = settings(options)?;
    let r = run_released(py, |progress| {
        let options = adf::correspondence::MatchOptions {
            k_fit,
            k_max,
            ..pipeline::match_options(&s)?
        };
        let pa = pipeline::prepare(&a, &s)?;
        let pb = pipeline::prepare(&b, &s)?;
        pipeline::match_pair(&pa, &pb, &options, progress)
    })?;
    let (rows, cols) = (r.fmap.nrows(), r.fmap.ncols());
    let fmap = Array2::from_shape_fn((rows, cols), |(i, j)| r.fmap[(i, j)]);
    let details =
        serde_json::to_string(&r.details).map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
    Ok((
        r.p2p.into_pyarray(py),
        r.p2p_reverse.into_pyarray(py),
        fmap.into_pyarray(py),
        details,
    ))
}

#[pyfunction]
fn descriptors<'py>(
    py: Python<'py>,
    vertices: &Bound<'py, PyAny>,
    faces: &Bound<'py, PyAny>,
    kind: &str,
    count: usize,
    k: usize,
    options: &Bound<'py, PyDict>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let m = mesh(vertices, faces)?;
    let s = settings(options)?;
    let kind = adf::correspondence::descriptors::DescriptorKind::parse(kind).map_err(to_py_err)?;
    let (cols, n) = run_released(py, |progress| {
        let p = pipeline::prepare(&m, &s)?;
        Ok((
            pipeline::descriptors(&p, kind, count, k, &s, progress)?,
            p.input_vertices,
        ))
    })?;
    columns_array(py, cols, n)
}

#[pymodule]
fn _adf(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("GpuError", m.py().get_type::<GpuError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_function(wrap_pyfunction!(load, m)?)?;
    m.add_function(wrap_pyfunction!(laplacian, m)?)?;
    m.add_function(wrap_pyfunction!(eigen, m)?)?;
    m.add_function(wrap_pyfunction!(eigsh, m)?)?;
    m.add_function(wrap_pyfunction!(adf_fields, m)?)?;
    m.add_function(wrap_pyfunction!(skeleton, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate, m)?)?;
    m.add_function(wrap_pyfunction!(set_memory_limit, m)?)?;
    m.add_function(wrap_pyfunction!(geodesic, m)?)?;
    m.add_function(wrap_pyfunction!(match_meshes, m)?)?;
    m.add_function(wrap_pyfunction!(descriptors, m)?)?;
    m.add_function(wrap_pyfunction!(render_image, m)?)?;
    Ok(())
}
