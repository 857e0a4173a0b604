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
//! A hand-written manifest is checked before anything is built from it: part names non-empty and
//! distinct, mesh files plain names inside the directory, every coordinate finite and within
//! [`MAX_COORDINATE_M`] of the origin, half extents positive, the yaw within ±2π, the key view's
//! eye and target apart; each error names `twin.json` and the part or partition.

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

use super::{DigitalTwin, Partition, TaskMode, TriangleMesh, TwinError, TwinPart};
use crate::cloud::CropBox;
use crate::cloud::ply::{PlyData, PlyFormat, parse_ply, write_ply};

/// The manifest's current version.
pub const MANIFEST_VERSION: u32 = 1;
/// The manifest's file name inside a twin directory.
pub const MANIFEST_FILE: &str = "twin.json";
/// The largest `twin.json` read (bytes): a manifest is a few kB; a bigger file is not one.
pub const MAX_MANIFEST_BYTES: u64 = 1 << 20;
/// How far from the world origin a twin coordinate may lie (m). A plant is at most kilometres
/// across; beyond this, f64 positions lose the sub-millimetre resolution registration works at
/// far sooner than they overflow, so a larger value is a units or typing error.
pub const MAX_COORDINATE_M: f64 = 1.0e4;
/// The closest the key view's eye and target may be (m): the view direction is their difference.
pub const MIN_KEY_VIEW_DISTANCE_M: f64 = 0.01;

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
        cause: source,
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
                cause: source,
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
    let bad = |message: String| TwinError::Manifest {
        path: path.clone(),
        message,
    };
    let size = std::fs::metadata(&path).map_err(io_err(&path))?.len();
    if size > MAX_MANIFEST_BYTES {
        return Err(bad(format!(
            "{size} bytes is not a twin manifest (at most {MAX_MANIFEST_BYTES})"
        )));
    }
    let text = std::fs::read_to_string(&path).map_err(io_err(&path))?;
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
    for (i, p) in manifest.parts.iter().enumerate() {
        if p.name.trim().is_empty() {
            return Err(bad(format!("part {i} has no name")));
        }
        if manifest.parts.iter().take(i).any(|q| q.name == p.name) {
            return Err(bad(format!("two parts are named '{}'", p.name)));
        }
        if p.file.contains("..") || Path::new(&p.file).is_absolute() {
            return Err(bad(format!(
                "part '{}': file '{}' must be a plain name inside the twin directory",
                p.name, p.file
            )));
        }
        let mesh_path = dir.join(&p.file);
        // Read here, not by `read_ply`, so that an I/O error names the path once.
        let bytes = std::fs::read(&mesh_path).map_err(io_err(&mesh_path))?;
        let data = parse_ply(&bytes).map_err(|source| TwinError::Ply {
            path: mesh_path.clone(),
            cause: source,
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
        check_partition(m).map_err(|why| bad(format!("partition '{mode}': {why}")))?;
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

/// What is wrong with one partition's numbers, if anything.
fn check_partition(m: &ManifestPartition) -> Result<(), String> {
    let points = [
        ("crop_center", m.crop_center),
        ("crop_half_extents", m.crop_half_extents),
        ("partition_origin", m.partition_origin),
        ("key_eye", m.key_eye),
        ("key_target", m.key_target),
    ];
    for (name, v) in points {
        if let Some(c) = v
            .iter()
            .find(|c| !c.is_finite() || c.abs() > MAX_COORDINATE_M)
        {
            return Err(format!(
                "{name} has {c:?}: every coordinate must be finite and within ±{MAX_COORDINATE_M} m"
            ));
        }
    }
    if let Some(h) = m.crop_half_extents.iter().find(|h| **h <= 0.0) {
        return Err(format!(
            "crop_half_extents has {h:?}: half extents must be positive"
        ));
    }
    if !m.crop_yaw_rad.is_finite() || m.crop_yaw_rad.abs() > std::f64::consts::TAU + 1e-9 {
        return Err(format!(
            "crop_yaw_rad = {:?} must be within ±2π",
            m.crop_yaw_rad
        ));
    }
    let key_distance = (Vector3::from(m.key_target) - Vector3::from(m.key_eye)).norm();
    if key_distance < MIN_KEY_VIEW_DISTANCE_M {
        return Err(format!(
            "key_eye and key_target are {key_distance} m apart: the key view needs a direction \
             (at least {MIN_KEY_VIEW_DISTANCE_M} m)"
        ));
    }
    Ok(())
}
