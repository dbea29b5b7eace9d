//! Feature points matched between two shapes — the paper's future work: ADF maxima (in
//! units of 1/λ₁, so scale-free), compared by their ADF signature over t, by the consistency
//! of their pairwise geodesic distances (÷ √area) and by the handedness of their triples.
//!
//! Handedness decides left from right, which no intrinsic quantity can: seen from the
//! geodesic centre of three landmarks, the directions towards them turn one way or the other
//! about the outward normal, and a map that preserves orientation keeps that sense for every
//! triple.
//!
//! [`candidate_assignments`] gives the best orientation-preserving assignments (the caller
//! picks among them by the map each seeds); [`LandmarkMatch::new`] reports the one taken,
//! with the best orientation-reversing assignment's score beside it, which says how
//! symmetric the pair is, and the share of its clear triples that agree.

use serde::Serialize;

/// A shape's landmarks as the matching sees them.
pub struct LandmarkSet {
    /// Vertex of each landmark (the prepared mesh's numbering).
    pub vertices: Vec<u32>,
    /// ADF signature per landmark: log(ADF_t · area) over the descriptor times.
    pub signatures: Vec<Vec<f64>>,
    /// Geodesic distances between landmarks, ÷ √area.
    pub distances: Vec<Vec<f64>>,
    /// `sense[a][b][c]`: the handedness of landmarks a, b, c in that order, seen from their
    /// geodesic centre (antisymmetric in the order; near 0 where it is unclear).
    pub sense: Vec<Vec<Vec<f64>>>,
}

/// The matched landmarks and how the decision went.
#[derive(Clone, Debug, Serialize)]
pub struct LandmarkMatch {
    /// (source vertex, target vertex) pairs, prepared numbering.
    pub pairs: Vec<(u32, u32)>,
    /// Indices into the two landmark sets.
    #[serde(skip)]
    pub indices: Vec<(usize, usize)>,
    /// Score of the best orientation-preserving assignment.
    pub preserving_score: f64,
    /// Score of the best orientation-reversing assignment.
    pub reversing_score: f64,
    /// Triples of the chosen assignment whose sense was clear on both shapes.
    pub triples_clear: usize,
    /// The preserving assignment's share of clear triples that agree (1: all).
    pub triples_agreeing: f64,
    /// Whether left and right were in question: the reversing assignment scores within 25%
    /// of the preserving one (a left–right symmetric pair).
    pub symmetric: bool,
    /// How firmly left and right were decided, from −1 to 1: the share of clear triples
    /// that agree, as 2·share − 1, scaled down when fewer than three triples are clear.
    pub confidence: f64,
}

/// Relative differences of pairwise distances at which a pair of matches stops counting as
/// consistent, and beyond which the assignment is refused. Relative, since a pose stretches
/// long geodesics more than short ones (a lion pose here: 7–16% shorter throughout); with a
/// floor of [`DISTANCE_FLOOR`] (÷ √area) under the mean, so two nearby landmarks' small
/// distance is not held to a relative precision the mesh does not have.
const DISTANCE_SCALE: f64 = 0.15;
const DISTANCE_LIMIT: f64 = 0.35;
const DISTANCE_FLOOR: f64 = 0.1;
/// Signature distance at which a match's own term reaches zero.
const SIGNATURE_SCALE: f64 = 1.5;
/// Handedness (the signed area of the triangle of unit directions, up to ~1.3) below which a
/// triple's sense is not trusted: two of its directions nearly coincide.
const CLEAR_SENSE: f64 = 0.3;
/// Weight of a triple's handedness against a pair's distance consistency.
const SENSE_WEIGHT: f64 = 0.5;
/// Candidates per source landmark, nearest signatures first.
const CANDIDATES: usize = 6;

/// Orientation-preserving assignments of two landmark sets worth trying, best score first
/// (at most `count`, within half the best's score); empty when fewer than three landmarks
/// match consistently. The caller picks among them ([`LandmarkMatch::new`] for the one
/// taken).
pub fn candidate_assignments(
    source: &LandmarkSet,
    target: &LandmarkSet,
    count: usize,
) -> Vec<(f64, Vec<(usize, usize)>)> {
    let mut all = search(source, target, 1.0);
    let best = all.first().map_or(0.0, |b| b.0);
    all.retain(|(s, c)| *s >= 0.5 * best && c.len() >= 3);
    all.truncate(count);
    all
}

impl LandmarkMatch {
    /// The report of an assignment taken: its triples' agreement, and how the best
    /// orientation-reversing assignment compares (whether left and right were in question).
    pub fn new(
        source: &LandmarkSet,
        target: &LandmarkSet,
        score: f64,
        indices: Vec<(usize, usize)>,
    ) -> LandmarkMatch {
        let reversing_score = search(source, target, -1.0).first().map_or(0.0, |r| r.0);
        let (mut clear, mut agree) = (0usize, 0usize);
        for x in 0..indices.len() {
            for y in x + 1..indices.len() {
                for z in y + 1..indices.len() {
                    let (a, c) =
                        triple_senses(source, target, [indices[x], indices[y], indices[z]], 1.0);
                    agree += a;
                    clear += c;
                }
            }
        }
        // Left and right are decided by the clear triples of the assignment: all agreeing and
        // at least three of them is a firm decision; fewer, a weaker one.
        let confidence = if clear > 0 {
            (2.0 * agree as f64 / clear as f64 - 1.0) * (clear.min(3) as f64 / 3.0)
        } else {
            0.0
        };
        LandmarkMatch {
            pairs: indices
                .iter()
                .map(|&(a, b)| (source.vertices[a], target.vertices[b]))
                .collect(),
            indices,
            preserving_score: score,
            reversing_score,
            triples_clear: clear,
            triples_agreeing: if clear > 0 {
                agree as f64 / clear as f64
            } else {
                1.0
            },
            symmetric: reversing_score > 0.75 * score,
            confidence,
        }
    }
}

struct Search<'a> {
    source: &'a LandmarkSet,
    target: &'a LandmarkSet,
    /// +1: triples' senses must agree; −1: they must disagree.
    handedness: f64,
    candidates: Vec<Vec<(usize, f64)>>,
}

/// Seeds (consistent triples of matches) grown from.
const SEEDS: usize = 64;

/// Assignments with the given handedness, best first: every consistent triple of matches is
/// a seed; the best seeds are grown greedily, one match at a time, while a match adds to the
/// score, and the distinct results kept.
fn search(
    source: &LandmarkSet,
    target: &LandmarkSet,
    handedness: f64,
) -> Vec<(f64, Vec<(usize, usize)>)> {
    let (ns, nt) = (source.vertices.len(), target.vertices.len());
    if ns < 3 || nt < 3 {
        return Vec::new();
    }
    let candidates: Vec<Vec<(usize, f64)>> = (0..ns)
        .map(|a| {
            let mut c: Vec<(usize, f64)> = (0..nt)
                .map(|b| {
                    let d = signature_distance(&source.signatures[a], &target.signatures[b]);
                    (b, (1.0 - d / SIGNATURE_SCALE).max(0.0))
                })
                .collect();
            c.sort_by(|x, y| y.1.total_cmp(&x.1));
            c.truncate(CANDIDATES);
            c
        })
        .collect();
    let s = Search {
        source,
        target,
        handedness,
        candidates,
    };
    let mut seeds: Vec<(f64, Vec<(usize, usize)>)> = Vec::new();
    for a in 0..ns {
        for b in a + 1..ns {
            for c in b + 1..ns {
                for &(a2, ua) in &s.candidates[a] {
                    for &(b2, ub) in &s.candidates[b] {
                        if b2 == a2 {
                            continue;
                        }
                        let Some(gb) = s.gain(b, b2, &[(a, a2)]) else {
                            continue;
                        };
                        for &(c2, uc) in &s.candidates[c] {
                            if c2 == a2 || c2 == b2 {
                                continue;
                            }
                            if let Some(gc) = s.gain(c, c2, &[(a, a2), (b, b2)]) {
                                seeds.push((
                                    ua + ub + uc + gb + gc,
                                    vec![(a, a2), (b, b2), (c, c2)],
                                ));
                            }
                        }
                    }
                }
            }
        }
    }
    seeds.sort_by(|x, y| y.0.total_cmp(&x.0));
    seeds.truncate(SEEDS);
    let mut grown: Vec<(f64, Vec<(usize, usize)>)> = Vec::new();
    for (mut score, mut chosen) in seeds {
        loop {
            let mut step: Option<(f64, usize, usize)> = None;
            for a in 0..ns {
                if chosen.iter().any(|&(x, _)| x == a) {
                    continue;
                }
                for &(b, unary) in &s.candidates[a] {
                    if chosen.iter().any(|&(_, y)| y == b) {
                        continue;
                    }
                    if let Some(g) = s.gain(a, b, &chosen) {
                        let value = unary + g;
                        if value > 0.0 && step.is_none_or(|(v, _, _)| value > v) {
                            step = Some((value, a, b));
                        }
                    }
                }
            }
            match step {
                Some((v, a, b)) => {
                    score += v;
                    chosen.push((a, b));
                }
                None => break,
            }
        }
        chosen.sort_unstable();
        if !grown.iter().any(|(_, c)| *c == chosen) {
            grown.push((score, chosen));
        }
    }
    grown.sort_by(|x, y| y.0.total_cmp(&x.0));
    grown
}

impl Search<'_> {
    /// What matching a ↔ b adds to the chosen pairs: distance consistency with each, and the
    /// handedness of each triple it closes; None where a distance is too far off.
    fn gain(&self, a: usize, b: usize, chosen: &[(usize, usize)]) -> Option<f64> {
        let (s, t) = (self.source, self.target);
        let mut gain = 0.0;
        for &(x, y) in chosen {
            let (u, v) = (s.distances[a][x], t.distances[b][y]);
            let diff = (u - v).abs() / (0.5 * (u + v)).max(DISTANCE_FLOOR);
            if diff > DISTANCE_LIMIT {
                return None;
            }
            gain += (1.0 - diff / DISTANCE_SCALE).max(-1.0);
        }
        for (i, &(x, y)) in chosen.iter().enumerate() {
            for &(z, w) in &chosen[i + 1..] {
                let (agree, clear) = triple_senses(s, t, [(a, b), (x, y), (z, w)], self.handedness);
                gain += SENSE_WEIGHT * agree as f64 - 3.0 * SENSE_WEIGHT * (clear - agree) as f64;
            }
        }
        Some(gain)
    }
}

/// A triple of matches' handedness on both shapes: (1, 1) when it is clear on both and
/// agrees (with `handedness` −1: disagrees), (0, 1) clear and the other way, (0, 0) unclear.
fn triple_senses(
    s: &LandmarkSet,
    t: &LandmarkSet,
    m: [(usize, usize); 3],
    handedness: f64,
) -> (usize, usize) {
    let u = s.sense[m[0].0][m[1].0][m[2].0];
    let v = t.sense[m[0].1][m[1].1][m[2].1];
    if u.abs() > CLEAR_SENSE && v.abs() > CLEAR_SENSE {
        (usize::from(handedness * u * v > 0.0), 1)
    } else {
        (0, 0)
    }
}

fn signature_distance(a: &[f64], b: &[f64]) -> f64 {
    let sq: f64 = a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum();
    (sq / a.len().max(1) as f64).sqrt()
}
