//! Chebyshev-filtered subspace iteration (Zhou & Saad 2007, with locking), written once
//! against [`BlockDevice`]: the block work (filters, Gram products, rotations, residual norms)
//! runs on the device in f32; the small Rayleigh–Ritz and orthonormalisation problems are
//! solved on the CPU in f64. Used by the `gpu` and `cpu-iterative` backends.
//!
//! f32 storage limits any stored vector's relative residual to about `u·λ_max/λ` (`u` the
//! unit roundoff: rounding noise in a vector is white, and `L` amplifies white noise by
//! λ_max). A final **mixed-precision refinement** removes that noise: with `r = (B − θ)x`
//! computed in the edge-difference form (accurate even though `x` is only f32), the
//! correction `e = p(B)x − x` of a Chebyshev polynomial `p` with `p(θ) = 1` that is small on
//! `[a, λ_max]` obeys a recurrence driven by `r`, so `e` is small and f32 carries it to full
//! relative accuracy; the result `x + e` is summed in f64 on the host. Final eigenvalues
//! are Rayleigh quotients in f64 and final residuals are evaluated in f64.

use super::base::columns::sorted_pairs;
use super::base::dense;
use super::base::dense::DENSE_MAX_VERTICES;
use super::base::machine::{available_cores, check_solve_memory, par_map, with_threads};
use super::base::random::SplitMix64;
use super::base::residual::{residual_parts, scaled_residual, second_value};
use super::base::small_eigen::sym_eig_desc;
use super::block::{BlockDevice, PanelId, StepCoef};
use super::pairs::{
    Backend, EigenOptions, EigenSolver, Eigenpairs, IterativeStats, SolveStats, check_k,
};
use crate::error::{Error, Result};
use crate::operator::{LaplaceBeltrami, Mass};
use crate::progress::Progress;
use faer::Mat;
use std::time::Instant;

/// f32 unit roundoff.
const U32: f64 = 5.960_464_477_539_063e-8;
/// Largest amplification a filter may give the lowest active vector over the cut-off, so
/// the filtered block stays well conditioned for an f32 Gram-based orthonormalisation.
const MAX_AMPLIFICATION: f64 = 1e3;
const MAX_FILTER_DEGREE: usize = 1200;
const MAX_REFINE_DEGREE: usize = 4000;
const MAX_REFINE_ROUNDS: usize = 3;
/// The iterative solver's residual floor: f32 kernels with the refinement reach about this.
pub const ITERATIVE_TOLERANCE_FLOOR: f64 = 1e-5;

/// The iterative eigensolver on a block device.
pub struct FilteredSubspace<'a, D: BlockDevice> {
    op: &'a LaplaceBeltrami,
    dev: D,
    options: EigenOptions,
    backend: Backend,
    setup_seconds: f64,
}

struct Timers {
    filter: f64,
    ortho: f64,
    rayleigh_ritz: f64,
    residual: f64,
    refine: f64,
    readback: f64,
    applications: usize,
}

impl<'a, D: BlockDevice> FilteredSubspace<'a, D> {
    /// A solver on `dev`; `setup_seconds` is what creating the device and uploading the
    /// operator took (reported as upload time).
    pub fn new(
        op: &'a LaplaceBeltrami,
        dev: D,
        options: EigenOptions,
        backend: Backend,
        setup_seconds: f64,
    ) -> Self {
        FilteredSubspace {
            op,
            dev,
            options,
            backend,
            setup_seconds,
        }
    }

    /// The device (for tests and statistics).
    pub fn device(&mut self) -> &mut D {
        &mut self.dev
    }
}

/// An upper bound of the spectrum of `M⁻¹L`: a short Lanczos run in f64 (M-inner product),
/// its largest Ritz value plus the residual bound `|β_k s_k|` (Zhou & Li 2011), with a 1%
/// margin, capped by Gershgorin's bound. Underestimating would let the filter amplify the
/// top of the spectrum, so the margin matters more than tightness.
pub fn spectral_upper_bound(op: &LaplaceBeltrami, seed: u64) -> f64 {
    let n = op.n();
    let Mass::Lumped(m) = &op.mass else {
        unreachable!("iterative backends use the lumped mass")
    };
    let l = &op.stiffness;
    let gershgorin = (0..n)
        .map(|i| {
            (l.row_ptr[i]..l.row_ptr[i + 1])
                .map(|p| l.vals[p].abs())
                .sum::<f64>()
                / m[i]
        })
        .fold(0.0, f64::max);
    let steps = 40.min(n);
    let mut rng = SplitMix64(seed ^ 0x5ca1_ab1e);
    let mnorm = |x: &[f64]| x.iter().zip(m).map(|(a, w)| a * a * w).sum::<f64>().sqrt();
    let mut v: Vec<f64> = (0..n).map(|_| rng.next_f64()).collect();
    let s = mnorm(&v);
    v.iter_mut().for_each(|x| *x /= s);
    let mut v_prev = vec![0.0; n];
    let mut w = vec![0.0; n];
    let (mut alphas, mut betas) = (Vec::new(), Vec::new());
    let mut beta_prev = 0.0;
    for _ in 0..steps {
        op.apply_stiffness(&v, &mut w);
        for i in 0..n {
            w[i] /= m[i];
        }
        let alpha: f64 = (0..n).map(|i| v[i] * w[i] * m[i]).sum();
        for i in 0..n {
            w[i] -= alpha * v[i] + beta_prev * v_prev[i];
        }
        let beta = mnorm(&w);
        alphas.push(alpha);
        betas.push(beta);
        if !(beta > 1e-300) {
            break;
        }
        std::mem::swap(&mut v_prev, &mut v);
        for i in 0..n {
            v[i] = w[i] / beta;
        }
        beta_prev = beta;
    }
    let k = alphas.len();
    let t = Mat::from_fn(k, k, |i, j| {
        if i == j {
            alphas[i]
        } else if i + 1 == j || j + 1 == i {
            betas[i.min(j)]
        } else {
            0.0
        }
    });
    let (vals, vecs) = sym_eig_desc(t.as_ref());
    let bound = vals[0] + (betas[k - 1] * vecs[(k - 1, 0)]).abs();
    (bound * 1.01).min(gershgorin)
}

/// Inverse square root of a symmetric positive semi-definite matrix by eigen-decomposition,
/// with eigenvalues below `floor·max` raised to it (SVQB, Stathopoulos & Wu 2002), after a
/// diagonal scaling.
fn inverse_sqrt(s: &Mat<f64>) -> Mat<f64> {
    let m = s.nrows();
    let d: Vec<f64> = (0..m)
        .map(|i| {
            let v = s[(i, i)];
            if v > 0.0 { 1.0 / v.sqrt() } else { 1.0 }
        })
        .collect();
    let scaled = Mat::from_fn(m, m, |i, j| d[i] * s[(i, j)] * d[j]);
    let (vals, vecs) = sym_eig_desc(scaled.as_ref());
    let floor = vals[0].max(f64::MIN_POSITIVE) * 1e-7;
    let inv: Vec<f64> = vals.iter().map(|&v| 1.0 / v.max(floor).sqrt()).collect();
    Mat::from_fn(m, m, |i, j| d[i] * vecs[(i, j)] * inv[j])
}

/// The P×P block (p, q) of an m×m matrix, row-major f32, for `combine`.
fn block_f32(c: &Mat<f64>, p: usize, q: usize, w: usize) -> Vec<f32> {
    let mut out = vec![0f32; w * w];
    for a in 0..w {
        for b in 0..w {
            out[a * w + b] = c[(p * w + a, q * w + b)] as f32;
        }
    }
    out
}

impl<D: BlockDevice> FilteredSubspace<'_, D> {
    /// `dst[q] = Σ_p src[p]·C[p, q]` over panels `first..`, C of size (active × active).
    fn rotate(&mut self, src: &[PanelId], dst: &[PanelId], c: &Mat<f64>) {
        let w = self.dev.panel_width();
        for (qi, &out) in dst.iter().enumerate() {
            for (pi, &x) in src.iter().enumerate() {
                let blk = block_f32(c, pi, qi, w);
                self.dev
                    .combine(out, x, &blk, if pi == 0 { None } else { Some(1.0) });
            }
        }
    }

    /// The symmetric Gram matrix `Xᵀ M Y` over panel lists (f64, assembled from P×P tiles
    /// read back in one copy). `same` uses symmetry (X = Y).
    fn gram_matrix(&mut self, x: &[PanelId], y: &[PanelId], same: bool) -> Result<Mat<f64>> {
        let w = self.dev.panel_width();
        let (nx, ny) = (x.len(), y.len());
        let tile = w * w;
        if nx * ny * tile > super::block::gpu::RESULTS_CAPACITY {
            return Err(Error::InvalidRequest(format!(
                "block of {} columns is too wide for the iterative solver's result buffer; ask \
                 for fewer eigenpairs or use --backend cpu",
                nx.max(ny) * w
            )));
        }
        for (pi, &xp) in x.iter().enumerate() {
            for (qi, &yq) in y.iter().enumerate() {
                if same && qi < pi {
                    continue;
                }
                self.dev.gram(xp, yq, true, (pi * ny + qi) * tile);
            }
        }
        let r = self.dev.results(nx * ny * tile)?;
        let mut g = Mat::zeros(nx * w, ny * w);
        for pi in 0..nx {
            for qi in 0..ny {
                if same && qi < pi {
                    continue;
                }
                for a in 0..w {
                    for b in 0..w {
                        let v = r[(pi * ny + qi) * tile + a * w + b] as f64;
                        g[(pi * w + a, qi * w + b)] = v;
                        if same {
                            g[(qi * w + b, pi * w + a)] = v;
                        }
                    }
                }
            }
        }
        Ok(g)
    }

    /// Applies the scaled Chebyshev filter of degree `d` on [a, b], normalised at `lref`, to
    /// panel `*x` (using `*scratch`); the result ends in `*x`.
    fn filter(
        &mut self,
        x: &mut PanelId,
        scratch: &mut PanelId,
        d: usize,
        a: f64,
        b: f64,
        lref: f64,
    ) {
        let w = self.dev.panel_width();
        let e = (b - a) / 2.0;
        let c = (b + a) / 2.0;
        let sigma1 = e / (lref - c);
        let tau = 2.0 / sigma1;
        let (mut xx, mut yy) = (*x, *scratch);
        let coef = [(sigma1 / e) as f32, c as f32, 0.0, 0.0];
        self.dev.cheb_step(xx, None, yy, &vec![coef; w], false);
        let mut sigma = sigma1;
        for _ in 2..=d {
            let sn = 1.0 / (tau - sigma);
            let coef = [(2.0 * sn / e) as f32, c as f32, 0.0, (-sigma * sn) as f32];
            self.dev.cheb_step(yy, None, xx, &vec![coef; w], true);
            std::mem::swap(&mut xx, &mut yy);
            sigma = sn;
        }
        *x = yy;
        *scratch = xx;
    }
}

/// `(θ, r, ρ)` for a host vector x: its Rayleigh quotient, `r = M⁻¹L x − θ x` and the relative
/// residual `‖Lx − θMx‖ / (max(θ, λ₁)‖Mx‖)`, all in f64 (L in edge-difference form).
fn host_residual(
    op: &LaplaceBeltrami,
    mass: &[f64],
    x: &[f64],
    lambda1: f64,
) -> (f64, Vec<f64>, f64) {
    let n = x.len();
    let mut lx = vec![0.0; n];
    op.apply_stiffness(x, &mut lx);
    let num: f64 = x.iter().zip(&lx).map(|(a, b)| a * b).sum();
    let den: f64 = x.iter().zip(mass).map(|(a, m)| a * a * m).sum();
    let theta = num / den;
    let (mut r2, mut m2) = (0.0, 0.0);
    let r: Vec<f64> = (0..n)
        .map(|i| {
            let mr = lx[i] - theta * mass[i] * x[i];
            r2 += mr * mr;
            m2 += (mass[i] * x[i]) * (mass[i] * x[i]);
            mr / mass[i]
        })
        .collect();
    let scale = theta.abs().max(lambda1).max(f64::MIN_POSITIVE);
    (theta, r, r2.sqrt() / (scale * m2.sqrt()))
}

/// M-orthonormalises host columns `xs` against the columns of `done` (M-orthonormal) and
/// among themselves in order, in f64 (classical Gram–Schmidt, twice).
fn orthonormalise_against(done: faer::MatRef<'_, f64>, mass: &[f64], xs: &mut [Vec<f64>]) {
    let n = mass.len();
    let cols: Vec<&[f64]> = (0..done.ncols())
        .map(|j| done.col(j).try_as_col_major().unwrap().as_slice())
        .collect();
    let project = |x: &mut Vec<f64>, basis: &[&[f64]]| {
        for _ in 0..2 {
            let coef: Vec<f64> = basis
                .iter()
                .map(|b| (0..n).map(|i| b[i] * mass[i] * x[i]).sum())
                .collect();
            for (b, c) in basis.iter().zip(&coef) {
                for i in 0..n {
                    x[i] -= c * b[i];
                }
            }
        }
    };
    let per = xs.len().div_ceil(available_cores().max(1)).max(1);
    std::thread::scope(|scope| {
        for chunk in xs.chunks_mut(per) {
            let (project, cols) = (&project, &cols);
            scope.spawn(move || {
                for x in chunk {
                    project(x, cols);
                }
            });
        }
    });
    for c in 0..xs.len() {
        let (before, rest) = xs.split_at_mut(c);
        let basis: Vec<&[f64]> = before.iter().map(|v| v.as_slice()).collect();
        project(&mut rest[0], &basis);
        let s = (0..n)
            .map(|i| rest[0][i] * rest[0][i] * mass[i])
            .sum::<f64>()
            .sqrt();
        rest[0].iter_mut().for_each(|v| *v /= s);
    }
}

/// Degree that keeps the amplification of `lref` over [a, b] at `amp`.
fn degree_for(amp: f64, a: f64, b: f64, lref: f64, max: usize) -> usize {
    let s = ((b + a) / 2.0 - lref) / ((b - a) / 2.0);
    let d = amp.acosh() / s.max(1.0 + 1e-15).acosh();
    (d.ceil() as usize).clamp(4, max)
}

impl<D: BlockDevice> EigenSolver for FilteredSubspace<'_, D> {
    fn solve(&mut self, k: usize, progress: &Progress) -> Result<Eigenpairs> {
        with_threads(self.options.threads, || self.solve_capped(k, progress))
    }
}

impl<D: BlockDevice> FilteredSubspace<'_, D> {
    /// [`EigenSolver::solve`] with the helper threads already capped.
    fn solve_capped(&mut self, k: usize, progress: &Progress) -> Result<Eigenpairs> {
        check_k(self.op, k)?;
        let start = Instant::now();
        let op = self.op;
        let n = op.n();
        let w = self.dev.panel_width();
        let guard = (k / 5).max(16);
        let m = (k + guard).div_ceil(w) * w;
        let dense = n <= DENSE_MAX_VERTICES || 3 * m > n;
        // Iterative: the f64 results and refinement blocks on the host (the device's own
        // limits are checked by the device).
        check_solve_memory(n, k, dense, k + 3 * w)?;
        if dense {
            // Too small for subspace iteration to make sense: the dense path, labelled.
            let mut pairs = dense::solve(op, k)?;
            pairs.stats.backend = self.backend.name().into();
            pairs.stats.method =
                format!("dense (mesh of {n} vertices too small for the iterative solver)");
            return Ok(pairs);
        }
        let tol = self.options.tolerance.max(ITERATIVE_TOLERANCE_FLOOR);
        let np = m / w;
        let wanted_panels = k.div_ceil(w);
        let mut t = Timers {
            filter: 0.0,
            ortho: 0.0,
            rayleigh_ritz: 0.0,
            residual: 0.0,
            refine: 0.0,
            readback: 0.0,
            applications: 0,
        };
        let upper = spectral_upper_bound(op, self.options.seed);
        // Weyl's law for the first cut-off: λ_j ≈ 4πj / area on a closed surface.
        let mut a = (4.0 * std::f64::consts::PI * m as f64 / op.area).min(upper / 4.0);
        let mut lref = 0.0;

        let mut u: Vec<PanelId> = (0..np)
            .map(|_| self.dev.alloc_panel())
            .collect::<Result<_>>()?;
        let mut v: Vec<PanelId> = (0..np)
            .map(|_| self.dev.alloc_panel())
            .collect::<Result<_>>()?;
        let mut s1 = self.dev.alloc_panel()?;
        let s2 = self.dev.alloc_panel()?;
        let s3 = self.dev.alloc_panel()?;
        let seed = (self.options.seed ^ (self.options.seed >> 32)) as u32;
        for (q, &panel) in u.iter().enumerate() {
            self.dev.fill_random(panel, seed, (q * w) as u32);
        }

        let mut theta = vec![0.0f64; m];
        let mut res = vec![f64::INFINITY; m];
        let mut locked = 0usize; // columns, a multiple of w
        let mut iterations = 0;
        progress.stage("eigen", k as u64);
        loop {
            progress.check()?;
            iterations += 1;
            if iterations > self.options.max_restarts.max(1) {
                return Err(Error::Numerical(format!(
                    "the filtered subspace iteration did not converge in {} iterations \
                     ({locked} of {k} pairs locked); try --backend cpu",
                    iterations - 1
                )));
            }
            let first = locked / w;
            // 1. Filter the active panels.
            let tic = Instant::now();
            let d = degree_for(MAX_AMPLIFICATION, a, upper, lref, MAX_FILTER_DEGREE);
            for panel in u.iter_mut().skip(first) {
                self.filter(panel, &mut s1, d, a, upper, lref);
            }
            t.applications += d * (np - first) * w;
            t.filter += tic.elapsed().as_secs_f64();

            // 2. Orthogonalise against the locked panels (twice), then SVQB.
            let tic = Instant::now();
            if first > 0 {
                for _ in 0..2 {
                    let g = self.gram_matrix(&u[..first], &u[first..], false)?;
                    let neg = Mat::from_fn(g.nrows(), g.ncols(), |i, j| -g[(i, j)]);
                    for (qi, q) in (first..np).enumerate() {
                        for p in 0..first {
                            let blk = block_f32(&neg, p, qi, w);
                            self.dev.combine(u[q], u[p], &blk, Some(1.0));
                        }
                    }
                }
            }
            let s = self.gram_matrix(&u[first..], &u[first..], true)?;
            let tm = inverse_sqrt(&s);
            self.rotate(&u[first..], &v[first..], &tm);
            for q in first..np {
                std::mem::swap(&mut u[q], &mut v[q]);
            }
            t.ortho += tic.elapsed().as_secs_f64();

            // 3. Rayleigh–Ritz on the active block, with its (near-identity) Gram corrected.
            let tic = Instant::now();
            let s = self.gram_matrix(&u[first..], &u[first..], true)?;
            let active = (np - first) * w;
            let mut g = Mat::<f64>::zeros(active, active);
            // G = Uᵀ M (B U) = Uᵀ L U is symmetric: only panels p ≤ q are formed.
            for (qi, q) in (first..np).enumerate() {
                self.dev
                    .cheb_step(u[q], None, s1, &vec![[1.0, 0.0, 0.0, 0.0]; w], false);
                let col = self.gram_matrix(&u[first..=q], &[s1], false)?;
                for i in 0..(qi + 1) * w {
                    for b in 0..w {
                        g[(i, qi * w + b)] = col[(i, b)];
                        g[(qi * w + b, i)] = col[(i, b)];
                    }
                }
            }
            t.applications += active;
            let t2 = inverse_sqrt(&s);
            let h = t2.transpose() * &g * &t2;
            let (vals, vecs) = sym_eig_desc(h.as_ref());
            // Ascending order.
            let q = Mat::from_fn(active, active, |i, j| vecs[(i, active - 1 - j)]);
            let c = &t2 * &q;
            for j in 0..active {
                theta[locked + j] = vals[active - 1 - j];
            }
            self.rotate(&u[first..], &v[first..], &c);
            for q in first..np {
                std::mem::swap(&mut u[q], &mut v[q]);
            }
            t.rayleigh_ritz += tic.elapsed().as_secs_f64();

            // 4. Residuals of the active Ritz pairs.
            let tic = Instant::now();
            let lambda1 = theta[1].abs();
            for (qi, q) in (first..np).enumerate() {
                let coef: Vec<StepCoef> = (0..w)
                    .map(|c| [1.0, theta[(first + qi) * w + c] as f32, 0.0, 0.0])
                    .collect();
                self.dev.cheb_step(u[q], None, s1, &coef, false);
                self.dev.column_norms(s1, u[q], qi * 2 * w);
            }
            t.applications += active;
            let r = self.dev.results((np - first) * 2 * w)?;
            for qi in 0..np - first {
                for c in 0..w {
                    let j = (first + qi) * w + c;
                    let (ra, rb) = (r[qi * 2 * w + c] as f64, r[qi * 2 * w + w + c] as f64);
                    let scale = theta[j].abs().max(lambda1).max(f64::MIN_POSITIVE);
                    res[j] = ra.sqrt() / (scale * rb.sqrt());
                }
            }
            t.residual += tic.elapsed().as_secs_f64();

            // 5. Lock the converged prefix (whole panels), move the cut-off.
            let floor = |j: usize| {
                let scale = theta[j].abs().max(lambda1).max(f64::MIN_POSITIVE);
                tol.max(4.0 * U32 * upper / scale)
            };
            let mut conv = locked;
            while conv < m && res[conv] <= floor(conv) {
                conv += 1;
            }
            progress.set(
                conv.min(k) as u64,
                format!("iteration {iterations}, degree {d}"),
            );
            if conv >= k {
                break;
            }
            locked = (conv / w) * w;
            a = theta[m - 1];
            lref = theta[locked].max(0.0);
            if !(a > lref) {
                return Err(Error::Numerical(
                    "the filter interval collapsed (block Ritz values not increasing)".into(),
                ));
            }
        }
        a = theta[m - 1];

        // 6. Mixed-precision refinement of the wanted panels: residuals in f64 on the host
        //    (exact for the stored f32 vector), the correction recurrence on the device,
        //    corrections summed in f64; up to MAX_REFINE_ROUNDS rounds per panel.
        let tic = Instant::now();
        let lambda1 = theta[1].abs();
        let e = (upper - a) / 2.0;
        let cc = (upper + a) / 2.0;
        let mut x = Mat::<f64>::zeros(n, k);
        let mut refine_degrees = Vec::new();
        let Mass::Lumped(mass) = &op.mass else {
            unreachable!()
        };
        for (q, &panel) in u.iter().enumerate().take(wanted_panels) {
            let cols: Vec<usize> = (q * w..(q + 1) * w).filter(|&j| j < k).collect();
            let toc = Instant::now();
            let hi = self.dev.download(panel)?;
            t.readback += toc.elapsed().as_secs_f64();
            let mut xs: Vec<Vec<f64>> = (0..cols.len())
                .map(|c| (0..n).map(|i| hi[i * w + c] as f64).collect())
                .collect();
            for round in 0..=MAX_REFINE_ROUNDS {
                // The refinement polynomial is 1 at θ_j but larger below it, so f32-level
                // traces of lower eigenvectors grow: remove them in f64 (CGS2 against the
                // finished columns, then in order within the panel).
                orthonormalise_against(x.as_ref().subcols(0, q * w), mass, &mut xs);
                let checked = par_map(&xs, |xc| host_residual(op, mass, xc, lambda1));
                if round == MAX_REFINE_ROUNDS || checked.iter().all(|c| c.2 <= tol) {
                    break;
                }
                let th: Vec<f64> = checked.iter().map(|c| c.0).collect();
                let mut rp = vec![0f32; n * w];
                for (c, chk) in checked.iter().enumerate() {
                    for i in 0..n {
                        rp[i * w + c] = chk.1[i] as f32;
                    }
                }
                let r = s1;
                self.dev.upload(r, &rp)?;
                let d = checked
                    .iter()
                    .map(|c| {
                        let need = (c.2 / (tol / 4.0)).max(2.0);
                        degree_for(need, a, upper, c.0.max(0.0), MAX_REFINE_DEGREE)
                    })
                    .max()
                    .unwrap();
                refine_degrees.push(d);
                // Columns past k (guard columns in the last panel) get r = 0, so e = 0.
                let sigma1: Vec<f64> = (0..w)
                    .map(|c| e / (th.get(c).copied().unwrap_or(0.0) - cc))
                    .collect();
                let mut sigma = sigma1.clone();
                let (mut ea, mut eb) = (s2, s3);
                // e₁ = (σ₁/e) r
                let coef: Vec<StepCoef> = sigma1
                    .iter()
                    .map(|s1| [0.0, 0.0, (s1 / e) as f32, 0.0])
                    .collect();
                self.dev.cheb_step(r, Some(r), eb, &coef, false);
                for step in 2..=d {
                    let sn: Vec<f64> = sigma
                        .iter()
                        .zip(&sigma1)
                        .map(|(s, s1)| 1.0 / (2.0 / s1 - s))
                        .collect();
                    let coef: Vec<StepCoef> = sn
                        .iter()
                        .zip(&sigma)
                        .map(|(sn, s)| {
                            let al = (2.0 * sn / e) as f32;
                            [al, cc as f32, al, (-s * sn) as f32]
                        })
                        .collect();
                    self.dev.cheb_step(eb, Some(r), ea, &coef, step > 2);
                    std::mem::swap(&mut ea, &mut eb);
                    sigma = sn;
                }
                t.applications += d * w;
                let toc = Instant::now();
                let lo = self.dev.download(eb)?;
                t.readback += toc.elapsed().as_secs_f64();
                for (c, xc) in xs.iter_mut().enumerate() {
                    for i in 0..n {
                        xc[i] += lo[i * w + c] as f64;
                    }
                }
            }
            for (c, &j) in cols.iter().enumerate() {
                x.col_mut(j)
                    .try_as_col_major_mut()
                    .unwrap()
                    .as_slice_mut()
                    .copy_from_slice(&xs[c]);
            }
            progress.set(
                k as u64,
                format!("refining panel {}/{}", q + 1, wanted_panels),
            );
            progress.check()?;
        }
        t.refine += tic.elapsed().as_secs_f64();

        // 7. f64: normalise, Rayleigh quotients, sort, residuals.
        let tic = Instant::now();
        for j in 0..k {
            let mut col = x.col_mut(j);
            let s: f64 = (0..n)
                .map(|i| col[i] * col[i] * mass[i])
                .sum::<f64>()
                .sqrt();
            for i in 0..n {
                col[i] /= s;
            }
        }
        // Values and residuals from one product with L per column; residuals scaled by λ₁
        // of the sorted values, as `relative_residuals` after sorting would.
        let parts = residual_parts(op, x.as_ref());
        let values: Vec<f64> = parts.iter().map(|p| p[0]).collect();
        let mut ascending = values.clone();
        ascending.sort_by(f64::total_cmp);
        let lambda1 = second_value(&ascending);
        let residuals = parts.iter().map(|&p| scaled_residual(p, lambda1)).collect();
        let (values, x, residuals) = sorted_pairs(values, x, residuals);
        t.residual += tic.elapsed().as_secs_f64();
        progress.finish();
        // A clear failure rather than a wrong answer: far above the target means the f32
        // iteration could not resolve this operator (the returned residuals show the rest).
        let worst = residuals.iter().cloned().fold(0.0, f64::max);
        if !(worst <= 100.0 * tol) {
            return Err(Error::Numerical(format!(
                "the filtered subspace iteration reached a relative residual of {worst:.1e}, \
                 far above its target {tol:.0e} (an operator too ill-conditioned for f32); \
                 use --backend cpu"
            )));
        }
        let stats = SolveStats {
            backend: self.backend.name().into(),
            method: "Chebyshev-filtered subspace iteration (f32 block kernels, f64 Rayleigh-Ritz, mixed-precision refinement)".into(),
            shift: 0.0,
            iterations,
            operator_applications: t.applications,
            basis_size: m,
            basis_wanted: 0,
            factor_seconds: 0.0,
            apply_seconds: t.filter,
            orthogonalise_seconds: t.ortho,
            rayleigh_ritz_seconds: t.rayleigh_ritz,
            residual_seconds: t.residual,
            factor_nnz: 0,
            polished: false,
            polished_pairs: 0,
            interval_restarts: 0,
            slices_at_once: 0,
            slices: Vec::new(),
            slicing: None,
            iterative: Some(IterativeStats {
                adapter: self.dev.adapter(),
                upload_seconds: self.setup_seconds,
                iterate_seconds: start.elapsed().as_secs_f64() - t.refine - t.residual,
                refine_seconds: t.refine,
                readback_seconds: t.readback,
                spectral_upper_bound: upper,
                panel_width: w,
                device_bytes: self.dev.memory_bytes(),
                target_residual: tol,
                refine_degrees,
            }),
        };
        Ok(Eigenpairs {
            values,
            vectors: x,
            residuals,
            stats,
        })
    }
}
