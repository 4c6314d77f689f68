//! Following a checked graph's edges: the chain that ends at a colour node,
//! where each extra input comes from (a volume through its transforms, a
//! control node, another interval node, a chain's colour), the per-ray
//! nodes in evaluation order, and the volume slots they all read.

use super::plan::{Chain, ColourExtra, ExtraInput, ExtraSource, PerRay, VolumeSlot, kind_of};
use crate::diag::{Code, Diagnostic, Diagnostics};
use crate::graph::SceneGraph;
use crate::registry::{ParamType, Registry, Stage};

/// The chain that ends at `src` (a classify, shade or modulate node): its
/// colour operations back to the classify, its clips and transforms back to
/// the volume.
pub(super) fn build_chain(g: &SceneGraph, reg: &Registry, src: u32, volumes: &mut Vec<VolumeSlot>, d: &mut Diagnostics) -> Option<Chain> {
    let kind_of = |id: u32| kind_of(g, reg, id);
    // Walk up the colour part: shade/modulate … back to classify.
    let mut colour_ops = Vec::new();
    let mut cur = src;
    while matches!(kind_of(cur).stage, Stage::Shade | Stage::Modulate) {
        colour_ops.push(cur);
        cur = g.inputs(cur, "in")[0];
    }
    if kind_of(cur).stage != Stage::Classify {
        d.push(
            Diagnostic::new(
                Code::ChainNotFromClassify,
                &g.path,
                format!("`{}` feeds a colour chain, which must start at a classify node", kind_of(cur).name),
            )
            .at(g.node(cur).and_then(|n| n.spans.node.clone()), "here")
            .node(cur),
        );
        return None;
    }
    colour_ops.reverse();
    let classify = cur;
    // Walk up the field part: clips and transforms back to the volume.
    let mut transforms = Vec::new();
    let mut clips = Vec::new();
    cur = g.inputs(classify, "in")[0];
    loop {
        match kind_of(cur).stage {
            Stage::Transform => transforms.push(cur),
            Stage::Clip => clips.push(cur),
            _ => break,
        }
        cur = g.inputs(cur, "in")[0];
    }
    transforms.reverse();
    clips.reverse();
    let volume = cur;
    if kind_of(volume).stage == Stage::Pass {
        d.push(
            Diagnostic::new(
                Code::PassVolumeMisused,
                &g.path,
                format!(
                    "node {volume} (`{}`) computes a mask: read it through an extra input (`clip.mask`'s or `classify.masked`'s `mask`), not as a chain's volume",
                    kind_of(volume).name
                ),
            )
            .at(g.node(classify).and_then(|n| n.spans.node.clone()), "here")
            .node(classify),
        );
        return None;
    }
    let volume_slot = slot_of(volumes, g, volume);
    let needs_gradient = clips.iter().chain(&colour_ops).chain([&classify]).any(|id| kind_of(*id).needs_gradient);
    let mut extras = Vec::new();
    let mut chain_nodes: Vec<u32> = clips.iter().chain([&classify]).chain(&colour_ops).copied().collect();
    chain_nodes.sort();
    for id in chain_nodes {
        extras.extend(extra_inputs(g, reg, id, volumes, &[], d));
    }
    let gradient_mode = if needs_gradient {
        clips.iter().chain([&classify]).chain(&colour_ops).copied().find(|id| {
            kind_of(*id).param("gradient").is_some_and(|p| p.ty == ParamType::Enum(vec!["central".into(), "precomputed".into()]))
        })
    } else {
        None
    };
    Some(Chain { volume_slot, volume, transforms, clips, classify, colour_ops, needs_gradient, gradient_mode, extras })
}

/// The volume a field edge reads, through any transforms (or the first node
/// that is neither, for the caller to report).
pub(super) fn field_volume(g: &SceneGraph, reg: &Registry, mut cur: u32) -> u32 {
    let stage = |id: u32| kind_of(g, reg, id).stage;
    while stage(cur) == Stage::Transform {
        cur = g.inputs(cur, "in")[0];
    }
    cur
}

/// The transform nodes between a field edge's source `src` and its volume,
/// from the volume outwards.
pub(super) fn field_transforms(g: &SceneGraph, reg: &Registry, src: u32) -> Vec<u32> {
    let volume = field_volume(g, reg, src);
    let mut transforms = Vec::new();
    let mut cur = src;
    while cur != volume {
        transforms.push(cur);
        cur = g.inputs(cur, "in")[0];
    }
    transforms.reverse();
    transforms
}

/// Where each extra input of node `id` comes from, in port-name order;
/// `colour` holds the chains planned for its rgba inputs (a composite's).
pub(super) fn extra_inputs(
    g: &SceneGraph,
    reg: &Registry,
    id: u32,
    volumes: &mut Vec<VolumeSlot>,
    colour: &[ColourExtra],
    d: &mut Diagnostics,
) -> Vec<ExtraInput> {
    let kind_of = |id: u32| kind_of(g, reg, id);
    let kind = kind_of(id);
    let mut out = Vec::new();
    for port in kind.extra_inputs() {
        let Some(&src) = g.inputs(id, &port.name).first() else {
            // `check` refuses a required input left open; an optional one samples nothing.
            out.push(ExtraInput { node: id, port: port.name.clone(), source: ExtraSource::Unconnected, handle: port.handle });
            continue;
        };
        if port.ty == crate::registry::PortType::Rgba {
            // Planned with the chains (or reported there when it is none).
            if let Some(c) = colour.iter().find(|c| c.port == port.name) {
                out.push(ExtraInput { node: id, port: port.name.clone(), source: ExtraSource::Chain { chain: c.chain }, handle: false });
            }
            continue;
        }
        let here = |code: Code, msg: String| {
            Diagnostic::new(code, &g.path, msg).at(g.node(id).and_then(|n| n.spans.node.clone()), "here").node(id)
        };
        let source = match kind_of(src).stage {
            Stage::Control => ExtraSource::Control { node: src, ty: port.ty.arg_type(Stage::Classify).unwrap_or_default().to_string() },
            Stage::Interval => ExtraSource::Intervals { node: src },
            Stage::Pass if kind.stage == Stage::Pass => {
                d.push(here(
                    Code::PassVolumeMisused,
                    format!("input `{}`: a pass reads volumes, not another pass's output (node {src})", port.name),
                ));
                continue;
            }
            Stage::Pass => {
                // The pass's volume: a slot of its own on its grid volume's grid,
                // placed where that volume is (through the grid input's transforms).
                let grid_port = kind_of(src).grid.clone().unwrap_or_default();
                let grid_src = g.inputs(src, &grid_port)[0];
                let volume = field_volume(g, reg, grid_src);
                if kind_of(volume).stage != Stage::Volume {
                    d.push(here(
                        Code::FieldNotFromVolume,
                        format!(
                            "input `{}` reads pass node {src}, whose `{grid_port}` must come from a volume (through transforms only); node {volume} is `{}`",
                            port.name,
                            kind_of(volume).name
                        ),
                    ));
                    continue;
                }
                let transforms = field_transforms(g, reg, grid_src);
                ExtraSource::Field { volume_slot: derived_slot_of(volumes, g, volume, Some(src)), volume, transforms }
            }
            _ => {
                let volume = field_volume(g, reg, src);
                if kind_of(volume).stage != Stage::Volume {
                    d.push(
                        Diagnostic::new(
                            Code::FieldNotFromVolume,
                            &g.path,
                            format!(
                                "input `{}` must come from a volume (through transforms only); node {volume} is `{}`",
                                port.name,
                                kind_of(volume).name
                            ),
                        )
                        .at(g.node(id).and_then(|n| n.spans.node.clone()), "here")
                        .node(id),
                    );
                    continue;
                }
                let transforms = field_transforms(g, reg, src);
                // A port whose volume the node derives (a curvilinear crop's depth) gets its own slot.
                let derived = port.derive.is_some().then_some(id);
                ExtraSource::Field { volume_slot: derived_slot_of(volumes, g, volume, derived), volume, transforms }
            }
        };
        out.push(ExtraInput { node: id, port: port.name.clone(), source, handle: port.handle });
    }
    out
}

/// Adds per-ray node `id` after the interval nodes it reads (once).
pub(super) fn add_per_ray(
    g: &SceneGraph,
    reg: &Registry,
    id: u32,
    out: &mut Vec<PerRay>,
    volumes: &mut Vec<VolumeSlot>,
    d: &mut Diagnostics,
    depth: usize,
) {
    // `check` refuses cycles; the depth bound keeps a bug from recursing forever.
    if out.iter().any(|r| r.node == id) || depth > 64 {
        return;
    }
    let extras = extra_inputs(g, reg, id, volumes, &[], d);
    for e in &extras {
        if let ExtraSource::Intervals { node } = e.source {
            add_per_ray(g, reg, node, out, volumes, d, depth + 1);
        }
    }
    out.push(PerRay { node: id, extras });
}

/// The slot of volume node `node`, added after the others on first use.
pub(super) fn slot_of(volumes: &mut Vec<VolumeSlot>, g: &SceneGraph, node: u32) -> usize {
    derived_slot_of(volumes, g, node, None)
}

/// The slot of volume node `node` as read from its file (`derived` None) or
/// as derived by node `derived`, added after the others on first use.
pub(super) fn derived_slot_of(volumes: &mut Vec<VolumeSlot>, g: &SceneGraph, node: u32, derived: Option<u32>) -> usize {
    if let Some(i) = volumes.iter().position(|v| v.node == node && v.derived == derived) {
        return i;
    }
    let file = match g.node(node).and_then(|n| n.params.get("file")) {
        Some(crate::value::Value::Str(f)) => f.clone(),
        _ => String::new(),
    };
    volumes.push(VolumeSlot { node, file, derived });
    volumes.len() - 1
}
