//! Exact nearest neighbours among the rows of two matrices, as ZoomOut's point maps need them:
//! for each target vertex's spectral coordinates, the nearest embedded source vertex, in up to
//! ~100 dimensions and for tens of thousands of rows on each side.
//!
//! The points are a surface embedded in that space (a 2-manifold), so they fall into compact
//! clusters, and a cluster with centre μ and radius r holds no point nearer to q than
//! `‖q − μ‖ − r`. [`nearest_rows`] partitions the points into Voronoi cells of a strided
//! subset of them, groups the queries by their nearest cell and, per group, scans only the
//! cells that this bound cannot rule out — the nearest first, so the bound tightens early. For
//! 30k target vertices against a 46k-vertex source at 100 pairs, 16% of the products are
//! computed; the answer is the brute-force one.
//!
//! The products are f32 (twice the f64 rate; ranking neighbours needs no more: the
//! coordinates are O(1) and ties closer than 1e-6 are arbitrary either way), and every bound
//! is widened by the products' rounding, so rounding never prunes a nearer point. They run in
//! fused AVX-512 or AVX2 kernels (the private `kernel` module) where the CPU has one, else
//! as tiles of faer products scanned for their minima.

mod kernel;

use super::bucket;
use crate::simd::Simd;
use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef, Par};
use kernel::{Blocks, Prune, fold_nearest};
use std::sync::atomic::{AtomicUsize, Ordering};

/// Query rows per tile.
const QUERY_TILE: usize = 128;
/// Point rows per tile (128 × 1024 f32 products: 512 KiB, in cache).
const POINT_TILE: usize = 1024;
/// Points per cluster, on average: small enough to prune well, large enough that a cluster's
/// products still run at a good share of the machine's rate.
const POINTS_PER_CLUSTER: usize = 48;
/// Below this many points or queries the clusters do not pay for themselves (measured, fused
/// kernels: ZoomOut's 14 steps of 4000 × 18540 rows take 1.30 s clustered against 0.95–1.09
/// s by brute force, of 4000 × 5000 0.29–0.34 s against 0.34–0.36 s; the final 29834 ×
/// 46126 at 100 pairs 0.7 s clustered against 2.4 s by brute force).
const CLUSTERED_MIN_POINTS: usize = 24576;
const CLUSTERED_MIN_QUERIES: usize = 4096;
/// The cells and the queries' groups are formed in the leading coordinates only (a sixth of
/// the products at 100 pairs): any partition keeps the search exact, and the low
/// frequencies already place a point on the surface.
const GROUPING_DIMS: usize = 32;
/// Relative rounding of an f32 squared distance `‖q‖² + ‖p‖² − 2q·p`, as a share of
/// `‖q‖² + ‖p‖²` (about d·ε_f32 for d = 100, with room).
const ROUNDING: f32 = 2e-5;

/// For each row of `queries`, the index of the nearest row of `points` (Euclidean; exact up
/// to f32 rounding of near-ties).
pub fn nearest_rows(queries: MatRef<'_, f64>, points: MatRef<'_, f64>) -> Vec<u32> {
    nearest_rows_seeded(queries, points, None)
}

/// [`nearest_rows`] with a guess for each query (`seeds[i]`: a row of `points`, such as the
/// previous ZoomOut step's match): the guess's distance bounds the search, which then skips
/// blocks of points that cannot come nearer (the fused kernels' brute force). The result is
/// the same whatever the guesses; good ones make it faster.
pub fn nearest_rows_seeded(
    queries: MatRef<'_, f64>,
    points: MatRef<'_, f64>,
    seeds: Option<&[u32]>,
) -> Vec<u32> {
    assert_eq!(
        queries.ncols(),
        points.ncols(),
        "queries and points differ in dimension"
    );
    if let Some(s) = seeds {
        assert_eq!(s.len(), queries.nrows(), "one seed per query");
        assert!(
            s.iter().all(|&i| (i as usize) < points.nrows()),
            "a seed is no point"
        );
    }
    let q = Rows::new(queries);
    let p = Rows::new(points);
    if p.len() < CLUSTERED_MIN_POINTS || q.len() < CLUSTERED_MIN_QUERIES {
        return brute_force(&q, &p, seeds);
    }
    clustered(&q, &p)
}

/// Rows in f32 with their squared norms.
struct Rows {
    values: Mat<f32>,
    norms: Vec<f32>,
}

impl Rows {
    fn new(m: MatRef<'_, f64>) -> Rows {
        let mut values = Mat::<f32>::zeros(m.nrows(), m.ncols());
        for j in 0..m.ncols() {
            for (v, &x) in values.col_mut(j).iter_mut().zip(m.col(j).iter()) {
                *v = x as f32;
            }
        }
        Rows {
            values,
            norms: squared_row_norms(m),
        }
    }

    fn from_f32(values: Mat<f32>) -> Rows {
        let norms = squared_row_norms(values.as_ref());
        Rows { values, norms }
    }

    /// The rows `order[i]`, in that order.
    fn gather(&self, order: &[u32]) -> Rows {
        Rows {
            values: Mat::from_fn(order.len(), self.values.ncols(), |i, j| {
                self.values[(order[i] as usize, j)]
            }),
            norms: order.iter().map(|&i| self.norms[i as usize]).collect(),
        }
    }

    fn len(&self) -> usize {
        self.values.nrows()
    }

    /// The rows one after another (the fused kernels' layout).
    fn row_major(&self) -> Vec<f32> {
        let (n, dim) = (self.values.nrows(), self.values.ncols());
        let mut out = vec![0f32; n * dim];
        for j in 0..dim {
            for (i, &x) in self.values.col(j).iter().enumerate() {
                out[i * dim + j] = x;
            }
        }
        out
    }

    /// The first `dims` coordinates of every row.
    fn leading(&self, dims: usize) -> Rows {
        let dims = dims.min(self.values.ncols());
        Rows::from_f32(self.values.as_ref().subcols(0, dims).to_owned())
    }
}

/// Each row's `Σ x²`, summed in f64 over its coordinates in order (the norms every bound is
/// taken from), column by column as the matrix is stored (element by element across the
/// columns took 0.034 s of a lion match's searches, this 0.021 s).
fn squared_row_norms<T: Copy + Into<f64>>(m: MatRef<'_, T>) -> Vec<f32> {
    let mut norms = vec![0f64; m.nrows()];
    for j in 0..m.ncols() {
        for (&x, norm) in m.col(j).iter().zip(&mut norms) {
            *norm += x.into().powi(2);
        }
    }
    norms.into_iter().map(|x| x as f32).collect()
}

/// `Σ x²` of the first `cuts[c]` of `values` for each cut (ascending), summed in f64 in
/// order: one running sum, read at each cut.
fn squared_norms_at(mut values: impl Iterator<Item = f64>, cuts: &[usize]) -> Vec<f64> {
    let (mut sum, mut taken) = (0.0, 0);
    cuts.iter()
        .map(|&cut| {
            for x in values.by_ref().take(cut - taken) {
                sum += x.powi(2);
            }
            taken = cut;
            sum
        })
        .collect()
}

/// Threads for `tasks` pieces of work: the cores this thread may use (all, or the cap a
/// caller set, as for the solvers).
fn threads(tasks: usize) -> usize {
    crate::eigen::available_cores().min(tasks).max(1)
}

/// `tile = a[rows] · b[cols]ᵀ`.
fn products(tile: &mut Mat<f32>, a: MatRef<'_, f32>, b: MatRef<'_, f32>) {
    let t = tile.as_mut().submatrix_mut(0, 0, a.nrows(), b.nrows());
    matmul(t, Accum::Replace, a, b.transpose(), 1.0f32, Par::Seq);
}

/// Every query against every point, the queries split over the cores: by the fused kernel
/// where the CPU has one, else in tiles.
fn brute_force(q: &Rows, p: &Rows, seeds: Option<&[u32]>) -> Vec<u32> {
    brute_force_with(crate::simd::detected(), q, p, seeds)
}

/// [`brute_force`] by the kernel of level `kernel` (at `Baseline`: the tiles, which do not
/// prune).
fn brute_force_with(kernel: Simd, q: &Rows, p: &Rows, seeds: Option<&[u32]>) -> Vec<u32> {
    if kernel == Simd::Baseline {
        return brute_force_tiles(q, p);
    }
    if let Some(seeds) = seeds {
        // The queries in the order of their seeds, so that each group of 8 looks near one
        // place and its blocks elsewhere can be skipped for all of them (a renumbered
        // target's sample is scattered over the shape in its own order).
        let mut order: Vec<u32> = (0..q.len() as u32).collect();
        order.sort_by_key(|&i| seeds[i as usize]);
        if !order.is_sorted() {
            let sorted: Vec<u32> = order.iter().map(|&i| seeds[i as usize]).collect();
            let found = brute_force_ordered(kernel, &q.gather(&order), p, Some(&sorted));
            let mut out = vec![0u32; q.len()];
            for (&i, f) in order.iter().zip(found) {
                out[i as usize] = f;
            }
            return out;
        }
    }
    brute_force_ordered(kernel, q, p, seeds)
}

/// [`brute_force_with`] for the queries in the order given.
fn brute_force_ordered(kernel: Simd, q: &Rows, p: &Rows, seeds: Option<&[u32]>) -> Vec<u32> {
    let (nq, dim) = (q.len(), q.values.ncols());
    let blocks = Blocks::new(p.values.as_ref(), &p.norms, std::iter::once(0..p.len()));
    let rows = q.row_major();
    let bounds = seeds.map(|s| Bounds::new(q, p, &rows, &blocks.cuts, s));
    let mut out = vec![0u32; nq];
    let per = nq.div_ceil(threads(nq.div_ceil(QUERY_TILE)));
    // Points a chunk at a time, small enough to stay in L2 while all of a thread's queries
    // pass over them.
    let chunk = (256 * 1024 / (dim.max(1) * kernel::LANES * 4)).max(1);
    std::thread::scope(|scope| {
        for (t, part) in out.chunks_mut(per.max(1)).enumerate() {
            let (blocks, rows, bounds) = (&blocks, &rows, &bounds);
            scope.spawn(move || {
                let (start, m) = (t * per, part.len());
                let mut best = vec![f32::INFINITY; m];
                let mut slot = vec![u32::MAX; m];
                let prune = bounds.as_ref().map(|b| b.part(start..start + m));
                for b0 in (0..blocks.count()).step_by(chunk) {
                    let b1 = (b0 + chunk).min(blocks.count());
                    let queries = &rows[start * dim..(start + m) * dim];
                    fold_nearest(
                        kernel,
                        queries,
                        blocks,
                        b0..b1,
                        &mut best,
                        &mut slot,
                        prune.as_ref(),
                    );
                }
                for (o, &s) in part.iter_mut().zip(&slot) {
                    *o = blocks.ids[s as usize];
                }
            });
        }
    });
    out
}

/// Each query's [`Prune`] terms: its norms up to each cut less its norm, its seed's value
/// plus the rounding margin, the margin.
struct Bounds {
    /// Offsets per query: one per cut.
    cuts: usize,
    offset: Vec<f32>,
    seed_limit: Vec<f32>,
    margin: Vec<f32>,
}

impl Bounds {
    fn new(q: &Rows, p: &Rows, rows: &[f32], cuts: &[usize], seeds: &[u32]) -> Bounds {
        let dim = q.values.ncols();
        let largest = p.norms.iter().copied().fold(0f32, f32::max);
        let (mut offset, mut seed_limit, mut margin) = (Vec::new(), Vec::new(), Vec::new());
        for (i, &seed) in seeds.iter().enumerate() {
            let row = &rows[i * dim..(i + 1) * dim];
            for head_norm in squared_norms_at(row.iter().map(|&x| f64::from(x)), cuts) {
                offset.push((head_norm - f64::from(q.norms[i])) as f32);
            }
            // Both the bound and the values it is held against are f32 sums of d products:
            // four times the rounding allowance of a distance, on the largest norms.
            let m = 4.0 * ROUNDING * (q.norms[i] + largest);
            let s = seed as usize;
            let dot: f64 = (0..dim)
                .map(|j| f64::from(row[j]) * f64::from(p.values[(s, j)]))
                .sum();
            seed_limit.push((f64::from(p.norms[s]) - 2.0 * dot) as f32 + m);
            margin.push(m);
        }
        Bounds {
            cuts: cuts.len(),
            offset,
            seed_limit,
            margin,
        }
    }

    fn part(&self, range: std::ops::Range<usize>) -> Prune<'_> {
        Prune {
            offset: &self.offset[range.start * self.cuts..range.end * self.cuts],
            seed_limit: &self.seed_limit[range.clone()],
            margin: &self.margin[range],
        }
    }
}

/// [`brute_force`] in cache-sized tiles of products (any CPU).
fn brute_force_tiles(q: &Rows, p: &Rows) -> Vec<u32> {
    let (nq, np) = (q.len(), p.len());
    let mut out = vec![0u32; nq];
    let per = nq.div_ceil(threads(nq.div_ceil(QUERY_TILE)));
    std::thread::scope(|scope| {
        for (t, chunk) in out.chunks_mut(per.max(1)).enumerate() {
            scope.spawn(move || {
                let start = t * per;
                let mut tile = Mat::<f32>::zeros(POINT_TILE, QUERY_TILE);
                let mut best = [f32::INFINITY; QUERY_TILE];
                let mut index = [0u32; QUERY_TILE];
                for q0 in (0..chunk.len()).step_by(QUERY_TILE) {
                    let rows = QUERY_TILE.min(chunk.len() - q0);
                    best.fill(f32::INFINITY);
                    for p0 in (0..np).step_by(POINT_TILE) {
                        let cols = POINT_TILE.min(np - p0);
                        products(
                            &mut tile,
                            p.values.as_ref().subrows(p0, cols),
                            q.values.as_ref().subrows(start + q0, rows),
                        );
                        scan(
                            &tile,
                            &p.norms[p0..p0 + cols],
                            p0 as u32,
                            &mut best[..rows],
                            &mut index[..rows],
                        );
                    }
                    chunk[q0..q0 + rows].copy_from_slice(&index[..rows]);
                }
            });
        }
    });
    out
}

/// Folds a tile of products into the running nearest points. The tile is points × queries
/// (column i: query i's products with the tile's points, contiguous); `best` holds
/// `‖p‖² − 2q·p` (the squared distance less ‖q‖²) and `index` its point, for
/// `best.len()` queries. Ties go to the lowest index.
fn scan(tile: &Mat<f32>, norms: &[f32], first: u32, best: &mut [f32], index: &mut [u32]) {
    let points = norms.len();
    for (i, (b, ix)) in best.iter_mut().zip(index.iter_mut()).enumerate() {
        let col = &tile
            .col(i)
            .try_as_col_major()
            .expect("a tile column is contiguous")
            .as_slice()[..points];
        let least = least_distance(col, norms);
        if least < *b {
            *b = least;
            let at = col
                .iter()
                .zip(norms)
                .position(|(&x, &n)| n - 2.0 * x == least)
                .expect("the least value is in the column");
            *ix = first + at as u32;
        }
    }
}

/// `min_c (norms[c] − 2·products[c])`, in independent lanes so that it vectorises (a
/// scan along the queries instead was as slow as the products themselves).
fn least_distance(products: &[f32], norms: &[f32]) -> f32 {
    const LANES: usize = 16;
    let mut lanes = [f32::INFINITY; LANES];
    let whole = products.len() / LANES * LANES;
    for (x, n) in products[..whole]
        .chunks_exact(LANES)
        .zip(norms[..whole].chunks_exact(LANES))
    {
        for l in 0..LANES {
            let d = n[l] - 2.0 * x[l];
            lanes[l] = if d < lanes[l] { d } else { lanes[l] };
        }
    }
    let rest = products[whole..]
        .iter()
        .zip(&norms[whole..])
        .map(|(&x, &n)| n - 2.0 * x);
    lanes.into_iter().chain(rest).fold(f32::INFINITY, f32::min)
}

/// The points in clusters: sorted so that each cluster's rows are contiguous, with each
/// cluster's centre (its members' mean) and radius (its farthest member from the centre).
struct Clusters {
    /// The points, cluster by cluster.
    points: Rows,
    /// Original index of each sorted point.
    original: Vec<u32>,
    /// Cluster c's points are `start[c]..start[c + 1]`.
    start: Vec<usize>,
    centres: Rows,
    radii: Vec<f32>,
    /// The level of the kernel that scans the clusters (`Baseline`: the tiles), and for a
    /// fused one the points in its blocks (a cluster's in blocks of their own).
    kernel: Simd,
    blocks: Option<Blocks>,
}

impl Clusters {
    /// Voronoi cells of every `stride`-th point (a spread sample whatever the numbering's
    /// order, since cells follow the points, not their indices).
    fn new(p: &Rows, kernel: Simd) -> Clusters {
        let (np, dim) = (p.len(), p.values.ncols());
        let count = (np / POINTS_PER_CLUSTER).max(1);
        let seeds: Vec<u32> = (0..count).map(|c| (c * np / count) as u32).collect();
        let low = p.leading(GROUPING_DIMS);
        let cell = brute_force(&low, &low.gather(&seeds), None);
        let (original, start) = bucket(&cell, count);
        // Empty cells (a seed nearer another seed's duplicate) dropped.
        let start: Vec<usize> = std::iter::once(0)
            .chain(start[1..].iter().copied().filter({
                let mut last = 0;
                move |&s| {
                    let keep = s > last;
                    last = s;
                    keep
                }
            }))
            .collect();
        let points = p.gather(&original);
        let clusters = start.len() - 1;
        let mut centres = Mat::<f32>::zeros(clusters, dim);
        let mut radii = vec![0f32; clusters];
        for c in 0..clusters {
            let (a, b) = (start[c], start[c + 1]);
            for j in 0..dim {
                let sum: f64 = (a..b).map(|i| f64::from(points.values[(i, j)])).sum();
                centres[(c, j)] = (sum / (b - a) as f64) as f32;
            }
            let far = (a..b)
                .map(|i| {
                    (0..dim)
                        .map(|j| f64::from(points.values[(i, j)] - centres[(c, j)]).powi(2))
                        .sum::<f64>()
                })
                .fold(0.0f64, f64::max);
            // Rounded up: the bound must not exclude a member.
            radii[c] = (far.sqrt() * (1.0 + 1e-6)) as f32;
        }
        let blocks = (kernel != Simd::Baseline).then(|| {
            Blocks::new(
                points.values.as_ref(),
                &points.norms,
                (0..clusters).map(|c| start[c]..start[c + 1]),
            )
        });
        Clusters {
            points,
            original,
            start,
            centres: Rows::from_f32(centres),
            radii,
            kernel,
            blocks,
        }
    }

    fn len(&self) -> usize {
        self.radii.len()
    }
}

/// The pruned search (see the module's documentation).
fn clustered(q: &Rows, p: &Rows) -> Vec<u32> {
    clustered_with(crate::simd::detected(), q, p)
}

fn clustered_with(kernel: Simd, q: &Rows, p: &Rows) -> Vec<u32> {
    let clusters = Clusters::new(p, kernel);
    let home = brute_force(
        &q.leading(GROUPING_DIMS),
        &clusters.centres.leading(GROUPING_DIMS),
        None,
    );
    let (by_home, home_start) = bucket(&home, clusters.len());
    // Tasks: runs of at most QUERY_TILE queries sharing a nearest cluster.
    let mut tasks = Vec::new();
    for c in 0..clusters.len() {
        let (a, b) = (home_start[c], home_start[c + 1]);
        tasks.extend(
            (a..b)
                .step_by(QUERY_TILE)
                .map(|s| (s, (s + QUERY_TILE).min(b))),
        );
    }
    let next = AtomicUsize::new(0);
    let found: Vec<Vec<(u32, u32)>> = std::thread::scope(|scope| {
        let workers: Vec<_> = (0..threads(tasks.len()))
            .map(|_| {
                let (next, tasks, by_home, clusters) = (&next, &tasks, &by_home, &clusters);
                scope.spawn(move || {
                    let mut search = GroupSearch::new(clusters);
                    let mut out = Vec::new();
                    loop {
                        let t = next.fetch_add(1, Ordering::Relaxed);
                        let Some(&(a, b)) = tasks.get(t) else { break };
                        let group = &by_home[a..b];
                        let nearest = search.run(&q.gather(group));
                        out.extend(group.iter().zip(nearest).map(|(&qi, &pi)| (qi, pi)));
                    }
                    out
                })
            })
            .collect();
        workers
            .into_iter()
            .map(|w| w.join().expect("a nearest-neighbour worker panicked"))
            .collect()
    });
    let mut out = vec![0u32; q.len()];
    for (qi, pi) in found.into_iter().flatten() {
        out[qi as usize] = clusters.original[pi as usize];
    }
    out
}

/// One worker's buffers for searching groups of queries against the clusters.
struct GroupSearch<'a> {
    clusters: &'a Clusters,
    tile: Mat<f32>,
    centre_tile: Mat<f32>,
    /// Per cluster: the group's smallest lower bound on a member's distance.
    least_bound: Vec<(f32, u32)>,
    best: Vec<f32>,
    index: Vec<u32>,
}

impl<'a> GroupSearch<'a> {
    fn new(clusters: &'a Clusters) -> GroupSearch<'a> {
        GroupSearch {
            clusters,
            tile: Mat::zeros(POINT_TILE, QUERY_TILE),
            centre_tile: Mat::zeros(QUERY_TILE, clusters.len()),
            least_bound: Vec::with_capacity(clusters.len()),
            best: vec![0.0; QUERY_TILE],
            index: vec![0; QUERY_TILE],
        }
    }

    /// The nearest point (an index into the sorted points) of each of ≤ QUERY_TILE queries.
    fn run(&mut self, g: &Rows) -> &[u32] {
        let (m, cl) = (g.len(), self.clusters);
        products(
            &mut self.centre_tile,
            g.values.as_ref(),
            cl.centres.values.as_ref(),
        );
        // Lower bound of query i's distance to any member of cluster c:
        // ‖q − μ‖ − r, with ‖q − μ‖ rounded down by the products' rounding.
        let bound = |tile: &Mat<f32>, i: usize, c: usize| -> f32 {
            let (qn, cn) = (g.norms[i], cl.centres.norms[c]);
            let squared = qn + cn - 2.0 * tile[(i, c)] - ROUNDING * (qn + cn);
            squared.max(0.0).sqrt() - cl.radii[c]
        };
        self.least_bound.clear();
        for c in 0..cl.len() {
            let least = (0..m)
                .map(|i| bound(&self.centre_tile, i, c))
                .fold(f32::INFINITY, f32::min);
            self.least_bound.push((least, c as u32));
        }
        self.least_bound
            .sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let (best, index) = (&mut self.best[..m], &mut self.index[..m]);
        best.fill(f32::INFINITY);
        index.fill(u32::MAX);
        let rows = if cl.blocks.is_some() {
            g.row_major()
        } else {
            Vec::new()
        };
        // The largest of the group's current nearest distances, widened by rounding.
        let reach = |best: &[f32]| -> Vec<f32> {
            best.iter()
                .zip(&g.norms)
                .map(|(&b, &qn)| {
                    let squared = b + qn;
                    // ‖p‖² ≤ 2‖q‖² + 2‖q − p‖²: the rounding of this product.
                    (squared + ROUNDING * (3.0 * qn + 2.0 * squared.abs()))
                        .max(0.0)
                        .sqrt()
                })
                .collect()
        };
        let mut radius = vec![f32::INFINITY; m];
        for &(least, c) in &self.least_bound {
            let c = c as usize;
            if least > radius.iter().copied().fold(0.0f32, f32::max) {
                break; // every later cluster is at least as far for every query
            }
            if least > 0.0 && (0..m).all(|i| bound(&self.centre_tile, i, c) > radius[i]) {
                continue;
            }
            if let Some(blocks) = &cl.blocks {
                let range = blocks.start[c]..blocks.start[c + 1];
                fold_nearest(cl.kernel, &rows, blocks, range, best, index, None);
            } else {
                let (a, b) = (cl.start[c], cl.start[c + 1]);
                for p0 in (a..b).step_by(POINT_TILE) {
                    let cols = POINT_TILE.min(b - p0);
                    products(
                        &mut self.tile,
                        cl.points.values.as_ref().subrows(p0, cols),
                        g.values.as_ref(),
                    );
                    scan(
                        &self.tile,
                        &cl.points.norms[p0..p0 + cols],
                        p0 as u32,
                        best,
                        index,
                    );
                }
            }
            radius = reach(best);
        }
        // The fused kernel's answers are slots of the blocks: their sorted points.
        if let Some(blocks) = &cl.blocks {
            for i in index.iter_mut() {
                *i = blocks.ids[*i as usize];
            }
        }
        &self.index[..m]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::random::SplitMix64;

    fn brute_check(queries: &Mat<f64>, points: &Mat<f64>, found: &[u32]) {
        let dim = queries.ncols();
        let distance = |q: usize, p: usize| {
            (0..dim)
                .map(|d| (queries[(q, d)] - points[(p, d)]).powi(2))
                .sum::<f64>()
        };
        for (q, &p) in found.iter().enumerate() {
            let least = (0..points.nrows())
                .map(|p| distance(q, p))
                .fold(f64::INFINITY, f64::min);
            // f32 products: a neighbour within rounding of the nearest counts as it.
            assert!(
                distance(q, p as usize) <= least + 1e-5 * (1.0 + least),
                "query {q}: point {p} at {} against {least}",
                distance(q, p as usize)
            );
        }
    }

    /// Coordinate `d` of a surface wound through the dimensions (what an embedding looks
    /// like), at parameters `s` and `t`.
    fn surface(s: f64, t: f64, d: usize) -> f64 {
        let f = (d / 2 + 1) as f64;
        if d.is_multiple_of(2) {
            (f * s).cos() + 0.3 * (f * t).sin()
        } else {
            (f * s).sin() * t
        }
    }

    /// The kernels this CPU can run: the tiles (`Baseline`) always, the fused ones it
    /// supports.
    fn kernels() -> Vec<Simd> {
        match crate::simd::detected() {
            Simd::Avx512 => vec![Simd::Baseline, Simd::Avx2, Simd::Avx512],
            Simd::Avx2 => vec![Simd::Baseline, Simd::Avx2],
            Simd::Baseline => vec![Simd::Baseline],
        }
    }

    #[test]
    fn cuts_start_at_an_eighth_and_double_below_the_dimension() {
        assert_eq!(kernel::cuts(4), Vec::<usize>::new());
        assert_eq!(kernel::cuts(8), Vec::<usize>::new());
        assert_eq!(kernel::cuts(9), vec![8]);
        assert_eq!(kernel::cuts(40), vec![8, 16, 32]);
        assert_eq!(kernel::cuts(100), vec![16, 32, 64]);
    }

    #[test]
    fn brute_force_finds_the_nearest_point_with_every_kernel() {
        // Sizes that leave partial tiles, blocks, query groups and chunks, under the
        // clustered search's minimum; a point repeated to check ties go to the lower index.
        let (nq, np, dim) = (300, POINT_TILE + 77, 7);
        let mut random = SplitMix64(5);
        let mut queries = Mat::from_fn(nq, dim, |_, _| random.next_f64());
        let mut points = Mat::from_fn(np, dim, |_, _| random.next_f64());
        for d in 0..dim {
            points[(np - 1, d)] = points[(40, d)];
            queries[(0, d)] = points[(40, d)];
        }
        let (q, p) = (Rows::new(queries.as_ref()), Rows::new(points.as_ref()));
        for kernel in kernels() {
            let found = brute_force_with(kernel, &q, &p, None);
            brute_check(&queries, &points, &found);
            assert!(
                !found.contains(&(np as u32 - 1)),
                "{kernel:?}: the tie went to the later copy"
            );
        }
        let found = nearest_rows(queries.as_ref(), points.as_ref());
        brute_check(&queries, &points, &found);
    }

    /// Seeds only bound the search: with good seeds (the answer itself), bad ones (the
    /// farthest point) or random ones, every fused kernel finds exactly what it finds
    /// unseeded, ties included (a point repeated), on an embedding-like surface at 9, 40 and
    /// 95 dimensions (cuts at 8; 8, 16, 32; 12, 24, 48); pruning too much — by a limit 1
    /// lower, or at the last cut only by one 0.1 lower — fails it.
    #[test]
    fn seeded_searches_find_what_unseeded_ones_find() {
        let mut random = SplitMix64(23);
        for dim in [9, 40, 95] {
            let mut points = Mat::from_fn(3001, dim, |i, d| {
                surface(i as f64 * 0.002, (i % 50) as f64 / 50.0, d)
            });
            let queries = Mat::from_fn(1003, dim, |i, d| {
                surface(i as f64 * 0.0059 + 0.0003, (i % 37) as f64 / 37.0, d)
                    + 0.01 * (random.next_f64() - 0.5)
            });
            for d in 0..dim {
                points[(3000, d)] = points[(1200, d)];
            }
            let (q, p) = (Rows::new(queries.as_ref()), Rows::new(points.as_ref()));
            for kernel in kernels().into_iter().filter(|&k| k != Simd::Baseline) {
                let plain = brute_force_with(kernel, &q, &p, None);
                brute_check(&queries, &points, &plain);
                let farthest: Vec<u32> = (0..q.len())
                    .map(|i| {
                        let d = |j: usize| {
                            (0..dim)
                                .map(|c| (queries[(i, c)] - points[(j, c)]).powi(2))
                                .sum::<f64>()
                        };
                        (0..p.len()).max_by(|&a, &b| d(a).total_cmp(&d(b))).unwrap() as u32
                    })
                    .collect();
                let random_seeds: Vec<u32> = (0..q.len())
                    .map(|_| (random.next_f64() * p.len() as f64) as u32 % p.len() as u32)
                    .collect();
                for (name, seeds) in [
                    ("the answers", plain.clone()),
                    ("the farthest points", farthest),
                    ("random points", random_seeds),
                ] {
                    let seeded = brute_force_with(kernel, &q, &p, Some(&seeds));
                    assert!(
                        seeded == plain,
                        "{kernel:?}, {dim} coordinates, seeded by {name}: {} queries differ",
                        seeded.iter().zip(&plain).filter(|(a, b)| a != b).count()
                    );
                }
            }
        }
    }

    #[test]
    fn the_clustered_search_is_exact_on_a_surface_and_on_structureless_points() {
        // Points on a surface wound through 40 dimensions (what an embedding looks like) with
        // queries near it, and uniform random points (where clusters prune nothing): both
        // must agree with brute force, with every kernel. (Sizes under `nearest_rows`'
        // threshold for the clustered search, so it is called directly.)
        let mut random = SplitMix64(11);
        let dim = 40;
        let points = Mat::from_fn(5000, dim, |i, d| {
            surface(i as f64 * 0.00125, (i % 50) as f64 / 50.0, d)
        });
        let queries = Mat::from_fn(3000, dim, |i, d| {
            surface(i as f64 * 0.0021 + 0.0003, (i % 37) as f64 / 37.0, d)
                + 0.05 * random.next_f64()
        });
        let uniform_points = Mat::from_fn(4100, 12, |_, _| random.next_f64());
        let uniform_queries = Mat::from_fn(700, 12, |_, _| random.next_f64());
        for kernel in kernels() {
            for (queries, points) in [(&queries, &points), (&uniform_queries, &uniform_points)] {
                let found = clustered_with(
                    kernel,
                    &Rows::new(queries.as_ref()),
                    &Rows::new(points.as_ref()),
                );
                brute_check(queries, points, &found);
            }
        }
    }
}
