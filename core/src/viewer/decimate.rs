//! Plot decimation for display: at most two samples per bucket of equal time (its minimum and
//! maximum, in time order), so a line of a million samples shows every spike and costs no more
//! than one of a few thousand; and the inner points of flat runs left out, which keeps the same
//! line for far fewer segments. The console's plots and `spirit report`'s timeline both draw
//! through these. Pure.

/// At most `2 * buckets + 2` of `samples` (`[t, value]`, in time order): per bucket of equal
/// time between the first and the last sample, its minimum and maximum in time order, and the
/// first and last samples themselves (the line spans the whole series). Fewer samples than
/// `2 * buckets` are returned as they are. Non-finite samples are the caller's to leave out.
pub fn min_max_per_bucket<I>(samples: I, buckets: usize) -> Vec<[f64; 2]>
where
    I: Iterator<Item = [f64; 2]> + Clone,
{
    let buckets = buckets.max(1);
    let n = samples.clone().count();
    if n <= 2 * buckets {
        return samples.collect();
    }
    let (Some(first), Some(last)) = (samples.clone().next(), samples.clone().last()) else {
        return Vec::new();
    };
    let (t0, t1) = (first[0], last[0]);
    let width = ((t1 - t0) / buckets as f64).max(f64::MIN_POSITIVE);
    let mut out = Vec::with_capacity(2 * buckets + 2);
    let mut current: Option<(usize, [f64; 2], [f64; 2])> = None;
    let flush = |out: &mut Vec<[f64; 2]>, lo: [f64; 2], hi: [f64; 2]| {
        if lo[0].total_cmp(&hi[0]).is_eq() {
            out.push(lo);
        } else if lo[0] <= hi[0] {
            out.extend([lo, hi]);
        } else {
            out.extend([hi, lo]);
        }
    };
    for s in samples {
        // A sample before the first (out of order) saturates into bucket 0.
        let b = (((s[0] - t0) / width) as usize).min(buckets - 1);
        match &mut current {
            Some((cb, lo, hi)) if *cb == b => {
                if s[1] < lo[1] {
                    *lo = s;
                }
                if s[1] > hi[1] {
                    *hi = s;
                }
            }
            _ => {
                if let Some((_, lo, hi)) = current.take() {
                    flush(&mut out, lo, hi);
                }
                current = Some((b, s, s));
            }
        }
    }
    if let Some((_, lo, hi)) = current {
        flush(&mut out, lo, hi);
    }
    if out.first() != Some(&first) {
        out.insert(0, first);
    }
    if out.last() != Some(&last) {
        out.push(last);
    }
    out
}

/// Keeps the first and last point of every run of equal values (in time order): the line
/// through the run's ends is the same picture. Not for scatter plots, where the inner points
/// are the picture.
pub fn drop_inner_points_of_flat_runs(points: &mut Vec<[f64; 2]>) {
    if points.len() < 3 {
        return;
    }
    // Exactly equal (bit for bit, as `total_cmp` orders): only then is the line unchanged.
    let same = |a: [f64; 2], b: [f64; 2]| a[1].total_cmp(&b[1]).is_eq();
    let mut kept = 1;
    for i in 1..points.len() {
        let is_inner = i + 1 < points.len()
            && same(points[i], points[kept - 1])
            && same(points[i], points[i + 1]);
        if !is_inner {
            points[kept] = points[i];
            kept += 1;
        }
    }
    points.truncate(kept);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_buckets_extremes_survive_in_time_order_within_the_bound() {
        // A spike, a dip and noise over 100 000 samples, against a brute-force per-bucket scan.
        let samples: Vec<[f64; 2]> = (0..100_000)
            .map(|i| {
                let t = f64::from(i) * 1e-3;
                let v = match i {
                    31_337 => 50.0,
                    77_001 => -20.0,
                    _ => f64::from(i % 13) * 0.1,
                };
                [t, v]
            })
            .collect();
        let d = min_max_per_bucket(samples.iter().copied(), 200);
        assert!(d.len() <= 402, "{}", d.len());
        assert!(d.windows(2).all(|w| w[0][0] <= w[1][0]), "time order");
        assert!(d.contains(&[31.337, 50.0]) && d.contains(&[77.001, -20.0]));
        assert_eq!(d.first(), samples.first());
        assert_eq!(d.last(), samples.last());
        let width = (samples[samples.len() - 1][0] - samples[0][0]) / 200.0;
        for b in 0..200 {
            let inside = |p: &&[f64; 2]| ((p[0] / width) as usize).min(199) == b;
            let max = samples
                .iter()
                .filter(inside)
                .map(|p| p[1])
                .fold(f64::MIN, f64::max);
            let min = samples
                .iter()
                .filter(inside)
                .map(|p| p[1])
                .fold(f64::MAX, f64::min);
            let kept: Vec<f64> = d.iter().filter(inside).map(|p| p[1]).collect();
            assert!(kept.contains(&max) && kept.contains(&min), "bucket {b}");
        }
        let few = [[0.0, 1.0], [1.0, 2.0]];
        assert_eq!(min_max_per_bucket(few.iter().copied(), 10), few.to_vec());
        assert!(min_max_per_bucket(std::iter::empty(), 10).is_empty());
    }

    #[test]
    fn flat_runs_keep_their_ends() {
        let mut p = vec![
            [0.0, 1.0],
            [1.0, 1.0],
            [2.0, 1.0],
            [3.0, 0.5],
            [4.0, 0.5],
            [5.0, 1.0],
        ];
        drop_inner_points_of_flat_runs(&mut p);
        assert_eq!(
            p,
            vec![[0.0, 1.0], [2.0, 1.0], [3.0, 0.5], [4.0, 0.5], [5.0, 1.0]]
        );
    }
}
