//! The dataset file, one per task mode (`<mode>.spds`), little-endian throughout:
//!
//! ```text
//! magic    8 bytes  "SPIRITDS"
//! version  u32      FORMAT_VERSION (1)
//! hlen     u32      length of the header
//! header   hlen     JSON: DatasetHeader (mode, params, camera, counts per split)
//! samples  ×count   split u8 (0 train, 1 validation, 2 test) · n u32 ·
//!                   partition_from_sensor 16 × f64 (row-major 4×4) ·
//!                   world_from_sensor 16 × f64 · points n × 3 × f32 (sensor frame, m)
//! trailer  8 bytes  sample count u32 · "END!"
//! ```
//!
//! The reader indexes nothing it read (clippy's `indexing_slicing` is denied here): every
//! access is checked, every count bounded by the bytes left.
//!
//! Another version, a bad magic, a header that does not parse, a count that disagrees with the
//! trailer or a file cut anywhere is an error that says which and where.

#![deny(clippy::indexing_slicing)]

use nalgebra::{Isometry3, Matrix4, Point3};

use crate::lie::isometry_from_matrix;
use crate::task_mode::TaskMode;

/// File magic.
pub const MAGIC: &[u8; 8] = b"SPIRITDS";
/// The format version this code reads and writes.
pub const FORMAT_VERSION: u32 = 1;
const TRAILER: &[u8; 4] = b"END!";

/// Which part of the data a sample belongs to (paper: 0.8 train / 0.2 test; the validation slice
/// for calibration is taken from train).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Split {
    /// Training.
    Train,
    /// Calibration (β, aleatoric noise), drawn from the training views.
    Validation,
    /// Held-out test.
    Test,
}

impl Split {
    fn to_byte(self) -> u8 {
        match self {
            Self::Train => 0,
            Self::Validation => 1,
            Self::Test => 2,
        }
    }

    fn from_byte(b: u8) -> Option<Self> {
        match b {
            0 => Some(Self::Train),
            1 => Some(Self::Validation),
            2 => Some(Self::Test),
            _ => None,
        }
    }
}

/// The header: what the file holds and how it was made.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DatasetHeader {
    /// The task mode (one expert of the mixture).
    pub mode: TaskMode,
    /// The parameters it was built with.
    pub params: super::DatasetParams,
    /// Samples per split: train, validation, test.
    pub counts: [usize; 3],
}

/// One sample.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    /// Its split.
    pub split: Split,
    /// Ground truth `partition_from_sensor` (`target_from_source`).
    pub partition_from_sensor: Isometry3<f64>,
    /// The camera pose it was rendered from.
    pub world_from_sensor: Isometry3<f64>,
    /// The cloud, sensor frame (m), voxel-downsampled.
    pub points_in_sensor: Vec<Point3<f32>>,
}

/// One mode's data.
#[derive(Debug, Clone, PartialEq)]
pub struct ModeDataset {
    /// The header.
    pub header: DatasetHeader,
    /// The samples, in view order.
    pub samples: Vec<Sample>,
}

/// Why a dataset file cannot be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DatasetError {
    /// Not a spirit dataset.
    #[error("not a spirit dataset (magic {found:?}, expected \"SPIRITDS\")")]
    Magic {
        /// The first bytes.
        found: Vec<u8>,
    },
    /// Another format version.
    #[error("dataset format version {found}; this build reads version {expected}")]
    Version {
        /// In the file.
        found: u32,
        /// What we read.
        expected: u32,
    },
    /// The header is not valid JSON of the expected shape.
    #[error("dataset header: {0}")]
    Header(String),
    /// The file ends early.
    #[error("dataset truncated at byte {offset}: {what}")]
    Truncated {
        /// Where the data ran out.
        offset: usize,
        /// What was being read.
        what: String,
    },
    /// A value that cannot be right.
    #[error("dataset sample {sample}: {problem}")]
    Invalid {
        /// Which sample.
        sample: usize,
        /// What is wrong.
        problem: String,
    },
}

fn pose_to_row_major(pose: &Isometry3<f64>) -> [f64; 16] {
    let m = pose.to_homogeneous();
    // Row-major: the transpose's column-major storage.
    let mut out = [0.0; 16];
    out.copy_from_slice(m.transpose().as_slice());
    out
}

/// Serialises a mode's data.
pub fn encode(data: &ModeDataset) -> Result<Vec<u8>, DatasetError> {
    let header =
        serde_json::to_vec(&data.header).map_err(|e| DatasetError::Header(e.to_string()))?;
    let points: usize = data.samples.iter().map(|s| s.points_in_sensor.len()).sum();
    let mut out = Vec::with_capacity(24 + header.len() + data.samples.len() * 261 + points * 12);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&(header.len() as u32).to_le_bytes());
    out.extend_from_slice(&header);
    for s in &data.samples {
        out.push(s.split.to_byte());
        out.extend_from_slice(&(s.points_in_sensor.len() as u32).to_le_bytes());
        for pose in [&s.partition_from_sensor, &s.world_from_sensor] {
            for v in pose_to_row_major(pose) {
                out.extend_from_slice(&v.to_le_bytes());
            }
        }
        for p in &s.points_in_sensor {
            for v in [p.x, p.y, p.z] {
                out.extend_from_slice(&v.to_le_bytes());
            }
        }
    }
    out.extend_from_slice(&(data.samples.len() as u32).to_le_bytes());
    out.extend_from_slice(TRAILER);
    Ok(out)
}

/// A cursor that names what it was reading when the bytes ran out.
struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

/// The smallest sample on disk (bytes): split, point count and two 4×4 f64 poses.
const MIN_SAMPLE_BYTES: usize = 1 + 4 + 2 * 128;

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize, what: impl FnOnce() -> String) -> Result<&'a [u8], DatasetError> {
        let end = self.at.checked_add(n).filter(|&e| e <= self.bytes.len());
        let Some(end) = end else {
            return Err(DatasetError::Truncated {
                offset: self.bytes.len(),
                what: what(),
            });
        };
        let s = self.bytes.get(self.at..end).unwrap_or_default();
        self.at = end;
        Ok(s)
    }

    /// The next `N` bytes as an array.
    fn array<const N: usize>(
        &mut self,
        what: impl FnOnce() -> String,
    ) -> Result<[u8; N], DatasetError> {
        let b = self.take(N, what)?;
        Ok(std::array::from_fn(|k| {
            b.get(k).copied().unwrap_or_default()
        }))
    }

    fn u32(&mut self, what: impl FnOnce() -> String) -> Result<u32, DatasetError> {
        Ok(u32::from_le_bytes(self.array(what)?))
    }
}

/// Reads a mode's data, checking everything the layout promises.
pub fn decode(bytes: &[u8]) -> Result<ModeDataset, DatasetError> {
    let mut r = Reader { bytes, at: 0 };
    let magic = r
        .take(8, || "the magic".into())
        .map_err(|_| DatasetError::Magic {
            found: bytes.iter().take(8).copied().collect(),
        })?;
    if magic != MAGIC {
        return Err(DatasetError::Magic {
            found: magic.to_vec(),
        });
    }
    let version = r.u32(|| "the version".into())?;
    if version != FORMAT_VERSION {
        return Err(DatasetError::Version {
            found: version,
            expected: FORMAT_VERSION,
        });
    }
    let hlen = r.u32(|| "the header length".into())? as usize;
    let header_bytes = r.take(hlen, || format!("the {hlen}-byte header"))?;
    let header: DatasetHeader =
        serde_json::from_slice(header_bytes).map_err(|e| DatasetError::Header(e.to_string()))?;
    // Counts come from the file: summed without overflow, and bounded by what the bytes left
    // can hold (a sample is at least its split, point count and two poses) before anything is
    // reserved for them.
    let count = header
        .counts
        .iter()
        .try_fold(0usize, |acc, &c| acc.checked_add(c))
        .ok_or_else(|| DatasetError::Header(format!("counts {:?} overflow", header.counts)))?;
    let left = bytes.len() - r.at;
    if count > left / MIN_SAMPLE_BYTES {
        return Err(DatasetError::Truncated {
            offset: bytes.len(),
            what: format!(
                "the header's counts {:?} say {count} samples, but the {left} bytes left hold \
                 at most {}",
                header.counts,
                left / MIN_SAMPLE_BYTES
            ),
        });
    }
    let mut samples = Vec::with_capacity(count);
    for i in 0..count {
        let [split_byte] = r.array(|| format!("sample {i} of {count}: its split"))?;
        let split = Split::from_byte(split_byte).ok_or_else(|| DatasetError::Invalid {
            sample: i,
            problem: format!("split byte {split_byte} is not 0, 1 or 2"),
        })?;
        let n = r.u32(|| format!("sample {i}: its point count"))? as usize;
        let mut poses = [Isometry3::identity(); 2];
        for (k, pose) in poses.iter_mut().enumerate() {
            let raw = r.take(128, || format!("sample {i}: pose {k}"))?;
            let mut v = [0.0; 16];
            for (slot, c) in v.iter_mut().zip(raw.chunks_exact(8)) {
                *slot = f64::from_le_bytes(c.try_into().unwrap_or_default());
            }
            *pose = isometry_from_matrix(&Matrix4::from_row_slice(&v)).map_err(|e| {
                DatasetError::Invalid {
                    sample: i,
                    problem: format!("pose {k}: {e}"),
                }
            })?;
        }
        let raw = r.take(n.saturating_mul(12), || {
            format!("sample {i}: its {n} points")
        })?;
        let mut points = Vec::with_capacity(n);
        for c in raw.chunks_exact(12) {
            let mut xyz = c
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes(b.try_into().unwrap_or_default()));
            let mut next = || xyz.next().unwrap_or(f32::NAN);
            let p = Point3::new(next(), next(), next());
            if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()) {
                return Err(DatasetError::Invalid {
                    sample: i,
                    problem: "a non-finite point".into(),
                });
            }
            points.push(p);
        }
        samples.push(Sample {
            split,
            partition_from_sensor: poses[0],
            world_from_sensor: poses[1],
            points_in_sensor: points,
        });
    }
    let written = r.u32(|| "the trailer".into())? as usize;
    let end = r.take(4, || "the trailer".into())?;
    if end != TRAILER || written != count {
        return Err(DatasetError::Invalid {
            sample: count,
            problem: format!("trailer says {written} samples, header {count}"),
        });
    }
    let counted = [Split::Train, Split::Validation, Split::Test]
        .map(|s| samples.iter().filter(|x| x.split == s).count());
    if counted != header.counts {
        return Err(DatasetError::Invalid {
            sample: count,
            problem: format!(
                "splits {counted:?} disagree with the header {:?}",
                header.counts
            ),
        });
    }
    if r.at != bytes.len() {
        return Err(DatasetError::Invalid {
            sample: count,
            problem: format!("{} bytes after the trailer", bytes.len() - r.at),
        });
    }
    Ok(ModeDataset { header, samples })
}
