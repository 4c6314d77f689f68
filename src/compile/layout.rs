//! The `Params` uniform's layout: one struct member per node instance (WGSL
//! uniform alignment rules, checked against naga's by `validate`), each
//! holding the node's uniform parameters and the first atlas row of each
//! LUT resource, and the transfer-function atlas rows they claim.

use super::plan::{FieldSource, Instance, LutSlot, UniformField, UniformLayout, kind_of};
use crate::graph::SceneGraph;
use crate::registry::Registry;

fn round_up(x: u64, a: u64) -> u64 {
    x.div_ceil(a) * a
}

/// WGSL (align, size) of a uniform member type.
pub fn align_size(wgsl: &str) -> (u64, u64) {
    match wgsl {
        "f32" | "i32" | "u32" => (4, 4),
        "vec2f" => (8, 8),
        "vec3f" => (16, 12),
        "vec4f" => (16, 16),
        "mat4x4f" => (16, 64),
        // The prelude's `struct Polygon { count: u32, pts: array<vec4f, MAX / 2> }`.
        "Polygon" => (16, 16 + 8 * crate::registry::POLYGON_MAX as u64),
        // A segmented-rendering object table (prelude `ObjectTable`): vectors and arrays of 16-byte-aligned records.
        "ObjectTable" => (16, crate::value::objects::TABLE_BYTES),
        other => unreachable!("no uniform parameter type {other}"),
    }
}

/// Lays out every instance's parameter struct in id order (setting each
/// instance's offset and size) and assigns the atlas rows of its LUT resources.
pub fn uniform_layout(g: &SceneGraph, reg: &Registry, instances: &mut [Instance]) -> (UniformLayout, Vec<LutSlot>) {
    let kind_of = |id: u32| kind_of(g, reg, id);
    let mut fields = Vec::new();
    let mut luts = Vec::new();
    let mut offset = 0u64;
    for inst in instances.iter_mut() {
        let id = &inst.node;
        let kind = kind_of(*id);
        let start = offset;
        let mut local = 0u64;
        let mut align = 4u64;
        let mut place = |name: &str, wgsl: &str, source: FieldSource, fields: &mut Vec<UniformField>| {
            let (a, s) = align_size(wgsl);
            local = round_up(local, a);
            align = align.max(a);
            fields.push(UniformField { node: *id, name: name.into(), wgsl: wgsl.into(), offset: start + local, size: s, source });
            local += s;
        };
        let mut any = false;
        for p in kind.uniform_params() {
            place(&p.name, p.ty.wgsl().expect("uniform param"), FieldSource::Param, &mut fields);
            any = true;
        }
        for r in &kind.resources {
            let row = luts.last().map_or(0, |l: &LutSlot| l.row + l.rows);
            let rows = r.ty.rows();
            luts.push(LutSlot { node: *id, resource: r.name.clone(), param: r.param.clone().unwrap_or_default(), row, rows });
            place(&r.name, "u32", FieldSource::LutRow(row), &mut fields);
            any = true;
        }
        if !any {
            place("unused", "u32", FieldSource::Unused, &mut fields);
        }
        // A struct member of struct type occupies roundUp(16, size) bytes in a uniform.
        let size = round_up(local, align);
        inst.uniform_offset = start;
        inst.uniform_size = round_up(size, 16);
        offset = start + inst.uniform_size;
    }
    (UniformLayout { size: offset.max(16), fields }, luts)
}
