//! PLY files (Turk 1994; the variant Open3D, `MeshLab` and `CloudCompare` read and write).
//!
//! Reads ASCII and `binary_little_endian` files with any scalar property types, vertex
//! positions (`x y z`), optional normals (`nx ny nz`), colours (`red green blue`) and faces
//! (`vertex_indices` lists, fan-triangulated); other elements and properties are skipped.
//! Writes positions and normals as `double` (lossless), colours as `uchar`.
//!
//! Written here rather than taken from a crate: `ply-rs`, the only PLY crate, is unmaintained
//! and cannot report *where* a truncated file ends, which the CLI's error messages need.

use std::path::{Path, PathBuf};

use nalgebra::{Point3, Vector3};

use super::{CloudError, PointCloud};

/// What went wrong reading or writing a PLY file. Every variant says where.
#[derive(Debug, thiserror::Error)]
pub enum PlyError {
    /// The file could not be read or written.
    #[error("{path}: {cause}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        cause: std::io::Error,
    },
    /// The header is malformed.
    #[error("PLY header line {line}: {message}")]
    Header {
        /// 1-based header line.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// The body ends before every declared element was read.
    #[error(
        "PLY file truncated: element '{element}' declares {declared} rows, only {read} could be read"
    )]
    Truncated {
        /// Element name.
        element: String,
        /// Rows the header declared.
        declared: usize,
        /// Rows read completely.
        read: usize,
    },
    /// A value in the body is not a number of the declared type.
    #[error("PLY element '{element}' row {row}: {message}")]
    Body {
        /// Element name.
        element: String,
        /// 0-based row.
        row: usize,
        /// What is wrong.
        message: String,
    },
    /// A face refers to a vertex that does not exist.
    #[error("PLY face {face} refers to vertex {index}, but there are {vertices} vertices")]
    FaceIndex {
        /// 0-based face.
        face: usize,
        /// The offending index.
        index: i64,
        /// Number of vertices.
        vertices: usize,
    },
    /// The data does not form a valid cloud.
    #[error(transparent)]
    Cloud(#[from] CloudError),
}

/// The body encoding to write.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum PlyFormat {
    /// Human-readable text.
    Ascii,
    /// Little-endian binary (compact, fast).
    BinaryLittleEndian,
}

/// Vertices (and optionally faces) read from or written to a PLY file.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PlyData {
    /// Vertex positions.
    pub points: Vec<Point3<f64>>,
    /// Vertex normals, when the file has `nx ny nz`.
    pub normals: Option<Vec<Vector3<f64>>>,
    /// Vertex colours, when the file has `red green blue`.
    pub colors: Option<Vec<[u8; 3]>>,
    /// Triangles (vertex indices), polygons fan-triangulated.
    pub triangles: Vec<[u32; 3]>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "char" | "int8" => Self::I8,
            "uchar" | "uint8" => Self::U8,
            "short" | "int16" => Self::I16,
            "ushort" | "uint16" => Self::U16,
            "int" | "int32" => Self::I32,
            "uint" | "uint32" => Self::U32,
            "float" | "float32" => Self::F32,
            "double" | "float64" => Self::F64,
            _ => return None,
        })
    }
    fn size(self) -> usize {
        match self {
            Self::I8 | Self::U8 => 1,
            Self::I16 | Self::U16 => 2,
            Self::I32 | Self::U32 | Self::F32 => 4,
            Self::F64 => 8,
        }
    }
    fn is_float(self) -> bool {
        matches!(self, Self::F32 | Self::F64)
    }
}

#[derive(Debug, Clone)]
enum Property {
    Scalar {
        name: String,
        ty: Scalar,
    },
    List {
        name: String,
        count: Scalar,
        item: Scalar,
    },
}

#[derive(Debug, Clone)]
struct Element {
    name: String,
    count: usize,
    properties: Vec<Property>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Encoding {
    Ascii,
    BinaryLe,
}

struct Header {
    encoding: Encoding,
    elements: Vec<Element>,
    body_start: usize,
}

fn header_err(line: usize, message: impl Into<String>) -> PlyError {
    PlyError::Header {
        line,
        message: message.into(),
    }
}

#[deny(clippy::indexing_slicing)]
fn parse_header(bytes: &[u8]) -> Result<Header, PlyError> {
    let mut pos = 0;
    let mut line_no = 0;
    let mut encoding = None;
    let mut elements: Vec<Element> = Vec::new();
    loop {
        let rest = bytes.get(pos..).unwrap_or_default();
        let Some(end) = rest.iter().position(|&b| b == b'\n') else {
            return Err(header_err(line_no + 1, "file ends before 'end_header'"));
        };
        let raw = rest.get(..end).unwrap_or_default();
        pos += end + 1;
        line_no += 1;
        let line = std::str::from_utf8(raw)
            .map_err(|_| header_err(line_no, "header is not text"))?
            .trim_end_matches('\r')
            .trim();
        let words: Vec<&str> = line.split_whitespace().collect();
        if line_no == 1 {
            if line != "ply" {
                return Err(header_err(1, "not a PLY file (first line is not 'ply')"));
            }
            continue;
        }
        match words.as_slice() {
            [] | ["comment" | "obj_info", ..] => {}
            ["format", fmt, _version] => {
                encoding = Some(match *fmt {
                    "ascii" => Encoding::Ascii,
                    "binary_little_endian" => Encoding::BinaryLe,
                    other => {
                        return Err(header_err(
                            line_no,
                            format!(
                                "format '{other}' is not supported (ascii, binary_little_endian)"
                            ),
                        ));
                    }
                });
            }
            ["element", name, count] => {
                let count = count.parse::<usize>().map_err(|_| {
                    header_err(line_no, format!("element count '{count}' is not a number"))
                })?;
                elements.push(Element {
                    name: (*name).to_string(),
                    count,
                    properties: Vec::new(),
                });
            }
            ["property", "list", count, item, name] => {
                let count = Scalar::parse(count)
                    .ok_or_else(|| header_err(line_no, format!("unknown type '{count}'")))?;
                let item = Scalar::parse(item)
                    .ok_or_else(|| header_err(line_no, format!("unknown type '{item}'")))?;
                if count.is_float() {
                    return Err(header_err(line_no, "a list count must be an integer type"));
                }
                elements
                    .last_mut()
                    .ok_or_else(|| header_err(line_no, "property before any element"))?
                    .properties
                    .push(Property::List {
                        name: (*name).to_string(),
                        count,
                        item,
                    });
            }
            ["property", ty, name] => {
                let ty = Scalar::parse(ty)
                    .ok_or_else(|| header_err(line_no, format!("unknown type '{ty}'")))?;
                elements
                    .last_mut()
                    .ok_or_else(|| header_err(line_no, "property before any element"))?
                    .properties
                    .push(Property::Scalar {
                        name: (*name).to_string(),
                        ty,
                    });
            }
            ["end_header"] => break,
            _ => return Err(header_err(line_no, format!("cannot parse '{line}'"))),
        }
    }
    let encoding = encoding.ok_or_else(|| header_err(line_no, "no 'format' line"))?;
    Ok(Header {
        encoding,
        elements,
        body_start: pos,
    })
}

/// A cursor over the body that yields numbers in either encoding.
struct Body<'a> {
    bytes: &'a [u8],
    pos: usize,
    encoding: Encoding,
}

/// `b` as an array of `N` bytes (zeros if its length is not `N`).
fn arr<const N: usize>(b: &[u8]) -> [u8; N] {
    b.try_into().unwrap_or([0; N])
}

#[deny(clippy::indexing_slicing)]
impl Body<'_> {
    /// The next value, `Ok(None)` at the end of the data, `Err` on a malformed value.
    fn next(&mut self, ty: Scalar) -> Result<Option<f64>, String> {
        match self.encoding {
            Encoding::Ascii => {
                let space = |b: Option<&u8>| b.map(u8::is_ascii_whitespace);
                while space(self.bytes.get(self.pos)) == Some(true) {
                    self.pos += 1;
                }
                let start = self.pos;
                while space(self.bytes.get(self.pos)) == Some(false) {
                    self.pos += 1;
                }
                if start == self.pos {
                    return Ok(None);
                }
                let tok = std::str::from_utf8(self.bytes.get(start..self.pos).unwrap_or_default())
                    .map_err(|_| "value is not text".to_string())?;
                tok.parse::<f64>()
                    .map(Some)
                    .map_err(|_| format!("'{tok}' is not a number"))
            }
            Encoding::BinaryLe => {
                let n = ty.size();
                let Some(b) = self.bytes.get(self.pos..self.pos + n) else {
                    return Ok(None);
                };
                self.pos += n;
                // `b` has the type's size (the `get` above): `arr` cannot miss.
                Ok(Some(match ty {
                    Scalar::I8 => f64::from(i8::from_le_bytes(arr(b))),
                    Scalar::U8 => f64::from(u8::from_le_bytes(arr(b))),
                    Scalar::I16 => f64::from(i16::from_le_bytes(arr(b))),
                    Scalar::U16 => f64::from(u16::from_le_bytes(arr(b))),
                    Scalar::I32 => f64::from(i32::from_le_bytes(arr(b))),
                    Scalar::U32 => f64::from(u32::from_le_bytes(arr(b))),
                    Scalar::F32 => f64::from(f32::from_le_bytes(arr(b))),
                    Scalar::F64 => f64::from_le_bytes(arr(b)),
                }))
            }
        }
    }
}

/// Parses a whole PLY file held in memory.
#[deny(clippy::indexing_slicing)]
pub fn parse_ply(bytes: &[u8]) -> Result<PlyData, PlyError> {
    let header = parse_header(bytes)?;
    let mut body = Body {
        bytes,
        pos: header.body_start,
        encoding: header.encoding,
    };
    let mut data = PlyData::default();
    let mut faces_seen = 0usize;
    for element in &header.elements {
        let find = |n: &str| {
            element
                .properties
                .iter()
                .position(|p| matches!(p, Property::Scalar { name, .. } if name == n))
        };
        let xyz = [find("x"), find("y"), find("z")];
        let nxyz = [find("nx"), find("ny"), find("nz")];
        let rgb = [find("red"), find("green"), find("blue")];
        let is_vertex = element.name == "vertex";
        if is_vertex && xyz.iter().any(Option::is_none) {
            return Err(header_err(
                0,
                "element 'vertex' lacks one of the properties x, y, z",
            ));
        }
        let has_normals = is_vertex && nxyz.iter().all(Option::is_some);
        let has_colors = is_vertex && rgb.iter().all(Option::is_some);
        // The header's counts are not trusted for allocation: a corrupt count must not abort.
        let cap = element.count.min(1 << 20);
        if is_vertex {
            data.points.reserve(cap);
            if has_normals {
                data.normals = Some(Vec::with_capacity(cap));
            }
            if has_colors {
                data.colors = Some(Vec::with_capacity(cap));
            }
        }
        if element.properties.is_empty() {
            // Rows of nothing take no bytes: the count cannot be checked against the body, and
            // looping over it (up to 2^64 − 1) would hang. There is nothing to read.
            continue;
        }
        let mut row_values = vec![0.0; element.properties.len()];
        let mut list: Vec<f64> = Vec::new();
        for row in 0..element.count {
            let truncated = || PlyError::Truncated {
                element: element.name.clone(),
                declared: element.count,
                read: row,
            };
            let body_err = |message: String| PlyError::Body {
                element: element.name.clone(),
                row,
                message,
            };
            for (value, prop) in row_values.iter_mut().zip(&element.properties) {
                match prop {
                    Property::Scalar { ty, .. } => {
                        *value = body.next(*ty).map_err(body_err)?.ok_or_else(truncated)?;
                    }
                    Property::List { name, count, item } => {
                        let n = body.next(*count).map_err(body_err)?.ok_or_else(truncated)?;
                        if !(0.0..=1e6).contains(&n) || n.fract() != 0.0 {
                            return Err(body_err(format!("list '{name}' has invalid length {n}")));
                        }
                        list.clear();
                        for _ in 0..n as usize {
                            list.push(body.next(*item).map_err(body_err)?.ok_or_else(truncated)?);
                        }
                        if element.name == "face"
                            && (name == "vertex_indices" || name == "vertex_index")
                        {
                            let (first, rest) = list.split_first().unwrap_or((&0.0, &[]));
                            for pair in rest.windows(2) {
                                let tri = [
                                    *first,
                                    pair.first().copied().unwrap_or(-1.0),
                                    pair.last().copied().unwrap_or(-1.0),
                                ];
                                let mut out = [0u32; 3];
                                for (slot, &v) in out.iter_mut().zip(&tri) {
                                    if v < 0.0 || v.fract() != 0.0 || v >= data.points.len() as f64
                                    {
                                        return Err(PlyError::FaceIndex {
                                            face: faces_seen,
                                            index: v as i64,
                                            vertices: data.points.len(),
                                        });
                                    }
                                    *slot = v as u32;
                                }
                                data.triangles.push(out);
                            }
                            faces_seen += 1;
                        }
                    }
                }
            }
            if is_vertex {
                let get = |idx: [Option<usize>; 3]| {
                    idx.map(|i| i.and_then(|i| row_values.get(i).copied()).unwrap_or(0.0))
                };
                let [x, y, z] = get(xyz);
                data.points.push(Point3::new(x, y, z));
                if let Some(ns) = data.normals.as_mut() {
                    let [a, b, c] = get(nxyz);
                    ns.push(Vector3::new(a, b, c));
                }
                if let Some(cs) = data.colors.as_mut() {
                    let float_colour = rgb.iter().flatten().any(|&i| {
                        matches!(element.properties.get(i), Some(Property::Scalar { ty, .. }) if ty.is_float())
                    });
                    let scale = if float_colour { 255.0 } else { 1.0 };
                    cs.push(get(rgb).map(|v| (v * scale).round().clamp(0.0, 255.0) as u8));
                }
            }
        }
    }
    Ok(data)
}

/// Serialises vertices (positions, optional normals and colours) and triangles.
pub fn to_ply_bytes(data: &PlyData, format: PlyFormat) -> Vec<u8> {
    use std::fmt::Write as _;
    let mut header = String::from("ply\n");
    header.push_str(match format {
        PlyFormat::Ascii => "format ascii 1.0\n",
        PlyFormat::BinaryLittleEndian => "format binary_little_endian 1.0\n",
    });
    header.push_str("comment written by spirit\n");
    let _ = writeln!(header, "element vertex {}", data.points.len());
    header.push_str("property double x\nproperty double y\nproperty double z\n");
    if data.normals.is_some() {
        header.push_str("property double nx\nproperty double ny\nproperty double nz\n");
    }
    if data.colors.is_some() {
        header.push_str("property uchar red\nproperty uchar green\nproperty uchar blue\n");
    }
    if !data.triangles.is_empty() {
        let _ = writeln!(header, "element face {}", data.triangles.len());
        header.push_str("property list uchar uint vertex_indices\n");
    }
    header.push_str("end_header\n");
    let mut out = header.into_bytes();
    match format {
        PlyFormat::Ascii => {
            let mut s = String::new();
            for (i, p) in data.points.iter().enumerate() {
                let _ = write!(s, "{} {} {}", p.x, p.y, p.z);
                if let Some(ns) = &data.normals {
                    let _ = write!(s, " {} {} {}", ns[i].x, ns[i].y, ns[i].z);
                }
                if let Some(cs) = &data.colors {
                    let _ = write!(s, " {} {} {}", cs[i][0], cs[i][1], cs[i][2]);
                }
                s.push('\n');
            }
            for t in &data.triangles {
                let _ = writeln!(s, "3 {} {} {}", t[0], t[1], t[2]);
            }
            out.extend_from_slice(s.as_bytes());
        }
        PlyFormat::BinaryLittleEndian => {
            for (i, p) in data.points.iter().enumerate() {
                for v in [p.x, p.y, p.z] {
                    out.extend_from_slice(&v.to_le_bytes());
                }
                if let Some(ns) = &data.normals {
                    for v in [ns[i].x, ns[i].y, ns[i].z] {
                        out.extend_from_slice(&v.to_le_bytes());
                    }
                }
                if let Some(cs) = &data.colors {
                    out.extend_from_slice(&cs[i]);
                }
            }
            for t in &data.triangles {
                out.push(3);
                for v in t {
                    out.extend_from_slice(&v.to_le_bytes());
                }
            }
        }
    }
    out
}

/// Reads a PLY file from disk.
pub fn read_ply(path: &Path) -> Result<PlyData, PlyError> {
    let bytes = std::fs::read(path).map_err(|source| PlyError::Io {
        path: path.to_path_buf(),
        cause: source,
    })?;
    parse_ply(&bytes)
}

/// Writes a PLY file to disk.
pub fn write_ply(path: &Path, data: &PlyData, format: PlyFormat) -> Result<(), PlyError> {
    std::fs::write(path, to_ply_bytes(data, format)).map_err(|source| PlyError::Io {
        path: path.to_path_buf(),
        cause: source,
    })
}

/// Reads a point cloud (faces ignored) into `frame_id`; non-finite points are dropped and counted.
pub fn read_cloud(path: &Path, frame_id: &str) -> Result<PointCloud, PlyError> {
    let data = read_ply(path)?;
    Ok(PointCloud::from_parts(
        frame_id,
        data.points,
        data.normals,
        data.colors,
    )?)
}

/// Writes a point cloud with whatever attributes it has.
pub fn write_cloud(path: &Path, cloud: &PointCloud, format: PlyFormat) -> Result<(), PlyError> {
    let data = PlyData {
        points: cloud.points().to_vec(),
        normals: cloud.normals().map(<[_]>::to_vec),
        colors: cloud.colors().map(<[_]>::to_vec),
        triangles: Vec::new(),
    };
    write_ply(path, &data, format)
}
