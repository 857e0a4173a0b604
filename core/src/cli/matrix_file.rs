//! Reading a 4×4 rigid transform from a text file.

use std::path::Path;

use anyhow::{Context as _, bail};
use nalgebra::{Isometry3, Matrix4};
use spirit_core::lie::isometry_from_matrix;

/// Reads 16 numbers, row-major, separated by whitespace or commas; `#` starts a comment. A JSON
/// array of 16 numbers (or of four rows of four) also parses, since brackets are skipped.
pub fn read_rigid_transform(path: &Path) -> anyhow::Result<Isometry3<f64>> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("reading --init file {}", path.display()))?;
    let mut values = Vec::with_capacity(16);
    for (line_no, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("");
        for tok in line
            .split(|c: char| c.is_whitespace() || c == ',' || c == '[' || c == ']')
            .filter(|t| !t.is_empty())
        {
            let v: f64 = tok.parse().with_context(|| {
                format!(
                    "{} line {}: '{tok}' is not a number",
                    path.display(),
                    line_no + 1
                )
            })?;
            values.push(v);
        }
    }
    if values.len() != 16 {
        bail!(
            "{}: expected 16 numbers (a 4×4 matrix, row-major), found {}",
            path.display(),
            values.len()
        );
    }
    let m = Matrix4::from_row_slice(&values);
    isometry_from_matrix(&m).with_context(|| format!("{}: not a rigid transform", path.display()))
}
