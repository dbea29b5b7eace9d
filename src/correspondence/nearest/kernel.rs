//! The products-and-minimum kernels of the nearest-neighbour search, fused: a block of 16
//! points against a few queries at a time, the products kept in registers and folded into
//! each query's running minimum at once, with no tile written and read back. For few
//! coordinates (ZoomOut's early steps, 30–60) the tile's traffic cost as much as the
//! products; fused, 4000 × 5000 random rows at 40 dimensions took 0.009 s against 0.015 s,
//! and at 95 dimensions 0.023 s against 0.027 s (near the two cores' f32 peak; a throwaway
//! micro-benchmark on the AVX-512 development VM; whole matches: `benches/match.py`).
//!
//! AVX-512 and AVX2 (with FMA) variants, chosen by the CPU's [`Simd`] level at run time;
//! at [`Simd::Baseline`] the search uses the tiled products ([`super::brute_force_tiles`]).

use crate::simd::Simd;

/// Points per block: one AVX-512 register, two AVX2 ones.
pub(super) const LANES: usize = 16;

/// Points in blocks of [`LANES`], coordinate-major within a block (coordinate j of the
/// block's 16 points contiguous), each segment of rows padded to whole blocks with points
/// at infinity.
pub(super) struct Blocks {
    pub dim: usize,
    data: Vec<f32>,
    norms: Vec<f32>,
    /// Each slot's squared norm over the first `cuts[c]` coordinates (infinity for padding),
    /// for [`Prune`]'s bound: cut c's at `c · slots + slot`.
    cut_norms: Vec<f32>,
    /// Where a pruned search checks its bound ([`cuts`]).
    pub cuts: Vec<usize>,
    /// The row of each slot (`u32::MAX` for padding).
    pub ids: Vec<u32>,
    /// Segment s's blocks are `start[s]..start[s + 1]`.
    pub start: Vec<usize>,
}

impl Blocks {
    /// The rows `segments[s]` of `values` (with their squared `norms`), each segment in
    /// blocks of its own.
    pub fn new(
        values: faer::MatRef<'_, f32>,
        norms: &[f32],
        segments: impl Iterator<Item = std::ops::Range<usize>>,
    ) -> Blocks {
        let dim = values.ncols();
        let mut start = vec![0usize];
        let mut ids = Vec::new();
        for segment in segments {
            let blocks = segment.len().div_ceil(LANES);
            ids.extend(segment.clone().map(|r| r as u32));
            ids.resize((start.last().unwrap() + blocks) * LANES, u32::MAX);
            start.push(start.last().unwrap() + blocks);
        }
        let count = *start.last().unwrap();
        let mut data = vec![0f32; count * dim * LANES];
        let mut block_norms = vec![f32::INFINITY; count * LANES];
        let cuts = cuts(dim);
        let slots = count * LANES;
        let mut cut_norms = vec![f32::INFINITY; cuts.len() * slots];
        for (slot, &row) in ids.iter().enumerate() {
            if row == u32::MAX {
                continue;
            }
            let (b, l) = (slot / LANES, slot % LANES);
            for j in 0..dim {
                data[(b * dim + j) * LANES + l] = values[(row as usize, j)];
            }
            block_norms[slot] = norms[row as usize];
            let row_values = (0..dim).map(|j| f64::from(values[(row as usize, j)]));
            for (c, norm) in super::squared_norms_at(row_values, &cuts)
                .into_iter()
                .enumerate()
            {
                cut_norms[c * slots + slot] = norm as f32;
            }
        }
        Blocks {
            dim,
            data,
            norms: block_norms,
            cut_norms,
            cuts,
            ids,
            start,
        }
    }

    /// Blocks in all.
    pub fn count(&self) -> usize {
        self.norms.len() / LANES
    }
}

/// The numbers of leading coordinates after which a pruned search checks whether a block can
/// still hold a query's nearest point: an eighth of them (at least 8, a multiple of 4), then
/// twice as many, and so on below `dim`. Each check costs about an eighth of 8 coordinates'
/// products; each leaves the blocks that the partial distance already rules out. Simulated
/// in numpy on ZoomOut's steps (lion pose07 at 40–100 coordinates, the limit the previous
/// map's value), a single check at a quarter computed 40–50% of the products, checks at an
/// eighth, a quarter and a half 28–34%, a check every 8 coordinates 22–27%.
pub(super) fn cuts(dim: usize) -> Vec<usize> {
    let first = dim.div_ceil(8).next_multiple_of(4).max(8);
    std::iter::successors(Some(first), |&c| Some(2 * c))
        .take_while(|&c| c < dim)
        .collect()
}

/// What a search may skip: a block of points none of whose lower bounds
/// `‖q_h − p_h‖² − ‖q‖² ≤ ‖p‖² − 2q·p` (over the leading coordinates `h` up to a cut,
/// [`cuts`]) falls below its query's limit — the least value found so far, or the seed's, plus
/// `margin` for the f32 rounding of both — holds no nearer point and no tie, so its other
/// coordinates are not multiplied.
pub(super) struct Prune<'a> {
    /// Per query and cut c (at `query · cuts + c`): `‖q_h‖² − ‖q‖²` over the cut's
    /// coordinates.
    pub offset: &'a [f32],
    /// Per query: a value some point reaches (its seed's), plus the margin; infinity when
    /// none is known.
    pub seed_limit: &'a [f32],
    /// Per query: the rounding margin.
    pub margin: &'a [f32],
}

/// Folds the points of `blocks[range]` into the running nearest point of each of the
/// `best.len()` queries (rows of `queries`, row-major, `blocks.dim` each): `best` holds
/// `‖p‖² − 2q·p`, `slot` the point's slot in the blocks. Among equal values the lowest slot
/// wins, whatever the order the ranges come in.
///
/// With `prune`, blocks that cannot hold a query's nearest point are left at the first cut
/// that shows it ([`Prune`]); the result is the same.
pub(super) fn fold_nearest(
    kernel: Simd,
    queries: &[f32],
    blocks: &Blocks,
    range: std::ops::Range<usize>,
    best: &mut [f32],
    slot: &mut [u32],
    prune: Option<&Prune>,
) {
    assert_eq!(queries.len(), best.len() * blocks.dim);
    assert_eq!(best.len(), slot.len());
    assert!(range.end <= blocks.count());
    if let Some(p) = prune {
        assert_eq!(p.offset.len(), best.len() * blocks.cuts.len());
        assert_eq!(p.seed_limit.len(), best.len());
        assert_eq!(p.margin.len(), best.len());
    }
    match kernel {
        #[cfg(target_arch = "x86_64")]
        Simd::Avx512 => {
            assert_eq!(
                crate::simd::detected(),
                Simd::Avx512,
                "AVX-512 asked for on a CPU without it"
            );
            // SAFETY: the CPU has AVX-512F and FMA (checked above); the slices' lengths are
            // checked above.
            unsafe { avx512(queries, blocks, range, best, slot, prune) }
        }
        #[cfg(target_arch = "x86_64")]
        Simd::Avx2 => {
            assert!(
                matches!(crate::simd::detected(), Simd::Avx2 | Simd::Avx512),
                "AVX2 asked for on a CPU without it"
            );
            // SAFETY: the CPU has AVX2 and FMA (AVX-512 CPUs have both); lengths checked.
            unsafe { avx2(queries, blocks, range, best, slot, prune) }
        }
        _ => panic!("no fused kernel on this CPU: use the tiled products"),
    }
}

/// Queries `s0..s0 + q` of `queries` as `q` rows, the last repeated where fewer remain.
fn group<'a>(
    queries: &'a [f32],
    dim: usize,
    s0: usize,
    q: usize,
    pad: &'a mut Vec<f32>,
) -> &'a [f32] {
    let m = queries.len() / dim;
    let rows = q.min(m - s0);
    if rows == q {
        return &queries[s0 * dim..(s0 + q) * dim];
    }
    pad.clear();
    pad.extend_from_slice(&queries[s0 * dim..(s0 + rows) * dim]);
    for _ in rows..q {
        pad.extend_from_slice(&queries[(s0 + rows - 1) * dim..(s0 + rows) * dim]);
    }
    pad
}

/// Per query of the group at `s0` (the last repeated where fewer remain): its limit (the
/// seed's, or its best so far plus the margin) and its margin, and into `offset` its
/// offsets at the `cuts` cuts, cut by cut (`c · Q + s`); no pruning without `prune`.
fn limits<const Q: usize>(
    prune: Option<&Prune>,
    best: &[f32],
    s0: usize,
    cuts: usize,
    offset: &mut Vec<f32>,
) -> ([f32; Q], [f32; Q]) {
    let (mut limit, mut margin) = ([f32::INFINITY; Q], [0f32; Q]);
    offset.clear();
    offset.resize(cuts * Q, 0.0);
    if let Some(p) = prune {
        for s in 0..Q {
            let i = (s0 + s).min(best.len() - 1);
            margin[s] = p.margin[i];
            limit[s] = p.seed_limit[i].min(best[i] + margin[s]);
            for c in 0..cuts {
                offset[c * Q + s] = p.offset[i * cuts + c];
            }
        }
    }
    (limit, margin)
}

/// Folds one query's lanes into its running best (lowest slot among equal values).
fn fold_lanes(values: &[f32; LANES], slots: &[u32; LANES], best: &mut f32, slot: &mut u32) {
    for l in 0..LANES {
        if values[l] < *best || (values[l] == *best && slots[l] < *slot) {
            *best = values[l];
            *slot = slots[l];
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,fma")]
fn avx512(
    queries: &[f32],
    blocks: &Blocks,
    range: std::ops::Range<usize>,
    best: &mut [f32],
    slot: &mut [u32],
    prune: Option<&Prune>,
) {
    use std::arch::x86_64::*;
    // 8 queries: 8 accumulators, a block load shared by 8 FMAs.
    const Q: usize = 8;
    let dim = blocks.dim;
    let cuts: &[usize] = if prune.is_some() { &blocks.cuts } else { &[] };
    let slots = blocks.count() * LANES;
    let (mut pad, mut offset) = (Vec::new(), Vec::new());
    let lane = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
    let products = |acc: &mut [__m512; Q], q: &[f32], data: &[f32], j: usize| {
        // SAFETY: j < dim, so the 16 floats at j·16 lie in the block's slice.
        let p = unsafe { _mm512_loadu_ps(data.as_ptr().add(j * LANES)) };
        for s in 0..Q {
            acc[s] = _mm512_fmadd_ps(_mm512_set1_ps(q[s * dim + j]), p, acc[s]);
        }
    };
    for s0 in (0..best.len()).step_by(Q) {
        let q = group(queries, dim, s0, Q, &mut pad);
        let (mut limit, margin) = limits::<Q>(prune, best, s0, cuts.len(), &mut offset);
        let mut value = [_mm512_set1_ps(f32::INFINITY); Q];
        let mut at = [_mm512_set1_epi32(-1); Q];
        'blocks: for b in range.clone() {
            let data = &blocks.data[b * dim * LANES..(b + 1) * dim * LANES];
            let mut acc = [_mm512_setzero_ps(); Q];
            let mut j = 0;
            for (c, &cut) in cuts.iter().enumerate() {
                while j < cut {
                    products(&mut acc, q, data, j);
                    j += 1;
                }
                // SAFETY: the block's 16 norms at this cut.
                let hn =
                    unsafe { _mm512_loadu_ps(blocks.cut_norms[c * slots + b * LANES..].as_ptr()) };
                let mut open = 0u16;
                for s in 0..Q {
                    let lb = _mm512_fnmadd_ps(
                        _mm512_set1_ps(2.0),
                        acc[s],
                        _mm512_add_ps(hn, _mm512_set1_ps(offset[c * Q + s])),
                    );
                    open |= _mm512_cmp_ps_mask(lb, _mm512_set1_ps(limit[s]), _CMP_LT_OQ);
                }
                if open == 0 {
                    continue 'blocks;
                }
            }
            while j < dim {
                products(&mut acc, q, data, j);
                j += 1;
            }
            let norms = &blocks.norms[b * LANES..(b + 1) * LANES];
            // SAFETY: 16 norms.
            let norms = unsafe { _mm512_loadu_ps(norms.as_ptr()) };
            let slots = _mm512_add_epi32(_mm512_set1_epi32((b * LANES) as i32), lane);
            for s in 0..Q {
                let d = _mm512_fnmadd_ps(_mm512_set1_ps(2.0), acc[s], norms);
                let better = _mm512_cmp_ps_mask(d, value[s], _CMP_LT_OQ);
                value[s] = _mm512_mask_mov_ps(value[s], better, d);
                at[s] = _mm512_mask_mov_epi32(at[s], better, slots);
                if !cuts.is_empty() {
                    limit[s] = limit[s].min(_mm512_reduce_min_ps(value[s]) + margin[s]);
                }
            }
        }
        for s in 0..Q.min(best.len() - s0) {
            let (mut v, mut i) = ([0f32; LANES], [0u32; LANES]);
            // SAFETY: 16-element arrays.
            unsafe {
                _mm512_storeu_ps(v.as_mut_ptr(), value[s]);
                _mm512_storeu_epi32(i.as_mut_ptr().cast(), at[s]);
            }
            fold_lanes(&v, &i, &mut best[s0 + s], &mut slot[s0 + s]);
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn avx2(
    queries: &[f32],
    blocks: &Blocks,
    range: std::ops::Range<usize>,
    best: &mut [f32],
    slot: &mut [u32],
    prune: Option<&Prune>,
) {
    use std::arch::x86_64::*;
    // 4 queries × 2 halves: 8 accumulators of the 16 registers, two block loads shared by 8
    // FMAs.
    const Q: usize = 4;
    let dim = blocks.dim;
    let cuts: &[usize] = if prune.is_some() { &blocks.cuts } else { &[] };
    let slots = blocks.count() * LANES;
    let (mut pad, mut offset) = (Vec::new(), Vec::new());
    let lanes = [
        _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7),
        _mm256_setr_epi32(8, 9, 10, 11, 12, 13, 14, 15),
    ];
    let products = |acc: &mut [[__m256; 2]; Q], q: &[f32], data: &[f32], j: usize| {
        // SAFETY: j < dim: the 16 floats at j·16 lie in the block's slice.
        let (p0, p1) = unsafe {
            let at = data.as_ptr().add(j * LANES);
            (_mm256_loadu_ps(at), _mm256_loadu_ps(at.add(8)))
        };
        for s in 0..Q {
            let x = _mm256_set1_ps(q[s * dim + j]);
            acc[s][0] = _mm256_fmadd_ps(x, p0, acc[s][0]);
            acc[s][1] = _mm256_fmadd_ps(x, p1, acc[s][1]);
        }
    };
    for s0 in (0..best.len()).step_by(Q) {
        let q = group(queries, dim, s0, Q, &mut pad);
        let (mut limit, margin) = limits::<Q>(prune, best, s0, cuts.len(), &mut offset);
        let mut value = [[_mm256_set1_ps(f32::INFINITY); 2]; Q];
        let mut at = [[_mm256_set1_epi32(-1); 2]; Q];
        'blocks: for b in range.clone() {
            let data = &blocks.data[b * dim * LANES..(b + 1) * dim * LANES];
            let mut acc = [[_mm256_setzero_ps(); 2]; Q];
            let mut j = 0;
            for (c, &cut) in cuts.iter().enumerate() {
                while j < cut {
                    products(&mut acc, q, data, j);
                    j += 1;
                }
                let mut open = 0;
                for h in 0..2 {
                    let at = c * slots + b * LANES + 8 * h;
                    let hn = &blocks.cut_norms[at..at + 8];
                    // SAFETY: 8 norms at this cut.
                    let hn = unsafe { _mm256_loadu_ps(hn.as_ptr()) };
                    for (s, acc) in acc.iter().enumerate() {
                        let lb = _mm256_fnmadd_ps(
                            _mm256_set1_ps(2.0),
                            acc[h],
                            _mm256_add_ps(hn, _mm256_set1_ps(offset[c * Q + s])),
                        );
                        let below = _mm256_cmp_ps::<_CMP_LT_OQ>(lb, _mm256_set1_ps(limit[s]));
                        open |= _mm256_movemask_ps(below);
                    }
                }
                if open == 0 {
                    continue 'blocks;
                }
            }
            while j < dim {
                products(&mut acc, q, data, j);
                j += 1;
            }
            let first = _mm256_set1_epi32((b * LANES) as i32);
            for h in 0..2 {
                let norms = &blocks.norms[b * LANES + 8 * h..b * LANES + 8 * h + 8];
                // SAFETY: 8 norms.
                let norms = unsafe { _mm256_loadu_ps(norms.as_ptr()) };
                let slots = _mm256_add_epi32(first, lanes[h]);
                for s in 0..Q {
                    let d = _mm256_fnmadd_ps(_mm256_set1_ps(2.0), acc[s][h], norms);
                    let better = _mm256_cmp_ps::<_CMP_LT_OQ>(d, value[s][h]);
                    value[s][h] = _mm256_blendv_ps(value[s][h], d, better);
                    at[s][h] = _mm256_castps_si256(_mm256_blendv_ps(
                        _mm256_castsi256_ps(at[s][h]),
                        _mm256_castsi256_ps(slots),
                        better,
                    ));
                }
            }
            if !cuts.is_empty() {
                for s in 0..Q {
                    let (mut v, both) = ([0f32; 8], _mm256_min_ps(value[s][0], value[s][1]));
                    // SAFETY: an 8-element array.
                    unsafe { _mm256_storeu_ps(v.as_mut_ptr(), both) };
                    let least = v.into_iter().fold(f32::INFINITY, f32::min);
                    limit[s] = limit[s].min(least + margin[s]);
                }
            }
        }
        for s in 0..Q.min(best.len() - s0) {
            let (mut v, mut i) = ([0f32; LANES], [0u32; LANES]);
            // SAFETY: two halves of 16-element arrays.
            unsafe {
                _mm256_storeu_ps(v.as_mut_ptr(), value[s][0]);
                _mm256_storeu_ps(v.as_mut_ptr().add(8), value[s][1]);
                _mm256_storeu_si256(i.as_mut_ptr().cast(), at[s][0]);
                _mm256_storeu_si256(i.as_mut_ptr().add(8).cast(), at[s][1]);
            }
            fold_lanes(&v, &i, &mut best[s0 + s], &mut slot[s0 + s]);
        }
    }
}
