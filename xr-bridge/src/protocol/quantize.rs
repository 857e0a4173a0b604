//! Point clouds on the wire: each coordinate quantised to 16 bits relative to the cloud's
//! bounding box (`p = min + q / 65535 · extent`), optional colour as RGB565 — 6 bytes a point,
//! 8 with colour. The error per axis is at most `extent / 131070` (76 µm for a 10 m box).
//!
//! A cloud is quantised once when it arrives; each client then receives a decimated subset
//! chosen by a fixed stride, so serving 16 clients costs 16 copies, not 16 quantisations.

use nalgebra::{Point3, Vector3};

/// Largest quantised value.
const Q_MAX: f32 = 65_535.0;

/// A cloud quantised to its bounding box, positions and colours stored apart so a client can
/// view them as `Uint16Array`s without copying.
#[derive(Debug, Clone, PartialEq)]
pub struct QuantisedCloud {
    /// Box corner (m, in the cloud's frame).
    pub min: [f32; 3],
    /// Box size per axis (m); 0 on an axis where every point is equal.
    pub extent: [f32; 3],
    /// `x, y, z` per point.
    pub positions: Vec<[u16; 3]>,
    /// RGB565 per point, if the cloud has colour.
    pub colours: Option<Vec<u16>>,
}

impl QuantisedCloud {
    /// Quantises finite `points` (non-finite ones are skipped, and so are their colours), with
    /// optional 8-bit `rgb` per point (must match `points` in length, else colour is dropped).
    pub fn quantise(points: &[Point3<f32>], rgb: Option<&[[u8; 3]]>) -> Self {
        let rgb = rgb.filter(|c| c.len() == points.len());
        let finite = |p: &Point3<f32>| p.iter().all(|c| c.is_finite());
        let mut lo = [f32::INFINITY; 3];
        let mut hi = [f32::NEG_INFINITY; 3];
        for p in points.iter().filter(|p| finite(p)) {
            for a in 0..3 {
                lo[a] = lo[a].min(p[a]);
                hi[a] = hi[a].max(p[a]);
            }
        }
        if lo[0] > hi[0] {
            return Self {
                min: [0.0; 3],
                extent: [0.0; 3],
                positions: Vec::new(),
                colours: rgb.map(|_| Vec::new()),
            };
        }
        let extent = [hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]];
        let scale = extent.map(|e| if e > 0.0 { Q_MAX / e } else { 0.0 });
        let mut positions = Vec::with_capacity(points.len());
        let mut colours = rgb.map(|_| Vec::with_capacity(points.len()));
        for (i, p) in points.iter().enumerate() {
            if !finite(p) {
                continue;
            }
            let q = |a: usize| ((p[a] - lo[a]) * scale[a]).round().clamp(0.0, Q_MAX) as u16;
            positions.push([q(0), q(1), q(2)]);
            if let (Some(out), Some(c)) = (colours.as_mut(), rgb) {
                out.push(rgb565(c[i]));
            }
        }
        Self {
            min: lo,
            extent,
            positions,
            colours,
        }
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.positions.len()
    }

    /// Whether it has no points.
    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    /// Point `i` back in metres.
    pub fn point(&self, i: usize) -> Point3<f32> {
        let q = self.positions[i];
        Point3::from(Vector3::from_fn(|a, _| {
            self.min[a] + f32::from(q[a]) / Q_MAX * self.extent[a]
        }))
    }

    /// Indices of at most `budget` points spread evenly over the cloud (every point when it
    /// fits): index `⌊k · n / budget⌋` for `k < budget`.
    pub fn decimated_indices(&self, budget: usize) -> impl Iterator<Item = usize> + '_ {
        let n = self.len();
        let m = budget.min(n);
        (0..m).map(move |k| k * n / m.max(1))
    }
}

/// 8-bit RGB → RGB565.
pub fn rgb565([r, g, b]: [u8; 3]) -> u16 {
    (u16::from(r >> 3) << 11) | (u16::from(g >> 2) << 5) | u16::from(b >> 3)
}

/// RGB565 → 8-bit RGB (low bits replicated).
pub fn rgb888(c: u16) -> [u8; 3] {
    let r = ((c >> 11) & 0x1f) as u8;
    let g = ((c >> 5) & 0x3f) as u8;
    let b = (c & 0x1f) as u8;
    [
        (r << 3) | (r >> 2),
        (g << 2) | (g >> 4),
        (b << 3) | (b >> 2),
    ]
}
