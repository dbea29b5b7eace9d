//! Block triangular solves with a sparse Cholesky (`LLᵀ`) or `LDLᵀ` factor, the kernel of
//! every shift-invert application.
//!
//! faer factorises (supernodal, fill-reducing ordering); its solve then works supernode by
//! supernode with small dense products, which on mesh Laplacians (supernodes of a few
//! columns) spends most of its time planning and copying: 0.4 ms per right-hand side on a
//! 14k-vertex mesh. Here the factor is rewritten once, in faer's own memory, into
//! compressed columns whose row lists the columns of a supernode share, and the right-hand
//! sides are interleaved by rows (`W` values per row, one SIMD register for
//! `W = 8`), so each factor entry costs one fused multiply-add on a whole row of the block:
//! the solve streams the factor once per sweep, at memory speed.
//!
//! A block too narrow to give every thread 8 columns of its own (a filtered solve's blocks
//! of 8 on small meshes) is instead split along the elimination tree: the columns are
//! renumbered so that disjoint subtrees, one per thread, come first and the tree's top (the
//! ancestors of them all) last. Subtrees never touch each other's rows, so each thread
//! sweeps its subtree with all 8 columns; only the top is swept by one thread.

mod sweeps;

use super::machine::{split_columns, split_rows};
use crate::simd::{Simd, detected as simd};
use faer::MatMut;
use faer::prelude::*;
use faer::sparse::linalg::cholesky::{SymbolicCholesky, SymbolicCholeskyRaw};
use std::collections::BinaryHeap;
use std::ops::Range;
use std::sync::Mutex;
use sweeps::HARDWARE_FMA;

/// A sweep `$kernel` (generic over the width `W` and fused multiply-adds) behind `$name`,
/// which runs the variant compiled for the widest SIMD the CPU has ([`simd`]).
macro_rules! simd_dispatched {
    ($(#[$doc:meta])* $name:ident => $kernel:ident, $avx512:ident, $avx2:ident, top: $top:ty) => {
        $(#[$doc])*
        fn $name<const W: usize>(&self, own: &mut [[f64; W]], cols: Range<usize>, top: $top) {
            #[cfg(target_arch = "x86_64")]
            {
                if simd() == Simd::Avx512 {
                    // SAFETY: the CPU has AVX-512F and FMA (checked by `simd`).
                    unsafe { self.$avx512(own, cols, top) };
                    return;
                }
                if simd() == Simd::Avx2 {
                    // SAFETY: the CPU has AVX2 and FMA (checked by `simd`).
                    unsafe { self.$avx2(own, cols, top) };
                    return;
                }
            }
            self.$kernel::<W, HARDWARE_FMA>(own, cols, top);
        }

        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx512f,fma")]
        fn $avx512<const W: usize>(&self, own: &mut [[f64; W]], cols: Range<usize>, top: $top) {
            self.$kernel::<W, true>(own, cols, top);
        }

        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2,fma")]
        fn $avx2<const W: usize>(&self, own: &mut [[f64; W]], cols: Range<usize>, top: $top) {
            self.$kernel::<W, true>(own, cols, top);
        }
    };
}

/// A triangular factor in compressed columns (strictly lower part) with its diagonal.
pub(crate) struct ColumnFactor {
    /// `fwd[i]`: the original row of permuted row i (the fill-reducing ordering, then the
    /// subtree renumbering).
    fwd: Vec<u32>,
    /// `inv[fwd[i]] = i`.
    inv: Vec<u32>,
    col_ptr: Vec<usize>,
    /// Column j's entries in rows of the top are `top_from[j]..col_ptr[j + 1]` (its entries
    /// are sorted by row); for a column of the top itself, `col_ptr[j + 1]`.
    top_from: Vec<usize>,
    /// The rows of every column, shared: column j's are `rows[row_start[j]..]`, as many as
    /// its entries. The columns of a supernode share one list (each the one before without
    /// its first row), so the rows cost a few percent of the factor's memory instead of half
    /// of it again.
    rows: Vec<u32>,
    row_start: Vec<usize>,
    vals: Vec<f64>,
    /// `L_jj` for a Cholesky factor, the pivots `D_j` for `LDLᵀ` (whose L has a unit diagonal).
    diag: Vec<f64>,
    unit: bool,
    /// Column ranges `bounds[t]..bounds[t + 1]` of the independent subtrees; the top is
    /// `bounds.last()..n`. One range (`[0, n]`) where the tree was not split.
    bounds: Vec<usize>,
    /// Interleaved right-hand-side buffers, kept between solves: a fresh one per solve of a
    /// 14k-vertex mesh cost a page fault per 4 KiB and an unmap (most of the 10% of a
    /// filtered solve's time spent in the kernel).
    scratch: Mutex<Vec<Vec<f64>>>,
}

/// No parent in the elimination tree, or no subtree (the top).
const NONE: u32 = u32::MAX;

/// The tree is split only where that promises at least this speed-up of a sweep over the
/// single-thread one (by the entries each thread sweeps).
const MIN_SPLIT_GAIN: f64 = 1.3;

/// The diagonal of a factor in faer's layout (the pivots D of an `LDLᵀ`), in the factor's
/// column order, without the rest of [`ColumnFactor::new`]'s copy.
pub(crate) fn factor_diagonal(symbolic: &SymbolicCholesky<usize>, values: &[f64]) -> Vec<f64> {
    match symbolic.raw() {
        SymbolicCholeskyRaw::Simplicial(s) => {
            let cp = s.col_ptr();
            (0..symbolic.nrows()).map(|j| values[cp[j]]).collect()
        }
        SymbolicCholeskyRaw::Supernodal(s) => {
            let (begin, end, val_ptr) =
                (s.supernode_begin(), s.supernode_end(), s.col_ptr_for_val());
            let mut diag = Vec::with_capacity(symbolic.nrows());
            for q in 0..s.n_supernodes() {
                let cols = end[q] - begin[q];
                let height = cols + s.supernode(q).pattern().len();
                for j in 0..cols {
                    diag.push(values[val_ptr[q] + j * height + j]);
                }
            }
            diag
        }
    }
}

/// The rows of a factor's columns, each column's a slice of one shared list
/// ([`ColumnFactor::rows_of`]).
struct SharedRows {
    rows: Vec<u32>,
    row_start: Vec<usize>,
    /// The last column's number of rows.
    last_len: usize,
}

impl SharedRows {
    fn with_columns(n: usize) -> Self {
        SharedRows {
            rows: Vec::new(),
            row_start: Vec::with_capacity(n),
            last_len: 0,
        }
    }

    /// A column with rows of its own.
    fn push_column(&mut self, rows: impl Iterator<Item = u32>) {
        let start = self.rows.len();
        self.row_start.push(start);
        self.rows.extend(rows);
        self.last_len = self.rows.len() - start;
    }

    /// A column with `rows`, sharing the previous column's list where they are that list
    /// without its first row (the next column of a supernode, in any numbering).
    fn push_or_share(&mut self, rows: &[u32]) {
        if let Some(&prev) = self.row_start.last()
            && self.last_len == rows.len() + 1
            && &self.rows[prev + 1..prev + self.last_len] == rows
        {
            self.row_start.push(prev + 1);
            self.last_len = rows.len();
            return;
        }
        self.push_column(rows.iter().copied());
    }

    /// Appends a list of rows for columns to share; returns where it starts.
    fn push_supernode(&mut self, rows: impl Iterator<Item = u32>) -> usize {
        let first = self.rows.len();
        self.rows.extend(rows);
        first
    }

    /// A column of `len` rows starting at `start` of the list.
    fn share_column(&mut self, start: usize, len: usize) {
        self.row_start.push(start);
        self.last_len = len;
    }

    fn finish(mut self) -> (Vec<u32>, Vec<usize>) {
        self.rows.shrink_to_fit();
        (self.rows, self.row_start)
    }
}

impl ColumnFactor {
    /// faer's factor (`values` of `symbolic`; `unit`: an `LDLᵀ` factor) in compressed
    /// columns, made in `values`' own memory: each column's entries move down over the
    /// entries dropped before them (the diagonal and a supernode's upper triangle), so no
    /// second copy of the factor exists at any time (10.5M vertices: 7.6 GB saved at the
    /// peak). See [`Self::split_for`] for the solves of narrow blocks.
    pub(crate) fn new(symbolic: &SymbolicCholesky<usize>, values: Vec<f64>, unit: bool) -> Self {
        let n = symbolic.nrows();
        let fwd: Vec<u32> = match symbolic.perm() {
            Some(p) => p.arrays().0.iter().map(|&i| i as u32).collect(),
            None => (0..n as u32).collect(),
        };
        let mut vals = values;
        let mut col_ptr = Vec::with_capacity(n + 1);
        let mut rows = SharedRows::with_columns(n);
        let mut diag = Vec::with_capacity(n);
        col_ptr.push(0);
        // The next entry written; never past the next one read.
        let mut w = 0;
        match symbolic.raw() {
            SymbolicCholeskyRaw::Simplicial(s) => {
                // Each column starts with its diagonal entry.
                let (cp, ri) = (s.col_ptr(), s.row_idx());
                for j in 0..n {
                    diag.push(vals[cp[j]]);
                    rows.push_column(ri[cp[j] + 1..cp[j + 1]].iter().map(|&r| r as u32));
                    for p in cp[j] + 1..cp[j + 1] {
                        vals[w] = vals[p];
                        w += 1;
                    }
                    col_ptr.push(w);
                }
            }
            SymbolicCholeskyRaw::Supernodal(s) => {
                // A supernode is a dense column-major block: its own columns' rows first
                // (lower triangle valid), then the rows of its pattern. Its column j's rows
                // are the supernode's rows after j's own: one list serves them all.
                let (begin, end, val_ptr) =
                    (s.supernode_begin(), s.supernode_end(), s.col_ptr_for_val());
                for q in 0..s.n_supernodes() {
                    let cols = end[q] - begin[q];
                    let pattern = s.supernode(q).pattern();
                    let height = cols + pattern.len();
                    let first = rows.push_supernode(
                        (begin[q]..end[q])
                            .map(|r| r as u32)
                            .chain(pattern.iter().map(|&r| r as u32)),
                    );
                    for j in 0..cols {
                        let col = val_ptr[q] + j * height;
                        diag.push(vals[col + j]);
                        rows.share_column(first + j + 1, height - j - 1);
                        for p in col + j + 1..col + height {
                            vals[w] = vals[p];
                            w += 1;
                        }
                        col_ptr.push(w);
                    }
                }
            }
        }
        vals.truncate(w);
        // Large blocks are mapped (M_MMAP_THRESHOLD): the shrink is an mremap, not a copy.
        vals.shrink_to_fit();
        let (rows, row_start) = rows.finish();
        ColumnFactor {
            inv: inverse(&fwd),
            fwd,
            top_from: col_ptr[1..].to_vec(),
            col_ptr,
            rows,
            row_start,
            vals,
            diag,
            unit,
            bounds: vec![0, n],
            scratch: Mutex::new(Vec::new()),
        }
    }

    /// Column j's rows (sorted; shared with the columns it shares them with).
    #[inline(always)]
    fn rows_of(&self, j: usize) -> &[u32] {
        let s = self.row_start[j];
        &self.rows[s..s + self.col_ptr[j + 1] - self.col_ptr[j]]
    }

    /// The factor with its tree split into subtrees for `threads` threads where that pays
    /// (1: not split). The split makes a renumbered copy of the factor (for a moment both
    /// exist; 7.5 ms on PSB 161's 0.5 M entries, 0.14 s on a 13 M-entry factor), so only
    /// solvers whose blocks are too narrow for a group of 8 columns per thread ask for it,
    /// and only where the copy fits beside the factor ([`super::machine::plan_band_memory`]).
    pub(crate) fn split_for(self, threads: usize) -> Self {
        match self.subtree_split(threads) {
            Some(bin) => self.renumbered(&bin, threads),
            None => self,
        }
    }

    /// The elimination tree's parents: a column's first off-diagonal row.
    fn parents(&self) -> Vec<u32> {
        (0..self.nrows())
            .map(|j| self.rows_of(j).iter().copied().min().unwrap_or(NONE))
            .collect()
    }

    /// Each column's subtree (0..threads) or [`NONE`] for the top, where splitting the tree
    /// over `threads` threads promises [`MIN_SPLIT_GAIN`].
    ///
    /// The top grows from the roots down, always by the heaviest remaining subtree (its root
    /// joins the top, its children become subtrees), and the subtrees are dealt to the
    /// threads heaviest first (LPT). The split kept is the one whose estimated sweep — the
    /// top's entries plus the heaviest thread's — is least.
    fn subtree_split(&self, threads: usize) -> Option<Vec<u32>> {
        let n = self.nrows();
        if threads < 2 || n < 2 {
            return None;
        }
        let parent = self.parents();
        let cost: Vec<u64> = (0..n)
            .map(|j| (self.col_ptr[j + 1] - self.col_ptr[j] + 1) as u64)
            .collect();
        // Subtree weights (a parent's index exceeds its children's) and child lists.
        let mut weight = cost.clone();
        let mut child_count = vec![0usize; n + 1];
        for j in 0..n {
            if parent[j] != NONE {
                weight[parent[j] as usize] += weight[j];
                child_count[parent[j] as usize] += 1;
            }
        }
        let mut child_ptr = vec![0usize; n + 1];
        for j in 0..n {
            child_ptr[j + 1] = child_ptr[j] + child_count[j];
        }
        let mut fill = child_ptr.clone();
        let mut children = vec![0u32; child_ptr[n]];
        for (j, &p) in parent.iter().enumerate() {
            if p != NONE {
                children[fill[p as usize]] = j as u32;
                fill[p as usize] += 1;
            }
        }
        let total: u64 = cost.iter().sum();
        let mut heap: BinaryHeap<(u64, u32)> = (0..n)
            .filter(|&j| parent[j] == NONE)
            .map(|j| (weight[j], j as u32))
            .collect();
        let mut top_work = 0u64;
        let mut expanded: Vec<u32> = Vec::new();
        let (mut best, mut best_len) = (total, 0usize);
        // Bounded: the top of a mesh's tree is a few separators (hundreds of columns).
        for _ in 0..n.min(1 << 16) {
            // Every later split costs at least the top plus an even share of the rest.
            if top_work + (total - top_work).div_ceil(threads as u64) >= best {
                break;
            }
            let estimate = top_work + lpt(&heap, threads).0;
            if estimate < best {
                (best, best_len) = (estimate, expanded.len());
            }
            let Some((_, j)) = heap.pop() else { break };
            top_work += cost[j as usize];
            expanded.push(j);
            let j = j as usize;
            for &c in &children[child_ptr[j]..child_ptr[j + 1]] {
                heap.push((weight[c as usize], c));
            }
        }
        if (total as f64) < MIN_SPLIT_GAIN * best as f64 {
            return None;
        }
        // The kept split: the top is the first `best_len` expanded columns.
        let mut bin = vec![NONE; n];
        let mut in_top = vec![false; n];
        expanded[..best_len]
            .iter()
            .for_each(|&j| in_top[j as usize] = true);
        let roots: BinaryHeap<(u64, u32)> = (0..n)
            .filter(|&j| !in_top[j] && (parent[j] == NONE || in_top[parent[j] as usize]))
            .map(|j| (weight[j], j as u32))
            .collect();
        for (root, t) in lpt(&roots, threads).1 {
            bin[root as usize] = t;
        }
        for j in (0..n).rev() {
            if !in_top[j] && bin[j] == NONE {
                bin[j] = bin[parent[j] as usize];
            }
        }
        Some(bin)
    }

    /// The factor with its columns renumbered: subtree 0's, subtree 1's, …, then the top's
    /// (each in its old order, which keeps every column after its descendants, so the factor
    /// stays lower triangular), and its entries sorted by their new rows.
    fn renumbered(self, bin: &[u32], threads: usize) -> Self {
        let n = self.nrows();
        let mut old_of_new: Vec<u32> = Vec::with_capacity(n);
        let mut bounds = vec![0];
        for t in 0..threads as u32 {
            old_of_new.extend((0..n as u32).filter(|&j| bin[j as usize] == t));
            bounds.push(old_of_new.len());
        }
        old_of_new.extend((0..n as u32).filter(|&j| bin[j as usize] == NONE));
        let top_start = *bounds.last().expect("one bound at least");
        let mut new_of_old = vec![0u32; n];
        for (new, &old) in old_of_new.iter().enumerate() {
            new_of_old[old as usize] = new as u32;
        }
        let mut col_ptr = Vec::with_capacity(n + 1);
        let mut top_from = Vec::with_capacity(n);
        let mut rows = SharedRows::with_columns(n);
        let mut vals = Vec::with_capacity(self.vals.len());
        let mut column: Vec<u32> = Vec::new();
        col_ptr.push(0);
        for (new, &old) in old_of_new.iter().enumerate() {
            let (lo, hi) = (self.col_ptr[old as usize], self.col_ptr[old as usize + 1]);
            let entries = || {
                self.rows_of(old as usize)
                    .iter()
                    .zip(&self.vals[lo..hi])
                    .map(|(&r, &v)| (new_of_old[r as usize], v))
            };
            // The renumbering keeps the order within a subtree and within the top, so the
            // subtree's rows, then the top's, are the column sorted.
            let own = |e: &(u32, f64)| (e.0 as usize) < top_start;
            column.clear();
            for (r, v) in entries().filter(own) {
                column.push(r);
                vals.push(v);
            }
            // A column of the top sweeps all its rows (the top's) as its own.
            top_from.push(if new < top_start {
                vals.len()
            } else {
                col_ptr[new] + (hi - lo)
            });
            for (r, v) in entries().filter(|e| !own(e)) {
                column.push(r);
                vals.push(v);
            }
            debug_assert!(column.is_sorted());
            rows.push_or_share(&column);
            col_ptr.push(vals.len());
        }
        let (rows, row_start) = rows.finish();
        let fwd: Vec<u32> = old_of_new.iter().map(|&o| self.fwd[o as usize]).collect();
        ColumnFactor {
            inv: inverse(&fwd),
            fwd,
            col_ptr,
            top_from,
            rows,
            row_start,
            vals,
            diag: old_of_new.iter().map(|&o| self.diag[o as usize]).collect(),
            unit: self.unit,
            bounds,
            scratch: Mutex::new(Vec::new()),
        }
    }

    pub(crate) fn nrows(&self) -> usize {
        self.diag.len()
    }

    /// Entries of the factor (diagonal included).
    pub(crate) fn nnz(&self) -> usize {
        self.vals.len() + self.diag.len()
    }

    /// The pivots `D` (an `LDLᵀ` factor) or the diagonal of L (Cholesky).
    pub(crate) fn diagonal(&self) -> &[f64] {
        &self.diag
    }

    /// Subtrees swept concurrently (1: the tree was not split).
    pub(crate) fn subtrees(&self) -> usize {
        self.bounds.len() - 1
    }

    /// `x ← K⁻¹x` for every column of `x`: groups of at most 8 columns on `threads` threads
    /// (the factor is shared read-only), or, with fewer groups than threads and a split
    /// tree, each group swept by all the subtrees' threads at once.
    ///
    /// `ordered`: x's rows are in the factor's own order ([`Self::ordering`]), which spares
    /// the gather and scatter through the ordering (a third of an 8-column solve's time on
    /// a 14k-vertex mesh).
    pub(crate) fn solve_in_place(&self, x: MatMut<'_, f64>, threads: usize, ordered: bool) {
        let k = x.ncols();
        if k == 0 {
            return;
        }
        if k.div_ceil(8) < threads && threads >= 2 && self.subtrees() >= 2 {
            for (_, part) in split_columns(x, k.div_ceil(8)) {
                self.solve_group(part, true, ordered);
            }
            return;
        }
        let groups = k.div_ceil(8).max(threads.min(k)).min(k);
        let parts = split_columns(x, groups);
        let threads = threads.clamp(1, parts.len());
        if threads == 1 {
            for (_, part) in parts {
                self.solve_group(part, false, ordered);
            }
            return;
        }
        // Round-robin the groups over the threads.
        let mut per_thread: Vec<Vec<MatMut<'_, f64>>> = (0..threads).map(|_| Vec::new()).collect();
        for (g, (_, part)) in parts.into_iter().enumerate() {
            per_thread[g % threads].push(part);
        }
        super::team::for_each(per_thread, |group| {
            for part in group {
                self.solve_group(part, false, ordered);
            }
        });
    }

    /// One group of at most 8 columns, interleaved into a row-major buffer of a fixed width
    /// (`split`: swept subtree by subtree on threads of their own).
    fn solve_group(&self, x: MatMut<'_, f64>, split: bool, ordered: bool) {
        match x.ncols() {
            0 => {}
            1 => self.solve_width::<1>(x, split, ordered),
            2 => self.solve_width::<2>(x, split, ordered),
            3 | 4 => self.solve_width::<4>(x, split, ordered),
            _ => self.solve_width::<8>(x, split, ordered),
        }
    }

    /// `fwd[i]`: the row of a vector in the mesh's order that is row i in the factor's.
    pub(crate) fn ordering(&self) -> &[u32] {
        &self.fwd
    }

    /// A buffer of `len` values (`zeroed`, or holding whatever it held), from those kept by
    /// earlier solves where one is free.
    fn take_buffer(&self, len: usize, zeroed: bool) -> Vec<f64> {
        let mut buffer = self
            .scratch
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .pop()
            .unwrap_or_default();
        if zeroed {
            buffer.clear();
        }
        buffer.resize(len, 0.0);
        buffer
    }

    fn give_back_buffer(&self, buffer: Vec<f64>) {
        self.scratch
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .push(buffer);
    }

    fn solve_width<const W: usize>(&self, mut x: MatMut<'_, f64>, split: bool, ordered: bool) {
        let n = self.nrows();
        debug_assert!(x.ncols() <= W && x.nrows() == n);
        // Every lane is written by the gather, so the buffer needs no zeroing.
        let mut buffer = self.take_buffer(n * W, false);
        {
            let y: &mut [[f64; W]] = bytemuck::cast_slice_mut(&mut buffer[..]);
            let parts = if split { self.subtrees() } else { 1 };
            self.gather(x.rb(), y, parts, ordered);
            if split {
                self.sweeps_split(y);
            } else {
                let top_start = self.top_start();
                let (lower, top) = y.split_at_mut(top_start);
                self.forward_part(lower, 0..top_start, top);
                self.forward_part(top, top_start..n, &mut []);
                self.scale_unit(y);
                let (lower, top) = y.split_at_mut(top_start);
                self.backward_part(top, top_start..n, &[]);
                self.backward_part(lower, 0..top_start, top);
            }
            self.scatter(y, x.rb_mut(), parts, ordered);
        }
        self.give_back_buffer(buffer);
    }

    /// `y[i] ← x[fwd[i], ..]` (`x[i, ..]` where `ordered`; lanes past x's columns zeroed),
    /// rows in `parts` pieces on the team: one pass over the rows, reading all of a row's
    /// columns at once.
    fn gather<const W: usize>(
        &self,
        x: MatRef<'_, f64>,
        y: &mut [[f64; W]],
        parts: usize,
        ordered: bool,
    ) {
        let k = x.ncols();
        let per = y.len().div_ceil(parts.max(1)).max(1);
        let pieces: Vec<_> = y.chunks_mut(per).enumerate().collect();
        let columns: Vec<ColRef<'_, f64>> = (0..k).map(|c| x.col(c)).collect();
        let slices: Option<Vec<&[f64]>> = columns
            .iter()
            .map(|c| c.try_as_col_major().map(|c| c.as_slice()))
            .collect();
        super::team::for_each(pieces, |(piece, y)| {
            let r0 = piece * per;
            for (i, yi) in y.iter_mut().enumerate() {
                let f = if ordered {
                    r0 + i
                } else {
                    self.fwd[r0 + i] as usize
                };
                *yi = [0.0; W];
                match &slices {
                    Some(cols) => cols.iter().zip(yi.iter_mut()).for_each(|(c, v)| *v = c[f]),
                    None => columns
                        .iter()
                        .zip(yi.iter_mut())
                        .for_each(|(c, v)| *v = c[f]),
                }
            }
        });
    }

    /// `x[r, ..] ← y[inv[r]]` (`y[r]` where `ordered`), x's rows in `parts` pieces on the
    /// team (each writes its own).
    fn scatter<const W: usize>(
        &self,
        y: &[[f64; W]],
        x: MatMut<'_, f64>,
        parts: usize,
        ordered: bool,
    ) {
        let k = x.ncols();
        let pieces = split_rows(x, parts.max(1));
        super::team::for_each(pieces, |(r0, mut piece)| {
            let rows = piece.nrows();
            let inv = &self.inv[r0..r0 + rows];
            (0..k).for_each(|c| {
                let mut col = piece.rb_mut().col_mut(c);
                if ordered {
                    for (r, yi) in y[r0..r0 + rows].iter().enumerate() {
                        col[r] = yi[c];
                    }
                    return;
                }
                match col.rb_mut().try_as_col_major_mut() {
                    Some(col) => {
                        for (v, &i) in col.as_slice_mut().iter_mut().zip(inv) {
                            *v = y[i as usize][c];
                        }
                    }
                    None => {
                        for (r, &i) in inv.iter().enumerate() {
                            col[r] = y[i as usize][c];
                        }
                    }
                }
            });
        });
    }

    /// Both sweeps with each subtree on a thread of its own: forward, the subtrees scatter
    /// into private copies of the top's rows (summed after), then the top; backward, the
    /// top first, then the subtrees, which only read the top's rows.
    fn sweeps_split<const W: usize>(&self, y: &mut [[f64; W]]) {
        let n = self.nrows();
        let top_start = self.top_start();
        let mut privates: Vec<Vec<f64>> = (1..self.subtrees())
            .map(|_| self.take_buffer((n - top_start) * W, true))
            .collect();
        {
            let (lower, top) = y.split_at_mut(top_start);
            // The first subtree scatters straight into the top's rows, the others into
            // private copies.
            let mut targets: Vec<&mut [[f64; W]]> = vec![top];
            targets.extend(
                privates
                    .iter_mut()
                    .map(|p| bytemuck::cast_slice_mut(&mut p[..])),
            );
            let work: Vec<_> = self
                .subtree_pieces(lower)
                .into_iter()
                .zip(targets)
                .collect();
            super::team::for_each(work, |((piece, cols), target)| {
                self.forward_part(piece, cols, target)
            });
        }
        let top = &mut y[top_start..];
        for private in &privates {
            let private: &[[f64; W]] = bytemuck::cast_slice(&private[..]);
            for (yi, pi) in top.iter_mut().zip(private) {
                for c in 0..W {
                    yi[c] += pi[c];
                }
            }
        }
        for private in privates {
            self.give_back_buffer(private);
        }
        self.forward_part(top, top_start..n, &mut []);
        self.scale_unit(y);
        let (lower, top) = y.split_at_mut(top_start);
        self.backward_part(top, top_start..n, &[]);
        let top = &*top;
        super::team::for_each(self.subtree_pieces(lower), |(piece, cols)| {
            self.backward_part(piece, cols, top)
        });
    }

    /// The subtrees' rows of `lower` (the rows before the top), with their columns.
    fn subtree_pieces<'y, const W: usize>(
        &self,
        lower: &'y mut [[f64; W]],
    ) -> Vec<(&'y mut [[f64; W]], Range<usize>)> {
        let mut rest = lower;
        let mut pieces = Vec::with_capacity(self.subtrees());
        for t in 0..self.subtrees() {
            let cols = self.bounds[t]..self.bounds[t + 1];
            let (piece, tail) = rest.split_at_mut(cols.len());
            pieces.push((piece, cols));
            rest = tail;
        }
        pieces
    }

    /// `y ← D⁻¹y` for an `LDLᵀ` factor (between the sweeps).
    fn scale_unit<const W: usize>(&self, y: &mut [[f64; W]]) {
        if self.unit {
            for (yj, &d) in y.iter_mut().zip(&self.diag) {
                let d = 1.0 / d;
                yj.iter_mut().for_each(|v| *v *= d);
            }
        }
    }

    simd_dispatched! {
        /// [`Self::forward`] compiled for AVX-512 or AVX2 + FMA where the CPU has them (the
        /// crate is built for baseline x86-64, whose SSE2 does 2 of a row's 8 multiply-adds
        /// at a time).
        forward_part => forward, forward_avx512, forward_avx2, top: &mut [[f64; W]]
    }

    simd_dispatched! {
        /// [`Self::backward`], compiled as [`Self::forward_part`].
        backward_part => backward, backward_avx512, backward_avx2, top: &[[f64; W]]
    }

    /// Panics unless every column's rows are sorted and below its own, a subtree column's
    /// rows lie in its subtree up to `top_from` and in the top after, and a top column's in
    /// the top.
    #[cfg(test)]
    pub(crate) fn check_structure(&self) {
        let top_start = self.top_start();
        for j in 0..self.nrows() {
            let (lo, mid, hi) = (self.col_ptr[j], self.top_from[j], self.col_ptr[j + 1]);
            let rows = self.rows_of(j);
            assert!(
                rows.is_sorted() && rows.iter().all(|&r| r as usize > j),
                "column {j}"
            );
            if j < top_start {
                let t = self.bounds.partition_point(|&b| b <= j) - 1;
                let own = self.bounds[t]..self.bounds[t + 1];
                assert!(
                    rows[..mid - lo]
                        .iter()
                        .all(|&r| own.contains(&(r as usize)))
                );
                assert!(rows[mid - lo..].iter().all(|&r| r as usize >= top_start));
            } else {
                assert_eq!(mid, hi, "column {j} of the top");
            }
        }
    }

    /// Columns whose sweeps a chunk takes with the column before ([`Self::continues`]).
    #[cfg(test)]
    pub(crate) fn columns_continuing_a_supernode(&self) -> usize {
        (0..self.nrows().saturating_sub(1))
            .filter(|&j| self.continues(j))
            .count()
    }

    fn top_start(&self) -> usize {
        *self.bounds.last().expect("one bound at least")
    }
}

/// The inverse of a permutation.
fn inverse(p: &[u32]) -> Vec<u32> {
    let mut inv = vec![0u32; p.len()];
    for (i, &f) in p.iter().enumerate() {
        inv[f as usize] = i as u32;
    }
    inv
}

/// The LPT deal of weighted subtrees to `bins` threads (heaviest first, each to the least
/// loaded): the heaviest thread's load and each subtree's thread.
fn lpt(items: &BinaryHeap<(u64, u32)>, bins: usize) -> (u64, Vec<(u32, u32)>) {
    let mut load = vec![0u64; bins];
    let mut sorted: Vec<(u64, u32)> = items.iter().copied().collect();
    sorted.sort_unstable_by(|a, b| b.cmp(a));
    let deal = sorted
        .iter()
        .map(|&(w, j)| {
            let t = (0..bins).min_by_key(|&t| load[t]).expect("bins ≥ 1");
            load[t] += w;
            (j, t as u32)
        })
        .collect();
    (load.into_iter().max().unwrap_or(0), deal)
}

#[cfg(test)]
mod tests {
    use super::super::random::SplitMix64;
    use super::super::shifted::ShiftedFactor;
    use crate::operator::{LaplaceBeltrami, MassKind};
    use faer::{Mat, MatRef, Par};

    /// `‖K x − b‖ / ‖b‖` column by column: `k_apply` gives `K x`.
    fn relative_solve_errors(
        x: MatRef<'_, f64>,
        b: MatRef<'_, f64>,
        k_apply: impl Fn(&[f64], &mut [f64]),
    ) -> Vec<f64> {
        (0..x.ncols())
            .map(|c| {
                let xc: Vec<f64> = x.col(c).iter().copied().collect();
                let mut kx = vec![0.0; xc.len()];
                k_apply(&xc, &mut kx);
                let (mut num, mut den) = (0.0f64, 0.0f64);
                for (i, v) in kx.iter().enumerate() {
                    num += (v - b[(i, c)]).powi(2);
                    den += b[(i, c)].powi(2);
                }
                (num / den).sqrt()
            })
            .collect()
    }

    /// `K = L + σM` solved at a positive shift (Cholesky) and inside the spectrum (`LDLᵀ`),
    /// with the factor's tree whole or split into two subtrees, for blocks that take every
    /// path (groups on threads, one group on split subtrees, narrower widths): every residual
    /// `‖Kx − b‖/‖b‖` is at rounding level, for both a lumped and a consistent mass, on a
    /// simplicial factor (2,562 vertices) and a supernodal one (10,242), whose sweeps take
    /// a supernode's columns by chunks.
    #[test]
    fn block_solves_leave_rounding_residuals_for_cholesky_and_ldlt_factors() {
        for (level, mass) in [
            (4, MassKind::Lumped),
            (4, MassKind::Fem),
            (5, MassKind::Lumped),
        ] {
            let op = LaplaceBeltrami::new(&crate::mesh::icosphere(level), mass).unwrap();
            let n = op.n();
            let mut rng = SplitMix64(5);
            // σ = 0.5 (definite) and −7.3 (between l = 2's 6 and l = 3's 12: indefinite);
            // the factor as one tree, and split into subtrees for two threads.
            for (sigma, par) in [0.5, -7.3]
                .into_iter()
                .flat_map(|s| [(s, Par::Seq), (s, Par::rayon(2))])
            {
                let split = if par == Par::Seq { 1 } else { 2 };
                let f = ShiftedFactor::new(&op, sigma, par, split).unwrap();
                if split == 2 {
                    assert_eq!(
                        f.subtrees(),
                        2,
                        "{mass:?} σ = {sigma}: the tree was not split"
                    );
                }
                f.check_structure();
                let chunked = f.columns_continuing_a_supernode();
                assert_eq!(
                    chunked > op.n() / 2,
                    level == 5,
                    "level {level}: {chunked} of {} columns continue a supernode",
                    op.n()
                );
                // 11 columns: groups of 8 and 3 on two threads; 8 and 5: one group, swept
                // by both subtrees' threads on a split factor.
                for (threads, cols) in [(1, 11), (2, 11), (2, 8), (2, 5)] {
                    let b = Mat::<f64>::from_fn(n, cols, |_, _| rng.next_f64());
                    let mut x = b.clone();
                    f.solve_in_place(x.as_mut(), threads);
                    let errors = relative_solve_errors(x.as_ref(), b.as_ref(), |x, y| {
                        op.apply_stiffness(x, y);
                        let mut mx = vec![0.0; x.len()];
                        op.mass.apply(x, &mut mx);
                        for (yi, mi) in y.iter_mut().zip(&mx) {
                            *yi += sigma * mi;
                        }
                    });
                    let worst = errors.iter().cloned().fold(0.0, f64::max);
                    assert!(
                        worst < 1e-11,
                        "level {level}, {mass:?} σ = {sigma}, {threads} threads, {cols} columns: {worst:e}"
                    );
                }
            }
        }
    }
}
