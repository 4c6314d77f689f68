//! Transfer functions as parameter values: 1D control points or a named
//! colour map ([`TfSource`]), 2D boxes over (value, gradient magnitude)
//! ([`TfBox`]), and the fixed table geometry every consumer samples them at
//! (the shader's LUT atlas and the CPU oracle alike).

use super::Value;

/// Width of each transfer-function row of the atlas (texels): a 1D table is
/// one row, sampled at texel i = x · (LUT_WIDTH − 1).
pub const LUT_WIDTH: usize = 256;
/// Rows of a 2D transfer function (gradient-magnitude steps).
pub const LUT2D_ROWS: usize = 64;

/// A control point of a transfer function: position `x` in [0, 1] across the
/// window, straight (not premultiplied) RGBA.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TfPoint {
    pub x: f32,
    pub rgba: [f32; 4],
}

/// Where a transfer function comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum TfSource {
    /// A colour map or modality preset, by name.
    Named(String),
    Points(Vec<TfPoint>),
}

/// One box of a 2D transfer function, in [0, 1]² of (windowed value,
/// gradient magnitude / gradient_max), with straight RGBA.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TfBox {
    pub x: [f32; 2],
    pub g: [f32; 2],
    pub rgba: [f32; 4],
}

/// Reads 2D transfer-function boxes `[[x0, x1, g0, g1, r, g, b, a], ...]`.
pub fn tf2d_boxes(v: &Value) -> Result<Vec<TfBox>, String> {
    let Value::List(items) = v else {
        return Err(format!("expected a list of [x0, x1, g0, g1, r, g, b, a] boxes, found {}", v.type_name()));
    };
    if items.is_empty() {
        return Err("a 2D transfer function needs at least one box".into());
    }
    if items.len() > crate::limits::MAX_TF2D_BOXES {
        return Err(format!("a 2D transfer function holds at most {} boxes, found {}", crate::limits::MAX_TF2D_BOXES, items.len()));
    }
    items
        .iter()
        .enumerate()
        .map(|(i, item)| {
            let n = item.as_f64_list().filter(|n| n.len() == 8).ok_or_else(|| format!("box {i} must be [x0, x1, g0, g1, r, g, b, a]"))?;
            if n.iter().any(|x| !(0.0..=1.0).contains(x)) {
                return Err(format!("box {i}: every number must lie in [0, 1]"));
            }
            if n[0] > n[1] || n[2] > n[3] {
                return Err(format!("box {i}: x0 <= x1 and g0 <= g1 are required"));
            }
            Ok(TfBox {
                x: [n[0] as f32, n[1] as f32],
                g: [n[2] as f32, n[3] as f32],
                rgba: [n[4] as f32, n[5] as f32, n[6] as f32, n[7] as f32],
            })
        })
        .collect()
}

/// Reads transfer-function points `[[x, r, g, b, a], ...]` (x in [0, 1]).
pub fn tf_points(v: &Value) -> Result<Vec<TfPoint>, String> {
    let Value::List(items) = v else {
        return Err(format!("expected a colour-map name or a list of [x, r, g, b, a] points, found {}", v.type_name()));
    };
    if items.len() < 2 {
        return Err("a transfer function needs at least two points".into());
    }
    if items.len() > crate::limits::MAX_TF_POINTS {
        return Err(format!("a transfer function holds at most {} points, found {}", crate::limits::MAX_TF_POINTS, items.len()));
    }
    let mut points = Vec::with_capacity(items.len());
    for (i, item) in items.iter().enumerate() {
        let nums =
            item.as_f64_list().filter(|n| n.len() == 5).ok_or_else(|| format!("point {i} must be [x, r, g, b, a] (five numbers)"))?;
        if nums.iter().any(|n| !n.is_finite()) {
            return Err(format!("point {i} has a value that is not finite"));
        }
        if nums.iter().any(|n| !(0.0..=1.0).contains(n)) {
            return Err(format!("point {i}: x, r, g, b and a must each lie in [0, 1]"));
        }
        let p = TfPoint { x: nums[0] as f32, rgba: [nums[1] as f32, nums[2] as f32, nums[3] as f32, nums[4] as f32] };
        if let Some(last) = points.last() {
            let last: &TfPoint = last;
            if p.x < last.x {
                return Err(format!("point {i}: x must not decrease ({} after {})", p.x, last.x));
            }
        }
        points.push(p);
    }
    Ok(points)
}

/// Samples piecewise-linear control points at `width` evenly spaced positions
/// over [0, 1] (texel i at i / (width - 1)); flat beyond the end points.
pub fn rasterize(points: &[TfPoint], width: usize) -> Vec<[f32; 4]> {
    (0..width)
        .map(|i| {
            let x = if width > 1 { i as f32 / (width - 1) as f32 } else { 0.0 };
            eval_tf(points, x)
        })
        .collect()
}

/// The transfer function's colour at `x`.
pub fn eval_tf(points: &[TfPoint], x: f32) -> [f32; 4] {
    match points {
        [] => [0.0; 4],
        [only] => only.rgba,
        _ => {
            if x <= points[0].x {
                return points[0].rgba;
            }
            for w in points.windows(2) {
                let (a, b) = (&w[0], &w[1]);
                if x <= b.x {
                    let f = if b.x > a.x { (x - a.x) / (b.x - a.x) } else { 1.0 };
                    return std::array::from_fn(|c| a.rgba[c] + (b.rgba[c] - a.rgba[c]) * f);
                }
            }
            points[points.len() - 1].rgba
        }
    }
}
