//! Stage 7: dense correspondence between two shapes, seeded by matched ADF feature points.
//!
//! 1. Each shape ([`Shape::new`], done once for a template matched to many targets): its
//!    lowest eigenpairs, area-normalised; scale-free descriptors (the ADF at several t and
//!    the wave kernel signature); its landmarks — ADF maxima at t = 1/4 — with their geodesic
//!    distances (heat method) and the handedness of their triples.
//! 2. Landmarks matched ([`landmarks::candidate_assignments`]) by ADF signature, distance
//!    consistency and handedness: left and right are decided explicitly.
//! 3. A functional map fitted to the descriptors and to heat kernels around the matched
//!    landmarks (which carry the orientation), commuting with the Laplacians
//!    ([`fmap::fit`]), refined by ZoomOut to a large basis and turned into point-to-point
//!    maps in both directions.
//!
//! ```
//! use adf::correspondence::{MatchOptions, Shape, match_shapes};
//! let a = adf::mesh::icosphere(3);
//! let mut b = a.clone();
//! b.positions.iter_mut().for_each(|p| *p = [2.0 * p[0], 2.0 * p[1], 2.0 * p[2]]);
//! let options = MatchOptions::default();
//! let hidden = adf::progress::Progress::hidden();
//! let (sa, sb) = (Shape::new(&a, &options, &hidden).unwrap(), Shape::new(&b, &options, &hidden).unwrap());
//! let m = match_shapes(&sa, &sb, &options, &hidden).unwrap();
//! assert_eq!(m.p2p.len(), b.num_vertices());
//! ```

pub mod descriptors;
pub mod fmap;
pub mod landmarks;
pub mod nearest;
pub mod sampling;
pub mod score;

use crate::eigen::{self, Backend, EigenOptions};
use crate::error::{Error, Result};
use crate::geodesic::HeatGeodesics;
use crate::mesh::{TriMesh, cross, dot, sub};
use crate::operator::{LaplaceBeltrami, Mass, MassKind};
use crate::progress::Progress;
use descriptors::{DescriptorKind, descriptors};
use faer::Mat;
use fmap::Basis;
use landmarks::{LandmarkMatch, LandmarkSet};
use serde::Serialize;
use std::time::Instant;

/// Settings of a match.
#[derive(Clone, Debug, Serialize)]
pub struct MatchOptions {
    /// Pairs of the initial functional map.
    pub k_fit: usize,
    /// Pairs ZoomOut grows the map to (each shape's eigenpairs: this many).
    pub k_max: usize,
    /// Pairs added per ZoomOut step (5: with steps of 10 the development pairs' mean error
    /// was 0.0182 against 0.0178).
    pub step: usize,
    /// Target vertices the intermediate ZoomOut steps are estimated on (all if fewer); they map
    /// onto about 4× as many source vertices (4000: with 2000 the development pairs' mean
    /// error was 0.0184 against 0.0178).
    pub sample: usize,
    /// Weight of commutativity with the Laplacians, relative to descriptor preservation.
    pub mu: f64,
    /// ADF and WKS descriptors per shape.
    pub descriptors: usize,
    /// Landmarks per shape at most (the highest ADF maxima).
    pub landmarks: usize,
    /// Also compute the source → target map (as costly as the target → source one).
    pub reverse: bool,
    /// The ADF's t for landmarks, in units of 1/λ₁.
    pub landmark_t: f64,
    /// Eigen backend and its settings.
    #[serde(skip)]
    pub backend: Backend,
    /// Solver options.
    #[serde(skip)]
    pub eigen: EigenOptions,
}

impl Default for MatchOptions {
    fn default() -> Self {
        MatchOptions {
            k_fit: 30,
            k_max: 100,
            step: 5,
            sample: 4000,
            mu: 0.1,
            descriptors: 32,
            landmarks: 12,
            landmark_t: 0.25,
            reverse: true,
            backend: Backend::Cpu,
            eigen: EigenOptions::default(),
        }
    }
}

impl MatchOptions {
    fn check(&self) -> Result<()> {
        let bad = |m: String| Err(Error::InvalidRequest(m));
        if self.k_fit < 4 {
            return bad(format!("k_fit must be at least 4, got {}", self.k_fit));
        }
        if self.k_max < self.k_fit {
            return bad(format!(
                "k_max ({}) must be at least k_fit ({})",
                self.k_max, self.k_fit
            ));
        }
        if self.descriptors == 0 || !(self.mu >= 0.0) || !(self.landmark_t > 0.0) {
            return bad("descriptors must be ≥ 1, mu ≥ 0 and landmark_t > 0".into());
        }
        Ok(())
    }
}

/// One shape's side of a match: computed once, matched against any number of others.
pub struct Shape {
    /// The analysed mesh.
    pub mesh: TriMesh,
    /// Area-normalised eigenbasis.
    pub basis: Basis,
    /// Pointwise descriptors, each column of unit M̂-norm (N × q).
    pub descriptors: Mat<f64>,
    /// Landmarks with their signatures, distances and handedness.
    pub landmarks: LandmarkSet,
    /// Total area.
    pub area: f64,
    /// Vertices in farthest-point order, as many as a match's samples need: each prefix is
    /// spread evenly over the shape (see [`Shape::sample`]).
    pub spread: Vec<u32>,
    /// Seconds: eigenpairs, descriptors, landmarks (with the farthest-point order).
    pub seconds: [f64; 3],
}

impl Shape {
    /// Eigenpairs, descriptors and landmarks of a mesh (a prepared, connected one).
    pub fn new(mesh: &TriMesh, options: &MatchOptions, progress: &Progress) -> Result<Shape> {
        options.check()?;
        let n = mesh.num_vertices();
        let k = options.k_max.max(options.k_fit) + 1;
        if n < 3 * k.min(n) || n < 40 {
            return Err(Error::TooSmall(format!(
                "{}: {n} vertices are too few to match (a match needs at least {} for {k} eigenpairs)",
                mesh.name,
                (3 * k).max(40)
            )));
        }
        let tic = Instant::now();
        let op = LaplaceBeltrami::new(mesh, MassKind::Lumped)?;
        let pairs = eigen::solve(&op, k, options.backend, &options.eigen, progress)?;
        let area = op.area;
        let Mass::Lumped(mass) = &op.mass else {
            unreachable!("lumped mass asked for")
        };
        let sqrt_area = area.sqrt();
        let basis = Basis {
            values: pairs.values.iter().map(|l| l * area).collect(),
            vectors: Mat::from_fn(n, k, |i, j| pairs.vectors[(i, j)] * sqrt_area),
            mass: mass.iter().map(|m| m / area).collect(),
        };
        let eigen_seconds = tic.elapsed().as_secs_f64();
        progress.check()?;

        let tic = Instant::now();
        let [adf, wks] = [DescriptorKind::Adf, DescriptorKind::Wks].map(|kind| {
            descriptors(
                &pairs.values,
                pairs.vectors.as_ref(),
                area,
                kind,
                options.descriptors,
            )
        });
        let (adf, wks) = (adf?, wks?);
        let q = adf.ncols() + wks.ncols();
        let mut all = Mat::<f64>::zeros(n, q);
        all.as_mut()
            .subcols_mut(0, adf.ncols())
            .copy_from(adf.as_ref());
        all.as_mut()
            .subcols_mut(adf.ncols(), wks.ncols())
            .copy_from(wks.as_ref());
        for j in 0..q {
            let norm = (0..n)
                .map(|i| basis.mass[i] * all[(i, j)] * all[(i, j)])
                .sum::<f64>()
                .sqrt();
            if norm > 0.0 {
                all.col_mut(j).iter_mut().for_each(|x| *x /= norm);
            }
        }
        let descriptor_seconds = tic.elapsed().as_secs_f64();
        progress.check()?;

        let tic = Instant::now();
        let landmarks = landmark_set(mesh, &pairs.values, &basis, &adf, area, options)?;
        let spread = sampling::farthest_points(mesh, options.sample.max(COARSE_SAMPLE));
        let landmark_seconds = tic.elapsed().as_secs_f64();
        Ok(Shape {
            mesh: mesh.clone(),
            basis,
            descriptors: all,
            landmarks,
            area,
            spread,
            seconds: [eigen_seconds, descriptor_seconds, landmark_seconds],
        })
    }
}

impl Shape {
    /// [`Shape::new`] of every mesh, in their order, two at a time side by side with the
    /// solver's threads split between them (one at a time where it has one thread; a last
    /// one left over alone, with them all; the larger of two far apart in size with them
    /// all too).
    ///
    /// Why: a shape's eigenpairs gain little from a second core (46k vertices: 3.3 s on two,
    /// 3.75 s on one) and its descriptors and landmarks use one, so a match of two shapes
    /// prepared one after the other kept 1.2 of 2 cores busy. The second shape of a pair
    /// reports no progress (one bar), but stops on the same cancellation.
    pub fn many(
        meshes: &[&TriMesh],
        options: &MatchOptions,
        progress: &Progress,
    ) -> Vec<Result<Shape>> {
        let threads = match options.eigen.threads {
            0 => crate::eigen::available_cores(),
            t => t,
        };
        if threads < 2 || meshes.len() < 2 {
            return meshes
                .iter()
                .map(|m| Shape::new(m, options, progress))
                .collect();
        }
        let halves = [threads / 2, threads - threads / 2].map(|t| {
            let mut o = options.clone();
            o.eigen.threads = t;
            o
        });
        let silent = progress.silent();
        let mut out = Vec::with_capacity(meshes.len());
        for pair in meshes.chunks(2) {
            let [first, second] = pair else {
                out.push(Shape::new(pair[0], options, progress));
                continue;
            };
            // Sizes far apart: the larger keeps every thread and the smaller, done early,
            // takes half of them beside it (the armadillo's 58k -> 14.6k: 5.6-5.8 s against
            // 7.1-7.4 s split evenly; near-equal sizes gain nothing from it).
            let (a, b) = (first.num_vertices(), second.num_vertices());
            let [own_first, own_second] = if a > 2 * b {
                [options, &halves[1]]
            } else if b > 2 * a {
                [&halves[0], options]
            } else {
                [&halves[0], &halves[1]]
            };
            // Each records what its solve planned for, so that the other plans for what is
            // left (planned together, each would count all of the room).
            let ledger = crate::eigen::MemoryLedger::new();
            let job = |i: usize, f: &dyn Fn() -> Result<Shape>| {
                crate::eigen::with_memory_ledger(ledger.as_ref(), i, f)
            };
            std::thread::scope(|scope| {
                let second = scope.spawn(|| job(1, &|| Shape::new(second, own_second, &silent)));
                out.push(job(0, &|| Shape::new(first, own_first, progress)));
                out.push(second.join().expect("a shape's thread panicked"));
            });
        }
        out
    }

    /// `count` of the shape's vertices spread evenly over it, sorted (None: all of them, also
    /// where the shape was prepared for a smaller sample).
    pub fn sample(&self, count: usize) -> Option<Vec<u32>> {
        if count == 0 || count >= self.basis.n() || count > self.spread.len() {
            return None;
        }
        let mut out = self.spread[..count].to_vec();
        out.sort_unstable();
        Some(out)
    }

    /// The vertices a sample of `count` of the other shape's maps onto: about
    /// `SOURCE_SAMPLE` times as many (None: all vertices).
    fn candidates(&self, count: usize) -> Option<Vec<u32>> {
        sampling::grid_sample(&self.mesh, self.area, SOURCE_SAMPLE * count)
    }
}

/// ADF maxima at `landmark_t` (the highest `options.landmarks`), their ADF signatures over
/// the descriptor times, geodesic distances and handedness.
fn landmark_set(
    mesh: &TriMesh,
    values: &[f64],
    basis: &Basis,
    adf: &Mat<f64>,
    area: f64,
    options: &MatchOptions,
) -> Result<LandmarkSet> {
    let n = mesh.num_vertices();
    let l1 = values[1];
    // Column by column (the basis is column-major), each vertex's terms added in the same
    // order as a sum over i would.
    let mut field = vec![0.0; n];
    for (i, &value) in values.iter().enumerate().skip(1) {
        let weight = (-options.landmark_t * value / l1).exp();
        for (f, &phi) in field.iter_mut().zip(basis.vectors.col(i).iter()) {
            *f += weight * phi * phi;
        }
    }
    // Candidates: the highest maxima; then non-maximum suppression by geodesic distance, so
    // a plateau broken into several maxima (common on irregular triangulations) yields one
    // landmark. The radius is half the ADF's own smoothing length √(t/λ₁), ÷ √area:
    // maxima closer than that are one feature at this scale.
    let mut candidates = crate::field::feature_points(mesh, &field);
    candidates.sort_by(|&a, &b| field[b as usize].total_cmp(&field[a as usize]));
    candidates.truncate(3 * options.landmarks);
    if candidates.is_empty() {
        return Err(Error::InvalidMesh {
            context: mesh.name.clone(),
            message: "the ADF has no maximum: not a surface to match".into(),
        });
    }
    let geodesics = HeatGeodesics::new(mesh)?;
    let candidate_fields = geodesics.distances_from_each(&candidates)?;
    let scale = area.sqrt();
    let radius = 0.5 * (options.landmark_t / basis.values[1]).sqrt();
    let mut kept: Vec<usize> = Vec::new();
    for (c, &candidate) in candidates.iter().enumerate() {
        let v = candidate as usize;
        if kept
            .iter()
            .all(|&k| candidate_fields[(v, k)] / scale >= radius)
        {
            kept.push(c);
        }
        if kept.len() == options.landmarks {
            break;
        }
    }
    let maxima: Vec<u32> = kept.iter().map(|&c| candidates[c]).collect();
    let fields = Mat::from_fn(n, kept.len(), |i, j| candidate_fields[(i, kept[j])]);
    let signatures = maxima
        .iter()
        .map(|&v| {
            (0..adf.ncols())
                .map(|d| adf[(v as usize, d)].max(1e-300).ln())
                .collect()
        })
        .collect();
    let m = maxima.len();
    let distances = (0..m)
        .map(|a| {
            (0..m)
                .map(|b| {
                    0.5 * (fields[(maxima[a] as usize, b)] + fields[(maxima[b] as usize, a)])
                        / scale
                })
                .collect()
        })
        .collect();
    let outward = if mesh.signed_volume() < 0.0 {
        -1.0
    } else {
        1.0
    };
    let mut sense = vec![vec![vec![0.0; m]; m]; m];
    for a in 0..m {
        for b in a + 1..m {
            for c in b + 1..m {
                let o = triple_orientation(mesh, &fields, [a, b, c], outward);
                // Antisymmetric in the order of the three.
                for (p, sign) in [
                    ([a, b, c], 1.0),
                    ([b, c, a], 1.0),
                    ([c, a, b], 1.0),
                    ([b, a, c], -1.0),
                    ([a, c, b], -1.0),
                    ([c, b, a], -1.0),
                ] {
                    sense[p[0]][p[1]][p[2]] = sign * o;
                }
            }
        }
    }
    Ok(LandmarkSet {
        vertices: maxima,
        signatures,
        distances,
        sense,
    })
}

/// The handedness of three landmarks seen from their geodesic centre x (the vertex nearest
/// to all three: least largest distance): the signed area, about x's outward normal, of
/// the triangle of unit tangent directions from x towards a, b, c — positive when they turn
/// counter-clockwise, up to ~1.3 when evenly spread, near 0 when two directions coincide.
/// From the centre the three are far apart in angle even when, seen from one of them (a
/// paw), both others lie up the same limb.
fn triple_orientation(mesh: &TriMesh, fields: &Mat<f64>, t: [usize; 3], outward: f64) -> f64 {
    let n = mesh.num_vertices();
    let centre = (0..n)
        .min_by(|&u, &v| {
            let m = |x: usize| t.iter().map(|&j| fields[(x, j)]).fold(0.0, f64::max);
            m(u).total_cmp(&m(v)).then(u.cmp(&v))
        })
        .unwrap_or(0) as u32;
    let (normal, faces) = vertex_frame(mesh, centre, outward);
    let u = t.map(|j| direction_towards(mesh, &faces, fields.col(j), normal));
    dot(normal, cross(sub(u[1], u[0]), sub(u[2], u[0])))
}

/// A vertex's outward unit normal (area-weighted) and the faces around it.
fn vertex_frame(mesh: &TriMesh, v: u32, outward: f64) -> ([f64; 3], Vec<[u32; 3]>) {
    let faces: Vec<[u32; 3]> = mesh
        .faces
        .iter()
        .filter(|f| f.contains(&v))
        .copied()
        .collect();
    let mut n = [0.0; 3];
    for f in &faces {
        let p = f.map(|i| mesh.positions[i as usize]);
        let c = cross(sub(p[1], p[0]), sub(p[2], p[0]));
        for d in 0..3 {
            n[d] += outward * c[d];
        }
    }
    (unit(n), faces)
}

/// The unit tangent direction at a vertex towards the source of a distance field: minus the
/// area-weighted mean gradient of the field over the vertex's faces, in its tangent plane.
fn direction_towards(
    mesh: &TriMesh,
    faces: &[[u32; 3]],
    distance: faer::ColRef<'_, f64>,
    normal: [f64; 3],
) -> [f64; 3] {
    let mut g = [0.0; 3];
    for f in faces {
        let p = f.map(|i| mesh.positions[i as usize]);
        let nf = cross(sub(p[1], p[0]), sub(p[2], p[0]));
        // Σ u_i (N × e_i) with e_i opposite corner i: the gradient times twice the area,
        // which is the area weighting.
        let nu = unit(nf);
        let edges = [sub(p[2], p[1]), sub(p[0], p[2]), sub(p[1], p[0])];
        for i in 0..3 {
            let r = cross(nu, edges[i]);
            let u = distance[f[i] as usize];
            for d in 0..3 {
                g[d] -= u * r[d];
            }
        }
    }
    let along = dot(g, normal);
    unit([0, 1, 2].map(|d| g[d] - along * normal[d]))
}

fn unit(v: [f64; 3]) -> [f64; 3] {
    let n = dot(v, v).sqrt();
    if n > 0.0 { v.map(|x| x / n) } else { [0.0; 3] }
}

/// A dense correspondence and how it was found.
pub struct Match {
    /// Target vertex → source vertex (the prepared meshes' numbering).
    pub p2p: Vec<u32>,
    /// Source vertex → target vertex (empty unless [`MatchOptions::reverse`]).
    pub p2p_reverse: Vec<u32>,
    /// The functional map, target coefficients = C · source coefficients (k_max × k_max, in the
    /// area-normalised bases).
    pub fmap: Mat<f64>,
    /// What the summary reports.
    pub details: MatchDetails,
}

/// The summary of a match.
#[derive(Clone, Debug, Serialize)]
pub struct MatchDetails {
    /// Vertices of the source and target.
    pub vertices: [usize; 2],
    /// Pairs of the initial and the final functional map.
    pub k: [usize; 2],
    /// The matched landmarks and the orientation decision (None: too few matched; the map
    /// then rests on the descriptors alone and left/right is not decided).
    pub landmarks: Option<LandmarkMatch>,
    /// The isometry defect of each candidate landmark assignment's coarse map (the least was
    /// refined; one entry, for the descriptors alone, when no landmarks matched).
    pub candidates: Vec<f64>,
    /// Landmarks found on each shape.
    pub landmarks_found: [usize; 2],
    /// `‖C A − B‖ / ‖B‖` of the initial map on the descriptors it was fitted to.
    pub descriptor_residual: f64,
    /// `‖C Λ_s − Λ_t C‖ / ‖Λ_t‖` of the final map (0: an exact isometry).
    pub commutativity: f64,
    /// Seconds: the fit and ZoomOut with the point maps.
    pub seconds: MatchSeconds,
    /// The settings.
    pub options: MatchOptions,
}

/// Where a match's time went.
#[derive(Clone, Debug, Serialize, Default)]
pub struct MatchSeconds {
    /// Landmark matching.
    pub landmarks: f64,
    /// The initial functional map.
    pub fit: f64,
    /// ZoomOut and both point-to-point maps.
    pub refine: f64,
}

/// The intermediate ZoomOut steps map one shape's sample onto this many times as many of
/// the other's vertices (a denser sample, so the sampled map is not coarser than the
/// shapes' own resolution ratio needs).
const SOURCE_SAMPLE: usize = 4;

/// Landmark assignments tried as seeds of the map.
const CANDIDATES: usize = 6;
/// The coarse ZoomOut that compares them: target vertices sampled and pairs per step (it goes
/// to twice the initial map's pairs).
const COARSE_SAMPLE: usize = 1000;
const COARSE_STEP: usize = 10;

/// How far a functional map is from an isometry's: `‖CᵀC − I‖ + ‖CΛ_s − Λ_tC‖/‖Λ_t‖`
/// (an isometry's map is orthonormal and commutes with the Laplacians), both relative.
fn isometry_defect(c: &Mat<f64>, source_values: &[f64], target_values: &[f64]) -> f64 {
    let k = c.nrows();
    let ctc = c.transpose() * c;
    let identity = Mat::<f64>::identity(k, k);
    let orthogonality = (&ctc - &identity).norm_l2() / (k as f64).sqrt();
    orthogonality + commutativity(c, source_values, target_values)
}

/// `‖CΛ_s − Λ_tC‖ / ‖Λ_t‖` over C's pairs: 0 for an isometry's map.
fn commutativity(c: &Mat<f64>, source_values: &[f64], target_values: &[f64]) -> f64 {
    let k = c.nrows();
    let (ls, lt) = (&source_values[..k], &target_values[..k]);
    let diff = Mat::from_fn(k, k, |i, j| c[(i, j)] * (ls[j] - lt[i]));
    let scale = lt.iter().map(|x| x * x).sum::<f64>().sqrt();
    diff.norm_l2() / scale.max(1e-300)
}

/// Heat kernels about a landmark at these times (units of 1/λ₁): functions that tell the
/// landmarks apart, and with them left from right. From the landmarks' own scale (t = 1/4)
/// down, so a limb's end is pinned and not only its side of the body (broader kernels, at
/// 1/4 to 1, left the lower front legs of a lion pose 20% wrong).
const LANDMARK_TIMES: [f64; 3] = [0.05, 0.1, 0.25];

/// Matches two prepared shapes: target → source and source → target maps.
pub fn match_shapes(
    source: &Shape,
    target: &Shape,
    options: &MatchOptions,
    progress: &Progress,
) -> Result<Match> {
    options.check()?;
    let tic = Instant::now();
    let candidates =
        landmarks::candidate_assignments(&source.landmarks, &target.landmarks, CANDIDATES);
    let landmark_seconds = tic.elapsed().as_secs_f64();
    progress.check()?;

    // Each candidate assignment seeds a map; the one closest to an isometry after a coarse
    // ZoomOut is refined (a wrong assignment, such as a lion's paws turned front to back,
    // scores well on landmarks alone but gives a map far from orthonormal).
    let tic = Instant::now();
    let k = options.k_fit.min(source.basis.k()).min(target.basis.k());
    let a0 = source.basis.project(source.descriptors.as_ref(), k);
    let b0 = target.basis.project(target.descriptors.as_ref(), k);
    let fit_with = |assignment: Option<&[(usize, usize)]>| {
        let (mut a, mut b) = (a0.clone(), b0.clone());
        if let Some(pairs) = assignment {
            let (la, lb) = landmark_coefficients(source, target, pairs, k);
            a = stack_columns(&a, &la);
            b = stack_columns(&b, &lb);
        }
        let c = fmap::fit(
            a.as_ref(),
            b.as_ref(),
            &source.basis.values[..k],
            &target.basis.values[..k],
            options.mu,
        );
        let residual = (&(&c * &a) - &b).norm_l2() / b.norm_l2().max(1e-300);
        (c, residual)
    };
    let coarse_target = target.sample(COARSE_SAMPLE);
    let coarse_source = source.candidates(COARSE_SAMPLE);
    let coarse_samples = fmap::Samples {
        target: coarse_target.as_deref(),
        source: coarse_source.as_deref(),
        target_home: None,
    };
    let coarse_k = (2 * k).min(options.k_max);
    let mut tried = Vec::new();
    let mut best: Option<(f64, Mat<f64>, f64, Option<usize>)> = None;
    let options_tried: Vec<Option<usize>> = if candidates.is_empty() {
        vec![None]
    } else {
        (0..candidates.len()).map(Some).collect()
    };
    // The candidates side by side, each on one core: their searches are too small to
    // share two cores well (lion pairs: the candidate maps 0.13–0.25 s one after the other).
    let scored = crate::eigen::par_map(&options_tried, |&which| {
        crate::eigen::with_threads(1, || {
            let (c0, residual) = fit_with(which.map(|w| candidates[w].1.as_slice()));
            let c = fmap::zoomout_coarse(
                c0.as_ref(),
                &source.basis,
                &target.basis,
                coarse_k,
                COARSE_STEP,
                coarse_samples,
            );
            let energy = isometry_defect(&c, &source.basis.values, &target.basis.values);
            (energy, c0, residual)
        })
    });
    progress.check()?;
    for (&which, (energy, c0, residual)) in options_tried.iter().zip(scored) {
        tried.push(energy);
        if best.as_ref().is_none_or(|b| energy < b.0) {
            best = Some((energy, c0, residual, which));
        }
    }
    let (_, c0, descriptor_residual, chosen) = best.expect("at least one map is tried");
    let landmarks = chosen.map(|w| {
        LandmarkMatch::new(
            &source.landmarks,
            &target.landmarks,
            candidates[w].0,
            candidates[w].1.clone(),
        )
    });
    let fit_seconds = tic.elapsed().as_secs_f64();

    let tic = Instant::now();
    let target_sample = target.sample(options.sample);
    let source_sample = source.candidates(options.sample);
    let target_home = target_sample
        .as_deref()
        .map(|s| sampling::nearest_in_sample(&target.mesh, s));
    let (c, p2p) = fmap::zoomout(
        c0.as_ref(),
        &source.basis,
        &target.basis,
        options.k_max,
        options.step,
        fmap::Samples {
            target: target_sample.as_deref(),
            source: source_sample.as_deref(),
            target_home: target_home.as_deref(),
        },
    );
    // The reverse map from the same functional map: source coefficients = Cᵀ · target's.
    let p2p_reverse = if options.reverse {
        let ct = c.transpose().to_owned();
        fmap::p2p_from_fmap(ct.as_ref(), &target.basis, &source.basis, None)
    } else {
        Vec::new()
    };
    let refine_seconds = tic.elapsed().as_secs_f64();
    let kk = c.nrows();
    let commutativity = commutativity(&c, &source.basis.values, &target.basis.values);
    Ok(Match {
        p2p,
        p2p_reverse,
        fmap: c,
        details: MatchDetails {
            vertices: [source.basis.n(), target.basis.n()],
            k: [k, kk],
            landmarks,
            candidates: tried,
            landmarks_found: [
                source.landmarks.vertices.len(),
                target.landmarks.vertices.len(),
            ],
            descriptor_residual,
            commutativity,
            seconds: MatchSeconds {
                landmarks: landmark_seconds,
                fit: fit_seconds,
                refine: refine_seconds,
            },
            options: options.clone(),
        },
    })
}

/// Coefficients (k × pairs·times) of heat kernels about each matched landmark on both shapes,
/// each column of unit norm: `e^{−tλ_i/λ₁} φ_i(l)`.
fn landmark_coefficients(
    source: &Shape,
    target: &Shape,
    pairs: &[(usize, usize)],
    k: usize,
) -> (Mat<f64>, Mat<f64>) {
    let nt = LANDMARK_TIMES.len();
    let columns = pairs.len() * nt;
    let coefficients = |shape: &Shape, vertex: &dyn Fn(usize) -> u32| {
        let values = &shape.basis.values;
        let mut out = Mat::<f64>::zeros(k, columns);
        for p in 0..pairs.len() {
            let v = vertex(p) as usize;
            for (ti, &t) in LANDMARK_TIMES.iter().enumerate() {
                let col = p * nt + ti;
                for i in 0..k {
                    out[(i, col)] =
                        (-t * values[i] / values[1]).exp() * shape.basis.vectors[(v, i)];
                }
                let norm = out.col(col).norm_l2();
                if norm > 0.0 {
                    out.col_mut(col).iter_mut().for_each(|x| *x /= norm);
                }
            }
        }
        out
    };
    (
        coefficients(source, &|p| source.landmarks.vertices[pairs[p].0]),
        coefficients(target, &|p| target.landmarks.vertices[pairs[p].1]),
    )
}

fn stack_columns(a: &Mat<f64>, b: &Mat<f64>) -> Mat<f64> {
    let mut out = Mat::<f64>::zeros(a.nrows(), a.ncols() + b.ncols());
    out.as_mut().subcols_mut(0, a.ncols()).copy_from(a.as_ref());
    out.as_mut()
        .subcols_mut(a.ncols(), b.ncols())
        .copy_from(b.as_ref());
    out
}

/// Indices 0..n sorted by `key` (a counting sort, stable: ascending within a key) and the
/// start of each key's run (for the nearest-neighbour clusters and the sampling grid).
fn bucket(key: &[u32], keys: usize) -> (Vec<u32>, Vec<usize>) {
    let mut start = vec![0usize; keys + 1];
    for &k in key {
        start[k as usize + 1] += 1;
    }
    for k in 0..keys {
        start[k + 1] += start[k];
    }
    let mut fill = start.clone();
    let mut order = vec![0u32; key.len()];
    for (i, &k) in key.iter().enumerate() {
        order[fill[k as usize]] = i as u32;
        fill[k as usize] += 1;
    }
    (order, start)
}

/// For each input vertex, its first vertex in the prepared mesh (None: dropped).
pub fn input_to_prepared(p: &crate::mesh::Prepared) -> Vec<Option<u32>> {
    let mut out = vec![None; p.input_vertices];
    for (v, &o) in p.vertex_origin.iter().enumerate() {
        if out[o as usize].is_none() {
            out[o as usize] = Some(v as u32);
        }
    }
    out
}

/// A map between prepared meshes (`map[j]`: the `from` mesh's vertex for the `to` mesh's
/// vertex j) in the input files' numbering: entry j is the `from` input vertex matched to the
/// `to` input vertex j, −1 for an input vertex the preparation dropped.
pub fn map_to_input(
    map: &[u32],
    from: &crate::mesh::Prepared,
    to: &crate::mesh::Prepared,
) -> Vec<i64> {
    input_to_prepared(to)
        .iter()
        .map(|v| v.map_or(-1, |v| from.vertex_origin[map[v as usize] as usize] as i64))
        .collect()
}
