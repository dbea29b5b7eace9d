//! A nested-dissection fill-reducing ordering of a mesh operator's pattern, for the sparse
//! Cholesky (George's automatic nested dissection: separators are breadth-first level sets).
//!
//! Why: on a closed, evenly meshed surface a level set of a breadth-first search is a closed
//! curve of O(√N) vertices, so ordering each half before the curve that separates them,
//! recursively, gives O(N log N) fill, where faer's approximate minimum degree grows faster
//! (icospheres, factor entries per vertex, nested dissection against AMD: 49/63 at 10k,
//! 65/93 at 163k, 74/117 at 655k). On shapes with long thin parts level sets are poor
//! separators and minimum degree fills much less (the 435k dragon: 76 against 40), so the
//! symbolic analysis builds both and keeps the smaller factor
//! ([`super::shifted::ShiftedFactor::analyse`]). Fewer entries mean less memory and, since
//! the triangular solves stream the factor from memory, faster solves.

/// Sets at most this large are not dissected further. Dissecting down to pairs filled least
/// on icospheres of 10k–655k vertices (65 entries per vertex at 163k against 69 with
/// minimum-degree leaves of 64 and 86 with banded leaves of 200).
const LEAF: usize = 2;

/// A symmetric pattern's neighbours (CSR; the diagonal may be present).
pub(crate) struct Pattern<'a> {
    pub(crate) row_ptr: &'a [usize],
    pub(crate) cols: &'a [u32],
}

impl Pattern<'_> {
    fn n(&self) -> usize {
        self.row_ptr.len() - 1
    }

    fn neighbours(&self, v: usize) -> impl Iterator<Item = usize> + '_ {
        self.cols[self.row_ptr[v]..self.row_ptr[v + 1]]
            .iter()
            .map(|&j| j as usize)
            .filter(move |&j| j != v)
    }
}

/// Working marks shared by every breadth-first search: a vertex is in the current set when
/// `set[v] == set_stamp`, and reached by the current search when `seen[v] == seen_stamp`.
struct Marks {
    set: Vec<u32>,
    set_stamp: u32,
    seen: Vec<u32>,
    seen_stamp: u32,
    level: Vec<u32>,
}

impl Marks {
    fn new(n: usize) -> Self {
        Marks {
            set: vec![0; n],
            set_stamp: 0,
            seen: vec![0; n],
            seen_stamp: 0,
            level: vec![0; n],
        }
    }

    fn enter(&mut self, vertices: &[usize]) {
        self.set_stamp += 1;
        for &v in vertices {
            self.set[v] = self.set_stamp;
        }
    }

    fn in_set(&self, v: usize) -> bool {
        self.set[v] == self.set_stamp
    }

    /// Breadth-first search from `start` inside the current set: the vertices reached, in
    /// order, into `order`, with `level` set for each; returns the number of levels.
    fn search(&mut self, pattern: &Pattern, start: usize, order: &mut Vec<usize>) -> usize {
        self.seen_stamp += 1;
        order.clear();
        order.push(start);
        self.seen[start] = self.seen_stamp;
        self.level[start] = 0;
        let mut head = 0;
        while head < order.len() {
            let v = order[head];
            head += 1;
            for j in pattern.neighbours(v) {
                if self.in_set(j) && self.seen[j] != self.seen_stamp {
                    self.seen[j] = self.seen_stamp;
                    self.level[j] = self.level[v] + 1;
                    order.push(j);
                }
            }
        }
        self.level[*order.last().unwrap()] as usize + 1
    }
}

/// The nested-dissection order of `pattern`'s vertices: `order[new] = old`.
pub(crate) fn nested_dissection(pattern: &Pattern) -> Vec<usize> {
    let n = pattern.n();
    let mut order = vec![usize::MAX; n];
    let mut marks = Marks::new(n);
    let mut stack: Vec<(Vec<usize>, usize)> = vec![((0..n).collect(), n)];
    // The first split alone, then its two halves side by side: they are disjoint sets that
    // fill disjoint positions (the dragon's 435k vertices: 2.6 s in one thread).
    if let Some([(below, below_end), (above, above_end)]) =
        dissect(pattern, &mut marks, &mut order, 0, &mut stack, true)
    {
        let below_start = below_end - below.len();
        let (head, tail) = order.split_at_mut(below_end);
        let below_out = &mut head[below_start..];
        let above_out = &mut tail[..above_end - below_end];
        let order_half = |set: Vec<usize>, end: usize, out: &mut [usize], base: usize| {
            dissect(
                pattern,
                &mut Marks::new(n),
                out,
                base,
                &mut vec![(set, end)],
                false,
            );
        };
        std::thread::scope(|scope| {
            scope.spawn(|| order_half(above, above_end, above_out, below_end));
            order_half(below, below_end, below_out, below_start);
        });
    }
    // Whatever the first split left (other components).
    dissect(pattern, &mut marks, &mut order, 0, &mut stack, false);
    debug_assert!(order.iter().all(|&v| v < n));
    order
}

/// Orders the sets on `stack` (each with the end of the positions it fills; separators go
/// last) into `out`, which holds positions `base..base + out.len()`. With `first_split_only`
/// the first set split returns its halves (below, above) instead of ordering them.
fn dissect(
    pattern: &Pattern,
    marks: &mut Marks,
    out: &mut [usize],
    base: usize,
    stack: &mut Vec<(Vec<usize>, usize)>,
    first_split_only: bool,
) -> Option<[(Vec<usize>, usize); 2]> {
    let mut bfs = Vec::new();
    // Every set gets a pseudo-peripheral search of its own: starting a half from its
    // parent's start or deepest vertex (one search instead of two or three) cut parallel to
    // the parent's separator and filled 15% more (75 against 65 entries per vertex at 163k).
    while let Some((set, end)) = stack.pop() {
        if set.is_empty() {
            continue;
        }
        marks.enter(&set);
        let levels = peripheral_search(pattern, marks, set[0], &mut bfs);
        if bfs.len() < set.len() {
            // Not connected: the component found and the rest are independent.
            let rest: Vec<usize> = set
                .iter()
                .copied()
                .filter(|&v| marks.seen[v] != marks.seen_stamp)
                .collect();
            let component = std::mem::take(&mut bfs);
            stack.push((rest, end - component.len()));
            stack.push((component, end));
            continue;
        }
        let start = end - set.len() - base;
        if set.len() <= LEAF || levels < 3 {
            // Reverse Cuthill–McKee (the search's order, reversed): a narrow band.
            for (i, &v) in bfs.iter().rev().enumerate() {
                out[start + i] = v;
            }
            continue;
        }
        let (below, separator, above) = split_at_level(pattern, marks, &bfs, levels);
        let above_end = end - separator.len();
        out[above_end - base..end - base].copy_from_slice(&separator);
        let below_end = above_end - above.len();
        if first_split_only {
            return Some([(below, below_end), (above, above_end)]);
        }
        stack.push((below, below_end));
        stack.push((above, above_end));
    }
    None
}

/// `inverse[old] = new` for an order `order[new] = old` (faer takes both).
pub(crate) fn inverse_permutation(order: &[usize]) -> Vec<usize> {
    let mut inverse = vec![0; order.len()];
    for (new, &old) in order.iter().enumerate() {
        inverse[old] = new;
    }
    inverse
}

/// A search from a pseudo-peripheral vertex of the current set (the last level's
/// lowest-degree vertex, searched from again while the depth grows); `bfs` holds its order.
fn peripheral_search(
    pattern: &Pattern,
    marks: &mut Marks,
    start: usize,
    bfs: &mut Vec<usize>,
) -> usize {
    let mut levels = marks.search(pattern, start, bfs);
    let mut trial = Vec::with_capacity(bfs.len());
    for _ in 0..4 {
        let last = marks.level[*bfs.last().unwrap()];
        let degree = |v: usize| pattern.neighbours(v).filter(|&j| marks.in_set(j)).count();
        let far = bfs
            .iter()
            .rev()
            .take_while(|&&v| marks.level[v] == last)
            .copied()
            .min_by_key(|&v| degree(v))
            .unwrap();
        // `far` lies levels − 1 from the start, so its search is at least as deep: keep it
        // (its marks are the current ones) and go on only while it gets deeper.
        let deeper = marks.search(pattern, far, &mut trial);
        let grew = deeper > levels;
        levels = deeper;
        std::mem::swap(bfs, &mut trial);
        if !grew {
            break;
        }
    }
    levels
}

/// Splits a connected set at the level minimising |separator| / (|below|·|above|) (small
/// and balanced), then moves separator vertices with no neighbour above into `below`.
fn split_at_level(
    pattern: &Pattern,
    marks: &Marks,
    bfs: &[usize],
    levels: usize,
) -> (Vec<usize>, Vec<usize>, Vec<usize>) {
    let mut count = vec![0usize; levels];
    for &v in bfs {
        count[marks.level[v] as usize] += 1;
    }
    let total = bfs.len();
    let mut best = (f64::INFINITY, 1);
    let mut below = 0;
    for (m, &c) in count.iter().enumerate().take(levels - 1).skip(1) {
        below += count[m - 1];
        let above = total - below - c;
        let cost = c as f64 / (below as f64 * above as f64);
        if cost < best.0 {
            best = (cost, m);
        }
    }
    let m = best.1 as u32;
    let (mut lower, mut separator, mut upper) = (Vec::new(), Vec::new(), Vec::new());
    for &v in bfs {
        let level = marks.level[v];
        if level < m {
            lower.push(v);
        } else if level > m {
            upper.push(v);
        } else if pattern
            .neighbours(v)
            .any(|j| marks.in_set(j) && marks.level[j] == m + 1)
        {
            separator.push(v);
        } else {
            lower.push(v);
        }
    }
    (lower, separator, upper)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(w: usize, h: usize) -> (Vec<usize>, Vec<u32>) {
        let mut row_ptr = vec![0];
        let mut cols = Vec::new();
        for y in 0..h {
            for x in 0..w {
                let mut row = vec![y * w + x];
                if x > 0 {
                    row.push(y * w + x - 1);
                }
                if x + 1 < w {
                    row.push(y * w + x + 1);
                }
                if y > 0 {
                    row.push((y - 1) * w + x);
                }
                if y + 1 < h {
                    row.push((y + 1) * w + x);
                }
                row.sort();
                cols.extend(row.iter().map(|&j| j as u32));
                row_ptr.push(cols.len());
            }
        }
        (row_ptr, cols)
    }

    #[test]
    fn the_order_is_a_permutation_of_every_component() {
        // Two disconnected grids: both are ordered, each completely.
        let (mut row_ptr, mut cols) = grid(30, 20);
        let (r2, c2) = grid(7, 5);
        let offset = row_ptr.len() - 1;
        let base = *row_ptr.last().unwrap();
        row_ptr.extend(r2[1..].iter().map(|&p| p + base));
        cols.extend(c2.iter().map(|&j| j + offset as u32));
        let pattern = Pattern {
            row_ptr: &row_ptr,
            cols: &cols,
        };
        let order = nested_dissection(&pattern);
        let mut sorted = order.clone();
        sorted.sort();
        assert_eq!(sorted, (0..pattern.n()).collect::<Vec<_>>());
    }

    /// Non-zeros of the Cholesky factor of the grid's 5-point Laplacian under an ordering.
    fn factor_len(row_ptr: &[usize], cols: &[u32], ord: Option<&[usize]>) -> usize {
        use faer::perm::PermRef;
        use faer::sparse::linalg::cholesky::{SymmetricOrdering, factorize_symbolic_cholesky};
        use faer::sparse::{SparseColMat, Triplet};
        let n = row_ptr.len() - 1;
        let mut triplets = Vec::new();
        for i in 0..n {
            for &j in &cols[row_ptr[i]..row_ptr[i + 1]] {
                if j as usize <= i {
                    triplets.push(Triplet::new(
                        i,
                        j as usize,
                        if j as usize == i { 4.0 } else { -1.0 },
                    ));
                }
            }
        }
        let a = SparseColMat::<usize, f64>::try_new_from_triplets(n, n, &triplets).unwrap();
        let inverse = ord.map(inverse_permutation);
        let ordering = match (ord, &inverse) {
            (Some(fwd), Some(inv)) => SymmetricOrdering::Custom(PermRef::new_checked(fwd, inv, n)),
            _ => SymmetricOrdering::Amd,
        };
        factorize_symbolic_cholesky(
            a.symbolic(),
            faer::Side::Lower,
            ordering,
            Default::default(),
        )
        .unwrap()
        .len_val()
    }

    #[test]
    fn a_grid_fills_less_than_under_minimum_degree_and_far_less_than_in_its_own_order() {
        let (row_ptr, cols) = grid(120, 120);
        let pattern = Pattern {
            row_ptr: &row_ptr,
            cols: &cols,
        };
        let nd = factor_len(&row_ptr, &cols, Some(&nested_dissection(&pattern)));
        let amd = factor_len(&row_ptr, &cols, None);
        let natural: Vec<usize> = (0..pattern.n()).collect();
        let banded = factor_len(&row_ptr, &cols, Some(&natural));
        eprintln!(
            "120×120 grid factor entries: nested dissection {nd}, AMD {amd}, natural {banded}"
        );
        assert!(nd < amd, "nested dissection {nd} against AMD {amd}");
        assert!(
            3 * nd < banded,
            "nested dissection {nd} against the band {banded}"
        );
    }
}
