//! The transfer-function atlas: one row of [`LUT_WIDTH`] texels per 1D
//! table, [`LUT2D_ROWS`] rows per 2D table, and an object table's label map
//! and tables, in the plan's row order.

use super::node_params;
use crate::compile::plan::Plan;
use crate::diag::{Code, Diagnostic, Diagnostics};
use crate::graph::SceneGraph;
use crate::registry::Registry;
use crate::value::objects::{ObjectTable, ObjectTf, ROWS, tf_name};
use crate::value::tf::{LUT_WIDTH, LUT2D_ROWS, TfPoint, TfSource, rasterize};
use crate::value::{TfBox, Typed};

/// Rasterizes 2D boxes: texel (i, j) sits at x = i/(W−1), g = j/(ROWS−1);
/// each box covers its rectangle with a one-texel linear edge, and where
/// boxes overlap the most opaque wins.
pub fn rasterize_2d(boxes: &[TfBox]) -> Vec<Vec<[f32; 4]>> {
    let edge_x = 1.0 / (LUT_WIDTH - 1) as f32;
    let edge_g = 1.0 / (LUT2D_ROWS - 1) as f32;
    (0..LUT2D_ROWS)
        .map(|j| {
            let g = j as f32 * edge_g;
            (0..LUT_WIDTH)
                .map(|i| {
                    let x = i as f32 * edge_x;
                    let mut best = [0.0f32; 4];
                    for b in boxes {
                        let cover = |v: f32, lo: f32, hi: f32, e: f32| ((v - lo) / e + 1.0).min((hi - v) / e + 1.0).clamp(0.0, 1.0);
                        let w = cover(x, b.x[0], b.x[1], edge_x) * cover(g, b.g[0], b.g[1], edge_g);
                        let a = b.rgba[3] * w;
                        if a > best[3] {
                            best = [b.rgba[0], b.rgba[1], b.rgba[2], a];
                        }
                    }
                    best
                })
                .collect()
        })
        .collect()
}

/// Every atlas row of the plan's LUT slots, in row order (straight RGBA,
/// LUT_WIDTH texels; a lut2d contributes LUT2D_ROWS rows).
pub fn lut_rows(plan: &Plan, g: &SceneGraph, reg: &Registry) -> Result<Vec<Vec<[f32; 4]>>, Diagnostics> {
    let mut rows = Vec::new();
    let mut d = Diagnostics::default();
    for slot in &plan.luts {
        let params = match node_params(g, reg, slot.node) {
            Ok(p) => p,
            Err(e) => {
                d.push(e);
                continue;
            }
        };
        match params.get(&slot.param) {
            Some(Typed::Tf2d(boxes)) => rows.extend(rasterize_2d(boxes)),
            Some(Typed::Objects(t)) => match object_atlas_rows(t, |src| reg.resolve_tf(src)) {
                Ok(r) => rows.extend(r),
                Err(e) => d.push(Diagnostic::new(Code::BadParamValue, &g.path, format!("parameter `{}`: {e}", slot.param)).node(slot.node)),
            },
            Some(Typed::Tf(src)) => match reg.resolve_tf(src) {
                Some(points) => rows.push(rasterize(&points, LUT_WIDTH)),
                None => d.push(
                    Diagnostic::new(Code::BadParamValue, &g.path, format!("parameter `{}`: unknown transfer function", slot.param))
                        .node(slot.node),
                ),
            },
            _ => d.push(
                Diagnostic::new(Code::BadParamValue, &g.path, format!("parameter `{}` is not a transfer function", slot.param))
                    .node(slot.node),
            ),
        }
    }
    if d.is_empty() { Ok(rows) } else { Err(d) }
}

/// The [`ROWS`](crate::value::objects::ROWS) atlas rows of an object table: label table, 1D tables, 2D tables (rows not
/// used stay transparent). `resolve` turns a named table into points.
pub fn object_atlas_rows(t: &ObjectTable, resolve: impl Fn(&TfSource) -> Option<Vec<TfPoint>>) -> Result<Vec<Vec<[f32; 4]>>, String> {
    use crate::encoding::{LUT_WIDTH, rasterize_2d};
    let mut rows = vec![vec![[0.0f32; 4]; LUT_WIDTH]; ROWS];
    for (l, o) in t.label_objects().into_iter().enumerate() {
        rows[l / LUT_WIDTH][l % LUT_WIDTH][0] = o as f32;
    }
    for ((row, _), c) in t.component_rows().into_iter().zip(t.components()) {
        match &c.tf {
            ObjectTf::D1(src) => {
                let points = resolve(src).ok_or_else(|| format!("no colour map or modality preset is called {}", tf_name(src)))?;
                rows[row as usize] = rasterize(&points, LUT_WIDTH);
            }
            ObjectTf::D2(boxes) => {
                for (j, r) in rasterize_2d(boxes).into_iter().enumerate() {
                    rows[row as usize + j] = r;
                }
            }
        }
    }
    Ok(rows)
}
