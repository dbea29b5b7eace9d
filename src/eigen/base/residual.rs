//! Products with the stiffness L on blocks of columns and the f64 residual checks every
//! solver's result passes through: Rayleigh quotients and relative residuals
//! `‖Lφ − λMφ‖ / (max(λ, λ₁)·‖Mφ‖)`.

use super::machine::{available_cores, split_columns};
use super::team;
use crate::operator::{LaplaceBeltrami, Mass, STIFFNESS_COLUMNS};
use faer::prelude::*;
use faer::{Mat, MatMut, MatRef};

/// `out = L x` for a block of columns (edge-difference form): groups of
/// [`STIFFNESS_COLUMNS`] share one pass over L, groups in parallel.
pub(crate) fn stiffness_apply(op: &LaplaceBeltrami, x: MatRef<'_, f64>, out: MatMut<'_, f64>) {
    let k = x.ncols();
    let groups = k.div_ceil(STIFFNESS_COLUMNS);
    let threads = available_cores().min(groups).max(1);
    // Whole groups per thread.
    let per = groups.div_ceil(threads) * STIFFNESS_COLUMNS;
    let mut parts = Vec::new();
    let mut rest = out;
    let mut start = 0;
    while start < k {
        let width = per.min(k - start);
        let (part, tail) = rest.split_at_col_mut(width);
        parts.push((start, part));
        rest = tail;
        start += width;
    }
    std::thread::scope(|scope| {
        for (start, part) in parts {
            scope.spawn(move || stiffness_apply_seq(op, x.subcols(start, part.ncols()), part));
        }
    });
}

/// [`stiffness_apply`] on the calling thread.
fn stiffness_apply_seq(op: &LaplaceBeltrami, x: MatRef<'_, f64>, mut out: MatMut<'_, f64>) {
    let k = x.ncols();
    for g in (0..k).step_by(STIFFNESS_COLUMNS) {
        let w = STIFFNESS_COLUMNS.min(k - g);
        let xs: Vec<&[f64]> = (g..g + w).map(|j| column(x, j)).collect();
        let group = out.rb_mut().subcols_mut(g, w);
        let mut ys: Vec<&mut [f64]> = split_columns(group, w)
            .into_iter()
            .map(|(_, c)| c.col_mut(0).try_as_col_major_mut().unwrap().as_slice_mut())
            .collect();
        op.apply_stiffness_columns(&xs, &mut ys);
    }
}

/// A column of a column-major matrix as a slice.
fn column<'a>(x: MatRef<'a, f64>, j: usize) -> &'a [f64] {
    x.col(j).try_as_col_major().unwrap().as_slice()
}

/// Rayleigh quotients `λ_j = φ_jᵀLφ_j / φ_jᵀMφ_j` and [`relative_residuals`] at them, in
/// f64, from one product with L and M per column (the two separately take two).
pub(crate) fn rayleigh_quotients_and_residuals(
    op: &LaplaceBeltrami,
    vectors: MatRef<'_, f64>,
) -> (Vec<f64>, Vec<f64>) {
    rayleigh_quotients_and_residuals_above(op, vectors, None)
}

/// [`rayleigh_quotients_and_residuals`] with the residuals' floor λ₁ given (`None`: the
/// second value, as there): columns that are part of a larger set of pairs, whose λ₁ is
/// not among them, are scaled as the whole set's are.
pub(crate) fn rayleigh_quotients_and_residuals_above(
    op: &LaplaceBeltrami,
    vectors: MatRef<'_, f64>,
    lambda1: Option<f64>,
) -> (Vec<f64>, Vec<f64>) {
    rayleigh_quotients_and_residuals_in(op, vectors, lambda1, None)
}

/// [`rayleigh_quotients_and_residuals_above`] with the products formed in `scratch` where
/// it has [`residual_scratch_columns`] (a band solve's free basis columns), so the check
/// adds nothing to the peak.
pub(crate) fn rayleigh_quotients_and_residuals_in(
    op: &LaplaceBeltrami,
    vectors: MatRef<'_, f64>,
    lambda1: Option<f64>,
    scratch: Option<MatMut<'_, f64>>,
) -> (Vec<f64>, Vec<f64>) {
    let parts = residual_parts_at(op, vectors, None, scratch);
    let values: Vec<f64> = parts.iter().map(|p| p[0]).collect();
    let floor = lambda1.unwrap_or_else(|| second_value(&values));
    let residuals = parts.iter().map(|&p| scaled_residual(p, floor)).collect();
    (values, residuals)
}

/// Threads of a residual check of `k` columns.
fn residual_threads(k: usize) -> usize {
    available_cores().min(k.div_ceil(STIFFNESS_COLUMNS)).max(1)
}

/// Columns of scratch a residual check of `k` columns uses.
pub(crate) fn residual_scratch_columns(k: usize) -> usize {
    residual_threads(k) * STIFFNESS_COLUMNS
}

/// `[λ, ‖Lx − λMx‖₂, ‖Mx‖₂]` for every column, at its Rayleigh quotient λ: groups of
/// [`STIFFNESS_COLUMNS`] columns share one pass over L (a residual check of 1000 columns on
/// 163k vertices read L 1000 times, 2 s), groups in parallel.
pub(crate) fn residual_parts(op: &LaplaceBeltrami, vectors: MatRef<'_, f64>) -> Vec<[f64; 3]> {
    residual_parts_at(op, vectors, None, None)
}

/// [`residual_parts`] with `scratch`'s columns (when it has [`residual_scratch_columns`])
/// holding the products.
pub(crate) fn residual_parts_in(
    op: &LaplaceBeltrami,
    vectors: MatRef<'_, f64>,
    scratch: MatMut<'_, f64>,
) -> Vec<[f64; 3]> {
    residual_parts_at(op, vectors, None, Some(scratch))
}

/// [`residual_parts`] at the given values (`None`: at the Rayleigh quotients). Each thread
/// takes a contiguous run of groups with one `Lx` buffer of its own; a lumped mass is
/// applied on the fly.
fn residual_parts_at(
    op: &LaplaceBeltrami,
    vectors: MatRef<'_, f64>,
    values: Option<&[f64]>,
    scratch: Option<MatMut<'_, f64>>,
) -> Vec<[f64; 3]> {
    let (n, k) = (vectors.nrows(), vectors.ncols());
    let groups = k.div_ceil(STIFFNESS_COLUMNS);
    let threads = residual_threads(k);
    let runs: Vec<std::ops::Range<usize>> = (0..threads)
        .map(|t| groups * t / threads..groups * (t + 1) / threads)
        .collect();
    let width = threads * STIFFNESS_COLUMNS;
    let mut own: Mat<f64>;
    let buffers = match scratch {
        Some(s) if s.nrows() == n && s.ncols() >= width => s.subcols_mut(0, width),
        _ => {
            own = Mat::<f64>::zeros(n, width);
            own.as_mut()
        }
    };
    let runs: Vec<_> = runs
        .into_iter()
        .zip(split_columns(buffers, threads).into_iter().map(|(_, b)| b))
        .collect();
    let per_run = team::map(runs, |(run, mut lx)| {
        let mut mx = match op.mass {
            Mass::Lumped(_) => Vec::new(),
            Mass::Fem(_) => vec![0.0; n],
        };
        let mut parts = Vec::new();
        for group in run {
            let g = group * STIFFNESS_COLUMNS;
            let w = STIFFNESS_COLUMNS.min(k - g);
            let x = vectors.subcols(g, w);
            stiffness_apply_seq(op, x, lx.rb_mut().subcols_mut(0, w));
            for c in 0..w {
                let (xc, lxc) = (column(x, c), column(lx.rb(), c));
                let lambda = values.map(|v| v[g + c]);
                parts.push(match &op.mass {
                    Mass::Lumped(d) => residual_norms_lumped(xc, lxc, d, lambda),
                    Mass::Fem(_) => {
                        op.mass.apply(xc, &mut mx);
                        match lambda {
                            Some(lambda) => residual_norms_at(lambda, lxc, &mx),
                            None => residual_norms_from(xc, lxc, &mx),
                        }
                    }
                });
            }
        }
        parts
    });
    per_run.into_iter().flatten().collect()
}

/// `[λ, ‖Lx − λMx‖₂, ‖Mx‖₂]` with a diagonal mass `d`, `Mx` formed on the fly (as
/// [`Mass::apply`] forms it), at λ or the Rayleigh quotient.
fn residual_norms_lumped(x: &[f64], lx: &[f64], d: &[f64], lambda: Option<f64>) -> [f64; 3] {
    let lambda = lambda.unwrap_or_else(|| {
        let (mut xlx, mut xmx) = (0.0, 0.0);
        for i in 0..x.len() {
            xlx += x[i] * lx[i];
            xmx += x[i] * (d[i] * x[i]);
        }
        xlx / xmx
    });
    let (mut r2, mut m2) = (0.0, 0.0);
    for i in 0..x.len() {
        let mx = d[i] * x[i];
        let r = lx[i] - lambda * mx;
        r2 += r * r;
        m2 += mx * mx;
    }
    [lambda, r2.sqrt(), m2.sqrt()]
}

/// `[λ, ‖Lx − λMx‖₂, ‖Mx‖₂]` from the products `Lx` and `Mx`, at the Rayleigh quotient.
fn residual_norms_from(x: &[f64], lx: &[f64], mx: &[f64]) -> [f64; 3] {
    let xlx: f64 = x.iter().zip(lx).map(|(a, b)| a * b).sum();
    let xmx: f64 = x.iter().zip(mx).map(|(a, b)| a * b).sum();
    residual_norms_at(xlx / xmx, lx, mx)
}

/// `[λ, ‖Lx − λMx‖₂, ‖Mx‖₂]` from the products `Lx` and `Mx`, at λ.
fn residual_norms_at(lambda: f64, lx: &[f64], mx: &[f64]) -> [f64; 3] {
    let n = lx.len();
    let (mut r2, mut m2) = (0.0, 0.0);
    for i in 0..n {
        let r = lx[i] - lambda * mx[i];
        r2 += r * r;
        m2 += mx[i] * mx[i];
    }
    [lambda, r2.sqrt(), m2.sqrt()]
}

/// `[λ, ‖r‖, ‖Mx‖] ↦ ‖r‖ / (max(λ, λ₁)·‖Mx‖)`, with λ₁ the second of `values` (or the first
/// when there is one); the max keeps λ₀ ≈ 0 from dividing by zero.
fn residual_scale(values: &[f64]) -> impl Fn([f64; 3]) -> f64 + use<> {
    let lambda1 = second_value(values);
    move |p| scaled_residual(p, lambda1)
}

/// |λ₁| as [`residual_scale`] takes it: the second value, or the first when there is one.
pub(crate) fn second_value(values: &[f64]) -> f64 {
    values
        .get(1)
        .or(values.first())
        .copied()
        .unwrap_or(0.0)
        .abs()
}

pub(crate) fn scaled_residual([lambda, r, m]: [f64; 3], lambda1: f64) -> f64 {
    r / (lambda.abs().max(lambda1).max(f64::MIN_POSITIVE) * m)
}

/// `‖Lφ_j − λ_j Mφ_j‖₂ / (max(λ_j, λ₁)·‖Mφ_j‖₂)` for every column, in f64. λ₁ is taken as
/// the second value (or the first when k = 1); the max keeps λ₀ ≈ 0 from dividing by zero.
pub fn relative_residuals(
    op: &LaplaceBeltrami,
    values: &[f64],
    vectors: MatRef<'_, f64>,
) -> Vec<f64> {
    let scale = residual_scale(values);
    residual_parts_at(op, vectors.subcols(0, values.len()), Some(values), None)
        .into_iter()
        .map(scale)
        .collect()
}
