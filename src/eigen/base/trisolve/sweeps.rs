//! The two sweeps of a block solve, `y ← L⁻¹y` and `y ← L⁻ᵀy`, on rows of `W` interleaved
//! right-hand sides: column by column, and a supernode's columns by chunks.

use super::ColumnFactor;
use std::ops::Range;

/// The most columns of a supernode the sweeps take at once: Q rows of 8 solved values
/// and the row being updated stay in registers (AVX2's 16).
const CHUNK: usize = 4;

impl ColumnFactor {
    /// Column `j + 1` shares column j's rows without the first, which is `j + 1` itself:
    /// the two are neighbours in a supernode, and a chunk of such columns updates the rows
    /// below them in one pass ([`Self::forward_chunk`], [`Self::backward_chunk`]).
    #[inline(always)]
    pub(super) fn continues(&self, j: usize) -> bool {
        self.row_start[j + 1] == self.row_start[j] + 1
            && self.col_ptr[j + 1] - self.col_ptr[j]
                == self.col_ptr[j + 2] - self.col_ptr[j + 1] + 1
            && self.rows[self.row_start[j]] as usize == j + 1
    }

    /// `y ← L⁻¹y` on the columns `cols` (without `D⁻¹`), column-oriented: each solved row
    /// is scattered into the rows below it, by chunks of up to [`CHUNK`] columns of a
    /// supernode, so each row below is read and written once per chunk rather than once
    /// per column (a row of 8 values is a cache line; loading and storing it, not the
    /// multiply-adds, is what a column at a time waited on). `own` holds the rows of
    /// `cols` (and below them, up to the top), `top` the top's rows.
    #[inline(always)]
    pub(super) fn forward<const W: usize, const FUSED: bool>(
        &self,
        own: &mut [[f64; W]],
        cols: Range<usize>,
        top: &mut [[f64; W]],
    ) {
        let mut j = cols.start;
        while j < cols.end {
            let mut q = 1;
            while q < CHUNK && j + q < cols.end && self.continues(j + q - 1) {
                q += 1;
            }
            match q {
                1 => self.forward_chunk::<W, FUSED, 1>(own, j, cols.start, top),
                2 => self.forward_chunk::<W, FUSED, 2>(own, j, cols.start, top),
                3 => self.forward_chunk::<W, FUSED, 3>(own, j, cols.start, top),
                _ => self.forward_chunk::<W, FUSED, 4>(own, j, cols.start, top),
            }
            j += q;
        }
    }

    /// The rows below the chunk of columns `j0..j0 + Q` (its last column's), those before
    /// the top and the top's, and each column's entries in them (column c's start
    /// Q − 1 − c entries into it, after the chunk's own rows).
    #[inline(always)]
    fn chunk_below<const Q: usize>(&self, j0: usize) -> (&[u32], &[u32], [&[f64]; Q]) {
        let last = j0 + Q - 1;
        let (lo, mid, hi) = (
            self.col_ptr[last],
            self.top_from[last],
            self.col_ptr[last + 1],
        );
        let (own_rows, top_rows) = self.rows_of(last).split_at(mid - lo);
        let values = std::array::from_fn(|c| {
            let start = self.col_ptr[j0 + c] + Q - 1 - c;
            &self.vals[start..start + hi - lo]
        });
        (own_rows, top_rows, values)
    }

    /// `y ← y / L_jj` for a Cholesky factor (an `LDLᵀ` factor's L has a unit diagonal).
    #[inline(always)]
    fn divide_by_diagonal<const W: usize>(&self, j: usize, y: &mut [f64; W]) {
        if !self.unit {
            let d = 1.0 / self.diag[j];
            y.iter_mut().for_each(|v| *v *= d);
        }
    }

    /// [`Self::forward`] on the Q columns `j0..j0 + Q` of one supernode: their triangle,
    /// then the rows below them all (those of the last column), each row once.
    #[inline(always)]
    fn forward_chunk<const W: usize, const FUSED: bool, const Q: usize>(
        &self,
        own: &mut [[f64; W]],
        j0: usize,
        own_start: usize,
        top: &mut [[f64; W]],
    ) {
        let top_start = self.top_start();
        let mut solved = [[0.0f64; W]; Q];
        for (c, slot) in solved.iter_mut().enumerate() {
            let j = j0 + c;
            let mut yj = own[j - own_start];
            self.divide_by_diagonal(j, &mut yj);
            own[j - own_start] = yj;
            *slot = yj;
            // Column j's first rows are the chunk's next columns.
            let lo = self.col_ptr[j];
            for (e, &l) in self.vals[lo..lo + Q - 1 - c].iter().enumerate() {
                let yi = &mut own[j + 1 + e - own_start];
                for w in 0..W {
                    yi[w] = fnmadd::<FUSED>(l, yj[w], yi[w]);
                }
            }
        }
        let (own_rows, top_rows, values) = self.chunk_below::<Q>(j0);
        let skip = own_rows.len();
        scatter_rows::<W, FUSED, Q>(own_rows, &values, 0, &solved, own, own_start);
        scatter_rows::<W, FUSED, Q>(top_rows, &values, skip, &solved, top, top_start);
    }

    /// `y ← L⁻ᵀy` on the columns `cols`, row-oriented on Lᵀ: each row gathers the solved rows
    /// below it, from `own` (the rows of `cols` and below, up to the top) and `top`; the
    /// columns of a supernode by chunks, as in [`Self::forward`].
    #[inline(always)]
    pub(super) fn backward<const W: usize, const FUSED: bool>(
        &self,
        own: &mut [[f64; W]],
        cols: Range<usize>,
        top: &[[f64; W]],
    ) {
        let mut end = cols.end;
        while end > cols.start {
            let mut q = 1;
            while q < CHUNK && end - q > cols.start && self.continues(end - q - 1) {
                q += 1;
            }
            let j0 = end - q;
            match q {
                1 => self.backward_column::<W, FUSED>(own, j0, cols.start, top),
                2 => self.backward_chunk::<W, FUSED, 2>(own, j0, cols.start, top),
                3 => self.backward_chunk::<W, FUSED, 3>(own, j0, cols.start, top),
                _ => self.backward_chunk::<W, FUSED, 4>(own, j0, cols.start, top),
            }
            end = j0;
        }
    }

    /// [`Self::backward`] on one column j.
    #[inline(always)]
    fn backward_column<const W: usize, const FUSED: bool>(
        &self,
        own: &mut [[f64; W]],
        j: usize,
        own_start: usize,
        top: &[[f64; W]],
    ) {
        let top_start = self.top_start();
        // Two partial sums: one chain of dependent multiply-adds would wait on each one's
        // latency.
        let (mut s, mut t) = (own[j - own_start], [0.0f64; W]);
        let (lo, mid, hi) = (self.col_ptr[j], self.top_from[j], self.col_ptr[j + 1]);
        let (own_rows, top_rows) = self.rows_of(j).split_at(mid - lo);
        gather::<W, FUSED>(
            own_rows,
            &self.vals[lo..mid],
            own,
            own_start,
            &mut s,
            &mut t,
        );
        gather::<W, FUSED>(
            top_rows,
            &self.vals[mid..hi],
            top,
            top_start,
            &mut s,
            &mut t,
        );
        for c in 0..W {
            s[c] += t[c];
        }
        self.divide_by_diagonal(j, &mut s);
        own[j - own_start] = s;
    }

    /// [`Self::backward`] on the Q columns `j0..j0 + Q` of one supernode: the sums over the
    /// rows below them all (those of the last column) at once, each row read once, then
    /// their triangle, last column first.
    #[inline(always)]
    fn backward_chunk<const W: usize, const FUSED: bool, const Q: usize>(
        &self,
        own: &mut [[f64; W]],
        j0: usize,
        own_start: usize,
        top: &[[f64; W]],
    ) {
        let top_start = self.top_start();
        let (own_rows, top_rows, values) = self.chunk_below::<Q>(j0);
        let mut sums = [[0.0f64; W]; Q];
        let skip = own_rows.len();
        gather_rows::<W, FUSED, Q>(own_rows, &values, 0, own, own_start, &mut sums);
        gather_rows::<W, FUSED, Q>(top_rows, &values, skip, top, top_start, &mut sums);
        for c in (0..Q).rev() {
            let j = j0 + c;
            let mut s = own[j - own_start];
            for w in 0..W {
                s[w] += sums[c][w];
            }
            // Column j's first rows are the chunk's next columns, solved already.
            let lo = self.col_ptr[j];
            for (e, &l) in self.vals[lo..lo + Q - 1 - c].iter().enumerate() {
                let yi = own[j + 1 + e - own_start];
                for w in 0..W {
                    s[w] = fnmadd::<FUSED>(l, yi[w], s[w]);
                }
            }
            self.divide_by_diagonal(j, &mut s);
            own[j - own_start] = s;
        }
    }
}

/// `y[row − offset] −= Σ_c values[c][skip + p]·solved[c]` for every row (p its place in
/// `rows`): a chunk's update of the rows below it (no closure: one would be compiled
/// without the caller's SIMD features, and its fused multiply-adds would call libm).
#[inline(always)]
fn scatter_rows<const W: usize, const FUSED: bool, const Q: usize>(
    rows: &[u32],
    values: &[&[f64]; Q],
    skip: usize,
    solved: &[[f64; W]; Q],
    y: &mut [[f64; W]],
    offset: usize,
) {
    let values: [&[f64]; Q] = std::array::from_fn(|c| &values[c][skip..skip + rows.len()]);
    for (p, &i) in rows.iter().enumerate() {
        let yi = &mut y[i as usize - offset];
        let mut acc = *yi;
        for c in 0..Q {
            let l = values[c][p];
            for w in 0..W {
                acc[w] = fnmadd::<FUSED>(l, solved[c][w], acc[w]);
            }
        }
        *yi = acc;
    }
}

/// `sums[c] −= Σ_p values[c][skip + p]·y[rows[p] − offset]`: a chunk's sums over the rows
/// below it, each row read once for all its columns.
#[inline(always)]
fn gather_rows<const W: usize, const FUSED: bool, const Q: usize>(
    rows: &[u32],
    values: &[&[f64]; Q],
    skip: usize,
    y: &[[f64; W]],
    offset: usize,
    sums: &mut [[f64; W]; Q],
) {
    let values: [&[f64]; Q] = std::array::from_fn(|c| &values[c][skip..skip + rows.len()]);
    let mut acc = *sums;
    for (p, &i) in rows.iter().enumerate() {
        let yr = &y[i as usize - offset];
        for c in 0..Q {
            let l = values[c][p];
            for w in 0..W {
                acc[c][w] = fnmadd::<FUSED>(l, yr[w], acc[c][w]);
            }
        }
    }
    *sums = acc;
}

/// `s, t −= Σ l·y[row − offset]` over the entries, alternating between the two sums.
#[inline(always)]
fn gather<const W: usize, const FUSED: bool>(
    rows: &[u32],
    vals: &[f64],
    y: &[[f64; W]],
    offset: usize,
    s: &mut [f64; W],
    t: &mut [f64; W],
) {
    let pairs = rows.len() / 2;
    for q in 0..pairs {
        let (ya, yb) = (
            &y[rows[2 * q] as usize - offset],
            &y[rows[2 * q + 1] as usize - offset],
        );
        let (la, lb) = (vals[2 * q], vals[2 * q + 1]);
        for c in 0..W {
            s[c] = fnmadd::<FUSED>(la, ya[c], s[c]);
            t[c] = fnmadd::<FUSED>(lb, yb[c], t[c]);
        }
    }
    if rows.len() % 2 == 1 {
        let (yi, l) = (
            &y[rows[rows.len() - 1] as usize - offset],
            vals[rows.len() - 1],
        );
        for c in 0..W {
            s[c] = fnmadd::<FUSED>(l, yi[c], s[c]);
        }
    }
}

/// Fused multiply-adds where the target has them in hardware (aarch64 does); a baseline
/// x86-64 build would call libm's software fma instead.
pub(super) const HARDWARE_FMA: bool = !cfg!(target_arch = "x86_64");

/// `c − a·b`, fused where `FUSED`.
#[inline(always)]
fn fnmadd<const FUSED: bool>(a: f64, b: f64, c: f64) -> f64 {
    if FUSED { (-a).mul_add(b, c) } else { c - a * b }
}
