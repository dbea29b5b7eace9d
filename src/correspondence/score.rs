//! Scoring a map against ground truth (the Princeton protocol, Kim et al. 2011): for every
//! target vertex, the geodesic distance on the source between the matched and the true
//! source vertex, ÷ √area(source); the share within 0.025, 0.05 and 0.1; and the share of
//! target vertices mapped closer to the mirror image of their truth than to their truth
//! (symmetric flips), where the source has a mirror plane.

use crate::error::{Error, Result};
use crate::geodesic::HeatGeodesics;
use crate::mesh::{TriMesh, dot, sub, vertex_principal_axes};
use serde::Serialize;

/// Thresholds of the reported shares.
pub const THRESHOLDS: [f64; 3] = [0.025, 0.05, 0.1];

/// How good a map is.
#[derive(Clone, Debug, Serialize)]
pub struct MapScore {
    /// Target vertices scored (those with a map entry and a truth).
    pub scored: usize,
    /// Mean geodesic error ÷ √area(source).
    pub mean_error: f64,
    /// Share of scored vertices within each of [`THRESHOLDS`].
    pub within: Vec<(f64, f64)>,
    /// The Princeton curve: share within 0, 0.01, …, 0.25.
    pub curve: Vec<(f64, f64)>,
    /// Share of scored vertices closer to their truth's mirror image than to their truth
    /// (None: the source has no mirror plane).
    pub flips: Option<f64>,
    /// The source's mirror plane's mean misfit ÷ √area (None: none found).
    pub mirror_misfit: Option<f64>,
}

/// A mirror plane is accepted when reflected vertices lie this close (mean, ÷ √area) to the
/// surface's own vertices.
const MIRROR_FIT: f64 = 0.02;

/// Scores `map` (target vertex → source vertex, −1: unmapped) against `truth` (the same form;
/// None: the identity) on the source mesh.
pub fn score_map(source: &TriMesh, map: &[i64], truth: Option<&[i64]>) -> Result<MapScore> {
    let n = source.num_vertices();
    if let Some(t) = truth
        && t.len() != map.len()
    {
        return Err(Error::InvalidRequest(format!(
            "the map has {} entries but the truth has {}: both need one per target vertex",
            map.len(),
            t.len()
        )));
    }
    let check = |what: &str, values: &[i64]| -> Result<()> {
        if let Some((j, &v)) = values
            .iter()
            .enumerate()
            .find(|(_, v)| **v < -1 || **v >= n as i64)
        {
            return Err(Error::InvalidRequest(format!(
                "{what} entry {j} is {v}, not a vertex of the source (0 to {})",
                n - 1
            )));
        }
        Ok(())
    };
    check("map", map)?;
    if let Some(t) = truth {
        check("truth", t)?;
    }
    let truth_of = |j: usize| -> i64 { truth.map_or(j as i64, |t| t[j]) };
    if truth.is_none() && map.len() > n {
        return Err(Error::InvalidRequest(format!(
            "without a truth the map is compared with the identity, but it has {} entries for a source of {n} vertices",
            map.len()
        )));
    }
    let pairs: Vec<(u32, u32)> = (0..map.len())
        .filter(|&j| map[j] >= 0 && truth_of(j) >= 0)
        .map(|j| (map[j] as u32, truth_of(j) as u32))
        .collect();
    if pairs.is_empty() {
        return Err(Error::InvalidRequest(
            "no target vertex has both a map entry and a truth".into(),
        ));
    }
    let scale = source.area().sqrt();
    let geodesics = HeatGeodesics::new(source)?;
    let errors = distances_between(&geodesics, &pairs)?;
    let errors: Vec<f64> = errors.iter().map(|d| d / scale).collect();
    let share = |x: f64| errors.iter().filter(|&&e| e <= x).count() as f64 / errors.len() as f64;
    let mirror = mirror_map(source);
    let (flips, misfit) = match &mirror {
        Some((m, misfit)) => {
            let mirrored: Vec<(u32, u32)> =
                pairs.iter().map(|&(a, t)| (a, m[t as usize])).collect();
            let to_mirror = distances_between(&geodesics, &mirrored)?;
            let flipped = errors
                .iter()
                .zip(&to_mirror)
                .filter(|&(&e, &d)| d / scale < e)
                .count();
            (Some(flipped as f64 / errors.len() as f64), Some(*misfit))
        }
        None => (None, None),
    };
    Ok(MapScore {
        scored: errors.len(),
        mean_error: errors.iter().sum::<f64>() / errors.len() as f64,
        within: THRESHOLDS.iter().map(|&x| (x, share(x))).collect(),
        curve: (0..=25)
            .map(|i| {
                let x = i as f64 * 0.01;
                (x, share(x))
            })
            .collect(),
        flips,
        mirror_misfit: misfit,
    })
}

/// Geodesic distance of each (a, b) pair, by distance fields from each distinct b.
fn distances_between(geodesics: &HeatGeodesics, pairs: &[(u32, u32)]) -> Result<Vec<f64>> {
    let mut sources: Vec<u32> = pairs.iter().map(|p| p.1).collect();
    sources.sort_unstable();
    sources.dedup();
    let column_of = |v: u32| sources.binary_search(&v).unwrap();
    let mut out = vec![0.0; pairs.len()];
    for chunk in sources.chunks(256) {
        let fields = geodesics.distances_from_each(chunk)?;
        let first = column_of(chunk[0]);
        for (i, &(a, b)) in pairs.iter().enumerate() {
            let c = column_of(b);
            if c >= first && c < first + chunk.len() {
                out[i] = fields[(a as usize, c - first)];
            }
        }
    }
    Ok(out)
}

/// The source's mirror map (each vertex's nearest vertex to its reflection) through the
/// best of the three planes through the area centroid normal to the principal axes, with
/// its mean misfit ÷ √area; None where no plane fits within 0.02 (mean, ÷ √area).
pub fn mirror_map(mesh: &TriMesh) -> Option<(Vec<u32>, f64)> {
    let n = mesh.num_vertices();
    if n < 4 {
        return None;
    }
    let p = &mesh.positions;
    let (centre, axes) = vertex_principal_axes(p);
    let grid = Grid::new(p);
    let scale = mesh.area().sqrt();
    let mut best: Option<(Vec<u32>, f64)> = None;
    for normal in axes {
        let mut map = Vec::with_capacity(n);
        let mut misfit = 0.0;
        for x in p {
            let r = sub(*x, centre);
            let s = 2.0 * dot(r, normal);
            let reflected = [
                x[0] - s * normal[0],
                x[1] - s * normal[1],
                x[2] - s * normal[2],
            ];
            let (v, d) = grid.nearest(p, reflected);
            map.push(v);
            misfit += d;
        }
        let misfit = misfit / n as f64 / scale;
        if misfit <= MIRROR_FIT && best.as_ref().is_none_or(|b| misfit < b.1) {
            best = Some((map, misfit));
        }
    }
    best
}

/// A uniform grid over points for nearest-neighbour queries.
struct Grid {
    origin: [f64; 3],
    cell: f64,
    dims: [usize; 3],
    start: Vec<usize>,
    items: Vec<u32>,
}

impl Grid {
    fn new(p: &[[f64; 3]]) -> Grid {
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for x in p {
            for d in 0..3 {
                lo[d] = lo[d].min(x[d]);
                hi[d] = hi[d].max(x[d]);
            }
        }
        let extent = (0..3).map(|d| hi[d] - lo[d]).fold(0.0, f64::max).max(1e-12);
        // About two points per cell.
        let cell = (extent.powi(3) / (p.len() as f64 / 2.0).max(1.0))
            .cbrt()
            .max(extent / 256.0);
        let dims = [0, 1, 2].map(|d| (((hi[d] - lo[d]) / cell) as usize + 1).min(1024));
        let index = |x: &[f64; 3]| -> usize {
            let c = [0, 1, 2].map(|d| (((x[d] - lo[d]) / cell) as usize).min(dims[d] - 1));
            (c[2] * dims[1] + c[1]) * dims[0] + c[0]
        };
        let cells = dims[0] * dims[1] * dims[2];
        let mut count = vec![0usize; cells + 1];
        for x in p {
            count[index(x) + 1] += 1;
        }
        for i in 0..cells {
            count[i + 1] += count[i];
        }
        let mut fill = count.clone();
        let mut items = vec![0u32; p.len()];
        for (i, x) in p.iter().enumerate() {
            let c = index(x);
            items[fill[c]] = i as u32;
            fill[c] += 1;
        }
        Grid {
            origin: lo,
            cell,
            dims,
            start: count,
            items,
        }
    }

    /// The nearest point to q and its distance (shells of cells until no nearer one can be).
    fn nearest(&self, p: &[[f64; 3]], q: [f64; 3]) -> (u32, f64) {
        let c = [0, 1, 2].map(|d| {
            (((q[d] - self.origin[d]) / self.cell).floor() as i64).clamp(0, self.dims[d] as i64 - 1)
        });
        let (mut best, mut best_d2) = (0u32, f64::INFINITY);
        let max_r = self.dims.iter().copied().max().unwrap() as i64;
        for r in 0..=max_r {
            for z in c[2] - r..=c[2] + r {
                for y in c[1] - r..=c[1] + r {
                    for x in c[0] - r..=c[0] + r {
                        let on_shell =
                            (x - c[0]).abs() == r || (y - c[1]).abs() == r || (z - c[2]).abs() == r;
                        if !on_shell
                            || x < 0
                            || y < 0
                            || z < 0
                            || x >= self.dims[0] as i64
                            || y >= self.dims[1] as i64
                            || z >= self.dims[2] as i64
                        {
                            continue;
                        }
                        let cell =
                            (z as usize * self.dims[1] + y as usize) * self.dims[0] + x as usize;
                        for &i in &self.items[self.start[cell]..self.start[cell + 1]] {
                            let d = sub(p[i as usize], q);
                            let d2 = dot(d, d);
                            if d2 < best_d2 {
                                best_d2 = d2;
                                best = i;
                            }
                        }
                    }
                }
            }
            // Every point not yet seen is at least r cells away.
            if best_d2.is_finite() && best_d2.sqrt() <= r as f64 * self.cell {
                break;
            }
        }
        (best, best_d2.sqrt())
    }
}
