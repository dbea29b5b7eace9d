//! The CPU twin of every kernel in `kernels/`: the reference the GPU is tested against, and
//! the device of the `cpu-iterative` backend (the GPU's algorithm on the CPU, for a
//! like-for-like benchmark). Same panel layout and f32 storage; rows are split over threads;
//! reductions accumulate in f64 (a reference should be at least as accurate as the GPU).

use super::{AdapterInfo, BlockDevice, DeviceOperator, PanelId, StepCoef, random_value};
use crate::error::Result;

/// Panels in host memory, kernels in Rust.
pub struct CpuDevice {
    op: DeviceOperator,
    p: usize,
    threads: usize,
    storage: Vec<Vec<f32>>,
    results: Vec<f32>,
}

impl CpuDevice {
    /// A device for an operator with panels of `panel_width` columns (≤ 16) and `threads`
    /// worker threads (0: all cores).
    pub fn new(op: DeviceOperator, panel_width: usize, threads: usize) -> Self {
        let threads = if threads == 0 {
            crate::eigen::base::machine::available_cores()
        } else {
            threads
        };
        CpuDevice {
            op,
            p: panel_width.clamp(1, super::MAX_PANEL),
            threads,
            storage: Vec::new(),
            results: Vec::new(),
        }
    }

    fn panel(&self, id: PanelId) -> &[f32] {
        &self.storage[id]
    }

    fn ensure_results(&mut self, len: usize) {
        if self.results.len() < len {
            self.results.resize(len, 0.0);
        }
    }

    /// Runs `f(first_row, rows_of_out)` over row chunks of `out` in parallel.
    fn par_rows(&self, out: &mut [f32], f: impl Fn(usize, &mut [f32]) + Sync) {
        let p = self.p;
        let n = self.op.n;
        let per = n.div_ceil(self.threads.max(1)).max(1024.min(n.max(1)));
        std::thread::scope(|scope| {
            for (t, chunk) in out.chunks_mut(per * p).enumerate() {
                let f = &f;
                scope.spawn(move || f(t * per, chunk));
            }
        });
    }

    /// Takes a panel's storage out so that it can be written while others are read.
    fn take(&mut self, id: PanelId) -> Vec<f32> {
        std::mem::take(&mut self.storage[id])
    }

    fn put(&mut self, id: PanelId, data: Vec<f32>) {
        self.storage[id] = data;
    }
}

/// `out = α (B y − s y) + γ r + β out` on rows `first..` of a panel (the twin of
/// `cheb_step.wgsl`, same order of operations).
#[allow(clippy::too_many_arguments)]
pub fn cheb_step_rows(
    op: &DeviceOperator,
    p: usize,
    first: usize,
    y: &[f32],
    r: Option<&[f32]>,
    out: &mut [f32],
    coef: &[StepCoef],
    accumulate: bool,
) {
    let rows = out.len() / p;
    let mut acc = [0f32; super::MAX_PANEL];
    for li in 0..rows {
        let i = first + li;
        acc[..p].fill(0.0);
        let yi = &y[i * p..i * p + p];
        for e in op.row_ptr[i] as usize..op.row_ptr[i + 1] as usize {
            let w = op.weights[e];
            let j = op.cols[e] as usize;
            let yj = &y[j * p..j * p + p];
            for c in 0..p {
                acc[c] += w * (yi[c] - yj[c]);
            }
        }
        let im = op.inv_mass[i];
        let o = &mut out[li * p..li * p + p];
        for c in 0..p {
            let [alpha, s, gamma, beta] = coef[c];
            let mut v = alpha * (acc[c] * im - s * yi[c]);
            if let Some(r) = r {
                v += gamma * r[i * p + c];
            }
            if accumulate {
                v += beta * o[c];
            }
            o[c] = v;
        }
    }
}

impl BlockDevice for CpuDevice {
    fn n(&self) -> usize {
        self.op.n
    }

    fn panel_width(&self) -> usize {
        self.p
    }

    fn alloc_panel(&mut self) -> Result<PanelId> {
        self.storage.push(vec![0.0; self.op.n * self.p]);
        Ok(self.storage.len() - 1)
    }

    fn fill_random(&mut self, out: PanelId, seed: u32, first_col: u32) {
        let p = self.p;
        let mut data = self.take(out);
        self.par_rows(&mut data, |first, rows| {
            for (t, v) in rows.iter_mut().enumerate() {
                let (i, c) = (first + t / p, t % p);
                *v = random_value(seed, first_col + c as u32, i as u32);
            }
        });
        self.put(out, data);
    }

    fn cheb_step(
        &mut self,
        y: PanelId,
        r: Option<PanelId>,
        out: PanelId,
        coef: &[StepCoef],
        accumulate: bool,
    ) {
        let mut data = self.take(out);
        let (op, p) = (&self.op, self.p);
        let (yv, rv) = (self.panel(y), r.map(|r| self.panel(r)));
        self.par_rows(&mut data, |first, rows| {
            cheb_step_rows(op, p, first, yv, rv, rows, coef, accumulate)
        });
        self.put(out, data);
    }

    fn combine(&mut self, out: PanelId, x: PanelId, c: &[f32], beta: Option<f32>) {
        let mut data = self.take(out);
        let p = self.p;
        let xv = self.panel(x);
        self.par_rows(&mut data, |first, rows| {
            for (li, o) in rows.chunks_mut(p).enumerate() {
                let xi = &xv[(first + li) * p..(first + li) * p + p];
                for (oc, ov) in o.iter_mut().enumerate() {
                    let mut acc = 0f32;
                    for (ci, xval) in xi.iter().enumerate() {
                        acc += xval * c[ci * p + oc];
                    }
                    if let Some(b) = beta {
                        acc += b * *ov;
                    }
                    *ov = acc;
                }
            }
        });
        self.put(out, data);
    }

    fn gram(&mut self, x: PanelId, y: PanelId, mass: bool, slot: usize) {
        let p = self.p;
        let (xv, yv) = (self.panel(x), self.panel(y));
        let m = &self.op.mass;
        let g = par_sum(self.op.n, self.threads, p * p, |rows, acc| {
            for i in rows {
                let d = if mass { m[i] as f64 } else { 1.0 };
                for a in 0..p {
                    let xa = d * xv[i * p + a] as f64;
                    for b in 0..p {
                        acc[a * p + b] += xa * yv[i * p + b] as f64;
                    }
                }
            }
        });
        self.ensure_results(slot + p * p);
        for (t, v) in g.into_iter().enumerate() {
            self.results[slot + t] = v as f32;
        }
    }

    fn column_norms(&mut self, a: PanelId, b: PanelId, slot: usize) {
        let p = self.p;
        let (av, bv) = (self.panel(a), self.panel(b));
        let m = &self.op.mass;
        let s = par_sum(self.op.n, self.threads, 2 * p, |rows, acc| {
            for i in rows {
                let mi = m[i] as f64;
                for c in 0..p {
                    let va = mi * av[i * p + c] as f64;
                    let vb = mi * bv[i * p + c] as f64;
                    acc[c] += va * va;
                    acc[p + c] += vb * vb;
                }
            }
        });
        self.ensure_results(slot + 2 * p);
        for (t, v) in s.into_iter().enumerate() {
            self.results[slot + t] = v as f32;
        }
    }

    fn results(&mut self, len: usize) -> Result<Vec<f32>> {
        self.ensure_results(len);
        Ok(self.results[..len].to_vec())
    }

    fn download(&mut self, panel: PanelId) -> Result<Vec<f32>> {
        Ok(self.panel(panel).to_vec())
    }

    fn upload(&mut self, panel: PanelId, data: &[f32]) -> Result<()> {
        self.storage[panel].copy_from_slice(data);
        Ok(())
    }

    fn adapter(&self) -> AdapterInfo {
        AdapterInfo {
            name: format!("CPU twin kernels, {} threads", self.threads),
            backend: "cpu".into(),
            driver: "adf".into(),
            device_type: "cpu".into(),
        }
    }

    fn memory_bytes(&self) -> u64 {
        (self.storage.iter().map(|s| s.len()).sum::<usize>() * 4) as u64
    }
}

/// Σ over rows of `f`'s per-row contributions into an f64 accumulator of `len`, rows split
/// over threads, partial sums added in f64.
fn par_sum(
    n: usize,
    threads: usize,
    len: usize,
    f: impl Fn(std::ops::Range<usize>, &mut [f64]) + Sync,
) -> Vec<f64> {
    let per = n.div_ceil(threads.max(1)).max(1);
    let parts: Vec<Vec<f64>> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..n)
            .step_by(per)
            .map(|start| {
                let f = &f;
                scope.spawn(move || {
                    let mut acc = vec![0.0; len];
                    f(start..(start + per).min(n), &mut acc);
                    acc
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let mut total = vec![0.0; len];
    for part in parts {
        for (t, v) in part.into_iter().enumerate() {
            total[t] += v;
        }
    }
    total
}
