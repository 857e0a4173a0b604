//! Twin files: one binary PLY mesh per part plus `twin.json`, so users can bring their own twin.
//!
//! `twin.json` (version 1):
//!
//! ```json
//! { "version": 1,
//!   "parts": [ { "name": "valve", "file": "valve.ply" } ],
//!   "partitions": [ { "mode": "grasp_valve", "crop_center": [x, y, z], "crop_half_extents": [hx, hy, hz],
//!                     "crop_yaw_rad": 0.0, "partition_origin": [x, y, z],
//!                     "key_eye": [x, y, z], "key_target": [x, y, z] } ] }
//! ```
//!
//! All coordinates in the world frame (m, z up). Every task mode needs exactly one partition.

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

use super::{DigitalTwin, Partition, TaskMode, TriangleMesh, TwinError, TwinPart};
use crate::cloud::CropBox;
use crate::cloud::ply::{PlyData, PlyFormat, read_ply, write_ply};

/// The manifest's current version.
pub const MANIFEST_VERSION: u32 = 1;
/// The manifest's file name inside a twin directory.
pub const MANIFEST_FILE: &str = "twin.json";

#[derive(serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct Manifest {
    version: u32,
    parts: Vec<ManifestPart>,
    partitions: Vec<ManifestPartition>,
}

#[derive(serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct ManifestPart {
    name: String,
    file: String,
}

#[derive(serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct ManifestPartition {
    mode: TaskMode,
    crop_center: [f64; 3],
    crop_half_extents: [f64; 3],
    #[serde(default)]
    crop_yaw_rad: f64,
    partition_origin: [f64; 3],
    key_eye: [f64; 3],
    key_target: [f64; 3],
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> TwinError + '_ {
    move |source| TwinError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Writes the twin into `dir` (created if missing): `<part>.ply` for each part and `twin.json`.
/// Returns the paths written.
pub fn export_twin(twin: &DigitalTwin, dir: &Path) -> Result<Vec<PathBuf>, TwinError> {
    std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    let mut written = Vec::new();
    let mut parts = Vec::new();
    for p in &twin.parts {
        let file = format!("{}.ply", p.name);
        let path = dir.join(&file);
        let data = PlyData {
            points: p.mesh.vertices().to_vec(),
            normals: None,
            colors: None,
            triangles: p.mesh.triangles().to_vec(),
        };
        write_ply(&path, &data, PlyFormat::BinaryLittleEndian).map_err(|source| {
            TwinError::Ply {
                path: path.clone(),
                source,
            }
        })?;
        written.push(path);
        parts.push(ManifestPart {
            name: p.name.clone(),
            file,
        });
    }
    let partitions = twin
        .partitions
        .iter()
        .map(|p| {
            let c = p.crop.frame_from_box.translation.vector;
            let (_, _, yaw) = p.crop.frame_from_box.rotation.euler_angles();
            ManifestPartition {
                mode: p.mode,
                crop_center: [c.x, c.y, c.z],
                crop_half_extents: p.crop.half_extents_m.into(),
                crop_yaw_rad: yaw,
                partition_origin: p.world_from_partition.translation.vector.into(),
                key_eye: p.key_eye.coords.into(),
                key_target: p.key_target.coords.into(),
            }
        })
        .collect();
    let manifest = Manifest {
        version: MANIFEST_VERSION,
        parts,
        partitions,
    };
    let path = dir.join(MANIFEST_FILE);
    let text = serde_json::to_string_pretty(&manifest).map_err(|e| TwinError::Manifest {
        path: path.clone(),
        message: e.to_string(),
    })?;
    std::fs::write(&path, text).map_err(io_err(&path))?;
    written.push(path);
    Ok(written)
}

/// Loads a twin written by [`export_twin`] (or by hand in the same layout).
pub fn load_twin(dir: &Path) -> Result<DigitalTwin, TwinError> {
    let path = dir.join(MANIFEST_FILE);
    let text = std::fs::read_to_string(&path).map_err(io_err(&path))?;
    let bad = |message: String| TwinError::Manifest {
        path: path.clone(),
        message,
    };
    let manifest: Manifest = serde_json::from_str(&text).map_err(|e| bad(e.to_string()))?;
    if manifest.version != MANIFEST_VERSION {
        return Err(bad(format!(
            "version {} is not supported (this build reads version {MANIFEST_VERSION})",
            manifest.version
        )));
    }
    if manifest.parts.is_empty() {
        return Err(bad("no parts".into()));
    }
    let mut parts = Vec::new();
    for p in &manifest.parts {
        if p.file.contains("..") || Path::new(&p.file).is_absolute() {
            return Err(bad(format!(
                "part '{}': file '{}' must be a plain name inside the twin directory",
                p.name, p.file
            )));
        }
        let mesh_path = dir.join(&p.file);
        let data = read_ply(&mesh_path).map_err(|source| TwinError::Ply {
            path: mesh_path.clone(),
            source,
        })?;
        if data.triangles.is_empty() {
            return Err(TwinError::ZeroArea {
                mesh: p.name.clone(),
                triangles: 0,
            });
        }
        parts.push(TwinPart {
            name: p.name.clone(),
            mesh: TriangleMesh::new(&p.name, data.points, data.triangles)?,
        });
    }
    let mut partitions = Vec::new();
    for mode in TaskMode::ALL {
        let matching: Vec<&ManifestPartition> = manifest
            .partitions
            .iter()
            .filter(|p| p.mode == mode)
            .collect();
        let [m] = matching.as_slice() else {
            return Err(bad(format!(
                "needs exactly one partition for mode '{mode}', found {}",
                matching.len()
            )));
        };
        let finite = |v: &[f64; 3]| v.iter().all(|c| c.is_finite());
        if ![
            m.crop_center,
            m.crop_half_extents,
            m.partition_origin,
            m.key_eye,
            m.key_target,
        ]
        .iter()
        .all(finite)
            || !m.crop_yaw_rad.is_finite()
            || m.crop_half_extents.iter().any(|h| *h <= 0.0)
        {
            return Err(bad(format!(
                "partition '{mode}' has a non-finite value or a non-positive half extent"
            )));
        }
        partitions.push(Partition {
            mode,
            crop: CropBox {
                frame_from_box: Isometry3::from_parts(
                    Translation3::from(Vector3::from(m.crop_center)),
                    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), m.crop_yaw_rad),
                ),
                half_extents_m: Vector3::from(m.crop_half_extents),
            },
            world_from_partition: Isometry3::translation(
                m.partition_origin[0],
                m.partition_origin[1],
                m.partition_origin[2],
            ),
            key_eye: Point3::from(m.key_eye),
            key_target: Point3::from(m.key_target),
        });
    }
    Ok(DigitalTwin { parts, partitions })
}
