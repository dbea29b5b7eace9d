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

use super::nearest::nearest_rows_seeded;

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
    p2p_among(c, source, target, rows, None, None)
}

/// [`p2p_from_fmap`] onto the source vertices `candidates` only (None: all).
fn p2p_among(
    c: MatRef<'_, f64>,
    source: &Basis,
    target: &Basis,
    rows: Option<&[u32]>,
    candidates: Option<&[u32]>,
    previous: Option<&[u32]>,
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
    // The previous map's matches as guesses (a source vertex outside the candidates: the
    // first candidate, a weak but valid guess).
    let seeds = previous.map(|prev| {
        let matched = |i: usize| prev[rows.map_or(i, |r| r[i] as usize)];
        match candidates {
            // The points searched are the candidates: a match as its position among them.
            Some(s) => {
                let mut slot = vec![0u32; source.n()];
                s.iter()
                    .enumerate()
                    .for_each(|(i, &v)| slot[v as usize] = i as u32);
                (0..queries.nrows())
                    .map(|i| slot[matched(i) as usize])
                    .collect::<Vec<u32>>()
            }
            None => (0..queries.nrows()).map(matched).collect(),
        }
    });
    let nearest = nearest_rows_seeded(queries.as_ref(), embedded.as_ref(), seeds.as_deref());
    match candidates {
        Some(s) => nearest.iter().map(|&i| s[i as usize]).collect(),
        None => nearest,
    }
}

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
    /// For every target vertex, a sampled one near it, whose match seeds the last step's
    /// search (None: the vertex's own match from the steps before, if any).
    pub target_home: Option<&'a [u32]>,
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
    let mut mapped_before = false;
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
        let guesses: Vec<u32>;
        let previous = match samples.target_home {
            Some(home) if last && mapped_before => {
                guesses = home.iter().map(|&h| p2p[h as usize]).collect();
                Some(guesses.as_slice())
            }
            _ => mapped_before.then_some(p2p.as_slice()),
        };
        let mapped = p2p_among(c.as_ref(), source, target, rows, candidates, previous);
        mapped_before = true;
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
