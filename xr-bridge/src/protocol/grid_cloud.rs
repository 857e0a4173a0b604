//! Cloud coding 2, "grid-delta-deflate" (PROTOCOL.md, "Cloud codings"): positions on a regular
//! grid of [`GRID_RESOLUTION_M`] in the cloud's frame, each point sent as its difference from
//! a prediction made from the point before it — a depth sensor's scan order keeps neighbours a
//! few millimetres apart, so most differences fit one byte — as zig-zag LEB128 varints in one
//! plane per axis, colour as per-channel RGB565 differences in three byte planes, and the
//! planes compressed with raw DEFLATE (RFC 1951).
//!
//! The prediction: depth (z) is the previous point's; x and y are either the previous point's
//! or — when the cloud is in its sensor's frame, where points lie on rays through the origin —
//! the previous point's ray scaled to the new depth (`x̂ = x₋₁ · z / z₋₁`), which removes the
//! depth noise that a pinhole's x = u·z and y = v·z carry. The encoder picks whichever leaves
//! the smaller differences and says so in the message's flags.
//!
//! Why DEFLATE and not zstd or lz4 (which compress faster or smaller): every browser can
//! inflate it without WebAssembly (the page uses fflate's small synchronous inflater; the
//! browsers' own `DecompressionStream` is asynchronous, which cost a frame or more per cloud on
//! a busy page), and any zlib decodes it; the planes and the prediction do the modelling an entropy
//! coder would otherwise need (Cloudini's observation: per-field deltas first, a generic coder
//! after). Each plane is its own run of DEFLATE blocks, Huffman-coded without string matching:
//! the differences are noise, which matching only makes dearer (measured on the demo's clouds:
//! within 0.1 bit of each plane's order-0 entropy, smaller than miniz's level 6 and ten times
//! faster; BENCHMARKS.md, "Cloud codings").
//!
//! Pure bytes: no I/O.

use nalgebra::Point3;

use super::{DecodeError, QuantisedCloud};

/// The grid step (m): 1 mm, so a coordinate is within 0.5 mm of where it was quantised from.
pub const GRID_RESOLUTION_M: f32 = 0.001;

/// Largest cell magnitude per axis (2²³ − 1): ±8.4 km at 1 mm; a cloud farther from its frame's
/// origin coarsens the grid to fit. Keeps every product the ray prediction forms exact in a
/// JavaScript double.
pub const MAX_GRID_CELL: i32 = (1 << 23) - 1;

/// Bytes a varint may take at most (a difference below 2²⁵ in zig-zag form: 4 × 7 bits).
const MAX_VARINT_BYTES: usize = 4;

/// The smallest previous depth (cells) a ray prediction scales from: nearer than 6.4 cm the
/// ratio is too coarse to predict anything.
const MIN_RAY_DEPTH: i64 = 64;

/// A cloud on a regular grid: point `i` is `cells[i] · resolution_m`, in the cloud's frame.
#[derive(Debug, Clone, PartialEq)]
pub struct GridCloud {
    /// The grid step (m): [`GRID_RESOLUTION_M`] unless a coordinate needs more than
    /// [`MAX_GRID_CELL`] steps.
    pub resolution_m: f32,
    /// Grid cell per point, `x, y, z`, each within ±[`MAX_GRID_CELL`].
    pub cells: Vec<[i32; 3]>,
    /// RGB565 per point, if the cloud has colour.
    pub colours: Option<Vec<u16>>,
}

/// What [`GridCloud::unpack`] gives: the cell and, with colour, the RGB565 of each point.
pub type CellsAndColours = (Vec<[i32; 3]>, Option<Vec<u16>>);

/// A packed cloud: the DEFLATE bytes and whether x and y were predicted along rays.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Packed {
    /// Raw DEFLATE of the planes.
    pub bytes: Vec<u8>,
    /// x and y predicted along the previous point's ray (flag bit 1 of the message).
    pub along_rays: bool,
}

/// The prediction of x (or y) from the previous point's `previous` and depth `z_previous` at
/// depth `z`: along the ray, `⌊(2·previous·z + z₋₁) / (2·z₋₁)⌋` (the nearest integer, halves
/// up), when `z₋₁ ≥ 64` and `z₋₁ / 2 ≤ z ≤ 2·z₋₁`; else `previous`. Every value is an integer
/// below 2⁴⁸, so a JavaScript double computes the same.
fn predict(previous: i64, z_previous: i64, z: i64, along_rays: bool) -> i64 {
    if along_rays && z_previous >= MIN_RAY_DEPTH && 2 * z >= z_previous && z <= 2 * z_previous {
        (2 * previous * z + z_previous).div_euclid(2 * z_previous)
    } else {
        previous
    }
}

impl GridCloud {
    /// Puts finite `points` on the grid (non-finite ones are skipped with their colours), with
    /// optional RGB565 `colours` (must match `points` in length, else colour is dropped).
    pub fn from_points(points: &[Point3<f32>], colours: Option<&[u16]>) -> Self {
        let colours = colours.filter(|c| c.len() == points.len());
        let finite = |p: &Point3<f32>| p.iter().all(|c| c.is_finite());
        let farthest = points
            .iter()
            .filter(|p| finite(p))
            .map(|p| p.coords.amax())
            .fold(0.0_f32, f32::max);
        let resolution_m = GRID_RESOLUTION_M.max(farthest / MAX_GRID_CELL as f32 * 1.0001);
        let limit = MAX_GRID_CELL as f32;
        let mut cells = Vec::with_capacity(points.len());
        let mut kept = colours.map(|_| Vec::with_capacity(points.len()));
        for (i, p) in points.iter().enumerate() {
            if !finite(p) {
                continue;
            }
            let cell = |a: usize| (p[a] / resolution_m).round().clamp(-limit, limit) as i32;
            cells.push([cell(0), cell(1), cell(2)]);
            if let (Some(out), Some(c)) = (kept.as_mut(), colours) {
                out.push(c.get(i).copied().unwrap_or(0));
            }
        }
        Self {
            resolution_m,
            cells,
            colours: kept,
        }
    }

    /// The grid form of a cloud already quantised for coding 1, point for point in the same
    /// order (so one decimation's indices serve both codings). Each coordinate is then within
    /// `resolution_m / 2 + extent / 131070` of the source point.
    pub fn from_quantised(cloud: &QuantisedCloud) -> Self {
        let points: Vec<Point3<f32>> = (0..cloud.len()).map(|i| cloud.point(i)).collect();
        Self::from_points(&points, cloud.colours.as_deref())
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.cells.len()
    }

    /// Whether it has no points.
    pub fn is_empty(&self) -> bool {
        self.cells.is_empty()
    }

    /// Point `i` in metres (cloud frame); `None` past the end.
    pub fn point(&self, i: usize) -> Option<Point3<f32>> {
        let c = self.cells.get(i)?;
        Some(Point3::new(
            c[0] as f32 * self.resolution_m,
            c[1] as f32 * self.resolution_m,
            c[2] as f32 * self.resolution_m,
        ))
    }

    /// The points at `indices`, in that order (indices past the end are skipped), packed with
    /// whichever prediction leaves the smaller differences: what follows a compact cloud
    /// message's header.
    pub fn pack(&self, indices: &[usize]) -> Packed {
        let chosen: Vec<[i32; 3]> = indices
            .iter()
            .filter_map(|&i| self.cells.get(i).copied())
            .collect();
        let along_rays = rays_predict_better(&chosen);
        let (planes, ends) = self.planes(indices, along_rays);
        Packed {
            bytes: deflate_planes(&planes, &ends),
            along_rays,
        }
    }

    /// The planes [`GridCloud::pack`] compresses, uncompressed, and where each ends (for
    /// measuring the coding).
    #[doc(hidden)]
    pub fn planes(&self, indices: &[usize], along_rays: bool) -> (Vec<u8>, Vec<usize>) {
        let chosen: Vec<usize> = indices
            .iter()
            .copied()
            .filter(|&i| i < self.len())
            .collect();
        let cell = |i: usize, axis: usize| i64::from(self.cells.get(i).map_or(0, |c| c[axis]));
        let mut planes =
            Vec::with_capacity(chosen.len() * if self.colours.is_some() { 6 } else { 3 });
        let mut ends = Vec::with_capacity(6);
        // Depth first: the x and y predictions need the point's own depth.
        let mut previous = 0_i64;
        for &i in &chosen {
            let z = cell(i, 2);
            push_varint(&mut planes, zigzag(z - previous));
            previous = z;
        }
        ends.push(planes.len());
        for axis in 0..2 {
            let (mut previous, mut z_previous) = (0_i64, 0_i64);
            for &i in &chosen {
                let (v, z) = (cell(i, axis), cell(i, 2));
                push_varint(
                    &mut planes,
                    zigzag(v - predict(previous, z_previous, z, along_rays)),
                );
                (previous, z_previous) = (v, z);
            }
            ends.push(planes.len());
        }
        if let Some(colours) = &self.colours {
            for (shift, mask) in RGB565_CHANNELS {
                let mut previous = 0_u16;
                for &i in &chosen {
                    let v = (colours.get(i).copied().unwrap_or(0) >> shift) & mask;
                    planes.push((v.wrapping_sub(previous) & mask) as u8);
                    previous = v;
                }
                ends.push(planes.len());
            }
        }
        (planes, ends)
    }

    /// Inflates and decodes `count` points packed by [`GridCloud::pack`] (with colour planes if
    /// `colour`, x and y predicted along rays if `along_rays`), refusing anything that is not
    /// exactly that: a corrupt or oversized DEFLATE stream, a varint longer than a difference
    /// can be, a cell off the grid, planes that end early, bytes left over.
    #[deny(clippy::indexing_slicing)]
    pub fn unpack(
        packed: &[u8],
        count: usize,
        colour: bool,
        along_rays: bool,
    ) -> Result<CellsAndColours, DecodeError> {
        let field = "compact_cloud.points";
        let limit = count
            .saturating_mul(3 * MAX_VARINT_BYTES + if colour { 3 } else { 0 })
            .max(1);
        let planes =
            miniz_oxide::inflate::decompress_to_vec_with_limit(packed, limit).map_err(|e| {
                invalid(
                    field,
                    format!(
                        "not a raw DEFLATE stream of at most {limit} bytes ({:?})",
                        e.status
                    ),
                )
            })?;
        // Each point takes at least one byte per axis: checked before anything is allocated
        // for a count the message only claims.
        if planes.len() < count.saturating_mul(3) {
            return Err(invalid(field, "the position planes end early"));
        }
        let mut at = 0_usize;
        let mut cells = vec![[0_i32; 3]; count];
        let on_grid = |v: i64| -> Result<i32, DecodeError> {
            i32::try_from(v)
                .ok()
                .filter(|c| c.abs() <= MAX_GRID_CELL)
                .ok_or_else(|| invalid(field, format!("cell {v} is off the grid")))
        };
        let mut previous = 0_i64;
        for cell in &mut cells {
            let z = previous + unzigzag(read_varint(&planes, &mut at)?);
            if let Some(c) = cell.get_mut(2) {
                *c = on_grid(z)?;
            }
            previous = z;
        }
        for axis in 0..2 {
            let (mut previous, mut z_previous) = (0_i64, 0_i64);
            for cell in &mut cells {
                let z = i64::from(cell.get(2).copied().unwrap_or(0));
                let v = predict(previous, z_previous, z, along_rays)
                    + unzigzag(read_varint(&planes, &mut at)?);
                if let Some(c) = cell.get_mut(axis) {
                    *c = on_grid(v)?;
                }
                (previous, z_previous) = (v, z);
            }
        }
        let colours = if colour {
            let mut out = vec![0_u16; count];
            for (shift, mask) in RGB565_CHANNELS {
                let plane = planes
                    .get(at..at.saturating_add(count))
                    .ok_or_else(|| invalid(field, "the colour planes end early"))?;
                at += count;
                let mut previous = 0_u16;
                for (c, &d) in out.iter_mut().zip(plane) {
                    previous = previous.wrapping_add(u16::from(d)) & mask;
                    *c |= previous << shift;
                }
            }
            Some(out)
        } else {
            None
        };
        if at != planes.len() {
            return Err(invalid(
                field,
                format!("{} bytes after {count} points", planes.len() - at),
            ));
        }
        Ok((cells, colours))
    }
}

/// Raw DEFLATE of `planes`, each `planes[ends[k-1]..ends[k]]` Huffman-coded in blocks of its
/// own (a sync flush between planes: one stream whose every block has its plane's table).
fn deflate_planes(planes: &[u8], ends: &[usize]) -> Vec<u8> {
    use miniz_oxide::deflate::core::{
        CompressionStrategy, CompressorOxide, TDEFLFlush, compress_to_output,
        create_comp_flags_from_zip_params,
    };
    let mut compressor = CompressorOxide::new(create_comp_flags_from_zip_params(
        1,
        0,
        CompressionStrategy::HuffmanOnly as i32,
    ));
    let mut out = Vec::with_capacity(planes.len() / 2 + 64);
    let mut start = 0;
    for (k, &end) in ends.iter().enumerate() {
        let plane = planes.get(start..end.min(planes.len())).unwrap_or_default();
        let flush = if k + 1 == ends.len() {
            TDEFLFlush::Finish
        } else {
            TDEFLFlush::Sync
        };
        let _ = compress_to_output(&mut compressor, plane, flush, |bytes| {
            out.extend_from_slice(bytes);
            true
        });
        start = end;
    }
    out
}

/// Whether predicting x and y along rays leaves smaller differences than the previous point's
/// values do (summed magnitudes over the cloud; one pass, no allocation).
fn rays_predict_better(cells: &[[i32; 3]]) -> bool {
    let (mut plain, mut rays) = (0_i64, 0_i64);
    let mut previous = [0_i64; 3];
    for c in cells {
        let z = i64::from(c[2]);
        for axis in 0..2 {
            let v = i64::from(c[axis]);
            plain += (v - previous[axis]).abs();
            rays += (v - predict(previous[axis], previous[2], z, true)).abs();
        }
        previous = [i64::from(c[0]), i64::from(c[1]), z];
    }
    rays < plain
}

/// RGB565's channels as (shift, mask): red, green, blue.
const RGB565_CHANNELS: [(u16, u16); 3] = [(11, 0x1f), (5, 0x3f), (0, 0x1f)];

fn zigzag(v: i64) -> u32 {
    ((v << 1) ^ (v >> 63)) as u32
}

fn unzigzag(z: u32) -> i64 {
    i64::from(z >> 1) ^ -i64::from(z & 1)
}

fn push_varint(out: &mut Vec<u8>, mut v: u32) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

#[deny(clippy::indexing_slicing)]
fn read_varint(bytes: &[u8], at: &mut usize) -> Result<u32, DecodeError> {
    let mut v = 0_u32;
    for k in 0..MAX_VARINT_BYTES {
        let b = *bytes
            .get(*at)
            .ok_or_else(|| invalid("compact_cloud.points", "the position planes end early"))?;
        *at += 1;
        v |= u32::from(b & 0x7f) << (7 * k);
        if b & 0x80 == 0 {
            return Ok(v);
        }
    }
    Err(invalid(
        "compact_cloud.points",
        format!("a step longer than {MAX_VARINT_BYTES} varint bytes"),
    ))
}

fn invalid(field: &'static str, why: impl Into<String>) -> DecodeError {
    DecodeError::Invalid {
        field,
        why: why.into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// A pinhole camera's scan (optical frame: z forward, 56° across 160 columns) of a tilted,
    /// wavy wall about 2 m away, row by row, with depth noise of ±6 mm: `p = z · (u, v, 1)`.
    fn scan(width: usize, height: usize) -> Vec<Point3<f32>> {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut out = Vec::new();
        for row in 0..height {
            for col in 0..width {
                let (u, v) = (
                    (col as f32 - width as f32 / 2.0) / 150.0,
                    (row as f32 - height as f32 / 2.0) / 150.0,
                );
                let z = 2.0 + 0.4 * u + 0.05 * (8.0 * v).sin() + rng.random_range(-0.006..0.006);
                out.push(Point3::new(u * z, v * z, z));
            }
        }
        out
    }

    fn unpacked(grid: &GridCloud, indices: &[usize]) -> CellsAndColours {
        let p = grid.pack(indices);
        let n = indices.iter().filter(|&&i| i < grid.len()).count();
        GridCloud::unpack(&p.bytes, n, grid.colours.is_some(), p.along_rays).expect("unpacks")
    }

    #[test]
    fn zigzag_and_varints_round_trip_at_their_edges() {
        for v in [
            0_i64,
            1,
            -1,
            63,
            -64,
            64,
            1 << 20,
            -(1 << 24),
            (1 << 25) - 1,
        ] {
            assert_eq!(unzigzag(zigzag(v)), v, "{v}");
            let mut bytes = Vec::new();
            push_varint(&mut bytes, zigzag(v));
            let mut at = 0;
            assert_eq!(read_varint(&bytes, &mut at), Ok(zigzag(v)));
            assert_eq!(at, bytes.len());
        }
        // Small differences take one byte: the point of the coding.
        let mut one = Vec::new();
        push_varint(&mut one, zigzag(-63));
        assert_eq!(one.len(), 1);
    }

    #[test]
    fn the_ray_prediction_scales_to_the_new_depth_and_rounds_halves_up() {
        // x = 100 at depth 1000 → 200 at depth 2000 on the same ray.
        assert_eq!(predict(100, 1000, 2000, true), 200);
        assert_eq!(predict(-100, 1000, 2000, true), -200);
        // 1.5 → 2 and −1.5 → −1: halves up, on both sides (JavaScript's Math.floor(x + ½)).
        assert_eq!(predict(1, 1000, 1500, true), 2);
        assert_eq!(predict(-1, 1000, 1500, true), -1);
        // Too near, a jump of more than ×2 either way, or not asked for: the previous value.
        assert_eq!(predict(100, 63, 63, true), 100);
        assert_eq!(predict(100, 1000, 2001, true), 100);
        assert_eq!(predict(100, 1000, 499, true), 100);
        assert_eq!(predict(100, 1000, 2000, false), 100);
        // The largest operands stay exact (2 · 2²³ · 2²⁴ < 2⁴⁹, far below 2⁵³).
        let big = i64::from(MAX_GRID_CELL);
        assert_eq!(predict(big, big / 2, 2 * (big / 2), true), 2 * big);
    }

    #[test]
    fn points_come_back_within_half_a_millimetre() {
        let points = scan(120, 80);
        let grid = GridCloud::from_points(&points, None);
        assert_eq!(grid.resolution_m.to_bits(), GRID_RESOLUTION_M.to_bits());
        let all: Vec<usize> = (0..grid.len()).collect();
        let (cells, colours) = unpacked(&grid, &all);
        assert!(colours.is_none());
        assert_eq!(cells, grid.cells);
        for (i, p) in points.iter().enumerate() {
            let q = grid.point(i).unwrap();
            for a in 0..3 {
                // Half a step, plus f32 rounding of a value near 2 m.
                assert!((p[a] - q[a]).abs() <= 0.5e-3 + 1e-6, "point {i} axis {a}");
            }
        }
    }

    #[test]
    fn a_sensor_scan_is_predicted_along_rays_and_costs_under_one_and_a_half_bytes() {
        let grid = GridCloud::from_points(&scan(160, 120), None);
        let all: Vec<usize> = (0..grid.len()).collect();
        let packed = grid.pack(&all);
        assert!(packed.along_rays);
        let (planes, ends) = grid.planes(&all, false);
        let plain = deflate_planes(&planes, &ends).len();
        assert!(
            packed.bytes.len() * 10 < plain * 9,
            "rays {} vs plain {plain} bytes",
            packed.bytes.len()
        );
        let per_point = packed.bytes.len() as f64 / all.len() as f64;
        assert!(per_point < 1.5, "{per_point:.2} B/pt");
    }

    #[test]
    fn a_cloud_not_in_its_sensor_frame_keeps_the_plain_prediction() {
        // A floor at z = 0 in the world frame: no depth to scale from.
        let points: Vec<Point3<f32>> = (0..2000)
            .map(|i| Point3::new((i % 50) as f32 * 0.01, (i / 50) as f32 * 0.01, 0.0))
            .collect();
        let grid = GridCloud::from_points(&points, None);
        let all: Vec<usize> = (0..grid.len()).collect();
        assert!(!grid.pack(&all).along_rays);
        assert_eq!(unpacked(&grid, &all).0, grid.cells);
    }

    #[test]
    fn colour_and_subsets_round_trip_exactly() {
        let points = scan(60, 40);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let colours: Vec<u16> = (0..points.len()).map(|_| rng.random()).collect();
        let grid = GridCloud::from_points(&points, Some(&colours));
        // Every third point, backwards, plus indices past the end (skipped).
        let mut chosen: Vec<usize> = (0..grid.len()).step_by(3).rev().collect();
        chosen.push(grid.len() + 5);
        let (cells, decoded) = unpacked(&grid, &chosen);
        for (k, &i) in chosen.iter().take(cells.len()).enumerate() {
            assert_eq!(cells[k], grid.cells[i]);
            assert_eq!(decoded.as_ref().unwrap()[k], colours[i]);
        }
        assert_eq!(cells.len(), chosen.len() - 1);
    }

    #[test]
    fn a_far_cloud_coarsens_the_grid_instead_of_overflowing() {
        let points = [Point3::new(0.0, 0.0, 0.0), Point3::new(40_000.0, 1.0, -3.0)];
        let grid = GridCloud::from_points(&points, None);
        assert!(grid.resolution_m > GRID_RESOLUTION_M);
        assert!(
            grid.cells
                .iter()
                .flatten()
                .all(|&c| c.abs() <= MAX_GRID_CELL)
        );
        let far = grid.point(1).unwrap();
        assert!((far.x - 40_000.0).abs() <= grid.resolution_m);
        let all = [0, 1];
        assert_eq!(unpacked(&grid, &all).0, grid.cells);
    }

    #[test]
    fn non_finite_and_empty_clouds_are_handled() {
        let points = [
            Point3::new(f32::NAN, 0.0, 0.0),
            Point3::new(1.0, 2.0, 3.0),
            Point3::new(0.0, f32::INFINITY, 0.0),
        ];
        let grid = GridCloud::from_points(&points, Some(&[1, 2, 3]));
        assert_eq!(grid.len(), 1);
        assert_eq!(grid.colours, Some(vec![2]));
        let empty = GridCloud::from_points(&[], None);
        assert!(empty.is_empty());
        assert!(unpacked(&empty, &[]).0.is_empty());
    }

    #[test]
    fn corrupt_packs_are_refused_by_name() {
        let grid = GridCloud::from_points(&scan(30, 20), None);
        let all: Vec<usize> = (0..grid.len()).collect();
        let packed = grid.pack(&all);
        let (bytes, rays, n) = (&packed.bytes, packed.along_rays, all.len());
        let field_of = |e: DecodeError| match e {
            DecodeError::Invalid { field, why } => (field, why),
            other => panic!("{other:?}"),
        };
        // Claims more points than it holds, or fewer (the planes shift: a difference read from
        // the wrong plane, or bytes left over).
        let (f, why) = field_of(GridCloud::unpack(bytes, n * 2, false, rays).unwrap_err());
        assert_eq!(f, "compact_cloud.points");
        assert!(why.contains("end early"), "{why}");
        for wrong in [n + 1, n - 1] {
            let (f, _) = field_of(GridCloud::unpack(bytes, wrong, false, rays).unwrap_err());
            assert_eq!(f, "compact_cloud.points");
        }
        // Claims colour it does not carry.
        assert!(GridCloud::unpack(bytes, n, true, rays).is_err());
        // Not DEFLATE at all, or cut short.
        assert!(GridCloud::unpack(&[0xff; 40], n, false, rays).is_err());
        assert!(GridCloud::unpack(&bytes[..bytes.len() / 2], n, false, rays).is_err());
        // A DEFLATE bomb: a megabyte of zeros claimed as one point is refused by its size.
        let bomb = miniz_oxide::deflate::compress_to_vec(&vec![0_u8; 1 << 20], 6);
        let (_, why) = field_of(GridCloud::unpack(&bomb, 1, false, false).unwrap_err());
        assert!(why.contains("at most"), "{why}");
        let deflated = |values: &[i64], extra: &[u8]| {
            let mut planes = Vec::new();
            for &v in values {
                push_varint(&mut planes, zigzag(v));
            }
            planes.extend_from_slice(extra);
            miniz_oxide::deflate::compress_to_vec(&planes, 1)
        };
        // Bytes after the planes.
        let extra = deflated(&[0, 0, 0], &[0]);
        let (_, why) = field_of(GridCloud::unpack(&extra, 1, false, false).unwrap_err());
        assert!(why.contains("1 bytes after 1 points"), "{why}");
        // A difference that walks off the grid.
        let off = deflated(&[1 << 23, 0, 0], &[]);
        let (_, why) = field_of(GridCloud::unpack(&off, 1, false, false).unwrap_err());
        assert!(why.contains("off the grid"), "{why}");
        // A varint of five bytes.
        let long = miniz_oxide::deflate::compress_to_vec(&[0x80, 0x80, 0x80, 0x80, 0x01, 0, 0], 1);
        let (_, why) = field_of(GridCloud::unpack(&long, 1, false, false).unwrap_err());
        assert!(why.contains("longer than 4"), "{why}");
    }
}
