//! Voxel-grid down-sampling.

use std::collections::HashMap;

use nalgebra::{Point3, Vector3};

use super::{CloudError, PointCloud};

/// Per-voxel sums: position, normal, colour and count.
type VoxelSum = (Vector3<f64>, Vector3<f64>, [u32; 3], u32);

/// Replaces the points in each occupied cubic voxel of edge `voxel_m` (m) by their centroid;
/// normals are averaged and renormalised, colours averaged. Voxels are indexed by
/// `floor(p / voxel_m)`, as Open3D's `voxel_down_sample`.
///
/// Output order is the order in which voxels are first hit, so the result is deterministic
/// (a hash map's iteration order is not).
pub fn voxel_downsample(cloud: &PointCloud, voxel_m: f64) -> Result<PointCloud, CloudError> {
    if !(voxel_m.is_finite() && voxel_m > 0.0) {
        return Err(CloudError::InvalidParameter {
            name: "voxel size",
            value: voxel_m,
        });
    }
    let inv = 1.0 / voxel_m;
    let mut slot_of: HashMap<[i64; 3], usize> = HashMap::with_capacity(cloud.len() / 4 + 1);
    let mut sums: Vec<VoxelSum> = Vec::new();
    let normals = cloud.normals();
    let colors = cloud.colors();
    for (i, p) in cloud.points().iter().enumerate() {
        let key = [
            (p.x * inv).floor() as i64,
            (p.y * inv).floor() as i64,
            (p.z * inv).floor() as i64,
        ];
        let slot = *slot_of.entry(key).or_insert_with(|| {
            sums.push((Vector3::zeros(), Vector3::zeros(), [0; 3], 0));
            sums.len() - 1
        });
        let acc = &mut sums[slot];
        acc.0 += p.coords;
        if let Some(ns) = normals {
            acc.1 += ns[i];
        }
        if let Some(cs) = colors {
            for (sum, &c) in acc.2.iter_mut().zip(&cs[i]) {
                *sum += u32::from(c);
            }
        }
        acc.3 += 1;
    }
    let points = sums
        .iter()
        .map(|(s, _, _, n)| Point3::from(s / f64::from(*n)))
        .collect();
    let out_normals = normals.map(|_| {
        sums.iter()
            .map(|(_, ns, _, _)| {
                if ns.norm_squared() > 0.0 {
                    ns.normalize()
                } else {
                    Vector3::z()
                }
            })
            .collect()
    });
    let out_colors = colors.map(|_| {
        sums.iter()
            .map(|(_, _, c, n)| [0, 1, 2].map(|k| (c[k] / n).min(255) as u8))
            .collect()
    });
    let out = PointCloud::from_parts(cloud.frame_id(), points, out_normals, out_colors)?;
    Ok(out.with_stamp_ns(cloud.stamp_ns()))
}
