//! Functional maps: the k×k matrix C taking a function's coefficients in the source's
//! eigenbasis to the target's. Fitted in closed form from descriptor preservation and
//! commutativity with the Laplacians, turned into a point-to-point map by nearest neighbours
//! in the spectral embedding, and refined by ZoomOut (Melzi et al. 2019): alternate between
//! the map and C while the basis grows.
//!
//! Both shapes' bases are area-normalised (`φ√A`, `λA`, mass `M/A`), so the maps do not
//! depend on the shapes' scales.

use faer::linalg::matmul::matmul;
use faer::prelude::*;
use faer::{Accum, Mat, MatRef, Par};

/// One shape's spectral data as the maps use it: area-normalised eigenvalues, eigenvectors
/// (N × k, M̂-orthonormal with `M̂ = M/A`) and the lumped mass M̂.
pub struct Basis {
    /// `λ_i · A`, ascending.
    pub values: Vec<f64>,
    /// `φ_i · √A`.
    pub vectors: Mat<f64>,
    /// `M_ii / A`.
    pub mass: Vec<f64>,
}

impl Basis {
    /// Vertices.
    pub fn n(&self) -> usize {
        self.vectors.nrows()
    }

    /// Pairs.
    pub fn k(&self) -> usize {
        self.values.len()
    }

    /// `Φ[:, :k]ᵀ M̂ f` for the columns of f: coefficients of functions.
    pub fn project(&self, f: MatRef<'_, f64>, k: usize) -> Mat<f64> {
        let weighted = Mat::from_fn(f.nrows(), f.ncols(), |i, j| self.mass[i] * f[(i, j)]);
        let mut out = Mat::<f64>::zeros(k, f.ncols());
        matmul(
            out.as_mut(),
            Accum::Replace,
            self.vectors.as_ref().subcols(0, k).transpose(),
            weighted.as_ref(),
            1.0,
            Par::rayon(0),
        );
        out
    }
}

/// The functional map (k × k) minimising `‖C A − B‖² + μ ‖C Λ_s − Λ_t C‖²`, with A, B the
/// descriptors' coefficients (k × q) on the source and target. The commutativity term is
/// diagonal in C's entries, so each row is a k × k solve: `C_i (AAᵀ + μ D_i) = B_i Aᵀ` with
/// `D_i = diag((λ_t,i − λ_s,j)²)`. μ is relative: the term's weight is scaled so that it is
/// `mu` times the descriptors' at comparable magnitudes (both normalised by their traces).
pub fn fit(
    a: MatRef<'_, f64>,
    b: MatRef<'_, f64>,
    source_values: &[f64],
    target_values: &[f64],
    mu: f64,
) -> Mat<f64> {
    let k = a.nrows();
    let mut aat = Mat::<f64>::zeros(k, k);
    matmul(
        aat.as_mut(),
        Accum::Replace,
        a,
        a.transpose(),
        1.0,
        Par::Seq,
    );
    let mut bat = Mat::<f64>::zeros(k, k);
    matmul(
        bat.as_mut(),
        Accum::Replace,
        b,
        a.transpose(),
        1.0,
        Par::Seq,
    );
    let scale_values = source_values[k - 1].max(target_values[k - 1]).max(1e-12);
    let trace = (0..k).map(|i| aat[(i, i)]).sum::<f64>() / k as f64;
    let weight = mu * trace.max(1e-300);
    let mut c = Mat::<f64>::zeros(k, k);
    for i in 0..k {
        let mut system = aat.clone();
        for j in 0..k {
            let d = (target_values[i] - source_values[j]) / scale_values;
            system[(j, j)] += weight * d * d;
        }
        // Symmetric positive (semi-)definite: a tiny ridge keeps it definite.
        for j in 0..k {
            system[(j, j)] += 1e-12 * trace.max(1e-300);
        }
        let rhs = Mat::from_fn(k, 1, |j, _| bat[(i, j)]);
        let solved = match system.llt(faer::Side::Lower) {
            Ok(llt) => llt.solve(&rhs),
            Err(_) => system.partial_piv_lu().solve(&rhs),
        };
        for j in 0..k {
            c[(i, j)] = solved[(j, 0)];
        }
    }
    c
}

/// Point-to-point map from a functional map: target vertex j goes to the source vertex whose
/// embedded row `Φ_s[i, :k_s] Cᵀ` is nearest to `Φ_t[j, :k_t]` (C is k_t × k_s). `rows`: the
/// target vertices to map (None: all).
pub fn p2p_from_fmap(
    c: MatRef<'_, f64>,
    source: &Basis,
    target: &Basis,
    rows: Option<&[u32]>,
) -> Vec<u32> {
    p2p_among(c, source, target, rows, None)
}

/// [`p2p_from_fmap`] onto the source vertices `candidates` only (None: all).
fn p2p_among(
    c: MatRef<'_, f64>,
    source: &Basis,
    target: &Basis,
    rows: Option<&[u32]>,
    candidates: Option<&[u32]>,
) -> Vec<u32> {
    let (kt, ks) = (c.nrows(), c.ncols());
    let phi = match candidates {
        Some(s) => Mat::from_fn(s.len(), ks, |i, j| source.vectors[(s[i] as usize, j)]),
        None => source.vectors.as_ref().subcols(0, ks).to_owned(),
    };
    let mut embedded = Mat::<f64>::zeros(phi.nrows(), kt);
    matmul(
        embedded.as_mut(),
        Accum::Replace,
        phi.as_ref(),
        c.transpose(),
        1.0,
        Par::rayon(0),
    );
    let queries = match rows {
        Some(r) => Mat::from_fn(r.len(), kt, |i, j| target.vectors[(r[i] as usize, j)]),
        None => target.vectors.as_ref().subcols(0, kt).to_owned(),
    };
    let nearest = nearest_rows(queries.as_ref(), embedded.as_ref());
    match candidates {
        Some(s) => nearest.iter().map(|&i| s[i as usize]).collect(),
        None => nearest,
    }
}

/// For each row of `queries`, the index of the nearest row of `points` (Euclidean): tiles of
/// 128 × 1024 products `‖p‖² − 2q·p` that stay in cache, the queries
/// split over the cores. The products are f32 (twice the f64 rate; ranking neighbours needs
/// no more: the embeddings' coordinates are O(1) and ties closer than 1e-6 are arbitrary
/// either way).
pub fn nearest_rows(queries: MatRef<'_, f64>, points: MatRef<'_, f64>) -> Vec<u32> {
    let (nq, np) = (queries.nrows(), points.nrows());
    let q32 = Mat::<f32>::from_fn(nq, queries.ncols(), |i, j| queries[(i, j)] as f32);
    let p32 = Mat::<f32>::from_fn(np, points.ncols(), |i, j| points[(i, j)] as f32);
    let point_norms: Vec<f32> = (0..np)
        .map(|i| {
            (0..points.ncols())
                .map(|j| points[(i, j)].powi(2))
                .sum::<f64>() as f32
        })
        .collect();
    let mut out = vec![0u32; nq];
    let threads = std::thread::available_parallelism()
        .map_or(1, |t| t.get())
        .min(nq.div_ceil(QUERY_TILE))
        .max(1);
    let per = nq.div_ceil(threads);
    std::thread::scope(|scope| {
        for (t, chunk) in out.chunks_mut(per.max(1)).enumerate() {
            let (point_norms, q32, p32) = (&point_norms, &q32, &p32);
            scope.spawn(move || {
                let start = t * per;
                let mut tile = Mat::<f32>::zeros(QUERY_TILE, POINT_TILE);
                let mut best = [f32::INFINITY; QUERY_TILE];
                let mut index = [0u32; QUERY_TILE];
                for q0 in (0..chunk.len()).step_by(QUERY_TILE) {
                    let rows = QUERY_TILE.min(chunk.len() - q0);
                    best.fill(f32::INFINITY);
                    for p0 in (0..np).step_by(POINT_TILE) {
                        let cols = POINT_TILE.min(np - p0);
                        let mut t = tile.as_mut().submatrix_mut(0, 0, rows, cols);
                        matmul(
                            t.rb_mut(),
                            Accum::Replace,
                            q32.as_ref().subrows(start + q0, rows),
                            p32.as_ref().subrows(p0, cols).transpose(),
                            1.0f32,
                            Par::Seq,
                        );
                        for c in 0..cols {
                            let norm = point_norms[p0 + c];
                            let col = t
                                .rb()
                                .col(c)
                                .try_as_col_major()
                                .expect("a tile column is contiguous")
                                .as_slice();
                            // Branch-free, so it vectorises (the branchy scan was 8% of
                            // ZoomOut's time on a 5k-vertex pair).
                            let point = (p0 + c) as u32;
                            for ((b, i), &x) in
                                best[..rows].iter_mut().zip(&mut index[..rows]).zip(col)
                            {
                                let d = norm - 2.0 * x;
                                let better = d < *b;
                                *b = if better { d } else { *b };
                                *i = if better { point } else { *i };
                            }
                        }
                    }
                    chunk[q0..q0 + rows].copy_from_slice(&index[..rows]);
                }
            });
        }
    });
    out
}

/// Query rows per nearest-neighbour tile.
const QUERY_TILE: usize = 128;
/// Point rows per nearest-neighbour tile (128 × 1024 f32 products: 512 KiB).
const POINT_TILE: usize = 1024;

/// The functional map (k_t × k_s) of a point-to-point map `p2p` (target vertex → source
/// vertex) on the target vertices `rows` (None: all, then exactly `Φ_tᵀ M̂_t Φ_s[p2p]`;
/// a sample: the mass-weighted least-squares fit on it).
pub fn fmap_from_p2p(
    p2p: &[u32],
    source: &Basis,
    target: &Basis,
    ks: usize,
    kt: usize,
    rows: Option<&[u32]>,
) -> Mat<f64> {
    let all: Vec<u32>;
    let rows = match rows {
        Some(r) => r,
        None => {
            all = (0..target.n() as u32).collect();
            &all
        }
    };
    let m = rows.len();
    let phi_t = Mat::from_fn(m, kt, |i, j| target.vectors[(rows[i] as usize, j)]);
    let w: Vec<f64> = rows.iter().map(|&r| target.mass[r as usize]).collect();
    let weighted_t = Mat::from_fn(m, kt, |i, j| w[i] * phi_t[(i, j)]);
    let pulled = Mat::from_fn(m, ks, |i, j| {
        source.vectors[(p2p[rows[i] as usize] as usize, j)]
    });
    let mut rhs = Mat::<f64>::zeros(kt, ks);
    matmul(
        rhs.as_mut(),
        Accum::Replace,
        weighted_t.transpose(),
        pulled.as_ref(),
        1.0,
        Par::rayon(0),
    );
    if rows.len() == target.n() {
        return rhs;
    }
    let mut gram = Mat::<f64>::zeros(kt, kt);
    matmul(
        gram.as_mut(),
        Accum::Replace,
        weighted_t.transpose(),
        phi_t.as_ref(),
        1.0,
        Par::rayon(0),
    );
    match gram.llt(faer::Side::Lower) {
        Ok(llt) => llt.solve(&rhs),
        Err(_) => gram.partial_piv_lu().solve(&rhs),
    }
}

/// The vertices the intermediate steps of ZoomOut use: a sample of the target's (the maps
/// estimated on them) and of the source's (the candidates they map to); None: all.
#[derive(Clone, Copy, Default)]
pub struct Samples<'a> {
    /// Target vertices mapped.
    pub target: Option<&'a [u32]>,
    /// Source vertices mapped to.
    pub source: Option<&'a [u32]>,
}

/// ZoomOut from a k0 × k0 functional map up to `k_max`, `step` pairs at a time; the
/// intermediate maps are estimated on the samples, the last on all vertices. Returns the
/// final functional map and the target → source map.
pub fn zoomout(
    c0: MatRef<'_, f64>,
    source: &Basis,
    target: &Basis,
    k_max: usize,
    step: usize,
    samples: Samples<'_>,
) -> (Mat<f64>, Vec<u32>) {
    zoomout_to(c0, source, target, k_max, step, samples, true)
}

/// [`zoomout`] that stops at the functional map of `k_max` pairs (estimated on the sample)
/// without the final map on all vertices: for comparing seeds.
pub fn zoomout_coarse(
    c0: MatRef<'_, f64>,
    source: &Basis,
    target: &Basis,
    k_max: usize,
    step: usize,
    samples: Samples<'_>,
) -> Mat<f64> {
    zoomout_to(c0, source, target, k_max, step, samples, false).0
}

fn zoomout_to(
    c0: MatRef<'_, f64>,
    source: &Basis,
    target: &Basis,
    k_max: usize,
    step: usize,
    samples: Samples<'_>,
    final_map: bool,
) -> (Mat<f64>, Vec<u32>) {
    let k_max = k_max.min(source.k()).min(target.k());
    let mut c = c0.to_owned();
    let mut k = c.nrows();
    let all = target.n();
    let mut p2p = vec![0u32; all];
    loop {
        let last = k >= k_max;
        if last && !final_map {
            return (c, p2p);
        }
        let (rows, candidates) = if last {
            (None, None)
        } else {
            (samples.target, samples.source)
        };
        let mapped = p2p_among(c.as_ref(), source, target, rows, candidates);
        match rows {
            Some(r) => {
                for (&row, &m) in r.iter().zip(&mapped) {
                    p2p[row as usize] = m;
                }
            }
            None => p2p = mapped,
        }
        if last {
            return (c, p2p);
        }
        k = (k + step.max(1)).min(k_max);
        c = fmap_from_p2p(&p2p, source, target, k, k, rows);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::random::SplitMix64;

    #[test]
    fn nearest_rows_finds_the_nearest_point_across_tiles_and_threads() {
        // Sizes that leave partial tiles of both kinds.
        let (nq, np, dim) = (300, 2 * POINT_TILE + 77, 7);
        let mut random = SplitMix64(5);
        let queries = Mat::from_fn(nq, dim, |_, _| random.next_f64());
        let points = Mat::from_fn(np, dim, |_, _| random.next_f64());
        let distance = |q: usize, p: usize| {
            (0..dim)
                .map(|d| (queries[(q, d)] - points[(p, d)]).powi(2))
                .sum::<f64>()
        };
        let found = nearest_rows(queries.as_ref(), points.as_ref());
        for (q, &p) in found.iter().enumerate() {
            let least = (0..np)
                .map(|p| distance(q, p))
                .fold(f64::INFINITY, f64::min);
            // f32 products: a neighbour within rounding of the nearest counts as it.
            assert!(
                distance(q, p as usize) <= least + 1e-5,
                "query {q}: point {p} at {} against {least}",
                distance(q, p as usize)
            );
        }
    }
}
