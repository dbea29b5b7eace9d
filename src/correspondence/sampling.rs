//! Vertex samples spread over a shape, independent of its numbering, placement and scale:
//! farthest points (every prefix spread evenly: the target vertices ZoomOut's intermediate
//! steps map) and a grid sample (O(N): the source vertices they map onto).

use super::bucket;
use crate::geodesic::mean_edge_length;
use crate::mesh::{TriMesh, dot, sub};
use std::collections::HashMap;

/// About `count` or more of a mesh's vertices spread over it, in O(N) (farthest points would
/// cost far more for the candidates of a large mesh): the vertex nearest the centre of each
/// occupied cell of a grid whose cells are as wide as a patch of area/count, from the
/// bounding box's corner, so the sample depends neither on the numbering nor on the
/// placement or scale (only a rotation changes which vertices it holds). None: all vertices,
/// where fewer than twice `count` are there.
pub fn grid_sample(mesh: &TriMesh, area: f64, count: usize) -> Option<Vec<u32>> {
    let p = &mesh.positions;
    if count == 0 || p.len() <= 2 * count {
        return None;
    }
    let width = (area / count as f64).sqrt();
    let low = [0, 1, 2].map(|d| p.iter().map(|x| x[d]).fold(f64::INFINITY, f64::min));
    let mut nearest: HashMap<[i64; 3], (f64, u32)> = HashMap::with_capacity(2 * count);
    for (v, x) in p.iter().enumerate() {
        let cell = [0, 1, 2].map(|d| ((x[d] - low[d]) / width).floor());
        let offset = [0, 1, 2].map(|d| (x[d] - low[d]) / width - cell[d] - 0.5);
        let distance = dot(offset, offset);
        let key = cell.map(|c| c as i64);
        let entry = nearest.entry(key).or_insert((f64::INFINITY, v as u32));
        if distance < entry.0 {
            *entry = (distance, v as u32);
        }
    }
    let mut out: Vec<u32> = nearest.into_values().map(|(_, v)| v).collect();
    out.sort_unstable();
    Some(out)
}

/// For every vertex, a vertex of `sample` a few edges from it (breadth first from the whole
/// sample at once, over the mesh's edges): where a vertex's match is first looked for when
/// only the sample's matches are known (the first of the sample where no path leads there).
pub fn nearest_in_sample(mesh: &TriMesh, sample: &[u32]) -> Vec<u32> {
    let n = mesh.num_vertices();
    let (offsets, neighbours) = mesh.vertex_neighbours();
    let mut home = vec![u32::MAX; n];
    let mut queue = std::collections::VecDeque::with_capacity(n);
    for &v in sample {
        home[v as usize] = v;
        queue.push_back(v);
    }
    while let Some(v) = queue.pop_front() {
        for &w in &neighbours[offsets[v as usize]..offsets[v as usize + 1]] {
            if home[w as usize] == u32::MAX {
                home[w as usize] = home[v as usize];
                queue.push_back(w);
            }
        }
    }
    let fallback = sample.first().copied().unwrap_or(0);
    home.iter_mut()
        .filter(|h| **h == u32::MAX)
        .for_each(|h| *h = fallback);
    home
}

/// Up to `count` of a mesh's vertices in farthest-point order (in space, from the vertex
/// farthest from the centroid; among equally far ones the lowest index), so every prefix is
/// spread evenly over the shape and none depends on the vertex numbering, placement or scale.
///
/// A vertex's distance to the sample can only fall where the newest sample point is nearer
/// than it, inside a ball whose radius shrinks as the sample grows. The vertices are
/// bucketed in a grid, and a cell whose bounding box is farther from the new point than its
/// farthest vertex is skipped; a tournament tree over the cells gives the next farthest.
/// Each step touches a few cells instead of every vertex (4000 points of a 46k-vertex mesh:
/// the match's landmarks-and-sample phase fell from 1.2 to 0.9 s). The order is the
/// exhaustive search's, exactly.
pub fn farthest_points(mesh: &TriMesh, count: usize) -> Vec<u32> {
    let p = &mesh.positions;
    let n = p.len();
    let count = count.min(n);
    if count == 0 {
        return Vec::new();
    }
    let first = first_point(p);
    let mut nearest: Vec<f64> = p.iter().map(|x| squared(*x, p[first])).collect();
    let cells = Cells::new(mesh);
    let mut tree = Tournament::new(cells.len());
    for c in 0..cells.len() {
        tree.set(c, cells.farthest(c, &nearest));
    }
    let mut out = vec![first as u32];
    while out.len() < count {
        let (reach, next) = tree.best();
        out.push(next);
        let x = p[next as usize];
        for c in cells.near(x, reach) {
            // Only vertices nearer to x than to the sample so far change; none of this cell's
            // can be where its box is at least as far as its farthest vertex.
            if cells.box_distance(c, x) >= tree.value(c) {
                continue;
            }
            for &v in cells.members(c) {
                let d = squared(p[v as usize], x);
                if d < nearest[v as usize] {
                    nearest[v as usize] = d;
                }
            }
            tree.set(c, cells.farthest(c, &nearest));
        }
    }
    out
}

/// The vertex farthest from the centroid (the lowest index among equals).
fn first_point(p: &[[f64; 3]]) -> usize {
    let n = p.len();
    let centre = [0, 1, 2].map(|d| p.iter().map(|x| x[d]).sum::<f64>() / n as f64);
    (0..n)
        .max_by(|&a, &b| {
            squared(p[a], centre)
                .total_cmp(&squared(p[b], centre))
                .then(b.cmp(&a))
        })
        .expect("a mesh with vertices")
}

fn squared(a: [f64; 3], b: [f64; 3]) -> f64 {
    let d = sub(a, b);
    dot(d, d)
}

/// Vertices bucketed in a uniform grid (cells about two mean edges wide), each occupied
/// cell with the bounding box of its vertices.
struct Cells {
    width: f64,
    low: [f64; 3],
    /// Cell c's vertices (ascending) are `order[start[c]..start[c + 1]]`.
    order: Vec<u32>,
    start: Vec<usize>,
    boxes: Vec<[[f64; 3]; 2]>,
    /// Grid coordinates of each occupied cell, and the cell at each.
    coords: Vec<[i64; 3]>,
    at: HashMap<[i64; 3], usize>,
}

impl Cells {
    fn new(mesh: &TriMesh) -> Cells {
        let p = &mesh.positions;
        let low = [0, 1, 2].map(|d| p.iter().map(|x| x[d]).fold(f64::INFINITY, f64::min));
        let high = [0, 1, 2].map(|d| p.iter().map(|x| x[d]).fold(f64::NEG_INFINITY, f64::max));
        let extent = (0..3).map(|d| high[d] - low[d]).fold(0.0, f64::max);
        let mean_edge = mean_edge_length(mesh);
        // Two mean edges, but never so fine that the grid's side passes ~2^20 cells.
        let width = (2.0 * mean_edge).max(extent * 1e-6).max(f64::MIN_POSITIVE);
        let mut at: HashMap<[i64; 3], usize> = HashMap::new();
        let mut coords = Vec::new();
        let cell_of: Vec<u32> = p
            .iter()
            .map(|x| {
                let key = [0, 1, 2].map(|d| ((x[d] - low[d]) / width).floor() as i64);
                *at.entry(key).or_insert_with(|| {
                    coords.push(key);
                    coords.len() - 1
                }) as u32
            })
            .collect();
        let (order, start) = bucket(&cell_of, coords.len());
        let mut boxes = vec![[[f64::INFINITY; 3], [f64::NEG_INFINITY; 3]]; coords.len()];
        for (v, &c) in cell_of.iter().enumerate() {
            for d in 0..3 {
                boxes[c as usize][0][d] = boxes[c as usize][0][d].min(p[v][d]);
                boxes[c as usize][1][d] = boxes[c as usize][1][d].max(p[v][d]);
            }
        }
        Cells {
            width,
            low,
            order,
            start,
            boxes,
            coords,
            at,
        }
    }

    fn len(&self) -> usize {
        self.coords.len()
    }

    fn members(&self, c: usize) -> &[u32] {
        &self.order[self.start[c]..self.start[c + 1]]
    }

    /// The cell's farthest vertex from the sample: (squared distance, lowest such index).
    fn farthest(&self, c: usize, nearest: &[f64]) -> (f64, u32) {
        let mut best = (f64::NEG_INFINITY, u32::MAX);
        for &v in self.members(c) {
            if nearest[v as usize] > best.0 {
                best = (nearest[v as usize], v);
            }
        }
        best
    }

    /// Squared distance from x to the cell's box, never above x's distance to a member:
    /// each axis' gap is no larger than that member's, in floating point too, and the sum is
    /// taken in `dot`'s order.
    fn box_distance(&self, c: usize, x: [f64; 3]) -> f64 {
        let [lo, hi] = self.boxes[c];
        let gap = [0, 1, 2].map(|d| {
            if x[d] < lo[d] {
                lo[d] - x[d]
            } else if x[d] > hi[d] {
                x[d] - hi[d]
            } else {
                0.0
            }
        });
        dot(gap, gap)
    }

    /// The occupied cells that may hold a vertex within √`squared_radius` of x: those in the
    /// grid's box around the ball, or every cell where that box has more cells than exist.
    fn near(&self, x: [f64; 3], squared_radius: f64) -> Vec<usize> {
        let r = squared_radius.sqrt() / self.width + 1.0;
        let centre = [0, 1, 2].map(|d| (x[d] - self.low[d]) / self.width);
        let from = centre.map(|c| (c - r).floor());
        let to = centre.map(|c| (c + r).floor());
        let span: f64 = (0..3).map(|d| to[d] - from[d] + 1.0).product();
        if !(span < self.len() as f64) {
            return (0..self.len()).collect();
        }
        let (from, to) = (from.map(|c| c as i64), to.map(|c| c as i64));
        let mut out = Vec::new();
        for i in from[0]..=to[0] {
            for j in from[1]..=to[1] {
                for k in from[2]..=to[2] {
                    if let Some(&c) = self.at.get(&[i, j, k]) {
                        out.push(c);
                    }
                }
            }
        }
        out
    }
}

/// The maximum of per-cell (value, index) pairs — larger value, then lower index — kept
/// under updates of single cells in O(log cells).
struct Tournament {
    leaves: usize,
    nodes: Vec<(f64, u32)>,
}

impl Tournament {
    const EMPTY: (f64, u32) = (f64::NEG_INFINITY, u32::MAX);

    fn new(cells: usize) -> Tournament {
        let leaves = cells.next_power_of_two();
        Tournament {
            leaves,
            nodes: vec![Self::EMPTY; 2 * leaves],
        }
    }

    fn better(a: (f64, u32), b: (f64, u32)) -> (f64, u32) {
        if a.0 > b.0 || (a.0 == b.0 && a.1 < b.1) {
            a
        } else {
            b
        }
    }

    fn set(&mut self, cell: usize, value: (f64, u32)) {
        let mut i = self.leaves + cell;
        self.nodes[i] = value;
        while i > 1 {
            i /= 2;
            self.nodes[i] = Self::better(self.nodes[2 * i], self.nodes[2 * i + 1]);
        }
    }

    fn value(&self, cell: usize) -> f64 {
        self.nodes[self.leaves + cell].0
    }

    /// The farthest vertex: (its squared distance to the sample, its index).
    fn best(&self) -> (f64, u32) {
        self.nodes[1]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every vertex's home is a sample vertex at its least number of edges from the sample
    /// (checked against a breadth-first search from each sample vertex), the sample its own.
    #[test]
    fn every_vertex_is_homed_at_a_nearest_sample_vertex_in_edges() {
        let mesh = crate::mesh::icosphere(3);
        let sample: Vec<u32> = (0..mesh.num_vertices() as u32).step_by(37).collect();
        let home = nearest_in_sample(&mesh, &sample);
        let (offsets, neighbours) = mesh.vertex_neighbours();
        let hops_from = |s: u32| {
            let mut hops = vec![usize::MAX; mesh.num_vertices()];
            let mut queue = std::collections::VecDeque::from([s]);
            hops[s as usize] = 0;
            while let Some(v) = queue.pop_front() {
                for &w in &neighbours[offsets[v as usize]..offsets[v as usize + 1]] {
                    if hops[w as usize] == usize::MAX {
                        hops[w as usize] = hops[v as usize] + 1;
                        queue.push_back(w);
                    }
                }
            }
            hops
        };
        let hops: Vec<Vec<usize>> = sample.iter().map(|&s| hops_from(s)).collect();
        for (v, &h) in home.iter().enumerate() {
            let at = sample
                .iter()
                .position(|&s| s == h)
                .expect("a sample vertex");
            let least = hops.iter().map(|d| d[v]).min().unwrap();
            assert_eq!(hops[at][v], least, "vertex {v}");
        }
        for &s in &sample {
            assert_eq!(home[s as usize], s);
        }
    }

    /// The exhaustive search: every vertex's distance updated at every step.
    fn farthest_points_exhaustive(mesh: &TriMesh, count: usize) -> Vec<u32> {
        let p = &mesh.positions;
        let first = first_point(p);
        let mut nearest: Vec<f64> = p.iter().map(|x| squared(*x, p[first])).collect();
        let mut out = vec![first as u32];
        while out.len() < count.min(p.len()) {
            let next = (0..p.len())
                .max_by(|&a, &b| nearest[a].total_cmp(&nearest[b]).then(b.cmp(&a)))
                .unwrap();
            out.push(next as u32);
            for (v, x) in p.iter().enumerate() {
                nearest[v] = nearest[v].min(squared(*x, p[next]));
            }
        }
        out
    }

    #[test]
    fn farthest_points_follow_the_exhaustive_order_ties_included() {
        // An icosphere is full of exact ties; the jittered, stretched copy has none and
        // cells of uneven occupancy.
        let sphere = crate::mesh::icosphere(4);
        let mut stretched = sphere.clone();
        let mut random = crate::random::SplitMix64(3);
        for x in stretched.positions.iter_mut() {
            *x = [5.0 * x[0], x[1], 0.2 * x[2]].map(|c| c + 1e-3 * random.next_f64());
        }
        for mesh in [&sphere, &stretched] {
            let count = mesh.num_vertices() / 2;
            assert_eq!(
                farthest_points(mesh, count),
                farthest_points_exhaustive(mesh, count)
            );
        }
        assert_eq!(farthest_points(&sphere, 0), Vec::<u32>::new());
        assert_eq!(
            farthest_points(&sphere, 10 * sphere.num_vertices()).len(),
            sphere.num_vertices()
        );
    }

    #[test]
    fn a_grid_sample_spreads_over_the_shape_whatever_the_numbering_placement_or_scale() {
        let mesh = crate::mesh::icosphere(5);
        let (n, area, count) = (mesh.num_vertices(), mesh.area(), 1000);
        let sample = grid_sample(&mesh, area, count).expect("10,242 vertices are over 2 × 1000");
        assert!(
            (count..=3 * count).contains(&sample.len()),
            "{} vertices for about {count}",
            sample.len()
        );
        // Every vertex lies within two cell diagonals of a sampled one.
        let width = (area / count as f64).sqrt();
        let farthest = mesh
            .positions
            .iter()
            .map(|x| {
                sample
                    .iter()
                    .map(|&s| {
                        let d = sub(*x, mesh.positions[s as usize]);
                        dot(d, d).sqrt()
                    })
                    .fold(f64::INFINITY, f64::min)
            })
            .fold(0.0, f64::max);
        assert!(
            farthest <= 2.0 * 3f64.sqrt() * width,
            "{farthest} from the sample"
        );

        // Numbered backwards, scaled ×100 and shifted: the same points.
        let mut moved = mesh.clone();
        moved.positions = (0..n)
            .rev()
            .map(|v| mesh.positions[v].map(|x| 100.0 * x + 7.25))
            .collect();
        moved.faces = mesh
            .faces
            .iter()
            .map(|f| f.map(|v| (n - 1) as u32 - v))
            .collect();
        let mut again: Vec<u32> = grid_sample(&moved, moved.area(), count)
            .unwrap()
            .iter()
            .map(|&v| (n - 1) as u32 - v)
            .collect();
        again.sort_unstable();
        assert_eq!(again, sample);

        // Fewer than twice the count: every vertex.
        assert!(grid_sample(&mesh, area, n / 2 + 1).is_none());
    }
}
