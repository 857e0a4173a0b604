use approx::assert_relative_eq;
use nalgebra::{Isometry3, Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::fpfh;
use super::*;
use crate::cloud::{NormalsParams, PointCloud, SpatialIndex, estimate_normals};

/// A bumpy surface z = 0.2 sin(3x) cos(2y), so descriptors vary from point to point.
fn bumpy_cloud(n: usize, seed: u64) -> PointCloud {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let pts: Vec<_> = (0..n)
        .map(|_| {
            let x: f64 = rng.random_range(-1.0..1.0);
            let y: f64 = rng.random_range(-1.0..1.0);
            Point3::new(x, y, 0.2 * (3.0 * x).sin() * (2.0 * y).cos())
        })
        .collect();
    let cloud = PointCloud::new("w", pts);
    let index = SpatialIndex::build(cloud.points());
    let normals = estimate_normals(
        &cloud,
        &index,
        NormalsParams {
            radius_m: 0.15,
            max_nn: 30,
        },
        &Point3::new(0.0, 0.0, 5.0),
    )
    .expect("valid params");
    cloud.with_normals(normals).expect("lengths match")
}

#[test]
fn pair_features_closed_form() {
    let z = Vector3::z();
    assert_eq!(
        pair_features(&Point3::origin(), &z, &Point3::new(1.0, 0.0, 0.0), &z),
        Some([0.0, 0.0, 0.0])
    );
    let a: f64 = 0.4;
    let tilted = Vector3::new(a.sin(), 0.0, a.cos());
    let [theta, alpha, phi] =
        pair_features(&Point3::origin(), &z, &Point3::new(1.0, 0.0, 0.0), &tilted)
            .expect("defined");
    assert_relative_eq!(theta, a, epsilon = 1e-15);
    assert_relative_eq!(alpha, 0.0, epsilon = 1e-15);
    assert_relative_eq!(phi, -a.sin(), epsilon = 1e-15);
    assert!(pair_features(&Point3::origin(), &z, &Point3::origin(), &z).is_none());
    // a normal along the connecting line leaves the Darboux frame undefined
    assert!(
        pair_features(
            &Point3::origin(),
            &Vector3::x(),
            &Point3::new(1.0, 0.0, 0.0),
            &Vector3::x()
        )
        .is_none()
    );
}

#[test]
fn fpfh_blocks_sum_to_two_hundred() {
    let cloud = bumpy_cloud(3000, 1);
    let index = SpatialIndex::build(cloud.points());
    let f = compute_fpfh(
        &cloud,
        &index,
        FpfhParams {
            radius_m: 0.25,
            max_nn: 100,
        },
    )
    .expect("has normals");
    assert_eq!(f.len(), cloud.len());
    for h in &f {
        for block in 0..3 {
            let s: f32 = h[block * 11..block * 11 + 11].iter().sum();
            assert!((s - 200.0).abs() < 1e-2, "block {block} sums to {s}");
        }
    }
}

#[test]
fn fpfh_is_invariant_to_rigid_motion() {
    let cloud = bumpy_cloud(2000, 2);
    let moved = cloud.transformed(
        &Isometry3::new(Vector3::new(3.0, -1.0, 2.0), Vector3::new(0.5, -0.3, 1.2)),
        "m",
    );
    let params = FpfhParams {
        radius_m: 0.25,
        max_nn: 100,
    };
    let a = compute_fpfh(&cloud, &SpatialIndex::build(cloud.points()), params).expect("normals");
    let b = compute_fpfh(&moved, &SpatialIndex::build(moved.points()), params).expect("normals");
    for (x, y) in a.iter().zip(&b) {
        for k in 0..FPFH_BINS {
            assert!((x[k] - y[k]).abs() < 1e-3, "bin {k}: {} vs {}", x[k], y[k]);
        }
    }
}

#[test]
fn fpfh_requires_normals_and_valid_params() {
    let cloud = PointCloud::new("w", vec![Point3::origin(); 4]);
    let index = SpatialIndex::build(cloud.points());
    let params = FpfhParams {
        radius_m: 0.25,
        max_nn: 100,
    };
    assert!(compute_fpfh(&cloud, &index, params).is_err());
    let with = bumpy_cloud(10, 3);
    assert!(
        compute_fpfh(
            &with,
            &index,
            FpfhParams {
                radius_m: -1.0,
                max_nn: 100
            }
        )
        .is_err()
    );
}

fn brute_nearest(target: &[Fpfh], f: &Fpfh) -> usize {
    let d = |g: &Fpfh| f.iter().zip(g).map(|(a, b)| (a - b) * (a - b)).sum::<f32>();
    (0..target.len())
        .min_by(|&i, &j| d(&target[i]).total_cmp(&d(&target[j])))
        .unwrap_or(0)
}

#[test]
fn feature_matching_matches_brute_force_and_recovers_identity() {
    let cloud = bumpy_cloud(1500, 4);
    let params = FpfhParams {
        radius_m: 0.25,
        max_nn: 100,
    };
    let f = compute_fpfh(&cloud, &SpatialIndex::build(cloud.points()), params).expect("normals");
    let moved = cloud.transformed(
        &Isometry3::new(Vector3::new(1.0, 0.0, 0.0), Vector3::new(0.0, 0.0, 0.7)),
        "m",
    );
    let g = compute_fpfh(&moved, &SpatialIndex::build(moved.points()), params).expect("normals");
    let all = match_features(&f, &g, false);
    assert_eq!(all.len(), f.len());
    for c in all.iter().step_by(37) {
        let brute = brute_nearest(&g, &f[c.source]);
        let d = |t: usize| {
            f[c.source]
                .iter()
                .zip(&g[t])
                .map(|(a, b)| (a - b) * (a - b))
                .sum::<f32>()
        };
        assert!((d(brute) - d(c.target)).abs() <= 1e-3 * d(brute).max(1.0));
    }
    // Same cloud moved: most nearest descriptors are the same point.
    let correct = all.iter().filter(|c| c.source == c.target).count();
    assert!(
        correct as f64 > 0.9 * all.len() as f64,
        "{correct}/{}",
        all.len()
    );
    let mutual = match_features(&f, &g, true);
    assert!(
        mutual.len() <= all.len() && mutual.len() as f64 >= MUTUAL_MIN_FRACTION * f.len() as f64
    );
    assert!(
        mutual
            .iter()
            .all(|c| brute_nearest(&f, &g[c.target]) == c.source)
    );
    // Unrelated descriptors: almost no mutual pairs, so all forward matches come back.
    let noise: Vec<Fpfh> = (0..200)
        .map(|i| std::array::from_fn(|k| ((i * 31 + k * 17) % 97) as f32))
        .collect();
    let few = match_features(&noise[..20], &noise[100..], true);
    assert!(few.len() == 20 || few.len() as f64 >= MUTUAL_MIN_FRACTION * 20.0);
    assert!(match_features(&[], &g, true).is_empty());
    // Both sets before the choice: the mutual ones are forward ones, the preferred set is what
    // `match_features` returned, and the other set comes second (FGR's fallback).
    let both = cross_checked_matches(&f, &g, &FeatureIndex::build(&g));
    assert_eq!(both.forward, all);
    assert!(both.mutual.iter().all(|c| all.contains(c)));
    let (preferred, other) = both.clone().split_preferred();
    assert_eq!(preferred, mutual);
    assert_eq!(other, all);
    let sparse = CrossChecked {
        forward: all.clone(),
        mutual: mutual[..2].to_vec(),
    };
    assert_eq!(sparse.split_preferred(), (all, mutual[..2].to_vec()));
}

#[test]
fn fpfh_is_the_same_with_and_without_kept_neighbour_lists() {
    let cloud = bumpy_cloud(2500, 6);
    let index = SpatialIndex::build(cloud.points());
    let params = FpfhParams {
        radius_m: 0.2,
        max_nn: 60,
    };
    let kept = fpfh::compute_fpfh_keeping(&cloud, &index, params, usize::MAX).expect("normals");
    let searched = fpfh::compute_fpfh_keeping(&cloud, &index, params, 0).expect("normals");
    assert_eq!(kept, searched);
}

#[test]
fn feature_index_finds_the_brute_force_nearest() {
    // Histogram-like descriptors of low intrinsic dimension (mixtures of three shapes) plus
    // noise, as FPFH is, and queries near and far from them: the sweep must stay exact.
    let mut rng = ChaCha8Rng::seed_from_u64(33);
    let shapes: Vec<Fpfh> = (0..3)
        .map(|s| std::array::from_fn(|k| (((k + 7 * s) % 11) as f32 * 9.0).max(1.0)))
        .collect();
    let descriptor = |rng: &mut ChaCha8Rng, noise: f32| -> Fpfh {
        let w: [f32; 3] = std::array::from_fn(|_| rng.random::<f32>());
        std::array::from_fn(|k| {
            (0..3).map(|s| w[s] * shapes[s][k]).sum::<f32>() + noise * rng.random::<f32>()
        })
    };
    let target: Vec<Fpfh> = (0..3000).map(|_| descriptor(&mut rng, 2.0)).collect();
    let index = FeatureIndex::build(&target);
    let d = |f: &Fpfh, g: &Fpfh| f.iter().zip(g).map(|(a, b)| (a - b) * (a - b)).sum::<f32>();
    for q in 0..300 {
        let query = descriptor(&mut rng, if q % 3 == 0 { 40.0 } else { 2.0 });
        let found = index.nearest(&query).expect("non-empty");
        let brute = brute_nearest(&target, &query);
        let (df, db) = (d(&query, &target[found]), d(&query, &target[brute]));
        assert!(
            (df - db).abs() <= 1e-4 * db.max(1.0),
            "query {q}: found {found} at {df}, nearest is {brute} at {db}"
        );
    }
    // A descriptor of the target finds itself; an empty index finds nothing.
    assert_eq!(index.nearest(&target[1234]), Some(1234));
    assert_eq!(FeatureIndex::build(&[]).nearest(&target[0]), None);
    // One descriptor, or all equal: that one.
    assert_eq!(
        FeatureIndex::build(&target[..1]).nearest(&target[9]),
        Some(0)
    );
    let same = vec![target[5]; 40];
    assert!(
        FeatureIndex::build(&same)
            .nearest(&target[9])
            .is_some_and(|i| i < 40)
    );
}

#[test]
fn feature_index_breaks_exact_ties_towards_the_lowest_index() {
    // Many copies of a few descriptors (flat walls give identical histograms): the answer must be
    // the first copy, whatever the tree's layout.
    let base: Vec<Fpfh> = (0..5)
        .map(|s| std::array::from_fn(|k| ((k * 3 + s * 7) % 13) as f32))
        .collect();
    let target: Vec<Fpfh> = (0..400).map(|i| base[(i * 7) % 5]).collect();
    let index = FeatureIndex::build(&target);
    for (s, f) in base.iter().enumerate() {
        // The copies are bit-identical by construction: `(i * 7) % 5` is first `s` at this `i`.
        let first = (0..target.len())
            .find(|&i| (i * 7) % 5 == s)
            .expect("present");
        assert_eq!(index.nearest(f), Some(first), "descriptor {s}");
    }
}
