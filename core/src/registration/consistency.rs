//! Pose hypotheses from pairwise consistency: the compatibility graph of TEASER++ (Yang, Shi,
//! Carlone, T-RO 2021) and MAC (Zhang et al., CVPR 2023) over putative feature matches.
//!
//! Why it is here: against a whole scene only a few in a thousand nearest-FPFH matches are right
//! (BENCHMARKS.md, issue #19: 10 of 8 079 on a 3 cm room), so the chance that RANSAC draws three
//! right ones at once is about w³ ≈ 10⁻⁹ per sample, and no budget helps. A rigid motion keeps
//! every distance and every angle between normals and chords, so any two right matches agree with
//! each other: the right matches form a clique of the graph whose edges join agreeing matches,
//! while wrong ones agree only by chance (and rarely with many others at once). Growing a clique
//! around every match and fitting a pose to each needs no luck in sampling; the poses are then
//! ranked by how much of the source they put on the target.
//!
//! Pure computation: no I/O, deterministic for its input (rayon only splits independent work).

use nalgebra::{Isometry3, Point3, Vector3};
use rayon::prelude::*;

use super::weighted_procrustes;
use crate::cloud::{OccupancyGrid, SpatialIndex};
use crate::features::Correspondence;

/// Settings of the compatibility graph and of the hypotheses drawn from it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConsistencyParams {
    /// Two matches agree when the distance between their source points and the distance between
    /// their target points differ by less than this (m).
    pub distance_tolerance_m: f64,
    /// Matches whose source points, or whose target points, lie closer than this (m) do not
    /// agree: over so short a chord noise decides, and two source points matched to one target
    /// point (a bland descriptor's many matches) would agree with each other.
    pub min_separation_m: f64,
    /// Two matches agree only when each of the three angles a rigid motion keeps — between the
    /// two normals, and between each normal and the chord — differs by less than this in |cos|
    /// (sign-free, since a twin's and a sensor's normals need not face the same way). Ignored
    /// when either cloud has no normals.
    pub cosine_tolerance: f64,
    /// At most this many matches enter the graph (an even stride over them beyond it), which
    /// bounds its n²/2 comparisons.
    pub max_matches: usize,
    /// Cliques (largest first) that are fitted and screened, at most.
    pub max_cliques: usize,
    /// Source points (an even stride) each clique's pose is screened on with the target's
    /// occupancy grid (the share that lands near the target).
    pub screen_points: usize,
    /// Poses that pass the screen (best share first) to be scored exactly.
    pub scored_hypotheses: usize,
    /// Hypotheses returned, best first.
    pub max_hypotheses: usize,
    /// Source points (an even stride) each screened hypothesis is scored on exactly.
    pub score_points: usize,
    /// Truncation of the score's squared distances (m): a point farther from the target than
    /// this counts as this far.
    pub score_truncation_m: f64,
}

impl ConsistencyParams {
    /// Defaults for a voxel size (m): RANSAC's inlier bound (1.5 voxel) as the distance
    /// tolerance, one voxel of separation (the right matches on a small object lie close
    /// together), 0.4 in |cos| (≈ 25° at right angles).
    pub fn for_voxel(voxel_m: f64) -> Self {
        Self {
            distance_tolerance_m: 1.5 * voxel_m,
            min_separation_m: voxel_m,
            cosine_tolerance: 0.4,
            max_matches: 10_000,
            max_cliques: 4_000,
            screen_points: 300,
            scored_hypotheses: 32,
            max_hypotheses: 4,
            score_points: 1_000,
            score_truncation_m: 2.0 * voxel_m,
        }
    }
}

/// One hypothesis: a pose fitted to a clique of mutually consistent matches.
#[derive(Debug, Clone, PartialEq)]
pub struct CliqueHypothesis {
    /// Least-squares pose of the clique's matches.
    pub target_from_source: Isometry3<f64>,
    /// Matches in the clique.
    pub clique_size: usize,
    /// Mean truncated squared distance (m²) of the scored source points to the target at that
    /// pose: lower is better.
    pub score: f64,
}

/// What the graph looked like (for benchmarks and logs).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct GraphStats {
    /// Matches in the graph.
    pub nodes: usize,
    /// Agreeing pairs.
    pub edges: usize,
    /// Largest clique found.
    pub largest_clique: usize,
    /// Distinct cliques of three or more matches.
    pub cliques: usize,
}

/// The clouds a hypothesis relates, with their normals when known.
pub struct MatchedClouds<'a> {
    /// Source points (m, source frame).
    pub source: &'a [Point3<f64>],
    /// Source normals, one per point, if estimated.
    pub source_normals: Option<&'a [Vector3<f64>]>,
    /// Target points (m, target frame).
    pub target: &'a [Point3<f64>],
    /// Target normals, one per point, if known.
    pub target_normals: Option<&'a [Vector3<f64>]>,
    /// Nearest-point index over `target`, for scoring.
    pub target_index: &'a SpatialIndex,
    /// Occupancy of `target` for the screen (built here, at the score's truncation, if None).
    pub target_occupancy: Option<&'a OccupancyGrid>,
}

/// A match in structure-of-arrays form, f32 (the graph's n² loop; centimetre tolerances).
struct Nodes {
    s: [Vec<f32>; 3],
    d: [Vec<f32>; 3],
    ns: Option<[Vec<f32>; 3]>,
    nd: Option<[Vec<f32>; 3]>,
}

impl Nodes {
    #[allow(clippy::cast_possible_truncation)] // f64 → f32: centimetre tolerances
    fn new(clouds: &MatchedClouds<'_>, matches: &[Correspondence]) -> Self {
        let col = |pts: &[Point3<f64>], pick: &dyn Fn(&Correspondence) -> usize| {
            [0, 1, 2].map(|a| matches.iter().map(|m| pts[pick(m)][a] as f32).collect())
        };
        let ncol = |ns: &[Vector3<f64>], pick: &dyn Fn(&Correspondence) -> usize| {
            [0, 1, 2].map(|a| matches.iter().map(|m| ns[pick(m)][a] as f32).collect())
        };
        let both = clouds.source_normals.zip(clouds.target_normals);
        Self {
            s: col(clouds.source, &|m| m.source),
            d: col(clouds.target, &|m| m.target),
            ns: both.map(|(ns, _)| ncol(ns, &|m| m.source)),
            nd: both.map(|(_, nd)| ncol(nd, &|m| m.target)),
        }
    }

    fn len(&self) -> usize {
        self.s[0].len()
    }
}

/// Matches compared at once in the graph's inner loop: the distance test over a block is
/// branch-free (it vectorises); only its few survivors take the angle tests.
const BLOCK: usize = 64;

/// Neighbours of `i` among `i+1..n` (ascending).
#[allow(clippy::cast_possible_truncation)] // tolerances in f32, indices < max_matches
fn agreeing_after(nodes: &Nodes, i: usize, p: &ConsistencyParams) -> Vec<u32> {
    let n = nodes.len();
    let tol = p.distance_tolerance_m as f32;
    let min_sep_sq = (p.min_separation_m * p.min_separation_m) as f32;
    let cos_tol = p.cosine_tolerance as f32;
    let [sx, sy, sz] = &nodes.s;
    let [dx, dy, dz] = &nodes.d;
    let (si, di) = ([sx[i], sy[i], sz[i]], [dx[i], dy[i], dz[i]]);
    let mut out = Vec::new();
    let mut pass = [0u8; BLOCK];
    let mut start = i + 1;
    while start < n {
        let end = (start + BLOCK).min(n);
        // Slices of one length, zipped, so that the loop has no bounds checks and vectorises.
        let block = start..end;
        let lanes = sx[block.clone()]
            .iter()
            .zip(&sy[block.clone()])
            .zip(&sz[block.clone()])
            .zip(&dx[block.clone()])
            .zip(&dy[block.clone()])
            .zip(&dz[block]);
        for (flag, (((((&x, &y), &z), &u), &v), &w)) in pass.iter_mut().zip(lanes) {
            let ls_sq =
                (x - si[0]) * (x - si[0]) + (y - si[1]) * (y - si[1]) + (z - si[2]) * (z - si[2]);
            let ld_sq =
                (u - di[0]) * (u - di[0]) + (v - di[1]) * (v - di[1]) + (w - di[2]) * (w - di[2]);
            // Bitwise `&`, not `&&`: no branches, so the block vectorises.
            #[allow(clippy::needless_bitwise_bool)]
            let agree = ((ls_sq.sqrt() - ld_sq.sqrt()).abs() < tol)
                & (ls_sq >= min_sep_sq)
                & (ld_sq >= min_sep_sq);
            *flag = u8::from(agree);
        }
        for (k, j) in (start..end).enumerate() {
            if pass[k] == 0 {
                continue;
            }
            if let (Some(ns), Some(nd)) = (&nodes.ns, &nodes.nd) {
                let vs = [sx[j] - si[0], sy[j] - si[1], sz[j] - si[2]];
                let vd = [dx[j] - di[0], dy[j] - di[1], dz[j] - di[2]];
                let ls = (vs[0] * vs[0] + vs[1] * vs[1] + vs[2] * vs[2]).sqrt();
                let ld = (vd[0] * vd[0] + vd[1] * vd[1] + vd[2] * vd[2]).sqrt();
                let dot = |n: &[Vec<f32>; 3], k: usize, v: [f32; 3]| {
                    n[0][k] * v[0] + n[1][k] * v[1] + n[2][k] * v[2]
                };
                let nsj = [ns[0][j], ns[1][j], ns[2][j]];
                let ndj = [nd[0][j], nd[1][j], nd[2][j]];
                // A zero chord's angles are NaN, which agree with nothing: two matches on one
                // target point (frequent where a descriptor is bland) never agree.
                let same = |a: f32, b: f32| (a.abs() - b.abs()).abs() < cos_tol;
                if !same(dot(ns, i, nsj), dot(nd, i, ndj))
                    || !same(dot(ns, i, vs) / ls, dot(nd, i, vd) / ld)
                    || !same(dot(ns, j, vs) / ls, dot(nd, j, vd) / ld)
                {
                    continue;
                }
            }
            out.push(j as u32);
        }
        start = end;
    }
    out
}

/// Symmetric adjacency lists, each sorted ascending.
fn graph(nodes: &Nodes, p: &ConsistencyParams) -> Vec<Vec<u32>> {
    let n = nodes.len();
    let forward: Vec<Vec<u32>> = (0..n)
        .into_par_iter()
        .map(|i| agreeing_after(nodes, i, p))
        .collect();
    let mut adj: Vec<Vec<u32>> = forward.clone();
    for (i, f) in forward.iter().enumerate() {
        for &j in f {
            adj[j as usize].push(i as u32);
        }
    }
    for a in &mut adj {
        a.sort_unstable();
    }
    adj
}

/// A large clique containing `i`, grown greedily: `i`'s neighbours in order of how many of
/// `i`'s other neighbours they agree with, each kept if it agrees with every member so far.
fn clique_around(adj: &[Vec<u32>], i: usize, marks: &mut [u64]) -> Vec<u32> {
    let nb = &adj[i];
    for &c in nb {
        marks[c as usize / 64] |= 1 << (c % 64);
    }
    let mut ranked: Vec<(usize, u32)> = nb
        .iter()
        .map(|&c| {
            let inner = adj[c as usize]
                .iter()
                .filter(|&&x| marks[x as usize / 64] & (1 << (x % 64)) != 0)
                .count();
            (inner, c)
        })
        .collect();
    for &c in nb {
        marks[c as usize / 64] = 0;
    }
    ranked.sort_unstable_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)));
    #[allow(clippy::cast_possible_truncation)] // i < max_matches
    let mut clique = vec![i as u32];
    for (inner, c) in ranked {
        // A candidate agreeing with fewer of i's neighbours than the clique already holds cannot
        // agree with every member.
        if inner + 1 < clique.len() {
            break;
        }
        let fits = clique[1..]
            .iter()
            .all(|m| adj[c as usize].binary_search(m).is_ok());
        if fits {
            clique.push(c);
        }
    }
    clique.sort_unstable();
    clique
}

/// At most `count` points of `points`, an even stride over them: the source points a pose is
/// screened or scored on.
pub fn even_sample(points: &[Point3<f64>], count: usize) -> Vec<Point3<f64>> {
    let step = points.len().div_ceil(count.max(1)).max(1);
    points.iter().step_by(step).copied().collect()
}

/// Mean truncated squared distance (m²) of `source` moved by `pose` to the indexed target:
/// Σ min(dᵢ², τ²) / n, which rewards overlap and precision together (lower is better).
pub fn overlap_score(
    pose: &Isometry3<f64>,
    source: &[Point3<f64>],
    index: &SpatialIndex,
    truncation_m: f64,
) -> f64 {
    let cap = truncation_m * truncation_m;
    let bound = truncation_m;
    let total: f64 = source
        .iter()
        .map(|p| {
            index.nearest_two_within(&(pose * p), bound)[0]
                .map_or(cap, |nb| nb.distance_sq.min(cap))
        })
        .sum();
    total / source.len().max(1) as f64
}

/// Hypotheses from the compatibility graph of `matches`, best (lowest score) first, at most
/// `max_hypotheses`, each at least 5° or 5 cm from the ones before it.
pub fn clique_hypotheses(
    clouds: &MatchedClouds<'_>,
    matches: &[Correspondence],
    params: &ConsistencyParams,
) -> (Vec<CliqueHypothesis>, GraphStats) {
    let stride = matches.len().div_ceil(params.max_matches.max(1)).max(1);
    let kept: Vec<Correspondence> = matches.iter().step_by(stride).copied().collect();
    let nodes = Nodes::new(clouds, &kept);
    let n = nodes.len();
    let mut stats = GraphStats {
        nodes: n,
        ..GraphStats::default()
    };
    if n < 3 {
        return (Vec::new(), stats);
    }
    let adj = graph(&nodes, params);
    stats.edges = adj.iter().map(Vec::len).sum::<usize>() / 2;
    let words = n.div_ceil(64);
    let mut cliques: Vec<Vec<u32>> = (0..n)
        .into_par_iter()
        .filter(|&i| adj[i].len() >= 2)
        .map_init(
            || vec![0u64; words],
            |marks, i| clique_around(&adj, i, marks),
        )
        .filter(|c| c.len() >= 3)
        .collect();
    cliques.sort_unstable_by(|a, b| b.len().cmp(&a.len()).then_with(|| a.cmp(b)));
    cliques.dedup();
    stats.cliques = cliques.len();
    stats.largest_clique = cliques.first().map_or(0, Vec::len);

    // Every clique's pose is screened by the share of the source it lands near the target (a
    // bit lookup per point); the best few are scored exactly. Clique size alone does not pick the
    // right pose: a wall's wrong matches agree with each other as well as the right ones do.
    let built;
    let occupancy = match clouds.target_occupancy {
        Some(o) => o,
        None => match OccupancyGrid::build(clouds.target, params.score_truncation_m) {
            Some(o) => {
                built = o;
                &built
            }
            None => return (Vec::new(), stats),
        },
    };
    let screen_points = even_sample(clouds.source, params.screen_points);
    let mut screened: Vec<(usize, usize, Isometry3<f64>)> = cliques
        .par_iter()
        .take(params.max_cliques)
        .filter_map(|c| {
            let s: Vec<Point3<f64>> = c
                .iter()
                .map(|&k| clouds.source[kept[k as usize].source])
                .collect();
            let d: Vec<Point3<f64>> = c
                .iter()
                .map(|&k| clouds.target[kept[k as usize].target])
                .collect();
            let pose = weighted_procrustes(&s, &d, None).ok()?;
            let near = screen_points
                .iter()
                .filter(|p| occupancy.is_near(&(pose * *p)))
                .count();
            Some((near, c.len(), pose))
        })
        .collect();
    // Most points near first; ties to the larger clique (then the order of the cliques, which
    // `par_iter().collect()` keeps, so the result does not depend on the thread count).
    screened.sort_by(|a, b| b.0.cmp(&a.0).then(b.1.cmp(&a.1)));
    screened.truncate(params.scored_hypotheses);
    let score_points = even_sample(clouds.source, params.score_points);
    let mut hypotheses: Vec<CliqueHypothesis> = screened
        .par_iter()
        .map(|&(_, clique_size, pose)| CliqueHypothesis {
            target_from_source: pose,
            clique_size,
            score: overlap_score(
                &pose,
                &score_points,
                clouds.target_index,
                params.score_truncation_m,
            ),
        })
        .collect();
    hypotheses.sort_by(|a, b| a.score.total_cmp(&b.score));
    let mut distinct: Vec<CliqueHypothesis> = Vec::new();
    for h in hypotheses {
        let new = distinct.iter().all(|o| {
            crate::lie::rotation_angle_between(&o.target_from_source, &h.target_from_source)
                > DISTINCT_ROTATION_RAD
                || crate::lie::translation_between(&o.target_from_source, &h.target_from_source)
                    > DISTINCT_TRANSLATION_M
        });
        if new {
            distinct.push(h);
            if distinct.len() == params.max_hypotheses {
                break;
            }
        }
    }
    (distinct, stats)
}

/// The compatibility graph itself (symmetric sorted adjacency lists over `matches`, no
/// subsampling), for diagnostics.
#[doc(hidden)]
pub fn compatibility_graph(
    clouds: &MatchedClouds<'_>,
    matches: &[Correspondence],
    params: &ConsistencyParams,
) -> Vec<Vec<u32>> {
    graph(&Nodes::new(clouds, matches), params)
}

/// Hypotheses closer than this are the same solution (as RANSAC's runners-up).
const DISTINCT_ROTATION_RAD: f64 = 0.087;
const DISTINCT_TRANSLATION_M: f64 = 0.05;

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// The graph's agreement test written out plainly in f64, pair by pair.
    fn agree_reference(
        c: &MatchedClouds<'_>,
        a: &Correspondence,
        b: &Correspondence,
        p: &ConsistencyParams,
    ) -> bool {
        let vs = c.source[b.source] - c.source[a.source];
        let vd = c.target[b.target] - c.target[a.target];
        if (vs.norm() - vd.norm()).abs() >= p.distance_tolerance_m
            || vs.norm() < p.min_separation_m
            || vd.norm() < p.min_separation_m
        {
            return false;
        }
        let (Some(ns), Some(nd)) = (c.source_normals, c.target_normals) else {
            return true;
        };
        let same = |x: f64, y: f64| (x.abs() - y.abs()).abs() < p.cosine_tolerance;
        same(
            ns[a.source].dot(&ns[b.source]),
            nd[a.target].dot(&nd[b.target]),
        ) && same(
            ns[a.source].dot(&vs) / vs.norm(),
            nd[a.target].dot(&vd) / vd.norm(),
        ) && same(
            ns[b.source].dot(&vs) / vs.norm(),
            nd[b.target].dot(&vd) / vd.norm(),
        )
    }

    #[test]
    fn the_graph_joins_exactly_the_agreeing_pairs() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let unit = |rng: &mut ChaCha8Rng| {
            Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            )
            .normalize()
        };
        let n = 300;
        let src: Vec<Point3<f64>> = (0..n).map(|_| Point3::from(unit(&mut rng) * 1.5)).collect();
        let dst: Vec<Point3<f64>> = (0..n).map(|_| Point3::from(unit(&mut rng) * 1.5)).collect();
        let ns: Vec<Vector3<f64>> = (0..n).map(|_| unit(&mut rng)).collect();
        let nd: Vec<Vector3<f64>> = (0..n).map(|_| unit(&mut rng)).collect();
        let index = SpatialIndex::build(&dst);
        let clouds = MatchedClouds {
            source: &src,
            source_normals: Some(&ns),
            target: &dst,
            target_normals: Some(&nd),
            target_index: &index,
            target_occupancy: None,
        };
        let matches: Vec<Correspondence> = (0..n)
            .map(|k| Correspondence {
                source: k,
                target: (k * 7) % n,
            })
            .collect();
        let mut p = ConsistencyParams::for_voxel(0.05);
        p.distance_tolerance_m = 0.3;
        p.cosine_tolerance = 0.5;
        let adj = compatibility_graph(&clouds, &matches, &p);
        let mut edges = 0;
        for a in 0..n {
            for b in 0..n {
                let want = a != b && agree_reference(&clouds, &matches[a], &matches[b], &p);
                let got = adj[a].binary_search(&(b as u32)).is_ok();
                assert_eq!(got, want, "pair {a} {b}");
                edges += usize::from(got);
            }
        }
        assert!(
            edges > 100,
            "the test must exercise agreement: {edges} directed edges"
        );
    }

    /// 20 right matches among 2 000: RANSAC's triple draws (w³ = 10⁻⁶) miss, the cliques don't.
    #[test]
    fn cliques_find_the_pose_from_one_percent_of_right_matches() {
        let mut rng = ChaCha8Rng::seed_from_u64(19);
        let n = 2000;
        let src: Vec<Point3<f64>> = (0..n)
            .map(|_| {
                Point3::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(0.0..0.5),
                )
            })
            .collect();
        let ns: Vec<Vector3<f64>> = (0..n)
            .map(|_| {
                Vector3::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                )
                .normalize()
            })
            .collect();
        let truth = Isometry3::new(Vector3::new(0.4, -1.2, 0.3), Vector3::new(0.3, -0.5, 2.0));
        let dst: Vec<Point3<f64>> = src.iter().map(|p| truth * p).collect();
        let nd: Vec<Vector3<f64>> = ns.iter().map(|v| truth.rotation * v).collect();
        let index = SpatialIndex::build(&dst);
        let matches: Vec<Correspondence> = (0..n)
            .map(|k| Correspondence {
                source: k,
                target: if k % 100 == 0 {
                    k
                } else {
                    rng.random_range(0..n)
                },
            })
            .collect();
        let clouds = MatchedClouds {
            source: &src,
            source_normals: Some(&ns),
            target: &dst,
            target_normals: Some(&nd),
            target_index: &index,
            target_occupancy: None,
        };
        let p = ConsistencyParams::for_voxel(0.05);
        let (hypotheses, stats) = clique_hypotheses(&clouds, &matches, &p);
        let best = hypotheses.first().expect("a hypothesis");
        let rot = crate::lie::rotation_angle_between(&best.target_from_source, &truth).to_degrees();
        let tr = crate::lie::translation_between(&best.target_from_source, &truth);
        assert!(rot < 0.01 && tr < 1e-4, "{rot}° {tr} m, {stats:?}");
        assert!(
            best.clique_size >= 18,
            "{} of the 20 right matches",
            best.clique_size
        );
        assert!(
            best.score < 1e-8,
            "every source point lands on the target: {}",
            best.score
        );
        // RANSAC at a 10⁴ budget (Open3D's checkers) on the same matches does not find it.
        let mut rp = crate::registration::ransac::RansacParams::for_voxel(0.05);
        rp.max_iterations = 10_000;
        let r = crate::registration::ransac::ransac(&src, &dst, &matches, &rp).expect("ransac");
        assert!(
            crate::lie::rotation_angle_between(&r.target_from_source, &truth).to_degrees() > 5.0,
            "RANSAC was lucky: the contrast this test draws needs another seed"
        );
    }

    #[test]
    fn too_few_matches_give_no_hypotheses_and_no_panic() {
        let src = [Point3::origin(), Point3::new(1.0, 0.0, 0.0)];
        let index = SpatialIndex::build(&src);
        let clouds = MatchedClouds {
            source: &src,
            source_normals: None,
            target: &src,
            target_normals: None,
            target_index: &index,
            target_occupancy: None,
        };
        let matches = [
            Correspondence {
                source: 0,
                target: 0,
            },
            Correspondence {
                source: 1,
                target: 1,
            },
        ];
        let (h, stats) = clique_hypotheses(&clouds, &matches, &ConsistencyParams::for_voxel(0.05));
        assert!(h.is_empty());
        assert_eq!(stats.nodes, 2);
        assert!(
            clique_hypotheses(&clouds, &[], &ConsistencyParams::for_voxel(0.05))
                .0
                .is_empty()
        );
    }
}
