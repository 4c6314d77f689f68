//! Node parameters: checked values with defaults filled in
//! ([`node_params`]), packed into the `Params` uniform by the plan's layout
//! ([`params_bytes`]), polygons and object tables included.

use crate::compile::plan::{FieldSource, Plan};
use crate::diag::{Code, Diagnostic, Diagnostics};
use crate::graph::SceneGraph;
use crate::registry::Registry;
use crate::value::Typed;
use crate::value::objects::{Component, MAX_COMPONENTS, MAX_OBJECTS, ObjectTable, TABLE_BYTES};
use std::collections::BTreeMap;

/// Per volume slot of `plan`: its volume node's `time` parameter as written
/// (not yet clamped to the file's frames; see [`Volume::clamp_time`]).
pub fn volume_times(plan: &Plan, g: &SceneGraph, reg: &Registry) -> Result<Vec<f32>, Diagnostics> {
    let mut d = Diagnostics::default();
    let mut out = Vec::with_capacity(plan.volumes.len());
    for slot in &plan.volumes {
        match node_params(g, reg, slot.node) {
            Ok(p) => out.push(match p.get("time") {
                Some(Typed::Floats(x)) => x[0],
                _ => 0.0,
            }),
            Err(e) => d.push(e),
        }
    }
    if d.is_empty() { Ok(out) } else { Err(d) }
}

/// Every parameter of node `id`, checked, with defaults filled in.
pub fn node_params(g: &SceneGraph, reg: &Registry, id: u32) -> Result<BTreeMap<String, Typed>, Diagnostic> {
    let node = g.node(id).ok_or_else(|| Diagnostic::new(Code::MissingNode, &g.path, format!("node {id} does not exist")))?;
    let kind = reg
        .kind(&node.kind)
        .ok_or_else(|| Diagnostic::new(Code::UnknownKind, &g.path, format!("unknown node kind `{}`", node.kind)).node(id))?;
    let mut out = BTreeMap::new();
    for spec in &kind.params {
        let Some(v) = node.params.get(&spec.name).or(spec.default.as_ref()) else {
            return Err(Diagnostic::new(Code::MissingParam, &g.path, format!("missing parameter `{}`", spec.name)).node(id));
        };
        let typed = spec.check(v).map_err(|(_, e)| {
            Diagnostic::new(Code::BadParamValue, &g.path, format!("parameter `{}`: {e}", spec.name))
                .at(node.spans.params.get(&spec.name).cloned(), "bad value")
                .node(id)
        })?;
        out.insert(spec.name.clone(), typed);
    }
    Ok(out)
}

/// The `Params` uniform's bytes, following the plan's layout.
pub fn params_bytes(plan: &Plan, g: &SceneGraph, reg: &Registry) -> Result<Vec<u8>, Diagnostics> {
    let mut out = vec![0u8; plan.uniform.size as usize];
    let mut d = Diagnostics::default();
    let mut cache: BTreeMap<u32, BTreeMap<String, Typed>> = BTreeMap::new();
    for f in &plan.uniform.fields {
        let bytes: Vec<u8> = match &f.source {
            FieldSource::Unused => vec![0; 4],
            FieldSource::LutRow(row) => row.to_le_bytes().to_vec(),
            FieldSource::Param => {
                if let std::collections::btree_map::Entry::Vacant(slot) = cache.entry(f.node) {
                    match node_params(g, reg, f.node) {
                        Ok(p) => {
                            slot.insert(p);
                        }
                        Err(e) => {
                            d.push(e);
                            continue;
                        }
                    }
                }
                match cache[&f.node].get(&f.name) {
                    Some(Typed::Floats(xs)) => bytemuck::cast_slice(xs).to_vec(),
                    Some(Typed::I32(i)) => i.to_le_bytes().to_vec(),
                    Some(Typed::U32(u)) => u.to_le_bytes().to_vec(),
                    Some(Typed::Polygon(pts)) => polygon_bytes(pts),
                    Some(Typed::Objects(t)) => object_table_bytes(t),
                    _ => vec![0; f.size as usize],
                }
            }
        };
        let start = f.offset as usize;
        let n = bytes.len().min(f.size as usize);
        out[start..start + n].copy_from_slice(&bytes[..n]);
    }
    if d.is_empty() { Ok(out) } else { Err(d) }
}

/// The prelude's `struct Polygon { count: u32, pts: array<vec4f, MAX / 2> }`:
/// the count, padding to 16 bytes, then the vertices two to a vec4f.
fn polygon_bytes(pts: &[[f32; 2]]) -> Vec<u8> {
    let max = crate::registry::POLYGON_MAX;
    let mut out = vec![0u8; 16 + 8 * max];
    let n = pts.len().min(max);
    out[..4].copy_from_slice(&(n as u32).to_le_bytes());
    for (i, p) in pts[..n].iter().enumerate() {
        out[16 + 8 * i..24 + 8 * i].copy_from_slice(bytemuck::cast_slice(p));
    }
    out
}

/// The bytes of `struct ObjectTable` (prelude), [`TABLE_BYTES`] long: the
/// uniform a `type = "objects"` parameter is lowered to.
pub fn object_table_bytes(t: &ObjectTable) -> Vec<u8> {
    let mut out = Vec::with_capacity(TABLE_BYTES as usize);
    let u4 = |out: &mut Vec<u8>, v: [u32; 4]| out.extend_from_slice(bytemuck::cast_slice(&v));
    let f4 = |out: &mut Vec<u8>, v: [f32; 4]| out.extend_from_slice(bytemuck::cast_slice(&v));
    let ncomp: usize = t.objects.iter().map(|o| o.components.len()).sum();
    u4(&mut out, [t.objects.len() as u32, ncomp as u32, 0, 0]);
    let mut first = 0u32;
    for k in 0..MAX_OBJECTS {
        match t.objects.get(k) {
            Some(o) => {
                u4(&mut out, [o.mode as u32, first, o.components.len() as u32, o.visible as u32]);
                f4(&mut out, [o.clip_min[0], o.clip_min[1], o.clip_min[2], o.iso]);
                f4(&mut out, [o.clip_max[0], o.clip_max[1], o.clip_max[2], o.opacity]);
                f4(&mut out, [o.boundary_iso, o.steps as f32, o.step, o.blend as u32 as f32]);
                first += o.components.len() as u32;
            }
            None => out.extend_from_slice(&[0u8; 64]),
        }
    }
    let rows = t.component_rows();
    let comps: Vec<&Component> = t.components().collect();
    for k in 0..MAX_COMPONENTS {
        match comps.get(k).zip(rows.get(k)) {
            Some((c, &(row, is2d))) => {
                u4(&mut out, [c.volume, row, is2d as u32, 0]);
                f4(&mut out, [c.window_center, c.window_width, c.weight, c.gradient_max]);
            }
            None => out.extend_from_slice(&[0u8; 32]),
        }
    }
    debug_assert_eq!(out.len() as u64, TABLE_BYTES);
    out
}
