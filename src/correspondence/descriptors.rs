//! Scale-free pointwise spectral descriptors: the ADF at several t (t in units of 1/λ₁, the
//! paper's convention), the heat kernel signature and the wave kernel signature. Each is
//! multiplied by the area (φ² scales as 1/area), so a shape and its scaled copy get the same
//! values.

use crate::error::{Error, Result};
use faer::{Mat, MatRef};
use serde::Serialize;

/// Which descriptor.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum DescriptorKind {
    /// `ADF_t = Σ_{i≥1} e^{−tλ_i/λ₁} φ_i²` at log-spaced t (λ₀'s constant term left out).
    Adf,
    /// Heat kernel signature `Σ_{i≥0} e^{−tλ_i/λ₁} φ_i²`.
    Hks,
    /// Wave kernel signature (Aubry et al. 2011) at log-spaced energies over log λ.
    Wks,
}

impl DescriptorKind {
    /// Parses "adf", "hks" or "wks".
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "adf" => Ok(DescriptorKind::Adf),
            "hks" => Ok(DescriptorKind::Hks),
            "wks" => Ok(DescriptorKind::Wks),
            _ => Err(Error::InvalidRequest(format!(
                "unknown descriptor kind {s:?}: expected adf, hks or wks"
            ))),
        }
    }
}

/// The diffusion times of the ADF and HKS descriptors, in units of 1/λ₁: from the time at
/// which the highest pair used has decayed to 1% to t = 4 (where only the first few remain),
/// log-spaced.
pub fn diffusion_times(values: &[f64], count: usize) -> Vec<f64> {
    let l1 = values[1];
    let top = values.last().copied().unwrap_or(l1) / l1;
    let t_min = (100f64.ln() / top).min(0.5);
    let t_max = 4.0;
    log_spaced(t_min, t_max, count)
}

fn log_spaced(a: f64, b: f64, count: usize) -> Vec<f64> {
    if count == 1 {
        return vec![(a * b).sqrt()];
    }
    (0..count)
        .map(|i| (a.ln() + (b.ln() - a.ln()) * i as f64 / (count - 1) as f64).exp())
        .collect()
}

/// `count` descriptors of every vertex (N × count) from eigenpairs (ascending values with
/// λ₀ ≈ 0, M-orthonormal vectors) of a shape of total area `area`.
pub fn descriptors(
    values: &[f64],
    vectors: MatRef<'_, f64>,
    area: f64,
    kind: DescriptorKind,
    count: usize,
) -> Result<Mat<f64>> {
    let k = values.len();
    if k < 3 {
        return Err(Error::InvalidRequest(format!(
            "descriptors need at least 3 eigenpairs, got {k}"
        )));
    }
    if count == 0 {
        return Err(Error::InvalidRequest(
            "ask for at least one descriptor".into(),
        ));
    }
    let l1 = values[1];
    if !(l1 > 0.0) {
        return Err(Error::Numerical(
            "λ₁ is not positive: the shape is not connected or degenerate".into(),
        ));
    }
    // weights[(i, d)]: the weight of φ_i² in descriptor d.
    let weights = match kind {
        DescriptorKind::Adf | DescriptorKind::Hks => {
            let first = usize::from(kind == DescriptorKind::Adf);
            let times = diffusion_times(values, count);
            Mat::from_fn(k, count, |i, d| {
                if i < first {
                    0.0
                } else {
                    (-times[d] * values[i].max(0.0) / l1).exp()
                }
            })
        }
        DescriptorKind::Wks => {
            let logs: Vec<f64> = values[1..].iter().map(|v| v.max(l1 * 1e-6).ln()).collect();
            let (lo, hi) = (logs[0], *logs.last().unwrap());
            let sigma = 7.0 * (hi - lo).max(1e-9) / count as f64;
            let span = 2.0 * sigma;
            let energies = if count == 1 {
                vec![0.5 * (lo + hi)]
            } else {
                let (a, b) = (lo + span, (hi - span).max(lo + span));
                (0..count)
                    .map(|d| a + (b - a) * d as f64 / (count - 1) as f64)
                    .collect::<Vec<_>>()
            };
            let mut w = Mat::<f64>::zeros(k, count);
            for (d, e) in energies.iter().enumerate() {
                let column: Vec<f64> = logs
                    .iter()
                    .map(|l| (-(e - l).powi(2) / (2.0 * sigma * sigma)).exp())
                    .collect();
                let total: f64 = column.iter().sum();
                for (i, c) in column.iter().enumerate() {
                    w[(i + 1, d)] = c / total.max(f64::MIN_POSITIVE);
                }
            }
            w
        }
    };
    // One product (φ ∘ φ) · (W · area): a column update per pair and descriptor instead
    // streamed the N × count result k times (46k vertices: 0.3–0.4 s for a shape's 64).
    let n = vectors.nrows();
    let squares = Mat::from_fn(n, k, |v, i| vectors[(v, i)] * vectors[(v, i)]);
    let scaled = Mat::from_fn(k, count, |i, d| weights[(i, d)] * area);
    let mut out = Mat::<f64>::zeros(n, count);
    faer::linalg::matmul::matmul(
        out.as_mut(),
        faer::Accum::Replace,
        squares.as_ref(),
        scaled.as_ref(),
        1.0,
        faer::Par::Seq,
    );
    Ok(out)
}
