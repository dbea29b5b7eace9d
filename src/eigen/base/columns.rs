//! Block utilities on N×k column blocks: products with the mass, the in-place restart
//! product, and sorting pairs by permuting columns in place.

use super::machine::{available_cores, split_rows};
use crate::operator::Mass;
use faer::linalg::matmul::matmul;
use faer::prelude::*;
use faer::{Accum, Mat, MatMut, MatRef, Par};

/// `out = M x` for a block of columns.
pub(crate) fn mass_apply(mass: &Mass, x: MatRef<'_, f64>, mut out: MatMut<'_, f64>) {
    for j in 0..x.ncols() {
        let xc = x.col(j);
        let mut oc = out.rb_mut().col_mut(j);
        match mass {
            Mass::Lumped(d) => {
                for i in 0..d.len() {
                    oc[i] = d[i] * xc[i];
                }
            }
            Mass::Fem(m) => {
                for i in 0..m.n {
                    let mut s = 0.0;
                    for p in m.row_ptr[i]..m.row_ptr[i + 1] {
                        s += m.vals[p] * xc[m.cols[p] as usize];
                    }
                    oc[i] = s;
                }
            }
        }
    }
}

/// `v[:, :p] ← v[:, :m] · s` (s is m×p) in row chunks, so no second N×p matrix is needed.
pub(crate) fn restart_in_place(mut v: MatMut<'_, f64>, s: MatRef<'_, f64>, m: usize, par: Par) {
    let (n, p) = (v.nrows(), s.ncols());
    let chunk = 2048;
    let mut tmp = Mat::<f64>::zeros(chunk, p);
    let mut r0 = 0;
    while r0 < n {
        let rows = chunk.min(n - r0);
        let mut t = tmp.as_mut().subrows_mut(0, rows);
        matmul(
            t.rb_mut(),
            Accum::Replace,
            v.rb().submatrix(r0, 0, rows, m),
            s,
            1.0,
            par,
        );
        v.rb_mut().submatrix_mut(r0, 0, rows, p).copy_from(t.rb());
        r0 += rows;
    }
}

/// Orders pairs by ascending eigenvalue (Rayleigh quotients can swap near-equal Ritz values),
/// permuting the columns in place.
pub(crate) fn sorted_pairs(
    values: Vec<f64>,
    mut y: Mat<f64>,
    residuals: Vec<f64>,
) -> (Vec<f64>, Mat<f64>, Vec<f64>) {
    let (values, residuals) = sort_pairs_in_place(values, y.as_mut(), residuals);
    (values, y, residuals)
}

/// [`sorted_pairs`] on borrowed columns.
pub(crate) fn sort_pairs_in_place(
    values: Vec<f64>,
    y: MatMut<'_, f64>,
    residuals: Vec<f64>,
) -> (Vec<f64>, Vec<f64>) {
    let mut order: Vec<usize> = (0..values.len()).collect();
    order.sort_by(|&a, &b| values[a].total_cmp(&values[b]));
    permute_columns(y, &order);
    let sorted = order.iter().map(|&j| values[j]).collect();
    let res = order.iter().map(|&j| residuals[j]).collect();
    (sorted, res)
}

/// `y[:, d] ← y[:, order[d]]` for every d (`order` a permutation of the first columns), in
/// place: row pieces on the team, each cycle by cycle with one spare column piece (a sliced
/// k = 1000 on 163k vertices moves 1.3 GB).
pub(crate) fn permute_columns(y: MatMut<'_, f64>, order: &[usize]) {
    if order.iter().enumerate().all(|(d, &s)| d == s) {
        return;
    }
    let threads = available_cores().min(y.nrows().div_ceil(4096)).max(1);
    super::team::for_each(split_rows(y, threads), |(_, piece)| {
        permute_columns_seq(piece, order)
    });
}

fn permute_columns_seq(mut y: MatMut<'_, f64>, order: &[usize]) {
    let n = y.nrows();
    let mut placed = vec![false; order.len()];
    let mut spare = vec![0.0; n];
    let column = |y: &MatMut<'_, f64>, j: usize, out: &mut [f64]| {
        for (i, o) in out.iter_mut().enumerate() {
            *o = y[(i, j)];
        }
    };
    for first in 0..order.len() {
        if placed[first] || order[first] == first {
            placed[first] = true;
            continue;
        }
        column(&y, first, &mut spare);
        let mut dst = first;
        loop {
            let src = order[dst];
            placed[dst] = true;
            if src == first {
                y.rb_mut()
                    .col_mut(dst)
                    .copy_from(faer::ColRef::from_slice(&spare));
                break;
            }
            // Column src straight into column dst (two disjoint column ranges).
            if dst < src {
                let (left, right) = y.rb_mut().split_at_col_mut(src);
                left.col_mut(dst).copy_from(right.col(0));
            } else {
                let (left, right) = y.rb_mut().split_at_col_mut(dst);
                right.col_mut(0).copy_from(left.col(src));
            }
            dst = src;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eigen::base::random::SplitMix64;

    /// Columns permuted in place (row pieces on the team, cycles of every length, fixed
    /// points) end where a copy puts them.
    #[test]
    fn permuted_columns_equal_a_permuted_copy() {
        let (n, k) = (9000, 40);
        let y = Mat::<f64>::from_fn(n, k, |i, j| (i * k + j) as f64);
        let mut rng = SplitMix64(3);
        let mut order: Vec<usize> = (0..k).collect();
        for i in (1..k).rev() {
            let j = (rng.next_f64().abs() * 1e6) as usize % (i + 1);
            order.swap(i, j);
        }
        order[..5].sort();
        let mut z = y.clone();
        permute_columns(z.as_mut(), &order);
        for (d, &src) in order.iter().enumerate() {
            assert_eq!(z.col(d), y.col(src), "column {d}");
        }
    }
}
